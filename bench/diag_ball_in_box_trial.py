"""Why one ball-in-box trial went as it did: the policy replayed on the trial's own wrench.

``.venv/bin/python bench/diag_ball_in_box_trial.py results/ball_in_box/models/hmm_bic.npz \
results/ball_in_box/trials/hmm_bic/trial_007.mcap [--every 0.5]``

OFFLINE diagnosis of a recorded trial (docs/ball_in_box_learning.md §9). The bag's
``ft_sensor/compensated`` is fed, tick by tick, to a fresh
:class:`lfd_nodes.control.gmra_policy.GMRaPolicy` loaded from the model file the trial ran
with: the controller is deterministic given its input, so this replays what the controller
computed in the trial. Every ``--every`` seconds it prints the ball's place in the box
(``task/ball_in_box``, ground truth, read here for diagnosis only), the selected inputs, the
two states with the largest forward variable ``h`` (Eq. (4.11); GMM/LWR models have no
memory and print none), the learned pose (pose models: joint angles since the trial's start)
and the arm's measured joint angles since the start (``joint_states``), for the model's
output joints.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from lfd_nodes.bag.dataset import WRENCH_NAMES
from lfd_nodes.bag.reader import open_bag, read_joint_states, read_wrench
from lfd_nodes.control.gmra_policy import GMRaPolicy
from lfd_nodes.sim.arm import ArmParams


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model", help="the model file the trial ran with (results/.../models/<method>.npz)")
    ap.add_argument("bag", help="a trial bag (results/.../trials/<method>/trial_NNN.mcap)")
    ap.add_argument("--every", type=float, default=0.5, help="print period, s of sim time (default 0.5)")
    ap.add_argument("--joints", default="joint_5,joint_6", help="output joints to print (default joint_5,joint_6)")
    a = ap.parse_args(argv)
    policy = GMRaPolicy.from_file(a.model, velocity_limits=ArmParams().velocity_limits)
    ws, wrench, _ = read_wrench(a.bag, "/ft_sensor/compensated")
    js, names, q, _, _ = read_joint_states(a.bag, "/joint_states")
    uv = [(m.log_time_ns, m.data.point.x, m.data.point.y) for m in open_bag(a.bag).decoded(["/task/ball_in_box"])]
    if not len(ws) or not len(js) or not uv:
        print(f"{a.bag}: needs ft_sensor/compensated, joint_states and task/ball_in_box", file=sys.stderr)
        return 1
    uv_t = np.array([u[0] for u in uv])
    uv_xy = np.array([u[1:] for u in uv])
    joints = [j for j in a.joints.split(",") if j]
    unknown = [j for j in joints if j not in policy.spec.outputs]
    if unknown:
        print(f"--joints {unknown} are not outputs of the model {list(policy.spec.outputs)}", file=sys.stderr)
        return 2
    out_pos = [list(policy.spec.outputs).index(j) for j in joints]
    q_cols = [names.index(j) for j in joints]
    in_cols = [WRENCH_NAMES.index(n) for n in policy.spec.selected_inputs]
    print(f"model {a.model}: inputs {list(policy.spec.selected_inputs)}, outputs {list(policy.spec.outputs)} "
          f"({policy.spec.output_kind}); printing {joints} [rad since the start]")
    next_t = 0.0
    for s, w in zip(ws, wrench):
        policy.update(int(s), w)
        t = (int(s) - int(ws[0])) * 1e-9
        if t + 1e-9 < next_t:
            continue
        next_t += a.every
        i = min(np.searchsorted(uv_t, s), len(uv_t) - 1)
        k = min(np.searchsorted(js, s), len(js) - 1)
        line = f"t {t:5.1f} s  ball u {uv_xy[i, 0]:+.3f} v {uv_xy[i, 1]:+.3f} m  inputs {np.round(w[in_cols], 3)}"
        h = policy.state_probabilities
        if h is not None:
            top = np.argsort(h)[::-1][:2]
            line += "  h " + " ".join(f"{j}:{h[j]:.2f}" for j in top)
        tgt = policy.target
        line += "  learned " + ("—" if tgt is None else str(np.round(np.asarray(tgt)[out_pos], 3)))
        line += "  arm " + str(np.round(q[k, q_cols] - q[0, q_cols], 3))
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())

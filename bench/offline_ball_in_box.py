"""Learn a ball-in-box model with the real learner and run it in the in-process loop (no ROS).

``.venv/bin/python bench/offline_ball_in_box.py data/ball_in_box/t0 [--model FILE] [--random 20] [--overshoot 0] [--cap 20]
[--jobs 2] [--output-kind pose|velocity] [--rate-window 0.2|0] [--k 4] [--states 2:10] [--states-cap 20|0] [--pose-lead 0.4]
[--output-joints joint_5,joint_6] [--start-motion 0.04] [--policy rules]``

The learner is :func:`lfd_nodes.jobs.learn.learn` (or ``--model`` reuses a file), the policy
:meth:`lfd_nodes.control.gmra_policy.GMRaPolicy.from_file` with the controller node's defaults, the loop
:func:`lfd_nodes.eval.offline.run_offline` (rig -> FTFilterCore -> policy -> rig, 2-tick command delay as
the lockstep graph). Starts and seeds are the evaluation's
(:func:`lfd_nodes.eval.trials.evaluation_starts` with ``--per-position`` trials per trained position (1; the job: 3), trial ``i`` seeded
``TRIAL_SEED + i``), so a row here predicts the graph trial of the same index
(docs/ball_in_box_learning.md §5). Prints one ``figure | target | value | pass/fail`` row per group, and
where the ball lay at the end of each failed trial (u, v in the floor-centred box frame, m).
``--policy rules`` runs the hand-coded if-then rules (:mod:`lfd_nodes.control.rules`) instead of a model.
"""
import argparse
import sys
import tempfile
import time
from multiprocessing import Pool
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import row  # noqa: E402

from lfd_nodes.control.gmra_policy import GMRaPolicy  # noqa: E402
from lfd_nodes.control.rules import IfThenRules  # noqa: E402
from lfd_nodes.eval.offline import run_offline  # noqa: E402
from lfd_nodes.eval.trials import evaluation_starts, passes_over_the_hole  # noqa: E402
from lfd_nodes.jobs.evaluate_ball_in_box import TRIAL_SEED  # noqa: E402
from lfd_nodes.jobs.learn import learn  # noqa: E402
from lfd_nodes.launch import ROOT  # noqa: E402
from lfd_nodes.sim.arm import ArmParams  # noqa: E402

CALIBRATION = ROOT / "data" / "calibration" / "ball_in_box.json"


def _trial(args):
    model, i, ic, cap, min_transition = args
    if model == "rules":
        policy = IfThenRules(velocity_limits=ArmParams().velocity_limits)
    else:
        policy = GMRaPolicy.from_file(model, velocity_limits=ArmParams().velocity_limits,
                                      min_transition=min_transition)
    r = run_offline(policy, CALIBRATION, ic, seed=TRIAL_SEED + i, cap_s=cap)
    return (i, bool(r.success), float(r.time_s), tuple(round(float(x), 3) for x in r.ball_uv[-1][:2]),
            passes_over_the_hole(r.ball_uv))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--model", type=Path, help="reuse this model file instead of learning one")
    ap.add_argument("--random", type=int, default=20)
    ap.add_argument("--per-position", type=int, default=1,
                    help="trials per trained position (the whole job's evaluation: 3)")
    ap.add_argument("--overshoot", type=int, default=0, help="overshoot starts (the evaluation's o00 ...)")
    ap.add_argument("--cap", type=float, default=20.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--min-transition", type=float, default=1e-4)
    ap.add_argument("--output-kind", default=None)
    ap.add_argument("--rate-window", type=float, default=None, help="s; 0 = no rate candidates")
    ap.add_argument("--k", type=int, default=None)
    ap.add_argument("--states", default="2:10")
    ap.add_argument("--states-cap", type=int, default=None,
                    help="extend the BIC sweep up to this many states when its lowest BIC is at the top "
                         "(default: the learner's, 20; 0 = keep to --states)")
    ap.add_argument("--pose-lead", type=float, default=None)
    ap.add_argument("--start-motion", type=float, default=None,
                    help="rad: drop each demonstration's samples before the person's first move (the learner's "
                         "--start-motion; default: the learner's, keep every sample)")
    ap.add_argument("--output-joints", default="", help="comma-separated, e.g. joint_5,joint_6")
    ap.add_argument("--policy", choices=("learned", "rules"), default="learned")
    a = ap.parse_args(argv)
    t0 = time.monotonic()
    model = "rules" if a.policy == "rules" else a.model
    if model is None:
        kw = {}
        if a.output_kind is not None:
            kw["output_kind"] = a.output_kind
        if a.rate_window is not None:
            kw["rate_window_s"] = a.rate_window or None
        if a.k is not None:
            kw["k"] = a.k
        if a.output_joints:
            kw["output_joints"] = a.output_joints.split(",")
        if a.pose_lead is not None:
            kw["pose_lead_s"] = a.pose_lead
        if a.start_motion is not None:
            kw["start_motion_rad"] = a.start_motion or None
        if a.states_cap is not None:
            kw["states_cap"] = a.states_cap or None
        model = Path(tempfile.mkdtemp(prefix="bib_offline_")) / "hmm_bic.npz"
        _, report = learn(a.dataset, model, rig="ball_in_box", n_states_range=a.states, sensitivity=False,
                          progress=lambda line: None, **kw)
        print(f"learned: {report['output_kind']} outputs, inputs {report['features']['selected']}, "
              f"{report['n_states']} states (BIC), model {model}", flush=True)
    ics, labels = evaluation_starts(trials_per_position=a.per_position, n_random=a.random, n_overshoot=a.overshoot)
    with Pool(a.jobs) as pool:
        res = sorted(pool.map(_trial, [(model, i, ic, a.cap, a.min_transition) for i, ic in enumerate(ics)]))
    print(" ".join(f"{labels[i]}:{'ok' if s else 'X'}{t:.1f}" for i, s, t, _, _ in res))
    print("failed, ball at the end (u, v):", " ".join(f"{labels[i]}{uv}" for i, s, _, uv, _ in res if not s) or "none")
    trained = [r for r in res if labels[r[0]].startswith("p")]
    rnd = [r for r in res if labels[r[0]].startswith("r")]
    over = [r for r in res if labels[r[0]].startswith("o")]
    passed = [r for r in res if r[4] > 0]
    n_tr, n_rd = sum(r[1] for r in trained), sum(r[1] for r in rnd)
    times = [r[2] for r in trained if r[1]]
    what = "rules" if a.policy == "rules" else "HMM+GMRa"
    row(f"offline {what} trained positions", f"{len(trained)}/{len(trained)}", f"{n_tr}/{len(trained)}",
        n_tr == len(trained))
    row(f"offline {what} random starts", ">= 90 %", f"{n_rd}/{len(rnd)}", n_rd >= 0.9 * len(rnd))
    if over:
        n_ov = sum(r[1] for r in over)
        row(f"offline {what} overshoot starts", "all", f"{n_ov}/{len(over)}", n_ov == len(over))
    row(f"offline {what}: out after passing over the hole", "all that passed",
        f"{sum(r[1] for r in passed)}/{len(passed)}", bool(passed) and all(r[1] for r in passed))
    row("offline median time of trained successes", "n/a",
        f"{np.median(times):.2f} s" if times else "none", None)
    print(f"wall {time.monotonic() - t0:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

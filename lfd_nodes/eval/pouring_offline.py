"""A pouring reproduction without ROS: rig → tool compensation → position policy → rig.

The chain one pouring trial runs through the graph (``sim`` →
``ft_filter`` → ``controller`` in mode ``gmra_position`` → ``sim``), in one
process and tick by tick, for iterating on the models quickly (a graph
trial takes 200-400 s of wall time on the loaded machine, this one a few
seconds): the same rig (``make_rig("pouring", bottle=...)``, unit 0 as the
sim node builds it), reset with the same ``(initial condition, seed)``
the sim gives episode ``i`` (``seed + i``); the same
:class:`~lfd_nodes.signal.ft_filter_core.FTFilterCore` with the rig's
calibration file, reset at the episode start as the ``ft_filter`` node
does; the same :class:`~lfd_nodes.control.next_position.NextPositionPolicy`
fed the compensated wrench and the measured joints of the same tick
(the controller's exact-stamp pair); its target (or the hold command when
it returns None) applied ``command_delay_ticks`` later, as in lockstep
(DESIGN.md §3). It is NOT the evaluation: every reported trial runs
through the graph (:mod:`lfd_nodes.jobs.evaluate_pouring`);
:func:`run_offline_pouring` was checked against graph trials (docs/pouring.md,
"In-process loop"). Its sibling for ball-in-box is :mod:`lfd_nodes.eval.offline`.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from lfd_nodes.sim import kinematics_for, make_rig
from lfd_nodes.sim.rig import JointCommand
from lfd_nodes.signal.ft_filter_core import Calibration, FTFilterCore

__all__ = ["OfflinePour", "run_offline_pouring", "make_rig_for", "controller_policy"]


def controller_policy(model_path, *, min_transition: float = 1e-4, forward: str | None = None):
    """The policy the ``controller`` node builds in mode ``gmra_position`` with its
    default parameters (:func:`lfd_nodes.control.modes.build_policy`, the node's factory).
    ``forward`` overrides the header's ``gmra.forward_inputs`` (None: the header's, as the node does)."""
    from lfd_nodes.control.modes import build_policy
    from lfd_nodes.sim.arm import ArmParams

    return build_policy("gmra_position", model_path, control_rate_hz=1000.0,
                        velocity_limits=tuple(ArmParams().velocity_limits), min_transition=min_transition,
                        forward=forward)


@dataclass
class OfflinePour:
    """Outcome of :func:`run_offline_pouring`.

    Attributes
    ----------
    fill_ml : ml in the bottle at the start (the rig's initial condition).
    poured_ml : ml in the glass plus in flight at the end (as
        :func:`lfd_nodes.eval.pouring.trial_outcome` reads a trial bag).
    spilled_ml : ml that missed the glass.
    max_tilt_deg, end_tilt_deg : |q6 - q6(0)| at most and at the end.
    returned_s : sim s at which joint 6 came back within 5 deg of its start
        after a tilt of more than 20 deg, or None.
    t : (N,) s, q6 : (N,) deg, glass_ml : (N,) every ``log_every`` ticks;
    h : (N, K) GMRa's forward variable at those ticks (NaN rows before the first step).
    """

    fill_ml: float
    poured_ml: float
    spilled_ml: float
    max_tilt_deg: float
    end_tilt_deg: float
    returned_s: float | None
    t: np.ndarray
    q6: np.ndarray
    glass_ml: np.ndarray
    h: np.ndarray


def make_rig_for(bottle: str = "1l"):
    """The rig the sim node builds for a trial: unit 0, the bottle as a rig parameter."""
    return make_rig("pouring") if bottle == "1l" else make_rig("pouring", bottle=bottle)


def run_offline_pouring(policy, calibration_path, fill_ml: float, *, seed: int, cap_s: float,
                        rig=None, bottle: str = "1l", command_delay_ticks: int = 2,
                        log_every: int = 10, stop_when_returned_s: float | None = None) -> OfflinePour:
    """One drink of ``policy`` (``reset()``, ``update(stamp_ns, wrench, q) -> target or None``)
    from ``fill_ml`` for ``cap_s`` sim seconds (see the module docstring).

    ``stop_when_returned_s``: end early this long after the bottle came back
    (the glass settles within ~1 s); None = run to the cap as the graph does.
    """
    rig = rig or make_rig_for(bottle)
    rig.reset({"fill_ml": float(fill_ml)}, seed)
    core = FTFilterCore(Calibration.load(calibration_path, rig="pouring"), kinematics_for("pouring"), filter_name="default")
    core.reset()
    policy.reset()
    n_j = len(rig.joint_names)
    nan = np.full(n_j, np.nan)
    pending = deque([rig.hold_command()] * command_delay_ticks)
    dt_ns = int(round(rig.dt * 1e9))
    n_ticks = int(round(cap_s / rig.dt))
    j6 = list(rig.joint_names).index("joint_6")
    q0 = None
    tilted, returned = False, None
    ts, q6s, glass, hs = [], [], [], []
    for k in range(n_ticks):
        s = rig.read_sensors()
        if q0 is None:
            q0 = float(s.position[j6])
        w = core.process(s.wrench, s.position, s.velocity)
        target = policy.update(1_000_000_000 + k * dt_ns, w, s.position)
        pending.append(rig.hold_command() if target is None
                       else JointCommand(position=np.asarray(target, dtype=float), velocity=nan))
        rig.apply_joint_command(pending.popleft())
        tilt = abs(float(s.position[j6]) - q0)
        if tilt > np.radians(20.0):
            tilted = True
        elif tilted and returned is None and tilt < np.radians(5.0):
            returned = k * rig.dt
        if k % log_every == 0:
            ts.append(k * rig.dt)
            q6s.append(np.degrees(s.position[j6]))
            glass.append(rig.volumes()[1])
            h = getattr(policy, "h", None)
            hs.append(None if h is None else np.array(h, dtype=float))
        rig.step()
        if stop_when_returned_s is not None and returned is not None and k * rig.dt > returned + stop_when_returned_s:
            break
    v = rig.volumes()
    q6 = np.asarray(q6s)
    width = max((len(h) for h in hs if h is not None), default=0)
    H = np.full((len(hs), width), np.nan)
    for i, h in enumerate(hs):
        if h is not None:
            H[i] = h
    return OfflinePour(fill_ml=float(fill_ml), poured_ml=round(float(v[1] + v[2]), 2),
                       spilled_ml=round(float(rig.spilled_ml), 2),
                       max_tilt_deg=round(float(np.max(np.abs(q6 - q6[0]))), 2),
                       end_tilt_deg=round(float(abs(q6[-1] - q6[0])), 2), returned_s=returned,
                       t=np.asarray(ts), q6=q6, glass_ml=np.asarray(glass), h=H)


def main(argv=None) -> int:
    """``python -m lfd_nodes.eval.pouring_offline RESULTS [--models hmm,phmm]``: every trial of
    ``RESULTS/plan_*.json`` (written by :mod:`lfd_nodes.jobs.evaluate_pouring`) with
    ``RESULTS/models/<model>.npz``, in one process, to the plan's cap; prints ml per trial."""
    import argparse
    import json
    from pathlib import Path

    from lfd_nodes.jobs.ball_in_box import ensure_calibration

    ap = argparse.ArgumentParser(description=main.__doc__.split("\n")[0])
    ap.add_argument("results", type=Path)
    ap.add_argument("--models", default="phmm,hmm")
    a = ap.parse_args(argv)
    calibration = ensure_calibration("pouring")      # data/calibration/pouring.json, as the ft_filter node
    for m in a.models.split(","):
        policy = controller_policy(a.results / "models" / f"{m}.npz")
        for plan_path in sorted(a.results.glob("plan_*.json")):
            plan = json.loads(plan_path.read_text())
            for i, (ic, label) in enumerate(zip(plan["initial_conditions"], plan["labels"])):
                r = run_offline_pouring(policy, calibration, ic["fill_ml"], seed=plan["seed"] + i,
                                        cap_s=plan["cap_s"], bottle=plan["bottle"])
                print(f"{m} {plan['bottle']} {label} {ic['fill_ml']:.1f} ml -> {r.poured_ml} ml "
                      f"(max tilt {r.max_tilt_deg} deg, end {r.end_tilt_deg} deg)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The pouring job (thesis §1.4.2, §4.4.2.1): calibrate, record the dataset, learn, evaluate.

``python -m lfd_nodes.jobs.pouring [--name NAME] [--seed S] [--executions 3] [--drinks 4]
[--reuse] [--record-only] [--results results/pouring]`` (what ``scripts/lfd.sh pouring`` runs).
With ``--reuse`` an existing ``data/pouring/<name>`` is used as it is; then
:func:`lfd_nodes.jobs.evaluate_pouring.run_evaluation` learns both models and
reproduces the drinks through the graph into ``results/pouring/``.

1. Tool calibration with the EMPTY bottle (:mod:`lfd_nodes.jobs.calibrate`,
   ``{"fill_ml": 0}``) unless ``data/calibration/pouring.json`` exists: the
   compensated wrench is then the content's load.
2. The dataset, in lockstep, seeded: three complete executions (§4.4.2.1),
   ONE EPISODE (one bag) EACH: the full bottle, four 100 ml drinks into the
   glass, back to the start pose after each (:mod:`lfd_nodes.teachers.pouring`).
   An execution is one episode because the drinks are one continuous run of
   the rig: the content a drink starts from is what the previous drinks
   left, out of the physics, not out of a plan; the learner cuts the drinks
   out of the joint trajectory (the arm at rest at the start pose between
   them), robot data only.
3. Splits in the metadata (:func:`dataset_plan`): execution 0 and 1 are
   ``train`` (the HMM trains on both), execution 2 is ``query`` (held out);
   the PHMM trains on execution 0 alone, as the thesis did (its
   ``lfd_demo`` ``task_parameter`` is ``{"execution": 0, "phmm": true}``;
   every bag carries its ``execution``). Every execution is a careful
   person (:data:`PROFILES`), each its own seeded draw.
4. A summary from the bags' ground truth (``task/volumes``, what the
   evaluation may read): ml per drink, spill, messages, losses.

Exits non-zero when a message is lost, a lockstep episode was
non-deterministic or an execution did not serve its drinks.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from lfd_nodes.launch import ROOT, LaunchError

EXECUTIONS = 3            # thesis §4.4.2.1: "three complete executions"
DRINKS = 4                # thesis §4.4.2.1: "serving four drinks consecutively"
TIME_CAP_S = 90.0         # s of sim time per execution (a careful execution takes 55-65 s)
# The thesis had one teacher pouring carefully; three careful people (each
# execution its own seeded draw of delays, speeds, flows and idea of
# "100 ml") keep the human variability without the brisk/novice outliers
# (measured in-process, 3 seeds each: careful 92.5-105.0 ml, brisk 82.6-108.2,
# novice 85.2-112.9; see docs/pouring.md).
PROFILES = ("careful", "careful", "careful")
PHMM_EXECUTION = 0        # the single execution the PHMM trains on


def dataset_plan(executions: int = EXECUTIONS):
    """Initial conditions, splits and episode extras of the dataset, in order:
    every execution from the full bottle; the last one ``query``, the others
    ``train``; ``task_parameter.execution`` = its number, ``phmm`` true for
    :data:`PHMM_EXECUTION`."""
    if executions < 2:
        raise ValueError(f"executions must be >= 2 (train + query), got {executions}")
    ics, splits, extras = [], [], []
    for i in range(executions):
        ics.append({"fill_ml": 1000.0})
        splits.append("query" if i == executions - 1 else "train")
        extras.append({"operator_profile": PROFILES[i % len(PROFILES)],
                       "task_parameter": {"execution": i, "phmm": i == PHMM_EXECUTION}})
    return ics, splits, extras


def drinks_from_bag(path, *, rest_s: float = 0.3) -> dict:
    """Ground-truth ml per drink of one bag (evaluation only: reads ``task/volumes``).

    A drink is what the glass gained between two rests of the arm at its
    start pose (:func:`lfd_nodes.jobs.learn_pouring.segment_drinks` on the
    joint states), read at the rests."""
    from lfd_nodes.bag.reader import open_bag, read_joint_states
    from lfd_nodes.jobs.learn_pouring import segment_drinks

    bag = open_bag(path)
    joints = next(t for t in bag.topics if t.endswith("/joint_states"))
    stamps, _, pos, _, _ = read_joint_states(bag, joints)
    vt, vol = [], []
    topic = next(t for t in bag.topics if t.endswith("task/volumes"))
    for m in bag.decoded(topics=[topic]):
        msg = m.data
        vt.append(msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec)
        vol.append((msg.point.x, msg.point.y, msg.point.z))
    vt, vol = np.asarray(vt), np.asarray(vol)
    segments = segment_drinks(pos, stamps_ns=stamps)
    glass = lambda ns: float(np.interp(ns, vt, vol[:, 1]))  # noqa: E731
    bounds = [stamps[0]] + [stamps[min(b, len(stamps) - 1)] for _, b in segments]
    ml = [glass(b) - glass(a) for a, b in zip(bounds[:-1], bounds[1:])]
    return {"drinks_ml": [round(x, 2) for x in ml], "bottle_ml_end": round(float(vol[-1, 0]), 2),
            "glass_ml_end": round(float(vol[-1, 1]), 2)}


def ensure_calibration(rig: str = "pouring") -> Path:
    from lfd_nodes.jobs.ball_in_box import ensure_calibration as ensure
    return ensure(rig)


def main(argv=None) -> int:
    import os

    from lfd_nodes.jobs.cli import count, dataset_name, folder_to_write, positive_float, recording_only
    from lfd_nodes.jobs.record import record
    from lfd_nodes.launch import domain_id_from_env

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--name", type=dataset_name, default=time.strftime("%Y%m%d-%H%M%S"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--executions", type=count(2), default=None, help=f"default {EXECUTIONS} (train + query)")
    ap.add_argument("--drinks", type=count(1), default=None, help=f"default {DRINKS}")
    ap.add_argument("--duration", type=positive_float, default=None,
                    help=f"cap of one execution, s of sim time (default {TIME_CAP_S:g})")
    ap.add_argument("--out-root", type=folder_to_write, default=ROOT / "data" / "pouring")
    ap.add_argument("--reuse", action="store_true", help="use the bags already in data/pouring/<name>")
    ap.add_argument("--record-only", action="store_true")
    ap.add_argument("--results", type=folder_to_write, default=ROOT / "results" / "pouring")
    ap.add_argument("--parallel", type=count(1), default=2, help="trial graphs at once")
    a = ap.parse_args(argv)
    # (--seed too, but the docs' commands give it with --reuse)
    recording_only(ap, a, {"executions": EXECUTIONS, "drinks": DRINKS, "duration": TIME_CAP_S})
    if a.reuse and a.record_only:
        ap.error("--record-only with --reuse leaves nothing to do (no recording, no evaluation)")
    out = a.out_root / a.name
    try:
        domain_id_from_env(os.environ)
    except LaunchError as e:
        print(f"pouring: {e}", file=sys.stderr)
        return 2
    if a.reuse:
        if not list(out.glob("*.mcap")):
            # (it used to record a new dataset there instead: 15 minutes for a mistyped --name)
            print(f"pouring: --reuse: no bags in {out}", file=sys.stderr)
            return 1
        print(f"reusing the dataset {out} ({len(list(out.glob('*.mcap')))} bags)", flush=True)
        return _evaluate(out, a)
    try:
        ensure_calibration()
        ics, splits, extras = dataset_plan(a.executions)
        print(f"recording {len(ics)} pouring executions of {a.drinks} drinks (lockstep, seed "
              f"{a.seed}, cap {a.duration:.0f} s) into {out}", flush=True)
        s = record("pouring", out, episodes=len(ics), seed=a.seed, pacing="lockstep",
                   duration_s=a.duration, initial_conditions=ics, splits=splits,
                   extra_sim={"episode_extras": json.dumps(extras)},
                   extra_teacher={"drinks": a.drinks})
    except (LaunchError, ValueError) as e:
        print(f"pouring: {e}", file=sys.stderr)
        return 1
    executions = []
    for path in sorted(out.glob("*.mcap")):
        d = drinks_from_bag(path)
        executions.append({"bag": path.name, **d})
        print(f"  {path.name}: drinks {d['drinks_ml']} ml, left in the bottle {d['bottle_ml_end']} ml")
    s["executions"] = executions
    s["splits"] = splits
    s["phmm_execution"] = PHMM_EXECUTION
    all_ml = [x for e in executions for x in e["drinks_ml"]]
    if all_ml:
        s["drink_ml"] = {"mean": round(float(np.mean(all_ml)), 2), "std": round(float(np.std(all_ml)), 2),
                         "min": round(float(np.min(all_ml)), 2), "max": round(float(np.max(all_ml)), 2)}
    (out / "summary.json").write_text(json.dumps(s, indent=2))
    print(f"summary: {s['demos']} executions, drinks {s.get('drink_ml')}, {s['messages']} messages, "
          f"{s['losses']} lost, real-time factor {s['real_time_factor']}")
    for p in s["problems"]:
        print(f"problem: {p}", file=sys.stderr)
    short = [e["bag"] for e in executions if len(e["drinks_ml"]) != a.drinks]
    for b in short:
        print(f"problem: {b} did not serve {a.drinks} drinks", file=sys.stderr)
    ok = not s["problems"] and s["losses"] == 0 and not short
    if not ok or a.record_only:
        return 0 if ok else 1
    return _evaluate(out, a)


def _evaluate(dataset: Path, a) -> int:
    from lfd_nodes.bag.errors import BagError
    from lfd_nodes.jobs.evaluate_pouring import run_evaluation

    try:
        s = run_evaluation(dataset, a.results, parallel=a.parallel,
                           command="scripts/lfd.sh pouring " + " ".join(sys.argv[1:]))
    except (BagError, LaunchError, ValueError) as e:     # a bad dataset or model, named (LearningError too)
        print(f"pouring: {e}", file=sys.stderr)
        return 1
    for r in s["targets"]:
        print(f"  {r['what']} | {r['target']} | {r['value']} | {'met' if r['met'] else 'MISSED'}")
    return 0


if __name__ == "__main__":
    from lfd_nodes.jobs.cli import exit_code

    sys.exit(exit_code(main, "pouring"))

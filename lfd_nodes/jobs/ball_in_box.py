"""The ball-in-box job (thesis §1.4.1, §4.3.3.1): calibrate, record the dataset.

``python -m lfd_nodes.jobs.ball_in_box [--name NAME] [--seed S] [--demos-per-position 4]``
(what ``scripts/lfd.sh ball_in_box`` runs).

1. Tool calibration of the empty container (:mod:`lfd_nodes.jobs.calibrate`)
   unless ``data/calibration/ball_in_box.json`` exists.
2. The dataset, in lockstep, seeded: the ten predefined initial positions
   (thesis Fig. 1.4) × 4 demonstrations (§4.3.3.1), into
   ``data/ball_in_box/<name>/``; one demonstration per position is held out
   as query data (split ``query``), as the thesis did; the operator profiles
   are cycled so the people differ between demonstrations.
3. A summary: demos, successes (the ball leaves through the hole within the
   time cap), durations, messages, losses, and the aliasing statistic
   (:mod:`lfd_nodes.eval.aliasing`) measured from the dataset alone.

Exits non-zero when a demonstration fails, a message is lost, or a lockstep
episode was non-deterministic: the dataset must be complete.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from lfd_nodes.eval import aliasing
from lfd_nodes.launch import ROOT, LaunchError

TIME_CAP_S = 40.0          # a demonstration that has not got the ball out by then failed
N_POSITIONS = 10
PROFILES = ("careful", "brisk", "novice")
ALIASING_RATE_HZ = aliasing.DEFAULT_RATE_HZ    # the learner's default rate (lfd_nodes.jobs.learn)


def dataset_plan(demos_per_position: int = 4):
    """Initial conditions, splits and operator profiles of the dataset, in order.

    Demonstration i starts from position ``i % 10 + 1``; its repetition
    ``i // 10``; the last repetition of each position is held out (query)
    when there are at least two.
    """
    ics, splits, extras = [], [], []
    for i in range(N_POSITIONS * demos_per_position):
        rep = i // N_POSITIONS
        ics.append({"position": i % N_POSITIONS + 1})
        held_out = demos_per_position > 1 and rep == demos_per_position - 1
        splits.append("query" if held_out else "train")
        extras.append({"operator_profile": PROFILES[i % len(PROFILES)]})
    return ics, splits, extras


def ensure_calibration(rig: str = "ball_in_box") -> Path:
    from lfd_nodes.signal.ft_filter_core import calibration_path

    path = calibration_path(rig)
    if not path.exists():
        from lfd_nodes.jobs import calibrate

        print(f"calibrating the tool of {rig} (empty container) -> {path}", flush=True)
        rc = calibrate.main(["--rig", rig, "--out", str(path)])
        if rc not in (0, None):
            raise LaunchError(f"tool calibration failed (exit {rc})")
    return path


def dataset_statistics(folder: Path) -> dict:
    """Successes, durations and the aliasing statistic, from the bags alone."""
    from lfd_nodes.bag.reader import open_bag
    from lfd_nodes.eval.aliasing import dataset_aliasing

    outcomes, durations = [], []
    for path in sorted(folder.glob("*.mcap")):
        meta = open_bag(path).metadata.get("lfd_demo", {})
        outcomes.append(meta.get("outcome", ""))
        durations.append((int(meta.get("end_ns", 0)) - int(meta.get("start_ns", 0))) * 1e-9)
    alias, = dataset_aliasing(folder, rate_hz=ALIASING_RATE_HZ)
    d = np.asarray(durations)
    return {
        "successes": int(sum(o == "success" for o in outcomes)),
        "demos": len(outcomes),
        "duration_s": {"median": round(float(np.median(d)), 3), "min": round(float(d.min()), 3),
                       "max": round(float(d.max()), 3)} if d.size else {},
        "time_cap_s": TIME_CAP_S,
        "aliasing": {**alias.as_dict(), "columns": ["Tx", "Ty"], "sigma": alias.radius / 2.0,
                     "rate_hz": ALIASING_RATE_HZ},
    }


def main(argv=None) -> int:
    import os
    import shlex

    from lfd_nodes.jobs import evaluate_ball_in_box
    from lfd_nodes.jobs.cli import (ArgumentsError, CheckingParser, count, dataset_name, folder_to_write,
                                    recording_only)
    from lfd_nodes.jobs.record import record
    from lfd_nodes.launch import domain_id_from_env

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--name", type=dataset_name, default=time.strftime("%Y%m%d-%H%M%S"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--demos-per-position", type=count(1), default=None, help="default 4")
    ap.add_argument("--out-root", type=folder_to_write, default=ROOT / "data" / "ball_in_box")
    ap.add_argument("--reuse", action="store_true",
                    help="use the dataset already in data/ball_in_box/<name> instead of recording")
    ap.add_argument("--record-only", action="store_true", help="stop after the dataset")
    ap.add_argument("--results", type=folder_to_write, default=ROOT / "results" / "ball_in_box")
    ap.add_argument("--eval-args", default="", help="extra options for lfd_nodes.jobs.evaluate_ball_in_box, quoted")
    a = ap.parse_args(argv)
    recording_only(ap, a, {"demos_per_position": 4})   # (--seed too, but the docs' commands give it)
    out = a.out_root / a.name
    if a.record_only and a.eval_args:
        ap.error("--eval-args has no effect with --record-only (there is no evaluation)")
    try:
        eval_args = shlex.split(a.eval_args)
    except ValueError as e:
        ap.error(f"argument --eval-args: {e}")
    # The evaluation's options are checked now, not after the hour of recording before it.
    try:
        ea = evaluate_ball_in_box.build_parser(CheckingParser).parse_args(
            [str(out), "--results", str(a.results), *eval_args])
        evaluate_ball_in_box.check_args(ea)
    except (ArgumentsError, ValueError) as e:
        ap.error(f"argument --eval-args {a.eval_args!r}: {e}")
    try:
        domain_id_from_env(os.environ)
        if a.reuse and not sorted(out.glob("*.mcap")):
            raise LaunchError(f"--reuse: no bags in {out}")
        ensure_calibration()
        if a.reuse:
            print(f"reusing the dataset in {out}", flush=True)
            s = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {
                "demos": len(sorted(out.glob("*.mcap"))), "messages": 0, "losses": 0,
                "real_time_factor": None, "problems": []}
        else:
            ics, splits, extras = dataset_plan(a.demos_per_position)
            print(f"recording {len(ics)} ball-in-box demonstrations (lockstep, seed {a.seed}, "
                  f"cap {TIME_CAP_S:.0f} s) into {out}", flush=True)
            s = record("ball_in_box", out, episodes=len(ics), seed=a.seed, pacing="lockstep",
                       duration_s=TIME_CAP_S, initial_conditions=ics, splits=splits,
                       extra_sim={"episode_extras": json.dumps(extras)})
    except LaunchError as e:
        print(f"ball_in_box: {e}", file=sys.stderr)
        return 1
    stats = dataset_statistics(out)
    s.update(stats)
    (out / "summary.json").write_text(json.dumps(s, indent=2))
    al = stats["aliasing"]
    print(f"summary: {s['demos']} demos, {stats['successes']} successes "
          f"(ball out within {TIME_CAP_S:.0f} s), duration median {stats['duration_s'].get('median')} s "
          f"[{stats['duration_s'].get('min')}, {stats['duration_s'].get('max')}], "
          f"{s['messages']} messages, {s['losses']} lost, real-time factor {s['real_time_factor']}")
    print(f"aliasing: {al['fraction']:.3f} of {al['n_pairs']} pairs from different demonstrations "
          f"with |dTx|,|dTy| < 2 sigma ({al['radius']:.4f} N m) have commands differing by more "
          f"than {al['delta']} rad/s (random pairs of different demonstrations: "
          f"{al['baseline_fraction']:.3f})")
    for p in s["problems"]:
        print(f"problem: {p}", file=sys.stderr)
    ok = not s["problems"] and s["losses"] == 0 and stats["successes"] == stats["demos"]
    if not ok or a.record_only:
        return 0 if ok else 1
    print(f"learning and evaluating on {out} -> {a.results}", flush=True)
    rc = evaluate_ball_in_box.main([str(out), "--results", str(a.results), *eval_args])
    return rc or 0


if __name__ == "__main__":
    from lfd_nodes.jobs.cli import exit_code

    sys.exit(exit_code(main, "ball_in_box"))

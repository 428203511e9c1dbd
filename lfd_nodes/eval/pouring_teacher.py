"""The scripted pourer's own per-drink spread, in one process (fast; no ROS).

``python -m lfd_nodes.eval.pouring_teacher [--profiles careful,brisk,novice] [--seeds 0-2]``

For each profile and seed one complete execution (four drinks from the full
1 l bottle) through :func:`lfd_nodes.teachers.pouring.run_pouring_execution`
on unit 1 of the rig; prints ml per drink, the spill and the execution's
length, then mean, std and range over every drink. This is how the person
was tuned before the dataset was recorded through the graph
(docs/pouring.md, "The person").
"""
from __future__ import annotations

import argparse
import sys

import numpy as np


def _seeds(text: str) -> list:
    if "-" in text:
        a, b = (int(x) for x in text.split("-"))
        return list(range(a, b + 1))
    return [int(x) for x in text.split(",")]


def main(argv=None) -> int:
    from lfd_nodes.sim import make_rig
    from lfd_nodes.sim.kinematics import ArmKinematics
    from lfd_nodes.teachers.pouring import PouringOperator, run_pouring_execution

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--profiles", default="careful")
    ap.add_argument("--seeds", default="0-2")
    ap.add_argument("--bottle", default="1l")
    a = ap.parse_args(argv)
    kin = ArmKinematics()
    every = {}
    for prof in a.profiles.split(","):
        for seed in _seeds(a.seeds):
            rig = make_rig("pouring", unit_seed=1, bottle=a.bottle)
            r = run_pouring_execution(rig, PouringOperator(kin, profile=prof), None, seed, time_cap=100.0)
            every.setdefault(prof, []).extend(r.drinks_ml)
            print(f"{prof} seed {seed}: {[round(x, 1) for x in r.drinks_ml]} ml, spilled {r.spilled_ml:.1f} ml, "
                  f"{r.duration:.1f} s", flush=True)
    for prof, ml in every.items():
        x = np.asarray(ml)
        print(f"{prof}: {x.size} drinks, mean {x.mean():.1f}, std {x.std():.1f}, range {x.min():.1f}-{x.max():.1f} ml")
    return 0


if __name__ == "__main__":
    sys.exit(main())

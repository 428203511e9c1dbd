"""How often a ball-in-box trial's ball passed over the hole and came back before it went out.

``.venv/bin/python bench/diag_ball_in_box_overshoot.py results/ball_in_box/trials/<method>``

Reads each trial bag's ``task/ball_in_box`` (the rig's ground truth of the ball in the
floor-centred box frame, for evaluation only) and counts the passes over the hole: the ball
against the hole wall entering the hole's span from one side and leaving it on the other
without going out (:func:`lfd_nodes.eval.trials.passes_over_the_hole`, which the evaluation's
outcomes also count) — the "surpassing" of thesis §4.3.3.2. Prints how many successes needed at least one such pass, and
each failed trial's count.
"""
import glob
import sys

import numpy as np

from lfd_nodes.bag import open_bag
from lfd_nodes.eval.trials import passes_over_the_hole


def main(folder) -> int:
    res = []  # (bag, outcome, passes over the hole)
    for path in sorted(glob.glob(f"{folder}/trial_*.mcap")):
        bag = open_bag(path)
        uv = np.array([(m.data.point.x, m.data.point.y) for m in bag.decoded(["/task/ball_in_box"])])
        outcome = bag.metadata.get("lfd_demo", {}).get("outcome")
        res.append((path.split("/")[-1], outcome, passes_over_the_hole(uv) if len(uv) else 0))
    ok = [r for r in res if r[1] == "success"]
    print(len(res), "trials;", sum(1 for r in ok if r[2] > 0), "successes after passing the hole at least once;",
          [r for r in ok if r[2] > 0][:10])
    print("timeouts", [r for r in res if r[1] != "success"])
    print("outcomes", {o: sum(1 for r in res if r[1] == o) for o in set(r[1] for r in res)})
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))

"""Why EM with the thesis's 5 components does not find ONE compliant component on our table data.

A diagnostic (issue 7, session 6; ``lfd_nodes/jobs/learn_table.py`` notes,
step 3). From a learned 6-component model (two compliant behaviours + four
legs) it labels every training sample by its largest influence, merges the
two compliant labels into one and runs EM with 5 components from there
(``ParametricGMM._em``, the fit's own EM); it prints that solution's mean
log-likelihood next to the best of ``--n-init`` k-means-initialised 5-component
fits (what ``learn_table --components 5`` does), and for both which of the
6-component labels each 5-component component took over. If the merged-
compliant solution's likelihood is far below the best one, no initialisation
rule would make EM keep it: the data, not the init, split the compliant phase.
It measures the case without a wrench floor (reg_covar 1e-5, as until session 20);
make its input with ``python -m lfd_nodes.jobs.learn_table --dataset DIR --out DIR
--components 6 --wrench-floor 0 --n-init 3``. The learner's default since then (5
components, a 0.2 N·m floor on the wrench features) is explained in learn_table's notes, step 3.

    .venv/bin/python bench/diag_table_components.py models/table_assembly/s5/full.npz data/table_assembly/s5
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lfd_nodes.control.impedance_policy import model_columns  # noqa: E402
from lfd_nodes.jobs.learn_table import DEFAULT_RATE_HZ, load_table_dataset  # noqa: E402
from lfd_nodes.learning.model_io import load_model  # noqa: E402
from lfd_nodes.learning.pgmm import ParametricGMM, project_to_frames  # noqa: E402
from lfd_nodes.learning.stiffness import split_compliant  # noqa: E402


def owners(h, labels, k_old):
    return {k: np.bincount(h[labels == k].argmax(axis=1), minlength=h.shape[1]).tolist() for k in range(k_old)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model", type=Path, help="a 6-component full model (learn_table's default)")
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--n-init", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    model = load_model(a.model)
    data = load_table_dataset(a.dataset, rate_hz=DEFAULT_RATE_HZ)
    X = model_columns(data.x, data.wrench, model.selected)
    A, b = model.frames_for(data.leg if "leg" in model.frames else None, n=len(X))
    k_old = model.n_components
    labels = model.pgmm.predict_proba(X, A, b).argmax(axis=1)
    soft = split_compliant(model.stiffness)
    if len(soft) != 2:
        print(f"the model has {len(soft)} compliant components ({soft}), not 2: nothing to merge", file=sys.stderr)
        return 1
    keep = [k for k in range(k_old) if k not in soft[1:]]              # soft[1] merges into soft[0]
    merged = np.where(labels == soft[1], soft[0], labels)
    new = np.searchsorted(keep, merged)
    k = len(keep)
    resp = np.zeros((len(X), k))
    resp[np.arange(len(X)), new] = 1.0
    g = ParametricGMM(n_components=k, reg_covar=1e-5, max_iter=200)
    w, mu, cov, hist, conv, it = g._em(X, A, b, project_to_frames(X, A, b), resp)
    g.weights_, g.means_, g.covars_ = w, mu, cov
    print(f"{a.model.name}: {k_old} components, mean log-likelihood {model.pgmm.lower_bound_:.3f}; "
          f"compliant {soft}")
    print(f"{k} components from the two compliant ones merged: mean log-likelihood {hist[-1]:.3f} "
          f"({it} iterations); old label -> new owners {owners(g.predict_proba(X, A, b), labels, k_old)}")
    best = ParametricGMM(n_components=k, reg_covar=1e-5, max_iter=200, n_init=a.n_init,
                         random_state=a.seed).fit(X, A, b)
    print(f"{k} components, best of {a.n_init} k-means inits: mean log-likelihood {best.lower_bound_:.3f}; "
          f"old label -> new owners {owners(best.predict_proba(X, A, b), labels, k_old)}")
    # per compliant behaviour, how sharp its wrench features are (std in the robot frame)
    for s in soft:
        sel = labels == s
        print(f"  behaviour of component {s}: {sel.sum()} samples, wrench feature std "
              f"{np.round(X[sel, 3:].std(axis=0), 4).tolist()} N·m, position std {np.round(X[sel, :3].std(axis=0), 4).tolist()} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())

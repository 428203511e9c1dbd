"""Would a novelty guard keep the table-assembly robot compliant in the unseen situations?

A diagnostic, not part of the controller (issue 7, session 5;
docs/results_table_assembly.md). For one learned ``ImpedanceModel`` it measures,
per component, the product-Gaussian Mahalanobis distance d² (Eq. (5.1)
product of the frames' Gaussians) of the training samples that component
owns (h > 0.5), and takes its 99.9th percentile as that component's
threshold. Then, for every trial bag of the model, over the window that
matters (assembly: the leg captured and not yet home; unseen situations:
person 1 pushing the leg, as ``eval/table_assembly.trial_metrics`` defines
it), it prints the share of samples (every 20 ms) whose winning component
(largest h, Eq. (5.2)) lies within its threshold, and the median d² /
threshold. A guard "compliant when the winner is beyond its threshold"
helps only if the unseen windows are beyond and the screwing windows
within.

    .venv/bin/python bench/diag_table_novelty.py models/table_assembly/s5/full.npz \\
        data/table_assembly/s5 results/table_assembly/trials/full

Second, for models with a leg frame, what the controller's leg-frame gate
does (:meth:`lfd_nodes.control.impedance_policy.ImpedanceModel.influences`,
session 6): per trial, the winning component's leg-frame d² over the window
(median, max) and the share of Eq. (5.2)'s influence the gate removes,
inside the window and outside it (``--leg-gate``, default the controller's).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lfd_nodes.control.impedance_policy import DEFAULT_LEG_GATE, leg_gate_d2, model_columns  # noqa: E402
from lfd_nodes.eval.table_assembly import leg_pushed, read_trial  # noqa: E402
from lfd_nodes.jobs.learn_table import DEFAULT_RATE_HZ, load_table_dataset  # noqa: E402
from lfd_nodes.learning.model_io import load_model  # noqa: E402


def product_d2(model, X, leg):
    """(N, K) d² of each row of X to each component's product Gaussian at the rows' frames."""
    A, b = model.frames_for(leg if "leg" in model.frames else None, n=len(X))
    mu, S = model.pgmm.product(A, b)
    d = X[:, None, :] - mu
    return np.einsum("nki,nkij,nkj->nk", d, np.linalg.inv(S), d)


def thresholds(model, dataset, percentile=99.9):
    data = load_table_dataset(dataset, rate_hz=DEFAULT_RATE_HZ)
    X = model_columns(data.x, data.wrench, model.selected)
    A, b = model.frames_for(data.leg if "leg" in model.frames else None, n=len(X))
    h = model.pgmm.predict_proba(X, A, b)
    d2 = product_d2(model, X, data.leg)
    out = np.full(h.shape[1], np.inf)
    for k in range(h.shape[1]):
        own = h[:, k] > 0.5
        if own.any():
            out[k] = np.percentile(d2[own, k], percentile)
    return out


def trial_window(trial, idx):
    if trial["scenario"] == "assemble":
        return (trial["thread"][idx] >= 0) & (trial["turns"][idx] < 2.9)
    return leg_pushed(trial)[idx]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model", type=Path)
    ap.add_argument("dataset", type=Path)
    ap.add_argument("trials", type=Path)
    ap.add_argument("--percentile", type=float, default=99.9)
    ap.add_argument("--leg-gate", type=float, default=DEFAULT_LEG_GATE)
    a = ap.parse_args(argv)
    model = load_model(a.model)
    thr = thresholds(model, a.dataset, a.percentile)
    print(f"{a.model.name}: {a.percentile}th percentile of d² per component: {np.round(thr, 1).tolist()}")
    bags = sorted(a.trials.glob("trial_*.mcap"))
    if not bags:
        print(f"no trial bags in {a.trials}", file=sys.stderr)
        return 1
    for bag in bags:
        tr = read_trial(bag)
        idx = np.arange(0, len(tr["t_ns"]), 20)
        j = np.searchsorted(tr["leg_t"], tr["t_ns"][idx]).clip(0, max(0, len(tr["leg_t"]) - 1))
        leg = tr["leg"][j] if len(tr["leg_t"]) else None
        X = model_columns(tr["x"][idx], tr["wrench"][idx], model.selected)
        A, b = model.frames_for(leg if "leg" in model.frames else None, n=len(idx))
        h52 = model.pgmm.predict_proba(X, A, b)
        top = h52.argmax(axis=1)
        d2 = product_d2(model, X, leg)[np.arange(len(idx)), top]
        win = trial_window(tr, idx)
        if not win.any():
            print(f"{bag.name} {tr['scenario']:8s} (no window)")
            continue
        ratio = d2[win] / thr[top[win]]
        line = (f"{bag.name} {tr['scenario']:8s} within the threshold {np.mean(ratio <= 1.0):.3f} of the window, "
                f"median d²/threshold {np.median(ratio):.2f}")
        if "leg" in model.frames:
            dl = model.leg_frame_d2(tr["x"][idx], leg)
            gated = (h52 * (dl > leg_gate_d2(a.leg_gate))).sum(axis=1)
            wl = dl[np.arange(len(idx)), top][win]
            line += (f" | winner's leg-frame d² median {np.median(wl):.1f} max {wl.max():.1f}; influence gated "
                     f"in the window {gated[win].mean():.3f}, outside {gated[~win].mean() if (~win).any() else 0:.3f}")
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())

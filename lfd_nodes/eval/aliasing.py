"""Perceptual aliasing measured from a dataset alone, with no model (issue 3).

The thesis motivates the HMM (§4.2.2) by *perceptual aliasing*: the same
sensed wrench calls for different actions at different phases of the task.
This module measures it from the demonstrations themselves:

    among pairs of samples from *different* demonstrations whose compensated
    wrench, on the components that locate the ball, differs by less than
    ``2 σ`` of the sensor noise (per component), the fraction whose commanded
    joint velocities differ by more than ``δ`` (Euclidean norm, rad/s).

Choices, stated once:

- the components that locate the ball are the torques ``Tx`` and ``Ty`` in
  base-aligned axes (the ball's weight acting at its position on the floor
  gives a moment about the sensor's horizontal axes; ``Fz`` does not move
  with the position), the default ``columns=(3, 4)``;
- ``σ`` is the raw sensor's torque noise (one resolution count of the
  Mini45-like spec, :class:`lfd_nodes.sim.ft_sensor.FTSensorSpec`): a
  stricter test than the filtered signal's own noise;
- ``δ`` defaults to 0.05 rad/s: a fifth of a typical teleoperated wrist
  speed, well above the commands' tremor;
- pairs are found with a k-d tree in the Chebyshev metric, so "differs by
  less than 2σ" means every listed component does; at most ``max_pairs``
  pairs are kept (a seeded subsample) to bound memory;
- the same fraction over random pairs from different demonstrations is
  reported beside it (``baseline_fraction``): where the two are close, the
  listed inputs say little about the action at all, and a policy of those
  inputs alone has little to work with — a history (the HMM's state) must
  carry the rest.

From the shell, on a dataset folder (every split, resampled to ``--rate``)::

    .venv/bin/python -m lfd_nodes.eval.aliasing data/ball_in_box/g0 --rate 50 --delta 0.05 0.2 0.5
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class AliasingResult:
    fraction: float      # of close-input pairs whose outputs differ by more than delta
    n_pairs: int         # close-input pairs from different demonstrations
    n_aliased: int
    radius: float        # 2 sigma, in the units of the columns
    delta: float         # rad/s
    baseline_fraction: float = float("nan")  # the same over random pairs of different demos

    def as_dict(self) -> dict:
        return {"fraction": self.fraction, "n_pairs": self.n_pairs, "n_aliased": self.n_aliased,
                "radius": self.radius, "delta": self.delta,
                "baseline_fraction": self.baseline_fraction}


def aliasing_statistic(inputs, outputs, lengths, *, sigma: float, columns=(3, 4),
                       delta: float = 0.05, max_pairs: int = 2_000_000,
                       seed: int = 0) -> AliasingResult:
    """Fraction of aliased pairs (see the module docstring).

    Parameters
    ----------
    inputs : (N, 6) compensated wrench samples (stacked demonstrations).
    outputs : (N, J) commanded joint velocities, rad/s.
    lengths : (M,) samples per demonstration, summing to N.
    sigma : noise standard deviation of the listed input columns.
    """
    X = np.asarray(inputs, dtype=float)[:, list(columns)]
    Y = np.asarray(outputs, dtype=float)
    lengths = np.asarray(lengths, dtype=int)
    if X.shape[0] != Y.shape[0] or lengths.sum() != X.shape[0]:
        raise ValueError(f"inputs ({X.shape[0]}), outputs ({Y.shape[0]}) and sum(lengths) "
                         f"({lengths.sum()}) disagree")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Y))):
        raise ValueError("aliasing_statistic: non-finite samples")
    demo = np.repeat(np.arange(lengths.size), lengths)
    radius = 2.0 * float(sigma)
    pairs = cKDTree(X).query_pairs(radius, p=np.inf, output_type="ndarray")
    pairs = pairs[demo[pairs[:, 0]] != demo[pairs[:, 1]]]
    if len(pairs) > max_pairs:
        keep = np.random.default_rng(seed + 1).choice(len(pairs), max_pairs, replace=False)
        pairs = pairs[keep]
    rng = np.random.default_rng(seed)
    i, j = rng.integers(0, len(Y), (2, 200_000)) if len(Y) else (np.zeros(0, int),) * 2
    other = demo[i] != demo[j]
    rand = np.linalg.norm(Y[i[other]] - Y[j[other]], axis=1)
    baseline = float(np.mean(rand > delta)) if rand.size else float("nan")
    if len(pairs) == 0:
        return AliasingResult(0.0, 0, 0, radius, delta, baseline)
    diff = np.linalg.norm(Y[pairs[:, 0]] - Y[pairs[:, 1]], axis=1)
    n_aliased = int(np.count_nonzero(diff > delta))
    return AliasingResult(n_aliased / len(pairs), int(len(pairs)), n_aliased, radius, delta, baseline)


#: The rate the dataset is resampled to before pairs are sought: the learner's default
#: (:mod:`lfd_nodes.jobs.learn`), so the statistic describes the data the learner sees.
DEFAULT_RATE_HZ = 50.0


def dataset_aliasing(folder, *, rate_hz: float = DEFAULT_RATE_HZ, deltas=(0.05,)) -> list:
    """:func:`aliasing_statistic` of a ball-in-box dataset folder (every split) at ``rate_hz``,
    one :class:`AliasingResult` per ``delta``, with σ the raw sensor's torque noise."""
    from lfd_nodes.bag.dataset import load_dataset
    from lfd_nodes.sim.ft_sensor import FTSensorSpec

    ds = load_dataset(folder, split=None, rate_hz=rate_hz)
    sigma = FTSensorSpec().noise_sigma[3]
    return [aliasing_statistic(ds.inputs, ds.outputs, ds.lengths, sigma=sigma, delta=d) for d in deltas]


def main(argv=None) -> int:
    from lfd_nodes.bag.errors import BagError

    ap = argparse.ArgumentParser(description="Perceptual aliasing of a ball-in-box dataset (module docstring).")
    ap.add_argument("dataset", help="folder of demonstration bags")
    ap.add_argument("--rate", type=float, default=DEFAULT_RATE_HZ, help=f"Hz (default {DEFAULT_RATE_HZ:g})")
    ap.add_argument("--delta", type=float, nargs="+", default=[0.05], help="rad/s (default 0.05)")
    a = ap.parse_args(argv)
    try:
        results = dataset_aliasing(a.dataset, rate_hz=a.rate, deltas=a.delta)
    except (BagError, ValueError) as e:
        print(f"aliasing: {e}", file=sys.stderr)
        return 1
    r0 = results[0]
    print(f"{a.dataset}: {r0.n_pairs} pairs from different demonstrations with |dTx|,|dTy| < 2 sigma "
          f"({r0.radius:.4f} N m) at {a.rate:g} Hz")
    print("delta rad/s | aliased fraction | random pairs")
    for r in results:
        print(f"{r.delta:g} | {r.fraction:.3f} | {r.baseline_fraction:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

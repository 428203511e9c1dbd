"""Prototype (not adopted): GMRa with an explicit-duration (semi-Markov) forward variable, in the
in-process ball-in-box loop.

``.venv/bin/python bench/proto_ball_in_box_hsmm.py MODEL DATASET [--durations normal|lognormal|geometric]
[--per-position 3] [--random 20] [--overshoot 6] [--trace I] [--jobs 2]``

Why: docs/ball_in_box_learning.md §9 put the HMM + GMRa failures from trained starts down to the
limitation thesis §7.2 names — an HMM fixes a state's duration only through its self-transition —
whose remedy there, a hidden semi-Markov model with explicit state durations, is future work. This
script builds that remedy for the online forward variable and measures whether it changes the trials.

The forward variable runs over (state i, time in state tau = 1..D) — the expanded-state form of an
explicit-duration HMM (Yu 2010, "Hidden semi-Markov models", §2; Calinon et al. 2011 use the same
model for reproduction). One step at input x_t:

- leaving: ``e_i = sum_tau alpha(i, tau) z_i(tau)``, with the hazard ``z_i(tau) = P(d = tau | d >= tau)``
  of state i's duration distribution (1 at tau = D);
- staying: ``alpha(i, tau + 1) <- alpha(i, tau) (1 - z_i(tau))``;
- entering: ``alpha(j, 1) <- sum_i e_i a'_ij``, a' = the HMM's transitions without self-transitions,
  rows renormalised, floored as GMRa floors its transitions (``min_transition``);
- the input likelihood ``N(x_t; mu_i^I, Sigma_i^II)`` multiplies every (i, tau), then normalise;
  ``h_i = sum_tau alpha(i, tau)`` weights Eq. (4.11) exactly as in :class:`lfd_nodes.learning.gmr.GMRa`.

Durations: per state, the lengths of its runs in the Viterbi path of the model's own training data
(:func:`lfd_nodes.jobs.learn.load_training_data` with the model header's settings); ``normal``
(Calinon's choice; the spread floored at 30 % of the mean, so a state seen in one run is not a
spike), ``lognormal``, or ``geometric`` (the HMM's own self-transition: the check that the expanded
filter reduces to GMRa — ``--self-check`` compares the two step by step on 500 random inputs, with no
transition floor).

Prints the trial outcomes like ``bench/offline_ball_in_box.py`` (same starts, seeds and loop), and
with ``--trace I`` the two likeliest states every 0.2 s of trial I.
"""
import argparse
import sys
from multiprocessing import Pool
from pathlib import Path

import numpy as np
from scipy import stats

from lfd_nodes.control.gmra_policy import GMRaPolicy
from lfd_nodes.eval.offline import run_offline
from lfd_nodes.eval.trials import evaluation_starts
from lfd_nodes.jobs.evaluate_ball_in_box import TRIAL_SEED
from lfd_nodes.jobs.learn import load_training_data, model_columns, training_settings
from lfd_nodes.launch import ROOT
from lfd_nodes.learning.gmr import GMRa
from lfd_nodes.learning.model_io import load_model
from lfd_nodes.sim.arm import ArmParams

CALIBRATION = ROOT / "data" / "calibration" / "ball_in_box.json"


def state_runs(model, dataset):
    """Per state, the lengths (learning periods) of its runs in the Viterbi path of the training split."""
    header = model.header_extra_
    data = load_training_data(dataset, split="train", rig=header["rig"], **training_settings(header))
    scaling = header["scaling"]
    z = (model_columns(data, header["features"]["selected_indices"]) - np.asarray(scaling["mean"])) \
        / np.asarray(scaling["scale"])
    _, path = model.decode(z, data.lengths)
    runs = [[] for _ in range(model.n_states)]
    start = 0
    for n in data.lengths:
        p = path[start:start + n]
        start += n
        edges = np.flatnonzero(np.diff(p)) + 1
        bounds = np.concatenate([[0], edges, [n]])
        for a, b in zip(bounds[:-1], bounds[1:]):
            runs[int(p[a])].append(int(b - a))
    return runs


def hazards(runs, self_transition, kind, *, spread_floor=0.3):
    """(K, D) hazard ``P(d = tau | d >= tau)``, tau = 1..D, 1 in the last column."""
    k = len(runs)
    if kind == "geometric":
        d_max = int(np.ceil(np.log(1e-9) / np.log(max(self_transition.max(), 1e-9)))) + 1
        z = np.repeat((1.0 - self_transition)[:, None], d_max, axis=1)
    else:
        dists = []
        for i in range(k):
            d = np.asarray(runs[i] or [1.0 / max(1e-6, 1.0 - self_transition[i])], dtype=float)
            if kind == "normal":
                dists.append(stats.norm(loc=d.mean(), scale=max(d.std(), spread_floor * d.mean())))
            else:
                ld = np.log(d)
                dists.append(stats.lognorm(s=max(ld.std(), spread_floor), scale=np.exp(ld.mean())))
        d_max = int(np.ceil(max(dist.ppf(0.9999) for dist in dists)))
        tau = np.arange(1, d_max + 1)
        z = np.empty((k, d_max))
        for i, dist in enumerate(dists):
            at_least = dist.sf(tau - 0.5)                        # P(d >= tau), d rounded to the grid
            beyond = dist.sf(tau + 0.5)
            z[i] = 1.0 - beyond / np.maximum(at_least, 1e-300)
    z[:, -1] = 1.0
    return np.clip(z, 0.0, 1.0)


class ExplicitDurationGMRa(GMRa):
    """GMRa whose forward variable carries the time spent in each state (module docstring)."""

    def __init__(self, model, in_idx, out_idx, hazard, *, min_transition=1e-4):
        super().__init__(model, in_idx, out_idx, min_transition=min_transition)
        a = np.asarray(model.transmat_, dtype=float).copy()
        np.fill_diagonal(a, 0.0)
        a /= np.maximum(a.sum(axis=1, keepdims=True), 1e-300)
        a = np.maximum(a, min_transition)
        np.fill_diagonal(a, 0.0)
        self._leave = a / a.sum(axis=1, keepdims=True)
        self._hazard = hazard
        self.reset()

    def reset(self):
        super().reset()
        self._alpha = None

    def step(self, x):
        diff, log_b = self.input_terms(x)
        b = np.exp(log_b - log_b.max())
        if self._alpha is None:
            alpha = np.zeros(self._hazard.shape)
            alpha[:, 0] = self._startprob
        else:
            prev = self._alpha
            alpha = np.zeros_like(prev)
            alpha[:, 1:] = (prev * (1.0 - self._hazard))[:, :-1]
            alpha[:, 0] = (prev * self._hazard).sum(axis=1) @ self._leave
        alpha *= b[:, None]
        alpha /= alpha.sum()
        self._alpha = alpha
        self.h = alpha.sum(axis=1)
        return self.regress(self.h, diff)


def make_policy(model_path, hazard, min_transition=1e-4):
    policy = GMRaPolicy.from_file(model_path, velocity_limits=ArmParams().velocity_limits,
                                  min_transition=min_transition)
    if hazard is not None:
        n_in, n_out = policy.spec.n_inputs, policy.spec.n_outputs
        policy._regressor = ExplicitDurationGMRa(load_model(model_path), np.arange(n_in),
                                                 np.arange(n_in, n_in + n_out), hazard,
                                                 min_transition=min_transition)
    return policy


_JOB = {}


def _trial(args):
    i, ic = args
    r = run_offline(make_policy(_JOB["model"], _JOB["hazard"]), CALIBRATION, ic, seed=TRIAL_SEED + i, cap_s=20.0)
    return i, bool(r.success), float(r.time_s)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model", type=Path)
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--durations", choices=("normal", "lognormal", "geometric"), default="normal")
    ap.add_argument("--per-position", type=int, default=3)
    ap.add_argument("--random", type=int, default=20)
    ap.add_argument("--overshoot", type=int, default=6)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--trace", type=int, default=None, help="print the forward variable of this trial")
    ap.add_argument("--self-check", action="store_true",
                    help="geometric durations against plain GMRa on the first trial, step by step")
    a = ap.parse_args(argv)
    model = load_model(a.model)
    self_transition = np.diag(np.asarray(model.transmat_, dtype=float))
    runs = state_runs(model, a.dataset)
    print("runs per state (count, median periods):",
          " ".join(f"{i}:{len(r)}/{np.median(r) if r else '-'}" for i, r in enumerate(runs)))
    ics, labels = evaluation_starts(trials_per_position=a.per_position, n_random=a.random, n_overshoot=a.overshoot)
    if a.self_check:
        hz = hazards(runs, self_transition, "geometric")
        # no transition floor here: GMRa floors the full matrix, the prototype the matrix without its diagonal
        plain, semi = make_policy(a.model, None, 0.0), make_policy(a.model, hz, 0.0)
        rng = np.random.default_rng(0)
        worst = 0.0
        for _ in range(500):
            x = rng.normal(size=plain.spec.n_inputs)
            worst = max(worst, float(np.abs(plain._regressor.step(x) - semi._regressor.step(x)).max()),
                        float(np.abs(plain._regressor.h - semi._regressor.h).max()))
        print(f"self-check, geometric durations vs GMRa over 500 random inputs: largest difference {worst:.2e}")
        return 0 if worst < 1e-6 else 1
    hz = hazards(runs, self_transition, a.durations)
    print(f"durations {a.durations}: D = {hz.shape[1]} periods")
    if a.trace is not None:
        policy = make_policy(a.model, hz)
        log = []
        step = policy._regressor.step

        def traced(x):
            y = step(x)
            log.append(np.argsort(policy._regressor.h)[::-1][:2].tolist() + [policy._regressor.h.max()])
            return y
        policy._regressor.step = traced
        r = run_offline(policy, CALIBRATION, ics[a.trace], seed=TRIAL_SEED + a.trace, cap_s=20.0, log_every=20)
        print(f"{labels[a.trace]}: {'ok' if r.success else 'X'} {r.time_s:.1f} s")
        for k in range(0, len(log), 10):
            first, second, h = log[k]
            u, v = r.ball_uv[min(k, len(r.ball_uv) - 1)][:2]
            print(f"t {k / 50:5.1f} s  state {first:2d} (h {h:.2f}), next {second:2d}  ball u {u:+.3f} v {v:+.3f}")
        return 0
    _JOB.update(model=a.model, hazard=hz)
    with Pool(a.jobs) as pool:
        res = sorted(pool.map(_trial, list(enumerate(ics))))
    groups = {"trained": "p", "random": "r", "overshoot": "o"}
    print("failed:", " ".join(f"{labels[i]}#{i}" for i, s, _ in res if not s) or "none")
    for name, prefix in groups.items():
        g = [r for r in res if labels[r[0]].startswith(prefix)]
        if g:
            t = [r[2] for r in g if r[1]]
            print(f"{name}: {sum(r[1] for r in g)}/{len(g)}, median of successes "
                  f"{np.median(t) if t else float('nan'):.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

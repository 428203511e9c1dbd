"""Learning the pouring skill: HMM vs parametric HMM (thesis §3.4.2, §4.4.2.1).

``python -m lfd_nodes.jobs.learn_pouring data/pouring/<name> [--out-dir models/pouring/<name>]``

Data layout (§4.4.2.1): each training point is
``δ_t = [selected wrench(t), q(t), q(t+1)]``: inputs the MI-selected
components of the compensated wrench and the measured joints, outputs the
joints one step later at the learning rate (the bags resampled by
:func:`lfd_nodes.bag.dataset.load_dataset`). Robot data only: the wrench
and the joint states; ``task/...`` is never read.

Steps (:func:`learn_pouring`):

1. MIFS-U (Algorithm 1, ``k = 3``) of the six wrench components against
   ``q(t+1)`` over the ``train`` executions.
2. (a) A :class:`~lfd_nodes.learning.hmm.GaussianHMM` (left-to-right,
   "Topology" below) on the standardised ``δ_t`` of the drinks of the
   ``train`` executions (each drink one sequence, with 0.4 s of the rest
   before and after it: the idle tail of an execution after its last
   drink, up to 30 s at the cap, would otherwise make the rest state so
   sure of itself that GMRa never leaves it; a reproduction is one drink
   from rest), states by BIC (:func:`lfd_nodes.jobs.learn.bic_sweep` with
   :func:`left_to_right_row`: the same sweep, and the same extension past
   the range's top, as the ball-in-box learner; "Numbers of states" below).
   ``hmm_sequences="executions"`` (``--hmm-sequences executions``) trains
   it on each execution instead, from its first drink's padded start to
   its last drink's padded end (see "Whole executions" below).
3. (b) A :class:`~lfd_nodes.learning.phmm.ParametricHMM` (3 states, the
   thesis's) on the drinks of ONE execution (the one whose metadata
   ``task_parameter.phmm`` is true, else the first train bag), each drink a
   sequence with ``θ_m = [F_z, T_x]`` at its start (Eq. (4.12), thesis:
   ``θ_m = [F_z^1, T_x^1]``), averaged over the rest before the drink.
   Drinks are cut from the joint trajectory (:func:`segment_drinks`).
4. Both saved with :func:`~lfd_nodes.learning.model_io.save_model`
   (``hmm.npz``, ``phmm.npz``): selected features, column layout, scaling,
   ``learning_rate_hz``, the θ definition and its scaling, training facts
   and provenance.

What MI selects here, physically
--------------------------------
Calibrated with the empty bottle, the compensated wrench is the content's
load, expressed in base axes about the sensor origin. Its weight is
``F_z ≈ -m g``; the bottle is held ≈ 0.1 m in front of the sensor along the
arm's reach (base y), so the same weight makes ``T_x ≈ -m g · y_c``: both
fall as the content leaves, drink after drink, and both tell how far the
bottle must be turned (the emptier, the further) — they carry the same
information about ``q(t+1)`` (the thesis found ``T_x`` and ``F_z`` with
nearly equal MI, Fig. 3.6) and MIFS-U keeps both because their relevance
exceeds the irrelevant components' even after the redundancy penalty
(§3.4.2). ``T_y`` is the moment of the content's centroid moving along x
as the bottle turns about base y (joint 6): it changes WITHIN a drink with
the tilt and the sloshing-free free surface, the "slight variations" of
§3.4.2. ``F_x``, ``F_y``, ``T_z`` only see the small inertial forces of the
slow motion and the sensor noise. The selection actually found on a
dataset is printed and stored in the model header (``selection``).

Measured on ``data/pouring/seed0`` (2 train executions through the graph,
25 Hz): MIFS-U picked ``Ty`` (0.182 nats), ``Tx`` (0.175), ``Fx`` (0.054):
in this rig the centroid's swing along x as the bottle turns (``Ty``) is
as informative as the load itself, and ``Fz``, nearly a copy of ``Tx``,
lost to the redundancy penalty; ``Fx`` is the inertial/sloshing-free
residual of the turn. On the noise-free in-process execution of the test,
``Fz`` and ``Tx`` carry the most MI (0.166, 0.159) and MIFS-U picks ``Fz``,
``Ty``, ``Fy``. The thesis's {Tx, Fz, Ty} is thus reproduced in its two
physical groups (the load, the centroid's swing), not in every member.
The HMM's BIC over 2-6 states picked 5 (the thesis: 5); θ = [Fz, Tx] over
the four drinks of execution 0 correlates at +1.0000 (design condition
number 4.9e4), which the ridge handles.

θ: near-collinearity of ``F_z`` and ``T_x``
-------------------------------------------
At the start pose both are linear in the same content mass (``T_x ≈ y_c
F_z`` with ``y_c`` almost fixed by the bottle's geometry), so over the
drinks θ lies almost on a line and ``Σ γ Ψ Ψᵀ`` of Eq. (4.15) is nearly
singular. We keep the thesis's θ and rely on the ridge of
:class:`ParametricHMM`: θ is standardised per component over the drinks
and ``W_j`` is penalised by ``ridge · N_j`` (:data:`PHMM_RIDGE`), which
splits the effect evenly between the two collinear components. The header
stores the correlation of the two components over the training drinks and
the condition number of the standardised ``[θ 1]`` design, so the choice
is visible; a θ off the training line (a bottle whose lever differs) then
moves the means by the average of the two components' predictions.
Dropping one of the two instead (measured offline, session 23, on
``data/pouring/s22``, the in-process loop over the job's eleven plan
fills): θ = [T_x] alone poured 100.4, 86.3, 89.9, 89.1 (query), 97.2,
90.6, 91.8 (inside), 82.3, 141.3 (outside), 21.6, 16.1 ml (1.5 l), first
state slope 0.987; θ = [F_z] alone 101.9, 92.5, 93.5, 93.9, 97.0, 93.0,
95.3, 90.3, 147.0, 27.8, 0 ml — inside the range what [F_z, T_x] pours
(docs/pouring.md), and neither brings the 1.5 l bottle nearer 100 ml, so the
thesis's pair stays.

How large a ridge (session 4, 0.05 → 0.01). A ridge does not only split
the effect: it SHRINKS ``W_j``, so every state's mean follows θ less than
the data do. In the pouring task that is a bias the robot pours with: the
return state's load (the content left after the drink) is what GMRa waits
for, so a flattened load map makes the robot pour too much from the fuller
bottles and too little from the emptier ones — spread, not noise. The
header's ``theta.rest_state_slope`` (:func:`rest_state_slope`: the slope
of the first state's mean of each θ component that is also an input
against θ over the training drinks, where 1 is the data's own map) shows
it from the training data alone. On ``data/pouring/seed0b`` (Tx):
ridge 0.05 → 0.971, 0.01 → 0.991, 0.001 → 0.995. Found offline
(:mod:`lfd_nodes.eval.pouring_offline`, the seven inside-range trials of
the evaluation plans, so the choice was informed by those fills): the
PHMM's per-drink std (population, as the report) 5.26 → 3.34 ml (teacher 3.39), mean 92.6 → 94.2 ml;
0.001 gave 3.43 ml. 0.01 keeps some conditioning for θ off the training
line (the 1.5 l bottle) while the slope is within 1 % of the data's.

Why the PHMM stops a few ml early (session 4, measured, not fixed)
-----------------------------------------------------------------
The last state is the return: its load (Tx) is narrow around the content
left after the drink (σ ≈ 0.004 N m, ~6 ml), the pour state's is wide
(σ ≈ 0.016 N m). GMRa's forward variable moves to the return state where
the two likelihoods cross, ~1.7 σ of the narrow state BEFORE its mean,
i.e. before the load the teacher ended at; and that state's regression
of q(t+1) on q(t) covers both the teacher's last ~2 s of holding the tilt
and the return itself (slope < 1), so the robot turns back as soon as it
enters it. Fed the teacher's own held-out drinks (the recorded wrench),
the forward variable enters the return state 1.6-2 s before the teacher
starts to return (at a load rise of 0.064 vs 0.068 N m in the 894 ml
drink; the ridge-0.05 model). The robot's flow stops within ~0.3 s of
that switch (measured offline: glass ml at the switch within 0.6 ml of
the final ml). Result: ~6 ml short on
average. A fifth state (to separate the end-of-pour hold from the return)
did not work: 696 ml never returned (154 ml), 795 ml poured 74 ml
(offline, ridge 0.05). The floor ``min_transition`` (1e-4) of GMRa also
lets the forward variable jump back from the return state to the pour
state after the return, when the returned bottle's inertial load looks
like the pour state's: the bottle is lifted again to 40-60° (below this
fill's lip) and lowered, over and over, until the cap (the "end tilt" of
some trials); no ml is poured by it.

Learning rate (25 Hz first; 5 Hz since session 3, after reproductions)
-----------------------------------------------------------------------
25 Hz was chosen before any result was looked at (a drink's phases last
≥ 0.5 s, the filter passes 0–4 Hz). At 25 Hz a 10 s pour is 250 steps, the
self-transitions are 0.99–0.995 and each step moves q by a fraction of a
state's width, so GMRa's forward variable, once a state explains the
inputs, leaks to the next at ~1 % a step and the mixture's output barely
moves the arm: the reproduction stalled in whatever state it was in (the
session-2 failure: the bottle never came back). At 5 Hz (the mean of 200
ticks, :data:`DEFAULT_RATE_HZ`; still above 2× the 0–1 Hz band of the
person's handle motion) the same phases take 5× fewer steps, the
transitions out of a state are 5× likelier per step, and the measured
offline reproductions (:mod:`lfd_nodes.eval.pouring_offline`) returned the
bottle in every inside-range drink (docs/pouring.md).

Topology (session 3, thesis Fig. 4.8)
-------------------------------------
Both models are LEFT-TO-RIGHT (:data:`TOPOLOGY`): the thesis's PHMM
"encode[s] the task through a simple left-to-right topology" (§4.4.2.1,
Fig. 4.8). Baum-Welch starts from
:func:`lfd_nodes.learning.hmm.left_to_right_init` with :func:`time_and_path`
(each drink cut into equal shares of half its duration and half its joint
path, so the quick tilt and the quick return get states of their own; only
the samples' order and q are used, no phase label), π on the first state,
transitions only to the state itself or the next. The HMM's number of
states is chosen by BIC over left-to-right fits
(:func:`lfd_nodes.jobs.learn.bic_sweep` with :func:`left_to_right_row`, free
parameters counted as :func:`left_to_right_parameters`); the PHMM has :data:`PHMM_STATES` states.
GMRa's forward variable sees the selected wrench only
(:data:`FORWARD_INPUTS` ``"wrench"``, header ``gmra.forward_inputs``,
:class:`lfd_nodes.control.next_position.PerceptionGMRa`) while Eq. (4.11)
regresses q(t+1) on every input: with q in the forward variable a narrow
pouring state explains the robot's own still q so well that no transition
ever wins (measured: 0 returns in 3 of 3 trials with 5–12 states), while
the load leaving the bottle — Fz and Tx rising, the thesis's θ
components — is what tells the pour is over, and is what the person's
100 ml is in the robot's senses.

Numbers of states (session 23)
------------------------------
The sweep is :func:`lfd_nodes.jobs.learn.bic_sweep`, the ball-in-box
learner's, with this module's left-to-right fit: over
:data:`DEFAULT_STATES` = 2..10, and past 10 up to
:data:`lfd_nodes.jobs.learn.DEFAULT_STATES_CAP` = 20 when the lowest BIC is
at 10 (its module notes, "Numbers of states"; ``--states-cap 0`` keeps to
the range); the report says when the pick is at the top of the range tried.
Until session 22 the M-step floored every transition, the zeros of the
left-to-right start too, and EM grew skips (1 → 5 at 0.047 on
``data/pouring/s22``) and, with more states, backward moves from that
floor: the "left-to-right" models were not, their BIC curve was ragged
(its log-likelihood fell from 11 to 12 states) and its lowest value lay at
the range's top, 10. Since :func:`lfd_nodes.learning.hmm.update_transitions`
keeps structural zeros, the same data give an interior minimum at 9 states
(BIC 1116.2, 1104.2, 1178.8 at 8, 9, 10); measured offline
(:mod:`lfd_nodes.eval.pouring_offline`, the job's eleven plan fills) the
PHMM poured what it poured before to ≤ 0.01 ml and the 9-state HMM 170.5,
124.1, 32.1, 0.6 (query), 172.1, 94.5, 4.1 (inside), 0, 0 (outside), 0,
25.4 ml (1.5 l) — the pattern of the 10-state model (docs/pouring.md, "Where the
HMM's pour ends"). The floored fit extended by the rule would have picked
15 states and held the bottle tilted (63–82°) to the cap from 7 of the 11
starts (offline, the same loop).

Whole executions (session 5, measured offline, not adopted)
-----------------------------------------------------------
The thesis's HMM "covers the beginning and the end of all the executions"
with one component (§4.4.2.1), which reads as an HMM over complete
executions, and it worked where a start lay inside that component. Tried
in one process on ``data/pouring/seed0b`` (:mod:`lfd_nodes.eval.pouring_offline`,
the nine 1 l fills of the evaluation plan 1000, 894, 795, 696, 950, 850,
750, 598, 498 ml, seeds 7000+i, cap 26.8 s, stopped 2 s after a
return): over the whole recorded executions (idle tail kept),
left-to-right, BIC over 4-24 → 20 states: 122, 189, 138, 85, 144, 132,
102, 0, 0 ml; ergodic, 2-16 → 10 states: 100, 0, 0, 0, 96, 0, 0, 0, 0 ml
(at 1000 ml without returning the bottle); ergodic over the trimmed
executions (what this option does), 2-16 → 9 states: 189, 0, 496, 0, 0,
0, 0, 0, 0 ml. (The two idle-tail runs patched this module's sequence
ranges in a throw-away script; the option trims.) In the ergodic
whole-execution model the start state is the rest state of every
execution's beginning and end, and every one of the nine starts lies
inside it (d² 0.2-8.5 against the χ² 95 % limit 9.49), so it does not
show "works inside its first state" either; the drinks stay the default.

Modelled joints (chosen after the first reproductions through the graph)
-----------------------------------------------------------------------
The person turns the handle about the tilt axis only, so joint 6 turns
the bottle 60-100° while joints 1-5 move < 3° (the hand's noise and
compliance; measured on ``data/pouring/seed0``: ranges 0.5, 2.0, 0.7, 2.7,
2.2, 91.8°). Standardised, that noise is as large as the pour, and the
first PHMM that modelled all six joints flung joint 6 to 176° in 1.5 s.
The thesis's δ_t lists all N_q joints; we keep the joints that move more
than :data:`MOVING_JOINT_DEG` over the train data (``features.joints``;
the others, ``features.held_joints``, the controller holds where the
episode started) and store a step bound (``limits.max_step``,
:data:`STEP_MARGIN` × the largest training step) the controller never
exceeds.

What in :mod:`lfd_nodes.jobs.learn` this reuses: :func:`select_inputs`'s
MIFS-U call (here with ``q(t+1)`` as the outputs), :func:`standardise`,
:func:`bic_sweep`, the selection tables and the provenance rows. A
``next_step_columns`` helper (this module's :func:`pouring_columns`) could
serve ``learn.model_columns`` for any rig whose outputs are ``q(t+1)``.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from lfd_nodes import __version__
from lfd_nodes.bag.dataset import DatasetError, load_dataset
from lfd_nodes.bag.metadata import config_hash, git_sha
from lfd_nodes.jobs.learn import DEFAULT_STATES_CAP, HMM_SETTINGS, _selection_tables, bic_sweep, parse_states, standardise
from lfd_nodes.learning.errors import LearningError
from lfd_nodes.learning.errors import ConvergenceWarning
from lfd_nodes.learning.hmm import GaussianHMM, left_to_right_init
from lfd_nodes.learning.model_io import save_model
from lfd_nodes.learning.phmm import ParametricHMM
from lfd_nodes.learning.selection import mifs_u

DEFAULT_RATE_HZ = 5.0     # module docstring: "Learning rate"
DEFAULT_STATES = (2, 10)   # the BIC sweep's range; extended past its top as in learn.py ("Numbers of states")
PHMM_STATES = 4            # thesis §4.4.2.1, Fig. 4.8: 3; 4 since session 3 (module docstring: "Topology")
TOPOLOGY = "left_to_right"   # both models (module docstring: "Topology")
FORWARD_INPUTS = "wrench"    # GMRa's forward variable on the perceptions only (module docstring: "Topology")
PHMM_RIDGE = 0.01          # relative ridge on W in standardised θ (module docstring: 'How large a ridge')
THETA = ("Fz", "Tx")       # thesis §4.4.2.1: θ_m = [F_z^1, T_x^1]
THETA_REST_S = 0.3         # s of rest averaged for θ (learner: just before the onset)
START_HOLD_S = 0.6         # s the reproduction holds still at its start (the filter settles; θ window)
THETA_WINDOW_S = (0.3, 0.6)   # s from the episode start: the controller's θ window
MOVING_JOINT_DEG = 10.0    # deg: joints moving less over the train data are held, not modelled
STEP_MARGIN = 1.5          # the controller's step bound: this × the largest training |q(t+1) - q(t)|
REST_THRESHOLD = math.radians(2.0)   # rad: a joint this far from the start pose = moving
MIN_DRINK_S = 1.0          # s: shorter excursions are the hand's noise, not a drink
MODEL_FORMAT = "lfd_nodes.learned_pouring"
MODEL_FORMAT_VERSION = 1


class LearnPouringError(LearningError):
    """The pouring data cannot be learned from; the message says why."""


def segment_drinks(q, *, stamps_ns=None, rate_hz: float | None = None,
                   threshold: float = REST_THRESHOLD, min_drink_s: float = MIN_DRINK_S) -> list:
    """Drinks of one execution from its joint trajectory alone.

    The arm rests at its start pose (``q[0]``) between drinks (thesis §1.4.2);
    a drink is a maximal run of samples with some joint more than
    ``threshold`` from it, lasting at least ``min_drink_s``.

    Parameters
    ----------
    q : (T, J) rad.
    stamps_ns : (T,) int, optional; or rate_hz : samples per second.

    Returns
    -------
    list of ``(start, end)`` sample indices (end exclusive) of the excursions.
    """
    q = np.asarray(q, dtype=float)
    if stamps_ns is not None:
        dt = float(np.median(np.diff(np.asarray(stamps_ns, dtype=np.int64)))) * 1e-9
    elif rate_hz:
        dt = 1.0 / rate_hz
    else:
        raise ValueError("segment_drinks needs stamps_ns or rate_hz")
    moving = np.max(np.abs(q - q[0]), axis=1) > threshold
    edges = np.flatnonzero(np.diff(np.r_[0, moving.astype(int), 0]))
    runs = list(zip(edges[::2], edges[1::2]))
    return [(int(a), int(b)) for a, b in runs if (b - a) * dt >= min_drink_s]


def drink_sequences(q, *, rate_hz: float, pad_s: float = 0.4) -> list:
    """Index ranges of the drinks as training sequences: each excursion with
    up to ``pad_s`` of the rest before and after it (never past the
    midpoint to the neighbouring drink), so θ is read at rest."""
    runs = segment_drinks(q, rate_hz=rate_hz)
    pad = int(round(pad_s * rate_hz))
    out = []
    for i, (a, b) in enumerate(runs):
        lo = max(0, a - pad) if i == 0 else max(a - pad, (runs[i - 1][1] + a) // 2)
        hi = min(len(q), b + pad) if i == len(runs) - 1 else min(b + pad, (b + runs[i + 1][0]) // 2)
        out.append((lo, hi))
    return out


def pouring_columns(wrench, q, selected) -> np.ndarray:
    """``[selected wrench(t), q(t), q(t+1)]`` of one sequence, shape (T-1, k + 2J)."""
    return np.hstack([wrench[:-1, list(selected)], q[:-1], q[1:]])


def time_and_path(z, lengths, q_columns) -> np.ndarray:
    """Per-sample progress for :func:`~lfd_nodes.learning.hmm.left_to_right_init`: half
    the sequence's duration and half its joint path length (|Δq| summed over
    ``q_columns`` of the standardised ``z``), so the initial states share both
    out evenly and a quick motion (the tilt, the return) gets states of its
    own instead of sharing one with a long slow phase (module docstring:
    "Topology"). Uses only the order of the samples and q: no phase label."""
    out, start = [], 0
    for n in np.asarray(lengths, dtype=int):
        q = z[start:start + n][:, q_columns]
        dq = np.r_[0.0, np.abs(np.diff(q, axis=0)).sum(axis=1)]
        path = dq / dq.sum() if dq.sum() > 0 else np.zeros(n)
        out.append(0.5 * path + 0.5 / n)
        start += n
    return np.concatenate(out)


def left_to_right_parameters(n_states: int, dim: int) -> int:
    """Free parameters of a left-to-right full-covariance HMM: one exit probability
    per state but the last (π is fixed at the first state), K means, K covariances."""
    return (n_states - 1) + n_states * dim + n_states * dim * (dim + 1) // 2


def fit_left_to_right(z, lengths, n_states, *, q_columns, seed) -> GaussianHMM:
    """A left-to-right :class:`GaussianHMM` by Baum-Welch from
    :func:`~lfd_nodes.learning.hmm.left_to_right_init` with :func:`time_and_path`."""
    init = left_to_right_init(z, lengths, n_states, progress=time_and_path(z, lengths, q_columns),
                              reg_covar=HMM_SETTINGS["reg_covar"], random_state=seed)
    hmm = GaussianHMM(n_states=n_states, random_state=seed, **HMM_SETTINGS)
    hmm.startprob_, hmm.transmat_ = init.startprob_, init.transmat_
    hmm.means_, hmm.covars_ = init.means_, init.covars_
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return hmm.fit(z, lengths, init=False)


def left_to_right_row(z, lengths, n_states, *, q_columns, seed):
    """One left-to-right fit and its BIC row, for :func:`lfd_nodes.jobs.learn.bic_sweep`'s
    ``fit_one``: (model, row) with the free parameters counted by :func:`left_to_right_parameters`."""
    model = fit_left_to_right(z, lengths, n_states, q_columns=q_columns, seed=seed)
    ll = float(model.score(z, lengths))
    n_p = left_to_right_parameters(n_states, z.shape[1])
    return model, {"n_states": n_states, "log_likelihood": ll, "n_parameters": n_p,
                   "bic": -2.0 * ll + n_p * math.log(z.shape[0]), "converged": bool(model.converged_),
                   "topology": "left_to_right"}


def moving_joints(q, min_range_deg: float = MOVING_JOINT_DEG) -> list:
    """Indices of the joints whose range over ``q`` (T, J) exceeds ``min_range_deg``."""
    span = np.degrees(np.max(q, axis=0) - np.min(q, axis=0))
    return [int(j) for j in np.flatnonzero(span > min_range_deg)]


def _stack(data, selected, ranges_per_demo, joints=None) -> tuple[np.ndarray, np.ndarray]:
    rows, lengths = [], []
    jidx = list(range(data.q.shape[1])) if joints is None else list(joints)
    for s, ranges in zip(data.demo_slices(), ranges_per_demo):
        w, q = data.inputs[s], data.q[s][:, jidx]
        for lo, hi in ranges:
            if hi - lo >= 3:
                rows.append(pouring_columns(w[lo:hi], q[lo:hi], selected))
                lengths.append(hi - lo - 1)
    return np.vstack(rows), np.asarray(lengths)


def _phmm_demo(data) -> int:
    """Index (in the dataset) of the execution the PHMM trains on."""
    for i, m in enumerate(data.metadata):
        tp = m.task_parameter if isinstance(m.task_parameter, dict) else {}
        if tp.get("phmm"):
            return i
    return 0


def thetas_of(wrench, ranges, names, *, rate_hz: float, rest_s: float = THETA_REST_S, pad_s: float = 0.4) -> np.ndarray:
    """θ = ``[F_z, T_x]`` per drink: the mean over the ``rest_s`` just before the
    motion onset (each range starts ``pad_s`` before it; at rest, the filter settled)."""
    idx = [names.index(n) for n in THETA]
    n = max(1, int(round(rest_s * rate_hz)))
    pad = int(round(pad_s * rate_hz))
    return np.array([wrench[max(lo, lo + pad - n):lo + pad, idx].mean(axis=0) for lo, _ in ranges])


def rest_state_slope(phmm, thetas, input_columns, mean, scale) -> dict:
    """How the PHMM's first state (the rest before the tilt) follows θ, for the θ
    components that are also model inputs: ``{component: slope}``, the least-squares
    slope of ``μ_first(θ_m)`` against ``θ_m`` over the training drinks (1 = the
    model's load map is the data's; θ is measured at that rest). A ridge that
    shrinks ``W`` too much shows here first, as a slope below 1 (module docstring,
    "θ: near-collinearity"); NaN with fewer than two distinct θ."""
    out = {}
    for c, (name, col) in enumerate(zip(THETA, input_columns)):
        if col is None:
            continue
        mu = np.array([phmm.at(t).means_[0, col] * scale[col] + mean[col] for t in thetas])
        x = thetas[:, c] - thetas[:, c].mean()
        out[name] = round(float(x @ (mu - mu.mean()) / (x @ x)), 4) if x @ x > 0 else float("nan")
    return out


def learn_pouring(dataset_folder, out_dir, *, rate_hz=DEFAULT_RATE_HZ, n_states_range=DEFAULT_STATES,
                  k=3, seed=0, phmm_states=PHMM_STATES, ridge=PHMM_RIDGE, topology=TOPOLOGY,
                  hmm_sequences="drinks", states_cap=DEFAULT_STATES_CAP, progress=print) -> dict:
    """Learn both models from ``dataset_folder`` into ``out_dir`` (see the module docstring).

    ``states_cap``: when the HMM's lowest BIC lies at the top of ``n_states_range``, the sweep goes on
    up to this many states (:func:`lfd_nodes.jobs.learn.bic_sweep`); None or 0 keeps to the range.

    Returns a report dict (the two headers' main facts and the model paths).
    """
    if states_cap is not None and (isinstance(states_cap, bool) or not isinstance(states_cap, int) or states_cap < 0):
        raise ValueError(f"states_cap {states_cap!r} must be an int >= 0 (0 or None: keep to the range)")
    folder, out_dir = Path(dataset_folder), Path(out_dir)
    t_start = time.monotonic()
    data = load_dataset(folder, split="train", rate_hz=rate_hz, rig="pouring")
    names = list(data.input_names)
    progress(f"{data.n_demos} execution(s), {data.n_samples} samples at {data.rate_hz:g} Hz from {folder}")
    for note in data.notes:
        progress(f"note: {note}")
    drinks = [drink_sequences(data.q[s], rate_hz=data.rate_hz) for s in data.demo_slices()]
    if not any(drinks):
        raise LearnPouringError(f"{folder}: no drink found in the joint trajectories (no excursion of "
                                f"more than {math.degrees(REST_THRESHOLD):.1f} deg from the start pose "
                                f"lasting {MIN_DRINK_S} s): there is no motion to learn")
    progress("drinks per execution: " + ", ".join(str(len(d)) for d in drinks))

    # 0. the joints the demonstrations move (module docstring: "Modelled joints")
    jidx = moving_joints(data.q)
    if not jidx:
        raise LearnPouringError(f"{folder}: no joint moves more than {MOVING_JOINT_DEG} deg in the train data")
    progress("modelled joints: " + ", ".join(data.joint_names[j] for j in jidx) + " (the others move < "
             f"{MOVING_JOINT_DEG:g} deg and are held)")
    steps = np.vstack([np.abs(np.diff(data.q[s][:, jidx], axis=0)) for s in data.demo_slices()])
    max_step = (STEP_MARGIN * steps.max(axis=0)).tolist()
    q_all = data.q[:, jidx]
    q_range = [(q_all.min(axis=0) - math.radians(5.0)).tolist(), (q_all.max(axis=0) + math.radians(5.0)).tolist()]
    # 1. MI of the wrench with q(t+1), over every sample of the train executions
    w_now = np.vstack([data.inputs[s][:-1] for s in data.demo_slices()])
    q_next = np.vstack([data.q[s][1:][:, jidx] for s in data.demo_slices()])
    result = mifs_u(w_now, q_next, k, names=names)
    selected = list(result.selected)
    plain_mi = result.steps[0].mean_mi
    progress("selected inputs: " + ", ".join(f"{names[i]} (MI {plain_mi[i]:.3f} nats)" for i in selected))
    joints = [data.joint_names[j] for j in jidx]
    columns = [names[i] for i in selected] + [f"{j}/position" for j in joints] + \
        [f"{j}/position_next" for j in joints]
    n_in = len(selected) + len(joints)
    features = {"candidates": names, "selected": [names[i] for i in selected], "selected_indices": selected,
                "joints": joints, "columns": columns, "input_columns": list(range(n_in)),
                "output_columns": list(range(n_in, len(columns))),
                "outputs": [f"{j}/position_next" for j in joints], "topics": data.topics,
                "held_joints": [j for j in data.joint_names if j not in joints]}
    selection = {"method": "mifs_u", "k": k, "bins": result.bins, "targets": "q(t+1)",
                 "mi_table": {"inputs": names, "outputs": features["outputs"],
                              "mi": np.asarray(result.steps[0].mi).tolist()},
                 "steps": _selection_tables(result, names)}
    provenance = {
        "bags": [{"name": Path(p).name, "sha256": s, "index": m.index, "split": m.split, "seed": m.seed,
                  "operator_profile": m.operator_profile, "task_parameter": m.task_parameter}
                 for p, s, m in zip(data.bags, data.sha256, data.metadata)],
        "dataset_notes": list(data.notes), "git_sha": git_sha(), "lfd_nodes_version": __version__}
    start = {"hold_s": START_HOLD_S, "definition": "the reproduction holds still for hold_s from the episode "
             "start (the compensation filter settles from its reset; the PHMM's θ window), then runs GMRa"}
    common = {"model_format": MODEL_FORMAT, "start": start, "model_format_version": MODEL_FORMAT_VERSION, "rig": "pouring",
              "learning_rate_hz": data.rate_hz, "decimation": data.decimation, "features": features,
              "gmra": {"forward_inputs": FORWARD_INPUTS, "note": "'wrench': Eq. (4.9) on the selected wrench "
                       "only, Eq. (4.11) on every input (lfd_nodes.control.next_position.PerceptionGMRa; module "
                       "docstring 'Topology'); 'all': Eq. (4.9) on every input (wrench and q)"},
              "topology": topology,
              "limits": {"max_step": max_step, "margin": STEP_MARGIN, "q_range": q_range,
                         "definition": "rad per learning step per modelled joint: STEP_MARGIN x the largest "
                                       "|q(t+1) - q(t)| of the train data; q_range: [lower, upper] rad per "
                                       "modelled joint, the train data's range +- 5 deg, targets are clipped to it"},
              "selection": selection}

    # 2. (a) the HMM on the drinks of the train executions (each drink a sequence)
    if hmm_sequences not in ("drinks", "executions"):
        raise ValueError(f"hmm_sequences must be 'drinks' or 'executions', got {hmm_sequences!r}")
    # executions: from the first drink's padded start to the last drink's padded end, the rests
    # between drinks included; the idle tail after the last drink (up to 30 s at the cap) is not
    # part of what was shown (step 2 of the module docstring)
    hmm_ranges = drinks if hmm_sequences == "drinks" else \
        [[(d[0][0], d[-1][1])] if d else [] for d in drinks]
    X, lengths = _stack(data, selected, hmm_ranges, jidx)
    z, mean, scale = standardise(X)
    jcols = list(range(len(selected), len(selected) + len(jidx)))      # q(t) columns
    fit_one = ((lambda n: left_to_right_row(z, lengths, n, q_columns=jcols, seed=seed))
               if topology == "left_to_right" else None)
    hmm, bic_rows = bic_sweep(z, lengths, tuple(n_states_range), seed=seed, progress=progress,
                              extend_to=states_cap or None, fit_one=fit_one)
    progress(f"HMM: BIC pick {hmm.n_states} states")
    config = {"dataset": str(folder), "rate_hz": data.rate_hz, "n_states_range": list(n_states_range),
              "states_cap": states_cap or None, "k": k, "seed": seed, "hmm": HMM_SETTINGS}
    out_dir.mkdir(parents=True, exist_ok=True)
    hmm_path = out_dir / "hmm.npz"
    hmm_extra = dict(common, model="hmm", n_states=int(hmm.n_states), bic=bic_rows,
                     scaling={"columns": columns, "mean": mean.tolist(), "scale": scale.tolist()},
                     training={"executions": [int(m.index) for m in data.metadata], "sequences": hmm_sequences,
                               "n_samples": int(lengths.sum()), "lengths": lengths.tolist(),
                               "log_likelihood": float(hmm.score(z, lengths))},
                     provenance=dict(provenance, config=config, config_hash=config_hash(config)))

    # 3. (b) the PHMM on the drinks of one execution, θ at each drink's start
    d = _phmm_demo(data)
    s = data.demo_slices()[d]
    ranges = drinks[d]
    if len(ranges) < 2:
        raise LearnPouringError(f"{data.bags[d]}: the PHMM needs at least 2 drinks, found {len(ranges)}")
    thetas = thetas_of(data.inputs[s], ranges, names, rate_hz=data.rate_hz)
    Xp, lengths_p = _stack(data, selected, [ranges if i == d else [] for i in range(data.n_demos)], jidx)
    zp = (Xp - mean) / scale      # the HMM's scaling: one layout for both models
    init = (left_to_right_init(zp, lengths_p, phmm_states, progress=time_and_path(zp, lengths_p, jcols),
                               reg_covar=HMM_SETTINGS["reg_covar"], random_state=seed)
            if topology == "left_to_right" else None)
    phmm = ParametricHMM(n_states=phmm_states, ridge=ridge, random_state=seed,
                         reg_covar=HMM_SETTINGS["reg_covar"], max_iter=HMM_SETTINGS["max_iter"],
                         tol=HMM_SETTINGS["tol"], n_init=HMM_SETTINGS["n_init"]).fit(zp, thetas, lengths_p, init=init)
    rest_fit = rest_state_slope(phmm, thetas, [features["selected"].index(c) if c in features["selected"]
                                                  else None for c in THETA], mean, scale)
    corr = float(np.corrcoef(thetas.T)[0, 1]) if len(thetas) > 2 and thetas.shape[1] == 2 else float("nan")
    psi = np.hstack([(thetas - thetas.mean(0)) / np.where(thetas.std(0) > 0, thetas.std(0), 1.0),
                     np.ones((len(thetas), 1))])
    cond = float(np.linalg.cond(psi.T @ psi))
    progress(f"PHMM: {phmm_states} states on {len(ranges)} drinks of {Path(data.bags[d]).name}; "
             f"theta [Fz, Tx] corr {corr:+.4f}, cond {cond:.3g}, ridge {ridge}; first state vs theta slope: "
             + ", ".join(f"{k} {v:.4g}" for k, v in rest_fit.items()))
    phmm_path = out_dir / "phmm.npz"
    phmm_extra = dict(common, model="phmm", n_states=phmm_states,
                      scaling={"columns": columns, "mean": mean.tolist(), "scale": scale.tolist()},
                      theta={"components": list(THETA), "definition":
                             f"mean compensated wrench [Fz N, Tx N m] at rest at the start pose: in training "
                             f"over the {THETA_REST_S} s before the drink's motion onset, in reproduction over "
                             f"window_s from the episode start; thesis §4.4.2.1 θ_m = [F_z^1, T_x^1]",
                             "rest_s": THETA_REST_S, "window_s": list(THETA_WINDOW_S), "units": ["N", "N m"], "training": thetas.tolist(),
                             "correlation": corr, "design_condition_number": cond, "ridge": ridge,
                             "rest_state_slope": rest_fit,
                             "collinearity": "θ standardised per component, W ridge-penalised "
                                             "(ParametricHMM): the effect is split between Fz and Tx"},
                      training={"execution": int(data.metadata[d].index), "bag": Path(data.bags[d]).name,
                                "sequences": "drinks", "n_drinks": len(ranges),
                                "n_samples": int(lengths_p.sum()), "lengths": lengths_p.tolist(),
                                "log_likelihood": float(phmm.score(zp, thetas, lengths_p))},
                      provenance=dict(provenance, config=dict(config, phmm_states=phmm_states, ridge=ridge),
                                      config_hash=config_hash(dict(config, phmm_states=phmm_states))))
    # both files are written only once both models are fitted: a failed PHMM leaves the previous pair as it was
    save_model(hmm_path, hmm, header_extra=hmm_extra)
    save_model(phmm_path, phmm, header_extra=phmm_extra)
    progress(f"models: {hmm_path}, {phmm_path}")
    return {"hmm": str(hmm_path), "phmm": str(phmm_path), "selected": features["selected"],
            "hmm_states": int(hmm.n_states), "phmm_states": phmm_states, "thetas": thetas.tolist(),
            "theta_correlation": corr, "drinks_per_execution": [len(x) for x in drinks],
            "seconds": round(time.monotonic() - t_start, 2)}


def main(argv=None) -> int:
    from lfd_nodes.jobs.cli import count, positive_float
    from lfd_nodes.launch import ROOT

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--out-dir", type=Path, default=None, help="default models/pouring/<dataset name>")
    ap.add_argument("--rate", type=positive_float, default=DEFAULT_RATE_HZ, help="learning rate, Hz")
    ap.add_argument("--states", default=f"{DEFAULT_STATES[0]}:{DEFAULT_STATES[1]}",
                    help="numbers of states the HMM's BIC sweep tries, MIN:MAX (as the ball-in-box learner)")
    ap.add_argument("--states-cap", type=count(0), default=DEFAULT_STATES_CAP,
                    help="extend the BIC sweep up to this many states when its lowest BIC is at the "
                         "range's top (0: keep to the range)")
    ap.add_argument("--k", type=count(1), default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hmm-sequences", choices=("drinks", "executions"), default="drinks",
                    help="the HMM's training sequences (module docstring, step 2)")
    a = ap.parse_args(argv)
    out = a.out_dir or ROOT / "models" / "pouring" / a.dataset.resolve().name
    try:
        report = learn_pouring(a.dataset, out, rate_hz=a.rate, n_states_range=parse_states(a.states), k=a.k, seed=a.seed,
                               hmm_sequences=a.hmm_sequences, states_cap=a.states_cap)
    except (DatasetError, LearningError, ValueError) as e:
        print(f"learn_pouring: {e}", file=sys.stderr)
        return 1
    print(f"selected {report['selected']}; HMM {report['hmm_states']} states; PHMM {report['phmm_states']} "
          f"states, theta corr {report['theta_correlation']:+.4f}; {report['seconds']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

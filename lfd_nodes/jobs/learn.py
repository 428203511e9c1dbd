"""The learning stage: a dataset folder of bags → a model file (thesis §3.2–3.4, §4.2–4.3).

``python -m lfd_nodes.jobs.learn ball_in_box data/ball_in_box/run0 [--out models/ball_in_box/run0.npz]``

Steps (:func:`learn`):

1. :func:`lfd_nodes.bag.dataset.load_dataset` resamples the ``train`` bags to
   the learning rate: inputs = the 6 compensated wrench components, outputs =
   the pose the commanded joint velocities led to, 0.4 s ahead
   (:func:`pose_lead`, the default), or the commanded joint velocities
   low-passed per demonstration (:func:`intended_motion`, zero phase,
   ``output_cutoff_hz``: the person's deliberate motion without the hand's
   tremor and motor noise); see "Outputs" below.
2. Mutual information of each wrench component with the outputs (Eq. (3.5),
   thesis Figs. 3.3–3.4) and MIFS-U selection: ``k`` inputs (Algorithm 1) or
   threshold ``φ`` (Algorithm 2, Eq. (3.7)).
3. The selected inputs and the outputs are standardised (mean and standard
   deviation over the training samples, stored in the model).
4. One ergodic :class:`~lfd_nodes.learning.hmm.GaussianHMM` on
   ``[selected inputs, outputs]`` per number of states in the range, and the
   BIC curve (thesis §4.3.3, Fig. 4.2); the minimum is kept.
5. A sensitivity check: the BIC pick with the data resampled at 0.5× and 2×
   the learning rate (reported, not used).
6. :func:`lfd_nodes.learning.model_io.save_model` with the selected features,
   scaling, ``learning_rate_hz``, the BIC and MI tables and the provenance
   (bag names and SHA-256, configuration, git SHA).

Learning rate (chosen before any result was looked at)
-------------------------------------------------------
Default **50 Hz** (a 20 ms learning period, the mean of 20 samples of the
1 kHz bags). Why:

- the force phenomena the model must follow are slow: the ball rolling and
  hitting the container's walls, the operator's second-scale phases; the
  default compensation filter keeps 0–4 Hz and removes the container's
  7.5 Hz mode (DESIGN.md §1, :mod:`lfd_nodes.signal.filters`). 50 Hz puts
  the Nyquist frequency (25 Hz) at 6× the passband edge and 3× the
  container mode, so what survives the filter is not folded onto the band
  of interest, and the 20 ms boxcar mean costs < 0.3 dB at 4 Hz;
- a task event of 0.2 s still spans 10 samples, and the HMM's self-transition
  probability of a 1 s phase (~0.98) stays far from 1;
- Baum–Welch costs O(N K² + N K D²) per iteration: 10 demonstrations of
  20 s give 10 000 samples, a few seconds per number of states on one core
  (DESIGN.md §7: ~3 s for 5 states on 20 000 × 9), so a BIC sweep over
  2–10 states and the 0.5×/2× check stay within minutes on the 2-core rig PC.
  At 1 kHz the same sweep would take 20× longer and BIC would see 20× as
  many (strongly correlated) samples, which inflates the number of states.

Numbers of states: a minimum at the range's edge is not a minimum
-----------------------------------------------------------------
The thesis's BIC curve (Fig. 4.2) has its minimum inside the range tried (5
states). On every ball-in-box dataset recorded here the lowest BIC over the
default 2..10 lay at 10, the top (f0, f1, f2, 2026-12-20): the curve was still
falling, so "the BIC pick" was the range's choice, not the criterion's. CHOICE
(2026-12-20): when the lowest BIC is at the top of a range of more than one
number, :func:`bic_sweep` goes on one state at a time until the
:data:`BIC_PATIENCE` = 2 numbers past the lowest are both higher (BIC on
these data is not monotone: on f0, 9 states scored above 8 and 10) or the cap
``states_cap`` = :data:`DEFAULT_STATES_CAP` = 20 (twice the range's top) is
reached; the report names the extension, and a pick at the cap is flagged.
The rule is the textbook reading of a model-selection criterion and was chosen
for that reason; known when it was chosen: one offline run on dataset f2
(``bench/offline_ball_in_box.py --states 2:16``) picked 16 and reproduced
better than the pick at 10. ``--states N`` (one number) and ``states_cap=None``
keep to the range. Measured after the choice (docs/ball_in_box_learning.md §8): f0, f1, f2 pick
19, 16, 18; offline 101 of 108 trials out against 96 with 10 states, through the graph 157 of 168
against 159 — the number of states is not what limits the closed loop.

Outputs: the intended pose (the default, ``output_kind="pose"``)
-----------------------------------------------------------------
The thesis's outputs are the joint velocities ω (§4.3.3.1), and its robot
"only allows position-based control", so they were "translated into desired
positional configurations" (§4.3.3.3 and its footnote). The learner does
that translation on the demonstrations instead of in the controller: each
output is the pose the demonstrated commands led to, the joint angles since
the demonstration's start ``pose_lead_s`` = 0.4 s ahead (:func:`pose_lead`;
the arm reaches the pose the person turned the handle to only after the
hand's movement and the servo's lag). The controller servos its own
integrated command to the learned pose (``servo.gain_per_s``, 12/s, the
teleoperation's servo). CHOICE, for a reason measured in closed loop: a
velocity model's output error is integrated without bound (within one HMM
state GMRa's velocity is a linear function of where the ball is, so
pitch *rate* ∝ ball position: a loop with no damping, docs/ball_in_box_learning.md
§5), while a pose model's error stays an error of pose. Offline, on the
dataset ``data/ball_in_box/t0`` (seed 0, 40 demonstrations; starts and seeds
of the evaluation; ``bench/offline_ball_in_box.py data/ball_in_box/t0
[--output-kind velocity]``): pose 10/10 trained positions + 19/20 random
starts, velocity 7/10 + 14/20, same inputs (Ty, Tx, Fx) and 10 states.
``output_kind="velocity"`` learns the velocities (below).

Outputs with ``output_kind="velocity"``: the intended motion, not the hand's noise (``output_cutoff_hz``)
-----------------------------------------------------------------------------------------------------
The commanded joint velocities of a teleoperated demonstration are the
teleoperation's servo on the handle pose, so they carry everything the hand
does to the handle: the deliberate movements (turned at a bounded rate,
0.3–1 s long, below ~1.5 Hz) and the physiological tremor (8–12 Hz), the
signal-dependent motor noise (coloured, 50 ms) and the hand–handle
resonance under the rendered wrench (6–7 Hz). Measured on
``data/ball_in_box/seed0b`` at 50 Hz (docs/ball_in_box_learning.md): only
13–41 % of the commanded velocities' variance lies below 2 Hz and 5–22 %
below 1 Hz; none of it is predictable from the ground-truth ball position
and phase of the task (R² ≤ 0 on the held-out demonstrations), the part
below 1.5 Hz is. The thesis's reproductions are "smoother than the
teacher's demonstrations ... human user executions show several abrupt
changes" (§4.3.3.2): what the robot should learn is the motion the person
meant. The learner therefore low-passes each demonstration's outputs with a
2nd-order Butterworth filter run forwards and backwards (zero phase: an
offline filter that does not delay the motion against the wrench), cut-off
**1.5 Hz** (the deliberate movements' band from the teacher model, chosen
before the closed-loop trials). ``output_cutoff_hz=None`` learns the raw
commands. The inputs are not filtered here (the controller sees them as the
filter node gives them).

The person's hesitation (``start_motion_rad``, off by default)
-------------------------------------------------------------
A demonstration starts with the person still: the hesitation before the
first move plus the perception delay (the teacher profiles: 0.15–1.2 s, before
the speed factor, and 0.10–0.21 s). Those samples pair the ball at rest at its start place with
"hold the start pose", and on dataset g0 one HMM state blended them, at
trained position 6's corner, with the ball rolling along the hole wall, so a
ball reaching that corner later stayed there (docs/ball_in_box_learning.md
§14). ``start_motion_rad`` drops each demonstration's samples from before the
first grid point at which a joint has left the start pose by more than it,
less the pose lead (:func:`drop_hesitation`); the thesis says nothing of
trimming its demonstrations. CHOICE: off by default. Measured in the
in-process loop on g0, g1, g2 (§14): with 0.04 rad every trained trial of g0
goes out (26/30 before), but g1 and g2 lose 1–4 trials each, 87/90 against
86/90 over the three, and no threshold tried made every trained trial go out
on all three (through the graph: 87/90, 51/60, 16/18 against 86/90, 58/60,
17/18); the option stays for other data.
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import sys
import time
from pathlib import Path

import numpy as np

from lfd_nodes import __version__, topics
from lfd_nodes.bag.dataset import WRENCH_NAMES, DatasetError, load_dataset
from lfd_nodes.bag.metadata import config_hash, git_sha
from lfd_nodes.control.gmra_policy import DEFAULT_SERVO_GAIN_PER_S
from lfd_nodes.learning.errors import LearningError
from lfd_nodes.learning.hmm import select_n_states_by_bic
from lfd_nodes.learning.model_io import save_model
from lfd_nodes.learning.selection import mifs_threshold, mifs_u

#: Learning rate [Hz]; see the module notes.
DEFAULT_RATE_HZ = 50.0
#: Cut-off [Hz] of the zero-phase low-pass on the demonstrated outputs; see the module notes.
DEFAULT_OUTPUT_CUTOFF_HZ = 1.5
OUTPUT_FILTER_ORDER = 2
DEFAULT_STATES = (2, 10)
#: Highest number of states a sweep is extended to when its lowest BIC lies at the range's top.
DEFAULT_STATES_CAP = 20
#: Numbers of states past the lowest BIC that must all be higher before an extended sweep stops.
BIC_PATIENCE = 2
#: What the model outputs; see "Outputs: the intended pose" in the module notes.
OUTPUT_KINDS = ("velocity", "pose")
DEFAULT_OUTPUT_KIND = "pose"
#: s, how far ahead of the inputs the demonstrated pose is taken (pose outputs).
DEFAULT_POSE_LEAD_S = 0.4
#: s, window of the wrench rates offered to the MI selection (None: the wrench only, the default).
DEFAULT_RATE_WINDOW_S = None
#: rad, how far a joint must leave the start pose for the person's first move (:func:`drop_hesitation`;
#: module notes, "The person's hesitation"); None (the default) keeps every sample.
DEFAULT_START_MOTION_RAD = None
#: rad, the threshold the option was tried with (module notes, "The person's hesitation").
START_MOTION_RAD = 0.04
#: s, the rate window the option was tried with (docs/ball_in_box_learning.md §5).
RATE_WINDOW_S = 0.2
SELECTIONS = ("mifs_u", "threshold")
#: Factors of the learning rate of the sensitivity check.
SENSITIVITY_FACTORS = (0.5, 2.0)
#: Baum–Welch settings on standardised data: reg_covar is 0.1 % of a channel's variance.
HMM_SETTINGS = {"reg_covar": 1e-3, "max_iter": 100, "tol": 1e-5, "n_init": 5}
MODEL_FORMAT = "lfd_nodes.learned_hmm"
MODEL_FORMAT_VERSION = 1


#: Rigs whose models this learner does not make, and the command that makes them. CHOICE: this
#: module learns the HMM of joint commands (the ball-in-box framework, thesis §4.3); the pouring
#: rig's models (an HMM and a PHMM on q(t+1), §4.4) and the table's (a PGMM with stiffness, §5)
#: have their own learners, and ``scripts/learn.sh`` sends those rigs there. A model of the wrong
#: kind for a rig is refused here rather than written, since no controller mode of that rig reads it.
OWN_LEARNERS = {
    "pouring": "scripts/learn.sh pouring <dataset> (lfd_nodes.jobs.learn_pouring: the HMM and the PHMM)",
    "table_assembly": "scripts/learn.sh table_assembly <dataset> (lfd_nodes.jobs.learn_table: the PGMMs)",
}


class LearnError(LearningError):
    """The learning job cannot run with these settings (bad range, selection, path...)."""


# ----------------------------------------------------------------------------- parsing
def parse_states(text) -> tuple:
    """``"2:10"`` (or ``"2-10"``, the pouring learner's old spelling) → ``(2, 10)`` (inclusive),
    ``"5"`` → ``(5, 5)``; a 2-sequence is checked as is. Both learners parse ``--states`` here."""
    if isinstance(text, str):
        parts = text.replace("-", ":", 1).split(":") if ":" not in text else text.split(":")
        try:
            lo, hi = (int(parts[0]), int(parts[-1])) if len(parts) in (1, 2) else (None, None)
        except ValueError:
            lo = hi = None
    else:
        try:
            lo, hi = (int(v) for v in text)
        except (TypeError, ValueError):
            lo = hi = None
    if lo is None or not 1 <= lo <= hi:
        raise LearnError(f"states {text!r} is not a range 'MIN:MAX' with 1 <= MIN <= MAX")
    return lo, hi


def check_settings(rate_hz, selection, k, phi, output_cutoff_hz=None, output_kind="velocity",
                   pose_lead_s=DEFAULT_POSE_LEAD_S, rate_window_s=None):
    """Raise LearnError naming the setting that is out of range."""
    if not (isinstance(rate_hz, (int, float)) and np.isfinite(rate_hz) and rate_hz > 0):
        raise LearnError(f"rate_hz {rate_hz!r} must be a positive number of Hz")
    if output_kind not in OUTPUT_KINDS:
        raise LearnError(f"output_kind {output_kind!r} is not one of {OUTPUT_KINDS}")
    if output_kind == "pose" and not (isinstance(pose_lead_s, (int, float)) and 0 <= pose_lead_s <= 5):
        raise LearnError(f"pose_lead_s {pose_lead_s!r} must be a number of s in [0, 5]")
    lowest = rate_hz * min(SENSITIVITY_FACTORS)
    if rate_window_s is not None and not (isinstance(rate_window_s, (int, float)) and np.isfinite(rate_window_s)
                                          and 1.0 / lowest <= rate_window_s <= 10):
        raise LearnError(f"rate_window_s {rate_window_s!r} must be a number of s in [{1.0 / lowest:g}, 10] (at "
                         "least one period of the lowest learning rate tried), or None for no rate candidates")
    if output_cutoff_hz is not None and not (
            isinstance(output_cutoff_hz, (int, float)) and np.isfinite(output_cutoff_hz)
            and 0 < output_cutoff_hz < 0.5 * rate_hz * min(SENSITIVITY_FACTORS)):
        raise LearnError(f"output_cutoff_hz {output_cutoff_hz!r} must be a number of Hz in (0, "
                         f"{0.5 * rate_hz * min(SENSITIVITY_FACTORS):g}) (below the Nyquist frequency of the "
                         "lowest learning rate tried), or None for the raw commands")
    if selection not in SELECTIONS:
        raise LearnError(f"selection {selection!r} is not one of {SELECTIONS}")
    n_candidates = 6 if rate_window_s is None else 12
    if selection == "mifs_u" and not (isinstance(k, int) and 1 <= k <= n_candidates):
        raise LearnError(f"k {k!r} must be an int in 1..{n_candidates} (the candidate inputs)")
    if selection == "threshold" and not 0 < phi <= 1:
        raise LearnError(f"phi {phi!r} must be in (0, 1] (thesis §3.3.3 uses 0.4)")


# ----------------------------------------------------------------------------- pieces
def intended_motion(outputs, lengths, rate_hz, cutoff_hz):
    """Each demonstration's outputs low-passed forwards and backwards (zero phase).

    Parameters
    ----------
    outputs : ndarray, shape (N, J)
        Stacked demonstrations at ``rate_hz``.
    lengths : ndarray of int, shape (M,)
    rate_hz, cutoff_hz : float
        ``cutoff_hz=None`` returns ``outputs`` unchanged.

    Returns
    -------
    ndarray, shape (N, J)
        A 2nd-order Butterworth low-pass run with ``scipy.signal.filtfilt``
        per demonstration (edges padded by odd reflection, at most 3 filter
        lengths; a demonstration of fewer than 4 samples is kept as is).
    """
    if cutoff_hz is None:
        return outputs
    from scipy.signal import butter, filtfilt

    b, a = butter(OUTPUT_FILTER_ORDER, cutoff_hz / (0.5 * rate_hz))
    out = np.array(outputs, dtype=float, copy=True)
    end = 0
    for n in np.asarray(lengths, dtype=int):
        start, end = end, end + n
        if n >= 4:
            out[start:end] = filtfilt(b, a, out[start:end], axis=0, padlen=min(3 * max(len(a), len(b)), n - 1))
    return out


def _per_demo(values, lengths, fn):
    out = np.empty_like(np.asarray(values, dtype=float))
    end = 0
    for n in np.asarray(lengths, dtype=int):
        start, end = end, end + n
        out[start:end] = fn(np.asarray(values[start:end], dtype=float))
    return out


def candidate_inputs(wrench, lengths, rate_hz, rate_window_s):
    """The inputs offered to the MI selection: ``[wrench (6), rates (6)]`` per sample.

    The rate of sample ``j`` of a demonstration is ``(w_j - w_{j-W}) / (W / rate_hz)`` with
    ``W`` = :func:`lfd_nodes.control.gmra_policy.rate_window_periods`, and 0 for its first ``W`` samples: what the controller
    computes online from its decimated stream (:meth:`lfd_nodes.control.gmra_policy.GMRaPolicy.features`).
    ``rate_window_s=None`` returns the wrench alone. Returns ``(values (N, 6 or 12), names)``.
    """
    from lfd_nodes.control.gmra_policy import RATE_NAMES, rate_window_periods

    wrench = np.asarray(wrench, dtype=float)
    if rate_window_s is None:
        return wrench, tuple(WRENCH_NAMES)
    w = rate_window_periods(rate_hz, rate_window_s)

    def rates(x):
        r = np.zeros_like(x)
        r[w:] = (x[w:] - x[:-w]) * (rate_hz / w)
        return r

    return np.hstack([wrench, _per_demo(wrench, lengths, rates)]), tuple(WRENCH_NAMES) + RATE_NAMES


def pose_lead(q, lengths, rate_hz, lead_s):
    """The intended pose: each demonstration's joint angles since its start, ``lead_s`` ahead.

    ``y_j = q_{j+L} - q_0`` with ``L = round(lead_s * rate_hz)`` (the last pose held at the end),
    rad. The arm of a position–position teleoperation reaches the pose the person turned the handle
    to only after the hand's movement and the servo's lag, so the pose ``lead_s`` later is the
    intention at ``j`` (module notes, "Outputs").
    """
    n_lead = int(round(lead_s * rate_hz))

    def ahead(x):
        d = x - x[:1]
        if n_lead == 0:
            return d
        return np.vstack([d[n_lead:], np.repeat(d[-1:], min(n_lead, len(d)), axis=0)])[: len(d)]

    return _per_demo(q, lengths, ahead)


def drop_hesitation(data, threshold_rad, lead_periods):
    """Each demonstration without its leading samples from before the person's first move.

    The first move is the first grid point at which a joint has left the demonstration's start
    pose by more than ``threshold_rad`` (any joint, measured ``q``); the samples from
    ``lead_periods`` before it on are kept (with pose outputs ``lead_periods`` is the pose lead,
    so the first sample kept is the first whose intended pose is the move). A demonstration that
    never moves that far is kept whole. Returns ``(dataset, dropped)``, ``dropped`` the number of
    samples dropped per demonstration (module notes, "The person's hesitation").
    """
    keep, dropped = [], []
    for sl in data.demo_slices():
        moved = np.abs(data.q[sl] - data.q[sl.start]).max(axis=1) > threshold_rad
        cut = max(0, int(np.argmax(moved)) - int(lead_periods)) if moved.any() else 0
        keep.append(np.arange(sl.start + cut, sl.stop))
        dropped.append(cut)
    idx = np.concatenate(keep) if keep else np.zeros(0, dtype=int)
    return dataclasses.replace(data, inputs=data.inputs[idx], outputs=data.outputs[idx], q=data.q[idx],
                               stamps_ns=data.stamps_ns[idx],
                               lengths=np.array([len(k) for k in keep], dtype=data.lengths.dtype)), dropped


def check_start_motion(start_motion_rad) -> None:
    """LearnError unless ``start_motion_rad`` is None or a number of rad in (0, pi)."""
    if start_motion_rad is not None and not (isinstance(start_motion_rad, (int, float))
                                             and 0 < start_motion_rad < np.pi):
        raise LearnError(f"start_motion_rad {start_motion_rad!r} must be a number of rad in (0, pi) "
                         "(--start-motion 0, or None, keeps every sample)")


def hesitation_lead_periods(rate_hz, output_kind, pose_lead_s) -> int:
    """Grid points kept before the first move (:func:`drop_hesitation`): the pose lead with pose
    outputs, none with velocity outputs."""
    return int(round(pose_lead_s * rate_hz)) if output_kind == "pose" else 0


def load_training_data(folder, *, rate_hz, output_cutoff_hz=DEFAULT_OUTPUT_CUTOFF_HZ, output_kind="velocity",
                       pose_lead_s=DEFAULT_POSE_LEAD_S, rate_window_s=None, output_joints=None,
                       start_motion_rad=None, **load):
    """:func:`load_dataset` turned into what the models fit: inputs the candidates of
    :func:`candidate_inputs`; outputs :func:`intended_motion` (``output_kind="velocity"``, low-passed
    at ``output_cutoff_hz``, None = raw) or :func:`pose_lead` (``"pose"``; named ``<joint>/pose_lead``).
    ``output_joints`` (names) keeps only those joints' output columns (None: every joint).
    ``start_motion_rad`` (None: keep every sample) drops each demonstration's samples from before
    the person's first move (:func:`drop_hesitation`, after the features and outputs are made, so
    the first sample kept has its true history; the wrench rates, for one, are computed over the
    whole demonstration). :func:`training_settings` gives these keywords back from a model header."""
    data = load_dataset(folder, rate_hz=rate_hz, **load)
    inputs, names = candidate_inputs(data.inputs, data.lengths, data.rate_hz, rate_window_s)
    data = dataclasses.replace(data, inputs=inputs, input_names=names)
    if output_kind == "pose":
        data = dataclasses.replace(data, outputs=pose_lead(data.q, data.lengths, data.rate_hz, pose_lead_s),
                                   output_names=tuple(f"{j}/pose_lead" for j in data.joint_names))
    elif output_cutoff_hz is not None:
        data = dataclasses.replace(data, outputs=intended_motion(data.outputs, data.lengths, data.rate_hz,
                                                                 output_cutoff_hz))
    if start_motion_rad is not None:
        data, _ = drop_hesitation(data, start_motion_rad, hesitation_lead_periods(data.rate_hz, output_kind, pose_lead_s))
    if output_joints is None:
        return data
    unknown = [j for j in output_joints if j not in data.joint_names]
    if unknown or not output_joints:
        raise LearnError(f"output_joints {list(output_joints)!r} must name joints of the bags {list(data.joint_names)}")
    cols = [data.joint_names.index(j) for j in output_joints]
    return dataclasses.replace(data, outputs=data.outputs[:, cols],
                               output_names=tuple(data.output_names[c] for c in cols))


def training_settings(header) -> dict:
    """The :func:`load_training_data` keywords a model (its header extra, or the learn report) was
    fitted with; a header from before pose outputs and rates reads as velocity outputs, wrench only,
    and one from before the hesitation was dropped (no ``start_motion``) keeps every sample."""
    kind = header.get("output_kind", "velocity")
    return {"rate_hz": header["learning_rate_hz"], "decimation": header.get("decimation", "mean"),
            "output_kind": kind, "pose_lead_s": header.get("output_lead_s", DEFAULT_POSE_LEAD_S),
            "rate_window_s": (header.get("features") or {}).get("rate_window_s"),
            "output_joints": (header.get("provenance") or {}).get("config", {}).get("output_joints"),
            "start_motion_rad": (header.get("start_motion") or {}).get("threshold_rad"),
            "output_cutoff_hz": (header.get("output_filter") or {}).get("cutoff_hz")}


def select_inputs(dataset, *, selection, k, phi):
    """MIFS-U on the dataset's wrench vs. its outputs; returns the SelectionResult."""
    if selection == "mifs_u":
        return mifs_u(dataset.inputs, dataset.outputs, k, names=dataset.input_names)
    return mifs_threshold(dataset.inputs, dataset.outputs, phi=phi, names=dataset.input_names)


def standardise(data):
    """Mean and scale per column (scale 1 for a constant column); returns (z, mean, scale)."""
    mean = data.mean(axis=0)
    scale = data.std(axis=0)
    scale = np.where(scale > 1e-12 * np.maximum(1.0, np.abs(mean)), scale, 1.0)
    return (data - mean) / scale, mean, scale


def model_columns(dataset, selected):
    """``[selected wrench components, outputs]``, shape (N, len(selected) + J)."""
    return np.hstack([dataset.inputs[:, list(selected)], dataset.outputs])


def bic_sweep(z, lengths, n_states_range, *, seed, progress, tag="", extend_to=None, fit_one=None):
    """Fit one HMM per number of states; returns (best model, rows as dicts).

    ``extend_to`` (int or None): when the lowest BIC lies at the top of a range with more than one
    number of states, the sweep goes on one state at a time until :data:`BIC_PATIENCE` numbers past
    the lowest are all higher, or ``extend_to`` is reached (module notes, "Numbers of states").
    ``fit_one`` (callable or None): ``fit_one(n_states) -> (model, row)`` fits one model and scores it,
    ``row`` a dict with ``n_states, log_likelihood, n_parameters, bic, converged`` and any more columns;
    None: an ergodic :class:`GaussianHMM` by :func:`select_n_states_by_bic`. The pouring learner passes
    its left-to-right fit here, so one sweep (and one extension rule) serves every rig.
    """
    lo, hi = n_states_range
    rows, best, best_bic = [], None, np.inf

    def ergodic(n_states):
        model, (row,) = select_n_states_by_bic(z, lengths, [n_states], random_state=seed, **HMM_SETTINGS)
        return model, {"n_states": row.n_states, "log_likelihood": row.log_likelihood,
                       "n_parameters": row.n_parameters, "bic": row.bic, "converged": row.converged}

    def fit(n_states):
        nonlocal best, best_bic
        t0 = time.monotonic()
        model, row = (fit_one or ergodic)(n_states)
        seconds = time.monotonic() - t0
        row = dict(row, n_iter=int(model.n_iter_), seconds=round(seconds, 3))
        rows.append(row)
        progress(f"{tag}{n_states:3d} states: log-likelihood {row['log_likelihood']:12.1f}  BIC {row['bic']:12.1f}  "
                 f"{model.n_iter_:3d} iterations{'' if row['converged'] else ' (not converged)'}  {seconds:6.1f} s")
        if row["bic"] < best_bic:
            best, best_bic = model, row["bic"]

    for n_states in range(lo, hi + 1):
        fit(n_states)
    if extend_to is not None and lo < hi and best.n_states == hi and extend_to > hi:
        progress(f"{tag}the lowest BIC is at the top of {lo}..{hi}: extending the range (up to {extend_to})")
        n_states = hi
        while n_states < extend_to and n_states - best.n_states < BIC_PATIENCE:
            n_states += 1
            fit(n_states)
        if best.n_states == n_states:
            progress(f"{tag}the lowest BIC is at the cap {extend_to}: the curve's minimum may lie above it")
    return best, rows


def _selection_tables(result, names):
    steps = []
    for step in result.steps:
        steps.append({
            "candidates": [names[i] for i in step.candidates],
            "mi": np.asarray(step.mi).tolist(),
            "mean_mi": np.asarray(step.mean_mi).tolist(),
            "chosen": None if step.chosen is None else names[step.chosen],
            "ratio": step.ratio,
        })
    return steps


def default_model_path(rig, dataset_folder) -> Path:
    """``models/<rig>/<dataset folder name>.npz`` in the checkout."""
    from lfd_nodes.launch import ROOT

    return ROOT / "models" / rig / f"{Path(dataset_folder).resolve().name}.npz"


def _sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


# ----------------------------------------------------------------------------- the job
def learn(dataset_folder, out_path, *, rig, rate_hz=DEFAULT_RATE_HZ, n_states_range=DEFAULT_STATES,
          states_cap=DEFAULT_STATES_CAP,
          selection="mifs_u", k=3, phi=0.4, seed=0, split="train", inputs=topics.FT_COMPENSATED,
          outputs=topics.JOINT_COMMAND, decimation="mean", output_cutoff_hz=DEFAULT_OUTPUT_CUTOFF_HZ,
          output_kind=DEFAULT_OUTPUT_KIND, pose_lead_s=DEFAULT_POSE_LEAD_S, rate_window_s=DEFAULT_RATE_WINDOW_S,
          output_joints=None, start_motion_rad=DEFAULT_START_MOTION_RAD, sensitivity=True, progress=print):
    """Learn an HMM from a dataset folder and save it (see the module notes).

    Parameters
    ----------
    dataset_folder : str or path-like
    out_path : str or path-like
        The model file (``.npz``), overwritten atomically.
    rig : str
        Every bag must be of this rig.
    rate_hz : float
        Learning rate [Hz].
    n_states_range : (int, int)
        Smallest and largest number of states tried (inclusive).
    states_cap : int or None
        When the lowest BIC lies at the top of ``n_states_range``, the sweep is extended up to this
        number (:func:`bic_sweep`); None keeps to the range.
    selection : {"mifs_u", "threshold"}
        Algorithm 1 with ``k`` inputs, or Algorithm 2 with threshold ``phi``.
    k : int
    phi : float
    seed : int
        Seed of the k-means initialisation of every HMM.
    split : str
        Which bags train.
    inputs, outputs : str
        The wrench and joint-command topics (``inputs="ft_sensor/raw"`` for the plain arm rig).
    decimation : {"mean", "sample"}
        See :mod:`lfd_nodes.bag.dataset`.
    output_cutoff_hz : float or None
        Velocity outputs: cut-off of the zero-phase low-pass (:func:`intended_motion`);
        None learns the raw commands.
    output_kind : {"pose", "velocity"}
        The intended pose ``pose_lead_s`` ahead (:func:`pose_lead`) or the commanded velocities.
    pose_lead_s : float
    rate_window_s : float or None
        Window of the wrench rates offered to the selection (:func:`candidate_inputs`); None: wrench only.
    output_joints : sequence of str or None
        Model only these joints' outputs (the controller commands the others 0); None: every joint.
    start_motion_rad : float or None
        Drop each demonstration's samples from before the person's first move, a joint leaving the
        start pose by more than this (:func:`drop_hesitation`; module notes, "The person's
        hesitation"); None keeps every sample.
    sensitivity : bool
        Also report the BIC pick at 0.5× and 2× the learning rate.
    progress : callable(str)
        Receives one line per fitted number of states.

    Returns
    -------
    model : GaussianHMM
        The BIC pick, on standardised ``[selected inputs, outputs]``.
    report : dict
        The model file's header extra, plus ``model_path`` and ``model_sha256``.

    Raises
    ------
    DatasetError
        The dataset cannot be read (see :func:`load_dataset`).
    LearningError
        Bad settings or a fit that fails.
    """
    if rig in OWN_LEARNERS:
        raise LearnError(f"rig {rig!r} has its own learner: {OWN_LEARNERS[rig]}")
    n_states_range = parse_states(n_states_range)
    check_settings(rate_hz, selection, k, phi, output_cutoff_hz, output_kind, pose_lead_s, rate_window_s)
    if states_cap is not None and not (isinstance(states_cap, int) and states_cap >= 1):
        raise LearnError(f"states_cap {states_cap!r} must be an int >= 1, or None to keep to the range")
    check_start_motion(start_motion_rad)
    if output_kind == "pose":
        output_cutoff_hz = None   # the arm's measured pose carries no hand tremor worth filtering
    folder = Path(dataset_folder)
    out_path = Path(out_path)
    t_start = time.monotonic()
    load = dict(split=split, inputs=inputs, outputs=outputs, decimation=decimation, rig=rig,
                output_cutoff_hz=output_cutoff_hz, output_kind=output_kind, pose_lead_s=pose_lead_s,
                rate_window_s=rate_window_s, output_joints=None if output_joints is None else list(output_joints),
                start_motion_rad=None if start_motion_rad is None else float(start_motion_rad))
    data = load_training_data(folder, rate_hz=rate_hz, **dict(load, start_motion_rad=None))
    dropped = [0] * data.n_demos
    if start_motion_rad is not None:
        data, dropped = drop_hesitation(data, load["start_motion_rad"],
                                        hesitation_lead_periods(data.rate_hz, output_kind, pose_lead_s))
        progress(f"dropped each demonstration's samples before the person's first move (a joint > "
                 f"{start_motion_rad:g} rad from the start pose): median {np.median(dropped) / data.rate_hz:.2f} s, "
                 f"{sum(dropped)} samples in all")
    progress(f"{data.n_demos} demonstration(s), {data.n_samples} samples at {data.rate_hz:g} Hz from {folder}")
    for note in data.notes:
        progress(f"note: {note}")
    if np.ptp(data.outputs, axis=0).max() == 0:
        raise LearnError(f"{folder}: the commanded joint velocities ({data.topics['outputs']}) are constant in every "
                         "demonstration: there is no motion to learn")

    result = select_inputs(data, selection=selection, k=k, phi=phi)
    selected = list(result.selected)
    names = list(data.input_names)
    plain_mi = result.steps[0].mean_mi
    progress("selected inputs: " + ", ".join(f"{names[i]} (MI {plain_mi[i]:.3f} nats)" for i in selected))

    z, mean, scale = standardise(model_columns(data, selected))
    model, bic_rows = bic_sweep(z, data.lengths, n_states_range, seed=seed, progress=progress, extend_to=states_cap)
    n_states = int(model.n_states)
    progress(f"BIC pick: {n_states} states")

    checks = []
    if sensitivity:
        for factor in SENSITIVITY_FACTORS:
            rate = data.rate_hz * factor
            entry = {"factor": factor, "rate_hz": rate}
            try:
                other = load_training_data(folder, rate_hz=rate, **load)
                z_other, _, _ = standardise(model_columns(other, selected))
                best, rows = bic_sweep(z_other, other.lengths, n_states_range, seed=seed, progress=progress,
                                       tag=f"[{rate:g} Hz] ", extend_to=states_cap)
                entry.update(n_states=int(best.n_states), n_samples=other.n_samples, bic=rows)
            except (DatasetError, LearningError) as exc:
                entry.update(n_states=None, error=str(exc))
            progress(f"sensitivity: at {rate:g} Hz the BIC picks {entry['n_states']} states")
            checks.append(entry)

    config = {"rig": rig, "dataset": str(folder), "rate_hz": data.rate_hz, "n_states_range": list(n_states_range),
              "states_cap": states_cap, "selection": selection, "k": k if selection == "mifs_u" else None,
              "phi": phi if selection == "threshold" else None, "seed": seed, "split": split,
              "inputs": inputs, "outputs": outputs, "decimation": decimation, "hmm": HMM_SETTINGS,
              "output_cutoff_hz": output_cutoff_hz, "output_kind": output_kind,
              "pose_lead_s": pose_lead_s if output_kind == "pose" else None, "rate_window_s": rate_window_s,
              "output_joints": load["output_joints"], "start_motion_rad": load["start_motion_rad"]}
    columns = [names[i] for i in selected] + list(data.output_names)
    extra = {
        "model_format": MODEL_FORMAT, "model_format_version": MODEL_FORMAT_VERSION,
        "rig": rig,
        "learning_rate_hz": data.rate_hz,
        "decimation": decimation,
        "output_kind": output_kind,
        "output_lead_s": float(pose_lead_s) if output_kind == "pose" else None,
        "start_motion": (None if start_motion_rad is None else
                         {"threshold_rad": load["start_motion_rad"],
                          "lead_periods": hesitation_lead_periods(data.rate_hz, output_kind, pose_lead_s),
                          "dropped_samples": [int(d) for d in dropped]}),
        "output_filter": (None if output_cutoff_hz is None else
                          {"kind": "butterworth_zero_phase", "order": OUTPUT_FILTER_ORDER,
                           "cutoff_hz": float(output_cutoff_hz)}),
        "features": {
            "candidates": names,
            "selected": [names[i] for i in selected],
            "selected_indices": selected,
            "outputs": list(data.output_names),
            "joints": list(data.joint_names),
            "columns": columns,
            "input_columns": list(range(len(selected))),
            "output_columns": list(range(len(selected), len(columns))),
            "topics": data.topics,
            **({"rate_window_s": float(rate_window_s)} if rate_window_s is not None else {}),
        },
        **({"servo": {"gain_per_s": DEFAULT_SERVO_GAIN_PER_S}} if output_kind == "pose" else {}),
        "scaling": {"columns": columns, "mean": mean.tolist(), "scale": scale.tolist()},
        "n_states": n_states,
        "bic": bic_rows,
        "sensitivity": checks,
        "selection": {"method": selection, "k": config["k"], "phi": config["phi"], "bins": result.bins,
                      "mi_table": {"inputs": names, "outputs": list(data.output_names),
                                   "mi": np.asarray(result.steps[0].mi).tolist()},
                      "steps": _selection_tables(result, names)},
        "training": {"n_demos": data.n_demos, "n_samples": data.n_samples, "lengths": data.lengths.tolist(),
                     "log_likelihood": float(model.score(z, data.lengths)), "converged": bool(model.converged_)},
        "provenance": {
            "bags": [{"name": Path(p).name, "sha256": s, "index": m.index, "split": m.split, "seed": m.seed,
                      "outcome": m.outcome, "recorded_by": m.software_version, "config_hash": m.config_hash}
                     for p, s, m in zip(data.bags, data.sha256, data.metadata)],
            "dataset_notes": list(data.notes),
            "config": config,
            "config_hash": config_hash(config),
            "git_sha": git_sha(),
            "lfd_nodes_version": __version__,
        },
    }
    save_model(out_path, model, header_extra=extra)
    report = dict(extra, model_path=str(out_path), model_sha256=_sha256(out_path),
                  seconds=round(time.monotonic() - t_start, 2))
    progress(f"model: {out_path}")
    return model, report


# ----------------------------------------------------------------------------- command line
def bic_range_note(report) -> str:
    """``""``, or why the states tried go past the range asked for (an extended sweep), or that the
    pick is the top of a range that was not extended (the curve may fall further: the pick is the
    range's, not the criterion's; module notes, "Numbers of states"). ``report``: a learner's report
    or a model header's extra (``bic`` rows, ``n_states``, ``provenance.config``)."""
    cfg = (report.get("provenance") or {}).get("config") or {}
    asked = cfg.get("n_states_range")
    tried = report["bic"][-1]["n_states"]
    if not asked or tried <= asked[1]:
        if len(report["bic"]) > 1 and report["n_states"] == tried:
            return f"; the lowest BIC is at the top of the range tried ({tried}), which was not extended"
        return ""
    note = f", extended from {asked[0]}..{asked[1]}: its lowest BIC was at {asked[1]}"
    if report["n_states"] == tried and tried == cfg.get("states_cap"):
        note += f"; the pick is at the cap {tried}"
    return note


def format_summary(report) -> str:
    """The CLI's summary: selected inputs with their MI, the BIC pick, the model path."""
    sel = report["selection"]
    first = sel["steps"][0]
    mi = dict(zip(first["candidates"], first["mean_mi"]))
    at_pick = {s["chosen"]: s["mean_mi"][s["candidates"].index(s["chosen"])] for s in sel["steps"] if s["chosen"]}
    rule = f"k={sel['k']}" if sel["method"] == "mifs_u" else f"phi={sel['phi']}"
    lines = [f"learned {report['rig']}: {report['training']['n_demos']} demonstrations, "
             f"{report['training']['n_samples']} samples at {report['learning_rate_hz']:g} Hz",
             f"selected inputs ({sel['method']}, {rule}):"]
    for name in report["features"]["selected"]:
        lines.append(f"  {name:3s} I(x;Y) = {mi[name]:.3f} nats, {at_pick[name]:.3f} when chosen")
    best = min(report["bic"], key=lambda r: r["bic"])
    lines.append(f"BIC pick: {report['n_states']} states (BIC {best['bic']:.1f}; tried "
                 f"{report['bic'][0]['n_states']}..{report['bic'][-1]['n_states']}{bic_range_note(report)})")
    for check in report["sensitivity"]:
        lines.append(f"  at {check['rate_hz']:g} Hz: " + (f"{check['n_states']} states" if check["n_states"]
                                                          else f"failed ({check.get('error')})"))
    lines.append(f"model: {report['model_path']} (sha256 {report['model_sha256'][:16]}...)")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("rig", choices=["arm", "ball_in_box", *OWN_LEARNERS])   # the other two: their learners named
    ap.add_argument("dataset", type=Path, help="folder of demonstration bags")
    ap.add_argument("--out", type=Path, default=None, help="model file (default models/<rig>/<dataset name>.npz in the checkout)")
    ap.add_argument("--rate", type=float, default=DEFAULT_RATE_HZ, help=f"learning rate, Hz (default {DEFAULT_RATE_HZ:g})")
    ap.add_argument("--states", default=f"{DEFAULT_STATES[0]}:{DEFAULT_STATES[1]}", help="numbers of states tried, MIN:MAX")
    ap.add_argument("--states-cap", type=int, default=DEFAULT_STATES_CAP,
                    help=f"extend the sweep up to this many states when the lowest BIC is at MAX (default "
                         f"{DEFAULT_STATES_CAP}; 0 = keep to MIN:MAX)")
    ap.add_argument("--selection", choices=SELECTIONS, default="mifs_u")
    ap.add_argument("--k", type=int, default=3, help="inputs kept by MIFS-U (Algorithm 1)")
    ap.add_argument("--phi", type=float, default=0.4, help="threshold of Algorithm 2")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--split", default="train")
    ap.add_argument("--inputs", default=topics.FT_COMPENSATED, help="wrench topic (ft_sensor/raw for the arm rig)")
    ap.add_argument("--outputs", default=topics.JOINT_COMMAND)
    ap.add_argument("--output-cutoff", type=float, default=DEFAULT_OUTPUT_CUTOFF_HZ,
                    help=f"Hz, zero-phase low-pass on the demonstrated joint velocities (default "
                         f"{DEFAULT_OUTPUT_CUTOFF_HZ:g}; 0 = learn the raw commands)")
    ap.add_argument("--output-kind", choices=OUTPUT_KINDS, default=DEFAULT_OUTPUT_KIND,
                    help=f"pose: the intended pose --pose-lead s ahead; velocity: the commanded joint velocities "
                         f"(default {DEFAULT_OUTPUT_KIND})")
    ap.add_argument("--pose-lead", type=float, default=DEFAULT_POSE_LEAD_S, help=f"s (default {DEFAULT_POSE_LEAD_S:g})")
    ap.add_argument("--rate-window", type=float, default=DEFAULT_RATE_WINDOW_S or 0.0,
                    help=f"s, window of the wrench rates offered to the MI selection as candidates (default 0 = "
                         f"the wrench only; tried: {RATE_WINDOW_S:g})")
    ap.add_argument("--output-joints", default="", help="comma-separated joints to model (default: every joint)")
    ap.add_argument("--start-motion", type=float, default=DEFAULT_START_MOTION_RAD or 0.0,
                    help=f"rad: drop each demonstration's samples from before the person's first move, a joint "
                         f"leaving the start pose by more than this (default 0 = keep every sample; tried: "
                         f"{START_MOTION_RAD:g})")
    ap.add_argument("--no-sensitivity", action="store_true", help="skip the 0.5x / 2x learning-rate check")
    a = ap.parse_args(argv)
    out = a.out or default_model_path(a.rig, a.dataset)
    try:
        _, report = learn(a.dataset, out, rig=a.rig, rate_hz=a.rate, n_states_range=a.states,
                          states_cap=a.states_cap or None, selection=a.selection,
                          k=a.k, phi=a.phi, seed=a.seed, split=a.split, inputs=a.inputs, outputs=a.outputs,
                          output_cutoff_hz=a.output_cutoff or None, output_kind=a.output_kind,
                          pose_lead_s=a.pose_lead, rate_window_s=a.rate_window or None,
                          output_joints=[j for j in a.output_joints.split(",") if j] or None,
                          start_motion_rad=a.start_motion or None, sensitivity=not a.no_sensitivity, progress=lambda line: print(line, flush=True))
    except (DatasetError, LearningError) as exc:
        print(f"learn: {exc}", file=sys.stderr)
        return 1
    print(format_summary(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Gaussian hidden Markov model fitted by Baum–Welch (thesis §4.3.1, Eqs. (4.7)–(4.10)).

Design (why it is fast in pure numpy)
-------------------------------------
The emission log-likelihoods ``log b_j(δ_t)`` of all samples are computed at
once (Cholesky, ``_gauss``). The scaled forward–backward recursion
(Rabiner's scaling: ``α̂_t = α_t / p(δ_1..δ_t)``, ``c_t = p(δ_t | δ_1..δ_{t-1})``)
is a chain of small matrix products ``α̂_t ∝ α̂_{t-1} A diag(b_t)``, so it is
evaluated *blocked*: the demonstrations are padded to one length and every
sequence is cut into ``C`` chunks of ``L`` steps. Then

1. one pass over the ``L`` steps of all chunks at once forms each chunk's
   (normalised) product matrix ``P_c = Π_t A diag(b_t)``;
2. a pass over the ``C`` chunks carries the exact ``α̂`` across chunk
   boundaries (batched over demonstrations);
3. one more pass over ``L`` steps of all chunks at once runs the ordinary
   scaled recursion from those exact starting vectors.

Step 3 reproduces the textbook scaled recursion exactly (same ``α̂_t`` and
``c_t``), so the log-likelihood ``Σ log c_t`` is unchanged; only the number
of Python-level steps drops from ``T`` to about ``2L + C`` (~``2√(2T)``).
The backward pass is blocked the same way with the exact ``c_t`` known.
Padded steps have ``b = 1`` and ``c = 1``, which leaves ``β̂ = 1`` at each
sequence end because ``A`` is row-stochastic.

Robustness choices
------------------
* ``reg_covar`` is added to every covariance diagonal (a constant channel).
* A state whose posterior mass falls below ``1e-8 N`` keeps its previous
  mean, covariance and transition row (re-seeding would change the
  likelihood abruptly; keeping is the EM-consistent choice since such a
  state contributes nothing to the expected complete log-likelihood).
* ``min_transition`` floors every transition probability (then rows are
  renormalised) so that a transition never seen in training does not make
  a reproduction impossible; set it to 0 for the exact Baum–Welch update.
  It does not floor a structural zero, an entry of ``π`` or ``A`` that is
  exactly 0 in the parameters EM starts from (the left-to-right start of
  :func:`left_to_right_init`; the k-means start has none): Baum–Welch's
  ``ξ`` of such a transition is 0, so the exact update keeps it 0, while a
  floored one can grow under EM into a transition the topology forbids.
  Measured before this rule (2026-12-21): a 14-state left-to-right fit of
  the pouring test's execution grew a backward transition to 0.017, and
  the pouring HMM learned on ``data/pouring/s22`` skips of up to 0.05 (1 → 5).
  GMRa applies its own floor at reproduction (:class:`~lfd_nodes.learning.gmr.GMRa`).
* Non-finite input raises :class:`LearningError` naming the sample index.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from . import _gauss
from ._base import EstimatorMixin, check_lengths, json_param
from ._kmeans import kmeans
from .errors import ConvergenceWarning, LearningError
from .gmm import _initial_params_from_labels, relative_change_converged
from .model_io import check_shapes, register_model


# ---------------------------------------------------------------------------
# Padding helpers
# ---------------------------------------------------------------------------
def pad_sequences(values: np.ndarray, lengths: np.ndarray, fill: float = 0.0):
    """Stack ragged sequences into a padded array.

    Parameters
    ----------
    values : ndarray, shape (N, ...)
        Samples of all sequences, stacked.
    lengths : ndarray of int, shape (M,)

    Returns
    -------
    padded : ndarray, shape (M, T_max, ...)
        A view of ``values`` when all lengths are equal, else a copy.
    valid : ndarray of bool, shape (M, T_max)
    """
    m, t_max = lengths.size, int(lengths.max())
    valid = np.arange(t_max)[None, :] < lengths[:, None]
    if (lengths == t_max).all():
        return values.reshape((m, t_max) + values.shape[1:]), valid
    padded = np.full((m, t_max) + values.shape[1:], fill, dtype=values.dtype)
    padded[valid] = values
    return padded, valid


def _chunk_length(n_seq: int, t_steps: int, n_states: int) -> int:
    """Block length for :func:`forward_backward` from a rough cost model.

    The plain recursion costs ~``2T`` Python steps of ~3 µs plus ~30 ns per
    element of the (M, K) batch; blocking with ``L ≈ sqrt(T/2)`` needs only
    ~``4L + 2T/L`` steps but does ~``K`` times more arithmetic (K × K chunk
    products, ~20 ns per element). Constants measured on the 2-core Xeon of
    ``bench/bench_hmm.py``; the choice only affects speed, never results.
    """
    t_steps = max(t_steps, 1)
    el = max(1, int(np.ceil(np.sqrt(t_steps / 2.0))))
    n_chunks = -(-t_steps // el)
    plain = 2 * t_steps * (3e-6 + 30e-9 * n_seq * n_states)
    blocked = (4 * el + 2 * n_chunks) * 4e-6 + 2 * 20e-9 * n_seq * t_steps * n_states**2
    return el if blocked < plain else t_steps


def _renorm_period(transmat: np.ndarray) -> int:
    """Steps between renormalisations of the chunk products.

    With the per-step emission shift the largest ``b_j`` is 1, so one step
    changes a product's total mass by a factor in ``[a_min^2, K / a_min]``
    (``a_min`` the smallest transition probability); renormalising every
    ``600 / (2 |ln a_min| + ln K)`` steps keeps it within ``e^{±600}``.
    """
    a_min = float(transmat.min())
    if a_min <= 0.0:
        return 1
    per_step = 2.0 * -np.log(a_min) + np.log(transmat.shape[0])
    return max(1, int(600.0 / per_step)) if per_step > 1e-3 else 1 << 30


def _row_max(values: np.ndarray) -> np.ndarray:
    """``values.max(axis=-1)`` for a short last axis (faster as K elementwise maxima)."""
    out = values[..., 0].copy()
    for j in range(1, values.shape[-1]):
        np.maximum(out, values[..., j], out=out)
    return out


# ---------------------------------------------------------------------------
# Blocked scaled forward–backward (Eqs. (4.7)–(4.10) with scaling)
# ---------------------------------------------------------------------------
def forward_backward(log_frame: np.ndarray, lengths: np.ndarray, startprob: np.ndarray,
                     transmat: np.ndarray, *, chunk: int | None = None, backward: bool = True):
    """Scaled forward–backward over many sequences at once.

    Parameters
    ----------
    log_frame : ndarray, shape (N, K)
        Emission log-likelihoods ``log b_j(δ_t)`` of the stacked samples (nats).
    lengths : ndarray of int, shape (M,)
    startprob : ndarray, shape (K,)
        ``π`` of Eq. (4.9).
    transmat : ndarray, shape (K, K)
        ``a_ij``, rows sum to 1.
    chunk : int, optional
        Block length ``L``; default from :func:`_chunk_length`.
        ``chunk >= T_max`` gives the plain step-by-step recursion, which is
        also what a ``transmat`` with exact zeros always gets (see Notes).
    backward : bool
        If False only the forward pass runs (scoring).

    Returns
    -------
    log_likelihood : ndarray, shape (M,)
        ``log p(δ_1..δ_T | λ)`` of each sequence (nats).
    posteriors : ndarray, shape (N, K) or None
        ``γ_t(i)`` of Eq. (4.8), stacked like ``log_frame``.
    xi_sum : ndarray, shape (K, K) or None
        ``Σ_m Σ_t ξ_t(i, j)`` of Eq. (4.7).

    Notes
    -----
    Exact zeros in ``transmat`` (the structural zeros a left-to-right model
    keeps, :func:`update_transitions`) break two things the scaled blocked
    recursion relies on, so both are handled here (found 2026-12-21 by a
    review against a log-space recursion):

    * the rows of a chunk product ``P_c`` (one per state the chunk starts
      in) can then differ by more than the float range, and normalising
      ``P_c`` as a whole let the row of the state the filter is in underflow
      to 0 (a valid sequence refused as "zero probability"). Such a matrix
      runs the plain step-by-step recursion, which has no chunk products;
    * a state the past has ruled out (``α̂_t(j) = 0`` exactly, e.g. an earlier
      state of a left-to-right model after the sequence has left it) has a
      scaled ``β̂_t(j)`` that grows by ``b_j / c_t`` per step and overflows,
      so ``γ = α̂ β̂`` was ``0 · inf = NaN``. ``β̂_t(j)`` is set to 0 wherever
      ``α̂_t(j) = 0``: exact, since such a state carries no posterior mass and
      every ``ξ`` term through it has a factor that is 0.
    """
    n, k = log_frame.shape
    transmat = np.ascontiguousarray(transmat, dtype=float)
    trans_t = np.ascontiguousarray(transmat.T)
    ones_k = np.ones(k)
    lp, valid = pad_sequences(log_frame, lengths)
    m, t_max = valid.shape
    all_valid = bool(valid.all())
    # Per-step shift so the largest emission is 1: avoids exp underflow; the
    # shift is added back to the log-likelihood.
    shift = _row_max(lp)
    frame = np.exp(lp - shift[:, :, None])
    if not all_valid:
        shift[~valid] = 0.0
        frame[~valid] = 1.0

    alpha0 = startprob[None, :] * frame[:, 0]
    c0 = alpha0 @ ones_k
    if (c0 <= 0).any():
        raise LearningError("a sequence has zero probability at its first sample under startprob; "
                            "increase min_transition or check startprob")
    alpha0 /= c0[:, None]

    steps = t_max - 1
    if steps > 0:
        el = min(chunk or _chunk_length(m, steps, k), steps)
        if transmat.min() <= 0.0:
            el = steps          # exact zeros: step by step (Notes)
        n_chunks = -(-steps // el)
        period = _renorm_period(transmat)
        # rec[l, m, c] = b(δ at step 1 + c L + l) of sequence m: time-major in
        # the block so every step touches one contiguous (M, C, K) slab.
        rec = np.ones((m, n_chunks * el, k))
        rec[:, :steps] = frame[:, 1:]
        rec = np.ascontiguousarray(rec.reshape(m, n_chunks, el, k).transpose(2, 0, 1, 3))

        # 1. chunk products P_c = prod_t A diag(b_t) (normalised now and then)
        if n_chunks > 1:
            shape = (m, n_chunks - 1, k, k)
            prod = np.broadcast_to(np.eye(k), shape).copy()
            for l in range(el):
                # stacked (.., K, K) @ (K, K) as one (.. * K, K) @ (K, K) BLAS call
                prod = (prod.reshape(-1, k) @ transmat).reshape(shape)
                prod *= rec[l, :, :-1, None, :]
                if (l + 1) % period == 0 or l == el - 1:
                    prod /= prod.sum(axis=(2, 3), keepdims=True)
        # 2. exact α̂ at chunk starts
        starts = np.empty((m, n_chunks, k))
        a = alpha0
        starts[:, 0] = a
        for c in range(1, n_chunks):
            a = np.matmul(a[:, None, :], prod[:, c - 1])[:, 0]
            a /= (a @ ones_k)[:, None]
            starts[:, c] = a
        # 3. scaled recursion inside all chunks at once
        alpha_rec = np.empty((el, m, n_chunks, k))
        scale_rec = np.empty((el, m, n_chunks))
        a = starts
        for l in range(el):
            a = a @ transmat
            a *= rec[l]
            s = a @ ones_k
            a /= s[:, :, None]
            alpha_rec[l] = a
            scale_rec[l] = s
        alpha = np.empty((m, t_max, k))
        alpha[:, 0] = alpha0
        alpha[:, 1:] = alpha_rec.transpose(1, 2, 0, 3).reshape(m, -1, k)[:, :steps]
        scale = np.empty((m, t_max))
        scale[:, 0] = c0
        scale[:, 1:] = scale_rec.transpose(1, 2, 0).reshape(m, -1)[:, :steps]
    else:
        alpha = alpha0[:, None]
        scale = c0[:, None]
    if not all_valid:
        scale[~valid] = 1.0
    if not (scale > 0).all():
        bad_m, bad_t = np.argwhere(~(scale > 0))[0]
        raise LearningError(f"sequence {bad_m} has zero probability at step {bad_t}; "
                            "increase min_transition or reg_covar")
    log_likelihood = np.log(scale).sum(axis=1) + shift.sum(axis=1)
    if not backward:
        return log_likelihood, None, None

    beta = np.empty((m, t_max, k))
    beta[:, -1] = 1.0
    if steps > 0:
        # β̂_{u-1} = A diag(b_u / c_u) β̂_u for u = 1..T-1, blocked like the forward pass.
        sc = np.ones((m, n_chunks * el))
        sc[:, :steps] = scale[:, 1:]
        rec /= sc.reshape(m, n_chunks, el).transpose(2, 0, 1)[:, :, :, None]
        ratio = rec  # ratio[l, m, c] = b_u / c_u
        ends = np.empty((m, n_chunks, k))
        ends[:, -1] = 1.0
        if n_chunks > 1:
            # Kept transposed, qt_c = Q_c^T, so each step is one (.. * K, K) @ (K, K)
            # product: Q <- A diag(r) Q  <=>  qt <- qt diag(r) A^T.
            shape = (m, n_chunks - 1, k, k)
            qt = np.broadcast_to(np.eye(k), shape).copy()
            log_q = np.zeros((m, n_chunks - 1))
            for i, l in enumerate(range(el - 1, -1, -1)):
                qt *= ratio[l, :, 1:, None, :]
                qt = (qt.reshape(-1, k) @ trans_t).reshape(shape)
                if (i + 1) % period == 0 or l == 0:
                    qmax = qt.max(axis=(2, 3))
                    qt /= qmax[:, :, None, None]
                    log_q += np.log(qmax)
            b = ends[:, -1]
            q_scale = np.exp(log_q)
            for c in range(n_chunks - 1, 0, -1):
                b = np.matmul(b[:, None, :], qt[:, c - 1])[:, 0] * q_scale[:, c - 1, None]
                b = np.where(alpha_rec[el - 1, :, c - 1] > 0.0, b, 0.0)    # ruled-out states (Notes)
                ends[:, c - 1] = b
        beta_rec = np.empty((el, m, n_chunks, k))
        b = ends
        for l in range(el - 1, -1, -1):
            b = np.where(alpha_rec[l] > 0.0, b, 0.0)       # ruled-out states carry no β (Notes)
            beta_rec[l] = b
            b = (ratio[l] * b) @ trans_t
        beta[:, 0] = np.where(alpha0 > 0.0, b[:, 0], 0.0)
        beta[:, 1:] = beta_rec.transpose(1, 2, 0, 3).reshape(m, -1, k)[:, :steps]

    gamma = alpha * beta
    gamma /= (gamma @ ones_k)[:, :, None]
    posteriors = gamma.reshape(n, k) if all_valid else gamma[valid]
    # Σ_t ξ_t(i,j) = a_ij Σ_t α̂_t(i) b_{t+1}(j) β̂_{t+1}(j) / c_{t+1}   (Eq. (4.7))
    if t_max > 1:
        w = frame[:, 1:] * beta[:, 1:]
        w /= scale[:, 1:, None]
        if not all_valid:
            w[~valid[:, 1:]] = 0.0
        xi_sum = transmat * (alpha[:, :-1].reshape(-1, k).T @ w.reshape(-1, k))
    else:
        xi_sum = np.zeros((k, k))
    return log_likelihood, posteriors, xi_sum


def viterbi(log_frame: np.ndarray, lengths: np.ndarray, startprob: np.ndarray, transmat: np.ndarray):
    """Most likely state path of each sequence (log-space Viterbi, batched over sequences).

    Parameters
    ----------
    log_frame : ndarray, shape (N, K)
    lengths : ndarray of int, shape (M,)
    startprob : ndarray, shape (K,)
    transmat : ndarray, shape (K, K)

    Returns
    -------
    log_prob : ndarray, shape (M,)
        Log-probability of each best path (nats).
    states : ndarray of int, shape (N,)
    """
    lp, valid = pad_sequences(log_frame, lengths)
    m, t_max, k = lp.shape
    with np.errstate(divide="ignore"):
        log_a = np.log(transmat)
        delta = np.log(startprob)[None, :] + lp[:, 0]
    back = np.zeros((m, t_max, k), dtype=np.intp)
    for t in range(1, t_max):
        cand = delta[:, :, None] + log_a[None]
        arg = cand.argmax(axis=1)
        new = np.take_along_axis(cand, arg[:, None, :], axis=1)[:, 0] + lp[:, t]
        live = valid[:, t, None]
        delta = np.where(live, new, delta)
        back[:, t] = np.where(live, arg, np.arange(k)[None, :])
    path = np.empty((m, t_max), dtype=np.intp)
    path[:, -1] = delta.argmax(axis=1)
    for t in range(t_max - 1, 0, -1):
        path[:, t - 1] = back[np.arange(m), t, path[:, t]]
    # For a short sequence the padded tail repeats its last state, so the path
    # read back from T_max is the path from its true end.
    return delta.max(axis=1), path[valid]


# ---------------------------------------------------------------------------
# The estimator
# ---------------------------------------------------------------------------
def _normalize_rows(mat: np.ndarray, floor: float, keep_zero=None) -> np.ndarray:
    """Rows of ``mat`` floored at ``floor`` (but the entries ``keep_zero`` marks, which stay 0) and
    renormalised to sum to 1."""
    if floor > 0:
        mat = np.maximum(mat, floor)
    if keep_zero is not None:
        mat = np.where(keep_zero, 0.0, mat)
    return mat / mat.sum(axis=-1, keepdims=True)


def update_transitions(est, lengths, gamma, xi_sum) -> None:
    """M-step for ``π`` and ``a_ij`` (thesis §4.3.1), in place on ``est``.

    ``π_i = Σ_m γ_1^m(i) / M`` and ``a_ij = Σ ξ_t(i,j) / Σ_j Σ ξ_t(i,j)``;
    a state that lost its data keeps its old row; then every entry but the
    structural zeros is floored at ``est.min_transition`` and rows
    renormalised. A structural zero is an entry that is exactly 0 in the
    parameters the step starts from (the left-to-right start of
    :func:`left_to_right_init`, or one set by hand): its ``ξ`` is 0, so the
    exact update keeps it 0, and it stays 0 (module notes, "Robustness choices").
    """
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    est.startprob_ = _normalize_rows(gamma[starts].sum(axis=0), est.min_transition,
                                     keep_zero=np.asarray(est.startprob_) == 0)
    rows = xi_sum.sum(axis=1)
    lost = rows <= 1e-12 * gamma.shape[0]
    trans = np.where(lost[:, None], est.transmat_, xi_sum / np.where(lost, 1.0, rows)[:, None])
    est.transmat_ = _normalize_rows(trans, est.min_transition, keep_zero=np.asarray(est.transmat_) == 0)


def baum_welch(est, X, lengths, e_step, m_step):
    """EM loop shared by the HMM estimators, with the stopping rule of Eq. (4.4).

    Parameters
    ----------
    est : estimator
        Has ``max_iter`` and ``tol``; gets ``converged_``, ``n_iter_``,
        ``log_likelihood_history_`` and ``lower_bound_``.
    X : ndarray, shape (N, D)
    lengths : ndarray of int, shape (M,)
    e_step : callable ``(X, lengths) -> (loglik (M,), gamma (N, K), xi_sum (K, K))``
    m_step : callable ``(X, lengths, gamma, xi_sum) -> None``

    Returns
    -------
    est
    """
    history = []
    est.converged_ = False
    est.n_iter_ = 0
    for it in range(est.max_iter + 1):
        loglik, gamma, xi_sum = e_step(X, lengths)
        history.append(float(loglik.sum()))
        if it > 0 and est.tol > 0 and relative_change_converged(history[-2], history[-1], est.tol):
            est.converged_ = True
            break
        if it == est.max_iter:
            break
        m_step(X, lengths, gamma, xi_sum)
        est.n_iter_ = it + 1
    est.log_likelihood_history_ = np.array(history)
    est.lower_bound_ = history[-1]
    if not est.converged_ and est.tol > 0:
        warnings.warn(f"{type(est).__name__} Baum-Welch did not converge in {est.max_iter} iterations; "
                      f"log-likelihood history (last 5): {history[-5:]}", ConvergenceWarning, stacklevel=3)
    return est


@register_model
class GaussianHMM(EstimatorMixin):
    """Ergodic HMM with full-covariance Gaussian emissions ``b_j = N(μ_j, Σ_j)`` (thesis §4.3.1).

    Parameters
    ----------
    n_states : int
        Number of states ``N_c``.
    reg_covar : float
        Added to every covariance diagonal (data units squared).
    max_iter : int
        Maximum Baum–Welch iterations.
    tol : float
        Relative log-likelihood change of Eq. (4.4) (``|ΔL| <= tol |L|``) to stop;
        0 runs all ``max_iter`` iterations.
    random_state : None or int
        Seed of the k-means++ initialisation.
    min_transition : float
        Floor on every ``a_ij`` and ``π_i`` after each M-step (rows renormalised).
    n_init : int
        k-means++ restarts of the initialisation (lowest inertia kept).

    Attributes
    ----------
    startprob_ : ndarray, shape (K,)
    transmat_ : ndarray, shape (K, K)
    means_ : ndarray, shape (K, D)
    covars_ : ndarray, shape (K, D, D)
    converged_ : bool
    n_iter_ : int
    log_likelihood_history_ : ndarray, shape (n_iter_ + 1,)
        Total training log-likelihood (nats) of the initial model and after
        each iteration; never decreases for ``min_transition=0``.
    lower_bound_ : float
        Last entry of the history.

    Notes
    -----
    Initialisation (``init_from_data``): k-means++ on all samples gives means
    and covariances; ``π`` and ``A`` are the smoothed counts of the k-means
    labels (first labels, label transitions), which is an ergodic start
    (every entry > 0).
    """

    _fitted_attrs = ("startprob_", "transmat_", "means_", "covars_")

    def __init__(self, *, n_states: int = 1, reg_covar: float = 1e-6, max_iter: int = 100,
                 tol: float = 1e-6, random_state=None, min_transition: float = 1e-6, n_init: int = 5):
        self.n_states = n_states
        self.reg_covar = reg_covar
        self.max_iter = max_iter
        self.tol = tol
        self.random_state = random_state
        self.min_transition = min_transition
        self.n_init = n_init

    # -- initialisation -----------------------------------------------------------
    def _validate_hyper(self, n_samples: int) -> None:
        if not 1 <= int(self.n_states) <= n_samples:
            raise LearningError(f"n_states={self.n_states} must be between 1 and n_samples={n_samples}")
        if self.reg_covar < 0:
            raise LearningError(f"reg_covar={self.reg_covar} must be >= 0")
        if not 0 <= self.min_transition < 1.0 / max(int(self.n_states), 1):
            raise LearningError(f"min_transition={self.min_transition} must be in [0, 1/n_states)")

    def init_from_data(self, X, lengths=None):
        """Set initial parameters from k-means (what ``fit`` starts from); returns self."""
        X = _gauss.check_data(X, lengths=lengths)
        lengths = check_lengths(lengths, X.shape[0])
        self._validate_hyper(X.shape[0])
        k = int(self.n_states)
        _, labels = kmeans(X, k, random_state=self.random_state, n_init=self.n_init)
        _, self.means_, self.covars_ = _initial_params_from_labels(X, labels, k, self.reg_covar)
        starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        self.startprob_ = _normalize_rows(np.bincount(labels[starts], minlength=k) + 1.0, 0.0)
        counts = np.ones((k, k))
        first = np.ones(X.shape[0], dtype=bool)
        first[starts] = False
        np.add.at(counts, (labels[:-1][first[1:]], labels[1:][first[1:]]), 1.0)
        self.transmat_ = _normalize_rows(counts, 0.0)
        return self

    # -- EM -------------------------------------------------------------------------
    def _log_frame(self, X):
        return _gauss.log_gaussian(X, self.means_, self.covars_)

    def _e_step(self, X, lengths):
        return forward_backward(self._log_frame(X), lengths, self.startprob_, self.transmat_)

    def _m_step(self, X, lengths, gamma, xi_sum):
        update_transitions(self, lengths, gamma, xi_sum)
        _, self.means_, self.covars_, _ = _gauss.weighted_gaussian_params(
            X, gamma, self.reg_covar, old_means=self.means_, old_covars=self.covars_)

    def fit(self, X, lengths=None, *, init: bool = True):
        """Fit by Baum–Welch over all demonstrations (Eqs. (4.7)–(4.10)).

        Parameters
        ----------
        X : array_like, shape (N, D)
            Stacked demonstrations.
        lengths : array_like of int, shape (M,), optional
            Samples per demonstration; default one sequence.
        init : bool
            If False, start from the parameters already set (e.g. by hand).

        Returns
        -------
        self
        """
        X = _gauss.check_data(X, lengths=lengths)
        lengths = check_lengths(lengths, X.shape[0])
        if init:
            self.init_from_data(X, lengths)
        else:
            self._check_fitted()
            self._validate_hyper(X.shape[0])
        return baum_welch(self, X, lengths, self._e_step, self._m_step)

    # -- inference --------------------------------------------------------------------
    def _prepare(self, X, lengths):
        self._check_fitted()
        X = _gauss.check_data(X, lengths=lengths)
        if X.shape[1] != self.means_.shape[1]:
            raise LearningError(f"X has {X.shape[1]} features, the model {self.means_.shape[1]}")
        return X, check_lengths(lengths, X.shape[0])

    def score(self, X, lengths=None) -> float:
        """Total log-likelihood ``Σ_m log p(O_m | λ)`` (nats)."""
        X, lengths = self._prepare(X, lengths)
        loglik, _, _ = forward_backward(self._log_frame(X), lengths, self.startprob_, self.transmat_,
                                        backward=False)
        return float(loglik.sum())

    def score_samples(self, X, lengths=None):
        """Total log-likelihood and state posteriors.

        Returns
        -------
        log_likelihood : float
            Nats.
        posteriors : ndarray, shape (N, K)
            ``γ_t(i)`` of Eq. (4.8).
        """
        X, lengths = self._prepare(X, lengths)
        loglik, gamma, _ = forward_backward(self._log_frame(X), lengths, self.startprob_, self.transmat_)
        return float(loglik.sum()), gamma

    def predict_proba(self, X, lengths=None) -> np.ndarray:
        """State posteriors ``γ_t(i)``, shape (N, K)."""
        return self.score_samples(X, lengths)[1]

    def decode(self, X, lengths=None):
        """Viterbi path: ``(log_prob (nats, summed over sequences), states (N,))``."""
        X, lengths = self._prepare(X, lengths)
        logp, states = viterbi(self._log_frame(X), lengths, self.startprob_, self.transmat_)
        return float(logp.sum()), states

    def predict(self, X, lengths=None) -> np.ndarray:
        """Most likely state sequence (Viterbi), shape (N,)."""
        return self.decode(X, lengths)[1]

    def n_parameters(self) -> int:
        """Free parameters: ``(K-1) + K(K-1)`` + means and full covariances."""
        self._check_fitted()
        k, d = self.means_.shape
        return (k - 1) + k * (k - 1) + _gauss.n_full_gaussian_params(k, d)

    def bic(self, X, lengths=None) -> float:
        """BIC ``-2 log L + n_p log N`` with ``N`` the number of samples (lower is better)."""
        X, lengths = self._prepare(X, lengths)
        return -2.0 * self.score(X, lengths) + self.n_parameters() * np.log(X.shape[0])

    def sample(self, n_samples: int, *, random_state=None):
        """Draw one sequence: ``(X (n_samples, D), states (n_samples,))``."""
        self._check_fitted()
        rng = np.random.default_rng(random_state)
        k, d = self.means_.shape
        chols = _gauss.cholesky_covars(self.covars_)
        states = np.empty(n_samples, dtype=int)
        states[0] = rng.choice(k, p=self.startprob_)
        for t in range(1, n_samples):
            states[t] = rng.choice(k, p=self.transmat_[states[t - 1]])
        noise = rng.standard_normal((n_samples, d))
        X = self.means_[states] + np.einsum("nij,nj->ni", chols[states], noise)
        return X, states

    # -- model files ------------------------------------------------------------------
    _array_spec = {"startprob_": ("K",), "transmat_": ("K", "K"), "means_": ("K", "D"),
                   "covars_": ("K", "D", "D"), "log_likelihood_history_": ("H",)}

    def _to_arrays(self):
        self._check_fitted()
        params = {k: json_param(v) for k, v in self.get_params().items()}
        params.update(converged_=bool(getattr(self, "converged_", False)),
                      n_iter_=int(getattr(self, "n_iter_", 0)))
        arrays = {name: getattr(self, name, np.zeros(0)) for name in self._array_spec}
        return params, arrays

    @classmethod
    def _from_arrays(cls, params, arrays):
        check_shapes(arrays, cls._array_spec)
        model = cls(**{k: params[k] for k in cls._param_names()})
        for name in cls._array_spec:
            setattr(model, name, np.asarray(arrays[name], dtype=float))
        model.converged_ = bool(params["converged_"])
        model.n_iter_ = int(params["n_iter_"])
        hist = model.log_likelihood_history_
        model.lower_bound_ = float(hist[-1]) if hist.size else float("nan")
        if not np.allclose(model.transmat_.sum(axis=1), 1.0) or not np.isclose(model.startprob_.sum(), 1.0):
            raise LearningError("startprob_/transmat_ rows do not sum to 1")
        _gauss.cholesky_covars(model.covars_, hint="the stored covariances are invalid")
        return model


def left_to_right_init(X, lengths, n_states: int, *, progress=None, reg_covar: float = 1e-6, random_state=None,
                       min_transition: float = 1e-6, n_init: int = 5) -> "GaussianHMM":
    """A left-to-right (Bakis) starting point for Baum-Welch (Rabiner 1989 §IV.E; thesis Fig. 4.8).

    Every sequence is cut into ``n_states`` runs of equal duration (or, with
    ``progress``, (N,) non-negative increments per sample, of equal shares of
    the sequence's summed progress, e.g. time and path length mixed); state
    ``i`` starts as the Gaussian of the i-th runs pooled over the sequences,
    ``π = e_0``, and ``a_ii = 1 - 1/L``, ``a_i,i+1 = 1/L`` with ``L`` the mean
    run length (the last state absorbing); every other transition is 0.
    Baum-Welch keeps a zero transition zero (its ``ξ`` is 0), and the M-step's
    ``min_transition`` floor leaves these structural zeros alone
    (:func:`update_transitions`), so the fitted model stays left-to-right:
    each state goes only to itself or the next. Only the order of the samples in time is used: nothing says
    what a phase is.

    Returns
    -------
    GaussianHMM with ``startprob_``, ``transmat_``, ``means_``, ``covars_`` set
    (fit it with ``fit(X, lengths, init=False)``, or pass it as the ``init`` of
    :meth:`lfd_nodes.learning.phmm.ParametricHMM.fit`).
    """
    X = _gauss.check_data(X, lengths=lengths)
    lengths = check_lengths(lengths, X.shape[0])
    k = int(n_states)
    if k < 1 or np.any(lengths < k):
        raise LearningError(f"left-to-right init: every sequence needs at least n_states={k} samples, "
                            f"got lengths {lengths.tolist()}")
    if progress is None:
        labels = np.concatenate([np.minimum((np.arange(n) * k) // n, k - 1) for n in lengths])
    else:
        progress = np.asarray(progress, dtype=float)
        if progress.shape != (X.shape[0],) or not np.all(np.isfinite(progress)) or np.any(progress < 0):
            raise LearningError(f"progress must be {X.shape[0]} finite values >= 0, got shape {progress.shape}")
        labels, start = [], 0
        for n in lengths:
            c = np.cumsum(progress[start:start + n])
            c = c / c[-1] if c[-1] > 0 else np.arange(1, n + 1) / n
            labels.append(np.minimum((c * k - 1e-9).astype(int), k - 1).clip(0))
            start += n
        labels = np.concatenate(labels)
        if np.unique(labels).size < k:
            raise LearningError(f"left-to-right init: progress leaves a state without samples ({k} states)")
    _, means, covars = _initial_params_from_labels(X, labels, k, reg_covar)
    run = float(np.mean(lengths)) / k
    trans = np.zeros((k, k))
    for i in range(k - 1):
        trans[i, i], trans[i, i + 1] = 1.0 - 1.0 / run, 1.0 / run
    trans[k - 1, k - 1] = 1.0
    model = GaussianHMM(n_states=k, reg_covar=reg_covar, random_state=random_state,
                        min_transition=min_transition, n_init=n_init)
    model._validate_hyper(X.shape[0])
    model.startprob_ = np.eye(k)[0]
    model.transmat_ = trans
    model.means_, model.covars_ = means, covars
    return model


@dataclass(frozen=True)
class BICRow:
    """One row of :func:`select_n_states_by_bic`'s table."""

    n_states: int
    log_likelihood: float  # nats
    n_parameters: int
    bic: float  # lower is better
    converged: bool


def select_n_states_by_bic(X, lengths, n_range, **kw):
    """Fit one HMM per number of states and keep the lowest BIC (thesis §4.3.3, Fig. 4.2).

    Parameters
    ----------
    X : array_like, shape (N, D)
    lengths : array_like of int, shape (M,) or None
    n_range : iterable of int
        Candidate numbers of states.
    **kw
        Other GaussianHMM hyperparameters.

    Returns
    -------
    best_model : GaussianHMM
    table : list of BICRow
        One row per candidate, in the order of ``n_range``.
    """
    X = _gauss.check_data(X, lengths=lengths)
    lengths = check_lengths(lengths, X.shape[0])
    table, best, best_bic = [], None, np.inf
    for n_states in n_range:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            model = GaussianHMM(n_states=int(n_states), **kw).fit(X, lengths)
        bic = model.bic(X, lengths)
        table.append(BICRow(int(n_states), float(model.score(X, lengths)), model.n_parameters(),
                            float(bic), bool(model.converged_)))
        if bic < best_bic:
            best, best_bic = model, bic
    if best is None:
        raise LearningError(f"n_range {list(n_range)!r} gave no model")
    return best, table

"""Gaussian mixture regression: batch GMR (Eq. (4.5)) and online GMRa (Eq. (4.11)).

Both condition a mixture of full-covariance Gaussians over the joint space
``[inputs, outputs]`` on the input dimensions (thesis §4.2.2 and §4.3.2):
every component ``i`` contributes its conditional mean

    m_i(x) = mu_i^O + Sigma_i^OI (Sigma_i^II)^{-1} (x - mu_i^I)        (4.5)

weighted by ``beta_i`` (GMR: prior times input marginal likelihood) or by the
normalised forward variable ``alpha_t^x(i)`` computed on the input marginals
(GMRa, Eq. (4.11)), which carries the HMM's sequential information and so
resolves perceptual aliases (§4.2.2).

``gmr`` is a plain function usable on any mixture, including the per-step
product Gaussians of a parametric GMM (``ParametricGMM.product``, Eq. (5.1)).
``GMRa`` is the streaming object a controller steps once per learning-rate
sample; everything that does not depend on the input (Cholesky factors of the
input blocks, regression matrices, log normalisers, floored transitions) is
computed once at construction so that one ``step`` is a dozen small numpy
operations (see ``bench/bench_gmra.py``).
"""

import numpy as np
from scipy.linalg import solve_triangular

from .errors import LearningError, NotFittedError

__all__ = ["gmr", "GMRa", "floor_transitions"]

_LOG_2PI = np.log(2.0 * np.pi)


def _check_indices(in_idx, out_idx, n_features):
    in_idx = np.asarray(in_idx, dtype=np.intp).ravel()
    out_idx = np.asarray(out_idx, dtype=np.intp).ravel()
    if in_idx.size == 0 or out_idx.size == 0:
        raise LearningError(
            f"in_idx and out_idx must both be non-empty, got {in_idx.size} inputs "
            f"and {out_idx.size} outputs")
    both = np.concatenate([in_idx, out_idx])
    if both.min() < 0 or both.max() >= n_features:
        raise LearningError(
            f"indices {both.tolist()} out of range for {n_features} model features")
    if np.unique(both).size != both.size:
        raise LearningError(
            f"in_idx {in_idx.tolist()} and out_idx {out_idx.tolist()} must be distinct "
            "features")
    return in_idx, out_idx


def _check_mixture(means, covars, weights):
    means = np.asarray(means, dtype=float)
    covars = np.asarray(covars, dtype=float)
    if means.ndim != 2:
        raise LearningError(f"means must have shape (K, D), got {means.shape}")
    k, d = means.shape
    if covars.shape != (k, d, d):
        raise LearningError(
            f"covars must have shape {(k, d, d)} to match means {means.shape}, "
            f"got {covars.shape}")
    if weights is not None:
        weights = np.asarray(weights, dtype=float)
        if weights.shape != (k,):
            raise LearningError(f"weights must have shape {(k,)}, got {weights.shape}")
        if np.any(weights < 0) or not np.isclose(weights.sum(), 1.0, atol=1e-6):
            raise LearningError(
                f"weights must be non-negative and sum to 1, got sum {weights.sum():.6g}")
    return means, covars, weights


def _conditioning_terms(means, covars, in_idx, out_idx):
    """Per-component pieces of Gaussian conditioning on the input block.

    Returns
    -------
    chol_in_inv : ndarray, shape (K, I, I)
        Inverse of the lower Cholesky factor ``L_i`` of ``Sigma_i^II``, so that
        the Mahalanobis term is ``|L_i^{-1} (x - mu_i^I)|^2``.
    log_norm : ndarray, shape (K,)
        ``-0.5 (I log 2 pi + log det Sigma_i^II)``.
    regression : ndarray, shape (K, O, I)
        ``Sigma_i^OI (Sigma_i^II)^{-1}``, the slopes of Eq. (4.5).
    cond_cov : ndarray, shape (K, O, O)
        ``Sigma_i^OO - Sigma_i^OI (Sigma_i^II)^{-1} Sigma_i^IO``.
    """
    k = means.shape[0]
    n_in = in_idx.size
    s_ii = covars[:, in_idx[:, None], in_idx[None, :]]
    s_oi = covars[:, out_idx[:, None], in_idx[None, :]]
    s_oo = covars[:, out_idx[:, None], out_idx[None, :]]
    chol_in_inv = np.empty((k, n_in, n_in))
    log_norm = np.empty(k)
    regression = np.empty((k, out_idx.size, n_in))
    eye = np.eye(n_in)
    for i in range(k):
        try:
            chol = np.linalg.cholesky(s_ii[i])
        except np.linalg.LinAlgError:
            raise LearningError(
                f"input covariance block of component {i} is not positive definite; "
                "raise reg_covar when fitting or drop constant input features") from None
        chol_in_inv[i] = solve_triangular(chol, eye, lower=True)
        log_norm[i] = -0.5 * n_in * _LOG_2PI - np.log(np.diag(chol)).sum()
        # Sigma^OI Sigma^II^{-1} = (L^-T L^-1 Sigma^IO)^T, two triangular solves
        # instead of an explicit inverse.
        regression[i] = (chol_in_inv[i].T @ (chol_in_inv[i] @ s_oi[i].T)).T
    cond_cov = s_oo - regression @ np.swapaxes(s_oi, 1, 2)
    return chol_in_inv, log_norm, regression, cond_cov


def gmr(means, covars, weights, x, in_idx, out_idx):
    """Gaussian mixture regression of the outputs given the inputs, Eq. (4.5).

    Parameters
    ----------
    means : array_like, shape (K, D)
        Component centres over the joint space (e.g. ``GaussianMixture.means_``
        or the first output of ``ParametricGMM.product``).
    covars : array_like, shape (K, D, D)
        Full component covariances.
    weights : array_like, shape (K,)
        Mixing coefficients ``pi_i`` (prior of each component).
    x : array_like, shape (I,) or (N, I)
        Query input(s), ordered as ``in_idx``, in the units of the model data.
    in_idx, out_idx : sequence of int
        Feature indices of the inputs (length I) and outputs (length O).

    Returns
    -------
    mean_out : ndarray, shape (O,) or (N, O)
        Conditional expectation ``E[y | x] = sum_i beta_i m_i(x)`` (Eq. (4.5)),
        with ``beta_i = pi_i N(x; mu_i^I, Sigma_i^II) / sum_j ...``.
    cov_out : ndarray, shape (O, O) or (N, O, O)
        Covariance of the conditional mixture,
        ``sum_i beta_i (Sigma_i^{O|I} + m_i m_i^T) - E[y|x] E[y|x]^T``; the thesis
        writes only the mean, the covariance is the exact second moment of the
        same conditional mixture (§4.2.2, "covariance response estimate").
    """
    means, covars, weights = _check_mixture(means, covars, weights)
    if weights is None:
        raise LearningError("gmr needs the mixing weights (K,)")
    in_idx, out_idx = _check_indices(in_idx, out_idx, means.shape[1])
    x = np.asarray(x, dtype=float)
    single = x.ndim == 1
    x2 = np.atleast_2d(x)
    if x2.ndim != 2 or x2.shape[1] != in_idx.size:
        raise LearningError(
            f"x must have shape ({in_idx.size},) or (N, {in_idx.size}), got {x.shape}")
    chol_in_inv, log_norm, regression, cond_cov = _conditioning_terms(
        means, covars, in_idx, out_idx)
    with np.errstate(divide="ignore"):
        log_w = np.log(weights)
    diff = x2[:, None, :] - means[None, :, in_idx]                    # (N, K, I)
    z = np.einsum("kij,nkj->nki", chol_in_inv, diff)
    log_b = log_norm[None, :] - 0.5 * np.einsum("nki,nki->nk", z, z) + log_w
    log_b -= log_b.max(axis=1, keepdims=True)
    beta = np.exp(log_b)
    beta /= beta.sum(axis=1, keepdims=True)                           # (N, K)
    cond_mean = means[None, :, out_idx] + np.einsum("koi,nki->nko", regression, diff)
    mean_out = np.einsum("nk,nko->no", beta, cond_mean)
    second = np.einsum("nk,koq->noq", beta, cond_cov) + np.einsum(
        "nk,nko,nkq->noq", beta, cond_mean, cond_mean)
    cov_out = second - mean_out[:, :, None] * mean_out[:, None, :]
    cov_out = 0.5 * (cov_out + np.swapaxes(cov_out, 1, 2))
    if single:
        return mean_out[0], cov_out[0]
    return mean_out, cov_out


def floor_transitions(probabilities, min_probability):
    """Raise every probability to at least ``min_probability``, rows renormalised.

    Parameters
    ----------
    probabilities : array_like, shape (K,) or (K, K)
        A distribution or a row-stochastic matrix.
    min_probability : float
        Floor in ``[0, 1/K]`` applied before renormalising each row.

    Returns
    -------
    ndarray, same shape
        Floored, row-stochastic copy.
    """
    p = np.asarray(probabilities, dtype=float)
    k = p.shape[-1]
    if not 0.0 <= min_probability <= 1.0 / k:
        raise LearningError(
            f"min_transition must be in [0, 1/K] = [0, {1.0 / k:.3g}], "
            f"got {min_probability}")
    p = np.maximum(p, min_probability)
    return p / p.sum(axis=-1, keepdims=True)


class GMRa:
    """Online GMR weighted by the input-only forward variable, Eq. (4.11).

    At each step ``t`` with input ``x_t``:

    ``alpha_t(i) ∝ [sum_j alpha_{t-1}(j) a_ji] N(x_t; mu_i^I, Sigma_i^II)``
    (Eq. (4.9) on the input marginals, ``alpha_1(i) ∝ pi_i N(x_1; ...)``),
    normalised to sum 1 every step (the scaling of Rabiner; only the
    normalised ``h_i = alpha_t(i) / sum_k alpha_t(k)`` enters Eq. (4.11)), and

    ``y_t = sum_i h_i [mu_i^O + Sigma_i^OI (Sigma_i^II)^{-1} (x_t - mu_i^I)]``.

    Off-script recovery: a trained left-to-right-ish HMM has (near-)zero
    transitions, so once a perturbation pushes the forward variable into the
    wrong state it could never return. Every transition probability and the
    start distribution are therefore floored at ``min_transition`` and the
    rows renormalised, once, at construction (``floor_transitions``). The
    floor lets the input likelihood pull the forward variable to any state
    within a few steps; a larger floor recovers faster but weakens the
    sequential disambiguation of aliased inputs. The recursion runs in log
    space with a max shift, so an input far from every component (all
    likelihoods underflowing) still yields a valid distribution.

    Rates: the model was learned at ``learning_rate_hz`` (DESIGN.md §3);
    ``step`` advances the HMM by one transition and must be called once per
    learning-rate sample. Decimating the control-rate input and holding the
    output in between belongs to the caller (the controller), not here.

    Parameters
    ----------
    model : object
        Fitted mixture with ``means_`` (K, D) and ``covars_`` (K, D, D), and
        either ``transmat_`` (K, K) with ``startprob_`` (K,) (an HMM: GMRa),
        or ``weights_`` (K,) only (a GMM: every step is plain GMR, Eq. (4.5),
        with no memory — the baseline). An optional ``learning_rate_hz`` is
        passed through.
    in_idx, out_idx : sequence of int
        Feature indices of the inputs (I) and outputs (O) in the model.
    min_transition : float, default 1e-4
        Floor on ``a_ij`` and ``pi_i`` (HMM only; ignored for a GMM), in
        ``[0, 1/K]``. 0 reproduces Eq. (4.11) exactly with no recovery aid.

    Attributes
    ----------
    h : ndarray, shape (K,)
        Normalised forward variable after the last step (the start
        distribution after ``reset``).
    learning_rate_hz : float or None
        The model's learning rate, if it records one.
    n_components, n_inputs, n_outputs : int
    """

    def __init__(self, model, in_idx, out_idx, *, min_transition=1e-4):
        for name in ("means_", "covars_"):
            if getattr(model, name, None) is None:
                raise NotFittedError(
                    f"GMRa needs a fitted model with {name!r}; call fit() first")
        transmat = getattr(model, "transmat_", None)
        weights = getattr(model, "weights_", None)
        means, covars, _ = _check_mixture(model.means_, model.covars_, None)
        k = means.shape[0]
        in_idx, out_idx = _check_indices(in_idx, out_idx, means.shape[1])
        if transmat is not None:
            transmat = np.asarray(transmat, dtype=float)
            startprob = np.asarray(getattr(model, "startprob_", np.full(k, 1.0 / k)),
                                   dtype=float)
            if transmat.shape != (k, k) or startprob.shape != (k,):
                raise LearningError(
                    f"transmat_ {transmat.shape} / startprob_ {startprob.shape} do not "
                    f"match {k} components")
            self._transmat = floor_transitions(transmat, min_transition)
            self._startprob = floor_transitions(startprob, min_transition)
            self._sequential = True
        elif weights is not None:
            _check_mixture(means, covars, weights)
            self._transmat = None
            self._startprob = np.asarray(weights, dtype=float).copy()
            self._sequential = False
        else:
            raise LearningError(
                "GMRa needs a model with transmat_ (HMM) or weights_ (GMM)")
        self.min_transition = float(min_transition)
        self.learning_rate_hz = getattr(model, "learning_rate_hz", None)
        self.n_components = k
        self.n_inputs = in_idx.size
        self.n_outputs = out_idx.size
        chol_in_inv, log_norm, regression, _ = _conditioning_terms(
            means, covars, in_idx, out_idx)
        self._chol_in_inv = chol_in_inv
        self._log_norm = log_norm
        self._mu_in = means[:, in_idx].copy()
        self._mu_out = means[:, out_idx].copy()
        # (K*I, O): sum_i h_i R_i d_i becomes one matrix-vector product.
        self._regression_flat = np.ascontiguousarray(
            np.swapaxes(regression, 1, 2).reshape(k * in_idx.size, out_idx.size))
        with np.errstate(divide="ignore"):
            self._log_startprob = np.log(self._startprob)
        self.n_lost = 0          # steps whose input left no forward variable (step, reset to the prior)
        self.reset()

    def reset(self):
        """Forget the past: the next ``step`` uses the start distribution.

        Call at every demonstration/trial boundary (the episode protocol of
        DESIGN.md §3).
        """
        self.h = self._startprob.copy()
        self._first = True

    def step(self, x):
        """Advance one learning-rate sample and regress the output, Eq. (4.11).

        Parameters
        ----------
        x : array_like, shape (I,)
            Current input, ordered as ``in_idx``, in model units.

        Returns
        -------
        y : ndarray, shape (O,)
            Predicted output.
        """
        diff, log_b = self.input_terms(x)
        if self._first or not self._sequential:
            log_prior = self._log_startprob
            self._first = False
        else:
            with np.errstate(divide="ignore"):
                log_prior = np.log(self.h @ self._transmat)
        log_alpha = log_prior + log_b
        with np.errstate(invalid="ignore"):
            log_alpha -= log_alpha.max()
            h = np.exp(log_alpha)
            h /= h.sum()
        if not np.all(np.isfinite(h)):
            # an input so far from every state that its likelihood underflows (or a non-finite
            # one) leaves no forward variable: forget the past, as at an episode start, so the
            # next input is judged on its own, and give no output for this one (NaN: the
            # policies hold or stop; they never forward it)
            self.reset()
            self.n_lost += 1
            return np.full(self._mu_out.shape[1], np.nan)
        self.h = h
        return self.regress(h, diff)

    def input_terms(self, x):
        """``(x - mu_i^I (K, I), log N(x; mu_i^I, Sigma_i^II) (K,))`` for one input, the two pieces
        of a step besides the forward recursion (an explicit-duration variant reuses them:
        ``bench/proto_ball_in_box_hsmm.py``)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_inputs,):
            raise LearningError(
                f"GMRa.step expects x of shape ({self.n_inputs},), got {x.shape}")
        diff = x - self._mu_in                                         # (K, I)
        z = np.matmul(self._chol_in_inv, diff[:, :, None])[:, :, 0]
        return diff, self._log_norm - 0.5 * np.einsum("ki,ki->k", z, z)

    def regress(self, h, diff):
        """Eq. (4.11) with weights ``h`` (K,) and ``diff`` from :meth:`input_terms`."""
        return h @ self._mu_out + (h[:, None] * diff).ravel() @ self._regression_flat

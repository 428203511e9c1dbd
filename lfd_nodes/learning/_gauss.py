"""Gaussian pieces shared by every mixture-type estimator (GMM, HMM, PHMM, PGMM).

Log-densities go through Cholesky factors (never explicit inverses), and the
weighted M-step of Eq. (4.7)–(4.10)'s re-estimation formulas (thesis §4.3.1)
is written once here so that GMM, HMM and the parametric models share it.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dtrtri

from .errors import LearningError

_LOG_2PI = np.log(2.0 * np.pi)
# Largest K * N * D for which the M-step builds one (K, N, D) array (~32 MB).
_STACKED_LIMIT = 4_000_000


def check_data(X, *, name: str = "X", lengths=None) -> np.ndarray:
    """Return ``X`` as a finite 2-D float array or raise naming the bad sample.

    Parameters
    ----------
    X : array_like, shape (n_samples, n_features)
    name : str
        Name used in error messages.
    lengths : array_like of int, optional
        Sequence lengths; if given (and consistent), the message also names
        the sequence and the step within it.

    Returns
    -------
    X : ndarray of float64, shape (n_samples, n_features)
    """
    X = np.asarray(X, dtype=float)
    if X.ndim == 1:
        X = X[:, None]
    if X.ndim != 2:
        raise LearningError(f"{name} must be 2-D (n_samples, n_features), got shape {X.shape}")
    if X.shape[0] == 0 or X.shape[1] == 0:
        raise LearningError(f"{name} is empty (shape {X.shape})")
    finite = np.isfinite(X)
    if not finite.all():
        row, col = np.argwhere(~finite)[0]
        where = ""
        if lengths is not None:
            ends = np.cumsum(np.asarray(lengths, dtype=int))
            if ends.size and ends[-1] == X.shape[0]:
                seq = int(np.searchsorted(ends, row, side="right"))
                where = f" (sequence {seq}, step {row - (ends[seq - 1] if seq else 0)})"
        raise LearningError(
            f"{name} contains a non-finite value ({X[row, col]}) at sample index {row}{where}, "
            f"feature {col}; drop or interpolate those samples before fitting"
        )
    return X


def cholesky_covars(covars: np.ndarray, *, hint: str = "increase reg_covar") -> np.ndarray:
    """Lower Cholesky factors of a stack of covariance matrices.

    Parameters
    ----------
    covars : ndarray, shape (K, D, D)
    hint : str
        What the caller should change if a factorisation fails.

    Returns
    -------
    chols : ndarray, shape (K, D, D)
        Lower-triangular ``L_k`` with ``L_k L_k^T = covars[k]``.

    Raises
    ------
    LearningError
        If a matrix is not symmetric positive definite; the message names the
        component and ``hint``.
    """
    covars = np.asarray(covars, dtype=float)
    try:
        return np.linalg.cholesky(covars)
    except np.linalg.LinAlgError:
        for k, cov in enumerate(covars):
            try:
                np.linalg.cholesky(cov)
            except np.linalg.LinAlgError:
                eig = np.linalg.eigvalsh(0.5 * (cov + cov.T))
                raise LearningError(
                    f"covariance of component {k} is not positive definite "
                    f"(smallest eigenvalue {eig.min():.3g}); {hint}"
                ) from None
        raise LearningError(f"Cholesky factorisation failed; {hint}") from None


def log_gaussian_chol(X: np.ndarray, means: np.ndarray, chols: np.ndarray) -> np.ndarray:
    """Log-densities ``log N(x_n; mu_k, Sigma_k)`` from Cholesky factors.

    Parameters
    ----------
    X : ndarray, shape (N, D)
    means : ndarray, shape (K, D) or (N, K, D)
        Component means; the 3-D form gives each sample its own means (the
        parametric models of Eq. (4.12), where the mean depends on θ).
    chols : ndarray, shape (K, D, D)
        Lower Cholesky factors of the covariances.

    Returns
    -------
    log_prob : ndarray, shape (N, K)
        In nats.
    """
    n, d = X.shape
    k_count = chols.shape[0]
    out = np.empty((n, k_count))
    for k in range(k_count):
        diff = X - (means[k] if means.ndim == 2 else means[:, k, :])
        # z = L^{-1} (x - mu) gives the Mahalanobis term as |z|^2. Inverting
        # the small triangular factor once (LAPACK trtri) and using one matrix
        # product is much faster than a triangular solve over all samples.
        prec_chol, info = dtrtri(chols[k], lower=1)
        if info != 0:
            raise LearningError(f"covariance of component {k} is singular; increase reg_covar")
        z = diff @ prec_chol.T
        log_det = 2.0 * np.log(np.diagonal(chols[k])).sum()
        out[:, k] = -0.5 * (d * _LOG_2PI + log_det + np.einsum("ij,ij->i", z, z))
    return out


def log_gaussian(X, means, covars, *, hint: str = "increase reg_covar") -> np.ndarray:
    """Log-densities of every sample under every Gaussian component.

    Parameters
    ----------
    X : array_like, shape (N, D)
    means : array_like, shape (K, D) or (N, K, D)
    covars : array_like, shape (K, D, D)
    hint : str
        What to change if a covariance is not positive definite.

    Returns
    -------
    log_prob : ndarray, shape (N, K)
        ``log N(x_n; mu_k, Sigma_k)`` in nats.

    Raises
    ------
    LearningError
        If a covariance is not positive definite.
    """
    X = np.asarray(X, dtype=float)
    means = np.asarray(means, dtype=float)
    return log_gaussian_chol(X, means, cholesky_covars(covars, hint=hint))


def weighted_gaussian_params(
    X: np.ndarray,
    resp: np.ndarray,
    reg_covar: float,
    *,
    old_means: np.ndarray | None = None,
    old_covars: np.ndarray | None = None,
    min_weight: float = 1e-8,
):
    """Weighted means and full covariances (the M-step of thesis §4.3.1).

    ``mu_k = sum_n r_nk x_n / sum_n r_nk`` and
    ``Sigma_k = sum_n r_nk (x_n - mu_k)(x_n - mu_k)^T / sum_n r_nk + reg_covar I``.

    Parameters
    ----------
    X : ndarray, shape (N, D)
    resp : ndarray, shape (N, K)
        Responsibilities / state posteriors γ.
    reg_covar : float or ndarray of shape (D,)
        Non-negative value(s) added to every covariance diagonal (the covariance
        floor that keeps a constant channel from making Σ singular); a vector
        gives each feature its own floor.
    old_means, old_covars : ndarray, shape (K, D) and (K, D, D), optional
        Parameters kept for a component whose total weight is below
        ``min_weight * N`` (a component that lost its data); without them
        such a component gets the global mean and covariance.
    min_weight : float
        Relative weight below which a component counts as empty.

    Returns
    -------
    nk : ndarray, shape (K,)
        Total weight per component.
    means : ndarray, shape (K, D)
    covars : ndarray, shape (K, D, D)
    empty : ndarray of bool, shape (K,)
        Components whose old (or global) parameters were kept.
    """
    n, d = X.shape
    nk = resp.sum(axis=0)
    empty = nk < min_weight * max(n, 1)
    safe_nk = np.where(empty, 1.0, nk)
    means = (resp.T @ X) / safe_nk[:, None]
    k_count = resp.shape[1]
    if k_count * n * d <= _STACKED_LIMIT:
        # All components in one stacked product: (K, D, N) @ (K, N, D).
        diff = X[None, :, :] - means[:, None, :]
        covars = np.matmul((resp.T[:, :, None] * diff).transpose(0, 2, 1), diff)
    else:  # bounded memory for large data sets
        covars = np.empty((k_count, d, d))
        for k in range(k_count):
            diff = X - means[k]
            covars[k] = (resp[:, k, None] * diff).T @ diff
    covars /= safe_nk[:, None, None]
    if empty.any():
        if old_means is None or old_covars is None:
            old_means = np.broadcast_to(X.mean(axis=0), means.shape)
            glob = np.atleast_2d(np.cov(X, rowvar=False, bias=True)) if n > 1 else np.zeros((d, d))
            old_covars = np.broadcast_to(glob, covars.shape)
            covars[empty] = old_covars[empty]
            covars[empty] += reg_covar * np.eye(d)
        else:
            covars[empty] = old_covars[empty]
        means[empty] = old_means[empty]
    covars[~empty] += reg_covar * np.eye(d)
    # Symmetrise: the outer-product sums are symmetric only up to rounding.
    covars = 0.5 * (covars + np.swapaxes(covars, 1, 2))
    return nk, means, covars, empty


def n_full_gaussian_params(n_components: int, n_features: int) -> int:
    """Free parameters of ``n_components`` full-covariance Gaussians (means + covariances)."""
    return n_components * (n_features + n_features * (n_features + 1) // 2)

"""Virtual-spring stiffness estimation, thesis §5.2 and §5.3.2.

The end effector is modelled as a mass pulled by one virtual spring per
model component towards the component's positional centre, Eq. (5.4):

    F_n = sum_i h_{n,i} K_i^P (mu^x_{n,i} - x_n)

with ``F_n`` the sensed force (N), ``x_n`` the end-effector position (m),
``mu^x_{n,i}`` the positional part of component i's centre at step n (for a
PGMM, of the product Gaussian of Eq. (5.1), so it moves with the frames) and
``h_{n,i}`` the component influence of Eq. (5.2). ``K_i^P`` (N/m) is
estimated per component by weighted least squares with the responsibilities
as weights, then projected onto the nearest symmetric positive
semi-definite matrix in the Frobenius norm (Eq. (5.5), Higham 1988).

The baseline the thesis compares against (§5.3.2, after Calinon et al.) is
the inverse of the positional covariance of each component, averaged over
the training datapoints (``inverse_covariance_stiffness``); it has units of
1/m² and needs a gain to become N/m, so only ratios between components
(``trace_ratio``) are comparable across the two estimates.
"""

import numpy as np

from .errors import LearningError, ModelFileError, NotFittedError
from .model_io import register_model

__all__ = ["nearest_spsd", "wls_stiffness", "estimate_stiffness",
           "inverse_covariance_stiffness", "spring_force", "blend_stiffness", "trace_ratio",
           "split_compliant", "VirtualSprings"]


def nearest_spsd(matrix):
    """Nearest symmetric positive semi-definite matrix in the Frobenius norm, Eq. (5.5).

    ``B = (K + K^T) / 2``, ``H = V S V^T`` from the SVD ``B = U S V^T`` (the
    symmetric polar factor), ``K^P = (B + H) / 2`` (Higham 1988). For a
    symmetric ``B`` this equals clipping its eigenvalues at zero.

    Parameters
    ----------
    matrix : array_like, shape (..., D, D)
        Square matrix or stack of them (e.g. the WLS estimates ``K~_i^P``).

    Returns
    -------
    ndarray, shape (..., D, D)
        Symmetric, eigenvalues >= 0 (up to rounding).
    """
    m = np.asarray(matrix, dtype=float)
    if m.ndim < 2 or m.shape[-1] != m.shape[-2]:
        raise LearningError(f"nearest_spsd needs square matrices, got shape {m.shape}")
    b = 0.5 * (m + np.swapaxes(m, -1, -2))
    _, s, vt = np.linalg.svd(b)
    h = np.swapaxes(vt, -1, -2) @ (s[..., :, None] * vt)
    out = 0.5 * (b + h)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


def _spring_inputs(positions, forces, attractors, responsibilities):
    x = np.asarray(positions, dtype=float)
    f = np.asarray(forces, dtype=float)
    h = np.asarray(responsibilities, dtype=float)
    mu = np.asarray(attractors, dtype=float)
    if x.ndim != 2 or f.shape != x.shape:
        raise LearningError(
            f"positions and forces must both be (N, 3), got {x.shape} and {f.shape}")
    n, d = x.shape
    if h.ndim != 2 or h.shape[0] != n:
        raise LearningError(f"responsibilities must be ({n}, K), got {h.shape}")
    k = h.shape[1]
    if mu.shape == (k, d):
        mu = np.broadcast_to(mu, (n, k, d))
    if mu.shape != (n, k, d):
        raise LearningError(
            f"attractors must be ({k}, {d}) or ({n}, {k}, {d}), got {mu.shape}")
    if np.any(h < 0):
        raise LearningError("responsibilities must be non-negative")
    return x, f, mu, h


def wls_stiffness(positions, forces, attractors, responsibilities):
    """First stiffness estimates ``K~_i^P`` by weighted least squares (§5.2).

    For each component i: ``K~_i^T = (X_i^T W_i X_i)^{-1} X_i^T W_i F`` with
    rows ``X_i[n] = (mu^x_{n,i} - x_n)^T``, ``F[n] = F_n^T`` and
    ``W_i = diag(h_{.,i})`` (the thesis writes the product without the
    transpose; the rows-as-samples layout makes the solution ``K~_i^T``).

    Parameters
    ----------
    positions : array_like, shape (N, 3)
        End-effector positions ``x_n``, m.
    forces : array_like, shape (N, 3)
        Sensed forces ``F_n``, N.
    attractors : array_like, shape (K, 3) or (N, K, 3)
        Positional centres ``mu^x_{n,i}``, m (per step for a PGMM).
    responsibilities : array_like, shape (N, K)
        ``h_{n,i}`` of Eq. (5.2).

    Returns
    -------
    ndarray, shape (K, 3, 3)
        Unconstrained estimates, N/m. A component whose weighted design is
        rank-deficient (no weight, or all its displacements along one line)
        gets the minimum-norm least-squares solution, zero along the
        directions never observed.
    """
    x, f, mu, h = _spring_inputs(positions, forces, attractors, responsibilities)
    k, d = h.shape[1], x.shape[1]
    out = np.zeros((k, d, d))
    for i in range(k):
        w = np.sqrt(h[:, i])[:, None]
        design = w * (mu[:, i] - x)
        kt, *_ = np.linalg.lstsq(design, w * f, rcond=None)
        out[i] = kt.T
    return out


def estimate_stiffness(positions, forces, attractors, responsibilities):
    """Stiffness of each virtual spring: WLS then nearest SPSD (§5.2, Eq. (5.5)).

    Parameters
    ----------
    positions, forces, attractors, responsibilities
        As in ``wls_stiffness``.

    Returns
    -------
    ndarray, shape (K, 3, 3)
        ``K_i^P``, symmetric positive semi-definite, N/m.
    """
    return nearest_spsd(wls_stiffness(positions, forces, attractors, responsibilities))


def inverse_covariance_stiffness(position_covars, *, gain=1.0):
    """Stiffness from positional variability, the baseline of §5.3.2.

    ``K_Inv,i = gain * mean_n (Sigma^x_{n,i})^{-1}``: the inverse of each
    component's positional covariance block, computed for every training
    datapoint (for a PGMM the product covariance changes with the frames)
    and averaged.

    Parameters
    ----------
    position_covars : array_like, shape (K, 3, 3) or (N, K, 3, 3)
        Positional covariance blocks, m².
    gain : float, default 1.0
        Converts 1/m² to N/m (the thesis compares only trace ratios, so the
        gain is arbitrary there).

    Returns
    -------
    ndarray, shape (K, 3, 3)
        Symmetric positive definite.
    """
    cov = np.asarray(position_covars, dtype=float)
    if cov.ndim == 3:
        cov = cov[None]
    if cov.ndim != 4 or cov.shape[-1] != cov.shape[-2]:
        raise LearningError(
            f"position_covars must be (K, 3, 3) or (N, K, 3, 3), got {np.shape(position_covars)}")
    try:
        chol = np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        raise LearningError(
            "a positional covariance is not positive definite; raise reg_covar of the "
            "model") from None
    eye = np.broadcast_to(np.eye(cov.shape[-1]), cov.shape)
    chol_inv = np.linalg.solve(chol, eye)
    prec = np.swapaxes(chol_inv, -1, -2) @ chol_inv
    out = gain * prec.mean(axis=0)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


def spring_force(stiffness, attractors, position, responsibilities):
    """Force of the set of virtual springs, Eq. (5.4).

    Parameters
    ----------
    stiffness : array_like, shape (K, 3, 3)
        ``K_i^P``, N/m.
    attractors : array_like, shape (K, 3) or (N, K, 3)
        ``mu^x_{n,i}``, m.
    position : array_like, shape (3,) or (N, 3)
        End-effector position ``x_n``, m.
    responsibilities : array_like, shape (K,) or (N, K)
        ``h_{n,i}``.

    Returns
    -------
    ndarray, shape (3,) or (N, 3)
        ``F_n = sum_i h_{n,i} K_i^P (mu^x_{n,i} - x_n)``, N.
    """
    stiffness = np.asarray(stiffness, dtype=float)
    x = np.asarray(position, dtype=float)
    single = x.ndim == 1
    x = np.atleast_2d(x)
    h = np.atleast_2d(np.asarray(responsibilities, dtype=float))
    mu = np.asarray(attractors, dtype=float)
    if mu.ndim == 2:
        mu = mu[None]
    disp = mu - x[:, None, :]                                          # (N, K, 3)
    f = np.einsum("nk,kij,nkj->ni", h, stiffness, disp)
    return f[0] if single else f


def blend_stiffness(stiffness, responsibilities):
    """Resulting stiffness ``K^P = sum_i h_i K_i^P`` (Fig. 5.5).

    Parameters
    ----------
    stiffness : array_like, shape (K, 3, 3)
    responsibilities : array_like, shape (K,) or (N, K)

    Returns
    -------
    ndarray, shape (3, 3) or (N, 3, 3)
    """
    return np.tensordot(np.asarray(responsibilities, dtype=float),
                        np.asarray(stiffness, dtype=float), axes=(-1, 0))


def trace_ratio(stiff, compliant):
    """Ratio of matrix traces, stiff over compliant (the 10.12 vs 5.19 of §5.3.2).

    Parameters
    ----------
    stiff, compliant : array_like, shape (D, D)

    Returns
    -------
    float
    """
    t_c = float(np.trace(np.asarray(compliant, dtype=float)))
    if t_c <= 0.0:
        raise LearningError(f"compliant stiffness has non-positive trace {t_c}")
    return float(np.trace(np.asarray(stiff, dtype=float))) / t_c


def split_compliant(stiffness, ratio=5.0):
    """Which components are compliant: those at least ``ratio`` times softer than the stiffest.

    The thesis finds one compliant component among five (§5.3.1) and names it
    by eye; here the split comes from the estimates alone: component i is
    compliant when ``trace(K_i) < max_j trace(K_j) / ratio``. CHOICE: the
    default 5 is the issue's own stiff/compliant ratio. Two rules tried first
    were worse on the table-assembly models: the largest gap between sorted
    traces (linear scale) put a 114 N/m spring with stiff ones of 700–2050
    because of one outlier, and on a log scale it cut between springs of 0 and
    91 N/m, both soft next to 700+. With more than one behaviour where the
    teacher let the arm be moved (a table pushed, a leg carried) more than one
    component can be compliant.

    Parameters
    ----------
    stiffness : array_like, shape (K, D, D)
        Stiffness estimates, K >= 2.
    ratio : float, default 5.0
        > 1.

    Returns
    -------
    list of int
        Indices of the compliant components, ascending (never all of them:
        the stiffest is not compliant).
    """
    K = np.asarray(stiffness, dtype=float)
    if K.ndim != 3 or K.shape[0] < 2 or K.shape[1] != K.shape[2]:
        raise LearningError(f"split_compliant needs (K >= 2, D, D) stiffness, got shape {K.shape}")
    if not ratio > 1.0:
        raise LearningError(f"split_compliant: ratio must be > 1, got {ratio!r}")
    traces = np.trace(K, axis1=1, axis2=2)
    if not np.all(np.isfinite(traces)):
        raise LearningError("split_compliant: non-finite stiffness traces")
    return [int(i) for i in np.nonzero(traces < traces.max() / ratio)[0]]


@register_model
class VirtualSprings:
    """The set of virtual springs of §5.2 as a saveable estimator (Table 5.1, step 3).

    Parameters
    ----------
    position_idx : sequence of int, default (0, 1, 2)
        Features of the model data holding the end-effector position x
        (m); ``attractors`` for ``force`` are the model centres at these
        features.
    force_idx : sequence of int, default (3, 4, 5)
        Features holding the sensed force F (N), used by ``fit_pgmm``.

    Attributes
    ----------
    stiffness_ : ndarray, shape (K, 3, 3)
        ``K_i^P`` (Eq. (5.5)), N/m.
    wls_stiffness_ : ndarray, shape (K, 3, 3)
        The unconstrained WLS estimates before projection, N/m.
    """

    def __init__(self, *, position_idx=(0, 1, 2), force_idx=(3, 4, 5)):
        self.position_idx = position_idx
        self.force_idx = force_idx

    def fit(self, positions, forces, attractors, responsibilities):
        """Estimate every spring's stiffness, see ``estimate_stiffness``.

        Parameters
        ----------
        positions : array_like, shape (N, 3)
        forces : array_like, shape (N, 3)
        attractors : array_like, shape (K, 3) or (N, K, 3)
        responsibilities : array_like, shape (N, K)

        Returns
        -------
        self
        """
        self.wls_stiffness_ = wls_stiffness(positions, forces, attractors, responsibilities)
        self.stiffness_ = nearest_spsd(self.wls_stiffness_)
        return self

    def fit_pgmm(self, model, X, A, b):
        """Fit from a fitted ``ParametricGMM`` and its training data (Table 5.1).

        The attractors are the positional parts of the product centres of
        Eq. (5.1) for each datapoint's frames, the weights are Eq. (5.2).

        Parameters
        ----------
        model : ParametricGMM
        X : array_like, shape (N, D)
        A : array_like, shape (N, P, D, D)
        b : array_like, shape (N, P, D)

        Returns
        -------
        self
        """
        X = np.asarray(X, dtype=float)
        pos = np.asarray(self.position_idx, dtype=np.intp)
        frc = np.asarray(self.force_idx, dtype=np.intp)
        means, _ = model.product(A, b)                                 # (N, K, D)
        h = model.predict_proba(X, A, b)
        return self.fit(X[:, pos], X[:, frc], means[:, :, pos], h)

    def force(self, attractors, position, responsibilities):
        """Spring force for the current step, Eq. (5.4); see ``spring_force``."""
        if getattr(self, "stiffness_", None) is None:
            raise NotFittedError("VirtualSprings is not fitted; call fit first")
        return spring_force(self.stiffness_, attractors, position, responsibilities)

    def _to_arrays(self):
        """Hyperparameters and fitted arrays for ``model_io``."""
        if getattr(self, "stiffness_", None) is None:
            raise NotFittedError("VirtualSprings is not fitted; call fit first")
        params = {"position_idx": [int(i) for i in self.position_idx],
                  "force_idx": [int(i) for i in self.force_idx]}
        return params, {"stiffness": self.stiffness_, "wls_stiffness": self.wls_stiffness_}

    @classmethod
    def _from_arrays(cls, params, arrays):
        """Rebuild from ``_to_arrays`` output, validating shapes."""
        model = cls(position_idx=tuple(params["position_idx"]),
                    force_idx=tuple(params["force_idx"]))
        stiff = np.asarray(arrays["stiffness"], dtype=float)
        wls = np.asarray(arrays["wls_stiffness"], dtype=float)
        if stiff.ndim != 3 or stiff.shape[1:] != (3, 3) or wls.shape != stiff.shape:
            raise ModelFileError(
                f"VirtualSprings arrays must be (K, 3, 3), got stiffness {stiff.shape} and "
                f"wls_stiffness {wls.shape}")
        model.stiffness_, model.wls_stiffness_ = stiff, wls
        return model

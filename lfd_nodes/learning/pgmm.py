"""Parametric (task-parameterised) Gaussian mixture model, thesis §5.1.1.

Each datapoint ``xi_n`` (D,) is observed together with ``N_P`` candidate
frames ``{A_{n,j}, b_{n,j}}`` (e.g. the fixed robot frame and the table-leg
frame of the assembly rig, §5.3). The model keeps, per component ``i`` and
frame ``j``, a Gaussian ``N(Z^mu_{i,j}, Z^Sigma_{i,j})`` expressed *in frame
j*; for the frames observed at step ``n`` the component is the product of the
linearly transformed frame Gaussians, Eq. (5.1):

    Sigma_{n,i} = (sum_j (A_{n,j} Z^Sigma_{i,j} A_{n,j}^T)^{-1})^{-1}
    mu_{n,i}    = Sigma_{n,i} sum_j (A_{n,j} Z^Sigma_{i,j} A_{n,j}^T)^{-1}
                  (A_{n,j} Z^mu_{i,j} + b_{n,j})

Frame convention (how ``A`` acts on non-spatial features). The API takes any
invertible ``A_{n,j}`` (D, D) and any ``b_{n,j}`` (D,). The rigs build them
with ``frame_from_pose``: the frame's rotation ``R`` acts on every 3-vector
block that is a physical vector expressed in base axes — position, force and
torque (moments about a fixed point, so a change of axes is a plain rotation)
— the frame's origin ``p`` offsets only the position block, and every other
feature (time, a scalar) is left unchanged (identity, zero offset). This is
the thesis's rule: "A 3D coordinate frame is replicated for the variables x
and F, the offset is only set to x" (§5.3, footnote).

EM (Eqs. (5.2)–(5.3)). The M-step of Eq. (5.3) is, for every frame, the
responsibility-weighted mean and covariance of the data projected into that
frame, ``X^(j)_n = A_{n,j}^{-1} (xi_n - b_{n,j})`` (note
``A^{-1}(xi - mu~) = X^(j) - Z^mu``). Two E-steps are offered:

* ``e_step="frames"`` (default): ``h_{n,i} ∝ pi_i prod_j N(X^(j)_n; Z^mu_{i,j},
  Z^Sigma_{i,j})``. This is the exact E-step of the likelihood whose M-step is
  Eq. (5.3) — a mixture over the stacked projected data — so EM never
  decreases ``lower_bound_`` (it is the estimator of the later task-
  parameterised GMM literature, Calinon 2016).
* ``e_step="product"``: Eq. (5.2) literally, ``h_{n,i} ∝ pi_i N(xi_n; mu_{n,i},
  Sigma_{n,i})`` with the product Gaussians of Eq. (5.1). The two differ by
  a per-(n, i) factor measuring how well the frames agree
  (``prod_j N(xi; .) = c_{n,i} N(xi; mu_{n,i}, Sigma_{n,i})``), so Eq. (5.3) is
  not the exact maximiser for this E-step and its likelihood may dip
  between iterations; the loop then stops when the relative change is below
  ``tol`` either way.

Reproduction always uses Eq. (5.2) with the product Gaussians
(``predict_proba``), as in Table 5.1 step 4, whichever E-step trained it.

Initialisation: the thesis uses "a modified k-means that follows a similar
strategy as the EM" (§5.3.1). Here k-means++ (``_kmeans.kmeans``) partitions
the stacked projected data ``[X^(1)_n, ..., X^(P)_n]`` (N, P*D), each column
scaled to unit variance so that metres and newtons weigh alike; the
partition is then refined by hard-assignment EM with a diagonal variance per
cluster and stacked feature (``_refine_partition``). Plain Euclidean k-means
tends to split a cluster along the frame in which it is *spread* (an object
that moved between demonstrations), which is exactly the direction the model
must learn to ignore; per-cluster variances let a cluster be tight in one
frame and loose in another. Every frame's Gaussians start from the per-frame
statistics of the refined clusters; ``n_init`` restarts keep the best fit.
"""

import warnings

import numpy as np

from ._gauss import cholesky_covars, log_gaussian_chol, weighted_gaussian_params
from ._kmeans import kmeans
from .errors import ConvergenceWarning, LearningError, ModelFileError, NotFittedError
from .model_io import register_model

__all__ = ["ParametricGMM", "frame_from_pose", "project_to_frames"]

_LOG_2PI = np.log(2.0 * np.pi)
_E_STEPS = ("frames", "product")


def frame_from_pose(rotation, origin, *, n_features, rotated_blocks=(), position_block=None):
    """Build one candidate frame's ``(A, b)`` from a pose (rig convention).

    Parameters
    ----------
    rotation : array_like, shape (3, 3) or (N, 3, 3)
        Orientation of the frame in base axes (columns: frame axes).
    origin : array_like, shape (3,) or (N, 3)
        Origin of the frame in base coordinates, metres.
    n_features : int
        Data dimension D.
    rotated_blocks : sequence of int
        Start indices of 3-vector blocks expressed in base axes that rotate
        with the frame (position, force, torque, velocity).
    position_block : int or None
        Start index of the position block, the only one offset by ``origin``
        (it must also be listed in ``rotated_blocks``).

    Returns
    -------
    A : ndarray, shape (D, D) or (N, D, D)
        Identity except ``rotation`` on each rotated block.
    b : ndarray, shape (D,) or (N, D)
        Zero except ``origin`` on the position block.
    """
    rotation = np.asarray(rotation, dtype=float)
    origin = np.asarray(origin, dtype=float)
    if rotation.shape[-2:] != (3, 3) or origin.shape[-1] != 3:
        raise LearningError(
            f"rotation must be (..., 3, 3) and origin (..., 3), got {rotation.shape} "
            f"and {origin.shape}")
    lead = np.broadcast_shapes(rotation.shape[:-2], origin.shape[:-1])
    starts = list(rotated_blocks)
    for s in starts + ([] if position_block is None else [position_block]):
        if not 0 <= s <= n_features - 3:
            raise LearningError(
                f"block start {s} does not leave a 3-vector inside {n_features} features")
    if position_block is not None and position_block not in starts:
        raise LearningError(
            f"position_block {position_block} must also be in rotated_blocks {starts}")
    A = np.broadcast_to(np.eye(n_features), lead + (n_features, n_features)).copy()
    b = np.zeros(lead + (n_features,))
    for s in starts:
        A[..., s:s + 3, s:s + 3] = rotation
    if position_block is not None:
        b[..., position_block:position_block + 3] = origin
    return A, b


def _check_frames(X, A, b):
    X = np.asarray(X, dtype=float)
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    if X.ndim != 2:
        raise LearningError(f"X must have shape (N, D), got {X.shape}")
    n, d = X.shape
    if A.ndim != 4 or A.shape[0] != n or A.shape[2:] != (d, d):
        raise LearningError(f"A must have shape ({n}, P, {d}, {d}), got {A.shape}")
    if b.shape != A.shape[:3]:
        raise LearningError(f"b must have shape {A.shape[:3]}, got {b.shape}")
    for name, arr in (("X", X), ("A", A), ("b", b)):
        if not np.all(np.isfinite(arr)):
            raise LearningError(f"{name} contains non-finite values")
    return X, A, b


def project_to_frames(X, A, b):
    """Express every datapoint in every candidate frame.

    Parameters
    ----------
    X : array_like, shape (N, D)
        Data ``xi_n`` in base coordinates.
    A : array_like, shape (N, P, D, D)
        Invertible frame transformations ``A_{n,j}``.
    b : array_like, shape (N, P, D)
        Frame offsets ``b_{n,j}``.

    Returns
    -------
    ndarray, shape (N, P, D)
        ``X^(j)_n = A_{n,j}^{-1} (xi_n - b_{n,j})`` (the argument of Eq. (5.3)).
    """
    X, A, b = _check_frames(X, A, b)
    try:
        return np.linalg.solve(A, (X[:, None, :] - b)[..., None])[..., 0]
    except np.linalg.LinAlgError:
        raise LearningError(
            "a frame matrix A_{n,j} is singular; frames must be invertible "
            "(rotations, identity on non-spatial features)") from None


def _product_terms(means, precisions, A, b):
    """Eq. (5.1) for one component over many frame observations.

    Parameters
    ----------
    means : ndarray, shape (P, D)
        ``Z^mu_{i,j}``.
    precisions : ndarray, shape (P, D, D)
        ``(Z^Sigma_{i,j})^{-1}``.
    A : ndarray, shape (N, P, D, D)
    b : ndarray, shape (N, P, D)

    Returns
    -------
    mu : ndarray, shape (N, D)
    prec : ndarray, shape (N, D, D)
        ``Sigma_{n,i}^{-1} = sum_j A^-T (Z^Sigma)^-1 A^-1``.
    """
    try:
        a_inv = np.linalg.inv(A)                                       # (N, P, D, D)
    except np.linalg.LinAlgError:
        raise LearningError(
            "a frame matrix A_{n,j} is singular; frames must be invertible") from None
    lam = np.swapaxes(a_inv, -1, -2) @ precisions[None] @ a_inv        # (N, P, D, D)
    centre = np.einsum("npij,pj->npi", A, means) + b                   # A Z^mu + b
    prec = lam.sum(axis=1)
    rhs = np.einsum("npij,npj->ni", lam, centre)
    prec = 0.5 * (prec + np.swapaxes(prec, -1, -2))
    mu = np.linalg.solve(prec, rhs[..., None])[..., 0]
    return mu, prec


def _log_gaussian_from_precision(X, mu, prec):
    """``log N(x_n; mu_n, prec_n^{-1})``, shapes (N, D), (N, D), (N, D, D) -> (N,)."""
    d = X.shape[1]
    chol = np.linalg.cholesky(prec)                                    # P = L L^T
    diff = X - mu
    z = np.einsum("nji,nj->ni", chol, diff)                            # L^T (x - mu)
    log_det_prec = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
    return -0.5 * (d * _LOG_2PI - log_det_prec + np.einsum("ni,ni->n", z, z))


def _refine_partition(Y, labels, n_clusters, *, max_iter=50, var_floor=1e-3):
    """Hard-assignment EM with per-cluster diagonal variances (the init's "modified k-means").

    Parameters
    ----------
    Y : ndarray, shape (N, F)
        Stacked projected data, columns scaled to unit variance.
    labels : ndarray of int, shape (N,)
        Starting partition (k-means).
    n_clusters : int
    max_iter : int
        Reassignment sweeps at most.
    var_floor : float
        Added to every variance (unit-variance scale), so a cluster of
        identical points does not attract everything with a -inf cost.

    Returns
    -------
    labels : ndarray of int, shape (N,)
        Partition at a fixed point of the sweeps; clusters never empty
        (a sweep that would empty one is not applied).
    """
    for _ in range(max_iter):
        cost = np.empty((Y.shape[0], n_clusters))
        for i in range(n_clusters):
            members = Y[labels == i]
            mu = members.mean(axis=0)
            var = members.var(axis=0) + var_floor
            cost[:, i] = (0.5 * (((Y - mu) ** 2) / var).sum(axis=1)
                          + 0.5 * np.log(var).sum() - np.log(members.shape[0] / Y.shape[0]))
        new = cost.argmin(axis=1)
        if np.array_equal(new, labels) or np.unique(new).size < n_clusters:
            break
        labels = new
    return labels


def _logsumexp_rows(a):
    m = a.max(axis=1, keepdims=True)
    return (m + np.log(np.exp(a - m).sum(axis=1, keepdims=True)))[:, 0]


@register_model
class ParametricGMM:
    """Task-parameterised GMM with per-frame centres and covariances (§5.1.1).

    Parameters
    ----------
    n_components : int, default 5
        ``N_K`` (the assembly rig of §5.3.1 uses 5).
    reg_covar : float or array_like of shape (D,), default 1e-6
        Added to the diagonal of every frame covariance ``Z^Sigma`` (data units
        squared) after each M-step: one floor for every feature, or one per
        feature (features in different units need different floors; a
        per-feature floor must leave each rotated block isotropic to stay
        frame-independent — the caller's duty, e.g. one value for x, y, z).
    max_iter : int, default 100
        EM iterations at most.
    tol : float, default 1e-5
        Stop when the relative change of the mean log-likelihood per sample
        is below ``tol`` (the ratio test of Eq. (4.4)).
    e_step : {"frames", "product"}, default "frames"
        Responsibilities during training; see the module docstring.
    n_init : int, default 1
        Initialisations (different k-means++ draws from ``random_state``);
        the fit with the highest final ``lower_bound_`` is kept.
    random_state : None, int or numpy.random.Generator
        Seed of the k-means++ initialisation.

    Attributes
    ----------
    weights_ : ndarray, shape (K,)
        Mixing coefficients ``pi_i``.
    means_ : ndarray, shape (K, P, D)
        Frame-local centres ``Z^mu_{i,j}``.
    covars_ : ndarray, shape (K, P, D, D)
        Frame-local covariances ``Z^Sigma_{i,j}``.
    lower_bound_ : float
        Mean log-likelihood per sample at the last iteration, in nats, of
        the training objective (``e_step``).
    log_likelihood_history_ : list of float
        ``lower_bound_`` after each E-step.
    converged_ : bool
    n_iter_ : int
    """

    def __init__(self, *, n_components=5, reg_covar=1e-6, max_iter=100, tol=1e-5,
                 e_step="frames", n_init=1, random_state=None):
        self.n_components = n_components
        self.reg_covar = reg_covar
        self.max_iter = max_iter
        self.tol = tol
        self.e_step = e_step
        self.n_init = n_init
        self.random_state = random_state

    # ----------------------------------------------------------- internals

    def _check_params(self, n, d):
        if int(self.n_components) < 1 or self.n_components > n:
            raise LearningError(
                f"n_components={self.n_components} must be in [1, n_samples={n}]")
        reg = np.asarray(self.reg_covar, dtype=float)
        if reg.ndim > 1 or not np.all(np.isfinite(reg)) or np.any(reg < 0):
            raise LearningError(f"reg_covar must be a finite float >= 0 or a (D,) vector of them, "
                                f"got {self.reg_covar}")
        if reg.ndim == 1 and reg.shape != (d,):
            raise LearningError(f"reg_covar has {reg.shape[0]} entries for {d} features")
        if int(self.max_iter) < 1:
            raise LearningError(f"max_iter must be >= 1, got {self.max_iter}")
        if int(self.n_init) < 1:
            raise LearningError(f"n_init must be >= 1, got {self.n_init}")
        if self.e_step not in _E_STEPS:
            raise LearningError(f"e_step must be one of {_E_STEPS}, got {self.e_step!r}")

    def _check_fitted(self):
        if getattr(self, "means_", None) is None:
            raise NotFittedError("ParametricGMM is not fitted; call fit(X, A, b) first")

    def _m_step(self, projected, resp):
        k = resp.shape[1]
        n, p, d = projected.shape
        reg = np.asarray(self.reg_covar, dtype=float)   # checked in fit (_check_params)
        means = np.empty((k, p, d))
        covars = np.empty((k, p, d, d))
        old = getattr(self, "means_", None)
        for j in range(p):
            _, means[:, j], covars[:, j], _ = weighted_gaussian_params(
                projected[:, j], resp, reg,
                old_means=None if old is None else self.means_[:, j],
                old_covars=None if old is None else self.covars_[:, j])
        nk = resp.sum(axis=0)
        weights = nk / nk.sum()
        return weights, means, covars

    def _log_joint_frames(self, projected):
        """``log pi_i + sum_j log N(X^(j)_n; Z_{i,j})``, shape (N, K)."""
        out = np.log(np.maximum(self.weights_, np.finfo(float).tiny))[None, :].repeat(
            projected.shape[0], axis=0)
        for j in range(projected.shape[1]):
            chols = cholesky_covars(self.covars_[:, j], hint="increase reg_covar")
            out += log_gaussian_chol(projected[:, j], self.means_[:, j], chols)
        return out

    def _log_joint_product(self, X, A, b):
        """``log pi_i + log N(xi_n; mu_{n,i}, Sigma_{n,i})`` (Eq. (5.2)), shape (N, K)."""
        precisions = np.linalg.inv(self.covars_)
        out = np.empty((X.shape[0], self.n_components))
        log_w = np.log(np.maximum(self.weights_, np.finfo(float).tiny))
        for i in range(self.n_components):
            mu, prec = _product_terms(self.means_[i], precisions[i], A, b)
            out[:, i] = log_w[i] + _log_gaussian_from_precision(X, mu, prec)
        return out

    def _log_joint(self, X, A, b, projected):
        if self.e_step == "frames":
            return self._log_joint_frames(projected)
        return self._log_joint_product(X, A, b)

    # -------------------------------------------------------------- public

    def fit(self, X, A, b):
        """Estimate the model by EM, Eqs. (5.2)–(5.3).

        Parameters
        ----------
        X : array_like, shape (N, D)
            Datapoints ``xi_n`` of all demonstrations stacked (order does not
            matter: the model has no temporal part).
        A : array_like, shape (N, P, D, D)
            Frame transformations ``A_{n,j}`` observed with each datapoint.
        b : array_like, shape (N, P, D)
            Frame offsets ``b_{n,j}``.

        Returns
        -------
        self
        """
        X, A, b = _check_frames(X, A, b)
        n = X.shape[0]
        self._check_params(n, X.shape[1])
        projected = project_to_frames(X, A, b)
        k = int(self.n_components)
        stacked = projected.reshape(n, -1)
        scale = stacked.std(axis=0)
        scale[scale == 0] = 1.0
        stacked = stacked / scale
        rng = np.random.default_rng(self.random_state)

        best = None
        for _ in range(int(self.n_init)):
            _, labels = kmeans(stacked, k, random_state=rng)
            labels = _refine_partition(stacked, labels, k)
            resp = np.zeros((n, k))
            resp[np.arange(n), labels] = 1.0
            run = self._em(X, A, b, projected, resp)
            if best is None or run[3][-1] > best[3][-1]:
                best = run
        (self.weights_, self.means_, self.covars_, history, self.converged_,
         self.n_iter_) = best
        self.log_likelihood_history_ = history
        self.lower_bound_ = history[-1]
        if not self.converged_:
            warnings.warn(
                f"ParametricGMM EM did not converge in {self.max_iter} iterations; "
                f"last mean log-likelihoods {history[-3:]}; raise max_iter or tol",
                ConvergenceWarning, stacklevel=2)
        return self

    def _em(self, X, A, b, projected, resp):
        """One EM run from hard responsibilities; returns the fitted pieces."""
        self.means_ = None
        self.weights_, self.means_, self.covars_ = self._m_step(projected, resp)
        history = []
        converged = False
        it = 0
        for it in range(1, int(self.max_iter) + 1):
            log_joint = self._log_joint(X, A, b, projected)
            log_norm = _logsumexp_rows(log_joint)
            history.append(float(log_norm.mean()))
            resp = np.exp(log_joint - log_norm[:, None])
            self.weights_, self.means_, self.covars_ = self._m_step(projected, resp)
            if it > 1 and abs(history[-1] - history[-2]) <= self.tol * max(
                    abs(history[-2]), 1.0):
                converged = True
                break
        return self.weights_, self.means_, self.covars_, history, converged, it

    @property
    def n_frames(self):
        """Number of candidate frames ``N_P``."""
        self._check_fitted()
        return self.means_.shape[1]

    def product(self, A, b):
        """Components for observed frames: products of transformed Gaussians, Eq. (5.1).

        Parameters
        ----------
        A : array_like, shape (P, D, D) or (N, P, D, D)
            Frame transformations at one step (or N steps).
        b : array_like, shape (P, D) or (N, P, D)
            Frame offsets.

        Returns
        -------
        means : ndarray, shape (K, D) or (N, K, D)
            ``mu_{n,i}`` in base coordinates.
        covars : ndarray, shape (K, D, D) or (N, K, D, D)
            ``Sigma_{n,i}``.
        """
        self._check_fitted()
        A = np.asarray(A, dtype=float)
        b = np.asarray(b, dtype=float)
        single = A.ndim == 3
        if single:
            A, b = A[None], b[None]
        k, p, d = self.means_.shape
        if A.shape[1:] != (p, d, d) or b.shape != A.shape[:3]:
            raise LearningError(
                f"frames must be A (N, {p}, {d}, {d}) and b (N, {p}, {d}) or without "
                f"N, got {A.shape} and {b.shape}")
        precisions = np.linalg.inv(self.covars_)
        means = np.empty((A.shape[0], k, d))
        covars = np.empty((A.shape[0], k, d, d))
        for i in range(k):
            mu, prec = _product_terms(self.means_[i], precisions[i], A, b)
            means[:, i] = mu
            cov = np.linalg.inv(prec)
            covars[:, i] = 0.5 * (cov + np.swapaxes(cov, -1, -2))
        if single:
            return means[0], covars[0]
        return means, covars

    def predict_proba(self, X, A, b):
        """Influence ``h_{n,i}`` of each component, Eq. (5.2) (product Gaussians).

        Parameters
        ----------
        X : array_like, shape (N, D)
        A : array_like, shape (N, P, D, D)
        b : array_like, shape (N, P, D)

        Returns
        -------
        ndarray, shape (N, K)
            Rows sum to 1.
        """
        self._check_fitted()
        X, A, b = _check_frames(X, A, b)
        log_joint = self._log_joint_product(X, A, b)
        return np.exp(log_joint - _logsumexp_rows(log_joint)[:, None])

    def score_samples(self, X, A, b):
        """Log-density of each datapoint under the product model, nats, shape (N,)."""
        self._check_fitted()
        X, A, b = _check_frames(X, A, b)
        return _logsumexp_rows(self._log_joint_product(X, A, b))

    # ---------------------------------------------------------- model files

    def _to_arrays(self):
        """Hyperparameters and fitted arrays for ``model_io`` (no pickles)."""
        self._check_fitted()
        params = {"n_components": int(self.n_components), "reg_covar": np.asarray(self.reg_covar, dtype=float).tolist(),
                  "max_iter": int(self.max_iter), "tol": float(self.tol),
                  "e_step": self.e_step, "n_init": int(self.n_init), "converged": bool(self.converged_),
                  "n_iter": int(self.n_iter_), "lower_bound": float(self.lower_bound_)}
        arrays = {"weights": self.weights_, "means": self.means_, "covars": self.covars_,
                  "log_likelihood_history": np.asarray(self.log_likelihood_history_)}
        return params, arrays

    @classmethod
    def _from_arrays(cls, params, arrays):
        """Rebuild a fitted model from ``_to_arrays`` output, validating shapes."""
        model = cls(n_components=params["n_components"], reg_covar=params["reg_covar"],
                    max_iter=params["max_iter"], tol=params["tol"], e_step=params["e_step"],
                    n_init=params.get("n_init", 1))
        weights = np.asarray(arrays["weights"], dtype=float)
        means = np.asarray(arrays["means"], dtype=float)
        covars = np.asarray(arrays["covars"], dtype=float)
        k = params["n_components"]
        if weights.shape != (k,) or means.ndim != 3 or means.shape[0] != k or (
                covars.shape != means.shape + means.shape[-1:]):
            raise ModelFileError(
                f"ParametricGMM arrays have inconsistent shapes: weights {weights.shape}, "
                f"means {means.shape}, covars {covars.shape} for {k} components")
        for j in range(covars.shape[1]):    # every frame's covariances positive definite
            cholesky_covars(covars[:, j], hint=f"the stored covariances of frame {j} are invalid")
        if np.any(weights < 0) or not np.isclose(weights.sum(), 1.0, atol=1e-6):
            raise ModelFileError(f"ParametricGMM weights must be >= 0 and sum to 1, got {weights.tolist()}")
        model.weights_, model.means_, model.covars_ = weights, means, covars
        model.converged_ = params["converged"]
        model.n_iter_ = params["n_iter"]
        model.lower_bound_ = params["lower_bound"]
        model.log_likelihood_history_ = list(np.asarray(arrays["log_likelihood_history"]))
        return model

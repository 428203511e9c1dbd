"""Parametric HMM: state means linear in a task parameter θ (thesis §4.4.1, Eqs. (4.12)–(4.15)).

Each demonstration ``m`` carries a parameter ``θ_m`` (e.g. the initial
wrench ``[F_z, T_x]`` of the pouring task, §4.4.2). State ``j`` emits
``N(δ; μ_j(θ_m), Σ_j)`` with ``μ_j(θ) = W_j θ + μ̄_j`` (Eq. (4.12)); the
covariances are shared across θ (they only move, §4.4.1). The Baum–Welch
E-step is the GaussianHMM one with per-demonstration means; the M-step for
``Z_j = [W_j  μ̄_j]`` is Eq. (4.15).

Ridge (why and how)
-------------------
Two components of θ measured on one bottle (``F_z`` and ``T_x`` both scale
with the fluid mass) are nearly collinear, so ``Σ γ Ψ Ψ^T`` of Eq. (4.15) is
nearly singular and ``W_j`` would blow up along the unobservable direction.
We therefore solve::

    Z_j = [Σ γ δ Ψ^T] [Σ γ Ψ Ψ^T + ridge · N_j · diag(1, …, 1, 0)]^{-1}

in *standardised* θ (each component centred and divided by its standard
deviation over the demonstrations), with ``N_j = Σ γ_mt(j)`` the state's
occupancy. Standardising makes one ``ridge`` value mean the same for
newtons and newton-metres; scaling by ``N_j`` makes it a fraction of the
data term; the offset ``μ̄_j`` is not penalised. With collinear θ the ridge
splits the effect evenly between the collinear components, which predicts
correctly for θ on the training manifold. ``W_`` and ``mu_bar_`` are stored
in the original units of θ.
"""

from __future__ import annotations

import numpy as np

from . import _gauss
from ._base import EstimatorMixin, check_lengths, json_param
from .errors import LearningError
from .hmm import GaussianHMM, baum_welch, forward_backward, update_transitions
from .model_io import check_shapes, register_model


def _check_thetas(thetas, n_seq: int) -> np.ndarray:
    thetas = np.asarray(thetas, dtype=float)
    if thetas.ndim == 1:
        thetas = thetas[:, None]
    if thetas.ndim != 2 or thetas.shape[0] != n_seq:
        raise LearningError(f"thetas must be (n_sequences={n_seq}, P), got shape {thetas.shape}")
    bad = ~np.isfinite(thetas)
    if bad.any():
        raise LearningError(f"thetas has a non-finite value for sequence {int(np.argwhere(bad)[0, 0])}")
    return thetas


@register_model
class ParametricHMM(EstimatorMixin):
    """HMM whose state means depend linearly on a per-demonstration parameter θ.

    Parameters
    ----------
    n_states : int
    ridge : float
        Relative ridge on ``W_j`` in standardised θ (see module notes); 0 is
        the plain Eq. (4.15).
    reg_covar, max_iter, tol, random_state, min_transition, n_init
        As in :class:`~lfd_nodes.learning.hmm.GaussianHMM`.

    Attributes
    ----------
    startprob_ : ndarray, shape (K,)
    transmat_ : ndarray, shape (K, K)
    W_ : ndarray, shape (K, D, P)
        ``W_j`` of Eq. (4.12), data units per θ unit.
    mu_bar_ : ndarray, shape (K, D)
        ``μ̄_j`` of Eq. (4.12) (the mean at θ = 0).
    covars_ : ndarray, shape (K, D, D)
    theta_mean_, theta_scale_ : ndarray, shape (P,)
        Standardisation of θ used by the ridge.
    converged_, n_iter_, log_likelihood_history_, lower_bound_
        As in GaussianHMM.
    """

    _fitted_attrs = ("startprob_", "transmat_", "W_", "mu_bar_", "covars_")

    def __init__(self, *, n_states: int = 1, ridge: float = 1e-3, reg_covar: float = 1e-6,
                 max_iter: int = 100, tol: float = 1e-6, random_state=None, min_transition: float = 1e-6,
                 n_init: int = 5):
        self.n_states = n_states
        self.ridge = ridge
        self.reg_covar = reg_covar
        self.max_iter = max_iter
        self.tol = tol
        self.random_state = random_state
        self.min_transition = min_transition
        self.n_init = n_init

    # -- means --------------------------------------------------------------------
    def means_for(self, theta) -> np.ndarray:
        """State means ``μ_j(θ) = W_j θ + μ̄_j`` (Eq. (4.12)), shape (K, D).

        Parameters
        ----------
        theta : array_like, shape (P,)
        """
        self._check_fitted()
        theta = np.asarray(theta, dtype=float).reshape(-1)
        if theta.size != self.W_.shape[2]:
            raise LearningError(f"theta has {theta.size} components, the model {self.W_.shape[2]}")
        return self.W_ @ theta + self.mu_bar_

    def at(self, theta) -> GaussianHMM:
        """A fitted GaussianHMM with the means of ``theta`` (for GMRa, Eq. (4.11))."""
        self._check_fitted()
        hmm = GaussianHMM(n_states=self.n_states, reg_covar=self.reg_covar, max_iter=self.max_iter,
                          tol=self.tol, random_state=self.random_state, min_transition=self.min_transition,
                          n_init=self.n_init)
        hmm.startprob_ = self.startprob_.copy()
        hmm.transmat_ = self.transmat_.copy()
        hmm.means_ = self.means_for(theta)
        hmm.covars_ = self.covars_.copy()
        hmm.converged_ = self.converged_
        hmm.n_iter_ = self.n_iter_
        hmm.log_likelihood_history_ = np.zeros(0)
        hmm.lower_bound_ = float("nan")
        return hmm

    # -- internals ---------------------------------------------------------------
    def _psi(self, thetas_std, lengths):
        """Ψ_m = [θ_m 1]^T repeated over each demo's samples, shape (N, P+1) (Eq. (4.14))."""
        psi = np.column_stack([thetas_std, np.ones(thetas_std.shape[0])])
        return np.repeat(psi, lengths, axis=0)

    def _z_std(self):
        """Z_j in standardised θ, shape (K, D, P+1)."""
        w_std = self.W_ * self.theta_scale_[None, None, :]
        bias = self.mu_bar_ + self.W_ @ self.theta_mean_
        return np.concatenate([w_std, bias[:, :, None]], axis=2)

    def _set_from_z_std(self, z):
        self.W_ = z[:, :, :-1] / self.theta_scale_[None, None, :]
        self.mu_bar_ = z[:, :, -1] - self.W_ @ self.theta_mean_

    def _sample_means(self, psi):
        """Per-sample means of every state, shape (N, K, D)."""
        return np.einsum("np,kdp->nkd", psi, self._z_std())

    def _log_frame(self, X, psi):
        return _gauss.log_gaussian(X, self._sample_means(psi), self.covars_)

    def _prepare(self, X, thetas, lengths):
        self._check_fitted()
        X = _gauss.check_data(X, lengths=lengths)
        lengths = check_lengths(lengths, X.shape[0])
        thetas = _check_thetas(thetas, lengths.size)
        if thetas.shape[1] != self.W_.shape[2]:
            raise LearningError(f"thetas have {thetas.shape[1]} components, the model {self.W_.shape[2]}")
        return X, lengths, (thetas - self.theta_mean_) / self.theta_scale_

    # -- fit ------------------------------------------------------------------------
    def fit(self, X, thetas, lengths=None, *, init=None):
        """Fit by Baum–Welch with the parametric M-step of Eq. (4.15).

        Parameters
        ----------
        X : array_like, shape (N, D)
            Stacked demonstrations.
        thetas : array_like, shape (M, P) or (M,)
            Task parameter of each demonstration.
        lengths : array_like of int, shape (M,), optional
        init : GaussianHMM-like, optional
            Starting ``startprob_``, ``transmat_``, ``means_`` (at the mean θ,
            W = 0) and ``covars_`` with ``n_states`` states, e.g.
            :func:`lfd_nodes.learning.hmm.left_to_right_init` (the left-to-right
            PHMM of thesis Fig. 4.8: zero transitions stay zero); default the
            plain HMM's k-means start (ergodic).

        Returns
        -------
        self
        """
        X = _gauss.check_data(X, lengths=lengths)
        lengths = check_lengths(lengths, X.shape[0])
        thetas = _check_thetas(thetas, lengths.size)
        if self.ridge < 0:
            raise LearningError(f"ridge={self.ridge} must be >= 0")
        self.theta_mean_ = thetas.mean(axis=0)
        scale = thetas.std(axis=0)
        self.theta_scale_ = np.where(scale > 0, scale, 1.0)
        thetas_std = (thetas - self.theta_mean_) / self.theta_scale_
        psi = self._psi(thetas_std, lengths)
        n, d = X.shape
        p = thetas.shape[1]

        # Start from a plain HMM's k-means initialisation, W = 0 (Eq. (4.12) at the mean θ).
        if init is None:
            init = GaussianHMM(n_states=self.n_states, reg_covar=self.reg_covar, random_state=self.random_state,
                               min_transition=self.min_transition, n_init=self.n_init).init_from_data(X, lengths)
        elif np.shape(getattr(init, "means_", None)) != (self.n_states, d):
            raise LearningError(f"init has means of shape {np.shape(getattr(init, 'means_', None))}, "
                                f"expected ({self.n_states}, {d})")
        self.startprob_, self.transmat_, self.covars_ = init.startprob_, init.transmat_, init.covars_
        self.W_ = np.zeros((init.means_.shape[0], d, p))
        self.mu_bar_ = init.means_ - self.W_ @ self.theta_mean_
        penalty = np.diag(np.r_[np.ones(p), 0.0]) * self.ridge
        seq_index = np.repeat(np.arange(lengths.size), lengths)

        def e_step(X_, lengths_):
            return forward_backward(self._log_frame(X_, psi), lengths_, self.startprob_, self.transmat_)

        def m_step(X_, lengths_, gamma, xi_sum):
            update_transitions(self, lengths_, gamma, xi_sum)
            z_old = self._z_std()
            nk = gamma.sum(axis=0)
            empty = nk < 1e-8 * n
            # Eq. (4.15): sums over samples reduce to sums over demos since Ψ is per demo.
            psi_m = np.column_stack([thetas_std, np.ones(lengths_.size)])  # (M, P+1)
            g_m = np.zeros((lengths_.size, gamma.shape[1]))
            np.add.at(g_m, seq_index, gamma)
            num = np.einsum("nk,nd,np->kdp", gamma, X_, psi)  # Σ γ δ Ψ^T
            den = np.einsum("mk,mp,mq->kpq", g_m, psi_m, psi_m)  # Σ γ Ψ Ψ^T
            z = z_old.copy()
            for j in np.flatnonzero(~empty):
                lhs = den[j] + nk[j] * penalty
                try:
                    z[j] = np.linalg.solve(lhs.T, num[j].T).T
                except np.linalg.LinAlgError:
                    raise LearningError(
                        f"state {j}: Σ γ Ψ Ψ^T of Eq. (4.15) is singular (collinear or constant θ); "
                        "increase ridge") from None
            self._set_from_z_std(z)
            means = self._sample_means(psi)
            covars = self.covars_.copy()
            for j in np.flatnonzero(~empty):
                diff = X_ - means[:, j]
                covars[j] = (gamma[:, j, None] * diff).T @ diff / nk[j] + self.reg_covar * np.eye(d)
            self.covars_ = 0.5 * (covars + np.swapaxes(covars, 1, 2))

        return baum_welch(self, X, lengths, e_step, m_step)

    # -- inference -------------------------------------------------------------------
    def score(self, X, thetas, lengths=None) -> float:
        """Total log-likelihood of demonstrations with their parameters (nats)."""
        X, lengths, thetas_std = self._prepare(X, thetas, lengths)
        loglik, _, _ = forward_backward(self._log_frame(X, self._psi(thetas_std, lengths)), lengths,
                                        self.startprob_, self.transmat_, backward=False)
        return float(loglik.sum())

    def predict_proba(self, X, thetas, lengths=None) -> np.ndarray:
        """State posteriors ``γ_t(i)``, shape (N, K)."""
        X, lengths, thetas_std = self._prepare(X, thetas, lengths)
        _, gamma, _ = forward_backward(self._log_frame(X, self._psi(thetas_std, lengths)), lengths,
                                       self.startprob_, self.transmat_)
        return gamma

    def n_parameters(self) -> int:
        """Free parameters: transitions, ``Z_j`` (D (P+1) each) and covariances."""
        self._check_fitted()
        k, d, p = self.W_.shape
        return (k - 1) + k * (k - 1) + k * d * (p + 1) + k * d * (d + 1) // 2

    def bic(self, X, thetas, lengths=None) -> float:
        """BIC ``-2 log L + n_p log N`` (lower is better)."""
        X = _gauss.check_data(X)
        return -2.0 * self.score(X, thetas, lengths) + self.n_parameters() * np.log(X.shape[0])

    # -- model files --------------------------------------------------------------------
    _array_spec = {"startprob_": ("K",), "transmat_": ("K", "K"), "W_": ("K", "D", "P"),
                   "mu_bar_": ("K", "D"), "covars_": ("K", "D", "D"), "theta_mean_": ("P",),
                   "theta_scale_": ("P",), "log_likelihood_history_": ("H",)}

    def _to_arrays(self):
        self._check_fitted()
        params = {k: json_param(v) for k, v in self.get_params().items()}
        params.update(converged_=bool(self.converged_), n_iter_=int(self.n_iter_))
        return params, {name: getattr(self, name) for name in self._array_spec}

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
        if (model.theta_scale_ <= 0).any():
            raise LearningError("theta_scale_ must be positive")
        _gauss.cholesky_covars(model.covars_, hint="the stored covariances are invalid")
        return model

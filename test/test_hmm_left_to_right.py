"""Left-to-right (Bakis) HMM/PHMM start (hmm.left_to_right_init) and the pouring learner's use of it."""

import numpy as np
import pytest

from lfd_nodes.jobs.learn_pouring import fit_left_to_right, left_to_right_parameters, time_and_path
from lfd_nodes.learning.errors import LearningError
from lfd_nodes.learning.hmm import GaussianHMM, left_to_right_init
from lfd_nodes.learning.phmm import ParametricHMM

# three phases per sequence: a long rest at 0, a QUICK ramp 0 -> 6, a long hold at 6
# (column 0 is "q", column 1 a noisy perception)


def _sequences(n_seq=4, seed=0, offsets=None):
    rng = np.random.default_rng(seed)
    Xs, lengths = [], []
    for m in range(n_seq):
        rest, ramp, hold = 40 + rng.integers(0, 10), 6, 50 + rng.integers(0, 10)
        q = np.r_[np.zeros(rest), np.linspace(0.0, 6.0, ramp), np.full(hold, 6.0)]
        off = 0.0 if offsets is None else offsets[m]
        x = np.column_stack([q + 0.005 * rng.standard_normal(q.size),
                             off + 0.3 * q + 0.2 * rng.standard_normal(q.size)])
        Xs.append(x)
        lengths.append(q.size)
    return np.vstack(Xs), np.asarray(lengths)


def test_init_is_banded_and_starts_in_the_first_state():
    X, lengths = _sequences()
    m = left_to_right_init(X, lengths, 4)
    assert m.startprob_.tolist() == [1.0, 0.0, 0.0, 0.0]
    assert np.allclose(np.tril(m.transmat_, -1), 0.0) and np.allclose(np.triu(m.transmat_, 2), 0.0)
    assert m.transmat_[-1, -1] == 1.0 and np.allclose(m.transmat_.sum(axis=1), 1.0)
    # equal durations: the first state's mean is the start of the rest, the last the hold
    assert m.means_[0, 0] == pytest.approx(0.0, abs=0.1) and m.means_[-1, 0] == pytest.approx(6.0, abs=0.1)


def test_fit_stays_left_to_right():
    X, lengths = _sequences()
    init = left_to_right_init(X, lengths, 3, reg_covar=1e-3)
    hmm = GaussianHMM(n_states=3, reg_covar=1e-3, max_iter=30)
    hmm.startprob_, hmm.transmat_, hmm.means_, hmm.covars_ = init.startprob_, init.transmat_, init.means_, init.covars_
    hmm.fit(X, lengths, init=False)
    assert np.all(np.tril(hmm.transmat_, -1) < 1e-4), hmm.transmat_
    assert hmm.startprob_[0] > 0.99
    assert np.all(np.diff(hmm.means_[:, 0]) > 0)         # the states follow the sequence in order


def test_time_and_path_gives_the_quick_ramp_a_state_of_its_own():
    X, lengths = _sequences()
    by_time = left_to_right_init(X, lengths, 3)
    by_both = left_to_right_init(X, lengths, 3, progress=time_and_path(X, lengths, [0]))
    # by time alone the state nearest the ramp (q ~ 3) mixes the rest and the hold (wide in q);
    # with the path share it sits on the ramp
    def nearest_sd(m):
        i = int(np.argmin(np.abs(m.means_[:, 0] - 3.0)))
        return abs(m.means_[i, 0] - 3.0), float(np.sqrt(m.covars_[i, 0, 0]))

    d_time, sd_time = nearest_sd(by_time)
    d_both, sd_both = nearest_sd(by_both)
    assert sd_time > 2.0 and d_both < 1.0 and sd_both < 1.5, (d_time, sd_time, d_both, sd_both)
    p = time_and_path(X, lengths, [0])
    assert p.shape == (X.shape[0],) and np.all(p >= 0)
    assert p[:lengths[0]].sum() == pytest.approx(1.0)    # half time, half path per sequence


def test_phmm_from_a_left_to_right_start():
    offsets = [-1.0, -0.3, 0.4, 1.1]
    X, lengths = _sequences(offsets=offsets, seed=3)
    thetas = np.array(offsets)[:, None]
    init = left_to_right_init(X, lengths, 3, progress=time_and_path(X, lengths, [0]), reg_covar=1e-3)
    phmm = ParametricHMM(n_states=3, reg_covar=1e-3, max_iter=30, ridge=1e-3).fit(X, thetas, lengths, init=init)
    assert np.all(np.tril(phmm.transmat_, -1) < 1e-4)
    # the perception column moves with θ one for one in every state (Eq. (4.12))
    np.testing.assert_allclose(phmm.W_[:, 1, 0], 1.0, atol=0.15)
    with pytest.raises(LearningError, match="init has means"):
        ParametricHMM(n_states=2).fit(X, thetas, lengths, init=init)


def test_init_errors_name_the_problem():
    X, lengths = _sequences(n_seq=2)
    with pytest.raises(LearningError, match="at least n_states"):
        left_to_right_init(X[:5], [2, 3], 3)
    with pytest.raises(LearningError, match="progress must be"):
        left_to_right_init(X, lengths, 3, progress=np.ones(3))
    with pytest.raises(LearningError, match="progress must be"):
        left_to_right_init(X, lengths, 3, progress=-np.ones(X.shape[0]))


def test_bic_counts_and_fit_helper():
    assert left_to_right_parameters(3, 2) == 2 + 6 + 9
    X, lengths = _sequences(seed=5)
    hmm = fit_left_to_right(X, lengths, 3, q_columns=[0], seed=0)
    assert hmm.n_states == 3 and np.all(np.tril(hmm.transmat_, -1) < 1e-4)


def test_fit_keeps_structural_zeros_under_the_floor():
    # half the sequences pass through a hold at 3 on their way from 0 to 6, half go straight: the
    # data ask for a skip past the hold at 3, which a left-to-right chain (stay or next) forbids.
    # Every transition but "stay" and "next" is exactly 0 at the start and stays exactly 0 after
    # Baum-Welch with its floor; before the rule the floor (1e-6) let EM grow that skip.
    rng = np.random.default_rng(3)
    Xs, lengths = [], []
    for m in range(8):
        mid = np.full(40, 3.0) if m % 2 == 0 else np.zeros(0)
        q = np.r_[np.zeros(40), mid, np.full(40, 6.0)]
        Xs.append(np.column_stack([q + 0.05 * rng.standard_normal(q.size), 0.2 * rng.standard_normal(q.size)]))
        lengths.append(q.size)
    X, lengths = np.vstack(Xs), np.asarray(lengths)
    init = left_to_right_init(X, lengths, 3, reg_covar=1e-3, min_transition=1e-6)
    hmm = GaussianHMM(n_states=3, reg_covar=1e-3, min_transition=1e-6, max_iter=50)
    hmm.startprob_, hmm.transmat_, hmm.means_, hmm.covars_ = (init.startprob_, init.transmat_,
                                                              init.means_, init.covars_)
    hmm.fit(X, lengths, init=False)
    assert hmm.transmat_[0, 2] == 0.0 and np.all(np.tril(hmm.transmat_, -1) == 0.0)
    assert hmm.startprob_.tolist() == [1.0, 0.0, 0.0]
    # an ergodic start has no zeros, so the floor still holds every entry above 0
    erg = GaussianHMM(n_states=3, reg_covar=1e-3, min_transition=1e-6, max_iter=50, random_state=0).fit(X, lengths)
    assert np.all(erg.transmat_ >= 1e-6 / 2)


def _log_space_reference(log_frame, startprob, transmat):
    """log-likelihood and γ by the textbook recursion in log space (one sequence)."""
    from scipy.special import logsumexp

    with np.errstate(divide="ignore"):
        log_a, log_pi = np.log(transmat), np.log(startprob)
    t_steps, k = log_frame.shape
    la, lb = np.empty((t_steps, k)), np.zeros((t_steps, k))
    la[0] = log_pi + log_frame[0]
    for t in range(1, t_steps):
        la[t] = logsumexp(la[t - 1][:, None] + log_a, axis=0) + log_frame[t]
    for t in range(t_steps - 2, -1, -1):
        lb[t] = logsumexp(log_a + (log_frame[t + 1] + lb[t + 1])[None, :], axis=1)
    ll = logsumexp(la[-1])
    return ll, np.exp(la + lb - ll)


def test_forward_backward_with_structural_zeros_and_a_step_back():
    # a left-to-right model scoring a demonstration that goes back to an earlier phase at its end:
    # the states it has left have alpha exactly 0; before the fix the scaled beta of those states
    # overflowed (gamma NaN) and the blocked forward pass refused the sequence as "zero probability"
    from lfd_nodes.learning import _gauss
    from lfd_nodes.learning.hmm import forward_backward

    rng = np.random.default_rng(0)
    k, run = 4, 200
    clean = np.repeat(np.arange(k, dtype=float), run)[:, None] + 0.2 * rng.standard_normal((k * run, 1))
    model = left_to_right_init(clean, None, k, min_transition=0.0).fit(clean, None, init=False)
    assert np.all(np.tril(model.transmat_, -1) == 0.0)
    back = np.vstack([clean, 1.0 + 0.2 * rng.standard_normal((30, 1))])
    log_frame = _gauss.log_gaussian(back, model.means_, model.covars_)
    ll_ref, gamma_ref = _log_space_reference(log_frame, model.startprob_, model.transmat_)
    for chunk in (None, 7, 10 ** 9):          # the default, a forced block length, the plain recursion
        ll, gamma, xi = forward_backward(log_frame, np.array([len(back)]), model.startprob_, model.transmat_,
                                         chunk=chunk)
        assert ll[0] == pytest.approx(ll_ref, rel=1e-9)
        assert np.all(np.isfinite(gamma)) and np.all(np.isfinite(xi))
        assert np.allclose(gamma, gamma_ref, atol=1e-8)
    # 16 states: the plain recursion; score_samples and a refit stay finite
    k, run = 16, 40
    clean = np.repeat(np.arange(k, dtype=float), run)[:, None] + 0.15 * rng.standard_normal((k * run, 1))
    model = left_to_right_init(clean, None, k, min_transition=0.0).fit(clean, None, init=False)
    back = np.vstack([clean, (k - 3) + 0.15 * rng.standard_normal((30, 1))])
    _, gamma = model.score_samples(back)
    assert np.all(np.isfinite(gamma)) and np.allclose(gamma.sum(axis=1), 1.0)
    refit = left_to_right_init(back, None, k).fit(back, None, init=False)
    assert np.all(np.isfinite(refit.means_)) and np.all(np.isfinite(refit.transmat_))

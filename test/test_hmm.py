"""GaussianHMM: likelihood against hmmlearn and a brute-force path sum, EM, BIC, robustness."""

import itertools
import warnings

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from lfd_nodes.learning.errors import LearningError, NotFittedError
from lfd_nodes.learning.hmm import GaussianHMM, forward_backward, select_n_states_by_bic


def _model(k=3, d=2, seed=0, stay=None):
    rng = np.random.default_rng(seed)
    m = GaussianHMM(n_states=k)
    m.startprob_ = rng.dirichlet(np.ones(k))
    m.transmat_ = rng.dirichlet(np.ones(k), size=k)
    if stay is not None:
        m.transmat_ = np.full((k, k), (1 - stay) / (k - 1))
        np.fill_diagonal(m.transmat_, stay)
    m.means_ = rng.normal(scale=3.0, size=(k, d))
    a = rng.normal(size=(k, d, d))
    m.covars_ = a @ a.transpose(0, 2, 1) + np.eye(d)
    return m


def _sample(model, lengths, seed):
    return np.vstack([model.sample(int(t), random_state=seed + i)[0] for i, t in enumerate(lengths)])


def test_unfitted_raises():
    with pytest.raises(NotFittedError):
        GaussianHMM(n_states=2).score(np.zeros((3, 2)))


def test_loglik_matches_brute_force_sum_over_paths():
    model = _model(k=2, d=2, seed=3)
    X = model.sample(5, random_state=4)[0]
    dens = np.array([multivariate_normal(model.means_[j], model.covars_[j]).pdf(X) for j in range(2)]).T
    total = 0.0
    for path in itertools.product(range(2), repeat=5):
        p = model.startprob_[path[0]] * dens[0, path[0]]
        for t in range(1, 5):
            p *= model.transmat_[path[t - 1], path[t]] * dens[t, path[t]]
        total += p
    assert model.score(X) == pytest.approx(np.log(total), rel=1e-10)


@pytest.mark.parametrize("chunk", [1, 2, 3, 7, None, 10_000])
def test_matches_hmmlearn_for_every_block_length(chunk):
    import hmmlearn.hmm as hl   # pinned in requirements-test.txt: a missing one fails, never skips
    model = _model(k=3, d=2, seed=0)
    lengths = np.array([100, 1, 50, 151])
    X = _sample(model, lengths, seed=10)
    ref = hl.GaussianHMM(n_components=3, covariance_type="full", init_params="", params="stmc")
    ref.startprob_, ref.transmat_, ref.means_, ref.covars_ = (
        model.startprob_, model.transmat_, model.means_, model.covars_)
    ll, gamma, xi_sum = forward_backward(model._log_frame(X), lengths, model.startprob_,
                                         model.transmat_, chunk=chunk)
    assert ll.sum() == pytest.approx(ref.score(X, lengths), rel=1e-10)
    np.testing.assert_allclose(gamma, ref.predict_proba(X, lengths), atol=1e-9)
    assert xi_sum.sum() == pytest.approx(X.shape[0] - lengths.size, rel=1e-9)
    _, states = model.decode(X, lengths)
    _, ref_states = ref.decode(X, lengths, algorithm="viterbi")
    np.testing.assert_array_equal(states, ref_states)


def test_blocked_recursion_long_sequence_separated_states():
    # Long sequence with very discriminative emissions: stresses the chunk
    # products' renormalisation (tiny emission ratios every step).
    model = _model(k=4, d=3, seed=5, stay=0.98)
    model.means_ *= 10
    X = model.sample(6000, random_state=1)[0]
    lf = model._log_frame(X)
    lengths = np.array([6000])
    plain = forward_backward(lf, lengths, model.startprob_, model.transmat_, chunk=10_000)
    blocked = forward_backward(lf, lengths, model.startprob_, model.transmat_, chunk=50)
    assert blocked[0][0] == pytest.approx(plain[0][0], rel=1e-12)
    np.testing.assert_allclose(blocked[1], plain[1], atol=1e-9)
    np.testing.assert_allclose(blocked[2], plain[2], rtol=1e-8, atol=1e-8)


def test_em_never_decreases_and_recovers_means():
    truth = _model(k=3, d=2, seed=1, stay=0.95)
    truth.means_ = np.array([[0.0, 0.0], [8.0, 0.0], [0.0, 8.0]])
    truth.covars_ = np.broadcast_to(0.5 * np.eye(2), (3, 2, 2)).copy()
    lengths = np.full(8, 200)
    X = _sample(truth, lengths, seed=20)
    model = GaussianHMM(n_states=3, random_state=0, max_iter=50, tol=0.0, min_transition=0.0).fit(X, lengths)
    hist = model.log_likelihood_history_
    assert hist.size == 51
    assert np.all(np.diff(hist) >= -1e-9 * np.abs(hist[:-1]))
    order = [np.argmin(np.linalg.norm(model.means_ - mu, axis=1)) for mu in truth.means_]
    assert sorted(order) == [0, 1, 2]
    np.testing.assert_allclose(model.means_[order], truth.means_, atol=0.2)
    np.testing.assert_allclose(np.diag(model.transmat_[np.ix_(order, order)]), 0.95, atol=0.03)
    assert model.lower_bound_ == pytest.approx(model.score(X, lengths))


def test_bic_picks_true_number_of_states():
    truth = _model(k=3, d=2, seed=2, stay=0.9)
    truth.means_ = np.array([[0.0, 0.0], [6.0, 0.0], [0.0, 6.0]])
    truth.covars_ = np.broadcast_to(np.eye(2), (3, 2, 2)).copy()
    lengths = np.full(5, 200)
    X = _sample(truth, lengths, seed=30)
    best, table = select_n_states_by_bic(X, lengths, range(1, 6), random_state=0, max_iter=60)
    assert best.n_states == 3
    assert [row.n_states for row in table] == [1, 2, 3, 4, 5]
    assert min(table, key=lambda r: r.bic).n_states == 3


def test_constant_channel_is_floored():
    rng = np.random.default_rng(0)
    X = np.column_stack([np.r_[rng.normal(0, 1, 300), rng.normal(6, 1, 300)], np.full(600, 2.5)])
    model = GaussianHMM(n_states=2, random_state=0, reg_covar=1e-4).fit(X)
    assert np.isfinite(model.log_likelihood_history_).all()
    np.testing.assert_allclose(model.covars_[:, 1, 1], 1e-4, rtol=1e-6)
    np.testing.assert_allclose(np.sort(model.means_[:, 0]), [0, 6], atol=0.2)


def test_nan_input_names_the_sample():
    X = np.random.default_rng(0).normal(size=(50, 2))
    X[37, 1] = np.nan
    with pytest.raises(LearningError, match="sample index 37"):
        GaussianHMM(n_states=2).fit(X)
    with pytest.raises(LearningError, match=r"sample index 37 \(sequence 1, step 7\)"):
        GaussianHMM(n_states=2).fit(X, [30, 20])
    X[37, 1] = -np.inf
    model = GaussianHMM(n_states=2, random_state=0, max_iter=2, tol=0.0).fit(np.nan_to_num(X, neginf=0.0))
    with pytest.raises(LearningError, match="sample index 37"):
        model.score(X)


def test_bad_lengths():
    X = np.zeros((10, 2))
    with pytest.raises(LearningError, match="sum to 9"):
        GaussianHMM(n_states=2).fit(X, [4, 5])


def test_state_that_loses_its_data_keeps_its_parameters():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(300, 2))
    model = GaussianHMM(n_states=2, max_iter=3, tol=0.0)
    model.startprob_ = np.array([0.5, 0.5])
    model.transmat_ = np.full((2, 2), 0.5)
    model.means_ = np.array([[0.0, 0.0], [1e3, 1e3]])  # far from every sample
    model.covars_ = np.broadcast_to(np.eye(2), (2, 2, 2)).copy()
    model.fit(X, init=False)
    np.testing.assert_allclose(model.means_[1], [1e3, 1e3])
    np.testing.assert_allclose(model.covars_[1], np.eye(2))
    assert np.isfinite(model.log_likelihood_history_).all()
    np.testing.assert_allclose(model.transmat_.sum(axis=1), 1.0)


def test_not_converging_warns_with_history():
    truth = _model(k=2, d=2, seed=4)
    X = truth.sample(300, random_state=0)[0]
    from lfd_nodes.learning.errors import ConvergenceWarning
    with pytest.warns(ConvergenceWarning, match="history"):
        GaussianHMM(n_states=2, max_iter=1, tol=1e-12, random_state=0).fit(X)


def test_single_sample_sequences_and_predict_proba_shape():
    truth = _model(k=2, d=2, seed=6)
    X = truth.sample(40, random_state=0)[0]
    lengths = np.array([1, 1, 38])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = GaussianHMM(n_states=2, random_state=0, max_iter=5).fit(X, lengths)
    post = model.predict_proba(X, lengths)
    assert post.shape == (40, 2)
    np.testing.assert_allclose(post.sum(1), 1.0)


def test_kmeans_restarts_avoid_merged_states():
    # 5 well-separated states in 9-D: a single k-means++ start merges two of
    # them for some seeds (seen for seed 4 at 20000 samples); restarts fix it.
    rng = np.random.default_rng(0)
    truth = GaussianHMM(n_states=5)
    truth.startprob_ = np.full(5, 0.2)
    truth.transmat_ = np.full((5, 5), 0.05 / 4)
    np.fill_diagonal(truth.transmat_, 0.95)
    truth.means_ = rng.normal(scale=3.0, size=(5, 9))
    a = rng.normal(size=(5, 9, 9)) * 0.3
    truth.covars_ = a @ a.transpose(0, 2, 1) + 0.5 * np.eye(9)
    X = truth.sample(4000, random_state=7)[0]
    for seed in range(6):
        model = GaussianHMM(n_states=5, random_state=seed, max_iter=30, tol=1e-7).fit(X)
        err = max(np.min(np.linalg.norm(model.means_ - mu, axis=1)) for mu in truth.means_)
        assert err < 0.3, (seed, err)

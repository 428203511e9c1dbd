"""GMR (Eq. (4.5)) and GMRa (Eq. (4.11)) against direct, slow computations."""

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from lfd_nodes.learning.errors import LearningError, NotFittedError
from lfd_nodes.learning.gmr import GMRa, floor_transitions, gmr


def _random_spd(rng, d, scale=1.0):
    a = rng.normal(size=(d, d))
    return scale * (a @ a.T / d + 0.3 * np.eye(d))


def _random_mixture(rng, k, d):
    means = rng.normal(scale=2.0, size=(k, d))
    covars = np.stack([_random_spd(rng, d) for _ in range(k)])
    weights = rng.dirichlet(np.ones(k) * 2.0)
    return means, covars, weights


def _conditional(mean, cov, x, in_idx, out_idx):
    s_ii = cov[np.ix_(in_idx, in_idx)]
    s_oi = cov[np.ix_(out_idx, in_idx)]
    s_oo = cov[np.ix_(out_idx, out_idx)]
    gain = s_oi @ np.linalg.inv(s_ii)
    return mean[out_idx] + gain @ (x - mean[in_idx]), s_oo - gain @ s_oi.T


def test_single_component_is_exact_gaussian_conditional():
    rng = np.random.default_rng(0)
    mean = rng.normal(size=5)
    cov = _random_spd(rng, 5)
    in_idx, out_idx = [3, 0], [1, 4, 2]
    x = rng.normal(size=2)
    m, c = gmr(mean[None], cov[None], np.ones(1), x, in_idx, out_idx)
    m_ref, c_ref = _conditional(mean, cov, x, in_idx, out_idx)
    np.testing.assert_allclose(m, m_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(c, c_ref, rtol=1e-10, atol=1e-12)


def test_mixture_matches_hand_computation_with_scipy():
    rng = np.random.default_rng(1)
    means, covars, weights = _random_mixture(rng, 4, 5)
    in_idx, out_idx = [0, 1, 2], [3, 4]
    xs = rng.normal(scale=1.5, size=(7, 3))
    m_batch, c_batch = gmr(means, covars, weights, xs, in_idx, out_idx)
    for n, x in enumerate(xs):
        lik = np.array([
            w * multivariate_normal(mu[in_idx], s[np.ix_(in_idx, in_idx)]).pdf(x)
            for w, mu, s in zip(weights, means, covars)])
        beta = lik / lik.sum()
        parts = [_conditional(mu, s, x, in_idx, out_idx) for mu, s in zip(means, covars)]
        mean_ref = sum(b * p[0] for b, p in zip(beta, parts))
        cov_ref = sum(b * (p[1] + np.outer(p[0], p[0])) for b, p in zip(beta, parts))
        cov_ref -= np.outer(mean_ref, mean_ref)
        np.testing.assert_allclose(m_batch[n], mean_ref, rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(c_batch[n], cov_ref, rtol=1e-8, atol=1e-10)
        m_one, c_one = gmr(means, covars, weights, x, in_idx, out_idx)
        np.testing.assert_allclose(m_one, m_batch[n], rtol=1e-12)


def test_matches_gmr_package_predict():
    import gmr as gmr_pkg   # pinned in requirements-test.txt: a missing one fails, never skips
    rng = np.random.default_rng(2)
    means, covars, weights = _random_mixture(rng, 5, 9)
    in_idx, out_idx = np.arange(3), np.arange(3, 9)
    xs = rng.normal(size=(20, 3))
    ref = gmr_pkg.GMM(n_components=5, priors=weights, means=means,
                      covariances=covars).predict(in_idx, xs)
    ours, _ = gmr(means, covars, weights, xs, in_idx, out_idx)
    np.testing.assert_allclose(ours, ref, rtol=1e-8, atol=1e-10)


def test_gmr_rejects_bad_input():
    rng = np.random.default_rng(3)
    means, covars, weights = _random_mixture(rng, 2, 3)
    with pytest.raises(LearningError, match="distinct"):
        gmr(means, covars, weights, np.zeros(1), [0], [0])
    with pytest.raises(LearningError, match="shape"):
        gmr(means, covars, weights, np.zeros(2), [0], [1, 2])
    bad = covars.copy()
    bad[1] = np.diag([1.0, -1.0, 1.0])
    with pytest.raises(LearningError, match="positive definite"):
        gmr(means, bad, weights, np.zeros(2), [0, 1], [2])


# ---------------------------------------------------------------- GMRa


def _left_right_hmm(rng, k=5, n_in=3, n_out=6, stay=0.9):
    """A left-to-right HMM whose input centres are well separated."""
    d = n_in + n_out
    means = rng.normal(scale=0.5, size=(k, d))
    means[:, :n_in] += 4.0 * np.arange(k)[:, None]
    covars = np.stack([_random_spd(rng, d, 0.5) for _ in range(k)])
    transmat = np.zeros((k, k))
    for i in range(k):
        transmat[i, i] = stay
        transmat[i, min(i + 1, k - 1)] += 1.0 - stay
    startprob = np.zeros(k)
    startprob[0] = 1.0
    return SimpleNamespace(means_=means, covars_=covars, transmat_=transmat,
                           startprob_=startprob, learning_rate_hz=100.0)


def _direct_gmra(model, xs, in_idx, out_idx, floor):
    """Eq. (4.11) written out the slow way, step by step."""
    k = model.means_.shape[0]
    a = np.maximum(model.transmat_, floor)
    a /= a.sum(axis=1, keepdims=True)
    pi = np.maximum(model.startprob_, floor)
    pi /= pi.sum()
    alpha = None
    ys, hs = [], []
    for x in xs:
        b = np.array([multivariate_normal(model.means_[i, in_idx],
                                          model.covars_[i][np.ix_(in_idx, in_idx)]).pdf(x)
                      for i in range(k)])
        if alpha is None:
            alpha = pi * b
        else:
            alpha = np.array([sum(alpha[j] * a[j, i] for j in range(k))
                              for i in range(k)]) * b
        alpha = alpha / alpha.sum()
        y = sum(alpha[i] * _conditional(model.means_[i], model.covars_[i], x,
                                        in_idx, out_idx)[0] for i in range(k))
        ys.append(y)
        hs.append(alpha.copy())
    return np.array(ys), np.array(hs)


@pytest.mark.parametrize("floor", [0.0, 1e-3])
def test_gmra_equals_direct_forward_recursion(floor):
    rng = np.random.default_rng(4)
    model = _left_right_hmm(rng)
    in_idx, out_idx = [0, 1, 2], list(range(3, 9))
    # A walk through the input centres, with noise: the forward variable must
    # follow it, so the test exercises real transitions, not one state.
    path = np.repeat(np.arange(5), 6)
    xs = model.means_[path][:, :3] + rng.normal(scale=0.7, size=(path.size, 3))
    ys_ref, hs_ref = _direct_gmra(model, xs, in_idx, out_idx, floor)
    online = GMRa(model, in_idx, out_idx, min_transition=floor)
    assert online.learning_rate_hz == 100.0
    for x, y_ref, h_ref in zip(xs, ys_ref, hs_ref):
        y = online.step(x)
        np.testing.assert_allclose(y, y_ref, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(online.h, h_ref, rtol=1e-7, atol=1e-12)
    assert np.argmax(online.h) == 4
    online.reset()
    np.testing.assert_allclose(online.step(xs[0]), ys_ref[0], rtol=1e-8, atol=1e-10)


def test_gmra_recovers_after_off_script_input_only_with_floor():
    rng = np.random.default_rng(5)
    model = _left_right_hmm(rng, stay=0.9)
    in_idx, out_idx = [0, 1, 2], list(range(3, 9))
    state_in = model.means_[:, :3]
    # Script: walk through the states to the absorbing last one; then the task
    # goes off script — an input far from every component, then the task is
    # set back to state 1, a transition the left-to-right HMM calls impossible.
    xs = np.concatenate([np.repeat(state_in, 6, axis=0),
                         np.full((1, 3), 1e3),
                         np.repeat(state_in[1:2], 8, axis=0)])
    floored = GMRa(model, in_idx, out_idx, min_transition=1e-3)
    strict = GMRa(model, in_idx, out_idx, min_transition=0.0)
    for t, x in enumerate(xs):
        y_floor = floored.step(x)
        strict.step(x)
        assert np.all(np.isfinite(y_floor)) and np.isclose(floored.h.sum(), 1.0)
        if t == 29:
            assert np.argmax(floored.h) == 4 and np.argmax(strict.h) == 4
    assert np.argmax(floored.h) == 1 and floored.h[1] > 0.99
    expected = _conditional(model.means_[1], model.covars_[1], state_in[1],
                            in_idx, out_idx)[0]
    np.testing.assert_allclose(y_floor, expected, atol=1e-3)
    # Without the floor the absorbing state can never be left.
    assert strict.h[4] == pytest.approx(1.0)


def test_gmra_from_gmm_is_plain_gmr():
    rng = np.random.default_rng(6)
    means, covars, weights = _random_mixture(rng, 4, 5)
    model = SimpleNamespace(means_=means, covars_=covars, weights_=weights)
    online = GMRa(model, [0, 1], [2, 3, 4])
    assert online.learning_rate_hz is None
    for x in rng.normal(size=(5, 2)):
        np.testing.assert_allclose(online.step(x), gmr(means, covars, weights, x,
                                                       [0, 1], [2, 3, 4])[0],
                                   rtol=1e-9, atol=1e-12)


def test_gmra_errors():
    with pytest.raises(NotFittedError):
        GMRa(SimpleNamespace(means_=None, covars_=None), [0], [1])
    rng = np.random.default_rng(7)
    model = _left_right_hmm(rng)
    with pytest.raises(LearningError, match="min_transition"):
        GMRa(model, [0, 1, 2], [3], min_transition=0.5)
    with pytest.raises(LearningError, match="shape"):
        GMRa(model, [0, 1, 2], [3]).step(np.zeros(2))


def test_floor_transitions_rows_stochastic():
    a = np.array([[1.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.0, 0.0, 1.0]])
    f = floor_transitions(a, 0.01)
    np.testing.assert_allclose(f.sum(axis=1), 1.0)
    assert f.min() > 0.0
    # by hand: row 0 floored to [1, .01, .01] / 1.02, row 1 to [.5, .5, .01] / 1.01
    np.testing.assert_allclose(f[0], np.array([1.0, 0.01, 0.01]) / 1.02)
    np.testing.assert_allclose(f[1], np.array([0.5, 0.5, 0.01]) / 1.01)


def test_gmra_on_fitted_hmm_resolves_perceptual_alias():
    """With A1's GaussianHMM: the same input calls for two different outputs in
    two phases; GMRa's forward variable tells them apart where GMR averages."""
    from lfd_nodes.learning import gmm as gmm_mod, hmm as hmm_mod
    rng = np.random.default_rng(8)
    # Input goes 0 -> 1 -> 0 (the alias: x = 0 twice), output 1, 0, -1.
    seg = 40
    x = np.concatenate([np.zeros(seg), np.ones(seg), np.zeros(seg)])
    y = np.concatenate([np.ones(seg), np.zeros(seg), -np.ones(seg)])
    demos = [np.column_stack([x, y]) + rng.normal(scale=0.05, size=(3 * seg, 2))
             for _ in range(6)]
    data = np.concatenate(demos)
    lengths = [3 * seg] * 6
    hmm = hmm_mod.GaussianHMM(n_states=3, random_state=0).fit(data, lengths)
    gmm = gmm_mod.GaussianMixture(n_components=3, random_state=0).fit(data)
    test = demos[0]
    online_hmm = GMRa(hmm, [0], [1], min_transition=1e-4)
    online_gmm = GMRa(gmm, [0], [1])
    y_hmm = np.array([online_hmm.step(s[:1]) for s in test])[:, 0]
    y_gmm = np.array([online_gmm.step(s[:1]) for s in test])[:, 0]
    last = slice(2 * seg + 5, 3 * seg)
    assert np.abs(y_hmm[last] - (-1.0)).mean() < 0.1
    assert np.abs(y_gmm[last] - (-1.0)).mean() > 0.5

"""Perception selection: histogram MI, MIFS-U (Algorithms 1 and 2), PCA."""

import numpy as np
import pytest

from lfd_nodes.learning.errors import LearningError
from lfd_nodes.learning.selection import (conditional_mi, discretize, entropy, mifs_threshold, mifs_u,
                                          mutual_information, n_bins, pca_select)


def _gauss_pair(rho, n, seed):
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(n)
    y = rho * x + np.sqrt(1 - rho**2) * rng.standard_normal(n)
    return x, y


def test_mi_of_correlated_gaussians_converges():
    rho = 0.8
    truth = -0.5 * np.log(1 - rho**2)
    errors = [abs(mutual_information(*_gauss_pair(rho, n, seed=1)) - truth) for n in (300, 3000, 60000)]
    assert errors[-1] < 0.03
    assert errors[-1] < errors[0]


def test_mi_of_independent_and_scale_invariance():
    rng = np.random.default_rng(2)
    x, y = rng.standard_normal(20000), rng.standard_normal(20000)
    assert mutual_information(x, y) < 0.02  # only the (B-1)^2/2n bias
    a, b = _gauss_pair(0.6, 5000, seed=3)
    assert mutual_information(a, b) == pytest.approx(mutual_information(1e3 * a + 5, np.exp(b)), abs=1e-12)


def test_constant_channel_has_zero_entropy_and_mi():
    x = np.full(500, 3.0)
    y = np.random.default_rng(0).normal(size=500)
    assert entropy(x) == 0.0
    assert mutual_information(x, y) == 0.0
    assert discretize(y).max() + 1 == n_bins(500)


def _redundant_problem(n=8000, seed=0):
    """y depends on a and b; c is a noisy copy of a; d is noise."""
    rng = np.random.default_rng(seed)
    a, b, d = rng.standard_normal((3, n))
    c = a + 0.1 * rng.standard_normal(n)
    y1 = a + 0.8 * b + 0.3 * rng.standard_normal(n)
    y2 = 0.9 * a + 0.9 * b + 0.3 * rng.standard_normal(n)
    return np.column_stack([a, b, c, d]), np.column_stack([y1, y2])


def test_mifs_u_does_not_pick_the_noisy_copy_second():
    X, Y = _redundant_problem()
    # Check the premise: by plain MI the copy would come second.
    plain = [np.mean([mutual_information(X[:, i], Y[:, j]) for j in range(2)]) for i in range(4)]
    assert np.argsort(plain)[::-1][1] == 2
    res = mifs_u(X, Y, 3, names=["a", "b", "copy", "noise"])
    assert res.selected[:2] == (0, 1)
    assert res.selected_names[:2] == ("a", "b")
    assert len(res.steps) == 3 and res.steps[0].mi.shape == (4, 2) and res.steps[1].mi.shape == (3, 2)
    # step 1 table agrees with conditional_mi (Eq. (3.6), one selected input)
    i = int(np.flatnonzero(res.steps[1].candidates == 2)[0])
    assert res.steps[1].mi[i, 0] == pytest.approx(conditional_mi(X[:, 2], Y[:, 0], X[:, 0]), rel=1e-12)


def test_threshold_algorithm_stops_per_phi():
    X, Y = _redundant_problem()
    res = mifs_threshold(X, Y, phi=0.4)
    assert res.selected[:2] == (0, 1)
    last = res.steps[-1]
    assert last.chosen is None and last.ratio < 0.4
    assert all(s.ratio >= 0.4 for s in res.steps[1:-1])
    # ratio of Eq. (3.7), recomputed from mutual_information and conditional_mi (not from the
    # steps' own tables): the best candidate's mean CMI given the selected inputs over the sum of
    # the mean (conditional) MI each selected input had when it was chosen
    def mean_cmi(i, selected):
        if not selected:
            return np.mean([mutual_information(X[:, i], Y[:, j]) for j in range(Y.shape[1])])
        return np.mean([conditional_mi(X[:, i], Y[:, j], X[:, list(selected)]) for j in range(Y.shape[1])])

    sel = res.selected
    acc = sum(mean_cmi(s, sel[:t]) for t, s in enumerate(sel))
    best = max(mean_cmi(i, sel) for i in range(X.shape[1]) if i not in sel)
    assert len(sel) == 2 and last.ratio == pytest.approx(best / acc, rel=1e-9)
    strict = mifs_threshold(X, Y, phi=1.0)
    assert len(strict.selected) <= len(res.selected)


def test_selection_input_errors():
    X, Y = _redundant_problem(200)
    with pytest.raises(LearningError, match="k=9"):
        mifs_u(X, Y, 9)
    X[17, 2] = np.nan
    with pytest.raises(LearningError, match="sample index 17"):
        mifs_u(X, Y, 2)
    with pytest.raises(LearningError, match="phi"):
        mifs_threshold(Y, Y, phi=0.0)


def test_pca_keeps_98_percent():
    rng = np.random.default_rng(5)
    latent = rng.standard_normal((2000, 2))
    X = latent @ rng.normal(size=(2, 6)) + 0.01 * rng.standard_normal((2000, 6))
    X[:, 3] *= 100.0  # different units must not dominate
    res = pca_select(X, 0.98)
    assert res.n_components == 2
    assert res.kept_variance >= 0.98
    assert res.explained_variance_ratio[:1].sum() < 0.98
    Z = res.transform(X)
    assert Z.shape == (2000, 2)
    np.testing.assert_allclose(res.explained_variance_ratio.sum(), 1.0)

"""Locally weighted regression baseline (§4.2.1, Eq. (4.2))."""

import numpy as np
import pytest

from lfd_nodes.learning.errors import LearningError, NotFittedError
from lfd_nodes.learning.lwr import LocallyWeightedRegression
from lfd_nodes.learning.model_io import load_model, save_model


def test_fits_smooth_nonlinear_1d_function():
    rng = np.random.default_rng(0)
    x = rng.uniform(-3, 3, 400)
    y = np.sin(2 * x) + 0.3 * x ** 2 + rng.normal(scale=0.05, size=x.size)
    model = LocallyWeightedRegression(n_receptive_fields=15, random_state=0).fit(x, y)
    grid = np.linspace(-2.8, 2.8, 200)
    pred = model.predict(grid)[:, 0]
    truth = np.sin(2 * grid) + 0.3 * grid ** 2
    rmse = np.sqrt(np.mean((pred - truth) ** 2))
    assert rmse < 0.03
    # A single affine model (one huge field) cannot follow the curve.
    linear = LocallyWeightedRegression(n_receptive_fields=1, bandwidth=100.0,
                                       random_state=0).fit(x, y)
    assert np.sqrt(np.mean((linear.predict(grid)[:, 0] - truth) ** 2)) > 5 * rmse


def test_one_field_is_ordinary_least_squares_and_multi_output():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(100, 2))
    Y = X @ np.array([[1.0, -2.0, 0.5], [3.0, 0.0, 1.0]]) + np.array([0.1, 0.2, 0.3])
    model = LocallyWeightedRegression(n_receptive_fields=1, bandwidth=1e3, ridge=0.0).fit(X, Y)
    np.testing.assert_allclose(model.predict(X), Y, atol=1e-6)
    # Far from every field it still returns the nearest local model (here the one affine fit), not NaN.
    far = np.full((1, 2), 1e4)
    np.testing.assert_allclose(model.predict(far), far @ np.array([[1.0, -2.0, 0.5], [3.0, 0.0, 1.0]])
                               + np.array([0.1, 0.2, 0.3]), rtol=1e-6)


def test_averages_aliased_targets():
    # The limit the thesis names: the same input with two actions is averaged.
    x = np.tile(np.linspace(0, 1, 50), 2)
    y = np.concatenate([np.ones(50), -np.ones(50)])
    model = LocallyWeightedRegression(n_receptive_fields=5, random_state=0).fit(x, y)
    np.testing.assert_allclose(model.predict([[0.5]]), [[0.0]], atol=1e-6)


def test_errors_and_model_file(tmp_path):
    with pytest.raises(NotFittedError):
        LocallyWeightedRegression().predict(np.zeros((1, 1)))
    with pytest.raises(LearningError, match="n_receptive_fields"):
        LocallyWeightedRegression(n_receptive_fields=20).fit(np.zeros(5), np.zeros(5))
    rng = np.random.default_rng(2)
    X, Y = rng.normal(size=(60, 3)), rng.normal(size=(60, 2))
    model = LocallyWeightedRegression(n_receptive_fields=4, random_state=1).fit(X, Y)
    with pytest.raises(LearningError, match="inputs"):
        model.predict(np.zeros((2, 2)))
    loaded = load_model(save_model(tmp_path / "lwr.npz", model))
    np.testing.assert_array_equal(loaded.predict(X), model.predict(X))

"""Stiffness estimation of §5.2–5.3: WLS on Eq. (5.4), Eq. (5.5) projection, baseline."""

import numpy as np
import pytest

from lfd_nodes.learning.errors import LearningError, NotFittedError
from lfd_nodes.learning.model_io import load_model, save_model
from lfd_nodes.learning.pgmm import ParametricGMM, frame_from_pose
from lfd_nodes.learning.stiffness import (blend_stiffness, split_compliant, estimate_stiffness,
                                          inverse_covariance_stiffness, nearest_spsd,
                                          spring_force, trace_ratio, wls_stiffness,
                                          VirtualSprings)


def _spd(rng, scale):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q @ np.diag(scale * rng.uniform(0.5, 1.5, 3)) @ q.T


def _spring_data(rng, stiffness, n=600, noise=0.5):
    """Two phases, one spring each (one-hot h); attractors move per step."""
    k = stiffness.shape[0]
    labels = rng.integers(k, size=n)
    h = np.eye(k)[labels]
    attractors = rng.normal(scale=0.05, size=(n, k, 3)) + np.array([[0.4, 0, 0.2],
                                                                    [0.1, 0.3, 0.5]])
    x = attractors[np.arange(n), labels] + rng.normal(scale=0.02, size=(n, 3))
    f = spring_force(stiffness, attractors, x, h) + rng.normal(scale=noise, size=(n, 3))
    return x, f, attractors, h


def test_recovers_known_stiffness_from_spring_data():
    rng = np.random.default_rng(0)
    true = np.stack([_spd(rng, 1500.0), _spd(rng, 100.0)])            # stiff, compliant
    x, f, mu, h = _spring_data(rng, true)
    est = estimate_stiffness(x, f, mu, h)
    # 2 cm position spread, 0.5 N force noise: entries within 15 N/m (1 % of stiff).
    np.testing.assert_allclose(est, true, rtol=0, atol=15.0)
    assert trace_ratio(est[0], est[1]) == pytest.approx(trace_ratio(true[0], true[1]),
                                                        rel=0.1)
    # Noise-free data: the WLS solution is exact.
    f_clean = spring_force(true, mu, x, h)
    np.testing.assert_allclose(wls_stiffness(x, f_clean, mu, h), true, rtol=1e-8)


def test_wls_transposes_correctly_for_asymmetric_stiffness():
    rng = np.random.default_rng(1)
    true = rng.normal(scale=100.0, size=(1, 3, 3))
    mu = rng.normal(size=(200, 1, 3))
    x = rng.normal(size=(200, 3))
    h = np.ones((200, 1))
    f = spring_force(true, mu, x, h)
    np.testing.assert_allclose(wls_stiffness(x, f, mu, h), true, rtol=1e-9)


def test_projection_is_symmetric_psd_and_nearest():
    rng = np.random.default_rng(2)
    for _ in range(20):
        m = rng.normal(size=(3, 3)) * 10
        p = nearest_spsd(m)
        np.testing.assert_allclose(p, p.T, atol=1e-12)
        assert np.linalg.eigvalsh(p).min() >= -1e-9
        # The eigen-definition: symmetric part with negative eigenvalues clipped.
        w, v = np.linalg.eigh(0.5 * (m + m.T))
        np.testing.assert_allclose(p, v @ np.diag(np.maximum(w, 0)) @ v.T, atol=1e-9)
        # No random SPSD matrix is closer in the Frobenius norm.
        best = np.linalg.norm(m - p)
        for _ in range(50):
            g = rng.normal(size=(3, 3)) * rng.uniform(0.1, 10)
            cand = g @ g.T
            cand_near = p + 0.1 * cand / np.linalg.norm(cand)          # near the optimum
            assert np.linalg.norm(m - cand) >= best - 1e-9
            assert np.linalg.norm(m - cand_near) >= best - 1e-9
    spd = _spd(rng, 10.0)
    np.testing.assert_allclose(nearest_spsd(spd), spd, atol=1e-10)   # idempotent on SPSD
    stack = rng.normal(size=(4, 3, 3))
    np.testing.assert_allclose(nearest_spsd(stack)[2], nearest_spsd(stack[2]), atol=1e-12)


def test_inverse_covariance_baseline():
    rng = np.random.default_rng(3)
    # Component 0 tight (stiff), component 1 loose (compliant), per datapoint.
    sig = np.array([0.01, 0.05])
    cov = np.stack([np.stack([np.eye(3) * s ** 2 * rng.uniform(0.9, 1.1) for s in sig])
                    for _ in range(30)])                              # (N, K, 3, 3)
    k_inv = inverse_covariance_stiffness(cov, gain=2.0)
    # by hand, one component seen at two datapoints: the inverses diag(100, 25, 4) and
    # diag(25, 100, 4) 1/m^2 average to diag(62.5, 62.5, 4); gain 2 -> diag(125, 125, 8) N/m
    # (the inverse of the mean covariance would give diag(80, 80, 8))
    two = np.array([[np.diag([0.01, 0.04, 0.25])], [np.diag([0.04, 0.01, 0.25])]])   # (2, 1, 3, 3)
    np.testing.assert_allclose(inverse_covariance_stiffness(two, gain=2.0),
                               [np.diag([125.0, 125.0, 8.0])], rtol=1e-12)
    assert trace_ratio(k_inv[0], k_inv[1]) == pytest.approx(25.0, rel=0.05)
    np.testing.assert_allclose(inverse_covariance_stiffness(cov[0]), np.linalg.inv(cov[0]),
                               rtol=1e-10)
    with pytest.raises(LearningError, match="positive definite"):
        inverse_covariance_stiffness(np.zeros((2, 3, 3)))


def test_blend_and_trace_ratio():
    k = np.stack([np.eye(3) * 1000.0, np.eye(3) * 100.0])
    np.testing.assert_allclose(blend_stiffness(k, [0.25, 0.75]), np.eye(3) * 325.0)
    assert blend_stiffness(k, np.full((5, 2), 0.5)).shape == (5, 3, 3)
    assert trace_ratio(k[0], k[1]) == pytest.approx(10.0)
    with pytest.raises(LearningError):
        trace_ratio(k[0], np.zeros((3, 3)))
    with pytest.raises(LearningError, match="responsibilities"):
        wls_stiffness(np.zeros((4, 3)), np.zeros((4, 3)), np.zeros((2, 3)), np.ones((3, 2)))


def test_split_compliant_relative_to_the_stiffest():
    K = np.stack([np.eye(3) * v for v in (230.0, 0.0, 250.0, 30.0, 290.0, 260.0)])
    assert split_compliant(K) == [1, 3]                   # 0 and 30 N/m vs 230+
    assert split_compliant(K[[0, 1, 2]]) == [1]           # one compliant among stiff ones
    # one very stiff outlier does not make the middling springs compliant ...
    K2 = np.stack([np.eye(3) * v for v in (395.0, 285.0, 240.0, 38.0, 684.0, 270.0)])
    assert split_compliant(K2) == [3]
    assert split_compliant(K2, ratio=2.0) == [1, 2, 3, 5]  # ... unless the ratio says so
    assert split_compliant(np.stack([np.eye(3) * 5.0, np.eye(3) * 900.0])) == [0]
    assert split_compliant(np.stack([np.eye(3), np.eye(3)])) == []     # all alike: none compliant
    with pytest.raises(LearningError, match="K >= 2"):
        split_compliant(K[:1])
    with pytest.raises(LearningError, match="non-finite"):
        split_compliant(np.stack([np.eye(3), np.eye(3) * np.nan]))
    with pytest.raises(LearningError, match="ratio"):
        split_compliant(K, ratio=1.0)


def test_virtual_springs_from_a_pgmm_and_model_file(tmp_path):
    """Table 5.1 end to end: data [x, F] with a stiff spring to a point fixed in a
    moving object frame and a compliant one to a point fixed in the robot frame."""
    rng = np.random.default_rng(4)
    k_true = np.stack([np.diag([2000.0, 1000.0, 1500.0]), np.diag([50.0, 50.0, 50.0])])
    rows, As, bs = [], [], []
    robot = frame_from_pose(np.eye(3), np.zeros(3), n_features=6, rotated_blocks=[0, 3],
                            position_block=0)
    for _ in range(12):
        rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        rot *= np.sign(np.linalg.det(rot))
        origin = rng.uniform(-0.5, 0.5, 3)
        obj = frame_from_pose(rot, origin, n_features=6, rotated_blocks=[0, 3],
                              position_block=0)
        targets = [rot @ np.array([0.1, 0.0, 0.05]) + origin, np.array([0.0, 0.6, 0.4])]
        for phase in (1, 0):                                      # compliant, then stiff
            x = targets[phase] + rng.normal(scale=0.02, size=(60, 3))
            f = (targets[phase] - x) @ k_true[phase].T + rng.normal(scale=0.3, size=(60, 3))
            rows.append(np.column_stack([x, f]))
            As.append(np.broadcast_to(np.stack([robot[0], obj[0]]), (60, 2, 6, 6)))
            bs.append(np.broadcast_to(np.stack([robot[1], obj[1]]), (60, 2, 6)))
    X, A, b = np.concatenate(rows), np.concatenate(As), np.concatenate(bs)
    pgmm = ParametricGMM(n_components=2, random_state=0).fit(X, A, b)
    springs = VirtualSprings(position_idx=(0, 1, 2), force_idx=(3, 4, 5)).fit_pgmm(pgmm, X, A, b)
    stiff = int(np.argmax(np.trace(springs.stiffness_, axis1=1, axis2=2)))
    np.testing.assert_allclose(springs.stiffness_[stiff], k_true[0], atol=0.1 * 2000.0)
    np.testing.assert_allclose(springs.stiffness_[1 - stiff], k_true[1], atol=25.0)
    assert trace_ratio(springs.stiffness_[stiff], springs.stiffness_[1 - stiff]) > 10.0
    loaded = load_model(save_model(tmp_path / "springs.npz", springs))
    np.testing.assert_array_equal(loaded.stiffness_, springs.stiffness_)
    mu = np.zeros((2, 3))
    np.testing.assert_allclose(loaded.force(mu, np.ones(3), [0.5, 0.5]),
                               springs.force(mu, np.ones(3), [0.5, 0.5]))
    with pytest.raises(NotFittedError):
        VirtualSprings().force(mu, np.ones(3), [0.5, 0.5])

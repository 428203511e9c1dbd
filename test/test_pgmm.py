"""ParametricGMM (thesis §5.1.1): Eq. (5.1) products, EM of Eq. (5.3), frame recovery."""

import warnings

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from lfd_nodes.learning.errors import LearningError, NotFittedError
from lfd_nodes.learning.model_io import load_model, save_model
from lfd_nodes.learning.pgmm import ParametricGMM, frame_from_pose, project_to_frames

W0 = np.array([0.0, 1.0, 0.5])        # phase-1 target, fixed in the robot frame
O1 = np.array([0.3, -0.2, 0.1])       # phase-2 target, fixed in the object frame


def _rot_x(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _two_frame_demos(rng, n_demos=8, n_steps=100, noise=0.02, late_drift=0.0):
    """Data ``[t, x, y, z]``: first half at W0 (robot frame), second half at O1 in
    a randomly posed object frame. Returns X (N, 4), A (N, 2, 4, 4), b (N, 2, 4)
    and the object poses."""
    xs, As, bs, poses = [], [], [], []
    robot = frame_from_pose(np.eye(3), np.zeros(3), n_features=4, rotated_blocks=[1],
                            position_block=1)
    for _ in range(n_demos):
        rot, origin = _rot_x(rng.uniform(-np.pi, np.pi)), rng.uniform(-2, 2, 3)
        obj = frame_from_pose(rot, origin, n_features=4, rotated_blocks=[1], position_block=1)
        t = np.linspace(0.0, 1.0, n_steps)
        late = (rot @ O1 + origin) + late_drift * np.outer(t - 0.75, rot[:, 1])
        pos = np.where((t < 0.5)[:, None], W0, late)
        pos = pos + rng.normal(scale=noise, size=pos.shape)
        xs.append(np.column_stack([t, pos]))
        As.append(np.broadcast_to(np.stack([robot[0], obj[0]]), (n_steps, 2, 4, 4)))
        bs.append(np.broadcast_to(np.stack([robot[1], obj[1]]), (n_steps, 2, 4)))
        poses.append((rot, origin))
    return np.concatenate(xs), np.concatenate(As), np.concatenate(bs), poses


def test_frame_from_pose_rotates_blocks_and_offsets_position_only():
    rot = _rot_x(0.4)
    A, b = frame_from_pose(rot, [1.0, 2.0, 3.0], n_features=10, rotated_blocks=[1, 4, 7],
                           position_block=1)
    assert A[0, 0] == 1.0 and np.allclose(A[0, 1:], 0.0)          # time untouched
    for s in (1, 4, 7):
        np.testing.assert_array_equal(A[s:s + 3, s:s + 3], rot)
    np.testing.assert_array_equal(b, [0, 1, 2, 3, 0, 0, 0, 0, 0, 0])
    rots = np.stack([_rot_x(a) for a in (0.1, 0.2)])
    A2, b2 = frame_from_pose(rots, np.zeros((2, 3)), n_features=3, rotated_blocks=[0])
    assert A2.shape == (2, 3, 3) and b2.shape == (2, 3)
    with pytest.raises(LearningError, match="position_block"):
        frame_from_pose(rot, np.zeros(3), n_features=6, rotated_blocks=[3], position_block=0)


def test_project_to_frames_inverts_the_frame_map():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(5, 2, 3, 3)) + 3 * np.eye(3)
    b = rng.normal(size=(5, 2, 3))
    local = rng.normal(size=(5, 2, 3))
    X = np.einsum("npij,npj->npi", A, local)[:, 0] + b[:, 0]
    np.testing.assert_allclose(project_to_frames(X, A, b)[:, 0], local[:, 0], atol=1e-12)


def _random_fitted(rng, k=3, p=2, d=4):
    model = ParametricGMM(n_components=k)
    model.weights_ = rng.dirichlet(np.ones(k))
    model.means_ = rng.normal(size=(k, p, d))
    g = rng.normal(size=(k, p, d, d))
    model.covars_ = g @ np.swapaxes(g, -1, -2) / d + 0.2 * np.eye(d)
    return model


def test_product_matches_precision_weighted_direct_computation():
    rng = np.random.default_rng(1)
    model = _random_fitted(rng)
    # General invertible A (not only rotations): the API must not assume them.
    A = rng.normal(size=(2, 4, 4)) + 2.0 * np.eye(4)
    b = rng.normal(size=(2, 4))
    means, covars = model.product(A, b)
    for i in range(3):
        precs = [np.linalg.inv(A[j] @ model.covars_[i, j] @ A[j].T) for j in range(2)]
        centres = [A[j] @ model.means_[i, j] + b[j] for j in range(2)]
        cov_ref = np.linalg.inv(sum(precs))
        mean_ref = cov_ref @ sum(P @ c for P, c in zip(precs, centres))
        np.testing.assert_allclose(covars[i], cov_ref, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(means[i], mean_ref, rtol=1e-9, atol=1e-12)
        # Product of the two frame densities is proportional to N(mu, Sigma).
        pts = rng.normal(size=(6, 4))
        prod = np.prod([multivariate_normal(c, np.linalg.inv(P)).pdf(pts)
                        for P, c in zip(precs, centres)], axis=0)
        ratio = prod / multivariate_normal(means[i], covars[i]).pdf(pts)
        np.testing.assert_allclose(ratio, ratio[0], rtol=1e-8)
    # The batched form agrees with one step at a time.
    A_n = np.stack([A, A + 0.1 * np.eye(4)])
    b_n = np.stack([b, b - 1.0])
    means_n, covars_n = model.product(A_n, b_n)
    np.testing.assert_allclose(means_n[0], means, rtol=1e-12)
    np.testing.assert_allclose(covars_n[1], model.product(A_n[1], b_n[1])[1], rtol=1e-12)


def test_predict_proba_is_eq_5_2_with_product_gaussians():
    rng = np.random.default_rng(2)
    model = _random_fitted(rng)
    A = np.broadcast_to(rng.normal(size=(2, 4, 4)) + 2 * np.eye(4), (5, 2, 4, 4))
    b = np.broadcast_to(rng.normal(size=(2, 4)), (5, 2, 4))
    X = rng.normal(size=(5, 4))
    h = model.predict_proba(X, A, b)
    means, covars = model.product(A[0], b[0])
    lik = np.array([[w * multivariate_normal(m, c).pdf(x)
                     for w, m, c in zip(model.weights_, means, covars)] for x in X])
    np.testing.assert_allclose(h, lik / lik.sum(axis=1, keepdims=True), rtol=1e-8)
    np.testing.assert_allclose(model.score_samples(X, A, b), np.log(lik.sum(axis=1)),
                               rtol=1e-9)


def _random_frames(rng, n):
    """Robot frame plus one randomly posed frame per sample, for data (N, 4)."""
    robot = frame_from_pose(np.eye(3), np.zeros(3), n_features=4, rotated_blocks=[1],
                            position_block=1)
    rots = np.stack([_rot_x(a) for a in rng.uniform(-3, 3, n)])
    obj = frame_from_pose(rots, rng.normal(size=(n, 3)), n_features=4, rotated_blocks=[1],
                          position_block=1)
    A = np.stack([np.broadcast_to(robot[0], (n, 4, 4)), obj[0]], axis=1)
    b = np.stack([np.broadcast_to(robot[1], (n, 4)), obj[1]], axis=1)
    return A, b


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_em_log_likelihood_never_decreases(seed):
    # Heavy-tailed data with no clean structure: EM needs many iterations,
    # which is where a wrong M-step or E-step shows up as a dip.
    rng = np.random.default_rng(seed)
    n = 400
    X = np.column_stack([rng.uniform(0, 1, n), rng.standard_t(3, size=(n, 3))])
    A, b = _random_frames(rng, n)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = ParametricGMM(n_components=4, random_state=seed, max_iter=60,
                              tol=1e-10).fit(X, A, b)
    history = np.array(model.log_likelihood_history_)
    assert history.size >= 30
    assert np.all(np.diff(history) >= -1e-9 * np.abs(history).max())
    assert history[-1] > history[0] + 1e-3


def test_recovers_frame_local_centres_and_generalises_to_a_new_pose():
    # 16 demonstrations, as in §5.3.1 (with 8, some seeds leave EM in a local
    # optimum that keeps one demonstration's late phase in the early cluster).
    rng = np.random.default_rng(4)
    X, A, b, _ = _two_frame_demos(rng, n_demos=16, n_steps=50)
    model = ParametricGMM(n_components=2, random_state=0).fit(X, A, b)
    assert model.converged_ and model.n_frames == 2
    late = int(np.argmax(model.means_[:, 0, 0]))
    early = 1 - late
    # Phase 1 is fixed in the robot frame, phase 2 in the object frame.
    np.testing.assert_allclose(model.means_[early, 0, 1:], W0, atol=0.02)
    np.testing.assert_allclose(model.means_[late, 1, 1:], O1, atol=0.02)
    np.testing.assert_allclose(model.weights_, [0.5, 0.5], atol=0.02)
    # Tight in its own frame, spread in the other one (the object moved).
    assert np.trace(model.covars_[late, 1, 1:, 1:]) < 0.01
    assert np.trace(model.covars_[late, 0, 1:, 1:]) > 0.5
    # A pose never demonstrated: the product puts phase 2 at R O1 + p.
    rot, origin = _rot_x(2.5), np.array([-1.0, 0.7, 1.5])
    robot = frame_from_pose(np.eye(3), np.zeros(3), n_features=4, rotated_blocks=[1],
                            position_block=1)
    obj = frame_from_pose(rot, origin, n_features=4, rotated_blocks=[1], position_block=1)
    means, _ = model.product(np.stack([robot[0], obj[0]]), np.stack([robot[1], obj[1]]))
    np.testing.assert_allclose(means[late, 1:], rot @ O1 + origin, atol=0.03)
    np.testing.assert_allclose(means[early, 1:], W0, atol=0.03)


def test_thesis_e_step_variant_fits_and_is_seeded():
    rng = np.random.default_rng(5)
    X, A, b, _ = _two_frame_demos(rng, n_demos=4, n_steps=60)
    m1 = ParametricGMM(n_components=2, e_step="product", random_state=1).fit(X, A, b)
    m2 = ParametricGMM(n_components=2, e_step="product", random_state=1).fit(X, A, b)
    np.testing.assert_array_equal(m1.means_, m2.means_)
    late = int(np.argmax(m1.means_[:, 0, 0]))
    np.testing.assert_allclose(m1.means_[late, 1, 1:], O1, atol=0.03)


def test_errors_and_round_trip_arrays(tmp_path):
    model = ParametricGMM(n_components=2)
    with pytest.raises(NotFittedError):
        model.product(np.eye(3)[None], np.zeros((1, 3)))
    rng = np.random.default_rng(6)
    X, A, b, _ = _two_frame_demos(rng, n_demos=3, n_steps=40)
    with pytest.raises(LearningError, match="A must have shape"):
        model.fit(X, A[:, :, :3], b)
    with pytest.raises(LearningError, match="e_step"):
        ParametricGMM(e_step="exact").fit(X, A, b)
    singular = A.copy()
    singular[0, 1] = 0.0
    with pytest.raises(LearningError, match="singular"):
        model.fit(X, singular, b)
    model.fit(X, A, b)
    params, arrays = model._to_arrays()
    back = ParametricGMM._from_arrays(params, arrays)
    np.testing.assert_array_equal(back.covars_, model.covars_)
    np.testing.assert_allclose(back.predict_proba(X, A, b), model.predict_proba(X, A, b))
    loaded = load_model(save_model(tmp_path / "pgmm.npz", model))
    assert isinstance(loaded, ParametricGMM) and loaded.e_step == model.e_step
    np.testing.assert_array_equal(loaded.means_, model.means_)
    arrays["means"] = arrays["means"][:1]
    with pytest.raises(LearningError, match="inconsistent"):
        ParametricGMM._from_arrays(params, arrays)


def test_a_model_file_with_a_broken_covariance_or_weights_is_refused(tmp_path):
    from lfd_nodes.learning.errors import ModelFileError

    rng = np.random.default_rng(7)
    X, A, b, _ = _two_frame_demos(rng, n_demos=3, n_steps=40)
    model = ParametricGMM(n_components=2, random_state=0).fit(X, A, b)
    path = save_model(tmp_path / "ok.npz", model)
    assert isinstance(load_model(path), ParametricGMM)
    bad = ParametricGMM(n_components=2, random_state=0).fit(X, A, b)
    bad.covars_ = bad.covars_.copy()
    bad.covars_[1, 1] = -np.eye(bad.covars_.shape[-1])           # not positive definite
    with pytest.raises(ModelFileError, match="frame 1 are invalid"):
        load_model(save_model(tmp_path / "cov.npz", bad))
    bad = ParametricGMM(n_components=2, random_state=0).fit(X, A, b)
    bad.weights_ = np.array([0.9, 0.9])
    with pytest.raises(ModelFileError, match="sum to 1"):
        load_model(save_model(tmp_path / "w.npz", bad))


def test_a_per_feature_covariance_floor_reaches_each_feature_and_survives_a_model_file(tmp_path):
    rng = np.random.default_rng(8)
    X, A, b, _ = _two_frame_demos(rng, n_demos=3, n_steps=40)
    X = X.copy()
    X[:, 0] = 0.5                                        # a constant feature: its variance is the floor alone
    floor = np.array([0.04, 1e-6, 1e-6, 1e-6])
    model = ParametricGMM(n_components=2, reg_covar=floor, random_state=0).fit(X, A, b)
    np.testing.assert_allclose(model.covars_[:, :, 0, 0], 0.04, rtol=1e-9)
    assert model.covars_[:, :, 1, 1].min() < 1e-2       # a tight cluster keeps its own (noise 0.02 m) spread
    loaded = load_model(save_model(tmp_path / "floor.npz", model))
    np.testing.assert_array_equal(np.asarray(loaded.reg_covar), floor)
    np.testing.assert_allclose(loaded.predict_proba(X, A, b), model.predict_proba(X, A, b))
    with pytest.raises(LearningError, match="3 entries for 4 features"):
        ParametricGMM(n_components=2, reg_covar=floor[:3]).fit(X, A, b)
    with pytest.raises(LearningError, match="reg_covar must be"):
        ParametricGMM(n_components=2, reg_covar=[0.1, -1.0, 0.1, 0.1]).fit(X, A, b)
    with pytest.raises(LearningError, match="reg_covar must be"):
        ParametricGMM(n_components=2, reg_covar=float("nan")).fit(X, A, b)

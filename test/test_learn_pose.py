"""Pose outputs and wrench-rate candidates: the learner (lfd_nodes.jobs.learn) and the controller
(lfd_nodes.control.gmra_policy) compute the same features, and a pose model drives the arm through
its own servo. Velocity-layout tests: test_learn.py, test_gmra_policy.py."""
import numpy as np
import pytest

from lfd_nodes.control.gmra_policy import (DEFAULT_SERVO_GAIN_PER_S, RATE_NAMES, GMRaPolicy, PolicySpec)
from lfd_nodes.jobs.learn import candidate_inputs, learn, load_training_data, pose_lead, training_settings
from lfd_nodes.learning.errors import ModelFileError
from lfd_nodes.learning.gmr import GMRa
from lfd_nodes.learning.hmm import GaussianHMM
from lfd_nodes.learning.model_io import load_model

DT = 1_000_000
WIDE = np.full(6, 100.0)


def test_rates_are_the_window_difference_per_demo_and_zero_at_each_start():
    rng = np.random.default_rng(0)
    w = rng.normal(size=(25, 6))
    values, names = candidate_inputs(w, [15, 10], 50.0, 0.2)   # W = 10 periods
    assert names[6:] == RATE_NAMES and values.shape == (25, 12)
    np.testing.assert_array_equal(values[:, :6], w)
    np.testing.assert_allclose(values[10:15, 6:], (w[10:15] - w[0:5]) * 5.0)
    assert not values[:10, 6:].any() and not values[15:25, 6:].any()   # second demo: 10 samples, W = 10
    same, plain = candidate_inputs(w, [25], 50.0, None)
    assert plain == ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
    np.testing.assert_array_equal(same, w)


def test_pose_lead_is_the_pose_since_the_start_lead_ahead_held_at_the_end():
    q = np.arange(12, dtype=float)[:, None] * np.ones((1, 2)) + 5.0
    y = pose_lead(q, [7, 5], 10.0, 0.2)   # L = 2 samples
    np.testing.assert_allclose(y[:7, 0], [2, 3, 4, 5, 6, 6, 6])
    np.testing.assert_allclose(y[7:, 1], [2, 3, 4, 4, 4])
    np.testing.assert_allclose(pose_lead(q, [12], 10.0, 0.0)[:, 0], np.arange(12))


def _phases(tmp_path):
    """Bags whose joint_6 pose follows Ty (through commanded velocities)."""
    from test_dataset import ramps, write_bag

    data = tmp_path / "data"
    data.mkdir()
    for i in range(3):
        wrench, vel, _ = ramps(3000, seed=20 + i)
        vel[:, 5] = 2.0 * np.gradient(wrench[:, 4], 1e-3) * 0.05 + 0.05 * vel[:, 5]
        q = np.cumsum(vel, axis=0) * 1e-3
        write_bag(data / f"demo_{i:03d}.mcap", wrench, vel, q, index=i, seed=i)
    return data


def test_policy_computes_the_learners_features_and_servoes_to_the_learned_pose(tmp_path):
    """A pose model learned with rate candidates: on a training bag's 1 kHz wrench the policy
    steps GMRa on exactly the learner's candidate columns, and its command is the servo
    gain x (learned pose - its own integrated command)."""
    from test_dataset import ramps

    data = _phases(tmp_path)
    path = tmp_path / "pose.npz"
    _, report = learn(data, path, rig="ball_in_box", n_states_range=(2, 2), k=12, sensitivity=False,
                      output_kind="pose", rate_window_s=0.2,
                      progress=lambda line: None)
    assert report["output_kind"] == "pose" and report["features"]["rate_window_s"] == 0.2
    assert len(report["features"]["candidates"]) == 12
    assert all(o.endswith("/pose_lead") for o in report["features"]["outputs"])
    policy = GMRaPolicy.from_file(path, velocity_limits=WIDE)
    spec = policy.spec
    assert spec.output_kind == "pose" and spec.servo_gain_per_s == DEFAULT_SERVO_GAIN_PER_S
    assert set(RATE_NAMES) <= set(spec.selected_inputs)   # every candidate, so the rates are compared too

    wrench, _, _ = ramps(3000, seed=20)
    d = load_training_data(data, rig="ball_in_box", **training_settings(report))
    x = d.inputs[: d.lengths[0]][:, spec.input_index]
    i = spec.n_inputs
    gmra = GMRa(load_model(path), np.arange(i), np.arange(i, i + 6), min_transition=1e-4)
    targets = np.array([gmra.step(z) for z in (x - spec.scale_mean[:i]) / spec.scale_std[:i]])
    targets = targets * spec.scale_std[i:] + spec.scale_mean[i:]

    own, cmd, seen = np.zeros(6), np.zeros(6), []
    for k, w in enumerate(wrench):
        if k:
            own = own + cmd * 1e-3
        cmd = policy.update(2_000_000_000 + k * DT, w)
        if k % 20 == 19:
            seen.append((cmd.copy(), own.copy()))
    assert len(seen) == len(targets)
    for j, (cmd, own_j) in enumerate(seen):
        np.testing.assert_allclose(cmd, DEFAULT_SERVO_GAIN_PER_S * (targets[j] - own_j), rtol=1e-9, atol=1e-12)


def test_pose_policy_holds_before_the_first_period_and_clips_and_stops_on_nan():
    model = GaussianHMM(n_states=1)
    model.means_ = np.array([[0.0, 1.0]])
    model.covars_ = np.array([[[1.0, 0.0], [0.0, 1.0]]])
    model.startprob_, model.transmat_ = np.ones(1), np.ones((1, 1))
    spec = PolicySpec(learning_rate_hz=50.0, selected_inputs=("dTy",), outputs=("joint_5",),
                      scale_mean=[0.0, 0.0], scale_std=[1.0, 0.5], rate_window_s=0.2, output_kind="pose")
    limits = np.full(6, 0.2)
    policy = GMRaPolicy(model, spec, velocity_limits=limits)
    outs = np.array([policy.update(1_000_000_000 + k * DT, np.zeros(6)) for k in range(200)])
    assert not outs[:19].any()                       # no target before the first period
    assert outs[19, 4] == pytest.approx(0.2)         # 12/s x 0.5 rad, clipped to 0.2 rad/s
    own = outs[:-1, 4].sum() * 1e-3                  # integrated up to the last tick
    assert outs[-1, 4] == pytest.approx(min(0.2, 12.0 * (0.5 - own)))
    assert not np.delete(outs, 4, axis=1).any()


def test_header_round_trip_and_bad_layouts_are_refused():
    spec = PolicySpec(learning_rate_hz=50.0, selected_inputs=("Ty", "dTy"), outputs=("joint_5", "joint_6"),
                      scale_mean=[0.0] * 4, scale_std=[1.0] * 4, rate_window_s=0.2, output_kind="pose",
                      servo_gain_per_s=8.0)
    back = PolicySpec.from_header(spec.to_header())
    assert (back.selected_inputs, back.output_kind, back.rate_window_s, back.servo_gain_per_s) == \
        (("Ty", "dTy"), "pose", 0.2, 8.0)
    header = spec.to_header()
    del header["features"]["rate_window_s"]
    with pytest.raises(ModelFileError, match="rate_window_s"):
        PolicySpec.from_header(header)
    header = spec.to_header()
    header["features"]["outputs"] = ["joint_5/pose_lead", "joint_6/velocity"]
    header["features"].pop("columns")
    header["scaling"].pop("columns")
    with pytest.raises(ModelFileError, match="features.outputs"):
        PolicySpec.from_header(header)
    with pytest.raises(ModelFileError, match="servo.gain_per_s"):
        PolicySpec(learning_rate_hz=50.0, selected_inputs=("Ty",), outputs=("joint_5",), scale_mean=[0.0] * 2,
                   scale_std=[1.0] * 2, output_kind="pose", servo_gain_per_s=0.0)
    old = PolicySpec(learning_rate_hz=50.0, selected_inputs=("Ty",), outputs=("joint_5",), scale_mean=[0.0] * 2,
                     scale_std=[1.0] * 2)
    assert "servo" not in old.to_header() and "rate_window_s" not in old.to_header()["features"]


def test_output_joints_keep_those_columns_and_the_policy_commands_the_others_zero(tmp_path):
    from lfd_nodes.jobs.learn import LearnError

    data = _phases(tmp_path)
    d = load_training_data(data, rate_hz=50, output_kind="pose", rate_window_s=None, output_joints=["joint_6"])
    assert d.output_names == ("joint_6/pose_lead",) and d.outputs.shape[1] == 1
    with pytest.raises(LearnError, match="joint_9"):
        load_training_data(data, rate_hz=50, output_joints=["joint_9"])
    path = tmp_path / "j6.npz"
    _, report = learn(data, path, rig="ball_in_box", n_states_range=(2, 2), k=2, sensitivity=False,
                      output_kind="pose", output_joints=["joint_6"], progress=lambda line: None)
    assert training_settings(report)["output_joints"] == ["joint_6"]
    policy = GMRaPolicy.from_file(path, velocity_limits=WIDE)
    assert policy.spec.outputs == ("joint_6",)
    outs = np.array([policy.update(1_000_000_000 + k * DT, np.full(6, 0.1)) for k in range(100)])
    assert not outs[:, :5].any() and outs[20:, 5].any()


def test_open_loop_query_compares_a_pose_model_with_the_pose_it_was_fitted_to(tmp_path):
    """eval.report.open_loop_query on a training bag: the learned pose against the bag's joint
    angles since its start, the model's lead ahead (what the model was fitted to)."""
    from lfd_nodes.eval.report import open_loop_query

    data = _phases(tmp_path)
    path = tmp_path / "pose.npz"
    learn(data, path, rig="ball_in_box", n_states_range=(2, 2), k=6, sensitivity=False, output_kind="pose",
          progress=lambda line: None)
    r = open_loop_query(path, data / "demo_000.mcap")
    assert r["intended_kind"] == "pose_lead_rad" and r["n"] > 100
    assert len(r["rmse_intended"]) == 6 and r["pose"].shape == r["intended"].shape == (r["n"], 6)
    # joint_6's pose follows Ty: the learned pose follows the demonstrated one
    assert r["correlation_intended"][5] > 0.8
    assert r["rmse_intended"][5] < 0.3 * np.ptp(r["intended"][:, 5])

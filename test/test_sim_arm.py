"""The `arm` rig: command rule, tracking, F/T convention, sensor statistics,
seeded determinism, kinematics against finite differences."""
import math

import mujoco
import numpy as np
import pytest

from lfd_nodes.sim import make_rig
from lfd_nodes.sim.arm import NOMINAL_TOOL, TOOL_PLATE, ArmRig
from lfd_nodes.sim.ft_sensor import (FTSensorSpec, add_sensor_imperfections, draw_bias,
                                     mujoco_to_raw)
from lfd_nodes.sim.kinematics import ArmKinematics, damped_pinv
from lfd_nodes.sim.rig import CommandError, resolve_joint_command

NAN6 = [math.nan] * 6
G = 9.81


@pytest.fixture(scope="module")
def rig():
    return ArmRig()


@pytest.fixture(scope="module")
def ideal_rig():
    return ArmRig(ft_sensor=FTSensorSpec.ideal(), encoder_resolution=0.0)


def command(rig, position=NAN6, velocity=NAN6):
    return resolve_joint_command(rig.joint_names, rig.joint_names, position, velocity)


def settle(rig, ticks=400):
    for _ in range(ticks):
        rig.step()


# -- command rule ------------------------------------------------------------

def test_resolve_rejects_bad_commands(rig):
    names = rig.joint_names
    with pytest.raises(CommandError, match="unknown"):
        resolve_joint_command(names, ["joint_1", "elbow"], [0, 0], [0, 0])
    with pytest.raises(CommandError, match="positions"):
        resolve_joint_command(names, names, [0.0] * 5, [0.0] * 6)
    with pytest.raises(CommandError, match="velocities"):
        resolve_joint_command(names, names, [0.0] * 6, [0.0] * 4)
    with pytest.raises(CommandError, match="commands nothing"):
        resolve_joint_command(names, names, NAN6, NAN6)
    cmd = resolve_joint_command(names, ["joint_3"], [0.5], [math.nan])
    assert cmd.position[2] == 0.5 and np.isnan(cmd.position[[0, 1, 3, 4, 5]]).all()


def test_position_target_is_clamped_to_limits(rig):
    rig.reset(seed=0)
    limits = rig.joint_limits
    rig.apply_joint_command(command(rig, position=[10.0, -10.0, math.nan, math.nan, math.nan, math.nan]))
    t = rig.joint_targets
    assert t[0] == pytest.approx(limits[0, 1]) and t[1] == pytest.approx(limits[1, 0])


def test_velocity_is_integrated_clipped_and_nan_joints_hold(rig):
    rig.reset(seed=0)
    q0 = rig.joint_targets
    vmax = np.asarray(rig.params.velocity_limits)
    vel = [0.2, math.nan, -0.1, math.nan, 100.0, math.nan]
    rig.apply_joint_command(command(rig, velocity=vel))
    for _ in range(100):
        rig.step()
    t = rig.joint_targets
    assert t[0] - q0[0] == pytest.approx(0.2 * 0.1, rel=1e-9)
    assert t[2] - q0[2] == pytest.approx(-0.1 * 0.1, rel=1e-9)
    assert t[4] - q0[4] == pytest.approx(vmax[4] * 0.1, rel=1e-9)  # clipped to the limit
    assert t[[1, 3, 5]] == pytest.approx(q0[[1, 3, 5]], abs=0)
    # a later position command replaces the velocity; then the target holds
    rig.apply_joint_command(command(rig, position=[0.1, math.nan, math.nan, math.nan, math.nan, math.nan]))
    rig.step()
    held = rig.joint_targets
    rig.step()
    assert rig.joint_targets == pytest.approx(held, abs=0)
    assert held[0] == 0.1


# -- tracking ---------------------------------------------------------------

@pytest.mark.parametrize("joint", [0, 1, 4])
def test_step_is_tracked_stiffly(ideal_rig, joint):
    rig = ideal_rig
    rig.reset(seed=0)
    target = rig.joint_targets
    target[joint] += 0.02
    rig.apply_joint_command(command(rig, position=target))
    errors = []
    for _ in range(200):
        rig.step()
        errors.append(rig.read_sensors().position[joint] - target[joint])
    errors = np.array(errors)
    assert errors.max() < 0.1 * 0.02          # overshoot under 10 %
    assert abs(errors[99]) < 2e-4             # within 0.2 mrad after 100 ms
    assert abs(errors[-1]) < 2e-4


def test_ramp_is_tracked_without_lag(ideal_rig):
    rig = ideal_rig
    rig.reset(seed=0)
    vel = np.array([0.4, -0.2, 0.3, 0.5, -0.4, 1.0])
    rig.apply_joint_command(command(rig, velocity=vel))
    settle(rig, 300)
    frame = rig.read_sensors()
    # within two ticks of motion of the commanded target, velocity as commanded
    assert np.all(np.abs(frame.position - rig.joint_targets) < 2 * np.abs(vel) * rig.dt + 2e-4)
    assert frame.velocity == pytest.approx(vel, abs=2e-3)


# -- the F/T convention -----------------------------------------------------

@pytest.mark.parametrize("q5_offset", [0.0, 0.6])
def test_static_wrench_convention(ideal_rig, q5_offset):
    """A hanging tool of true mass m reads +m·g along the sensor axis that
    points down, and its torque is com × (m·g) about the sensor origin."""
    rig = ideal_rig
    rig.reset(seed=3)
    target = rig.joint_targets
    target[4] += q5_offset
    rig.apply_joint_command(command(rig, position=target))
    settle(rig, 800)
    tool = rig.true_payload()["tool"]
    assert tool.mass != NOMINAL_TOOL.mass
    site = rig.model.site("ft_sensor")
    R = rig.data.site_xmat[site.id].reshape(3, 3)
    g_sensor = R.T @ np.array([0.0, 0.0, -G])           # gravity in sensor axes
    expected_force = tool.mass * g_sensor                # tool pulls on the sensor
    expected_torque = np.cross(np.asarray(tool.com), expected_force)
    wrench = rig.read_sensors().wrench
    assert wrench[:3] == pytest.approx(expected_force, abs=2e-3 * tool.mass * G)
    assert wrench[3:] == pytest.approx(expected_torque, rel=1e-3, abs=1e-6)
    if q5_offset == 0.0:
        assert wrench[2] == pytest.approx(tool.mass * G, rel=1e-3)   # +m·g along +z
    # MuJoCo's own reading is the opposite sign (support force on the child)
    raw_mj = np.concatenate((rig.data.sensor("ft_force").data, rig.data.sensor("ft_torque").data))
    assert mujoco_to_raw(raw_mj[:3], raw_mj[3:]) == pytest.approx(wrench, abs=1e-12)
    assert raw_mj[:3] == pytest.approx(-expected_force, abs=2e-3 * tool.mass * G)


def test_nominal_tool_matches_the_mjcf():
    model = mujoco.MjModel.from_xml_path(str(TOOL_PLATE))
    body = model.body("tool")
    assert body.mass[0] == pytest.approx(NOMINAL_TOOL.mass)
    assert body.ipos == pytest.approx(NOMINAL_TOOL.com)
    assert body.inertia == pytest.approx(NOMINAL_TOOL.inertia)


def test_true_payload_is_the_unit_fixed_across_episodes(rig):
    """The tool is drawn once from unit_seed; episode seeds do not change it."""
    rig.reset(seed=11)
    a = rig.true_payload()["tool"]
    rig.reset(seed=12)
    b = rig.true_payload()["tool"]
    assert a == b and a != NOMINAL_TOOL
    assert rig.model.body("tool").mass[0] == pytest.approx(a.mass)
    same = ArmRig(unit_seed=0).true_payload()["tool"]
    other = ArmRig(unit_seed=1)
    c = other.true_payload()["tool"]
    assert same == a and c != a
    assert other.model.body("tool").mass[0] == pytest.approx(c.mass)
    p = rig.params
    for t in (a, c):
        assert abs(t.mass / NOMINAL_TOOL.mass - 1) <= p.mass_tolerance
        assert np.all(np.abs(np.subtract(t.com, NOMINAL_TOOL.com)) <= p.com_tolerance)
        assert np.all(np.abs(np.divide(t.inertia, NOMINAL_TOOL.inertia) - 1) <= p.inertia_tolerance)
    with pytest.raises(ValueError, match="unit_seed"):
        ArmRig(unit_seed=-1)


# -- sensor imperfections ---------------------------------------------------

def test_noise_bias_quantisation_statistics():
    spec = FTSensorSpec()
    rng = np.random.default_rng(5)
    bias = draw_bias(rng, spec)
    truth = np.array([1.3, -2.0, 6.4, 0.02, -0.01, 0.003])
    samples = np.array([add_sensor_imperfections(truth, rng, spec, bias) for _ in range(4000)])
    res = np.asarray(spec.resolution)
    counts = samples / res
    assert np.allclose(counts, np.round(counts), atol=1e-6)          # quantised
    sigma = np.asarray(spec.noise_sigma)
    # σ of noise + uniform quantisation error (res²/12), within 8 %
    expected_std = np.sqrt(sigma ** 2 + res ** 2 / 12)
    assert samples.std(axis=0) == pytest.approx(expected_std, rel=0.08)
    # the mean sits at truth + bias (quantisation is unbiased on average)
    assert np.all(np.abs(samples.mean(axis=0) - (truth + bias)) < 4 * expected_std / np.sqrt(4000))
    assert np.all(np.abs(bias) > 0)
    # the range saturates
    big = add_sensor_imperfections(np.full(6, 1e4), rng, spec)
    assert big == pytest.approx(np.asarray(spec.range), abs=res.max())


def test_bias_is_constant_within_an_episode_and_differs_across_seeds():
    spec = FTSensorSpec(bias_drift=0.0)
    rig = ArmRig(ft_sensor=spec)
    means = []
    for seed in (1, 1, 2):
        rig.reset(seed=seed)
        settle(rig, 300)
        first = []
        for _ in range(1000):
            rig.step()
            first.append(rig.read_sensors().wrench - rig.true_wrench())
        first = np.array(first)
        half = len(first) // 2
        sem = np.asarray(spec.noise_sigma) * 3 / np.sqrt(half) + np.asarray(spec.resolution) / 2
        assert np.all(np.abs(first[:half].mean(0) - first[half:].mean(0)) < 2 * sem)
        means.append(first.mean(0))
    assert means[0] == pytest.approx(means[1], abs=0)
    assert np.all(np.abs(means[0] - means[2]) > 0)


def test_same_seed_same_stream_different_seed_differs(rig):
    def stream(seed):
        rig.reset(seed=seed)
        rig.apply_joint_command(command(rig, velocity=[0.1, -0.1, 0.05, 0.2, 0.1, -0.3]))
        out = []
        for _ in range(150):
            rig.step()
            f = rig.read_sensors()
            out.append(np.concatenate((f.position, f.velocity, f.effort, f.wrench)))
        return np.array(out)
    a, b, c = stream(7), stream(7), stream(8)
    assert np.array_equal(a, b)
    assert not np.allclose(a[:, 18:], c[:, 18:])


def test_publish_every_returns_the_mean_of_the_substeps():
    every = ArmRig(publish_every=5)
    single = ArmRig(publish_every=1)
    every.reset(seed=4)
    single.reset(seed=4)
    vel = [0.3, 0.0, 0.0, 0.0, 0.0, 0.5]
    every.apply_joint_command(command(every, velocity=vel))
    single.apply_joint_command(command(single, velocity=vel))
    for _ in range(3):
        frames = []
        for _ in range(5):
            every.step()
            single.step()
            frames.append(single.read_sensors())
        mean = every.read_sensors()
        assert mean.wrench == pytest.approx(np.mean([f.wrench for f in frames], axis=0), abs=1e-12)
        assert mean.position == pytest.approx(np.mean([f.position for f in frames], axis=0), abs=1e-12)
        assert not np.allclose(mean.wrench, frames[-1].wrench)


# -- kinematics -------------------------------------------------------------

def test_fk_matches_rig_and_jacobian_matches_finite_differences(ideal_rig):
    kin = ArmKinematics()
    rng = np.random.default_rng(0)
    rig = ideal_rig
    rig.reset(seed=0)
    q = rig.read_sensors().position
    R, p = kin.sensor_pose(q)
    site = rig.model.site("ft_sensor")
    assert p == pytest.approx(rig.data.site_xpos[site.id], abs=1e-9)
    assert R == pytest.approx(rig.data.site_xmat[site.id].reshape(3, 3), abs=1e-9)
    for _ in range(3):
        q = rng.uniform(kin.joint_limits[:, 0] * 0.8, kin.joint_limits[:, 1] * 0.8)
        J = kin.sensor_jacobian(q)
        R0, p0 = kin.sensor_pose(q)
        h = 1e-6
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = h
            R1, p1 = kin.sensor_pose(q + dq)
            assert (p1 - p0) / h == pytest.approx(J[:3, j], abs=1e-5)
            W = (R1 @ R0.T - R0 @ R1.T) / (2 * h)            # skew(ω) per unit dq
            assert np.array([W[2, 1], W[0, 2], W[1, 0]]) == pytest.approx(J[3:, j], abs=1e-5)
        qdot = rng.normal(size=6)
        assert kin.sensor_angular_velocity(q, qdot) == pytest.approx(J[3:] @ qdot)
        assert kin.sensor_angular_velocity(q, qdot, frame="sensor") == pytest.approx(R0.T @ J[3:] @ qdot)


def test_damped_pinv():
    rng = np.random.default_rng(1)
    J = rng.normal(size=(6, 6))
    assert damped_pinv(J, 0.0) == pytest.approx(np.linalg.pinv(J), abs=1e-8)
    # x = Jd y minimises |J x - y|^2 + lam^2 |x|^2: the gradient vanishes, (J'J + lam^2 I) x = J'y
    # (the objective is strictly convex for lam > 0), for square, wide, tall and singular J
    singular = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 0.0])
    for A, lam in ((J, 0.1), (rng.normal(size=(6, 7)), 0.3), (rng.normal(size=(7, 4)), 0.05),
                   (singular, 0.05)):
        Jd = damped_pinv(A, lam)
        assert Jd.shape == A.T.shape
        for y in rng.normal(size=(5, A.shape[0])):
            x = Jd @ y
            assert (A.T @ A + lam ** 2 * np.eye(A.shape[1])) @ x == pytest.approx(A.T @ y, abs=1e-9)
    with pytest.raises(ValueError, match="damping"):
        damped_pinv(J, -1.0)


# -- registry and parameters ------------------------------------------------

def test_make_rig_registry_and_parameter_errors():
    assert make_rig("arm", publish_every=2).publish_every == 2
    with pytest.raises(ValueError, match="known rigs.*arm"):
        make_rig("crane")
    with pytest.raises(ValueError, match="publish_every.*0"):
        make_rig("arm", publish_every=0)
    with pytest.raises(ValueError, match="unknown rig parameter.*bogus"):
        make_rig("arm", bogus=1)
    with pytest.raises(ValueError, match="velocity_limits"):
        make_rig("arm", velocity_limits=[1.0, 1.0])


def test_ft_reading_sees_the_realised_acceleration(ideal_rig):
    """The F/T sensor is computed with the acceleration the integrator
    applied over the step (Δqvel/dt), not mj_forward's at the new state,
    which differs several-fold under a moving target (arm.py docstring)."""
    rig = ideal_rig
    rig.reset(seed=0)
    vel = np.array([0.5, 0.4, -0.6, 1.5, 1.2, 2.0])
    rig.apply_joint_command(command(rig, velocity=vel))
    settle(rig, 150)
    v0 = rig.data.qvel.copy()
    rig.step()
    realised = (rig.data.qvel - v0) / rig.dt
    np.testing.assert_allclose(rig.data.qacc, realised, rtol=0, atol=1e-9)
    reading = rig.true_wrench()
    mujoco.mj_forward(rig.model, rig.data)
    assert np.abs(rig.data.qacc[:6] - realised[:6]).max() > 5.0
    assert np.abs(rig.true_wrench() - reading).max() > 0.05


def test_rig_ft_sensor_parameter_takes_a_spec_or_its_fields_and_names_a_bad_one():
    from lfd_nodes.sim.arm import ArmParams
    from lfd_nodes.sim.table_assembly import TableAssemblyParams

    for params in (ArmParams, TableAssemblyParams):
        assert params(ft_sensor={"noise_sigma": 0.0}).ft_sensor == FTSensorSpec(noise_sigma=0.0)
        spec = FTSensorSpec.ideal()
        assert params(ft_sensor=spec).ft_sensor is spec
        with pytest.raises(ValueError, match="ft_sensor has an unknown field"):
            params(ft_sensor={"noise": 0.0})
        with pytest.raises(ValueError, match="ft_sensor must be an FTSensorSpec or a dict"):
            params(ft_sensor=0.1)

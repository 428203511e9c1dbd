"""The haptic device, the teleoperation mapping and the ball-in-box operator,
closed loop on the real rigs without ROS.

The closed-loop episodes (:mod:`lfd_nodes.teachers.closed_loop`) stand in
for the graph: a stand-in ``ft_filter`` (nominal container, default
low-pass), the ``haptic`` node's render-then-step, and the graph's two ticks
of command delay. (Without the low-pass the bilateral loop chatters on the
container's vibration, as thesis §3.4.1 reports for the real set-up.)
"""
import math

import numpy as np
import pytest

from lfd_nodes.sim.arm import ArmParams, ArmRig
from lfd_nodes.sim.ball_in_box import BallInBoxRig
from lfd_nodes.sim.kinematics import ArmKinematics
from lfd_nodes.sim.rig import JointCommand
from lfd_nodes.teachers.ball_in_box import (PHASES, PROFILES, BallInBoxOperator,
                                            ContainerGeometry, Perception)
from lfd_nodes.teachers.closed_loop import run_ball_in_box_episode
from lfd_nodes.teachers.haptic_device import (DELTA_MAX_FORCE, DELTA_MAX_TORQUE, DeviceSpec,
                                              HapticDevice, PoseTeleoperation, rotation_matrix,
                                              rotation_vector)

NAN6 = np.full(6, np.nan)
TIME_CAP = 30.0  # s of sim time per episode


@pytest.fixture(scope="module")
def kinematics():
    return ArmKinematics()


@pytest.fixture(scope="module")
def arm_rig():
    return ArmRig()


@pytest.fixture(scope="module")
def box_rig():
    return BallInBoxRig()


# -- device -------------------------------------------------------------------

def test_render_scales_and_saturates_keeping_direction():
    device = HapticDevice(DeviceSpec(force_scale=5.0, torque_scale=1.0))
    small = np.array([0.1, -0.2, -0.3, 0.01, 0.02, -0.005])
    np.testing.assert_allclose(device.render(small), [0.5, -1.0, -1.5, 0.01, 0.02, -0.005])
    big = np.array([30.0, 0.0, -40.0, 0.0, 3.0, 4.0])
    fb = device.render(big)
    assert np.linalg.norm(fb[:3]) == pytest.approx(DELTA_MAX_FORCE)
    assert np.linalg.norm(fb[3:]) == pytest.approx(DELTA_MAX_TORQUE)
    np.testing.assert_allclose(fb[:3] / np.linalg.norm(fb[:3]), [0.6, 0.0, -0.8])
    np.testing.assert_allclose(fb[3:] / np.linalg.norm(fb[3:]), [0.0, 0.6, 0.8])
    with pytest.raises(ValueError, match="wrench_base_aligned"):
        device.render([0.0] * 5)


def test_handle_stops_at_the_workspace_and_reports_its_pose():
    spec = DeviceSpec()
    device = HapticDevice(spec)
    pos, rot = device.move_handle([0.5, -0.01, 0.0], [0.0, 0.0, 1.0])
    np.testing.assert_allclose(pos, [spec.workspace_half, -0.01, 0.0])
    np.testing.assert_allclose(rot, [0.0, 0.0, spec.rotation_half])
    pose = device.pose7()
    assert np.linalg.norm(pose[3:]) == pytest.approx(1.0)
    assert 2 * math.atan2(pose[5], pose[6]) == pytest.approx(spec.rotation_half)


def test_rotation_vector_inverts_rotation_matrix():
    rng = np.random.default_rng(3)
    for _ in range(20):
        r = rng.normal(size=3)
        r *= rng.uniform(0.0, 3.0) / np.linalg.norm(r)
        np.testing.assert_allclose(rotation_vector(rotation_matrix(r)), r, atol=1e-9)


# -- teleoperation mapping (arm rig) ------------------------------------------------

def _drive(rig, teleop, handle_pos, handle_rot, ticks=400):
    """Hold a handle pose for ``ticks``; return the joint velocities commanded."""
    log = []
    for _ in range(ticks):
        q = rig.read_sensors().position
        qdot = teleop.joint_velocity(handle_pos, handle_rot, q)
        rig.apply_joint_command(JointCommand(position=NAN6, velocity=qdot))
        rig.step()
        log.append(qdot)
    return np.array(log)


@pytest.mark.parametrize("axis", range(6))
def test_teleoperation_moves_the_tool_the_way_the_handle_points(arm_rig, kinematics, axis):
    teleop = PoseTeleoperation(kinematics, ArmParams().velocity_limits,
                               control_point=(0.0, 0.0, 0.1))
    arm_rig.reset(seed=0)
    q0 = arm_rig.read_sensors().position
    teleop.engage(q0)
    R0, p0 = teleop.control_point_pose(q0)
    offset = np.zeros(6)
    offset[axis] = 0.02 if axis < 3 else math.radians(5.0)
    qdots = _drive(arm_rig, teleop, offset[:3], offset[3:])
    R1, p1 = teleop.control_point_pose(arm_rig.read_sensors().position)
    moved = np.concatenate((p1 - p0, rotation_vector(R1 @ R0.T)))
    scale = [teleop.mapping.position_scale] * 3 + [teleop.mapping.rotation_scale] * 3
    want = offset * np.array(scale)
    # after 0.4 s (≈ 5 servo time constants) the tool has moved as commanded,
    # along the commanded axis and not along the others
    part = slice(0, 3) if axis < 3 else slice(3, 6)
    cosine = moved[part] @ want[part] / (np.linalg.norm(moved[part]) * np.linalg.norm(want[part]))
    assert cosine > 0.99
    np.testing.assert_allclose(moved, want, atol=0.03 * np.abs(want).max())
    assert np.abs(qdots).max() > 0.01


def test_joint_velocities_keep_direction_within_limits(kinematics):
    limits = np.asarray(ArmParams().velocity_limits)
    teleop = PoseTeleoperation(kinematics, limits)
    q = np.radians([10, 30, 100, 5, 50, -10])
    J = teleop.jacobian(q)
    twist = np.array([2.0, -1.0, 0.5, 3.0, -2.0, 1.0])  # far beyond the arm's speeds
    qdot = teleop.joint_velocity_for_twist(twist, q)
    assert np.all(np.abs(qdot) <= limits + 1e-12)
    assert np.isclose(np.abs(qdot / limits).max(), 1.0)
    small = teleop.joint_velocity_for_twist(twist * 1e-3, q)
    np.testing.assert_allclose(qdot / np.linalg.norm(qdot), small / np.linalg.norm(small))
    # a joint at its upper limit is not driven further
    q_lim = q.copy()
    q_lim[0] = teleop.joint_limits[0, 1]
    for sign in (1.0, -1.0):
        v = teleop.joint_velocity_for_twist(sign * np.array([0, 0.1, 0, 0, 0, 0.5]), q_lim)
        assert v[0] <= 1e-12
    assert np.linalg.norm(J @ small - twist * 1e-3) < 0.05 * np.linalg.norm(twist * 1e-3)


def test_teleoperation_needs_engaging(kinematics):
    teleop = PoseTeleoperation(kinematics, ArmParams().velocity_limits)
    with pytest.raises(RuntimeError, match="engage"):
        teleop.joint_velocity(np.zeros(3), np.zeros(3), np.zeros(6))


# -- perception -------------------------------------------------------------------

def test_perception_delays_the_stream():
    eye = Perception(0.15)
    assert eye.perceive(0.0) is None
    for k in range(1000):
        eye.observe(k * 0.001, [k * 0.001, 0.0, 0.0])
    stamp, value = eye.perceive(0.5)
    assert stamp == pytest.approx(0.35)
    assert value[0] == pytest.approx(0.35)
    with pytest.raises(ValueError, match="before"):
        eye.observe(0.1, [0.0, 0.0, 0.0])


def test_perception_noise_is_seeded_and_of_the_stated_size():
    def seen(seed):
        eye = Perception(0.1, noise_std=0.001, drift_std=0.002, drift_time=0.3,
                         rng=np.random.default_rng(seed))
        out = []
        for k in range(20000):
            eye.observe(k * 0.001, np.zeros(3))
            got = eye.perceive(k * 0.001)
            if got is not None:
                out.append(got[1])
        return np.array(out)

    a, b, c = seen(1), seen(1), seen(2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    std = a.std(axis=0)
    assert np.all((std > 0.0015) & (std < 0.0030))  # sqrt(1² + 2²) mm ≈ 2.2 mm
    # the wandering part makes neighbouring samples agree
    assert np.corrcoef(a[:-10, 0], a[10:, 0])[0, 1] > 0.6


def test_nominal_geometry_places_the_ball(box_rig, kinematics):
    geometry = ContainerGeometry.nominal()
    box_rig.reset({"position": 4}, seed=0)
    for _ in range(300):
        box_rig.step()
    q = box_rig.read_sensors().position
    R, p = kinematics.sensor_pose(q)
    local = (R @ geometry.R_sensor_box).T @ (box_rig.ground_truth()["ball"] - p - R @ geometry.p_sensor_box)
    np.testing.assert_allclose(local, box_rig.ball_in_box(), atol=0.0015)


# -- closed loop on the ball_in_box rig --------------------------------------------

# (profile, initial position): opposite wall corners (1, 4), back end (10),
# hole wall (7), every profile; the bench runs all ten with more seeds.
EPISODES = [("careful", 1), ("brisk", 10), ("novice", 4), ("brisk", 7)]


@pytest.fixture(scope="module")
def episodes(box_rig, kinematics):
    operators = {name: BallInBoxOperator(kinematics, profile=name) for name in PROFILES}
    return [run_ball_in_box_episode(box_rig, operators[name], {"position": position},
                                    seed=100 + i, time_cap=TIME_CAP)
            for i, (name, position) in enumerate(EPISODES)]


def test_the_ball_leaves_through_the_hole(episodes):
    out = [e.succeeded and e.duration < TIME_CAP for e in episodes]
    assert sum(out) >= math.ceil(0.9 * len(episodes)), [(e.events, e.duration) for e in episodes]


def test_phases_follow_the_strategy_in_order(episodes):
    for (name, position), e in zip(EPISODES, episodes):
        phases = [p for _, p in e.phases]
        assert phases == list(PHASES[:len(phases)]), (name, position, phases)
        assert phases[0] == "to_wall"
        times = [t for t, _ in e.phases]
        assert times == sorted(times)
        assert times[0] >= e.person.hesitation - 1e-9
        if position in (1, 4, 5, 10):  # away from the hole wall: both phases are needed
            assert "along_wall" in phases, (name, position, phases)


def test_wrist_roll_drives_the_ball_across_and_wrist_pitch_along(episodes):
    # thesis §4.3.3.1: the first movement is mostly q6, rolling along the
    # wall mostly q5; here it follows from the arm's pose, not from a script.
    # Measured on the angle each joint sweeps in a phase (the commanded
    # velocities integrated), not on the velocities' RMS: the pitches that
    # roll the ball along the wall are 1-3 deg, and the hand's noise and
    # tremor dominate the RMS of the velocities.
    # Since the rolling friction is a real ball's (5e-6 m, not MuJoCo's 1e-4 m: dd56988) the ball
    # rolls along the wall at a pitch of a fraction of a degree, so in a short along-wall phase the
    # hand's levelling of the roll can sweep as much as the pitch: pitch's share must rise in every
    # episode, and by 1.5x in the median episode (measured: 4.8x, 3.5x and 1.28x on these three).
    gains = []
    for (name, position), e in zip(EPISODES, episodes):
        if position not in (1, 4, 10):
            continue
        bounds = [t for t, _ in e.phases] + [e.duration]
        angle = np.cumsum(e.qdot, axis=0) * 0.001
        swept = {}
        for (t0, phase), t1 in zip(e.phases, bounds[1:]):
            segment = angle[int(t0 / 0.001):int(t1 / 0.001)]
            swept[phase] = segment.max(axis=0) - segment.min(axis=0)
        assert np.argmax(swept["to_wall"]) == 5, (name, position, swept)
        ratio = {p: r[4] / r[5] for p, r in swept.items()}
        assert ratio["along_wall"] > ratio["to_wall"], (name, position, ratio)
        gains.append(ratio["along_wall"] / ratio["to_wall"])
    assert len(gains) == 3 and np.median(gains) > 1.5, gains


def test_every_joint_velocity_channel_varies(episodes):
    for e in episodes:
        qdot = e.qdot
        assert np.all(qdot.std(axis=0) > 1e-3), qdot.std(axis=0)
        assert np.all(np.ptp(qdot, axis=0) > 5e-3)


def test_demonstrations_differ_between_seeds_and_repeat_with_one(box_rig, kinematics):
    operator = BallInBoxOperator(kinematics, profile="brisk")
    run = lambda seed: run_ball_in_box_episode(box_rig, operator, {"position": 3},  # noqa: E731
                                               seed=seed, time_cap=1.0)
    a, b, c = run(7), run(7), run(8)
    np.testing.assert_array_equal(a.qdot, b.qdot)
    assert a.phases == b.phases and a.person == b.person
    assert a.person != c.person
    assert np.abs(a.qdot - c.qdot).max() > 1e-2


def test_profiles_are_named_and_unknown_ones_rejected(kinematics):
    assert {"careful", "brisk", "novice"} <= set(PROFILES)
    with pytest.raises(ValueError, match="profile"):
        BallInBoxOperator(kinematics, profile="expert")

"""The `ball_in_box` rig: container mode, ball physics, hole, initial positions,
mass dominance."""
import math

import mujoco
import numpy as np
import pytest

from lfd_nodes.sim import make_rig
from lfd_nodes.sim.ball_in_box import (BALL_BOX, BALL_RADIUS, FLOOR_HALF, INITIAL_POSITIONS,
                                       NOMINAL_ADAPTER, NOMINAL_BALL, NOMINAL_CONTAINER,
                                       BallInBoxRig, measure_container_mode,
                                       random_ball_position)
from lfd_nodes.sim.ft_sensor import FTSensorSpec
from lfd_nodes.sim.rig import resolve_joint_command

NAN6 = [math.nan] * 6
G = 9.81


@pytest.fixture(scope="module")
def rig():
    return BallInBoxRig(ft_sensor=FTSensorSpec.ideal())


def velocity(rig, **joints):
    vel = [0.0] * 6
    for name, v in joints.items():
        vel[int(name[1:]) - 1] = v
    rig.apply_joint_command(resolve_joint_command(rig.joint_names, rig.joint_names, NAN6, vel))


def run(rig, ticks):
    for _ in range(ticks):
        rig.step()


def gravity_in_box(rig):
    R = rig.data.xmat[rig.model.body("container").id].reshape(3, 3)
    return R.T @ np.array([0.0, 0.0, -1.0])


@pytest.mark.parametrize("seed", [0, 1])
def test_container_mode_is_near_7_5_hz(rig, seed):
    rig.reset({"ball_uv": [0.0, 0.0]}, seed=seed)
    peak, freqs, spectrum = measure_container_mode(rig)
    assert 6.5 <= peak <= 8.5
    # a resonance, not a broad hump: the peak dominates 1-3 Hz and 20-40 Hz
    band = lambda lo, hi: spectrum[(freqs >= lo) & (freqs <= hi)].max()
    assert band(peak - 0.2, peak + 0.2) > 5 * max(band(1, 3), band(20, 40))


def test_floor_is_level_at_home_and_ball_rests(rig):
    rig.reset({"position": 10}, seed=0)
    start = rig.ball_in_box()
    run(rig, 500)
    tilt = math.degrees(math.acos(min(1.0, rig.floor_normal()[2])))
    assert tilt < 0.4
    assert np.linalg.norm(rig.ball_in_box() - start) < 0.005
    assert not rig.done() and rig.pop_events() == []


@pytest.mark.parametrize("joint,speed", [("q5", 0.5), ("q5", -0.5), ("q6", 0.5)])
def test_ball_rolls_to_the_lower_side(rig, joint, speed):
    rig.reset({"ball_uv": [0.02, -0.01]}, seed=2)
    start = rig.ball_in_box()
    velocity(rig, **{joint: speed})
    run(rig, 160)                      # ≈ 4.6° of tilt
    velocity(rig)
    run(rig, 600)
    g = gravity_in_box(rig)
    downhill = g[:2] / np.linalg.norm(g[:2])
    moved = rig.ball_in_box()[:2] - start[:2]
    assert moved @ downhill > 0.03                       # rolled downhill by > 3 cm
    assert abs(moved @ np.array([-downhill[1], downhill[0]])) < 0.01
    assert not rig.done()


def test_ball_pressed_to_the_hole_wall_rolls_along_it_at_a_small_pitch(rig):
    """The ball in the floor-wall corner rolls on both contacts (spinning
    about the vertical): with the Hertzian spin friction it starts along the
    wall below 1 deg of pitch. MuJoCo's default spin friction held it there
    up to 2.7 deg (ball_in_box_scene.xml), the stick-slip the learned policies
    dead-locked on."""
    rig.reset({"ball_uv": [-0.03, FLOOR_HALF[1] - BALL_RADIUS - 0.0005]}, seed=0)
    velocity(rig, q6=-0.15)
    run(rig, 580)                      # roll ≈ 5°: the ball pressed to the hole wall
    velocity(rig)
    run(rig, 500)
    start = rig.ball_in_box()
    assert start[1] > FLOOR_HALF[1] - BALL_RADIUS - 0.002
    pitch = 0.0
    rate = math.radians(0.5)           # rad/s, back side up: the ball's way is +u
    while abs(rig.ball_in_box()[0] - start[0]) < 0.003:
        velocity(rig, q5=rate)
        run(rig, 10)
        pitch += rate * 0.01
        assert pitch < math.radians(1.0), "the ball stuck to the wall up to 1 deg of pitch"
    assert rig.ball_in_box()[0] > start[0]   # it rolled the way the floor slopes


@pytest.mark.parametrize("speed", [0.05, -0.05])
def test_a_rolling_ball_coasts_on_the_floor(rig, speed):
    """Rolling friction is Tabor's hysteresis (5e-6 m, ball_in_box_scene.xml): a ball
    sent at 5 cm/s across the box at home rolls on for more than 4 cm in 1.2 s, either
    way. MuJoCo's default (1e-4 m, a 0.57 deg dead band) stopped it within ≈ 2 cm."""
    rig.reset({"ball_uv": [0.0, 0.0], "ball_uv_velocity": [speed, 0.0]}, seed=0)
    run(rig, 1200)
    assert abs(rig.ball_in_box()[0]) > 0.04


def run_until_done(rig, ticks):
    for _ in range(ticks):
        rig.step()
        if rig.done():
            return True
    return False


def assert_ball_out(rig):
    events = rig.pop_events()
    assert [e["event"] for e in events] == ["ball_out"]
    assert len(events[0]["ball"]) == 3 and events[0]["t"] > 0
    assert rig.ball_in_box()[1] > FLOOR_HALF[1]          # it left through the +v wall
    assert rig.pop_events() == []


def test_ball_exits_through_the_hole_from_in_front_of_it(rig):
    rig.reset({"ball_uv": [0.0, 0.02]}, seed=3)
    velocity(rig, q6=-0.3)
    run(rig, 150)                      # roll ≈ 2.6°, hole wall lower
    velocity(rig)
    assert run_until_done(rig, 1500)
    assert_ball_out(rig)


def test_ball_exits_through_the_hole_when_guided_along_the_wall(rig):
    """From position 7 (hole wall, 5 cm in front of the hole), the thesis
    strategy: press the ball to the hole wall (roll), roll it along the wall
    (pitch), and level the pitch as it reaches the hole, which it does not
    fit through while pressed sideways against the hole's edge."""
    rig.reset({"position": 7}, seed=3)
    velocity(rig, q6=-0.3)
    run(rig, 100)                      # roll ≈ 1.7°: ball pressed to the hole wall
    velocity(rig, q5=-0.3)
    run(rig, 60)                       # pitch ≈ 1°: back side lower
    velocity(rig)
    for _ in range(3000):
        rig.step()
        if rig.ball_in_box()[0] < 0.012 or rig.done():
            break
    assert not rig.done()
    velocity(rig, q5=0.3)
    run(rig, 60)                       # pitch back to level
    velocity(rig)
    assert run_until_done(rig, 3000)
    assert_ball_out(rig)


def test_ball_passing_beside_the_hole_stays_in(rig):
    """Rolling along the far (right) wall past the hole's u does not exit."""
    rig.reset({"position": 3}, seed=3)
    velocity(rig, q6=0.3)
    run(rig, 100)                      # right wall lower
    velocity(rig, q5=-0.4)
    run(rig, 150)
    velocity(rig)
    run(rig, 1500)
    assert not rig.done()
    assert rig.ball_in_box()[0] < -0.08                  # it reached the back-right corner


def test_a_start_may_set_the_ball_rolling_and_it_overshoots_the_hole(rig):
    """``ball_uv_velocity``: the ball starts rolling without slip (it keeps its speed on
    the level floor, apart from rolling friction) and, sent along the hole wall at
    0.2 m/s with no command, rolls over the hole to the far corner (the evaluation's
    overshoot starts); a bad velocity is refused with the key named."""
    u0, v0 = INITIAL_POSITIONS[7]
    used = rig.reset({"ball_uv": [u0, v0], "ball_uv_velocity": [-0.2, 0.0]}, seed=1)
    assert used["ball_uv_velocity"] == [-0.2, 0.0]
    d = rig.data
    dof = rig._ball_dof
    lin, ang = d.qvel[dof:dof + 3].copy(), d.qvel[dof + 3:dof + 6].copy()
    assert np.linalg.norm(lin) == pytest.approx(0.2)
    contact = lin + np.cross(ang, -BALL_RADIUS * rig.floor_normal())
    assert np.linalg.norm(contact) < 1e-9                    # rolling, not sliding
    run(rig, 100)
    u1 = rig.ball_in_box()[0]
    assert 0.05 - 0.1 * 0.2 * 1.05 < u1 < 0.05 - 0.1 * 0.2 * 0.85   # kept its speed for 0.1 s
    run(rig, 2000)
    assert not rig.done()
    assert rig.ball_in_box()[0] < -0.08                      # over the hole and on to the corner
    rest = rig.reset({"ball_uv": [u0, v0]}, seed=1)
    assert "ball_uv_velocity" not in rest and np.all(d.qvel[dof:dof + 6] == 0.0)
    for bad in ([0.6, 0.0], [float("nan"), 0.0], [0.1]):
        with pytest.raises(ValueError, match="ball_uv_velocity"):
            rig.reset({"position": 7, "ball_uv_velocity": bad})


def test_initial_positions_valid_and_seeded(rig):
    half = np.array(FLOOR_HALF)
    for k, uv in INITIAL_POSITIONS.items():
        gap = half - np.abs(uv)
        assert np.all(gap >= BALL_RADIUS)                 # on the floor, not in a wall
        assert np.min(gap) < BALL_RADIUS + 0.005          # along an edge
        used = rig.reset({"position": k}, seed=0)
        assert used["ball_position"] == k
        assert rig.ball_in_box()[:2] == pytest.approx(uv, abs=1e-6)
        assert rig.ball_in_box()[2] == pytest.approx(BALL_RADIUS, abs=5e-4)
    assert len(INITIAL_POSITIONS) == 10
    predefined = np.array(list(INITIAL_POSITIONS.values()))
    a = [random_ball_position(np.random.default_rng(s)) for s in range(50)]
    assert a == [random_ball_position(np.random.default_rng(s)) for s in range(50)]
    assert len(set(a)) == 50
    for uv in a:
        assert np.min(np.linalg.norm(predefined - uv, axis=1)) >= 2 * BALL_RADIUS
        assert np.all(np.abs(uv) <= half - BALL_RADIUS)
    r1 = rig.reset(None, seed=5)
    r2 = rig.reset(None, seed=5)
    r3 = rig.reset(None, seed=6)
    assert r1 == r2 and r1["ball_uv"] != r3["ball_uv"] and r1["ball_position"] is None
    with pytest.raises(ValueError, match="position"):
        rig.reset({"position": 11})
    with pytest.raises(ValueError, match="ball_uv"):
        rig.reset({"ball_uv": [0.5, 0.0]})


def test_container_mass_dominates_the_raw_wrench(rig):
    rig.reset({"position": 5}, seed=4)
    run(rig, 1000)
    force = np.mean([rig.step() or rig.read_sensors().wrench[:3] for _ in range(1000)], axis=0)
    true = rig.true_payload()
    payload = true["box_adapter"].mass + true["container"].mass
    ball = true["ball"].mass
    assert np.linalg.norm(force) == pytest.approx((payload + ball) * G, rel=5e-3)
    assert payload > 8 * ball
    # moving the ball across the box changes the torque far above the noise σ
    rig.reset({"ball_uv": [0.0, 0.0]}, seed=4)
    run(rig, 1000)
    before = rig.read_sensors().wrench[3:]
    velocity(rig, q6=0.5)
    run(rig, 150)
    velocity(rig)
    run(rig, 600)                      # the ball rolls to the lower (right) wall
    assert abs(rig.ball_in_box()[1]) > 0.05               # the ball went to a side wall
    velocity(rig, q6=-0.05)            # levelled back slowly: a quick return throws the freely
    run(rig, 1500)                     # rolling ball off the wall (rolling friction 5e-6 m)
    velocity(rig)
    run(rig, 200)
    after = rig.read_sensors().wrench[3:]
    assert abs(rig.ball_in_box()[1]) > 0.05               # and stayed at the wall
    assert np.max(np.abs(after - before)) > 10 * FTSensorSpec().noise_sigma[3]


def test_nominal_inertials_match_the_mjcf():
    spec = mujoco.MjSpec.from_file(str(BALL_BOX))
    model = spec.compile()
    for name, nominal in (("box_adapter", NOMINAL_ADAPTER), ("container", NOMINAL_CONTAINER)):
        body = model.body(name)
        assert body.mass[0] == pytest.approx(nominal.mass)
        assert body.ipos == pytest.approx(nominal.com)
        assert body.inertia == pytest.approx(nominal.inertia)
    ball = BallInBoxRig(mass_tolerance=0.0, inertia_tolerance=0.0, com_tolerance=0.0)
    assert ball.true_payload()["ball"].mass == pytest.approx(NOMINAL_BALL.mass)
    assert ball.model.body("ball").mass[0] == pytest.approx(NOMINAL_BALL.mass)


def test_true_masses_are_the_unit_and_ground_truth(rig):
    rig.reset({"position": 1}, seed=8)
    a = rig.true_payload()
    rig.reset({"position": 1}, seed=9)
    b = rig.true_payload()
    assert a == b                                   # one physical unit across episodes
    assert a["container"].mass != NOMINAL_CONTAINER.mass and a["ball"].mass != NOMINAL_BALL.mass
    c = BallInBoxRig(unit_seed=3).true_payload()
    assert a["container"].mass != c["container"].mass and a["ball"].mass != c["ball"].mass
    truth = rig.ground_truth()
    assert {"ball", "ball_in_box", "container", "tool"} <= set(truth)
    assert truth["ball"].shape == (3,) and truth["container"].shape == (7,)
    assert truth["ball"] == pytest.approx(rig.data.xpos[rig.model.body("ball").id])


def test_without_ball_the_sensor_sees_the_same_empty_container():
    full = BallInBoxRig(ft_sensor=FTSensorSpec.ideal(), unit_seed=2)
    empty = make_rig("ball_in_box", ft_sensor=FTSensorSpec.ideal(), unit_seed=2, with_ball=False)
    assert "ball" not in [empty.model.body(i).name for i in range(empty.model.nbody)]
    assert empty.model.nq == full.model.nq - 7
    true = empty.true_payload()
    assert set(true) == {"box_adapter", "container"}
    assert true["container"] == full.true_payload()["container"]
    assert empty.reset(seed=1) == {"q": empty.reset(seed=1)["q"], "with_ball": False}
    run(empty, 1500)
    force = np.linalg.norm(empty.read_sensors().wrench[:3])
    assert force == pytest.approx((true["box_adapter"].mass + true["container"].mass) * G, rel=2e-3)
    assert empty.pop_events() == [] and not empty.done()
    assert {"ball", "ball_in_box"}.isdisjoint(empty.ground_truth())
    with pytest.raises(ValueError, match="with_ball"):
        empty.reset({"position": 3})
    with pytest.raises(ValueError, match="with_ball"):
        make_rig("ball_in_box", with_ball="no")
    # the empty container still rings near 7.5 Hz (higher without the ball's inertia)
    empty.reset(seed=0)
    peak, _, _ = measure_container_mode(empty)
    assert 7.5 < peak <= 8.5


def test_seeded_sensor_stream_is_reproducible():
    rig = make_rig("ball_in_box")
    def stream(seed):
        rig.reset({"position": 4}, seed=seed)
        velocity(rig, q6=-0.4, q5=0.2)
        out = []
        for _ in range(300):
            rig.step()
            out.append(rig.read_sensors().wrench)
        return np.array(out)
    a, b, c = stream(1), stream(1), stream(2)
    assert np.array_equal(a, b) and not np.allclose(a, c)


@pytest.mark.parametrize("position", [5, 7])
def test_episode_starts_without_a_ring(rig, position):
    """Mount at its static deflection and the ball at its resting contact
    penetration at reset: the first 50 ms (the ft_filter's tare) stay quiet
    (was 0.3-0.4 N·m peak-to-peak with the ball dropped from 0.2 mm)."""
    rig.reset({"position": position}, seed=0)
    ty = [rig.step() or rig.true_wrench()[4] for _ in range(50)]
    assert np.ptp(ty) < 0.08

"""Physics of the `table_assembly` rig (lfd_nodes/sim/table_assembly.py), in-process."""
import collections
import math

import mujoco
import numpy as np
import pytest

from lfd_nodes.sim import lwr_kinematics as kin
from lfd_nodes.sim import make_rig
from lfd_nodes.sim.table_assembly import TableAssemblyRig


@pytest.fixture(scope="module")
def rig():
    return TableAssemblyRig()


def _quat_xyzw(axis, angle_deg):
    q = np.empty(4)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, dtype=float), math.radians(angle_deg))
    return [q[1], q[2], q[3], q[0]]


class SpringController:
    """F_d = K (x0 - x) from the joint states through the nominal kinematics,
    computed from sensor frames ``delay_ticks`` old (added command latency)."""

    def __init__(self, rig, K=1000.0, x0=None, delay_ticks=0):
        self.rig, self.K = rig, K
        self.x0 = kin.fk(rig.read_sensors().position)[0] if x0 is None else np.asarray(x0)
        self.queue = collections.deque([None] * delay_ticks)

    def tick(self):
        x = kin.fk(self.rig.read_sensors().position)[0]
        self.queue.append(np.concatenate((self.K * (self.x0 - x), np.zeros(3))))
        w = self.queue.popleft()
        if w is not None:
            self.rig.apply_wrench_command(w, "ft_sensor_base_aligned")


def test_kinematics_match_the_model(rig):
    rng = np.random.default_rng(0)
    m = rig.model
    d = mujoco.MjData(m)
    sites = {"ft_sensor": "ft_sensor", "flange": "flange", "table": "table_frame"}
    for _ in range(5):
        q = rng.uniform(kin.JOINT_LIMITS[:, 0], kin.JOINT_LIMITS[:, 1]) * 0.8
        d.qpos[:7] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        for frame, site in sites.items():
            sid = m.site(site).id
            p, R, J = kin.fk_jacobian(q, frame)
            assert np.allclose(p, d.site_xpos[sid], atol=1e-9)
            assert np.allclose(R, d.site_xmat[sid].reshape(3, 3), atol=1e-9)
            jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
            mujoco.mj_jacSite(m, d, jp, jr, sid)
            assert np.allclose(J, np.vstack((jp, jr))[:, :7], atol=1e-9)
    p, R = kin.fk(kin.HOME_Q, "table")
    assert np.allclose(p, [0.50, 0.0, 0.45], atol=1e-5) and np.allclose(R, np.eye(3), atol=1e-5)
    q = kin.ik([0.55, 0.05, 0.50], np.eye(3), frame="table")
    assert np.allclose(kin.fk(q, "table")[0], [0.55, 0.05, 0.50], atol=1e-5)
    with pytest.raises(ValueError, match="7 joint angles"):
        kin.fk(np.zeros(6))
    with pytest.raises(ValueError, match="frame"):
        kin.fk(kin.HOME_Q, "elbow")


def test_gravity_compensation_holds_the_arm_still(rig):
    """No command (F_d = 0): the arm's gravity exact, the table's from its
    nominal load; the unit's table differs by ≤ 2 % in mass, so the arm
    drifts slowly. Stated drift: < 5 mm in 2 s (bench_sim_table_assembly.py
    measured 0.65 mm in 10 s)."""
    rig.reset(None, seed=3)
    assert rig.mode == "gravity_compensation"
    p0 = rig.table_pose7()[:3].copy()
    for _ in range(2000):
        rig.step()
    drift = np.linalg.norm(rig.table_pose7()[:3] - p0)
    assert drift < 0.005, drift
    # the sensor carries the table's (true) weight: Fz ≈ +m g with the tool axis down
    mass = rig.rigid_payload(rig.true_payload())[0]
    assert rig.true_wrench()[2] == pytest.approx(mass * 9.81, rel=0.01)
    assert rig.read_sensors().wrench[2] == pytest.approx(mass * 9.81, abs=3.0)


def test_constant_force_moves_the_table_with_the_impedance_damping(rig):
    """A constant F_d against the inner damping D(K) = 2ζ√(K m_eff): the table
    settles to the velocity F/D (no translational stiffness in the law)."""
    rig.reset(None, seed=0)
    F = 10.0
    x0 = rig.table_pose7()[:3].copy()
    rig.apply_wrench_command([0.0, F, 0.0, 0, 0, 0])
    assert rig.mode == "impedance"
    for _ in range(600):
        rig.step()
    x1 = rig.table_pose7()[:3].copy()
    for _ in range(100):
        rig.step()
    v = (rig.table_pose7()[:3] - x1) / 0.1
    D = 2 * 0.7 * math.sqrt(1000.0 * 8.0)
    assert v[1] == pytest.approx(F / D, rel=0.2), v
    assert abs(v[0]) < 0.2 * v[1] and abs(v[2]) < 0.2 * v[1], v
    assert x1[1] - x0[1] > 0.02
    # None: back to gravity compensation (F_d = 0), low damping
    rig.apply_wrench_command(None)
    assert rig.mode == "gravity_compensation"


@pytest.mark.parametrize("delay_ticks", [0, 10])
def test_spring_controller_with_added_latency_is_stable(rig, delay_ticks):
    """A stiff virtual spring (K = 1000 N/m, the damping's design stiffness)
    pulled 5 cm off its rest point, computed from joint states 10 ms old:
    converges without growing oscillations."""
    rig.reset(None, seed=1)
    x_home = kin.fk(rig.read_sensors().position)[0]
    ctrl = SpringController(rig, K=1000.0, x0=x_home + [0.05, 0.0, 0.0], delay_ticks=delay_ticks)
    errs = []
    for k in range(2000):
        ctrl.tick()
        rig.step()
        errs.append(np.linalg.norm(kin.fk(rig.read_sensors().position)[0] - ctrl.x0))
    errs = np.array(errs)
    assert np.all(np.isfinite(errs))
    assert errs[-500:].max() < 0.005, errs[-500:].max()          # converged (bias: load error)
    assert errs[1000:].max() < 0.01, errs[1000:].max()           # no late oscillation
    assert errs[-500:].max() <= errs[1000:1500].max() + 1e-4      # not growing
    assert errs.max() < 0.08, errs.max()                          # overshoot bounded


def _leg_at_thread(rig, j, dx=0.0, tilt_deg=0.0, height=0.001):
    """Initial condition: leg 0 standing over thread j (tip ``height`` above the face)."""
    rig.reset(None, seed=0)  # the table at home
    th = rig.thread_position(j)
    return {"leg": 0, "leg_pose": [th[0] + dx, th[1], th[2] + height,
                                   *_quat_xyzw([1.0, 0.0, 0.0], tilt_deg)]}


def _resting_tilted(rig, j, tilt_deg, dx=0.0):
    """Leg 0 tilted ``tilt_deg`` over thread j, resting on the rim of its end (its centre
    r·sin(tilt) above the face, 1 mm clear)."""
    rim = rig._leg_radius * math.sin(math.radians(tilt_deg))
    return _leg_at_thread(rig, j, dx=dx, tilt_deg=tilt_deg, height=0.001 + rim)


def _run(rig, ticks, partner=None, hold=None):
    events = []
    for _ in range(ticks):
        if hold is not None:
            hold.tick()
        if partner is not None:
            rig.apply_partner_wrench(partner, "leg")
        rig.step()
        events += rig.pop_events()
    return events


def test_straight_leg_within_tolerance_is_captured(rig):
    rig.reset(_leg_at_thread(rig, 2, dx=0.003), seed=0)
    events = _run(rig, 50, partner=[0, 0, -5.0, 0, 0, 0], hold=SpringController(rig, K=2000.0))
    assert {"event": "captured", "leg": 0, "thread": 2} in events, events
    assert rig.ground_truth()["assembly"][:2].tolist() == [0.0, 2.0]


@pytest.mark.parametrize("case", ["tilted", "off_position"])
def test_tilted_or_misplaced_leg_is_not_captured(rig, case):
    # tilted: resting on its rim (with the centre 1 mm up the rim started 2 mm inside the
    # board and the contact stood the leg up about its seated tip)
    ic = _resting_tilted(rig, 1, 8.0) if case == "tilted" else _leg_at_thread(rig, 1, dx=0.012)
    rig.reset(ic, seed=0)
    hold = SpringController(rig, K=2000.0)
    events = _run(rig, 200, partner=[0, 0, -5.0, 0, 0, 0], hold=hold)
    assert not any(e["event"] == "captured" for e in events), events
    assert rig.ground_truth()["assembly"][1] == -1.0
    if case == "tilted":
        refused = [e for e in events if e["event"] == "capture_refused"]
        assert refused and refused[0]["thread"] == 1 and refused[0]["tilt_deg"] > 4.0, events
        # held in the insert's mouth: pushed and tipping over, its tip does not leave the thread
        assert {"event": "seated", "leg": 0, "thread": 1} in events, events
        tip = rig.ground_truth()["leg"][:3]
        assert np.hypot(*(tip - rig.thread_position(1))[:2]) < 0.005, tip


def test_a_seated_leg_straightened_is_let_go_and_captured(rig):
    # tilted 8 deg in the insert's mouth, 3 mm off the axis; a moment about -x stands it up
    rig.reset(_resting_tilted(rig, 1, 8.0, dx=0.003), seed=0)
    hold = SpringController(rig, K=2000.0)
    events = _run(rig, 100, partner=[0, 0, -5.0, 0, 0, 0], hold=hold)
    assert [e["event"] for e in events][:1] == ["seated"], events
    events += _run(rig, 1500, partner=[0, 0, -3.0, -0.4, 0, 0], hold=hold)
    names = [e["event"] for e in events]
    assert "unseated" in names and "captured" in names, names
    assert names.index("unseated") < names.index("captured"), names
    assert rig.ground_truth()["assembly"][:2].tolist() == [0.0, 1.0]


def test_turning_sinks_by_the_pitch_and_pushing_alone_does_not(rig):
    rig.reset(_leg_at_thread(rig, 0), seed=0)
    hold = SpringController(rig, K=2000.0)
    events = _run(rig, 20, partner=[0, 0, -5.0, 0, 0, 0], hold=hold)
    assert any(e["event"] == "captured" for e in events)
    # pushing down 20 N without turning: no sinking (the thread does not back-drive)
    _run(rig, 500, partner=[0, 0, -20.0, 0, 0, 0], hold=hold)
    s = rig.thread_state(0)
    assert abs(s["turns"]) < 0.01 and s["sink"] < 3e-4, s
    # turning clockwise seen from above (moment about -z) screws it in
    events = _run(rig, 1500, partner=[0, 0, -10.0, 0, 0, -2.0], hold=hold)
    s = rig.thread_state(0)
    assert 0.2 < s["turns"] < 3.0, s
    assert s["sink"] == pytest.approx(0.004 * s["turns"], abs=2e-4), s
    assert rig.ground_truth()["assembly"][2] == pytest.approx(s["turns"])
    for _ in range(8):   # a firmer twist (5 N·m: ≈ 1.3 rev/s) until home
        events += _run(rig, 500, partner=[0, 0, -10.0, 0, 0, -5.0], hold=hold)
        if any(e["event"] == "screwed_home" for e in events):
            break
    home = [e for e in events if e["event"] == "screwed_home"]
    assert home and home[0]["thread"] == 0 and home[0]["turns"] == pytest.approx(3.0, abs=0.05), events
    assert rig.thread_state(0)["turns"] <= 3.0 + 0.05
    _run(rig, 1000, partner=[0, 0, 0, 0, 0, 0], hold=hold)
    assert rig.done()


def test_mocap_rate_and_latency():
    rig = TableAssemblyRig(mocap_position_sigma=0.0, mocap_rotation_sigma_deg=0.0)
    rig.reset({"leg": 3}, seed=5)
    truth, frames = [], []
    for k in range(1000):
        s = rig.read_sensors()
        truth.append(rig.leg_pose7())
        if "leg" in s.extra:
            frames.append((k, s.extra["leg"]))
        rig.apply_partner_wrench([0.0, 0.0, 4.6, 0.0, 0.0, 0.0], "leg")  # lift it: it moves
        rig.step()
    ticks = np.array([k for k, _ in frames])
    assert len(frames) in (29, 30, 31), len(frames)
    assert set(np.diff(ticks)) <= {33, 34}, np.diff(ticks)
    for k, pose in frames:
        if k >= 5:
            assert np.allclose(pose, truth[k - 5], atol=1e-12), k   # 5 ms latency
    moving = [k for k, _ in frames if k >= 5 and np.linalg.norm(truth[k][:3] - truth[k - 5][:3]) > 1e-6]
    assert moving, "the leg did not move: the latency check proved nothing"
    # with the default noise (σ 0.2 mm): the error is of that size
    noisy = TableAssemblyRig()
    noisy.reset({"leg": 3}, seed=5)
    errs = []
    for _ in range(2000):
        s = noisy.read_sensors()
        if "leg" in s.extra:
            errs.append(s.extra["leg"][:3] - noisy.leg_pose7()[:3])
        noisy.step()
    sd = np.std(np.array(errs))
    assert 0.1e-3 < sd < 0.4e-3, sd


def test_seeded_reset_is_deterministic(rig):
    def run(seed):
        rig.reset({"leg": 1}, seed=seed)
        rig.apply_wrench_command([1.0, 0, 0, 0, 0, 0])
        out = []
        for _ in range(100):
            rig.step()
            out.append(rig.read_sensors().wrench)
        return np.array(out)
    assert np.array_equal(run(4), run(4))
    assert not np.array_equal(run(4), run(5))


def test_bad_inputs_are_rejected_by_name(rig):
    rig.reset(None, seed=0)
    with pytest.raises(ValueError, match="frame_id"):
        rig.apply_wrench_command(np.zeros(6), "tool")
    with pytest.raises(ValueError, match="6 values"):
        rig.apply_partner_wrench(np.zeros(3), "leg")
    with pytest.raises(ValueError, match="finite"):
        rig.apply_teacher_wrench([np.nan, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="frame_id"):
        rig.apply_partner_wrench(np.zeros(6), "hand")
    with pytest.raises(ValueError, match="leg must be"):
        rig.reset({"leg": 4})
    with pytest.raises(ValueError, match="unknown key"):
        rig.reset({"legs": 1})
    with pytest.raises(ValueError, match="unknown rig parameter"):
        make_rig("table_assembly", stiffness=3)
    with pytest.raises(ValueError, match="capture_tilt_deg"):
        TableAssemblyRig(capture_tilt_deg=-1.0)
    # the command is clipped to the force limit
    rig.apply_wrench_command([1000.0, 0, 0, 0, 0, 0])
    assert np.linalg.norm(rig._F_cmd[:3]) == pytest.approx(150.0)


def test_assembled_legs_start_in_their_threads(rig):
    used = rig.reset({"leg": 2, "assembled": [0, 1]}, seed=0)
    assert used["assembled"] == [0, 1]
    for j in (0, 1):
        assert rig.thread_state(j)["sink"] == pytest.approx(0.012, abs=1e-6)
        tip = rig.leg_pose7(j)[:3]
        assert np.linalg.norm(tip - rig.thread_position(j)) < 1e-6
    hold = SpringController(rig, K=2000.0)
    _run(rig, 300, hold=hold)
    for j in (0, 1):   # they stay put (welded) while the arm holds the table
        assert np.linalg.norm(rig.leg_pose7(j)[:3] - rig.thread_position(j)) < 1e-3


def test_people_wrenches_act_where_they_say(rig):
    """The partner's push on the table passes through the F/T sensor; the
    teacher's guiding force on the flange does not (robot side), but moves
    the arm; xfrc_applied puts each wrench about its own point."""
    rig.reset(None, seed=0)
    hold = SpringController(rig, K=2000.0)
    _run(rig, 300, hold=hold)
    before = rig.true_wrench().copy()
    for _ in range(300):
        hold.tick()
        rig.apply_partner_wrench([0.0, 0.0, 10.0, 0, 0, 0], "table")   # lift the +x edge
        rig.step()
    after = rig.true_wrench()
    # the sensor's z points down: lifting the table by 10 N unloads it by 10 N;
    # the grasp point is 0.25 m along +x of base (= -x of the sensor) from the
    # post: the table passes the push to the sensor, F and r × F in sensor axes
    assert after[2] - before[2] == pytest.approx(-10.0, abs=1.0)
    r = np.array([0.25, 0.0, -0.111])      # grasp point - sensor origin, base axes
    dM_base = np.cross(r, [0.0, 0.0, 10.0])
    R = kin.fk(rig.read_sensors().position)[1]
    assert np.allclose(after[3:] - before[3:], R.T @ dM_base, atol=0.3), (after - before)
    # the teacher pulls the flange along +y in gravity compensation
    rig.reset(None, seed=0)
    _run(rig, 100)
    before = rig.true_wrench().copy()
    y0 = rig.table_pose7()[1]
    for _ in range(300):
        rig.apply_teacher_wrench([0.0, 5.0, 0.0, 0, 0, 0])
        rig.step()
    assert rig.table_pose7()[1] - y0 > 0.005
    assert np.abs(rig.true_wrench()[:3] - before[:3]).max() < 2.0   # inertia only, no 5 N


def test_published_geometry_matches_the_model(rig):
    from lfd_nodes.sim.table_assembly import TABLE_GRASP_IN_TABLE, THREADS_IN_TABLE
    rig.reset(None, seed=0)
    d, m = rig.data, rig.model
    sid = m.site("table_frame").id
    p, R = d.site_xpos[sid], d.site_xmat[sid].reshape(3, 3)
    for j, local in enumerate(THREADS_IN_TABLE):
        assert np.allclose(p + R @ np.array(local), rig.thread_position(j), atol=1e-9)
    grasp = d.site_xpos[m.site("table_grasp").id]
    assert np.allclose(p + R @ np.array(TABLE_GRASP_IN_TABLE), grasp, atol=1e-9)


def test_skipped_stages_change_nothing():
    """mj_step2 after the sensing pass gives bit for bit the state of a full
    mj_step, through a capture and screwing (the spring reference moves)."""
    def run(skip):
        r = TableAssemblyRig()
        r.skip_stages = skip
        ic = _leg_at_thread(r, 0)
        r.reset(ic, seed=2)
        hold = SpringController(r, K=2000.0)
        out = []
        for k in range(600):
            hold.tick()
            r.apply_partner_wrench([0, 0, -10.0, 0, 0, -4.0 if k > 50 else 0.0], "leg")
            r.step()
            out.append(np.concatenate((r.data.qpos, r.read_sensors().wrench)))
        assert r.ground_truth()["assembly"][2] > 0.05   # it turned
        return np.array(out)
    assert np.array_equal(run(True), run(False))

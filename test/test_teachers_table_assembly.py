"""The two people of the table assembly on a toy scene (no MuJoCo, no ROS): phases, stiffness, seeds."""
import math

import numpy as np
import pytest

from lfd_nodes.teachers.table_assembly import (PROFILES, TEACHER_STIFFNESS, ArmTeacher, PersonDraw,
                                               Scene, TablePeople, THREADS_TABLE, quat_matrix)

THREADS = np.array([[0.2, 0.15, 0.0], [-0.2, 0.15, 0.0], [-0.2, -0.15, 0.0], [0.2, -0.15, 0.0]])
DT = 0.001


class ToyRig:
    """Table rigidly on a gravity-compensated flange (point mass), a free leg; capture within 5 mm, 5 deg."""

    M, M_LEG = 6.0, 0.3

    def __init__(self, leg_index=0):
        self.p = np.array([0.5, 0.0, 0.45])
        self.v = np.zeros(3)
        self.leg = np.array([0.8, 0.3, 0.5])
        self.leg_v = np.zeros(3)
        self.axis = np.array([0.0, 0.0, 1.0])
        self.in_thread = False
        self.progress = 0.0
        self.leg_index = leg_index
        self.yaw, self.yaw_rate = 0.0, 0.0
        self.t = 0.0

    def scene(self):
        tilt = math.acos(np.clip(self.axis[2], -1, 1))
        ax = np.cross([0, 0, 1.0], self.axis)
        n = np.linalg.norm(ax)
        q = np.r_[ax / n * math.sin(tilt / 2), math.cos(tilt / 2)] if n > 1e-9 else np.r_[0, 0, 0, 1.0]
        return Scene(t=self.t, flange=self.p.copy(), flange_vel=self.v.copy(),
                     table=np.r_[self.p, 0, 0, math.sin(self.yaw / 2), math.cos(self.yaw / 2)],
                     table_vel=self.v.copy(),
                     leg=np.r_[self.leg, q], leg_vel=self.leg_v.copy(), threads=THREADS,
                     leg_index=self.leg_index, in_thread=self.in_thread, progress=self.progress,
                     leg_mass=self.M_LEG)

    def step(self, w, frame, tw):
        f_table = (w[:3] if frame == "table" else 0.0) + (0.0 if tw is None else tw[:3])
        if frame == "leg" and self.in_thread:
            f_table = f_table + w[:3] - [0, 0, self.M_LEG * 9.81]
            self.progress = min(1.0, self.progress + max(0.0, -w[5]) * DT / 4.0)   # clockwise: -z
        self.v = self.v + f_table / self.M * DT - 2.0 * self.v * DT   # joint friction
        self.p = self.p + self.v * DT
        if frame == "table":
            self.yaw_rate += (w[5] / 0.3 - 4.0 * self.yaw_rate) * DT
            self.yaw += self.yaw_rate * DT
        c, s_ = math.cos(self.yaw), math.sin(self.yaw)
        R = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1.0]])
        thread = self.p + R @ THREADS[self.leg_index]
        if self.in_thread:
            self.leg, self.leg_v = thread.copy(), self.v.copy()
        elif frame == "leg":
            self.leg_v = self.leg_v + (w[:3] / self.M_LEG - [0, 0, 9.81]) * DT
            self.leg = self.leg + self.leg_v * DT
            m_tip = w[3:] + np.cross(self.axis * 0.40, w[:3])        # the rig applies it at the top
            self.axis = self.axis + np.cross(m_tip, self.axis) * DT * 2.0
            self.axis /= np.linalg.norm(self.axis)
            if self.leg[2] < thread[2]:
                self.leg[2], self.leg_v[2] = thread[2], 0.0
            if np.linalg.norm(self.leg - thread) < 0.005 and self.axis[2] > math.cos(math.radians(5)):
                self.in_thread = True
        self.t += DT


def run(seed, scenario="assemble", leg=0, cap_s=40.0, profile="steady"):
    people = TablePeople(profile=profile)
    people.reset(seed, scenario)
    rig = ToyRig(leg)
    log = []
    while rig.t < cap_s and not people.done:
        s = rig.scene()
        w, frame, tw = people.step(s)
        log.append((rig.t, people.partner.phase, people.arm_teacher.phase, rig.in_thread, rig.progress))
        rig.step(w, frame, tw)
    return people, rig, log


def test_a_demonstration_positions_the_table_and_screws_the_leg():
    people, rig, log = run(1, leg=2)
    phases = [p for _, p, *_ in log]
    assert phases.index("position_table") < phases.index("bring_leg") < phases.index("screw")
    assert rig.in_thread and rig.progress >= 1.0 and people.done
    # the teacher holds only while the leg is in its thread, after a reaction delay
    held = [t for t, _, tp, *_ in log if tp == "hold"]
    captured = min(t for t, _, _, it, _ in log if it)
    assert held and held[0] - captured == pytest.approx(people.draw.delay_teacher, abs=0.01)
    table_moved = np.linalg.norm(rig.p - [0.5, 0.0, 0.45])
    assert table_moved > 0.005


def test_teacher_stiffness_per_phase_from_config():
    draw = PersonDraw.draw(PROFILES["steady"], np.random.default_rng(0))
    t = ArmTeacher(draw, np.random.default_rng(1))
    for phase in ("follow", "hold"):
        assert np.allclose(np.diag(t.true_stiffness[phase]),
                           np.asarray(TEACHER_STIFFNESS[phase]) * draw.stiffness_factor)
    assert TEACHER_STIFFNESS["hold"][2] / TEACHER_STIFFNESS["follow"][2] >= 3


def run_on_the_rig(seed, scenario, leg, cap_s=30.0, task_every=10):
    """The people on the real MuJoCo rig, in one process: what the partner node does per tick
    (the scene from the joint states and, every ``task_every`` ticks, task/leg and task/assembly).
    Also returns, for the person's screw phase, the tip's distance from its goal (table frame, m)
    and the leg's largest rate about its own axis (rad/s)."""
    from lfd_nodes.sim.table_assembly import TableAssemblyRig
    from lfd_nodes.teachers.table_assembly import SceneTracker

    rig = TableAssemblyRig()
    rig.reset({"leg": leg}, seed=seed)
    people = TablePeople(profile="steady")
    people.reset(seed, scenario)
    tracker = SceneTracker()
    tracker.reset(leg)
    phases, teacher_phases, captured, k = [], set(), False, 0
    leg_dof = rig._leg_dofs[leg]
    # while the person screws (or tries to): the tip's distance from where it is meant to be
    goal = np.zeros(3) if scenario == "centre" else np.asarray(THREADS_TABLE[leg])
    off_goal, max_axial = [], 0.0
    while k * rig.dt < cap_s and not people.done:
        sensed, truth = rig.read_sensors(), rig.ground_truth()
        t = (k + 1) * rig.dt
        if k % task_every == 0:
            tracker.leg_sample(t, truth["leg"])
            tracker.assembly_sample(truth["assembly"])
        w, frame, tw = people.step(tracker.scene(t, sensed.position, sensed.velocity))
        rig.apply_partner_wrench(w, frame)
        if tw is not None:
            rig.apply_teacher_wrench(tw, "flange_base_aligned")
        rig.step()
        captured |= bool(truth["assembly"][1] >= 0)
        if not phases or phases[-1] != people.partner.phase:
            phases.append(people.partner.phase)
        teacher_phases.add(people.arm_teacher.phase)
        if people.partner.phase == "screw":
            table = truth["table"]   # the tip in the table's frame: a compliant table yields to the push
            tip = quat_matrix(table[3:]).T @ (np.asarray(truth["leg"][:3]) - table[:3])
            off_goal.append(float(np.linalg.norm(tip - goal)))
            max_axial = max(max_axial, abs(float(rig.data.qvel[leg_dof + 5])))
        k += 1
    screw = {"off_goal_end_m": off_goal[-1] if off_goal else None,
             "off_goal_max_m": max(off_goal, default=None), "max_axial_rad_s": max_axial}
    return people, phases, teacher_phases, captured, screw


def test_unseen_situations_are_never_screwed_and_the_teacher_stays_compliant():
    # On the real rig, not the toy: the toy's leg (a point tip clamped at the table plane) cannot
    # be held tilted by 25 deg over a thread, so the person never got to insert it there.
    for scenario in ("centre", "tilted"):
        people, phases, teacher_phases, captured, screw = run_on_the_rig(2, scenario, leg=1)
        assert not captured, scenario
        assert people.done, (scenario, phases)                 # the person gives up
        assert "screw" in phases, (scenario, phases)
        assert teacher_phases == {"follow"}, scenario           # nothing to hold for
        # the twist on a leg no thread holds is resisted by the hand's turning drag: before it the
        # leg spun up to 6e4 rad/s and was thrown off the table (rig module notes)
        assert screw["max_axial_rad_s"] < 15.0, (scenario, screw)
        # pushed at the centre the tip ends within 3 cm of it; tilted it is held in the insert's mouth
        assert screw["off_goal_max_m"] < 0.08 and screw["off_goal_end_m"] < 0.04, (scenario, screw)


def test_seeded_and_varied():
    a = run(5, cap_s=3.0)[1].p
    b = run(5, cap_s=3.0)[1].p
    c = run(6, cap_s=3.0)[1].p
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    draws = [TablePeople(profile="steady") for _ in range(2)]
    draws[0].reset(1)
    draws[1].reset(2)
    assert draws[0].draw.push != draws[1].draw.push
    with pytest.raises(ValueError, match="profile"):
        TablePeople(profile="nobody")
    with pytest.raises(ValueError, match="scenario"):
        TablePeople().reset(0, "upside_down")

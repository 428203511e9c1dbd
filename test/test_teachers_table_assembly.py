"""The two people of the table assembly (no ROS): phases, stiffness, seeds.

Everything that is about what the people do to a scene runs them on the real MuJoCo rig, in one
process, as the partner node would (:func:`run_on_the_rig`)."""
import dataclasses
import types

import numpy as np
import pytest

from lfd_nodes.teachers.table_assembly import (PROFILES, TEACHER_STIFFNESS, ArmTeacher, PersonDraw,
                                               Scene, TablePeople, THREADS_TABLE, quat_matrix)

TASK_EVERY = 10   # ticks between task/leg and task/assembly samples, as the partner node sees them


def run_on_the_rig(seed, scenario, leg, cap_s=30.0, task_every=TASK_EVERY, people_seed=None):
    """The people on the real MuJoCo rig, in one process: what the partner node does per tick
    (the scene from the joint states and, every ``task_every`` ticks, task/leg and task/assembly).
    ``people_seed`` (default ``seed``) seeds the people apart from the rig.

    Returns a namespace: ``people``; ``phases`` (person 1's phases in order); ``teacher_phases``
    (the set); ``captured`` (the leg was in a thread at some tick); ``t_captured`` and ``t_hold``
    (s, the first tick the rig had the leg in a thread and the first tick the teacher held);
    ``events`` (the rig's); ``turns_end``; ``table_start``/``table_end`` (table positions, m);
    ``partner`` (person 1's wrench, one row a tick) and, for person 1's screw phase, ``screw``:
    the tip's distance from its goal (table frame, m) and the leg's largest rate about its own
    axis (rad/s)."""
    from lfd_nodes.sim.table_assembly import TableAssemblyRig
    from lfd_nodes.teachers.table_assembly import SceneTracker

    rig = TableAssemblyRig()
    rig.reset({"leg": leg}, seed=seed)
    people = TablePeople(profile="steady")
    people.reset(seed if people_seed is None else people_seed, scenario)
    tracker = SceneTracker()
    tracker.reset(leg)
    r = types.SimpleNamespace(people=people, phases=[], teacher_phases=set(), captured=False,
                              t_captured=None, t_hold=None, events=[], partner=[],
                              table_start=np.asarray(rig.ground_truth()["table"][:3]).copy())
    k = 0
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
        r.partner.append(w)
        rig.apply_partner_wrench(w, frame)
        if tw is not None:
            rig.apply_teacher_wrench(tw, "flange_base_aligned")
        rig.step()
        r.events += rig.pop_events()
        if truth["assembly"][1] >= 0 and not r.captured:
            r.captured, r.t_captured = True, t
        if not r.phases or r.phases[-1] != people.partner.phase:
            r.phases.append(people.partner.phase)
        r.teacher_phases.add(people.arm_teacher.phase)
        if people.arm_teacher.phase == "hold" and r.t_hold is None:
            r.t_hold = t
        if people.partner.phase == "screw":
            table = truth["table"]   # the tip in the table's frame: a compliant table yields to the push
            tip = quat_matrix(table[3:]).T @ (np.asarray(truth["leg"][:3]) - table[:3])
            off_goal.append(float(np.linalg.norm(tip - goal)))
            max_axial = max(max_axial, abs(float(rig.data.qvel[leg_dof + 5])))
        k += 1
    truth = rig.ground_truth()
    r.turns_end, r.table_end = float(truth["assembly"][2]), np.asarray(truth["table"][:3]).copy()
    r.partner = np.asarray(r.partner)
    r.screw = {"off_goal_end_m": off_goal[-1] if off_goal else None,
               "off_goal_max_m": max(off_goal, default=None), "max_axial_rad_s": max_axial}
    return r


def test_a_demonstration_positions_the_table_and_screws_the_leg():
    r = run_on_the_rig(3, "assemble", leg=0, cap_s=40.0)
    assert r.people.done, r.phases
    assert r.phases == ["position_table", "bring_leg", "insert", "screw", "release", "done"], r.phases
    assert np.linalg.norm(r.table_end - r.table_start) > 0.005     # person 1 moved the table
    # screwed home: the rig says so, for this leg in its own thread, at the rig's 3 turns
    home = [e for e in r.events if e["event"] == "screwed_home"]
    assert len(home) == 1 and home[0]["leg"] == 0 and home[0]["thread"] == 0, r.events
    assert r.turns_end == pytest.approx(3.0, abs=0.05)
    # the teacher holds only once the leg is in its thread, after their reaction delay: the
    # partner node sees task/assembly every TASK_EVERY ticks, then the teacher's delayed view
    assert r.teacher_phases == {"follow", "hold"}
    lag = r.t_hold - r.t_captured
    delay = r.people.draw.delay_teacher
    assert delay - 0.0015 <= lag <= delay + (TASK_EVERY + 1.5) * 0.001, (lag, delay)


def test_teacher_stiffness_per_phase_from_config():
    # a person whose arm is 0.8 of the nominal one, without motor noise
    draw = dataclasses.replace(PersonDraw.draw(PROFILES["steady"], np.random.default_rng(0)),
                               stiffness_factor=0.8, noise=0.0)
    t = ArmTeacher(draw, np.random.default_rng(1))
    # 0.8 x diag(150, 300, 300) relaxed and 0.8 x diag(700, 900, 1200) co-contracted (module notes)
    assert np.allclose(t.true_stiffness["follow"], np.diag([120.0, 240.0, 240.0]))
    assert np.allclose(t.true_stiffness["hold"], np.diag([560.0, 720.0, 960.0]))
    # and that is the spring the teacher's hand is: hold on a leg in its thread at x0, then
    # displace the still flange by dx; the force is -K dx
    x0, dx = np.array([0.5, 0.0, 0.45]), np.array([0.01, -0.02, 0.005])

    def scene(x):
        return Scene(t=0.0, flange=x, flange_vel=np.zeros(3), table=np.r_[x, 0, 0, 0, 1.0],
                     table_vel=np.zeros(3), leg=np.r_[x, 0, 0, 0, 1.0], leg_vel=np.zeros(3),
                     threads=THREADS_TABLE, leg_index=0, in_thread=True, progress=0.0)

    for _ in range(int(round(draw.delay_teacher / 0.001)) + 2):
        t.step(scene(x0))
    assert t.phase == "hold"
    f = t.step(scene(x0 + dx))
    assert np.allclose(f, -np.array([560.0, 720.0, 960.0]) * dx), f
    assert TEACHER_STIFFNESS["hold"][2] / TEACHER_STIFFNESS["follow"][2] >= 3


def test_unseen_situations_are_never_screwed_and_the_teacher_stays_compliant():
    for scenario in ("centre", "tilted"):
        r = run_on_the_rig(2, scenario, leg=1)
        assert not r.captured, scenario
        assert r.people.done, (scenario, r.phases)             # the person gives up
        assert "screw" in r.phases, (scenario, r.phases)
        assert r.teacher_phases == {"follow"}, scenario         # nothing to hold for
        # the twist on a leg no thread holds is resisted by the hand's turning drag: before it the
        # leg spun up to 6e4 rad/s and was thrown off the table (rig module notes)
        assert r.screw["max_axial_rad_s"] < 15.0, (scenario, r.screw)
        # pushed at the centre the tip ends within 3 cm of it; tilted it is held in the insert's mouth
        assert r.screw["off_goal_max_m"] < 0.08 and r.screw["off_goal_end_m"] < 0.04, (scenario, r.screw)


def test_seeded_and_varied():
    # the same people on the same rig do the same, tick for tick; other people (the rig's seed kept)
    # push differently
    a = run_on_the_rig(5, "assemble", leg=0, cap_s=1.0)
    b = run_on_the_rig(5, "assemble", leg=0, cap_s=1.0)
    c = run_on_the_rig(5, "assemble", leg=0, cap_s=1.0, people_seed=6)
    assert np.array_equal(a.partner, b.partner) and np.array_equal(a.table_end, b.table_end)
    assert a.partner.shape == c.partner.shape and not np.allclose(a.partner, c.partner)
    draws = [TablePeople(profile="steady") for _ in range(2)]
    draws[0].reset(1)
    draws[1].reset(2)
    assert draws[0].draw.push != draws[1].draw.push
    with pytest.raises(ValueError, match="profile"):
        TablePeople(profile="nobody")
    with pytest.raises(ValueError, match="scenario"):
        TablePeople().reset(0, "upside_down")

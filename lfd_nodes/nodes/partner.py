"""`partner` node: the people of the collaborative table assembly (thesis §1.4.3).

:class:`lfd_nodes.teachers.table_assembly.TablePeople` behind topics. Per tick
t (the sim's ``joint_states`` stamp) it answers with

- ``partner/wrench`` (WrenchStamped, frame ``table`` or ``leg``: person 1's
  hand on the table at its grasp point or on the leg at its top, base axes),
- ``teacher/wrench`` (frame ``flange_base_aligned``: the teacher's hands on
  the flange) in ``role:=demonstration`` only; in ``role:=reproduction`` the
  node has no teacher publisher at all (the controller takes that role),

both stamped t (the lockstep exact-stamp rule, DESIGN.md §3). The people
watch the scene: ``joint_states`` every tick (the arm and the table on it,
through the nominal kinematics) and, every ``task_every`` ticks,
``task/leg`` and ``task/assembly`` (the leg's pose; which thread holds it
and how far it is screwed). A tick is answered only when every input
expected at its stamp is in (:class:`ExactStampSync`).

Episode protocol: at each ``start`` notice the people are drawn again from
the notice's seed; the notice's ``extra`` may set ``scenario``
(``assemble`` | ``centre`` | ``tilted``) and ``operator_profile``; the leg
is the initial condition's ``leg``.

Parameters: ``role`` (demonstration | reproduction), ``profile``
(steady | quick | hesitant), ``scenario`` (default for notices without one),
``task_every`` (the sim's), ``thread_turns`` (the rig's, for the progress).
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PointStamped, PoseStamped, WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from lfd_nodes import topics
from lfd_nodes.nodes import qos
from lfd_nodes.nodes.runtime import (WAIT_FOR_TOPICS_HELP, ExactStampSync, NodeLoop, hold_until_matched,
                                    matched_waits, run_node, spin_reporting_stalls, stamp_to_ns)
from lfd_nodes.teachers.table_assembly import PROFILES, SCENARIOS, SceneTracker, TablePeople

ROLES = ("demonstration", "reproduction")
TASK_LEG = "task/leg"
TASK_ASSEMBLY = "task/assembly"
DT_NS = 1_000_000


class PartnerNode(Node):
    def __init__(self):
        super().__init__("partner")
        d = ParameterDescriptor
        self.declare_parameter("role", "demonstration", d(description="demonstration (both people) | reproduction (person 1 alone)"))
        self.declare_parameter("profile", "steady", d(description=f"one of {sorted(PROFILES)}; an episode notice's extra.operator_profile overrides it"))
        self.declare_parameter("scenario", "assemble", d(description=f"one of {list(SCENARIOS)}; an episode notice's extra.scenario overrides it"))
        self.declare_parameter("task_every", 10, d(description="the sim's task_every (ticks between task/... samples)"))
        self.declare_parameter("thread_turns", 3.0, d(description="the rig's thread_turns (turns to screw a leg home)"))
        self.declare_parameter("wait_for_topics", "{}", d(description=WAIT_FOR_TOPICS_HELP))
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        self.role = g("role")
        if self.role not in ROLES:
            raise ValueError(f"role must be one of {list(ROLES)}, got {self.role!r}")
        self.scenario = g("scenario")
        if self.scenario not in SCENARIOS:
            raise ValueError(f"scenario must be one of {list(SCENARIOS)}, got {self.scenario!r}")
        self.task_every = int(g("task_every"))
        if self.task_every < 1:
            raise ValueError(f"task_every must be >= 1, got {self.task_every}")
        self.people = TablePeople(profile=g("profile"), teacher=self.role == "demonstration")
        self.tracker = SceneTracker(thread_turns=float(g("thread_turns")))
        self.loop = NodeLoop(self, reads_clock=False)  # stamps from its inputs (runtime.NodeLoop)
        self.loop.follow_episodes(self.on_episode_start)
        self.sync = ExactStampSync(3, self.on_tick, required=self._required)
        self.loop.subscribe(JointState, topics.JOINT_STATES, qos.STREAM,
                            lambda m: self.sync.add(0, stamp_to_ns(m.header.stamp), m))
        self.loop.subscribe(PoseStamped, TASK_LEG, qos.STREAM,
                            lambda m: self.sync.add(1, stamp_to_ns(m.header.stamp), m))
        self.loop.subscribe(PointStamped, TASK_ASSEMBLY, qos.STREAM,
                            lambda m: self.sync.add(2, stamp_to_ns(m.header.stamp), m))
        self.pub_partner = self.create_publisher(WrenchStamped, topics.PARTNER_WRENCH, qos.STREAM)
        self._partner = WrenchStamped()
        self.pub_teacher = None
        if self.role == "demonstration":
            self.pub_teacher = self.create_publisher(WrenchStamped, topics.TEACHER_WRENCH, qos.STREAM)
            self._teacher = WrenchStamped()
            self._teacher.header.frame_id = topics.FRAME_FLANGE_BASE_ALIGNED
        self._start_ns = 0
        self._warned = set()
        outputs = {topics.PARTNER_WRENCH: self.pub_partner}
        if self.pub_teacher is not None:
            outputs[topics.TEACHER_WRENCH] = self.pub_teacher
        self._waits = matched_waits(g("wait_for_topics"), outputs)

    def _required(self, slot: int, stamp_ns: int) -> bool:
        if slot == 0:
            return True
        return ((stamp_ns - self._start_ns) // DT_NS) % self.task_every == 0

    def on_episode_start(self, notice):
        extra = notice.extra or {}
        scenario = extra.get("scenario", self.scenario)
        profile = extra.get("operator_profile")
        try:
            self.people.reset(notice.seed, scenario, profile if profile in PROFILES else None)
        except ValueError as e:
            self.get_logger().error(f"episode {notice.index}: {e}; using {self.scenario!r}")
            self.people.reset(notice.seed, self.scenario)
        ic = notice.initial_condition if isinstance(notice.initial_condition, dict) else {}
        self.tracker.reset(int(ic.get("leg", 0)))
        self._start_ns = notice.stamp_ns
        self.sync.reset(notice.stamp_ns)   # a late sample of the previous episode is dropped

    def _warn_once(self, key, text):
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text)

    def on_tick(self, stamp_ns: int, msgs):
        js, leg_msg, asm_msg = msgs
        # Episode time, from the integer stamps: the people's timers (t - since) then round
        # alike whatever the episode's place in the run (absolute sim time made an episode's
        # last bits, and so a chaotic trial's outcome, depend on the episodes before it).
        t = (stamp_ns - self._start_ns) * 1e-9
        if leg_msg is not None:
            p, o = leg_msg.pose.position, leg_msg.pose.orientation
            self.tracker.leg_sample(t, (p.x, p.y, p.z, o.x, o.y, o.z, o.w))
        if asm_msg is not None:
            self.tracker.assembly_sample((asm_msg.point.x, asm_msg.point.y, asm_msg.point.z))
        q = np.asarray(js.position, dtype=float)
        qd = np.asarray(js.velocity, dtype=float)
        scene = None
        if q.shape == (7,) and qd.shape == (7,) and np.all(np.isfinite(q)) and np.all(np.isfinite(qd)):
            scene = self.tracker.scene(t, q, qd)
        else:
            self._warn_once("joints", f"tick {stamp_ns}: joint_states without 7 finite positions and "
                                      "velocities; hands off for such ticks")
        if scene is None:
            w, frame, tw = np.zeros(6), "table", (np.zeros(6) if self.pub_teacher else None)
        else:
            w, frame, tw = self.people.step(scene)
        m = self._partner
        m.header.stamp = js.header.stamp
        m.header.frame_id = frame
        _fill(m, w)
        self.pub_partner.publish(m)
        if self.pub_teacher is not None:
            m = self._teacher
            m.header.stamp = js.header.stamp
            _fill(m, np.zeros(6) if tw is None else tw)
            self.pub_teacher.publish(m)

    def run(self):
        hold_until_matched(self._waits, self.get_logger())   # runtime.wait_for_matched_subscribers says why
        spin_reporting_stalls(self.loop, self.sync, [topics.JOINT_STATES, TASK_LEG, TASK_ASSEMBLY])
        self.loop.spin(None)


def _fill(msg, w):
    f, t = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, t.x, t.y, t.z = (float(v) for v in w)


def main(args=None):
    run_node(PartnerNode, args)


if __name__ == "__main__":
    main()

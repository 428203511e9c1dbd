"""`haptic` node: the haptic device and the (scripted) person operating it.

Modes (parameter ``mode``):

- ``joint_space``: a person moving the arm in joint space
  (:class:`lfd_nodes.teachers.joint_space.JointSpaceOperator`), so the graph
  has a closed loop before a task operator exists. It answers every
  ``joint_states`` tick with a ``robot/joint_command`` carrying the same
  stamp (lockstep exact-stamp rule, DESIGN.md §3).
- ``ball_in_box``: the person teleoperating the ball-in-box rig
  (:class:`lfd_nodes.teachers.ball_in_box.BallInBoxOperator`). Per tick t it
  takes ``ft_sensor/compensated`` (rendered on the handle and published as
  ``haptic/feedback``), ``joint_states`` (the person sees the arm) and, on
  the ticks the sim publishes it (every ``task_every``), ``task/ball`` (the
  person watches the scene; the operator adds the eye's delay and error),
  and answers with ``robot/joint_command`` stamped t.
- ``pouring``: the person pouring drinks
  (:class:`lfd_nodes.teachers.pouring.PouringOperator`): the same loop as
  ``ball_in_box`` with ``task/volumes`` (ml in the bottle, the glass, in
  flight; the person looks at the glass) in place of ``task/ball``;
  parameter ``drinks`` (default 4, a complete execution) per episode.

In every mode the node publishes ``haptic/device_pose`` (the device handle's
pose, PoseStamped in the ``haptic_base`` frame), so a real device driver can
later stand in for the scripted person without changing the graph.

The person's random stream is reseeded from the episode notice, so a seeded
episode is repeatable.
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PointStamped, PoseStamped, WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from lfd_nodes import topics
from lfd_nodes.bag.cdr_fast import JointStateView, joint_state_template, wrench_template, wrench_view
from lfd_nodes.bag.errors import CdrDecodeError
from lfd_nodes.nodes import qos
from lfd_nodes.nodes.runtime import (WAIT_FOR_TOPICS_HELP, ExactStampSync, NodeLoop, hold_until_matched,
                                    matched_waits, ns_to_stamp, run_node, spin_reporting_stalls, stamp_to_ns)
from lfd_nodes.sim.description import rig_description
from lfd_nodes.teachers.joint_space import PROFILES, JointSpaceOperator

DEVICE_FRAME = "haptic_base"
DEFAULT_PROFILE = {"joint_space": "steady", "ball_in_box": "careful"}
# The ground truth each task operator watches (slot 2 of the tick sync).
TASK_TOPIC = {"ball_in_box": "task/ball", "pouring": "task/volumes"}
NAN = float("nan")


class HapticNode(Node):
    def __init__(self):
        super().__init__("haptic")
        d = ParameterDescriptor
        self.declare_parameter("mode", "joint_space", d(description="joint_space | ball_in_box | pouring"))
        self.declare_parameter("task_every", 10, d(description="the sim's task_every (ticks between task/ball samples)"))
        self.declare_parameter("rig", "arm", d(description="rig whose arm is operated"))
        self.declare_parameter("profile", "", d(description="operator profile (joint_space: steady|quick|hesitant; ball_in_box: see teachers/ball_in_box.py); an episode notice's extra.operator_profile overrides it"))
        self.declare_parameter("drinks", 4, d(description="pouring: drinks per episode (a complete execution: 4)"))
        self.declare_parameter("pose_every", 10, d(description="publish haptic/device_pose every N ticks"))
        self.declare_parameter("wait_for_topics", "{}", d(description=WAIT_FOR_TOPICS_HELP))
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        self.mode = g("mode")
        if self.mode not in ("joint_space", *TASK_TOPIC):
            raise ValueError(f"mode must be one of {['joint_space', *TASK_TOPIC]}, got {self.mode!r}")
        self.drinks = int(g("drinks"))
        if self.drinks < 1:
            raise ValueError(f"drinks must be >= 1, got {self.drinks}")
        profile = g("profile") or DEFAULT_PROFILE[self.mode]
        self.pose_every = int(g("pose_every"))
        self.task_every = int(g("task_every"))
        if self.pose_every < 1 or self.task_every < 1:
            raise ValueError("pose_every and task_every must be >= 1")
        desc = rig_description(g("rig"))
        self.dt_ns = int(round(desc.dt * 1e9))
        self.joint_names = list(desc.joint_names)
        self.loop = NodeLoop(self, reads_clock=False)  # stamps from its inputs (runtime.NodeLoop)
        self.pub_cmd = self.create_publisher(JointState, topics.JOINT_COMMAND, qos.STREAM)
        self.pub_pose = self.create_publisher(PoseStamped, topics.HAPTIC_POSE, qos.STREAM)
        self.loop.follow_episodes(self.on_episode_start)
        self._episode_start_ns = 0
        self.desc = desc
        self._kinematics = None
        self._make_operator(profile)
        # Per-tick messages go raw (CDR bytes, lfd_nodes.bag.cdr_fast): rclpy's
        # conversion to and from message objects was most of this node's work.
        self._js_view = JointStateView()
        if self.mode == "joint_space":
            self.loop.subscribe(JointState, topics.JOINT_STATES, qos.STREAM, self.on_joint_states,
                                raw=True)
        else:
            self.pub_feedback = self.create_publisher(WrenchStamped, topics.HAPTIC_FEEDBACK, qos.STREAM)
            feedback = WrenchStamped()
            feedback.header.frame_id = DEVICE_FRAME
            proto = serialize_message(feedback)
            self._feedback = wrench_template(proto)
            self.task_topic = TASK_TOPIC[self.mode]
            self.sync = ExactStampSync(3, self.on_task_tick, required=self._task_required,
                                       optional={2})
            self.loop.subscribe(WrenchStamped, topics.FT_COMPENSATED, qos.STREAM,
                                self.sync.raw_input(0, wrench_view, self._undecodable("ft_sensor/compensated")),
                                raw=True)
            self.loop.subscribe(JointState, topics.JOINT_STATES, qos.STREAM,
                                self.sync.raw_input(1, self._js_view.read, self._undecodable("joint_states")),
                                raw=True)
            self.loop.subscribe(PointStamped, self.task_topic, qos.STREAM,
                                lambda m: self.sync.add(2, stamp_to_ns(m.header.stamp), m))
        cmd = JointState()
        cmd.name = self.joint_names
        cmd.position = [NAN] * len(self.joint_names)
        cmd.velocity = [0.0] * len(self.joint_names)
        cmd.effort = [NAN] * len(self.joint_names)
        proto = serialize_message(cmd)
        self._cmd = joint_state_template(proto)
        self._bad_input = 0
        self._pose = PoseStamped()
        self._pose.header.frame_id = DEVICE_FRAME
        self._ticks = 0
        self._index = {n: i for i, n in enumerate(self.joint_names)}
        outputs = {topics.JOINT_COMMAND: self.pub_cmd, topics.HAPTIC_POSE: self.pub_pose}
        if self.mode != "joint_space":
            outputs[topics.HAPTIC_FEEDBACK] = self.pub_feedback
        self._waits = matched_waits(g("wait_for_topics"), outputs)
        self._names_tuple = tuple(self.joint_names)

    def _make_operator(self, profile: str):
        """The scripted person for this mode and profile (a ValueError names a bad profile)."""
        desc = self.desc
        if self.mode == "joint_space":
            if profile not in PROFILES:
                raise ValueError(f"profile must be one of {sorted(PROFILES)}, got {profile!r}")
            self.operator = JointSpaceOperator(desc.home, desc.lower, desc.upper,
                                               profile=PROFILES[profile], dt=desc.dt)
        else:
            from lfd_nodes.sim.kinematics import ArmKinematics

            if self._kinematics is None:
                self._kinematics = ArmKinematics()
            if self.mode == "pouring":
                from lfd_nodes.teachers.pouring import PouringOperator

                self.operator = PouringOperator(self._kinematics, profile=profile, dt=desc.dt,
                                                n_drinks=self.drinks)
            else:
                from lfd_nodes.teachers.ball_in_box import BallInBoxOperator

                self.operator = BallInBoxOperator(self._kinematics, profile=profile, dt=desc.dt)
        self.profile = profile

    def on_episode_start(self, notice):
        profile = (notice.extra or {}).get("operator_profile")
        if profile and profile != self.profile:
            try:
                self._make_operator(profile)
            except ValueError as e:
                self.get_logger().error(f"episode {notice.index}: {e}; keeping {self.profile!r}")
        self.operator.reset(seed=notice.seed)
        self._ticks = 0
        self._episode_start_ns = notice.stamp_ns
        if self.mode in TASK_TOPIC:
            self.sync.reset(notice.stamp_ns)   # a late sample of the previous episode is dropped

    def _undecodable(self, topic: str):
        return lambda e: self._reject(f"{topic}: {e}")

    def _reject(self, why: str):
        self._bad_input += 1
        if self._bad_input == 1 or self._bad_input % 1000 == 0:
            self.get_logger().warning(f"ignoring an undecodable message ({self._bad_input} so far): {why}")

    def on_joint_states(self, cdr: bytes):
        try:
            js = self._js_view.read(cdr)
        except CdrDecodeError as e:
            self._reject(f"joint_states: {e}")
            return
        stamp_ns = js[0]
        if stamp_ns < self._episode_start_ns:
            return   # a late sample of the previous episode: the new operator must not step on it
        q = self._joint_positions(js)
        if q is None:
            self.get_logger().warning("joint_states without finite positions for every joint; "
                                      "not answering this tick")
            return
        v = self.operator.step(q)
        self.pub_cmd.publish(self._cmd.fill(stamp_ns, velocity=v.tolist()))
        if self._ticks % self.pose_every == 0:
            self._publish_device_pose(stamp_ns)
        self._ticks += 1

    def _task_required(self, slot: int, stamp_ns: int) -> bool:
        """task/<x> comes every task_every ticks from the episode start (sim.py)."""
        if slot != 2:
            return True
        return ((stamp_ns - self._episode_start_ns) // self.dt_ns) % self.task_every == 0

    def _joint_positions(self, js) -> np.ndarray | None:
        """Positions in our joint order from a decoded joint state
        ``(stamp, frame, names, position, velocity, effort)``, or None."""
        names, position = js[2], js[3]
        if len(position) != len(names):
            return None
        if names == self._names_tuple:
            q = position
        else:
            q = np.full(len(self.joint_names), np.nan)
            for n, v in zip(names, position):
                if n in self._index:
                    q[self._index[n]] = v
        return q if np.all(np.isfinite(q)) else None

    def on_task_tick(self, stamp_ns: int, msgs):
        wrench_in, js, task_msg = msgs
        q = self._joint_positions(js)
        wrench = np.array(wrench_in[2])
        if q is None or not np.all(np.isfinite(wrench)):
            self.get_logger().warning(f"tick {stamp_ns}: non-finite joint state or wrench; "
                                      "commanding zero velocity")
            v = np.zeros(len(self.joint_names))
            felt = np.zeros(6)
        else:
            felt = self.operator.device.render(wrench)
            seen = None
            if task_msg is not None:
                seen = np.array([task_msg.point.x, task_msg.point.y, task_msg.point.z])
            # Episode time from the integer stamps (as the partner node): an episode's
            # rounding, so a demonstration, does not depend on its place in the run.
            v = self.operator.step((stamp_ns - self._episode_start_ns) * 1e-9, seen, felt, q)
        self.pub_cmd.publish(self._cmd.fill(stamp_ns, velocity=[float(x) for x in v]))
        self.pub_feedback.publish(self._feedback.fill(stamp_ns, wrench=[float(x) for x in felt]))
        if self._ticks % self.pose_every == 0:
            p7 = self.operator.device.pose7()
            p = self._pose
            ns_to_stamp(stamp_ns, p.header.stamp)
            p.pose.position.x, p.pose.position.y, p.pose.position.z = (float(x) for x in p7[:3])
            o = p.pose.orientation
            o.x, o.y, o.z, o.w = (float(x) for x in p7[3:])
            self.pub_pose.publish(p)
        self._ticks += 1

    def _publish_device_pose(self, stamp_ns: int):
        # In joint-space mode the handle follows the person's plan: the first
        # three planned joint offsets from home, scaled into a Delta-like
        # workspace (±0.08 m), as a stand-in device state.
        q_plan, _ = self.operator.plan(self.operator.time)
        offset = np.tanh(q_plan[:3] - self.operator.home[:3]) * 0.08
        p = self._pose
        ns_to_stamp(stamp_ns, p.header.stamp)
        p.pose.position.x, p.pose.position.y, p.pose.position.z = (float(x) for x in offset)
        p.pose.orientation.w = 1.0
        self.pub_pose.publish(p)

    def run(self):
        hold_until_matched(self._waits, self.get_logger())   # runtime.wait_for_matched_subscribers says why
        if self.mode in TASK_TOPIC:
            spin_reporting_stalls(self.loop, self.sync,
                                  [topics.FT_COMPENSATED, topics.JOINT_STATES, self.task_topic],
                                  optional={2})
        self.loop.spin(None)


def main(args=None):
    run_node(HapticNode, args)


if __name__ == "__main__":
    main()


"""`ft_filter` node: force compensation (thesis §3.1).

Subscribes ``ft_sensor/raw`` and ``joint_states``; for every stamp present on
both (exact-stamp matching, DESIGN.md §3) publishes ``ft_sensor/compensated``
with the same stamp, in base-aligned axes with moments about the sensor
origin (frame ``ft_sensor_base_aligned``, DESIGN.md §2). The work is
:class:`lfd_nodes.signal.ft_filter_core.FTFilterCore`; this node converts
messages and follows the episode protocol (reset at each ``start``, from its first
tick: the previous episode's late ticks are finished first).

Bad input (non-finite values, a wrench not in ``ft_sensor``, missing joints)
is rejected with a logged reason and never reaches the filter's state; the
tick is answered with the last good output so a lockstep graph keeps its
pace, and the count of rejected samples is logged.
"""
from __future__ import annotations

import time

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from lfd_nodes import topics
from lfd_nodes.bag.cdr_fast import JointStateView, wrench_template, wrench_view
from lfd_nodes.nodes import qos
from lfd_nodes.nodes.runtime import (ExactStampSync, NodeLoop, run_node, spin_reporting_stalls,
                                     wait_for_matched_subscribers)
from lfd_nodes.signal.ft_filter_core import Calibration, CalibrationError, FTFilterCore, InputRejected
from lfd_nodes.sim import kinematics_for


def default_calibration_path(rig: str) -> str:
    from lfd_nodes.signal.ft_filter_core import calibration_path

    return str(calibration_path(rig))


class FTFilterNode(Node):
    def __init__(self):
        super().__init__("ft_filter")
        d = ParameterDescriptor
        self.declare_parameter("rig", "arm", d(description="rig whose tool was calibrated"))
        self.declare_parameter("calibration_file", "", d(description="tool calibration JSON; '' = data/calibration/<rig>.json"))
        self.declare_parameter("filter", "default", d(description="default | thesis | none"))
        self.declare_parameter("tare_samples", 0, d(description="samples re-taring the bias at each episode start; 0 = the calibration's bias (a tare with a load in the tool, e.g. the ball, would erase it)"))
        self.declare_parameter("wait_for_subscribers", 0, d(description="before answering any input, wait until "
                               "ft_sensor/compensated has this many matched subscribers (e.g. 2: a controller "
                               "and a recorder; lockstep trial jobs set it)"))
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        self.wait_for_subscribers = int(g("wait_for_subscribers"))
        if self.wait_for_subscribers < 0:
            raise ValueError(f"wait_for_subscribers must be >= 0, got {self.wait_for_subscribers}")
        path = g("calibration_file") or default_calibration_path(g("rig"))
        kinematics = kinematics_for(g("rig"))
        self.joint_names = tuple(kinematics.joint_names)
        try:
            calibration = Calibration.load(path, rig=g("rig"))
        except CalibrationError as e:  # missing, corrupt or another rig's: one line, as the controller's model
            self.get_logger().fatal(f"cannot start: {e}")
            raise SystemExit(1) from None
        self.core = FTFilterCore(calibration, kinematics,
                                 filter_name=g("filter"), tare_samples=int(g("tare_samples")))
        self.get_logger().info(
            f"tool from {path}: {self.core.calibration.tool.mass:.3f} kg; filter {g('filter')} "
            f"(group delay {1e3 * self.core.group_delay_s:.1f} ms)")
        self.loop = NodeLoop(self, reads_clock=False)  # stamps from its inputs (runtime.NodeLoop)
        self.pub = self.create_publisher(WrenchStamped, topics.FT_COMPENSATED, qos.STREAM)
        self.sync = ExactStampSync(2, self.on_pair)
        self.loop.follow_episodes(self.on_episode_start)
        # Raw subscriptions (made in run) and a refilled output payload (lfd_nodes.bag.cdr_fast):
        # rclpy's message conversions were the larger part of this node's work.
        self._js_view = JointStateView()
        out = WrenchStamped()
        out.header.frame_id = topics.FRAME_FT_BASE_ALIGNED
        proto = serialize_message(out)
        self._out = wrench_template(proto)
        self._last = np.zeros(6)
        self._rejected = 0
        self._last_log = 0.0

    def on_episode_start(self, notice):
        # Not sync.reset: the sim does not wait for this node's output unless someone in the
        # loop feels it, so the previous episode may still be in its queues; its ticks are
        # finished with its own filter state, and the state is reset at the new episode's
        # first tick (ExactStampSync.start_episode).
        self.sync.start_episode(notice.stamp_ns, self._reset_state)

    def _reset_state(self):
        self.core.reset()
        self._last = np.zeros(6)

    def _joint_vectors(self, js):
        """``js``: ``(stamp, frame_id, names, position, velocity, effort)``."""
        names, position, velocity = js[2], js[3], js[4]
        if names == self.joint_names and len(position) == len(velocity) == len(names):
            return position, velocity
        index = {n: i for i, n in enumerate(names)}
        missing = [n for n in self.joint_names if n not in index]
        if missing or len(velocity) != len(names) or len(position) != len(names):
            raise InputRejected(f"joint_states lacks {missing or 'velocities'}")
        return ([position[index[n]] for n in self.joint_names],
                [velocity[index[n]] for n in self.joint_names])

    def _undecodable(self, e):
        """An input payload that does not decode: rejected with a logged reason; its tick is
        then answered only if its other input is lost too (ExactStampSync.raw_input)."""
        self._log_rejection(None, InputRejected(f"undecodable input: {e}"))

    def _log_rejection(self, stamp_ns, e):
        self._rejected += 1
        now = time.monotonic()
        if now - self._last_log > 1.0:
            self._last_log = now
            self.get_logger().warning(f"rejected sample stamped {'?' if stamp_ns is None else stamp_ns} ns: {e} "
                                      f"({self._rejected} rejected so far); holding the last output")

    def on_pair(self, stamp_ns: int, msgs):
        raw_in, js = msgs
        try:
            if raw_in[1] != topics.FRAME_FT:
                raise InputRejected(f"ft_sensor/raw in frame {raw_in[1]!r}, "
                                    f"expected {topics.FRAME_FT!r}")
            q, qdot = self._joint_vectors(js)
            self._last = self.core.process(raw_in[2], q, qdot)
        except InputRejected as e:
            self._log_rejection(stamp_ns, e)
        self.pub.publish(self._out.fill(stamp_ns, wrench=[float(c) for c in self._last]))

    def run(self):
        # The inputs are subscribed once the output is matched, not before: a reader's history
        # holds qos.STREAM_DEPTH samples, and where the sim does not wait for this node (a
        # table-assembly demonstration) it ran more than that ahead while the recorder's match
        # took a second (session 19, with a filter slowed on purpose: a first demonstration
        # lacked its first 1 006 compensated samples). The jobs' sims wait for this node's
        # ft_sensor/raw subscription (wait_for_topics), so they start once it is ready.
        wait_for_matched_subscribers(self.pub, self.wait_for_subscribers, self.get_logger())
        self.loop.subscribe(WrenchStamped, topics.FT_RAW, qos.STREAM,
                            self.sync.raw_input(0, wrench_view, self._undecodable), raw=True)
        self.loop.subscribe(JointState, topics.JOINT_STATES, qos.STREAM,
                            self.sync.raw_input(1, self._js_view.read, self._undecodable), raw=True)
        spin_reporting_stalls(self.loop, self.sync, [topics.FT_RAW, topics.JOINT_STATES])


def main(args=None):
    run_node(FTFilterNode, args)


if __name__ == "__main__":
    main()

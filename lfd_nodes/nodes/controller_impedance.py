"""The `controller` node's ``impedance`` mode, its topics (the table-assembly rig, thesis §5.2).

The node (:mod:`lfd_nodes.nodes.controller`) builds the policy
(:class:`lfd_nodes.control.impedance_policy.ImpedancePolicy`) and this object
wires it:

- inputs, matched by stamp (:class:`ExactStampSync`): ``ft_sensor/compensated``
  (frame ``ft_sensor_base_aligned``) and ``joint_states`` (``lwr_joint_1..7``;
  the end-effector point ``x`` = the F/T sensor origin through the nominal
  kinematics, :func:`lfd_nodes.sim.lwr_kinematics.fk`);
- ``mocap/leg`` (PoseStamped, 30 Hz, frame ``mocap`` = ``base_link`` on this
  rig): the latest frame stamped at or before the tick is the leg frame's
  pose. It is dispatched before the data topics of the same wait, and the
  sim publishes it first in its tick, before the joint states and ahead of
  the filter's output, from a publisher made before the run (``Rig.extras``;
  until session 18 it was made at the first frame, and a run's first trial
  got that frame a few ticks late): in lockstep the frame of a tick is in
  before the tick is answered (CHOICE: the mocap ticks follow a seeded phase
  the controller cannot predict, so it is not an exact-stamp slot). KNOWN
  LIMIT: DDS does not promise an order across writers; under heavy load a
  frame may still come a tick late (before session 18: 2 of 18 trials at
  load average ~12), the model steps then start a tick later and the trial
  is not exactly replayable (the evaluation reports it per trial: "replay =
  commands");
- output: ``robot/wrench_command`` (WrenchStamped, frame
  ``ft_sensor_base_aligned``, F_d of Eq. (5.4), torques zero), one per
  tick, stamped with the tick.

Every refusal (wrong frame, missing joints, non-finite values, a stale leg
pose) is answered with F_d = 0 (compliant) and logged at most once a second
per kind.

No watchdog timer here (CHOICE): this mode answers input ticks and nothing else, so when the
wrench or the joint states stop, no command is sent at all, and the sim gives
``robot/wrench_command`` its safe value, the arm compliant (``rig.hold_input``), after
``command_timeout_s`` of sim time in realtime or ``lockstep_timeout_s`` in lockstep
(``test/test_graph_sim_inputs.py``). A timer publishing F_d = 0 from here would add a second
writer of the same safe state, one that a dead controller process cannot run anyway.
"""
from __future__ import annotations

import math
import time

import numpy as np
from geometry_msgs.msg import PoseStamped, WrenchStamped
from sensor_msgs.msg import JointState

from lfd_nodes import topics
from lfd_nodes.nodes import qos
from lfd_nodes.nodes.runtime import ExactStampSync, stamp_to_ns
from lfd_nodes.sim import lwr_kinematics as kin

MOCAP_LEG = "mocap/leg"
LOG_PERIOD_S = 1.0


class ImpedanceIO:
    def __init__(self, node, policy, *, input_frame=topics.FRAME_FT_BASE_ALIGNED):
        self.node, self.policy, self.input_frame = node, policy, input_frame
        self.loop = node.loop
        self.sync = ExactStampSync(2, self.on_tick)
        self.loop.subscribe(PoseStamped, MOCAP_LEG, qos.STREAM, self.on_mocap, priority=1)
        self.loop.subscribe(WrenchStamped, topics.FT_COMPENSATED, qos.STREAM,
                            lambda m: self.sync.add(0, stamp_to_ns(m.header.stamp), m))
        self.loop.subscribe(JointState, topics.JOINT_STATES, qos.STREAM,
                            lambda m: self.sync.add(1, stamp_to_ns(m.header.stamp), m))
        self.pub = node.create_publisher(WrenchStamped, topics.WRENCH_COMMAND, qos.STREAM)
        self._cmd = WrenchStamped()
        self._cmd.header.frame_id = topics.FRAME_FT_BASE_ALIGNED
        self._index = {n: i for i, n in enumerate(kin.LWR_JOINTS)}
        self._last_log: dict[str, float] = {}
        self.answered = 0
        self.compliant_by_safety = 0
        self.reset()

    def reset(self, start_ns: int | None = None):
        """A new episode (``start_ns``: its start stamp; samples of the previous one that come
        late are dropped, the leg's pose too)."""
        self.sync.reset(start_ns)
        self.policy.reset()
        self._legs = []            # (stamp_ns, pose7), newest last, a few frames deep

    def on_mocap(self, msg: PoseStamped):
        stamp_ns = stamp_to_ns(msg.header.stamp)
        if stamp_ns < self.loop.episode_start_ns:
            return   # the previous episode's leg
        p, o = msg.pose.position, msg.pose.orientation
        self._legs.append((stamp_ns, (p.x, p.y, p.z, o.x, o.y, o.z, o.w)))
        del self._legs[:-8]

    def _leg_at(self, stamp_ns):
        for s, pose in reversed(self._legs):
            if s <= stamp_ns:
                return pose, s
        return None, None

    def _log(self, kind, text):
        now = time.monotonic()
        if now - self._last_log.get(kind, -math.inf) >= LOG_PERIOD_S:
            self._last_log[kind] = now
            self.node.get_logger().warning(text)

    def _joints(self, js):
        if len(js.position) != len(js.name):
            return None
        q = np.full(7, np.nan)
        for n, v in zip(js.name, js.position):
            i = self._index.get(n)
            if i is not None:
                q[i] = v
        return q if np.all(np.isfinite(q)) else None

    def on_tick(self, stamp_ns: int, msgs):
        wmsg, js = msgs
        f, t = wmsg.wrench.force, wmsg.wrench.torque
        wrench = (f.x, f.y, f.z, t.x, t.y, t.z)
        q = self._joints(js)
        if wmsg.header.frame_id != self.input_frame:
            command, reason = np.zeros(6), f"wrench in frame {wmsg.header.frame_id!r}, expected {self.input_frame!r}"
        elif q is None:
            command, reason = np.zeros(6), f"joint_states lacks finite positions of {list(kin.LWR_JOINTS)}"
        else:
            x = kin.fk(q, "ft_sensor")[0]
            leg, leg_stamp = self._leg_at(stamp_ns)
            command = self.policy.update(stamp_ns, wrench, x, leg, leg_stamp)
            reason = self.policy.reason if not command.any() and self.policy.reason else ""
        if reason and reason != "no model step yet":
            self.compliant_by_safety += 1
            self._log(reason.split(" ")[0], f"tick {stamp_ns}: {reason}; commanding F_d = 0 (compliant)")
        c = self._cmd
        c.header.stamp = js.header.stamp
        fo, to = c.wrench.force, c.wrench.torque
        fo.x, fo.y, fo.z, to.x, to.y, to.z = (float(v) for v in command)
        self.pub.publish(c)
        self.answered += 1

    def summary(self) -> str:
        return (f"impedance: answered {self.answered} ticks, {self.compliant_by_safety} forced compliant "
                f"by a bad or stale input, {self.policy.n_nonfinite} non-finite model outputs")

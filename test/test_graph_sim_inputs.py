"""The sim node's own defence against bad or missing commands (lfd_nodes/nodes/sim.py), through the
real process: a wrench command with a NaN or in a wrong frame is rejected and counted, and a
command that stops coming gets the rig's safe value (the impedance arm compliant), in lockstep
and in realtime. A tiny in-process controller on the table-assembly rig pushes the table along +x
and then goes silent, as a crashed controller would."""
import json
import math
import time

import numpy as np
import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from graph_util import fresh_domain_id
from lfd_nodes.launch import Graph, NodeSpec
from lfd_nodes.nodes import qos
from lfd_nodes.sim import lwr_kinematics as kin

FORCE_X = 12.0     # N along +x of base_link: the table moves, as in test_graph_table_assembly_sim
DT_NS = 1_000_000


class TinyController:
    """Answers each joint_states tick i with a wrench command stamped like it: +x for i < stop,
    a NaN at ``nan_at``, the wrong frame at ``tool_at``, nothing from ``stop`` on."""

    def __init__(self, domain_id, *, stop, nan_at=None, tool_at=None):
        self.ctx = rclpy.Context()
        rclpy.init(args=[], context=self.ctx, domain_id=domain_id)
        self.node = Node("tiny_wrench_controller", context=self.ctx)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.stop, self.nan_at, self.tool_at = stop, nan_at, tool_at
        self.start_ns = None
        self.joints, self.episode = [], []
        self.pub = self.node.create_publisher(WrenchStamped, "robot/wrench_command", qos.STREAM)
        self.node.create_subscription(JointState, "joint_states", self.on_joints, qos.STREAM)
        self.node.create_subscription(String, "episode", lambda m: self.episode.append(json.loads(m.data)),
                                      qos.EVENTS)

    def on_joints(self, msg):
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        self.start_ns = stamp if self.start_ns is None else self.start_ns
        i = (stamp - self.start_ns) // DT_NS
        self.joints.append((stamp, np.array(msg.position)))
        if i >= self.stop:
            return
        w = WrenchStamped()
        w.header.stamp = msg.header.stamp
        w.header.frame_id = "tool" if i == self.tool_at else "ft_sensor_base_aligned"
        w.wrench.force.x = math.nan if i == self.nan_at else FORCE_X
        self.pub.publish(w)

    def run_until_end(self, graph, timeout_s=50.0):
        deadline = time.monotonic() + timeout_s
        while not any(e["event"] == "end" for e in self.episode):
            assert time.monotonic() < deadline, f"no episode end within {timeout_s} s: {self.episode}"
            self.executor.spin_once(timeout_sec=0.05)
            graph.check_running()

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)

    def x_velocity(self, a, b):
        """Mean +x velocity (m/s) of the F/T sensor origin between ticks a and b (nominal kinematics)."""
        (ta, qa), (tb, qb) = self.joints[a], self.joints[b]
        return (kin.fk(qb, "ft_sensor")[0][0] - kin.fk(qa, "ft_sensor")[0][0]) / ((tb - ta) * 1e-9)


def _run(tmp_path, pacing, duration_s, **controller):
    domain = fresh_domain_id()
    io = TinyController(domain, **controller)
    params = {"pacing": pacing, "episodes": 1, "episode_duration_s": duration_s, "wait_for_subscribers": 1,
              "wait_for_episode_subscribers": 1, "start_settle_s": 0.3, "episode_gap_s": 0.0}
    if pacing == "lockstep":
        params.update(lockstep_inputs=json.dumps(["wrench_command"]), wait_for_commands=True,
                      lockstep_timeout_s=0.05)
    else:
        params.update(command_timeout_s=0.1)
    try:
        with Graph("table_assembly", domain_id=domain, log_dir=tmp_path / "logs") as g:
            g.start(NodeSpec("sim", params=params))
            io.run_until_end(g)
            end = time.monotonic() + 0.3
            while time.monotonic() < end:   # the last joint states in flight
                io.executor.spin_once(timeout_sec=0.05)
    finally:
        io.close()
    log = (tmp_path / "logs" / "sim.log").read_text(errors="replace")
    return io, [e for e in io.episode if e["event"] == "end"][0], log


def test_lockstep_rejects_bad_commands_and_a_silent_controller_leaves_the_arm_compliant(tmp_path):
    io, end, log = _run(tmp_path, "lockstep", 0.6, stop=450, nan_at=200, tool_at=201)
    assert "rejected robot/wrench_command" in log and "wrench_command contains a non-finite value" in log, log
    assert end["extra"]["rejected_commands"] == 2, end
    assert "applying its safe value" in log and not end["deterministic"], end
    n = len(io.joints)
    assert n == 600, n
    # pushed, the table moves along +x near the speed the arm's damping allows (0.08 m/s measured);
    # once the controller is silent (its last command applied at tick 451) the compliant arm slows
    # down (0.066 m/s over the last 60 ticks), where holding its last +12 N kept it at 0.0825
    v_push = io.x_velocity(400, 450)
    assert v_push > 0.05, v_push
    assert io.x_velocity(n - 60, n - 1) < 0.95 * v_push, (v_push, io.x_velocity(n - 60, n - 1))


def test_realtime_replaces_a_stale_command_by_the_safe_value(tmp_path):
    io, end, log = _run(tmp_path, "realtime", 0.8, stop=300)
    assert "realtime: last robot/wrench_command is" in log and "applying its safe value" in log, log
    n = len(io.joints)
    v_push = io.x_velocity(250, 300)
    assert v_push > 0.05, v_push
    assert io.x_velocity(n - 60, n - 1) < 0.95 * v_push, (v_push, io.x_velocity(n - 60, n - 1))

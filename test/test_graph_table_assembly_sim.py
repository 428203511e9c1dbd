"""Topic-level test of the `table_assembly` rig: the real sim process in
lockstep with a tiny in-process controller that answers every tick with a
robot/wrench_command stamped like it; the commands are applied (the table
moves along the commanded force) and joint_states, ft_sensor/raw and
mocap/leg come out at their rates."""
import json
import os
import time

import numpy as np

from graph_util import fresh_domain_id
from lfd_nodes.launch import Graph, NodeSpec
from lfd_nodes.sim import lwr_kinematics as kin

DURATION_S = 1.0
FORCE_X = 12.0  # N, along +x of base_link


def test_sim_applies_wrench_commands_in_lockstep(tmp_path):
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    import rclpy
    from geometry_msgs.msg import PoseStamped, WrenchStamped
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from lfd_nodes.nodes import qos

    got = {"joints": [], "raw": 0, "mocap": [], "episode": []}
    rclpy.init()
    node = None
    try:
        node = Node("tiny_wrench_controller")
        pub = node.create_publisher(WrenchStamped, "robot/wrench_command", qos.STREAM)

        def on_joints(msg):
            got["joints"].append((msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
                                  np.array(msg.position)))
            w = WrenchStamped()
            w.header.stamp = msg.header.stamp
            w.header.frame_id = "ft_sensor_base_aligned"
            w.wrench.force.x = FORCE_X
            pub.publish(w)

        node.create_subscription(JointState, "joint_states", on_joints, qos.STREAM)
        node.create_subscription(WrenchStamped, "ft_sensor/raw",
                                 lambda m: got.__setitem__("raw", got["raw"] + 1), qos.STREAM)
        node.create_subscription(PoseStamped, "mocap/leg", lambda m: got["mocap"].append(m), qos.STREAM)
        node.create_subscription(String, "episode", lambda m: got["episode"].append(json.loads(m.data)),
                                 qos.EVENTS)
        with Graph("table_assembly", log_dir=tmp_path / "logs") as g:
            g.start(NodeSpec("sim", params={
                "pacing": "lockstep", "episodes": 1, "episode_duration_s": DURATION_S,
                "lockstep_inputs": json.dumps(["wrench_command"]), "wait_for_commands": True,
                "wait_for_subscribers": 1, "wait_for_episode_subscribers": 1,
                "start_settle_s": 0.3, "episode_gap_s": 0.0}))
            deadline = time.monotonic() + 50.0
            while time.monotonic() < deadline and not any(e["event"] == "end" for e in got["episode"]):
                rclpy.spin_once(node, timeout_sec=0.05)
                g.check_running()
            # the last messages in flight (other topics than the notice's): until every tick's
            # joint state and raw wrench and the mocap samples are in, bounded
            n = int(round(DURATION_S / 0.001))
            end = time.monotonic() + 10.0
            while time.monotonic() < end and (len(got["joints"]) < n or got["raw"] < n
                                              or len(got["mocap"]) < 30 * DURATION_S - 1):
                rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.shutdown()
    ends = [e for e in got["episode"] if e["event"] == "end"]
    assert ends, f"no episode end notice; got {got['episode']}"
    assert ends[0]["deterministic"], ends[0]
    assert len(got["joints"]) == n and got["raw"] == n, (len(got["joints"]), got["raw"])
    # 30 Hz mocap of the active leg, in the mocap frame, stamped on sim ticks
    assert abs(len(got["mocap"]) - 30 * DURATION_S) <= 1, len(got["mocap"])
    assert all(m.header.frame_id == "mocap" for m in got["mocap"])
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in got["mocap"]])
    assert np.allclose(np.diff(stamps), 1 / 30, atol=0.0011), np.diff(stamps)
    # the commanded +x force moved the table along +x (from the joint states and
    # the nominal kinematics, as a controller would see it)
    p0 = kin.fk(got["joints"][0][1])[0]
    p1 = kin.fk(got["joints"][-1][1])[0]
    assert p1[0] - p0[0] > 0.01, (p0, p1)
    assert abs(p1[1] - p0[1]) < 0.3 * (p1[0] - p0[0]), (p0, p1)

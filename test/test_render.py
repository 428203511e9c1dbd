"""scripts/render.sh's renderer (lfd_nodes.eval.render): any rig's bag, off-screen MuJoCo; clear errors."""
import json

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.serialization import serialize_message

from lfd_nodes.bag import BagWriter, qos_profile

from bag_fixtures import joint_cdr

T0 = 5_000_000_000
LWR = [f"lwr_joint_{i}" for i in range(1, 8)]
Q0 = [0.0, 0.286948, 0.0, 1.412266, 0.0, 1.442379, 0.0]


def _pose_cdr(stamp_ns, pose7):
    m = PoseStamped()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    m.header.frame_id = "mocap"
    p, o = m.pose.position, m.pose.orientation
    p.x, p.y, p.z, o.x, o.y, o.z, o.w = (float(v) for v in pose7)
    return serialize_message(m)


def _table_bag(path, *, with_leg=True, seconds=1.0):
    """A table-assembly bag: the arm turning joint 1, the leg lifted from its stand by 0.3 m."""
    n = int(seconds * 100)
    ic = {"assembled": [], "leg": 1, "leg_pose": [0.95, -0.5, -0.2, 0, 0, 0, 1.0], "q": Q0,
          "table_position": [0.5, 0.0, 0.45]}
    with BagWriter(path) as bag:
        cj = bag.add_topic("/joint_states", "sensor_msgs/msg/JointState", [qos_profile(depth=10)])
        cl = bag.add_topic("/task/leg", "geometry_msgs/msg/PoseStamped", [qos_profile(depth=10)]) if with_leg else None
        for k in range(n):
            t = T0 + k * 10_000_000
            q = list(Q0)
            q[0] = 0.3 * k / n
            bag.write(cj, t, joint_cdr(t, q, [0.0] * 7, [0.0] * 7, names=LWR))
            if cl is not None:
                bag.write(cl, t, _pose_cdr(t, [0.95, -0.5, -0.2 + 0.3 * k / n, 0, 0, 0, 1.0]))
        bag.write_metadata("lfd_demo", {"schema_version": "1", "rig": "table_assembly", "index": "0",
                                        "split": "test", "initial_condition": json.dumps(ic)})


def test_a_table_bag_renders_with_its_leg_where_it_was_recorded(tmp_path):
    from lfd_nodes.eval.render import SceneRenderer, bag_frames, render_bag

    _table_bag(tmp_path / "t.mcap")
    times, qs, objects, rig, ic = bag_frames(tmp_path / "t.mcap", fps=5)
    assert rig == "table_assembly" and ic["leg"] == 1 and len(qs) == 5
    assert objects["/task/leg"][-1][2] > objects["/task/leg"][0][2] + 0.2       # lifted
    r = SceneRenderer(160, 120, rig=rig, initial_condition=ic)
    first = r.frame(qs[0], objects={"/task/leg": objects["/task/leg"][0]})
    adr = r._objects["/task/leg"][1]
    assert r.data.qpos[adr + 2] == pytest.approx(-0.2) and r.data.qpos[adr + 3] == pytest.approx(1.0)  # w first
    last = r.frame(qs[-1], objects={"/task/leg": objects["/task/leg"][-1]})
    assert first.shape == (120, 160, 3) and np.abs(first.astype(int) - last.astype(int)).mean() > 0.5
    out, fmt = render_bag(tmp_path / "t.mcap", tmp_path / "t.mp4", fps=5, width=160, height=120)
    assert out.exists() and fmt in ("mp4", "gif", "png-frames")


def test_a_bag_missing_its_task_object_or_unknown_rig_is_refused_by_name(tmp_path, capsys):
    from lfd_nodes.eval.render import bag_frames, main

    _table_bag(tmp_path / "noleg.mcap", with_leg=False)
    with pytest.raises(ValueError, match="/task/leg"):
        bag_frames(tmp_path / "noleg.mcap")
    assert main([str(tmp_path / "noleg.mcap")]) == 1
    assert "/task/leg" in capsys.readouterr().err
    with BagWriter(tmp_path / "x.mcap") as bag:
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState", [qos_profile(depth=10)])
        bag.write_metadata("lfd_demo", {"schema_version": "1", "rig": "no_such_rig", "index": "0", "split": "test"})
    with pytest.raises(ValueError, match="no_such_rig"):
        bag_frames(tmp_path / "x.mcap")


def test_a_ball_in_box_bag_places_the_ball(tmp_path):
    from geometry_msgs.msg import PointStamped

    from lfd_nodes.eval.render import SceneRenderer, bag_frames

    with BagWriter(tmp_path / "b.mcap") as bag:
        cj = bag.add_topic("/joint_states", "sensor_msgs/msg/JointState", [qos_profile(depth=10)])
        cb = bag.add_topic("/task/ball", "geometry_msgs/msg/PointStamped", [qos_profile(depth=10)])
        for k in range(50):
            t = T0 + k * 10_000_000
            bag.write(cj, t, joint_cdr(t, [0.0] * 6, [0.0] * 6, [0.0] * 6))
            m = PointStamped()
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(t, 1_000_000_000)
            m.point.x, m.point.y, m.point.z = 0.5 + 0.001 * k, 0.0, 0.3
            bag.write(cb, t, serialize_message(m))
        bag.write_metadata("lfd_demo", {"schema_version": "1", "rig": "ball_in_box", "index": "0", "split": "test"})
    times, qs, objects, rig, ic = bag_frames(tmp_path / "b.mcap", fps=10)
    assert rig == "ball_in_box" and ic is None and objects["/task/ball"].shape == (len(qs), 3)
    r = SceneRenderer(120, 90, rig=rig, initial_condition=ic)
    r.frame(qs[-1], objects={"/task/ball": objects["/task/ball"][-1]})
    adr = r._objects["/task/ball"][1]
    assert np.allclose(r.data.qpos[adr:adr + 3], objects["/task/ball"][-1])

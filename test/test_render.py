"""scripts/render.sh's renderer (lfd_nodes.eval.render): any rig's bag, off-screen MuJoCo; clear errors.

MuJoCo fixes its GL back-end when it is imported, and other tests of this pytest process import it
for physics, so every rendering check runs in a fresh interpreter (:func:`_fresh`), as
``scripts/render.sh`` and the jobs do; the renderer refuses a process where that is too late.
"""
import json
import subprocess
import sys

import pytest
from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy.serialization import serialize_message

from lfd_nodes.bag import BagWriter, qos_profile

from bag_fixtures import joint_cdr

T0 = 5_000_000_000
LWR = [f"lwr_joint_{i}" for i in range(1, 8)]
Q0 = [0.0, 0.286948, 0.0, 1.412266, 0.0, 1.442379, 0.0]


def _fresh(code):
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


def _stamp(msg, t):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(t), 1_000_000_000)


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
                m = PoseStamped()
                _stamp(m, t)
                m.pose.position.x, m.pose.position.y, m.pose.position.z = 0.95, -0.5, -0.2 + 0.3 * k / n
                m.pose.orientation.w = 1.0
                bag.write(cl, t, serialize_message(m))
        bag.write_metadata("lfd_demo", {"schema_version": "1", "rig": "table_assembly", "index": "0",
                                        "split": "test", "initial_condition": json.dumps(ic)})


def test_a_table_bag_renders_with_its_leg_where_it_was_recorded(tmp_path):
    from lfd_nodes.eval.render import bag_frames

    _table_bag(tmp_path / "t.mcap")
    times, qs, objects, rig, ic = bag_frames(tmp_path / "t.mcap", fps=5)
    assert rig == "table_assembly" and ic["leg"] == 1 and len(qs) == 5
    assert objects["/task/leg"][-1][2] > objects["/task/leg"][0][2] + 0.2       # lifted
    _fresh(f"""
import numpy as np
from lfd_nodes.eval.render import SceneRenderer, bag_frames, render_bag
bag = {str(tmp_path / "t.mcap")!r}
times, qs, objects, rig, ic = bag_frames(bag, fps=5)
r = SceneRenderer(160, 120, rig=rig, initial_condition=ic)
first = r.frame(qs[0], objects={{"/task/leg": objects["/task/leg"][0]}})
adr = r._objects["/task/leg"][1]
assert abs(r.data.qpos[adr + 2] + 0.2) < 1e-9 and abs(r.data.qpos[adr + 3] - 1.0) < 1e-9   # w first
last = r.frame(qs[-1], objects={{"/task/leg": objects["/task/leg"][-1]}})
assert first.shape == (120, 160, 3) and np.abs(first.astype(int) - last.astype(int)).mean() > 0.5
out, fmt = render_bag(bag, {str(tmp_path / "t.mp4")!r}, fps=5, width=160, height=120)
assert out.exists() and fmt in ("mp4", "gif", "png-frames")
""")


def test_a_ball_in_box_bag_places_the_ball(tmp_path):
    from lfd_nodes.eval.render import bag_frames

    with BagWriter(tmp_path / "b.mcap") as bag:
        cj = bag.add_topic("/joint_states", "sensor_msgs/msg/JointState", [qos_profile(depth=10)])
        cb = bag.add_topic("/task/ball", "geometry_msgs/msg/PointStamped", [qos_profile(depth=10)])
        for k in range(50):
            t = T0 + k * 10_000_000
            bag.write(cj, t, joint_cdr(t, [0.0] * 6, [0.0] * 6, [0.0] * 6))
            m = PointStamped()
            _stamp(m, t)
            m.point.x, m.point.y, m.point.z = 0.5 + 0.001 * k, 0.0, 0.3
            bag.write(cb, t, serialize_message(m))
        bag.write_metadata("lfd_demo", {"schema_version": "1", "rig": "ball_in_box", "index": "0", "split": "test"})
    times, qs, objects, rig, ic = bag_frames(tmp_path / "b.mcap", fps=10)
    assert rig == "ball_in_box" and ic is None and objects["/task/ball"].shape == (len(qs), 3)
    _fresh(f"""
import numpy as np
from lfd_nodes.eval.render import SceneRenderer, bag_frames
times, qs, objects, rig, ic = bag_frames({str(tmp_path / "b.mcap")!r}, fps=10)
r = SceneRenderer(120, 90, rig=rig, initial_condition=ic)
r.frame(qs[-1], objects={{"/task/ball": objects["/task/ball"][-1]}})
adr = r._objects["/task/ball"][1]
assert np.allclose(r.data.qpos[adr:adr + 3], objects["/task/ball"][-1])
""")


def test_a_bag_missing_its_task_object_or_unknown_rig_is_refused_by_name(tmp_path, capsys, monkeypatch):
    from lfd_nodes.eval.render import bag_frames, main

    monkeypatch.setenv("MUJOCO_GL", "egl")       # main() would otherwise probe and set it for this process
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
    for fps in ("0", "-5", "nan"):                 # a frame rate that is not one: named, before any work
        assert main([str(tmp_path / "noleg.mcap"), "--fps", fps]) == 2
        assert "--fps must be a number of frames per second" in capsys.readouterr().err


def test_the_renderer_refuses_a_process_that_imported_mujoco_without_a_gl_back_end():
    code = ("import os\nos.environ.pop('MUJOCO_GL', None)\nimport mujoco\n"
            "from lfd_nodes.eval.render import SceneRenderer\n"
            "try:\n    SceneRenderer(rig='pouring')\nexcept RuntimeError as e:\n    print('refused:', e)\n")
    assert "refused: MuJoCo was imported before" in _fresh(code)

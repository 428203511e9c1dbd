"""Topic-level tests of the `replay` node: real processes over Fast DDS."""
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from graph_util import fresh_domain_id
from lfd_nodes.bag.reader import open_bag
from lfd_nodes.launch import ROOT, Graph, NodeSpec
from test_replay_util import RawListener

STREAMS = {"/episode": "std_msgs/msg/String", "/joint_states": "sensor_msgs/msg/JointState", "/ft_sensor/raw": "geometry_msgs/msg/WrenchStamped",
           "/robot/joint_command": "sensor_msgs/msg/JointState", "/haptic/device_pose": "geometry_msgs/msg/PoseStamped"}


@pytest.fixture(scope="module")
def arm_bag(tmp_path_factory):
    from lfd_nodes.jobs.record import record

    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    out = tmp_path_factory.mktemp("arm")
    s = record("arm", out / "ds", episodes=1, seed=11, pacing="lockstep", duration_s=1.0)
    assert s["losses"] == 0 and not s["problems"], s
    return out / "ds" / "demo_000.mcap"


def _recorded(path, topics):
    bag = open_bag(path)
    out = {t: [] for t in topics}
    for topic, _type, _t, cdr in bag.messages(list(topics)):
        out[topic].append(bytes(cdr))
    return out


def _replay(graph, bag, **params):
    return graph.start(NodeSpec("replay", params={"bag": str(bag), **params}))


def test_replay_reproduces_every_payload_in_order(arm_bag, tmp_path):
    """(a) every recorded message comes out of replay byte for byte, per topic in order, with /clock."""
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    want = _recorded(arm_bag, STREAMS)
    listener = RawListener({**STREAMS, "/clock": "rosgraph_msgs/msg/Clock"})
    try:
        with Graph(log_dir=tmp_path / "logs") as g:
            _replay(g, arm_bag, wait_for_subscribers=1)
            done = listener.spin_until(lambda: all(len(listener.got[t]) >= len(want[t]) for t in STREAMS), 30,
                                       alive=lambda: g.alive("replay"))
            rc = g.wait("replay", timeout=15)
        log = (tmp_path / "logs" / "replay.log").read_text()
    finally:
        listener.close()
    assert rc == 0, log
    assert done, {t: (len(listener.got[t]), len(want[t])) for t in STREAMS}
    for topic in STREAMS:
        assert listener.got[topic] == want[topic], f"{topic}: payloads or order differ after replay"
    # /clock: one tick per distinct log time (1 kHz in a 1 s demonstration), strictly increasing.
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    clocks = [deserialize_message(c, Clock).clock for c in listener.got["/clock"]]
    ns = np.array([c.sec * 10**9 + c.nanosec for c in clocks])
    bag = open_bag(arm_bag)
    assert len(ns) >= 1000 and np.all(np.diff(ns) > 0)
    assert ns[0] == bag.start_ns and ns[-1] <= bag.end_ns


def test_replay_selection_remap_start_and_rate(arm_bag, tmp_path):
    """--topics/--remap/--start through the command line wrapper; skipped messages stay unpublished."""
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    want = _recorded(arm_bag, ["/ft_sensor/raw"])["/ft_sensor/raw"]
    listener = RawListener({"/replayed/raw": "geometry_msgs/msg/WrenchStamped",
                            "/joint_states": "sensor_msgs/msg/JointState"})
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "lfd_nodes.nodes.replay", str(arm_bag), "--topics", "ft_sensor/raw",
           "--remap", "/ft_sensor/raw:=/replayed/raw", "--start", "0.5", "--rate", "2", "--no-clock",
           "--wait-for-subscribers", "1"]
    proc = subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True)
    try:
        listener.spin_until(lambda: len(listener.got["/replayed/raw"]) >= 500, 30,
                            alive=lambda: proc.poll() is None)
        out, _ = proc.communicate(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        listener.close()
    assert proc.returncode == 0, out.decode()
    # 0.5 s skipped of 1 kHz: the second half, exactly.
    assert listener.got["/replayed/raw"] == want[500:]
    assert listener.got["/joint_states"] == []


def test_replay_plays_a_bag_written_by_rosbags(tmp_path):
    """(c) a bag from another writer (rosbags' rosbag2 Writer, MCAP storage) replays through our node."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    Wrench = ts.types["geometry_msgs/msg/WrenchStamped"]
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    V3, W = ts.types["geometry_msgs/msg/Vector3"], ts.types["geometry_msgs/msg/Wrench"]
    rng = np.random.default_rng(5)
    values = rng.normal(size=(200, 6))
    payloads = []
    folder = tmp_path / "foreign"
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/ft_sensor/raw", Wrench.__msgtype__, typestore=ts)
        for k, v in enumerate(values):
            t = 2_000_000_000 + k * 1_000_000
            msg = Wrench(Header(Time(t // 10**9, t % 10**9), "ft_sensor"), W(V3(*v[:3]), V3(*v[3:])))
            raw = bytes(ts.serialize_cdr(msg, Wrench.__msgtype__))
            payloads.append(raw)
            w.write(conn, t, raw)
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    listener = RawListener({"/ft_sensor/raw": "geometry_msgs/msg/WrenchStamped"})
    try:
        with Graph(log_dir=tmp_path / "logs") as g:
            _replay(g, folder, wait_for_subscribers=1)
            listener.spin_until(lambda: len(listener.got["/ft_sensor/raw"]) >= 200, 20,
                                alive=lambda: g.alive("replay"))
            rc = g.wait("replay", timeout=15)
    finally:
        listener.close()
    assert rc == 0
    got = listener.got["/ft_sensor/raw"]
    assert got == payloads
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import deserialize_message
    m = deserialize_message(got[-1], WrenchStamped)
    assert m.wrench.torque.z == pytest.approx(values[-1, 5]) and m.header.frame_id == "ft_sensor"


def test_replay_refuses_clock_beside_another_clock(arm_bag, tmp_path):
    """Beside a sim (another /clock publisher) the replay says so and publishes no /clock."""
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    listener = RawListener({"/clock": "rosgraph_msgs/msg/Clock", "/haptic/device_pose": "geometry_msgs/msg/PoseStamped"})
    try:
        with Graph("arm", log_dir=tmp_path / "logs") as g:
            g.start(NodeSpec("sim", params={"pacing": "realtime", "episodes": 0}))
            assert listener.spin_until(lambda: len(listener.got["/clock"]) > 0, 20)
            _replay(g, arm_bag, topics="haptic/device_pose", wait_for_subscribers=1, rate=0.25)
            listener.spin_until(lambda: len(listener.got["/haptic/device_pose"]) >= 100, 20,
                                alive=lambda: g.alive("replay"))
            rc = g.wait("replay", timeout=15)
            n_pubs = listener.publishers("/clock")
        log = (tmp_path / "logs" / "replay.log").read_text()
    finally:
        listener.close()
    assert rc == 0, log
    assert "refusing to publish the bag's clock" in log and "/sim" in log, log
    assert len(listener.got["/haptic/device_pose"]) == 100
    assert n_pubs == 1  # only the sim's


def test_replay_reports_a_missing_bag(tmp_path):
    r = subprocess.run([sys.executable, "-m", "lfd_nodes.nodes.replay", str(tmp_path / "nope.mcap")],
                       capture_output=True, text=True, timeout=30, cwd=ROOT)
    assert r.returncode == 1 and "nope.mcap does not exist" in r.stderr, r.stderr


def write_calibration(path):
    """A calibration file for ft_filter from the nominal tool (the replay test needs a
    filter, not a good calibration; the calibration job is another issue's)."""
    from lfd_nodes.signal.compensation import ToolParameters
    from lfd_nodes.signal.ft_filter_core import Calibration
    from lfd_nodes.sim.arm import NOMINAL_TOOL

    tool = ToolParameters(NOMINAL_TOOL.mass, np.array(NOMINAL_TOOL.com), np.diag(NOMINAL_TOOL.inertia))
    Path(path).write_text(Calibration(tool=tool, bias=np.zeros(6), rig="arm").to_json())
    return str(path)


def _wrenches(payloads):
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import deserialize_message

    out = []
    for p in payloads:
        m = deserialize_message(p, WrenchStamped)
        f, t = m.wrench.force, m.wrench.torque
        out.append((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, f.x, f.y, f.z, t.x, t.y, t.z))
    return np.array(out)


def test_replayed_raw_wrench_reproduces_the_compensated_wrench(tmp_path):
    """(b) raw wrench + joint states (+ the episode notice) replayed into a fresh ft_filter give
    the compensated wrench that was recorded live, once the filter's history has filled."""
    cal = write_calibration(tmp_path / "arm.json")
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    rec = tmp_path / "rec"
    with Graph("arm", log_dir=tmp_path / "logs") as g:
        g.start(NodeSpec("recorder", params={"output_dir": str(rec), "topics": [
            "joint_states", "ft_sensor/raw", "ft_sensor/compensated", "robot/joint_command", "episode"]}))
        # the filter answers once the recorder has matched it (runtime.wait_for_matched_subscribers):
        # without it, in one CI run, the recorder got the compensated wrench from 738 ms on only
        g.start(NodeSpec("ft_filter", params={"calibration_file": cal, "wait_for_subscribers": 1}))
        g.start(NodeSpec("haptic", params={"wait_for_topics": '{"robot/joint_command": 2}'}))
        g.start(NodeSpec("sim", params={"pacing": "lockstep", "episodes": 1, "episode_duration_s": 1.0, "seed": 4,
                                        "wait_for_subscribers": 3, "wait_for_episode_subscribers": 3,
                                        "wait_for_topics": {"ft_sensor/raw": 2, "ft_sensor/compensated": 1},
                                        "wait_for_commands": True, "on_finish": "exit"}))
        assert g.wait("sim", timeout=40) == 0
        bag_path = rec / "demo_000.mcap"
        deadline = time.monotonic() + 10
        while not bag_path.exists() or "finished" not in (tmp_path / "logs" / "recorder.log").read_text():
            assert time.monotonic() < deadline, "recorder did not finish the bag"
            time.sleep(0.1)
    live = _wrenches(_recorded(bag_path, ["/ft_sensor/compensated"])["/ft_sensor/compensated"])
    # The live filter is not flow-controlled by the lockstep sim, so the recorder may miss
    # some of its outputs (counted in the bag's metadata); compare on the stamps it has.
    assert len(live) >= 500, len(live)
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    listener = RawListener({"/ft_sensor/compensated": "geometry_msgs/msg/WrenchStamped"})
    try:
        with Graph("arm", log_dir=tmp_path / "logs2") as g:
            g.start(NodeSpec("ft_filter", params={"calibration_file": cal, "wait_for_subscribers": 1}))  # the listener
            assert listener.spin_until(lambda: listener.publishers("/ft_sensor/compensated") > 0, 20)
            _replay(g, bag_path, topics="episode,joint_states,ft_sensor/raw", wait_for_subscribers=1, rate=0.25)
            listener.spin_until(lambda: len(listener.got["/ft_sensor/compensated"]) >= 1000, 30,
                                alive=lambda: g.alive("replay"))
            assert g.wait("replay", timeout=15) == 0
    finally:
        listener.close()
    replayed = _wrenches(listener.got["/ft_sensor/compensated"])
    assert len(replayed) == 1000  # the replayed filter answered every tick
    assert np.array_equal(replayed[:, 0], 10**9 + 10**6 * np.arange(1000))
    settled = 10**9 + 200 * 10**6  # past the default filter's history and the 50-sample tare
    live = live[live[:, 0] >= settled]
    mine = replayed[np.searchsorted(replayed[:, 0], live[:, 0])]
    assert np.array_equal(mine[:, 0], live[:, 0])
    err = np.abs(mine[:, 1:] - live[:, 1:]).max()
    print(f"ft_filter replay: {len(live)} live samples compared, max difference {err:.3g}")
    assert err < 1e-9, f"replayed compensation differs from the live one by {err}"
    assert np.abs(live[:, 1:]).max() > 1e-3  # a signal, not zeros


def test_bag_script_exit_codes(arm_bag, tmp_path):
    """scripts/bag.sh passes the tools' exit codes through: check 0, recover of a cut copy 3."""
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(arm_bag.read_bytes()[: arm_bag.stat().st_size * 2 // 5])
    script = str(ROOT / "scripts" / "bag.sh")
    r = subprocess.run([script, "check", str(arm_bag)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "OK" in r.stdout, r.stderr
    r = subprocess.run([script, "recover", str(cut), str(tmp_path / "out.mcap")], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 3 and "bytes lost" in r.stdout, (r.stdout, r.stderr)
    assert open_bag(tmp_path / "out.mcap").complete

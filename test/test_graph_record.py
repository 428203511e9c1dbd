"""Topic-level tests: the real sim, haptic and recorder processes over Fast DDS."""
import json

import pytest

from graph_util import fresh_domain_id
from lfd_nodes.bag.reader import open_bag
from lfd_nodes.jobs.record import record
from lfd_nodes.launch import Graph


def _record(tmp_path, name, **kw):
    import os
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    return record("arm", tmp_path / name, episodes=kw.pop("episodes", 2), seed=kw.pop("seed", 7),
                  pacing="lockstep", duration_s=kw.pop("duration_s", 1.0), **kw)


def _payloads(path):
    bag = open_bag(path)
    out = {}
    for topic, _type, log_time, cdr in bag.messages():
        out.setdefault(topic, []).append((log_time, bytes(cdr)))
    return out


def test_lockstep_records_identical_payloads_twice(tmp_path):
    a = _record(tmp_path, "a")
    b = _record(tmp_path, "b")
    assert a["demos"] == b["demos"] == 2, (a, b)
    assert a["losses"] == 0 and not a["problems"], a
    for name in ("demo_000.mcap", "demo_001.mcap"):
        pa, pb = _payloads(tmp_path / "a" / name), _payloads(tmp_path / "b" / name)
        assert set(pa) == set(pb)
        for topic in ("/joint_states", "/ft_sensor/raw", "/robot/joint_command"):
            assert len(pa[topic]) == 1000, (topic, len(pa[topic]))
            assert pa[topic] == pb[topic], f"{topic} differs between two seeded lockstep runs"
    # Different seeds give different demonstrations.
    pa0 = _payloads(tmp_path / "a" / "demo_000.mcap")["/robot/joint_command"]
    pa1 = _payloads(tmp_path / "a" / "demo_001.mcap")["/robot/joint_command"]
    assert [p for _, p in pa0] != [p for _, p in pa1]


def test_bags_open_in_rosbags_and_mcap_ros2(tmp_path):
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    s = _record(tmp_path, "c", episodes=1)
    path = tmp_path / "c" / "demo_000.mcap"
    n_mcap = 0
    last = {}
    for m in read_ros2_messages(str(path)):
        n_mcap += 1
        topic = m.channel.topic
        assert m.log_time_ns > last.get(topic, -1), f"{topic} stamps not strictly increasing"
        last[topic] = m.log_time_ns
    assert n_mcap == s["messages"]
    n_rosbags = 0
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, _t, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            n_rosbags += 1
    assert n_rosbags == n_mcap
    meta = open_bag(path).metadata["lfd_demo"]
    assert meta["rig"] == "arm" and json.loads(meta["seed"]) == 7


def test_graph_stops_every_process(tmp_path):
    import os
    import time

    import rclpy
    from rclpy.node import Node

    from lfd_nodes.launch import NodeSpec
    from lfd_nodes.nodes.runtime import use_lfd_fastdds_profile

    domain = fresh_domain_id()
    use_lfd_fastdds_profile()
    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx, domain_id=domain)
    watcher = Node("stop_test_watcher", context=ctx)
    try:
        with Graph("arm", domain_id=domain, log_dir=tmp_path / "logs") as g:
            g.start(NodeSpec("recorder", params={"output_dir": str(tmp_path / "rec")}))
            g.start(NodeSpec("sim", params={"pacing": "realtime", "episodes": 0}))
            pids = [p.pid for p in g.procs.values()]
            # both nodes are up (a SIGINT during the interpreter's start would kill them, -2)
            deadline = time.monotonic() + 30
            while not {"sim", "recorder"} <= set(watcher.get_node_names()):
                g.check_running()
                assert time.monotonic() < deadline, watcher.get_node_names()
                time.sleep(0.05)   # polling the graph cache, which DDS threads fill
            assert all(g.alive(n) for n in g.procs)
            t0 = time.monotonic()
            codes = g.stop()
            took = time.monotonic() - t0
    finally:
        watcher.destroy_node()
        ctx.try_shutdown()
    # SIGINT alone stops both cleanly (exit 0); an escalation to SIGTERM or SIGKILL
    # would give a negative code and take the 10 s SIGINT timeout first
    assert codes == {"sim": 0, "recorder": 0}, codes
    assert took < 10.0, took
    assert g.procs == {}
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


def test_a_raw_tick_without_its_compensated_wrench_counts_as_lost():
    """The sim does not count the filter's output, so the recorder's losses cannot see a
    compensated wrench the filter never sent; the job's summary counts it from the bag."""
    from lfd_nodes.jobs.record import unanswered_ticks

    assert unanswered_ticks({"/ft_sensor/raw": 4000, "/ft_sensor/compensated": 3960, "/joint_states": 4000}) == 40
    assert unanswered_ticks({"/ft_sensor/raw": 4000, "/ft_sensor/compensated": 4000}) == 0
    assert unanswered_ticks({"/ft_sensor/raw": 4000}) == 0          # compensated not recorded
    assert unanswered_ticks({"/ns/ft_sensor/raw": 10, "/ns/ft_sensor/compensated": 7}) == 3

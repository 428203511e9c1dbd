"""Recording under faults, with real processes: SIGINT/SIGTERM and SIGKILL of the recorder
in the middle of a realtime demonstration, and a full disk."""
import os
import signal
import subprocess
import time

import numpy as np
import pytest

from graph_util import fresh_domain_id
from lfd_nodes.bag.metadata import read_demo_metadata
from lfd_nodes.bag.reader import open_bag
from lfd_nodes.bag.tools import recover_bag
from lfd_nodes.launch import Graph, NodeSpec
from lfd_nodes.nodes.recorder import string_stamp_ns
from test_replay_util import RawListener

RECORDED = ["joint_states", "ft_sensor/raw", "robot/joint_command", "episode"]
DT_NS = 1_000_000


def _stamp_ns(cdr: bytes) -> int:
    sec, nsec = np.frombuffer(cdr[4:12], "<u4")
    return int(sec) * 10**9 + int(nsec)


def _realtime_graph(g, out, *, episodes=1, duration_s=5.0, subscribers=3):
    g.start(NodeSpec("recorder", params={"output_dir": str(out), "topics": RECORDED}))
    g.start(NodeSpec("haptic"))
    g.start(NodeSpec("sim", params={"pacing": "realtime", "episodes": episodes, "episode_duration_s": duration_s,
                                    "wait_for_subscribers": subscribers, "wait_for_episode_subscribers": 2,
                                    "wait_for_commands": True, "on_finish": "exit", "episode_gap_s": 0.3}))


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_recording_is_finished_indexed_and_complete(tmp_path, sig):
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    listener = RawListener({"/joint_states": "sensor_msgs/msg/JointState"})
    got = listener.got["/joint_states"]
    try:
        with Graph("arm", log_dir=tmp_path / "logs") as g:
            _realtime_graph(g, tmp_path / "rec")
            assert listener.spin_until(lambda: len(got) >= 800, 30), len(got)
            os.kill(g.procs["recorder"].pid, sig)
            rc = g.wait("recorder", timeout=10)   # the hang guard; how fast it finishes is a bench figure
    finally:
        listener.close()
    assert rc == 0, (tmp_path / "logs" / "recorder.log").read_text()
    bag = open_bag(tmp_path / "rec" / "demo_000.mcap")  # indexed reader: a finished bag
    assert bag.complete
    meta = read_demo_metadata(bag)
    assert meta.outcome == "interrupted"
    stamps = np.array([_stamp_ns(c) for c in bag.payloads("/joint_states")[1]])
    # Nothing lost before the signal: every tick the sim published from the first
    # recorded one up to the last recorded one is in the bag, once.
    assert stamps[0] == meta.start_ns, "the bag does not start at the episode's first tick"
    assert np.array_equal(stamps, stamps[0] + DT_NS * np.arange(len(stamps))), "gap in the recorded joint_states"
    published = np.array([_stamp_ns(c) for c in got])
    before = published[published <= stamps[-1]]
    assert len(before) > 0 and set(before.tolist()) <= set(stamps.tolist())
    assert len(stamps) >= 700
    assert meta.losses["sequence_gaps"].get("/joint_states", 0) == 0
    assert meta.message_counts["/joint_states"] == len(stamps)


def test_sigkill_loses_at_most_100_ms_after_recover(tmp_path):
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    listener = RawListener({"/joint_states": "sensor_msgs/msg/JointState",
                            "/recorder/progress": "std_msgs/msg/String"}, stream_topics=["/recorder/progress"])
    got = listener.got["/joint_states"]
    progress = listener.got["/recorder/progress"]
    try:
        with Graph("arm", log_dir=tmp_path / "logs") as g:
            _realtime_graph(g, tmp_path / "rec")
            assert listener.spin_until(lambda: len(got) >= 1500 and progress, 30), len(got)
            listener.loop.spin_once(0)  # what the sim has published up to the kill
            os.kill(g.procs["recorder"].pid, signal.SIGKILL)
            last_published = _stamp_ns(got[-1])
            rc = g.wait("recorder", timeout=10)
            # What the recorder had taken: its last progress notice (sent whenever its oldest
            # newest stamp advances 20 ms). Notices it sent before it died are still on their
            # way to the listener under load: take them all before reading the last one.
            n = -1
            while len(progress) != n:
                n = len(progress)
                listener.spin_until(lambda: len(progress) > n, 0.5)
            last_taken = string_stamp_ns(progress[-1])
    finally:
        listener.close()
    assert rc == -signal.SIGKILL
    path = tmp_path / "rec" / "demo_000.mcap"
    result = recover_bag(path, tmp_path / "recovered.mcap")
    assert result.exit_code in (0, 3) and result.messages > 0, result
    bag = open_bag(result.output)
    stamps = np.array([_stamp_ns(c) for c in bag.payloads("/joint_states")[1]])
    # The bound is on what the recorder had taken. Its last notice is within 20 ms below that;
    # what the sim had published is not a bound (realtime pacing does not wait for the
    # recorder, so under load the sim's newest ticks may still sit in the recorder's DDS
    # queue, never taken: CI once saw the sim 176 ms ahead of the recorder's last notice).
    file_loss_ms = (last_taken - stamps[-1]) / 1e6
    gaps = int(np.sum(np.diff(stamps) != DT_NS))
    print(f"SIGKILL: sim published >= {last_published} ns, recorder had taken >= {last_taken} ns, "
          f"recovered up to {stamps[-1]} ns: {file_loss_ms:.1f} ms before the kill missing, "
          f"{result.bytes_lost} bytes lost in the cut, {gaps} gap(s) in the recovered joint_states")
    # The crash-safety bound (DESIGN.md §4): at most 100 ms of data before the kill.
    assert file_loss_ms <= 100.0, f"{file_loss_ms:.1f} ms of data before the kill is missing"
    # The metadata written at open survives the kill.
    assert read_demo_metadata(bag).outcome == "recording"


@pytest.fixture
def small_disk(tmp_path):
    mnt = tmp_path / "disk"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(mnt)], capture_output=True, text=True)
    if r.returncode != 0:   # a fail, not a skip: a skipped test is not a pass (the multi-host tests do the same)
        pytest.fail(f"cannot mount a tmpfs here (the full-disk test needs root): {r.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_full_disk_stops_one_bag_and_keeps_the_recorder_up(tmp_path, small_disk):
    """300 kB: the first 0.25 s bag (~200 kB) fits, the second does not."""
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    out = small_disk / "rec"
    with Graph("arm", log_dir=tmp_path / "logs") as g:
        _realtime_graph(g, out, episodes=2, duration_s=0.25, subscribers=2)
        assert g.wait("sim", timeout=40) == 0
        log_path = tmp_path / "logs" / "recorder.log"
        deadline = time.monotonic() + 10
        while "is incomplete" not in log_path.read_text() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert g.alive("recorder"), log_path.read_text()
        codes = g.stop("recorder")
    log = log_path.read_text()
    assert codes["recorder"] == 0, log
    bad = str(out / "demo_001.mcap")
    assert f"cannot write {bad} (disk full or I/O error)" in log and "No space left on device" in log, log
    unwritten = [line for line in log.splitlines() if f"{bad} is incomplete" in line]
    assert unwritten, log
    # The earlier bag is intact.
    first = open_bag(out / "demo_000.mcap")
    meta0 = read_demo_metadata(first)
    assert first.complete and meta0.outcome == "timeout" and meta0.losses["unrecorded"] == {}
    assert meta0.losses["sequence_gaps"].get("/joint_states", 0) == 0
    # The failed bag's written part is recoverable, with the metadata written at its start.
    result = recover_bag(bad, tmp_path / "demo_001.recovered.mcap")
    assert result.exit_code == 3 and result.messages > 0, result
    rbag = open_bag(result.output)
    meta1 = read_demo_metadata(rbag)
    assert meta1.index == 1 and meta1.outcome == "recording"
    n_written = sum(info.count for t, info in rbag.topics.items())
    print(f"disk full: demo_001 kept {n_written} messages after recover; recorder log: {unwritten[0]}")


def test_commands_sent_before_the_recorder_joined_are_counted_lost(tmp_path):
    """A recorder that joins mid-episode: the commands it never saw are in the bag's losses.
    Its sequence-gap count starts at the first sample it gets, so only the sim's count of the
    commands it took (the end notice's ``received``) can show them."""
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    listener = RawListener({"/joint_states": "sensor_msgs/msg/JointState",
                            "/recorder/progress": "std_msgs/msg/String"}, stream_topics=["/recorder/progress"])
    got, progress = listener.got["/joint_states"], listener.got["/recorder/progress"]
    try:
        with Graph("arm", log_dir=tmp_path / "logs") as g:
            g.start(NodeSpec("haptic"))
            g.start(NodeSpec("sim", params={
                "pacing": "realtime", "episodes": 1, "episode_duration_s": 8.0, "wait_for_subscribers": 2,
                "wait_for_episode_subscribers": 1, "wait_for_commands": True, "on_finish": "exit"}))
            assert listener.spin_until(lambda: len(got) >= 500, 30), len(got)
            g.start(NodeSpec("recorder", params={"output_dir": str(tmp_path / "rec"), "topics": RECORDED}))
            # recording (it has opened the bag from the latched start notice) well before the end
            assert listener.spin_until(lambda: progress, 20, alive=lambda: g.alive("sim"))
            joined_at = len(got)
            assert joined_at < 6000, f"the recorder joined only after {joined_at} ticks of 8000"
            assert g.wait("sim", timeout=30) == 0
            codes = g.stop("recorder")
    finally:
        listener.close()
    assert codes["recorder"] == 0
    meta = read_demo_metadata(open_bag(tmp_path / "rec" / "demo_000.mcap"))
    unrecorded = meta.losses["unrecorded"]
    assert meta.message_counts.get("/robot/joint_command", 0) > 1000, meta.message_counts   # the rest: recorded
    assert unrecorded.get("robot/joint_command", 0) >= 400, unrecorded
    assert unrecorded.get("joint_states", 0) >= 400, unrecorded

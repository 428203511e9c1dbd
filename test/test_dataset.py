"""lfd_nodes.bag.dataset: a folder of bags resampled to the learning rate."""
import hashlib
import json
import os
import struct

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, WrenchStamped
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from lfd_nodes.bag import BagWriter, DemoMetadata, open_bag, qos_profile
from lfd_nodes.bag.dataset import DatasetError, load_dataset

JOINTS = [f"joint_{i}" for i in range(1, 7)]
T0_NS = 2_000_000_000
DT_NS = 1_000_000
WRENCH = "geometry_msgs/msg/WrenchStamped"
JSTATE = "sensor_msgs/msg/JointState"


# ----------------------------------------------------------------------------- synthetic bags
class _Template:
    """rclpy-serialised message whose stamp and float64 fields are patched in place (fast)."""

    def __init__(self, msg, markers):
        self.data = serialize_message(msg)
        self.offsets = []
        for value in markers:
            at = self.data.find(struct.pack("<d", value))
            assert at > 0 and self.data.find(struct.pack("<d", value), at + 1) < 0, value
            self.offsets.append(at)
        self.stamp_at = 4  # after the CDR encapsulation header: int32 sec, uint32 nanosec

    def make(self, stamp_ns, values):
        buf = bytearray(self.data)
        struct.pack_into("<iI", buf, self.stamp_at, *divmod(int(stamp_ns), 1_000_000_000))
        for at, v in zip(self.offsets, values):
            struct.pack_into("<d", buf, at, float(v))
        return bytes(buf)


def _wrench_template(frame="ft_sensor_base_aligned"):
    m = WrenchStamped()
    m.header.frame_id = frame
    marks = [101.5 + i for i in range(6)]
    m.wrench.force.x, m.wrench.force.y, m.wrench.force.z, m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z = marks
    return _Template(m, marks)


def _joint_template():
    m = JointState()
    m.header.frame_id = "base_link"
    m.name = list(JOINTS)
    marks = [201.5 + i for i in range(18)]
    m.position, m.velocity, m.effort = marks[:6], marks[6:12], marks[12:]
    return _Template(m, marks)


def write_bag(path, wrench, cmd_vel, q, *, split="train", index=0, rig="ball_in_box", ns="",
              cmd_delay=0, task=True, skip_topics=(), t0_ns=T0_NS, seed=0, wrench_frame="ft_sensor_base_aligned",
              still_recording=False):
    """One demonstration bag at 1 kHz: compensated wrench, joint command (velocity), joint states.

    With ``task`` it also holds ground truth on ``task/...`` (a String event and a point),
    which the learner must never read. The command topic starts ``cmd_delay`` ticks late.
    ``still_recording``: the ``lfd_demo`` record is written first with outcome ``recording`` (as the
    recorder does at its start) and never again.
    """
    n = len(wrench)
    wt, jt = _wrench_template(wrench_frame), _joint_template()
    nan6 = [float("nan")] * 6
    with BagWriter(path) as bag:
        if still_recording:
            bag.write_metadata("lfd_demo", DemoMetadata(rig=rig, index=index, split=split, seed=seed,
                                                        start_ns=t0_ns).to_record())
        ch = {}
        for topic, kind in (("ft_sensor/compensated", WRENCH), ("robot/joint_command", JSTATE),
                            ("joint_states", JSTATE), ("task/events", "std_msgs/msg/String"),
                            ("task/ball", "geometry_msgs/msg/PointStamped")):
            if topic in skip_topics or (topic.startswith("task/") and not task):
                continue
            ch[topic] = bag.add_topic(f"{ns}/{topic}", kind, [qos_profile(depth=200)])
        event = String()
        point = PointStamped()
        for k in range(n):
            stamp = t0_ns + k * DT_NS
            if "ft_sensor/compensated" in ch:
                bag.write(ch["ft_sensor/compensated"], stamp, wt.make(stamp, wrench[k]))
            if "robot/joint_command" in ch and k >= cmd_delay:
                bag.write(ch["robot/joint_command"], stamp, jt.make(stamp, [*nan6, *cmd_vel[k], *nan6]))
            if "joint_states" in ch:
                bag.write(ch["joint_states"], stamp, jt.make(stamp, [*q[k], *cmd_vel[k], *np.zeros(6)]))
            if "task/ball" in ch and k % 10 == 0:
                point.header.stamp.sec, point.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
                point.point.x = float(k)
                bag.write(ch["task/ball"], stamp, serialize_message(point))
            if "task/events" in ch and k % 500 == 0:
                event.data = json.dumps({"event": "phase", "stamp_ns": stamp})
                bag.write(ch["task/events"], stamp, serialize_message(event))
        if not still_recording:
            meta = DemoMetadata(rig=rig, index=index, split=split, seed=seed, outcome="success",
                                start_ns=t0_ns, end_ns=t0_ns + (n - 1) * DT_NS)
            bag.write_metadata("lfd_demo", meta.to_record())


def ramps(n, seed=0):
    """Distinct smooth-plus-noise signals for wrench (n, 6), velocities (n, 6), q (n, 6)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    wrench = np.sin(2 * np.pi * 0.7 * t[:, None] + np.arange(6)) + 0.1 * rng.normal(size=(n, 6))
    vel = np.cos(2 * np.pi * 0.4 * t[:, None] + np.arange(6)) + 0.05 * rng.normal(size=(n, 6))
    q = np.cumsum(vel, axis=0) * 1e-3
    return wrench, vel, q


# ----------------------------------------------------------------------------- resampling
def test_period_mean_and_last_tick_match_an_independent_computation(tmp_path):
    wrench, vel, q = ramps(1000, seed=1)
    write_bag(tmp_path / "demo_000.mcap", wrench, vel, q, ns="/rig")
    d = load_dataset(tmp_path, rate_hz=50)
    assert d.lengths.tolist() == [50]
    assert d.topics == {"inputs": "/rig/ft_sensor/compensated", "outputs": "/rig/robot/joint_command",
                        "joint_states": "/rig/joint_states"}
    np.testing.assert_allclose(d.inputs, wrench.reshape(50, 20, 6).mean(axis=1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(d.outputs, vel.reshape(50, 20, 6).mean(axis=1), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(d.q, q[19::20])
    np.testing.assert_array_equal(d.stamps_ns, T0_NS + DT_NS * np.arange(19, 1000, 20))
    assert d.output_names == tuple(f"{j}/velocity" for j in JOINTS)
    s = load_dataset(tmp_path, rate_hz=50, decimation="sample")
    np.testing.assert_array_equal(s.inputs, wrench[19::20])
    np.testing.assert_array_equal(s.outputs, vel[19::20])


def test_rate_that_does_not_divide_the_bag_rate_and_a_late_command_topic(tmp_path):
    wrench, vel, q = ramps(1000, seed=2)
    write_bag(tmp_path / "demo_000.mcap", wrench, vel, q, cmd_delay=2)
    d = load_dataset(tmp_path, rate_hz=30)
    # t0 is the first stamp every topic has (tick 2); periods of 33 333 333 ns, complete ones only.
    period = round(1e9 / 30)
    ticks = np.arange(2, 1000)
    bins = (ticks - 2) * DT_NS // period
    n = int((997 * DT_NS + DT_NS) // period)
    assert d.lengths.tolist() == [n] == [29]
    for k in (0, 13, n - 1):
        members = ticks[bins == k]
        np.testing.assert_allclose(d.inputs[k], wrench[members].mean(axis=0), atol=1e-12)
        np.testing.assert_allclose(d.outputs[k], vel[members].mean(axis=0), atol=1e-12)
        np.testing.assert_array_equal(d.q[k], q[members[-1]])


def test_split_filtering_metadata_and_hashes(tmp_path):
    for i, split in enumerate(["train", "query", "train", "test"]):
        wrench, vel, q = ramps(300, seed=i)
        write_bag(tmp_path / f"demo_{i:03d}.mcap", wrench, vel, q, split=split, index=i)
    train = load_dataset(tmp_path, rate_hz=100)
    assert [m.index for m in train.metadata] == [0, 2]
    assert [os.path.basename(b) for b in train.bags] == ["demo_000.mcap", "demo_002.mcap"]
    assert train.sha256[1] == hashlib.sha256((tmp_path / "demo_002.mcap").read_bytes()).hexdigest()
    assert train.lengths.tolist() == [30, 30] and train.inputs.shape == (60, 6)
    sl = train.demo_slices()[1]
    np.testing.assert_allclose(train.inputs[sl][0], ramps(300, seed=2)[0][:10].mean(axis=0), atol=1e-12)
    assert load_dataset(tmp_path, rate_hz=100, split="query").lengths.tolist() == [30]
    assert load_dataset(tmp_path, rate_hz=100, split=None).n_demos == 4
    with pytest.raises(DatasetError, match=r"no bag of split 'train'.*2 'query'") as e:
        for p in ("demo_000.mcap", "demo_002.mcap"):
            (tmp_path / p).unlink()
        write_bag(tmp_path / "demo_004.mcap", *ramps(300), split="query", index=4)
        load_dataset(tmp_path, rate_hz=100)
    assert str(tmp_path) in str(e.value)
    with pytest.raises(DatasetError, match="'ball_in_box' demonstration in a dataset learned for rig 'pouring'"):
        load_dataset(tmp_path, rate_hz=100, split="query", rig="pouring")


# ----------------------------------------------------------------------------- errors
def test_errors_name_the_file_and_the_problem(tmp_path):
    with pytest.raises(DatasetError, match="no such dataset folder"):
        load_dataset(tmp_path / "absent", rate_hz=50)
    with pytest.raises(DatasetError, match=r"no \*\.mcap bags"):
        load_dataset(tmp_path, rate_hz=50)
    wrench, vel, q = ramps(200)
    write_bag(tmp_path / "demo_000.mcap", wrench, vel, q, skip_topics=("ft_sensor/compensated",))
    with pytest.raises(DatasetError, match=r"demo_000\.mcap: no topic 'ft_sensor/compensated'"):
        load_dataset(tmp_path, rate_hz=50)
    with pytest.raises(DatasetError, match="task/.*learner may not read"):
        load_dataset(tmp_path, rate_hz=50, inputs="task/wrench")
    with pytest.raises(DatasetError, match="above the bag's sample rate"):
        good = tmp_path / "good"
        good.mkdir()
        write_bag(good / "demo_000.mcap", wrench, vel, q)
        load_dataset(good, rate_hz=2000)


def test_non_finite_sample_is_refused(tmp_path):
    wrench, vel, q = ramps(400)
    wrench[123, 4] = np.nan
    write_bag(tmp_path / "demo_000.mcap", wrench, vel, q)
    with pytest.raises(DatasetError, match=r"demo_000\.mcap: /ft_sensor/compensated message 123 \(stamp 2123000000 ns\) has nan in Ty"):
        load_dataset(tmp_path, rate_hz=50)
    wrench[123, 4] = 0.0
    vel[7, 0] = np.inf
    write_bag(tmp_path / "demo_000.mcap", wrench, vel, q)
    with pytest.raises(DatasetError, match=r"robot/joint_command message 7 .* inf in joint_1/velocity"):
        load_dataset(tmp_path, rate_hz=50)


def test_truncated_bag_tells_the_user_to_recover(tmp_path):
    write_bag(tmp_path / "demo_000.mcap", *ramps(300))
    path = tmp_path / "demo_001.mcap"
    write_bag(path, *ramps(300, seed=1))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) * 2 // 3])
    with pytest.raises(DatasetError, match=r"demo_001\.mcap: the bag is truncated.*scripts/bag\.sh recover"):
        load_dataset(tmp_path, rate_hz=50)
    path.write_bytes(b"not a bag at all")
    with pytest.raises(DatasetError, match=r"demo_001\.mcap: unreadable bag"):
        load_dataset(tmp_path, rate_hz=50)


def test_gap_longer_than_a_period_is_refused(tmp_path):
    wrench, vel, q = ramps(600)
    path = tmp_path / "demo_000.mcap"
    write_bag(path, wrench, vel, q)
    # Copy the bag without 45 ms of joint states (a loss longer than the 20 ms period).
    src = open_bag(path)
    with BagWriter(tmp_path / "gap.mcap") as out:
        ids = {}
        for cid, c in sorted(src.channels.items()):
            s = src.schemas[c.schema_id]
            ids[c.topic] = out.add_channel(c.topic, s.name, s.data, c.metadata)
        for topic, _, t, data in src.messages():
            if topic == "/joint_states" and T0_NS + 300 * DT_NS <= t < T0_NS + 345 * DT_NS:
                continue
            out.write(ids[topic], t, data)
        for name, values in src.metadata_records:
            out.write_metadata(name, values)
    path.unlink()
    with pytest.raises(DatasetError, match=r"gap\.mcap: /joint_states has no sample in learning period 15"):
        load_dataset(tmp_path, rate_hz=50)


# ----------------------------------------------------------------------------- real bags
def test_loader_on_a_real_recording_of_the_arm_rig(tmp_path):
    from mcap_ros2.reader import read_ros2_messages

    from graph_util import fresh_domain_id
    from lfd_nodes.jobs.record import record

    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    summary = record("arm", tmp_path / "arm", episodes=2, seed=5, pacing="lockstep", duration_s=1.0)
    assert summary["demos"] == 2 and not summary["problems"], summary
    d = load_dataset(tmp_path / "arm", rate_hz=50, inputs="ft_sensor/raw", rig="arm")
    assert d.lengths.tolist() == [50, 50]
    assert [m.rig for m in d.metadata] == ["arm", "arm"]
    # Independent decoding (mcap_ros2, not our numpy CDR path) of the first demonstration.
    by_topic = {}
    for m in read_ros2_messages(d.bags[0]):
        by_topic.setdefault(m.channel.topic, []).append(m.ros_msg)
    raw = np.array([[w.wrench.force.x, w.wrench.force.y, w.wrench.force.z,
                     w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z] for w in by_topic["/ft_sensor/raw"]])
    cmd = np.array([list(c.velocity) for c in by_topic["/robot/joint_command"]])
    pos = np.array([list(j.position) for j in by_topic["/joint_states"]])
    assert raw.shape == (1000, 6) and cmd.shape == (1000, 6)
    np.testing.assert_allclose(d.inputs[:50], raw.reshape(50, 20, 6).mean(axis=1), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(d.outputs[:50], cmd.reshape(50, 20, 6).mean(axis=1), rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(d.q[:50], pos[19::20])
    assert np.abs(d.outputs).max() > 0, "the scripted operator commanded no motion"


def _noise_bag(path, n=400, wrench=None, seed=0, **kw):
    """A demonstration bag of noise (``wrench`` replaces the wrench); ``kw`` goes to :func:`write_bag`."""
    rng = np.random.default_rng(seed)
    w = rng.normal(size=(n, 6)) if wrench is None else wrench
    write_bag(path, w, 0.1 * rng.normal(size=(n, 6)), rng.normal(size=(n, 6)), **kw)


def test_a_wrench_in_the_wrong_frame_is_refused_by_name(tmp_path):
    # the compensated wrench must be in base-aligned axes (DESIGN.md §2); one in the sensor's own
    # frame would train a silently wrong model
    _noise_bag(tmp_path / "demo_000.mcap", wrench_frame="ft_sensor")
    with pytest.raises(DatasetError, match=r"ft_sensor/compensated is in frame 'ft_sensor' \(400 messages\), "
                                           r"expected 'ft_sensor_base_aligned'"):
        load_dataset(tmp_path, rate_hz=50.0)


def test_a_wrench_beyond_any_sensors_range_is_refused_by_name(tmp_path):
    wrench = np.random.default_rng(1).normal(size=(400, 6))
    wrench[100, 2] = 1e200
    _noise_bag(tmp_path / "demo_000.mcap", wrench=wrench)
    with pytest.raises(DatasetError, match=r"message 100 .* has 1e\+200 in Fz; 1 message\(s\) are not finite "
                                           r"or beyond ±1e\+06"):
        load_dataset(tmp_path, rate_hz=50.0)


def test_a_recovered_bag_is_named_in_the_datasets_notes(tmp_path):
    # a recording cut short and recovered (as recover_advice says) is learned from, and said so
    from lfd_nodes.bag.tools import recover_bag

    for i in range(2):
        _noise_bag(tmp_path / f"src_{i}.mcap", n=2000, seed=i, index=i, still_recording=(i == 1))
    data = tmp_path / "ds"
    data.mkdir()
    (data / "demo_000.mcap").write_bytes((tmp_path / "src_0.mcap").read_bytes())
    raw = (tmp_path / "src_1.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(raw[: len(raw) * 2 // 3])
    result = recover_bag(tmp_path / "cut.mcap", data / "demo_001.mcap")
    assert result.exit_code == 3
    ds = load_dataset(data, rate_hz=50.0)
    assert ds.n_demos == 2 and len(ds.notes) == 1
    assert ds.notes[0].startswith(f"demo_001.mcap was recovered from a cut recording ({result.bytes_lost} bytes lost")
    assert "its outcome was never written" in ds.notes[0]

"""Malformed input: every reader fails with its declared error naming the file, and no bad
sample gets through the F/T filter (pure core here; one real-process test at the end)."""
import os
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest

from lfd_nodes.bag import BagWriter, DemoMetadata, open_bag, qos_profile, read_joint_states, read_wrench
from lfd_nodes.bag.dataset import DatasetError, load_dataset
from lfd_nodes.bag.errors import BagError
from lfd_nodes.bag.tools import bag_info, check_bag, recover_bag
from lfd_nodes.learning.errors import ModelFileError
from bag_fixtures import joint_cdr, wrench_cdr

SEED = 20130
T0_NS, DT_NS = 1_000_000_000, 1_000_000


def demo_bag_bytes(path, *, n=300, seed=0, index=0, chunked=False, nan_at=None, drop=None,
                   wrench_type="geometry_msgs/msg/WrenchStamped", metadata=True) -> bytes:
    """A demonstration bag as a dataset expects it (compensated wrench, joint states, joint
    commands, lfd_demo metadata), with one defect on request; returns the file's bytes."""
    rng = np.random.default_rng(seed)
    topics = {"/ft_sensor/compensated": wrench_type, "/joint_states": "sensor_msgs/msg/JointState",
              "/robot/joint_command": "sensor_msgs/msg/JointState"}
    with BagWriter(path, chunk_size=64 * 1024 if chunked else None) as bag:
        ch = {t: bag.add_topic(t, ty, [qos_profile(depth=200)]) for t, ty in topics.items() if t != drop}
        for k in range(n):
            t = T0_NS + k * DT_NS
            w = rng.normal(size=6)
            if k == nan_at:
                w[2] = np.nan
            payload = {"/ft_sensor/compensated": wrench_cdr(t, w, "ft_sensor_base_aligned"),
                       "/joint_states": joint_cdr(t, rng.normal(size=6), rng.normal(size=6), np.zeros(6)),
                       "/robot/joint_command": joint_cdr(t, [np.nan] * 6, rng.normal(size=6), [np.nan] * 6)}
            for topic, c in ch.items():
                bag.write(c, t, payload[topic])
        if metadata:
            meta = DemoMetadata(rig="arm", index=index, split="train", seed=seed, outcome="success",
                                start_ns=T0_NS, end_ns=T0_NS + n * DT_NS)
            bag.write_metadata("lfd_demo", meta.to_record())
    return Path(path).read_bytes()


# ------------------------------------------------------------------ bags and datasets

def _flip(buf: bytes, rng, n_bits: int) -> bytes:
    out = bytearray(buf)
    for offset in rng.integers(0, len(buf), size=n_bits):
        out[offset] ^= 1 << int(rng.integers(0, 8))
    return bytes(out)


def _mutants(buf: bytes, rng, n: int):
    """Truncations at random points (and at 0, 8 bytes), and 1-8 bit flips."""
    yield "empty", b""
    yield "magic only", buf[:8]
    for i in range(n):
        if i % 2 == 0:
            cut = int(rng.integers(9, len(buf)))
            yield f"truncated at {cut}", buf[:cut]
        else:
            yield f"bit flips #{i}", _flip(buf, rng, int(rng.integers(1, 9)))


def _read_everything(path):
    bag = open_bag(path, allow_truncated=True)
    for _ in bag.messages():
        pass
    bag.metadata
    for topic in bag.topics:
        if bag.topics[topic].msg_type.endswith("WrenchStamped"):
            read_wrench(bag, topic)
        elif bag.topics[topic].msg_type.endswith("JointState"):
            read_joint_states(bag, topic)
    list(bag.decoded())


def test_fuzzed_bags_raise_only_declared_errors_naming_the_file(tmp_path):
    rng = np.random.default_rng(SEED)
    buf = demo_bag_bytes(tmp_path / "src.mcap", n=120, chunked=True)
    outcomes = {"ok": 0, "error": 0}
    for name, data in _mutants(buf, rng, 40):
        path = tmp_path / "mutant.mcap"
        path.write_bytes(data)
        for fn in (lambda: open_bag(path), lambda: _read_everything(path), lambda: bag_info(path),
                   lambda: check_bag(path), lambda: recover_bag(path, tmp_path / "out.mcap", force=True)):
            try:
                fn()
                outcomes["ok"] += 1
            except BagError as exc:
                outcomes["error"] += 1
                assert str(path) in str(exc) or "mutant.mcap" in str(exc), f"{name}: {exc!r} names no file"
    assert outcomes["error"] > 20, outcomes  # the mutants really were bad


def test_huge_length_fields_are_refused_with_bounded_memory(tmp_path):
    """A length field claiming gigabytes is refused by the record size cap, not allocated."""
    from lfd_nodes.bag import records as rec

    buf = bytearray(demo_bag_bytes(tmp_path / "src.mcap", n=50, chunked=False))
    # Every record's 8-byte length, one at a time, set to 2**40.
    offsets, off = [], 8
    while off + 9 <= len(buf):
        op, length = rec.RECORD_PREFIX.unpack_from(buf, off)
        offsets.append(off)
        if op == rec.FOOTER:
            break
        off += 9 + length
    rng = np.random.default_rng(SEED)
    tracemalloc.start()
    try:
        for off in rng.choice(offsets, size=min(15, len(offsets)), replace=False):
            data = bytearray(buf)
            data[off + 1:off + 9] = (2**40).to_bytes(8, "little")
            path = tmp_path / "huge.mcap"
            path.write_bytes(bytes(data))
            with pytest.raises(BagError):
                _read_everything(path)
            with pytest.raises(BagError):      # the strict reader too (it never ran: dead code after the raise)
                for _ in open_bag(path).messages():
                    pass
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 20 * len(buf) + 8 * 2**20, f"peak {peak} bytes while reading {len(buf)}-byte files"


def _dataset(folder: Path, n_bags=2, n=300, **kw):
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n_bags):
        demo_bag_bytes(folder / f"demo_{i:03d}.mcap", n=n, seed=i, index=i, **kw)
    return folder


def test_dataset_loader_on_good_and_fuzzed_folders(tmp_path):
    good = load_dataset(_dataset(tmp_path / "good"), rate_hz=100)
    assert len(good.lengths) == 2 and np.all(np.isfinite(good.inputs))
    rng = np.random.default_rng(SEED)
    src = (tmp_path / "good" / "demo_001.mcap").read_bytes()
    errors = 0
    for name, data in _mutants(src, rng, 16):
        folder = _dataset(tmp_path / "fuzz", n_bags=1)
        (folder / "demo_001.mcap").write_bytes(data)
        try:
            load_dataset(folder, rate_hz=100)
        except DatasetError as exc:
            errors += 1
            assert "demo_001.mcap" in str(exc) or "fuzz" in str(exc), f"{name}: {exc}"
    assert errors >= 8


@pytest.mark.parametrize("case", ["nan sample", "missing topic", "empty bag", "wrong schema", "no metadata"])
def test_dataset_loader_refuses_bad_demonstrations(tmp_path, case):
    folder = _dataset(tmp_path / case.replace(" ", "_"), n_bags=1)
    bad = folder / "demo_001.mcap"
    kw = {"nan sample": dict(nan_at=150), "missing topic": dict(drop="/ft_sensor/compensated"),
          "empty bag": dict(n=0), "wrong schema": dict(wrench_type="geometry_msgs/msg/PoseStamped"),
          "no metadata": dict(metadata=False)}[case]
    bad.write_bytes(demo_bag_bytes(bad, n=kw.pop("n", 300), seed=1, index=1, **kw))
    with pytest.raises(DatasetError) as info:
        load_dataset(folder, rate_hz=100)
    assert "demo_001.mcap" in str(info.value), str(info.value)


# ------------------------------------------------------------------ model files

def _model_file(tmp_path):
    from lfd_nodes.learning.gmm import GaussianMixture
    from lfd_nodes.learning.model_io import save_model

    rng = np.random.default_rng(SEED)
    X = np.vstack([rng.normal(size=(100, 3)), rng.normal(size=(100, 3)) + 4])
    gmm = GaussianMixture(n_components=2, random_state=0).fit(X)
    return save_model(tmp_path / "model.npz", gmm, header_extra={"learning_rate_hz": 100})


def test_fuzzed_model_files_raise_model_file_error_naming_the_file(tmp_path):
    from lfd_nodes.learning.model_io import load_model

    path = Path(_model_file(tmp_path))
    load_model(path)
    buf = path.read_bytes()
    rng = np.random.default_rng(SEED)
    errors = 0
    for name, data in _mutants(buf, rng, 40):
        p = tmp_path / "mutant.npz"
        p.write_bytes(data)
        try:
            load_model(p)
        except ModelFileError as exc:
            errors += 1
            assert "mutant.npz" in str(exc), f"{name}: {exc}"
    assert errors >= 20
    # A valid zip whose means array was cut short.
    members = _members(path)
    means = next(n for n in members if n.startswith("means"))
    p = _rezip(tmp_path / "short.npz", members, means, members[means][:-8])
    with pytest.raises(ModelFileError, match="short.npz"):
        load_model(p)


def _members(path):
    with zipfile.ZipFile(path) as z:
        return {n: z.read(n) for n in z.namelist()}


def _rezip(path, members, name, content):
    with zipfile.ZipFile(path, "w") as z:
        for n, v in members.items():
            z.writestr(n, content if n == name else v)
    return path


def test_model_file_with_nan_parameters_is_refused(tmp_path):
    import io

    from lfd_nodes.learning.model_io import load_model

    path = Path(_model_file(tmp_path))
    members = _members(path)
    means = next(n for n in members if n.startswith("means"))
    arr = np.load(path, allow_pickle=False)[means.removesuffix(".npy")].copy()
    arr[0, 0] = np.nan
    b = io.BytesIO()
    np.save(b, arr)
    p = _rezip(tmp_path / "nan.npz", members, means, b.getvalue())
    with pytest.raises(ModelFileError, match="nan.npz"):
        load_model(p)


# ------------------------------------------------------------------ ft_filter core

def _core():
    from lfd_nodes.signal.compensation import ToolParameters
    from lfd_nodes.signal.ft_filter_core import Calibration, FTFilterCore
    from lfd_nodes.sim.kinematics import ArmKinematics

    cal = Calibration(ToolParameters(mass=1.0, com=np.array([0, 0, 0.05])), np.zeros(6))
    return FTFilterCore(cal, ArmKinematics(), tare_samples=5)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf"), 1e200, -2e6])
def test_ft_filter_core_rejects_non_finite_without_touching_state(bad):
    # (1e200, -2e6: finite, but beyond any F/T sensor's range; the joint state's are rejected as
    # non-finite only, so these two cases check the wrench path)
    from lfd_nodes.signal.ft_filter_core import InputRejected

    a, b = _core(), _core()
    rng = np.random.default_rng(SEED)
    q, qd = np.full(6, 0.3), np.zeros(6)
    raws = rng.normal(size=(60, 6)) + [0, 0, -9.81, 0, 0, 0]
    outs_a, outs_b = [], []
    for k, raw in enumerate(raws):
        if k % 7 == 3:
            for field, (r, qq, qqd) in enumerate([(np.where(np.arange(6) == k % 6, bad, raw), q, qd),
                                                  (raw, np.where(np.arange(6) == 1, bad, q), qd),
                                                  (raw, q, np.where(np.arange(6) == 2, bad, qd))]):
                with pytest.raises(InputRejected):
                    a.process(r, qq, qqd)
        outs_a.append(a.process(raw, q, qd))
        outs_b.append(b.process(raw, q, qd))
    # The rejected samples left no trace: same output as a filter that never saw them.
    assert np.array_equal(np.array(outs_a), np.array(outs_b))
    assert np.all(np.isfinite(outs_a))


def test_ft_filter_core_rejects_wrong_shapes():
    from lfd_nodes.signal.ft_filter_core import InputRejected

    c = _core()
    for raw, q in (([0.0] * 5, [0.0] * 6), ([0.0] * 6, [0.0] * 7), ([[0.0] * 6], [0.0] * 6)):
        with pytest.raises(InputRejected):
            c.process(raw, q, np.zeros(6))


def test_running_ft_filter_rejects_nan_and_wrong_frame_and_stays_finite(tmp_path):
    """A NaN wrench and a wrench in the wrong frame sent to a real ft_filter: logged, held, finite."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from graph_util import fresh_domain_id
    from lfd_nodes.launch import Graph, NodeSpec
    from lfd_nodes.nodes import qos
    from test_replay import write_calibration
    from test_replay_util import RawListener

    cal = write_calibration(tmp_path / "arm.json")
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    listener = RawListener({"/ft_sensor/compensated": "geometry_msgs/msg/WrenchStamped"})
    pub_w = listener.node.create_publisher(WrenchStamped, "/ft_sensor/raw", qos.STREAM)
    pub_j = listener.node.create_publisher(JointState, "/joint_states", qos.STREAM)
    n = 150
    try:
        with Graph("arm", log_dir=tmp_path / "logs") as g:
            # the filter answers once our listener has matched its output (no sleep needed)
            g.start(NodeSpec("ft_filter", params={"calibration_file": cal, "wait_for_subscribers": 1}))
            assert listener.spin_until(lambda: pub_w.get_subscription_count() > 0 and pub_j.get_subscription_count() > 0
                                       and listener.publishers("/ft_sensor/compensated") > 0, 20)
            for k in range(n):
                t = 10**9 + k * 10**6
                w = WrenchStamped()
                w.header.stamp.sec, w.header.stamp.nanosec = divmod(t, 10**9)
                w.header.frame_id = "tool" if k == 100 else "ft_sensor"
                # a varying load, so that only a held output repeats the tick before
                w.wrench.force.z = float("nan") if k == 80 else -6.4 + 0.01 * k
                js = JointState()
                js.header.stamp = w.header.stamp
                js.name = [f"joint_{i}" for i in range(1, 7) if not (k == 120 and i == 3)]
                js.position, js.velocity, js.effort = ([0.3] * len(js.name), [0.0] * len(js.name),
                                                       [0.0] * len(js.name))
                pub_w.publish(w)
                pub_j.publish(js)
                listener.loop.spin_once(0.002)
            listener.spin_until(lambda: len(listener.got["/ft_sensor/compensated"]) >= n, 20)
            log = (tmp_path / "logs" / "ft_filter.log").read_text()
    finally:
        listener.close()
    out = [deserialize_message(c, WrenchStamped) for c in listener.got["/ft_sensor/compensated"]]
    assert len(out) == n, len(out)  # every tick answered, the bad ones with the last good output
    values = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for m in out])
    assert np.all(np.isfinite(values))
    assert np.array_equal(values[80], values[79]) and np.array_equal(values[100], values[99])
    assert np.array_equal(values[120], values[119]), "a joint_states without joint_3: held"
    assert not np.any(np.all(values[1:] == values[:-1], axis=1)[np.r_[1:79, 81:99, 101:119, 121:n - 1]]), \
        "every other tick moves with the load"
    assert "rejected sample stamped 1080000000 ns" in log and "not 6 finite numbers" in log, log

"""Fixed-layout CDR helpers (lfd_nodes.bag.cdr_fast) against rclpy's own serializer."""
import math

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from lfd_nodes.bag.cdr import _joint_state_layout
from lfd_nodes.bag.cdr_fast import (JointStateView, clock_template, joint_state_template, wrench_template,
                                    wrench_view)
from lfd_nodes.bag.errors import CdrDecodeError

NAMES = [f"joint_{i}" for i in range(1, 7)]


def _js(stamp_ns, pos, vel, eff, names=NAMES, frame="base_link"):
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    m.header.frame_id = frame
    m.name, m.position, m.velocity, m.effort = list(names), list(pos), list(vel), list(eff)
    return m


def _same_but_padding(ours: bytes, theirs: bytes):
    """Equal to rclpy's bytes except where rclpy left alignment padding unset, which we zero."""
    assert len(ours) == len(theirs)
    differ = [i for i in range(len(ours)) if ours[i] != theirs[i]]
    assert all(ours[i] == 0 for i in differ), differ


def test_template_gives_rclpys_layout_values_and_zeroed_padding():
    rng = np.random.default_rng(0)
    nan = [math.nan] * 6
    proto = serialize_message(_js(1, nan, [0.0] * 6, nan))
    t = joint_state_template(proto)
    for k in range(50):
        stamp = 10**9 + k * 1_000_003 + int(rng.integers(0, 10**9)) * 10**9
        v = rng.normal(size=6).tolist()
        ours = t.fill(stamp, velocity=v)
        _same_but_padding(ours, serialize_message(_js(stamp, nan, v, nan)))
        back = deserialize_message(ours, JointState)
        assert back.velocity.tolist() == v and list(back.name) == NAMES
        assert back.header.stamp.sec * 10**9 + back.header.stamp.nanosec == stamp
    w = WrenchStamped()
    w.header.frame_id = "ft_sensor_base_aligned"
    t = wrench_template(serialize_message(w))
    vals = rng.normal(size=6).tolist()
    w.header.stamp.sec, w.header.stamp.nanosec = 3, 7
    f, tq = w.wrench.force, w.wrench.torque
    f.x, f.y, f.z, tq.x, tq.y, tq.z = vals
    _same_but_padding(t.fill(3 * 10**9 + 7, wrench=vals), serialize_message(w))


def test_templates_from_different_prototypes_give_identical_bytes():
    """Lockstep determinism: the padding rclpy leaves unset must not reach the payloads."""
    nan = [math.nan] * 6
    a = bytearray(serialize_message(_js(1, nan, [0.0] * 6, nan)))
    b = bytearray(a)
    t_a = joint_state_template(bytes(a))
    view = JointStateView()
    _, _, _, fields, spans, _ = _joint_state_layout(bytes(a), record_spans=True)
    kept = set(range(12)) | {i for s, e in spans for i in range(s, e)} | {i for off, n in fields for i in range(off, off + 8 * n)}
    for i in range(len(b)):  # garbage wherever the template keeps no bytes
        if i not in kept:
            b[i] = 0xA5
    t_b = joint_state_template(bytes(b))
    v = [0.5, -1.0, 2.0, 0.0, 3.5, -0.25]
    assert t_a.fill(5, velocity=v) == t_b.fill(5, velocity=v)
    assert view.read(t_b.fill(5, velocity=v))[4].tolist() == v


def test_joint_state_view_reads_what_rclpy_wrote_and_follows_layout_changes():
    view = JointStateView()
    rng = np.random.default_rng(1)
    cases = [(NAMES, 6, 6, 6, "base_link"), (NAMES, 6, 6, 6, "base_link"), (NAMES[::-1], 6, 6, 6, "base_link"),
             (NAMES, 6, 0, 6, "base_link"), (NAMES, 6, 6, 0, "other"), (NAMES[:3], 3, 3, 3, "base_link")]
    for names, npos, nvel, neff, frame in cases:
        pos, vel, eff = rng.normal(size=npos), rng.normal(size=nvel), rng.normal(size=neff)
        msg = _js(123_456_789_012, pos, vel, eff, names, frame)
        cdr = serialize_message(msg)
        if nvel == 0 or neff == 0:
            continue  # rclpy pads an empty float64[] non-standardly (DESIGN.md §7): not a layout we send
        stamp, got_frame, got_names, p, v, e = view.read(cdr)
        assert (stamp, got_frame, list(got_names)) == (123_456_789_012, frame, list(names))
        np.testing.assert_array_equal(p, pos)
        np.testing.assert_array_equal(v, vel)
        np.testing.assert_array_equal(e, eff)
        back = deserialize_message(cdr, JointState)
        np.testing.assert_array_equal(back.position, p)


def test_wrench_view_reads_any_frame_and_refuses_a_truncated_payload():
    for frame in ("ft_sensor", "ft_sensor_base_aligned", "x", "ft_sensor"):
        w = WrenchStamped()
        w.header.frame_id = frame
        w.header.stamp.sec, w.header.stamp.nanosec = 5, 9
        w.wrench.force.x, w.wrench.torque.z = 1.5, -2.25
        stamp, got_frame, vals = wrench_view(serialize_message(w))
        assert (stamp, got_frame, vals) == (5 * 10**9 + 9, frame, (1.5, 0.0, 0.0, 0.0, 0.0, -2.25))
    with pytest.raises(CdrDecodeError):
        wrench_view(serialize_message(w)[:30])


def test_clock_template_is_what_rclpy_serializes():
    t = clock_template(serialize_message(Clock()))
    for stamp_ns in (10**9, 10**9 + 1, 123 * 10**9 + 999_999_999):
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(stamp_ns, 10**9)
        ours = t.fill(stamp_ns)
        assert ours == serialize_message(c)
        back = deserialize_message(ours, Clock)
        assert (back.clock.sec, back.clock.nanosec) == divmod(stamp_ns, 10**9)
    with pytest.raises(CdrDecodeError):
        clock_template(serialize_message(Clock()) + b"\0\0\0\0")

"""Fixed-layout CDR for the nodes' per-tick messages, without rclpy's message
objects (DESIGN.md §7: keep per-message work small).

A node's per-tick input and output have the same layout every tick (same
frame_id, same joint names, same array lengths); only the stamp and the
numbers change. rclpy converts each message to and from a Python object
(~20-40 µs per JointState here); these helpers read and write the numbers
in place:

- :class:`Template` (:func:`joint_state_template`, :func:`wrench_template`,
  :func:`clock_template`):
  from one payload serialized by rclpy (its layout, encapsulation options
  included; alignment padding zeroed), write the stamp and the float64
  fields of each later message into a copy;
- :class:`JointStateView` / :func:`wrench_view`: read stamp, frame_id,
  names and arrays of a raw payload, the layout cached per distinct prefix
  (the bytes up to the first array, which hold frame_id and names).

Layouts are decoded by :mod:`lfd_nodes.bag.cdr` (the standard rules); a
payload whose layout differs from the cached one is decoded afresh, so a
message with other names or lengths is read correctly, never misread.
Pure Python and numpy: no ROS imports.
"""
from __future__ import annotations

import struct

import numpy as np

from .cdr import _F64X6, _STAMP, _U32, _Cursor, _joint_state_layout, header_stamp_ns
from .errors import CdrDecodeError

_NS = 1_000_000_000

__all__ = ["Template", "clock_template", "joint_state_template", "wrench_template", "JointStateView", "wrench_view",
           "header_stamp_ns"]


class Template:
    """A payload to refill: ``fill(stamp_ns, {offset: values})`` → bytes.

    Parameters
    ----------
    payload : bytes
        One message serialized by rclpy (``rclpy.serialization.serialize_message``)
        with the frame_id, names and array lengths every later message has.
    fields : dict
        ``name -> (byte offset, count)`` of the float64 runs to refill.
    structure : sequence of (start, end)
        Byte ranges holding counts and strings (kept); every byte outside
        them, the first 12 (encapsulation, stamp) and ``fields`` is zeroed.
    """

    def __init__(self, payload: bytes, fields: dict, structure=()):
        buf = bytearray(payload)
        # rclpy's serializer leaves the CDR alignment padding uninitialised (the
        # bytes differed between processes): zero every byte that is neither
        # structure (encapsulation, stamp, counts, strings) nor a float64 run,
        # so the payload is the same in every run (the lockstep determinism test).
        keep = bytearray(len(buf))
        for a, b in [(0, 12), *structure, *((off, off + 8 * n) for off, n in fields.values())]:
            keep[a:b] = b"\x01" * (b - a)
        for i, k in enumerate(keep):
            if not k:
                buf[i] = 0
        self._buf = buf
        self.fields = dict(fields)
        self._packers = {name: (off, struct.Struct(f"<{n}d")) for name, (off, n) in fields.items()}

    def fill(self, stamp_ns: int, **values) -> bytes:
        """The payload with this stamp and these float64 runs (others keep the template's)."""
        buf = self._buf
        _STAMP.pack_into(buf, 4, stamp_ns // _NS, stamp_ns % _NS)
        for name, v in values.items():
            off, packer = self._packers[name]
            packer.pack_into(buf, off, *v)
        return bytes(buf)


def joint_state_template(payload: bytes) -> Template:
    """A :class:`Template` of a JointState payload; fields ``position``, ``velocity``, ``effort``."""
    _, _, _, fields, spans, _ = _joint_state_layout(payload, record_spans=True)
    return Template(payload, dict(zip(("position", "velocity", "effort"), fields)), spans)


def clock_template(payload: bytes) -> Template:
    """A :class:`Template` of a ``rosgraph_msgs/Clock`` payload (encapsulation and the stamp: no
    other field)."""
    if len(payload) != 12:
        raise CdrDecodeError(f"a rosgraph_msgs/Clock payload has 12 bytes, got {len(payload)}")
    return Template(payload, {})


def wrench_template(payload: bytes) -> Template:
    """A :class:`Template` of a WrenchStamped payload; field ``wrench`` (force xyz, torque xyz)."""
    cur = _Cursor(payload, "geometry_msgs/msg/WrenchStamped", record_spans=True)
    cur.header()
    cur.align(8)
    offset = cur.pos
    cur.f64s(_F64X6, "wrench")
    cur.finish()
    return Template(payload, {"wrench": (offset, 6)}, cur.spans)


class JointStateView:
    """Read raw ``sensor_msgs/JointState`` payloads: ``read(cdr)`` →
    ``(stamp_ns, frame_id, names, position, velocity, effort)``, arrays as
    float64 numpy copies. The layout is decoded once and reused while every
    structural byte (frame_id, names, counts) is the same as the cached one."""

    def __init__(self):
        self._layout = None

    def read(self, cdr: bytes):
        layout = self._layout
        if layout is None or len(cdr) != layout[0] or \
                b"".join([cdr[a:b] for a, b in layout[1]]) != layout[2]:
            _, frame_id, names, fields, spans, _ = _joint_state_layout(cdr, record_spans=True)
            spans = tuple(spans)
            layout = self._layout = (len(cdr), spans, b"".join([cdr[a:b] for a, b in spans]),
                                     frame_id, tuple(names), tuple(fields))
        _, _, _, frame_id, names, fields = layout
        sec, nsec = _STAMP.unpack_from(cdr, 4)
        arrays = [np.frombuffer(cdr, "<f8", count, start).copy() for start, count in fields]
        return (sec * _NS + nsec, frame_id, names, *arrays)


_WRENCH_CACHE: dict = {}


def wrench_view(cdr: bytes):
    """Read a raw ``geometry_msgs/WrenchStamped``: ``(stamp_ns, frame_id, (fx, fy, fz, tx, ty, tz))``."""
    if len(cdr) < 16:
        raise CdrDecodeError(f"WrenchStamped CDR payload of {len(cdr)} bytes is too short")
    (n,) = _U32.unpack_from(cdr, 12)
    key = (len(cdr), bytes(cdr[16:16 + n]))  # the whole frame_id: never misread
    layout = _WRENCH_CACHE.get(key)
    if layout is None:
        cur = _Cursor(cdr, "geometry_msgs/msg/WrenchStamped")
        cur.stamp()
        frame_id = cur.string("header.frame_id")
        cur.align(8)
        offset = cur.pos
        cur.f64s(_F64X6, "wrench")
        cur.finish()
        if len(_WRENCH_CACHE) > 64:
            _WRENCH_CACHE.clear()
        layout = _WRENCH_CACHE[key] = (frame_id, offset)
    frame_id, offset = layout
    sec, nsec = _STAMP.unpack_from(cdr, 4)
    return sec * _NS + nsec, frame_id, _F64X6.unpack_from(cdr, offset)

"""Bag tools: ``info``, ``check`` and ``recover`` (``python -m lfd_nodes.bag ...``).

Exit codes
----------
info
    0 listed; 1 the file cannot be read as a bag.
check
    0 no problem; 2 problems found (the first is named with its byte offset
    and record); 1 the file cannot be read at all.
recover
    0 nothing was lost (every byte of the input belonged to a complete
    record, or the input was already complete); 3 something was lost (an
    incomplete trailing record, a corrupt record and everything after it);
    1 nothing could be recovered (not an MCAP file, or no message survived).
    The output, when written, is a complete indexed bag.
"""

import argparse
import json
import os
import sys
import zlib
from pathlib import Path
from typing import NamedTuple


from . import records as rec
from .cdr import validate_cdr
from .errors import BagCorruptError, BagError, BagReadError, BagTruncatedError, BagUsageError, CdrDecodeError
from .metadata import RECORD_NAME, RECOVERY_RECORD, recovery_bytes_lost
from .reader import Bag, open_bag
from .writer import BagWriter

EXIT_OK, EXIT_FAIL, EXIT_PROBLEMS, EXIT_LOST = 0, 1, 2, 3
#: Chunk size of recovered bags: the mcap C++ writer's default, which rosbag2 uses.
RECOVER_CHUNK_SIZE = 768 * 1024
_FAST_TYPES = {
    "geometry_msgs/msg/WrenchStamped", "sensor_msgs/msg/JointState", "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PointStamped", "geometry_msgs/msg/Vector3Stamped", "std_msgs/msg/String", "rosgraph_msgs/msg/Clock",
}


def _read(path):
    try:
        return Path(path).read_bytes()
    except OSError as exc:
        raise BagReadError(f"cannot read bag {path}: {exc.strerror or exc}") from exc


# ----------------------------------------------------------------------------- info


def bag_info(path):
    """Facts about a bag as a dict: topics (type, count, rate), duration, metadata.

    An unfinished file is stream-read; ``complete`` is then False.
    """
    try:
        bag = open_bag(path)
    except BagTruncatedError:
        bag = open_bag(path, allow_truncated=True)
    topics, damaged = {}, None
    for name, info in bag.topics.items():
        try:
            times, _ = bag.payloads(name)
        except BagCorruptError as exc:   # a damaged chunk: the summary's count, no rate; `check` names it
            damaged = damaged or str(exc)
            topics[name] = {"type": info.msg_type, "count": info.count, "rate_hz": None,
                            "offered_qos": info.offered_qos}
            continue
        span = (int(times.max()) - int(times.min())) / 1e9 if len(times) > 1 else 0.0
        topics[name] = {
            "type": info.msg_type,
            "count": len(times),
            "rate_hz": (len(times) - 1) / span if span > 0 else 0.0,
            "offered_qos": info.offered_qos,
        }
    return {
        "path": bag.path,
        "size_bytes": os.path.getsize(path),
        "profile": bag.header.profile,
        "library": bag.header.library,
        "complete": bag.complete,
        "truncated_at": bag.truncated_at,
        "messages": bag.message_count,
        "start_ns": bag.start_ns,
        "end_ns": bag.end_ns,
        "duration_s": (bag.end_ns - bag.start_ns) / 1e9,
        "topics": topics,
        "metadata": bag.metadata,
        "damaged": damaged,
    }


def _completeness(info) -> str:
    """The info's "Complete:" line: yes (and whether it was recovered, with the bytes lost), or why not."""
    if not info["complete"]:
        where = (f"stopped at byte {info['truncated_at']}" if info["truncated_at"] is not None
                 else "every record is whole but the summary is missing")
        return f"NO — {where}; run `python -m lfd_nodes.bag recover`"
    lost = recovery_bytes_lost(info["metadata"])
    if lost is not None:
        return f"yes (written by recover: {lost} bytes of its source lost)"
    return "yes"


def format_info(info):
    """Human-readable lines for :func:`bag_info`'s dict."""
    lines = [
        f"Bag:        {info['path']} ({info['size_bytes'] / 1e6:.2f} MB, profile {info['profile']!r}, {info['library']})",
        f"Complete:   {_completeness(info)}",
        f"Duration:   {info['duration_s']:.3f} s  ({info['start_ns'] / 1e9:.3f} .. {info['end_ns'] / 1e9:.3f} s)",
        f"Messages:   {info['messages']}",
        "Topics:",
    ]
    if info.get("damaged"):
        lines.insert(-1, f"Damaged:    {info['damaged']}; the counts below are the summary's "
                         "(`python -m lfd_nodes.bag check` / `recover`)")
    width = max([len(t) for t in info["topics"]] + [5])
    for name, t in info["topics"].items():
        rate = "-" if t["rate_hz"] is None else f"{t['rate_hz']:.1f}"
        lines.append(f"  {name:<{width}}  {t['type']:<34} {t['count']:>9} msgs  {rate:>9} Hz")
    demo = info["metadata"].get(RECORD_NAME)
    if demo is not None:
        lines.append(f"Metadata {RECORD_NAME}:")
        lines += [f"  {key}: {value}" for key, value in demo.items()]
    others = [name for name in info["metadata"] if name != RECORD_NAME]
    if others:
        lines.append(f"Other metadata: {', '.join(others)}")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- check


class Problem(NamedTuple):
    """One thing wrong with a bag: where (byte offset, record) and what."""

    offset: int
    record: str
    message: str

    def __str__(self):
        return f"byte {self.offset}, {self.record}: {self.message}"


def check_bag(path, *, cdr=True, max_problems=50):
    """Validate a bag's structure, CRCs, indexes and (optionally) CDR payload sizes.

    Parameters
    ----------
    path : str or path-like
    cdr : bool
        Also decode every message of the types we log with the standard CDR
        rules (:func:`lfd_nodes.bag.cdr.validate_cdr`), reporting the first
        failure per topic.
    max_problems : int
        Stop collecting after this many.

    Returns
    -------
    list of Problem
        Empty when the bag is valid; in file order otherwise.
    """
    return _Checker(str(path), _read(path), cdr, max_problems).run()


class _Enough(Exception):
    """max_problems reached."""


class _Checker:
    def __init__(self, path, buf, cdr, max_problems):
        self.path, self.buf, self.cdr, self.max = path, buf, cdr, max_problems
        self.problems = []
        self.schemas, self.channels = {}, {}
        self.counts = {}
        self.times = [None, None]
        self.chunks = {}
        self.metadata = {}
        self.cdr_failed = set()
        self.data_end = None
        self.message_count = 0

    def problem(self, offset, record, message):
        self.problems.append(Problem(offset, record, message))
        if len(self.problems) >= self.max:
            raise _Enough

    def run(self):
        try:
            self._run()
        except _Enough:
            pass
        return self.problems

    def _run(self):
        buf = self.buf
        if bytes(buf[:8]) != rec.MAGIC:
            self.problem(0, "magic", f"not an MCAP file (first bytes {bytes(buf[:8]).hex()})")
            return
        offset = 8
        previous_chunk = None
        try:
            for offset, opcode, body, end in rec.iter_records(buf, 8, len(buf), self.path):
                name = rec.opcode_name(opcode)
                if offset == 8 and opcode != rec.HEADER:
                    self.problem(offset, name, "the first record is not a Header")
                if opcode == rec.MESSAGE:
                    self._message(buf, body, end, offset, name)
                    continue
                try:
                    record = rec.parse_record(opcode, buf, body, end, self.path, offset)
                except BagCorruptError as exc:
                    self.problem(offset, name, str(exc).split(": ", 1)[-1])
                    continue
                if opcode == rec.CHUNK:
                    previous_chunk = self._chunk(record, offset, end)
                elif opcode == rec.MESSAGE_INDEX:
                    self._message_index(record, offset, previous_chunk)
                elif opcode in (rec.SCHEMA, rec.CHANNEL):
                    self._definition(opcode, record, offset)
                elif opcode == rec.METADATA:
                    self.metadata[offset] = (record.name, end - offset)
                elif opcode == rec.ATTACHMENT:
                    crc = zlib.crc32(buf[body:record.crc_end])
                    if record.crc and crc != record.crc:
                        self.problem(offset, name, f"attachment {record.name!r} has CRC 0x{crc:08x}, its record says 0x{record.crc:08x}")
                elif opcode == rec.DATA_END:
                    self.data_end = offset
                    if record.data_section_crc:
                        crc = zlib.crc32(buf[:offset])
                        if crc != record.data_section_crc:
                            self.problem(offset, name, f"data section (bytes 0..{offset}) has CRC 0x{crc:08x}, DataEnd says 0x{record.data_section_crc:08x}: a byte in it changed")
                    break
                elif opcode in (rec.FOOTER, rec.STATISTICS, rec.CHUNK_INDEX, rec.METADATA_INDEX, rec.SUMMARY_OFFSET):
                    self.problem(offset, name, "summary record in the data section, before any DataEnd")
                    break
        except BagCorruptError as exc:
            self.problem(exc.offset if exc.offset is not None else offset, "record", str(exc).split(": ", 1)[-1] + "; run `python -m lfd_nodes.bag recover`")
            return
        if self.data_end is None:
            self.problem(len(buf), "DataEnd", "the file ends without DataEnd, summary and footer: the recording did not finish; run `python -m lfd_nodes.bag recover`")
            return
        self._summary()

    def _message(self, buf, body, end, offset, name):
        if end - body < 22:
            self.problem(offset, name, f"message body of {end - body} bytes, fewer than 22")
            return
        channel_id, _, log_time, _ = rec.MESSAGE_PREFIX.unpack_from(buf, body)
        self._count_message(channel_id, log_time, buf, body + 22, end, offset, name)

    def _count_message(self, channel_id, log_time, buf, start, end, offset, name):
        channel = self.channels.get(channel_id)
        if channel is None:
            self.problem(offset, name, f"message on channel {channel_id}, which no earlier Channel record defines")
            return
        self.message_count += 1
        self.counts[channel_id] = self.counts.get(channel_id, 0) + 1
        lo, hi = self.times
        self.times = [log_time if lo is None else min(lo, log_time), log_time if hi is None else max(hi, log_time)]
        if self.cdr and channel_id not in self.cdr_failed:
            schema = self.schemas.get(channel.schema_id)
            if schema is not None and schema.name in _FAST_TYPES:
                try:
                    validate_cdr(schema.name, buf[start:end])
                except CdrDecodeError as exc:
                    self.cdr_failed.add(channel_id)
                    self.problem(offset, name, f"message #{self.counts[channel_id]} on {channel.topic}: {exc} (further messages of this topic not reported)")

    def _definition(self, opcode, record, offset):
        table = self.schemas if opcode == rec.SCHEMA else self.channels
        kind = rec.opcode_name(opcode)
        if record.id in table and table[record.id] != record:
            self.problem(offset, kind, f"{kind.lower()} id {record.id} redefined differently")
        if opcode == rec.CHANNEL and record.schema_id and record.schema_id not in self.schemas:
            self.problem(offset, kind, f"channel {record.id} ({record.topic}) refers to schema {record.schema_id}, not defined before it")
        if opcode == rec.CHANNEL and record.message_encoding != "cdr":
            self.problem(offset, kind, f"channel {record.topic} has message encoding {record.message_encoding!r}, not 'cdr'")
        if opcode == rec.SCHEMA and record.encoding != "ros2msg":
            self.problem(offset, kind, f"schema {record.name} has encoding {record.encoding!r}, not 'ros2msg'")
        table[record.id] = record

    def _chunk(self, chunk, offset, end):
        try:
            data = rec.chunk_records(self.buf, chunk, self.path, offset)
        except BagCorruptError as exc:
            self.problem(offset, "Chunk", str(exc).split(": ", 1)[-1])
            self.chunks[offset] = (end - offset, chunk, {})
            return None
        message_offsets = {}
        try:
            for inner, opcode, body, body_end in rec.iter_records(data, 0, len(data), self.path, in_chunk=offset):
                if opcode == rec.MESSAGE:
                    if body_end - body < 22:
                        self.problem(offset, "Chunk", f"message at chunk byte {inner} has a {body_end - body}-byte body")
                        continue
                    channel_id, _, log_time, _ = rec.MESSAGE_PREFIX.unpack_from(data, body)
                    if not chunk.message_start_time <= log_time <= chunk.message_end_time:
                        self.problem(offset, "Chunk", f"message at chunk byte {inner} has log time {log_time} outside the chunk's {chunk.message_start_time}..{chunk.message_end_time}")
                    message_offsets[inner] = (channel_id, log_time)
                    self._count_message(channel_id, log_time, data, body + 22, body_end, offset, "Chunk")
                elif opcode in (rec.SCHEMA, rec.CHANNEL):
                    record = rec.parse_record(opcode, data, body, body_end, self.path, offset)
                    self._definition(opcode, record, offset)
        except BagCorruptError as exc:
            self.problem(offset, "Chunk", str(exc).split(": ", 1)[-1])
        self.chunks[offset] = (end - offset, chunk, message_offsets)
        return offset

    def _message_index(self, index, offset, chunk_offset):
        if chunk_offset is None:
            self.problem(offset, "MessageIndex", "no valid Chunk before this message index")
            return
        messages = self.chunks[chunk_offset][2]
        for log_time, inner in index.entries:
            found = messages.get(inner)
            if found is None or found != (index.channel_id, log_time):
                self.problem(offset, "MessageIndex", f"entry (time {log_time}, chunk byte {inner}) for channel {index.channel_id} does not point to such a message in the chunk at byte {chunk_offset}")
                return

    def _summary(self):
        buf, path = self.buf, self.path
        try:
            footer_offset, footer = rec.read_footer(buf, path)
        except BagCorruptError as exc:
            self.problem(exc.offset or len(buf), "Footer", str(exc).split(": ", 1)[-1] + "; run `python -m lfd_nodes.bag recover`")
            return
        start = footer.summary_start
        if start == 0:
            return
        if not (self.data_end or 0) < start <= footer_offset:
            self.problem(footer_offset, "Footer", f"summary_start {start} is not between DataEnd ({self.data_end}) and the Footer")
            return
        if footer.summary_crc:
            crc = zlib.crc32(buf[start:footer_offset + 25])
            if crc != footer.summary_crc:
                self.problem(footer_offset, "Footer", f"summary section (bytes {start}..{footer_offset}) has CRC 0x{crc:08x}, the Footer says 0x{footer.summary_crc:08x}")
        groups = {}
        statistics = None
        try:
            for offset, opcode, body, end in rec.iter_records(buf, start, footer_offset, path, in_chunk=start):
                try:
                    record = rec.parse_record(opcode, buf, body, end, path, offset)
                except BagCorruptError as exc:
                    self.problem(offset, rec.opcode_name(opcode), str(exc).split(": ", 1)[-1])
                    continue
                groups.setdefault(opcode, []).append((offset, end))
                name = rec.opcode_name(opcode)
                if opcode == rec.SCHEMA and self.schemas.get(record.id) != record:
                    self.problem(offset, name, f"summary schema {record.id} ({record.name}) differs from the data section's")
                elif opcode == rec.CHANNEL and self.channels.get(record.id) != record:
                    self.problem(offset, name, f"summary channel {record.id} ({record.topic}) differs from the data section's")
                elif opcode == rec.STATISTICS:
                    statistics = (offset, record)
                elif opcode == rec.CHUNK_INDEX:
                    self._chunk_index(record, offset)
                elif opcode == rec.METADATA_INDEX:
                    found = self.metadata.get(record.offset)
                    if found is None or found[0] != record.name or (record.length and record.length != found[1]):
                        self.problem(offset, name, f"metadata index {record.name!r} points to byte {record.offset}, where there is no Metadata record of that name and length {record.length}")
                elif opcode == rec.SUMMARY_OFFSET:
                    self._summary_offset(record, offset, start, footer_offset)
        except BagCorruptError as exc:
            self.problem(exc.offset or start, "summary", str(exc).split(": ", 1)[-1])
        if statistics is not None:
            self._statistics(*statistics)

    def _chunk_index(self, index, offset):
        found = self.chunks.get(index.chunk_start_offset)
        if found is None:
            self.problem(offset, "ChunkIndex", f"points to byte {index.chunk_start_offset}, where there is no Chunk record")
            return
        length, chunk, _ = found
        if (index.chunk_length, index.message_start_time, index.message_end_time, index.compression, index.uncompressed_size) != (
            length, chunk.message_start_time, chunk.message_end_time, chunk.compression, chunk.uncompressed_size
        ):
            self.problem(offset, "ChunkIndex", f"for the chunk at byte {index.chunk_start_offset} states length/times/compression/size "
                         f"{index.chunk_length}/{index.message_start_time}..{index.message_end_time}/{index.compression!r}/{index.uncompressed_size}, "
                         f"the chunk has {length}/{chunk.message_start_time}..{chunk.message_end_time}/{chunk.compression!r}/{chunk.uncompressed_size}")
        for channel_id, index_offset in index.message_index_offsets.items():
            if index_offset + 11 > len(self.buf) or self.buf[index_offset] != rec.MESSAGE_INDEX or (
                rec.RECORD_PREFIX.unpack_from(self.buf, index_offset)[1] < 6) or int.from_bytes(self.buf[index_offset + 9:index_offset + 11], "little") != channel_id:
                self.problem(offset, "ChunkIndex", f"message index offset {index_offset} for channel {channel_id} does not point to that channel's MessageIndex")
                return

    def _summary_offset(self, record, offset, start, footer_offset):
        group_end = record.group_start + record.group_length
        if not start <= record.group_start <= group_end <= footer_offset:
            self.problem(offset, "SummaryOffset", f"group of {rec.opcode_name(record.group_opcode)} at bytes {record.group_start}..{group_end} is outside the summary section")
            return
        for inner, opcode, _, _ in rec.iter_records(self.buf, record.group_start, group_end, self.path, in_chunk=start):
            if opcode != record.group_opcode:
                self.problem(offset, "SummaryOffset", f"group of {rec.opcode_name(record.group_opcode)} contains {rec.opcode_name(opcode)} at byte {inner}")
                return

    def _statistics(self, offset, stats):
        expected = (self.message_count, len(self.schemas), len(self.channels), len(self.metadata))
        stated = (stats.message_count, stats.schema_count, stats.channel_count, stats.metadata_count)
        if stated != expected:
            self.problem(offset, "Statistics", f"states messages/schemas/channels/metadata {stated}, the data section has {expected}")
        counts = {cid: n for cid, n in stats.channel_message_counts.items() if n}
        if counts != {cid: n for cid, n in self.counts.items() if n}:
            self.problem(offset, "Statistics", f"per-channel message counts {counts} differ from the data section's {self.counts}")
        if self.message_count and (stats.message_start_time, stats.message_end_time) != tuple(self.times):
            self.problem(offset, "Statistics", f"message times {stats.message_start_time}..{stats.message_end_time} differ from the data section's {self.times[0]}..{self.times[1]}")


# ----------------------------------------------------------------------------- recover


class RecoverResult(NamedTuple):
    """What ``recover`` did."""

    exit_code: int
    output: str
    messages: int
    topics: dict
    input_complete: bool
    bytes_lost: int
    reason: str


def default_output(path):
    """``demo_000.mcap`` -> ``demo_000.recovered.mcap`` beside it."""
    path = Path(path)
    return str(path.with_name(path.stem + ".recovered" + (path.suffix or ".mcap")))


def recover_bag(src, dst=None, *, force=False):
    """Rewrite every complete record of a (possibly truncated) bag into a complete indexed bag.

    Nothing recorded is lost by it: an output that is the input (also through a
    link) is refused, an existing output is refused unless ``force``, and the
    output is written beside itself under a temporary name and renamed into
    place only when complete.

    Parameters
    ----------
    src : str or path-like
    dst : str or path-like, optional
        Output; default :func:`default_output`. Must differ from ``src``.
    force : bool
        Replace an existing ``dst``.

    Returns
    -------
    RecoverResult
        ``exit_code`` 0 nothing lost, 3 something lost, 1 nothing recovered.
    """
    src = str(src)
    dst = str(dst) if dst is not None else default_output(src)
    if os.path.abspath(dst) == os.path.abspath(src) or (
            os.path.exists(dst) and os.path.exists(src) and os.path.samefile(dst, src)):
        raise BagUsageError(f"recover: output {dst} is the input {src}; write to another file")
    if os.path.isdir(dst):
        # (--force cannot replace a folder: os.replace failed with a traceback)
        raise BagUsageError(f"recover: output {dst} is a folder; name the output file, e.g. "
                            f"{os.path.join(dst, os.path.basename(default_output(src)))}")
    if os.path.exists(dst) and not force:
        raise BagUsageError(f"recover: output {dst} already exists ({os.path.getsize(dst)} bytes); "
                            "choose another name, or pass --force to replace it")
    buf = _read(src)
    try:
        bag = Bag(src, buf, stream=True)
    except BagCorruptError as exc:
        return RecoverResult(EXIT_FAIL, "", 0, {}, False, len(buf), str(exc))
    try:
        rec.read_footer(buf, src)
        has_footer = True
    except BagCorruptError:
        has_footer = False
    skipped = bag.skipped_chunks
    input_complete = bag.truncated_at is None and has_footer and not skipped
    lost = (len(buf) - bag.truncated_at if bag.truncated_at is not None else 0) + sum(n for _, n, _ in skipped)
    reason = bag.stop_reason or ("the input was complete" if input_complete else "every data record was complete; the summary was rebuilt")
    if skipped:
        reason = (f"{len(skipped)} chunk(s) stepped over, their messages lost ("
                  + "; ".join(f"{n} bytes at byte {o}: {why}" for o, n, why in skipped[:3])
                  + (f"; and {len(skipped) - 3} more" if len(skipped) > 3 else "") + "); " + reason)
    channel_map = {}
    partial = f"{dst}.partial-{os.getpid()}"
    try:
        topics = _rewrite(bag, partial, channel_map, src, buf, lost, input_complete, reason)
        os.replace(partial, dst)
    finally:
        if os.path.exists(partial):
            os.unlink(partial)
    messages = len(bag._channel)
    if lost and messages == 0:
        code = EXIT_FAIL
    elif lost:
        code = EXIT_LOST
    else:
        code = EXIT_OK
    return RecoverResult(code, dst, messages, topics, input_complete, lost, reason)


def _rewrite(bag, dst, channel_map, src, buf, lost, input_complete, reason):
    """:func:`recover_bag`'s copy of every complete record into the new bag ``dst``; its topic counts."""
    with BagWriter(dst, chunk_size=RECOVER_CHUNK_SIZE, flush_period_ns=2**62) as out:
        for cid, channel in sorted(bag.channels.items()):
            schema = bag.schemas.get(channel.schema_id)
            channel_map[cid] = out.add_channel(
                channel.topic, schema.name if schema else "", schema.data if schema else b"", channel.metadata,
                schema_encoding=schema.encoding if schema else "", message_encoding=channel.message_encoding,
            )
        for i in range(len(bag._channel)):
            data = bag._buffers[bag._buf_id[i]]
            start = bag._start[i]
            channel_id, sequence, log_time, publish_time = rec.MESSAGE_PREFIX.unpack_from(data, start - 22)
            out.write(channel_map[channel_id], log_time, bytes(data[start:bag._end[i]]), publish_time, sequence)
        for name, values in bag.metadata_records:
            out.write_metadata(name, values)
        out.write_metadata(RECOVERY_RECORD, {
            "source": src, "source_bytes": str(len(buf)), "bytes_lost": str(lost),
            "messages": str(len(bag._channel)), "input_complete": json.dumps(input_complete), "reason": reason,
        })
        topics = out.message_counts
    return topics


# ----------------------------------------------------------------------------- command line


def _cmd_info(args):
    code = EXIT_OK
    for path in args.paths:
        try:
            info = bag_info(path)
        except BagError as exc:
            print(f"error: {exc}", file=sys.stderr)
            code = EXIT_FAIL
            continue
        print(json.dumps(info, indent=2, default=str) if args.json else format_info(info))
    return code


def _cmd_check(args):
    code = EXIT_OK
    for path in args.paths:
        try:
            problems = check_bag(path, cdr=not args.no_cdr)
        except BagError as exc:
            print(f"{path}: error: {exc}", file=sys.stderr)
            code = max(code, EXIT_FAIL)
            continue
        if not problems:
            print(f"{path}: OK")
            continue
        code = EXIT_PROBLEMS
        print(f"{path}: INVALID at {problems[0]}")
        for problem in problems[1:]:
            print(f"  also at {problem}")
    return code


def _cmd_recover(args):
    try:
        result = recover_bag(args.input, args.output, force=args.force)
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_FAIL
    if not result.output:
        print(f"{args.input}: nothing recovered: {result.reason}", file=sys.stderr)
        return result.exit_code
    verdict = {EXIT_OK: "nothing lost", EXIT_LOST: f"{result.bytes_lost} bytes lost", EXIT_FAIL: "no message recovered"}[result.exit_code]
    print(f"{args.input} -> {result.output}: {result.messages} messages, {verdict} ({result.reason})")
    for topic, count in result.topics.items():
        print(f"  {topic}: {count}")
    return result.exit_code


def main(argv=None):
    """``python -m lfd_nodes.bag {info,check,recover}``; returns the exit code."""
    parser = argparse.ArgumentParser(prog="python -m lfd_nodes.bag", description="Inspect, validate and recover lfd_nodes MCAP bags.")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("info", help="topics, types, counts, rates, duration and lfd_demo metadata")
    p.add_argument("paths", nargs="+")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(fn=_cmd_info)
    p = sub.add_parser("check", help="validate structure, CRCs, indexes and CDR sizes (exit 2 on a problem)")
    p.add_argument("paths", nargs="+")
    p.add_argument("--no-cdr", action="store_true", help="skip decoding message payloads")
    p.set_defaults(fn=_cmd_check)
    p = sub.add_parser("recover", help="rewrite a truncated or unfinished bag as a complete one (exit 0 nothing lost, 3 lost, 1 failed)")
    p.add_argument("input")
    p.add_argument("output", nargs="?", default=None, help="default: INPUT with .recovered before the extension")
    p.add_argument("--force", action="store_true", help="replace an existing output (never the input)")
    p.set_defaults(fn=_cmd_recover)
    args = parser.parse_args(argv)
    return args.fn(args)

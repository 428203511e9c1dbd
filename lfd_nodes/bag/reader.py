"""Reading our MCAP bags: topics, metadata, raw and decoded messages, and fast numeric paths.

``open_bag(path)`` reads a finished bag through its summary (the indexed
way, what ``ros2 bag`` does); a file without a footer raises
:class:`BagTruncatedError` telling the user to run ``recover``, unless
``allow_truncated=True`` asks for a stream read of every complete record.
Messages come in file order (the order the recorder received them).

``read_wrench`` and ``read_joint_states`` decode CDR with numpy
(:mod:`lfd_nodes.bag.cdr`) for the learner; ``decoded`` uses mcap_ros2's
decoder for anything else.
"""

import zlib
from array import array
from pathlib import Path
from typing import NamedTuple

import numpy as np

from . import records as rec
from .cdr import decode_joint_state_batch, decode_wrench_batch
from .errors import BagCorruptError, BagError, BagReadError, BagTruncatedError, BagUsageError, CdrDecodeError
from .qos import parse_offered_qos

WRENCH_TYPE = "geometry_msgs/msg/WrenchStamped"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"


class TopicInfo(NamedTuple):
    """One topic of a bag."""

    msg_type: str
    count: int
    offered_qos: list
    channel_id: int
    offered_qos_yaml: str
    type_hash: str


class BagMessage(NamedTuple):
    """One message: its topic, type, log time [ns] and CDR bytes (or decoded object)."""

    topic: str
    msg_type: str
    log_time_ns: int
    data: object


def recover_hint(path):
    """The sentence every truncation error ends with."""
    return f"run `python -m lfd_nodes.bag recover {path} OUT.mcap` to rewrite it as a complete bag"


class Bag:
    """An opened bag; build it with :func:`open_bag`.

    Attributes
    ----------
    path : str
    header : records.Header
        ``profile`` and ``library``.
    complete : bool
        True when the file has a footer and a summary was read.
    truncated_at : int or None
        In a stream read, the byte offset where reading stopped (None if the
        file was read to its end).
    stop_reason : str or None
        Why the stream read stopped there.

    Parameters
    ----------
    path : str
    buf : bytes
        The file's bytes.
    allow_truncated : bool
        Fall back to a stream read when the file has no footer.
    stream : bool
        Always stream-read, ignoring the summary.
    """

    def __init__(self, path, buf, *, allow_truncated=False, stream=False):
        self.path = str(path)
        self._buf = buf
        self.complete = False
        self.truncated_at = None
        self.stop_reason = None
        self.schemas = {}
        self.channels = {}
        self.statistics = None
        self.chunk_indexes = []
        self.metadata_indexes = []
        self._metadata_records = None
        self._scanned = False
        self._allow_truncated = allow_truncated
        # (offset, bytes, reason) of the chunks a stream read stepped over: only ``stream=True``
        # (recover) steps over a chunk whose payload fails its CRC or does not decompress, when
        # the record around it is whole, so one bad chunk costs its own messages, not the rest
        self.skipped_chunks = []
        self._skip_bad_chunks = stream
        self.header = self._read_header()
        self._data_end = len(buf)
        if stream:
            # Record by record from the start, ignoring any summary (what `recover` needs).
            self._scan(stream=True)
            return
        try:
            footer_offset, footer = rec.read_footer(buf, self.path)
        except BagTruncatedError as exc:
            if not allow_truncated:
                raise BagTruncatedError(f"{exc}; the bag is truncated or unfinished: {recover_hint(self.path)}", path=self.path, offset=exc.offset) from None
            self._scan(stream=True)
            return
        self.complete = True
        self._footer_offset = footer_offset
        if footer.summary_start:
            self._read_summary(footer_offset, footer)
        if not self.channels or self.statistics is None:
            # A summary without channels or statistics cannot answer `.topics`: scan.
            self._scan(stream=False)

    # ------------------------------------------------------------------ structure

    def _read_header(self):
        buf = self._buf
        if bytes(buf[:8]) != rec.MAGIC:
            raise BagCorruptError(f"{self.path}: not an MCAP file (first bytes {bytes(buf[:8]).hex()}, expected {rec.MAGIC.hex()})", path=self.path, offset=0)
        try:
            offset, opcode, start, end = next(rec.iter_records(buf, 8, len(buf), self.path))
        except StopIteration:
            raise BagTruncatedError(f"{self.path}: the file ends after the magic, before the Header record; nothing to read", path=self.path, offset=8) from None
        if opcode != rec.HEADER:
            raise BagCorruptError(f"{self.path}: the first record at byte 8 is {rec.opcode_name(opcode)}, expected Header", path=self.path, offset=8)
        self._first_record = end
        return rec.parse_record(opcode, buf, start, end, self.path, offset)

    def _read_summary(self, footer_offset, footer):
        buf, path = self._buf, self.path
        start = footer.summary_start
        if not 8 < start <= footer_offset:
            raise BagCorruptError(f"{path}: Footer at byte {footer_offset} has summary_start {start}, outside the file's records", path=path, offset=footer_offset)
        if footer.summary_crc:
            crc = zlib.crc32(buf[start:footer_offset + 1 + 8 + 16])
            if crc != footer.summary_crc:
                raise BagCorruptError(
                    f"{path}: the summary section (bytes {start}..{footer_offset}) has CRC 0x{crc:08x}, the Footer says 0x{footer.summary_crc:08x}",
                    path=path, offset=start)
        try:
            for offset, opcode, body, end in rec.iter_records(buf, start, footer_offset, path):
                record = rec.parse_record(opcode, buf, body, end, path, offset)
                if opcode == rec.SCHEMA:
                    self.schemas[record.id] = record
                elif opcode == rec.CHANNEL:
                    self.channels[record.id] = record
                elif opcode == rec.STATISTICS:
                    self.statistics = record
                elif opcode == rec.CHUNK_INDEX:
                    self.chunk_indexes.append(record)
                elif opcode == rec.METADATA_INDEX:
                    self.metadata_indexes.append(record)
        except BagTruncatedError as exc:
            raise BagCorruptError(f"{path}: summary section record at byte {exc.offset} runs into the Footer", path=path, offset=exc.offset) from None
        self._data_end = start
        self._check_channels()

    def _check_channels(self):
        for channel in self.channels.values():
            if channel.schema_id and channel.schema_id not in self.schemas:
                raise BagCorruptError(f"{self.path}: channel {channel.id} ({channel.topic}) refers to schema {channel.schema_id}, which the file does not define", path=self.path)

    def _scan(self, stream):
        """One pass over the data section: schemas, channels, metadata and message locations."""
        self._channel = array("H")
        self._log_time = array("Q")
        self._buf_id = array("H")
        self._start = array("Q")
        self._end = array("Q")
        self._buffers = [self._buf]
        metadata = []
        try:
            self._scan_records(self._buf, self._first_record, self._data_end, 0, None, metadata)
        except BagCorruptError as exc:
            if not stream:
                raise
            self.truncated_at = exc.offset
            self.stop_reason = str(exc)
        if stream or self.statistics is None:
            counts = np.bincount(np.frombuffer(self._channel, np.uint16), minlength=max(self.channels, default=0) + 1) if len(self._channel) else None
            times = np.frombuffer(self._log_time, np.uint64)
            self.statistics = rec.Statistics(
                len(self._channel), len(self.schemas), len(self.channels), 0, len(metadata), 0,
                int(times.min()) if len(times) else 0, int(times.max()) if len(times) else 0,
                {cid: int(counts[cid]) if counts is not None and cid < len(counts) else 0 for cid in self.channels},
            )
        if self._metadata_records is None and (stream or not self.metadata_indexes):
            self._metadata_records = metadata
        self._scanned = True

    def _scan_records(self, buf, start, end, buf_id, in_chunk, metadata):
        path = self.path
        unpack_message = rec.MESSAGE_PREFIX.unpack_from
        channel, log_time, ids, starts, ends = self._channel, self._log_time, self._buf_id, self._start, self._end
        for offset, opcode, body, body_end in rec.iter_records(buf, start, end, path, in_chunk=in_chunk):
            where = offset if in_chunk is None else in_chunk
            if opcode == rec.MESSAGE:
                if body_end - body < 22:
                    raise BagCorruptError(f"{path}: Message record at byte {where} has a {body_end - body}-byte body, fewer than 22", path=path, offset=where)
                channel_id, _, stamp, _ = unpack_message(buf, body)
                if channel_id not in self.channels:
                    raise BagCorruptError(f"{path}: Message record at byte {where} is on channel {channel_id}, which no earlier Channel record defines", path=path, offset=where)
                channel.append(channel_id)
                log_time.append(stamp)
                ids.append(buf_id)
                starts.append(body + 22)
                ends.append(body_end)
            elif opcode in (rec.SCHEMA, rec.CHANNEL, rec.METADATA, rec.CHUNK):
                record = rec.parse_record(opcode, buf, body, body_end, path, where)
                if opcode == rec.SCHEMA:
                    self.schemas[record.id] = record
                elif opcode == rec.CHANNEL:
                    if record.schema_id and record.schema_id not in self.schemas:
                        raise BagCorruptError(f"{path}: Channel record at byte {where} ({record.topic}) refers to schema {record.schema_id}, not defined before it", path=path, offset=where)
                    self.channels[record.id] = record
                elif opcode == rec.METADATA:
                    metadata.append(record)
                elif in_chunk is None:
                    try:
                        data = rec.chunk_records(buf, record, path, offset)
                    except BagCorruptError as exc:
                        if not self._skip_bad_chunks:
                            raise
                        self.skipped_chunks.append((offset, body_end - offset, str(exc)))
                        continue
                    self._buffers.append(data)
                    self._scan_records(data, 0, len(data), len(self._buffers) - 1, offset, metadata)
            elif opcode in (rec.DATA_END, rec.FOOTER) and in_chunk is None:
                self._data_end = offset
                return

    def _ensure_scanned(self):
        if not self._scanned:
            self._scan(stream=False)

    # ------------------------------------------------------------------ API

    @property
    def topics(self):
        """dict: topic name -> :class:`TopicInfo` (type, count, offered QoS, channel id)."""
        counts = self.statistics.channel_message_counts
        out = {}
        for cid, channel in sorted(self.channels.items()):
            schema = self.schemas.get(channel.schema_id)
            qos_text = channel.metadata.get("offered_qos_profiles", "")
            try:
                qos = parse_offered_qos(qos_text)
            except BagUsageError:
                qos = []  # a foreign bag's odd QoS text must not stop reading; replay re-parses strictly
            out[channel.topic] = TopicInfo(
                schema.name if schema else "", int(counts.get(cid, 0)), qos, cid, qos_text, channel.metadata.get("topic_type_hash", "")
            )
        return out

    @property
    def start_ns(self):
        """Log time of the first message [ns] (0 without messages)."""
        return int(self.statistics.message_start_time)

    @property
    def end_ns(self):
        """Log time of the last message [ns] (0 without messages)."""
        return int(self.statistics.message_end_time)

    @property
    def message_count(self):
        return int(self.statistics.message_count)

    @property
    def metadata_records(self):
        """list of (name, dict): every metadata record in file order."""
        if self._metadata_records is None:
            if self.metadata_indexes:
                found = []
                for index in self.metadata_indexes:
                    found.append(self._metadata_at(index))
                self._metadata_records = found
            else:
                self._ensure_scanned()
        return [(m.name, dict(m.metadata)) for m in self._metadata_records]

    def _metadata_at(self, index):
        buf, path = self._buf, self.path
        offset = index.offset
        if offset + 9 > len(buf):
            raise BagCorruptError(f"{path}: MetadataIndex {index.name!r} points to byte {offset}, past the end of the file", path=path, offset=offset)
        opcode, length = rec.RECORD_PREFIX.unpack_from(buf, offset)
        if opcode != rec.METADATA or offset + 9 + length > len(buf) or (index.length and index.length != 9 + length):
            raise BagCorruptError(
                f"{path}: MetadataIndex {index.name!r} points to byte {offset}, where there is {rec.opcode_name(opcode)} of length {length}, not its Metadata record",
                path=path, offset=offset)
        record = rec.parse_record(opcode, buf, offset + 9, offset + 9 + length, path, offset)
        if record.name != index.name:
            raise BagCorruptError(f"{path}: MetadataIndex {index.name!r} points to Metadata {record.name!r} at byte {offset}", path=path, offset=offset)
        return record

    @property
    def metadata(self):
        """dict: metadata name -> dict of strings (the last record of each name wins)."""
        return dict(self.metadata_records)

    def _channel_ids(self, topics):
        if topics is None:
            return None
        if isinstance(topics, str):
            topics = [topics]
        by_topic = {c.topic: cid for cid, c in self.channels.items()}
        unknown = [t for t in topics if t not in by_topic]
        if unknown:
            raise BagUsageError(f"{self.path}: no topic {unknown} in the bag (topics: {sorted(by_topic)})")
        return {by_topic[t] for t in topics}

    def _selection(self, topics):
        self._ensure_scanned()
        channels = np.frombuffer(self._channel, np.uint16) if len(self._channel) else np.empty(0, np.uint16)
        wanted = self._channel_ids(topics)
        if wanted is None:
            return np.arange(len(channels))
        return np.flatnonzero(np.isin(channels, list(wanted)))

    def messages(self, topics=None):
        """Iterate over messages in file order.

        Parameters
        ----------
        topics : str or list of str, optional
            Only these topics.

        Yields
        ------
        BagMessage
            ``(topic, msg_type, log_time_ns, cdr_bytes)``.
        """
        names = {cid: (c.topic, self.schemas[c.schema_id].name if c.schema_id in self.schemas else "") for cid, c in self.channels.items()}
        for i in self._selection(topics):
            topic, msg_type = names[self._channel[i]]
            buf = self._buffers[self._buf_id[i]]
            yield BagMessage(topic, msg_type, self._log_time[i], bytes(buf[self._start[i]:self._end[i]]))

    def payloads(self, topic):
        """All CDR payloads of one topic and their log times.

        Returns
        -------
        log_times_ns : numpy.ndarray, shape (N,), int64
        payloads : list of bytes, length N
        """
        index = self._selection([topic])
        buffers, ids, starts, ends = self._buffers, self._buf_id, self._start, self._end
        payloads = [buffers[ids[i]][starts[i]:ends[i]] for i in index]
        times = np.frombuffer(self._log_time, np.uint64)[index].astype(np.int64) if len(index) else np.empty(0, np.int64)
        return times, payloads

    def decoded(self, topics=None):
        """Iterate over messages decoded by mcap_ros2 (``BagMessage`` with the object as ``data``).

        Raises
        ------
        CdrDecodeError
            If a message does not decode with its channel's schema.
        """
        from mcap.records import Schema as McapSchema
        from mcap_ros2.decoder import DecoderFactory

        factory = DecoderFactory()
        decoders = {}
        for n, message in enumerate(self.messages(topics)):
            decoder = decoders.get(message.topic)
            if decoder is None:
                channel = self.channels[self.topics[message.topic].channel_id]
                schema = self.schemas.get(channel.schema_id)
                if schema is None:
                    raise CdrDecodeError(f"{self.path}: topic {message.topic} has no schema to decode it with")
                try:
                    decoder = factory.decoder_for(channel.message_encoding, McapSchema(id=schema.id, name=schema.name, encoding=schema.encoding, data=schema.data))
                except Exception as exc:  # mcap_ros2's schema parser raises several types
                    raise CdrDecodeError(f"{self.path}: schema {schema.name} of topic {message.topic} does not parse: {exc}") from exc
                if decoder is None:
                    raise CdrDecodeError(f"{self.path}: topic {message.topic} has encoding {channel.message_encoding!r} / schema encoding {schema.encoding!r}, not cdr/ros2msg")
                decoders[message.topic] = decoder
            try:
                value = decoder(message.data)
            except Exception as exc:  # struct.error, IndexError, UnicodeDecodeError... from the generated decoder
                raise CdrDecodeError(f"{self.path}: message {n} on {message.topic} ({message.msg_type}) does not decode: {exc}") from exc
            yield BagMessage(message.topic, message.msg_type, message.log_time_ns, value)

    def close(self):
        """Release the file's bytes."""
        self._buf = b""
        self._buffers = []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def open_bag(path, *, allow_truncated=False):
    """Open a bag.

    Parameters
    ----------
    path : str or path-like
    allow_truncated : bool
        Read an unfinished or truncated file record by record up to the first
        incomplete one (``bag.complete`` is then False and ``bag.truncated_at``
        tells where reading stopped).

    Raises
    ------
    BagReadError
        The file cannot be read.
    BagTruncatedError
        The file has no footer (and ``allow_truncated`` is False).
    BagCorruptError
        The file is not a valid MCAP bag.
    """
    try:
        buf = Path(path).read_bytes()
    except OSError as exc:
        raise BagReadError(f"cannot read bag {path}: {exc.strerror or exc}") from exc
    return Bag(path, buf, allow_truncated=allow_truncated)


def _decode_topic(path_or_bag, topic, msg_type, decode_batch, allow_truncated):
    """Every payload of ``topic`` (which must have ``msg_type``) through ``decode_batch``;
    decoding errors name the bag and the topic."""
    bag = path_or_bag if isinstance(path_or_bag, Bag) else open_bag(path_or_bag, allow_truncated=allow_truncated)
    info = bag.topics.get(topic)
    if info is None:
        raise BagUsageError(f"{bag.path}: no topic {topic!r} (topics: {sorted(bag.topics)})")
    if info.msg_type != msg_type:
        raise BagUsageError(f"{bag.path}: topic {topic} has type {info.msg_type}, not {msg_type}")
    _, payloads = bag.payloads(topic)
    try:
        return decode_batch(payloads)
    except CdrDecodeError as exc:
        raise CdrDecodeError(f"{bag.path}: topic {topic}: {exc}") from None


def read_wrench(path_or_bag, topic, *, allow_truncated=False):
    """All wrenches of a ``WrenchStamped`` topic, decoded with numpy.

    Returns
    -------
    stamps_ns : numpy.ndarray, shape (N,), int64
        Header stamps (sim time) [ns], in file order.
    wrench : numpy.ndarray, shape (N, 6), float64
        force x, y, z [N], torque x, y, z [N m].
    frame_ids : list of str, length N
    """
    return _decode_topic(path_or_bag, topic, WRENCH_TYPE, decode_wrench_batch, allow_truncated)


def read_joint_states(path_or_bag, topic, *, allow_truncated=False):
    """All joint states of a ``JointState`` topic, decoded with numpy.

    Returns
    -------
    stamps_ns : numpy.ndarray, shape (N,), int64
    names : list of str, length J
    position, velocity, effort : numpy.ndarray, shape (N, J), float64
        [rad], [rad/s], [N m] for revolute joints.
    """
    return _decode_topic(path_or_bag, topic, JOINT_STATE_TYPE, decode_joint_state_batch, allow_truncated)


__all__ = ["Bag", "BagMessage", "TopicInfo", "open_bag", "read_wrench", "read_joint_states", "BagError"]

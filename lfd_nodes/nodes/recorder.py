"""`recorder` node: the logging PC. One MCAP bag per demonstration.

It subscribes raw (the CDR bytes as they came, DESIGN.md §7) to the topics
of a demonstration and hands them to :class:`lfd_nodes.bag.writer.BagWriter`
unchanged, so a bag holds exactly what was on the wire.

Two modes (parameter ``mode``):

- ``episodes`` (default): follows the episode protocol. A ``start`` notice
  opens ``<output_dir>/<name_template>`` (``demo_000.mcap``...); messages are
  routed to a bag by their header stamp, so a message of the previous
  episode that is taken late still lands in the right bag; an ``end`` notice
  finishes the bag once its topics have gone quiet (``settle_s``, at most
  ``grace_s``) and writes the ``lfd_demo`` metadata record.
- ``manual``: services ``~/start`` and ``~/stop`` (std_srvs/Trigger) open and
  finish ``manual_<n>.mcap``.

Log time is the message's header stamp (sim time), so per-topic stamps are
strictly increasing and two lockstep runs give the same bag. Losses are
counted two ways and stored, never silent: gaps in each publisher's
``publication_sequence_number``, and the sim's own counts (from the ``end``
notice: what it published, and of the commands what it took) against what
was written. SIGINT/SIGTERM finishes every
open bag (outcome ``interrupted`` if no ``end`` notice came).

The ``lfd_demo`` metadata is written when a bag opens (outcome
``recording``) and again when it is finished; readers take the last record
of a name, so a bag of a killed recorder still says what it was. A failed
write (disk full, I/O error) stops writing that bag only: the error is
logged naming the file, the messages that would have gone into it are
counted as ``unwritten``, and the recorder stays up for the next bag; the
part already on disk is readable after ``python -m lfd_nodes.bag recover``.
"""
from __future__ import annotations

import json
import os
import struct
import time
from dataclasses import dataclass, field

from rcl_interfaces.msg import ParameterDescriptor
from rclpy._rclpy_pybind11 import RCLError
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from lfd_nodes import topics
from lfd_nodes.bag.metadata import DemoMetadata, config_hash, git_sha
from lfd_nodes.bag.cdr import header_stamp_ns
from lfd_nodes.bag.errors import BagError, BagWriteError
from lfd_nodes.bag.writer import BagWriter
from lfd_nodes.episode import EpisodeError, EpisodeNotice
from lfd_nodes.nodes import qos
from lfd_nodes.nodes.runtime import NodeLoop, run_node

DEFAULT_TOPICS = [
    topics.JOINT_STATES, topics.FT_RAW, topics.FT_COMPENSATED, topics.JOINT_COMMAND,
    topics.WRENCH_COMMAND, topics.HAPTIC_POSE, topics.HAPTIC_FEEDBACK, topics.PARTNER_WRENCH,
    topics.TEACHER_WRENCH, topics.TASK_EVENTS, topics.EPISODE,
]
CHUNK_BYTES = 8 * 1024 * 1024  # upper bound; chunks are closed by the flush period first
# Flow control notices (``recorder/progress``): one whenever the oldest newest
# stamp has advanced this much sim time (the sim allows max_lead_ticks = 100 ms),
# or, if it advanced at all, after PROGRESS_WALL_S of wall time.
PROGRESS_NS = 20_000_000
PROGRESS_WALL_S = 0.02
HEADERLESS = {"std_msgs/msg/String"}  # stamp carried in the JSON ("stamp_ns")


def string_stamp_ns(cdr: bytes) -> int | None:
    """The ``stamp_ns`` inside a std_msgs/String JSON payload, or None."""
    if len(cdr) < 8:
        return None
    (n,) = struct.unpack_from("<I", cdr, 4)
    try:
        d = json.loads(cdr[8:8 + max(0, n - 1)].decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        return None
    value = d.get("stamp_ns") if isinstance(d, dict) else None
    return int(value) if isinstance(value, int) else None


@dataclass
class _Bag:
    path: str
    writer: BagWriter
    start_ns: int
    notice: EpisodeNotice | None = None
    end: EpisodeNotice | None = None
    end_seen_wall: float = 0.0
    last_write_wall: float = 0.0
    counts: dict = field(default_factory=dict)
    last_stamp: dict = field(default_factory=dict)
    out_of_order: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    failed: str | None = None  # why writing stopped (disk full...)
    unwritten: dict = field(default_factory=dict)  # topic -> messages taken but not written


class RecorderNode(Node):
    def __init__(self):
        super().__init__("recorder")
        d = ParameterDescriptor
        self.declare_parameter("topics", DEFAULT_TOPICS, d(description="topics to record"))
        self.declare_parameter("output_dir", "data/run", d(description="folder for the bags"))
        self.declare_parameter("mode", "episodes", d(description="episodes | manual"))
        self.declare_parameter("name_template", "demo_{index:03d}.mcap",
                               d(description="bag file name; {index} is the episode index"))
        self.declare_parameter("settle_s", 0.3, d(description="quiet time before a bag is finished"))
        self.declare_parameter("grace_s", 3.0, d(description="longest wait after an end notice"))
        self.declare_parameter("config_json", "{}", d(description="run configuration, hashed into metadata"))
        self.declare_parameter("overwrite", False, d(description="replace existing bags"))
        self.declare_parameter("batch_s", 0.002, d(description="wall time messages accumulate between two takes (0: take each as it comes)"))
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        self.topics = list(g("topics"))
        self.output_dir = g("output_dir")
        self.mode = g("mode")
        if self.mode not in ("episodes", "manual"):
            raise ValueError(f"mode must be 'episodes' or 'manual', got {self.mode!r}")
        self.name_template = g("name_template")
        self.settle_s = float(g("settle_s"))
        self.grace_s = float(g("grace_s"))
        try:
            self.config = json.loads(g("config_json"))
        except json.JSONDecodeError as e:
            raise ValueError(f"config_json is not valid JSON: {e}") from None
        self.overwrite = bool(g("overwrite"))
        self.batch_s = float(g("batch_s"))
        if not 0.0 <= self.batch_s <= 0.02:
            raise ValueError(f"batch_s must be in [0, 0.02] s (a longer batch eats the "
                             f"100 ms crash bound and the sim's lead), got {self.batch_s}")
        os.makedirs(self.output_dir, exist_ok=True)
        self.sha = git_sha()
        self.loop = NodeLoop(self, reads_clock=False)  # logs by header stamps, reads no clock (runtime.NodeLoop)
        self.bags: list[_Bag] = []      # open bags, oldest first
        self._seq: dict[str, int] = {}  # topic -> last publication sequence number
        self._seq_gaps: dict[str, int] = {}
        self._unrouted = 0
        self._manual_n = 0
        self.finished_paths: list[str] = []
        self.failed_paths: list[str] = []
        self._undiscovered: list[str] = []
        self._next_discovery = 0.0
        self._headerless_topics = {self.resolve_topic_name(t) for t in self.topics
                                   if topics.type_of(t) in HEADERLESS}
        for topic in self.topics:
            type_name = topics.type_of(topic)
            if type_name is None:
                self._undiscovered.append(topic)
                continue
            self._subscribe(topic, type_name)
        if self._undiscovered:
            self.get_logger().info(f"waiting to learn the types of {self._undiscovered} from the graph")
        # Flow control for lockstep: the sim does not run more than
        # `max_lead_ticks` ahead of what this recorder has taken, so a slow
        # recorder slows the run instead of losing messages (a reliable
        # keep-last writer overwrites what a lagging reader has not taken).
        self.pub_progress = self.create_publisher(String, topics.RECORDER_PROGRESS, qos.STREAM)
        self._progress_sent_ns = -1
        self._progress_sent_wall = 0.0
        self.create_service(Trigger, "~/start", self.on_start)
        self.create_service(Trigger, "~/stop", self.on_stop)
        self.get_logger().info(f"recording {len(self.topics)} topics to {self.output_dir} "
                               f"({self.mode} mode)")

    def _subscribe(self, topic: str, type_name: str):
        profile = qos.EVENTS if type_name in HEADERLESS else qos.STREAM
        cb = self._make_callback(topic, type_name)
        self.loop.subscribe(topics.msg_class(type_name), topic, profile, cb, raw=True,
                            priority=0 if topic == topics.EPISODE else 10)

    def _discover(self):
        """Subscribe to configured topics whose type was unknown once they appear."""
        known = dict(self.get_topic_names_and_types())
        for topic in list(self._undiscovered):
            types = known.get(self.resolve_topic_name(topic))
            if types:
                self._undiscovered.remove(topic)
                self._subscribe(topic, types[0])
                self.get_logger().info(f"recording {topic} ({types[0]}), found in the graph")

    # -- bags -----------------------------------------------------------------------
    def _open(self, name: str, start_ns: int, notice=None) -> _Bag:
        path = os.path.join(self.output_dir, name)
        if os.path.exists(path) and not self.overwrite:
            raise FileExistsError(f"recorder: {path} exists; refusing to overwrite a recorded bag "
                                  "(set overwrite:=true or choose another output_dir)")
        # Chunked, so the file carries message indexes (rosbags reads an
        # unindexed MCAP only when it is in global log-time order, and ours is
        # not: a command stamped t arrives after the sensors of t+d). The
        # writer closes the chunk and flushes every 50 ms of log or wall time,
        # so a SIGKILL loses at most that much (DESIGN.md §4).
        bag = _Bag(path=path, writer=BagWriter(path, chunk_size=CHUNK_BYTES), start_ns=start_ns,
                   notice=notice)
        bag.last_write_wall = time.monotonic()
        self.bags.append(bag)
        self.get_logger().info(f"recording {path}")
        try:
            bag.writer.write_metadata("lfd_demo", self._demo_metadata(bag, "recording").to_record())
        except BagWriteError as e:
            self._write_failed(bag, e)
        return bag

    def _write_failed(self, bag: _Bag, exc: BagWriteError):
        """Stop writing one bag after an I/O error; the recorder and other bags go on."""
        bag.failed = str(exc)
        self.get_logger().error(
            f"cannot write {bag.path} (disk full or I/O error): {exc}. Stopped writing this bag; "
            "its later messages are counted as unwritten; other bags are not affected")

    def _channel(self, bag: _Bag, topic: str, type_name: str) -> int:
        ch = bag.channels.get(topic)
        if ch is None:
            offered = [qos.qos_to_dict(i.qos_profile)
                       for i in self.get_publishers_info_by_topic(self.resolve_topic_name(topic))]
            ch = bag.channels[topic] = bag.writer.add_topic(
                self.resolve_topic_name(topic), type_name, offered)
        return ch

    def _losses(self, bag: _Bag) -> dict:
        """Per recorded topic, how many fewer messages the bag holds than the sim says there
        were: what it published (``published``) and, of the commands, what it took
        (``received``) — a command the sim had but the bag lacks was lost by the recorder
        (e.g. sent before the recorder matched its publisher, which a sequence gap, counted
        from the first sample the recorder got, cannot show)."""
        losses = {}
        if bag.end is not None:
            for counts in (bag.end.published, bag.end.received):
                for topic, n in counts.items():
                    got = bag.counts.get(self.resolve_topic_name(topic), 0)
                    if topic in self.topics and got < n:
                        losses[topic] = max(losses.get(topic, 0), n - got)
        return losses

    def _demo_metadata(self, bag: _Bag, outcome: str) -> DemoMetadata:
        start, end = bag.notice, bag.end
        return DemoMetadata(
            rig=start.rig if start else "",
            index=start.index if start else self._manual_n,
            split=start.split if start else "",
            initial_condition=start.initial_condition if start else None,
            task_parameter=(start.extra or {}).get("task_parameter") if start else None,
            operator_profile=(start.extra or {}).get("operator_profile", "") if start else "",
            seed=start.seed if start else 0,
            command_delay_ticks=start.command_delay_ticks if start else 0,
            outcome=outcome,
            message_counts=dict(bag.counts),
            losses={"unrecorded": self._losses(bag), "sequence_gaps": dict(self._seq_gaps),
                    "out_of_order": dict(bag.out_of_order), "unwritten": dict(bag.unwritten),
                    "deterministic": bool(end.deterministic) if end else False},
            software_version=self.sha,
            config_hash=config_hash(self.config),
            start_ns=bag.start_ns,
            end_ns=end.stamp_ns if end else max(bag.last_stamp.values(), default=bag.start_ns),
        )

    def _finish(self, bag: _Bag, outcome_if_open="interrupted"):
        outcome = bag.end.outcome if bag.end else outcome_if_open
        if bag.failed is None:
            try:
                bag.writer.write_metadata("lfd_demo", self._demo_metadata(bag, outcome).to_record())
            except BagWriteError as e:
                self._write_failed(bag, e)
        bag.writer.finish()  # after a failed write it only closes the file
        self.bags.remove(bag)
        losses = self._losses(bag)
        total = sum(bag.counts.values())
        if bag.failed is not None:
            self.failed_paths.append(bag.path)
            self.get_logger().error(
                f"{bag.path} is incomplete: {total} messages written, {sum(bag.unwritten.values())} "
                f"not written ({bag.unwritten}) after: {bag.failed}")
            return
        self.finished_paths.append(bag.path)
        lost = sum(losses.values())
        self.get_logger().info(f"finished {bag.path}: {total} messages, {lost} lost"
                               + (f" ({losses})" if losses else ""))

    # -- messages -----------------------------------------------------------------
    def _make_callback(self, topic: str, type_name: str):
        resolved = self.resolve_topic_name(topic)
        headerless = type_name in HEADERLESS
        is_episode = topic == topics.EPISODE

        def callback(cdr: bytes, info: dict):
            seq = info.get("publication_sequence_number")
            if seq:
                last = self._seq.get(resolved)
                if last is not None and seq > last + 1:
                    self._seq_gaps[resolved] = self._seq_gaps.get(resolved, 0) + seq - last - 1
                self._seq[resolved] = seq
            notice = None
            if is_episode:
                notice = self._on_episode(cdr)
                stamp = notice.stamp_ns if notice else None
            elif headerless:
                stamp = string_stamp_ns(cdr)
            else:
                stamp = header_stamp_ns(cdr)
            if stamp is None:
                self._unrouted += 1
                return
            bag = self._route(stamp)
            if bag is None:
                self._unrouted += 1
                return
            last = bag.last_stamp.get(resolved)
            if last is not None and stamp <= last and not headerless:
                bag.out_of_order[resolved] = bag.out_of_order.get(resolved, 0) + 1
                return
            bag.last_stamp[resolved] = stamp
            if bag.failed is None:
                try:
                    ch = self._channel(bag, topic, type_name)
                    bag.writer.write(ch, stamp, cdr, publish_time_ns=info.get("source_timestamp", stamp),
                                     sequence=seq or 0)
                    bag.counts[resolved] = bag.counts.get(resolved, 0) + 1
                except BagWriteError as e:
                    self._write_failed(bag, e)
            if bag.failed is not None:
                bag.unwritten[resolved] = bag.unwritten.get(resolved, 0) + 1
            bag.last_write_wall = time.monotonic()
        return callback

    def _publish_progress(self):
        """The oldest newest-stamp over the newest bag's stamped topics:
        everything the sim published before it has been taken. Sent after a
        batch of takes, when it has advanced PROGRESS_NS (or at all, after
        PROGRESS_WALL_S), not per message: each notice wakes the sim."""
        if not self.bags:
            return
        bag = self.bags[-1]
        stamps = [v for k, v in bag.last_stamp.items() if k not in self._headerless_topics]
        if not stamps:
            return
        oldest = min(stamps)
        now = time.monotonic()
        if oldest <= self._progress_sent_ns or (
                oldest - self._progress_sent_ns < PROGRESS_NS
                and now - self._progress_sent_wall < PROGRESS_WALL_S):
            return
        self._progress_sent_ns, self._progress_sent_wall = oldest, now
        if self.loop.ok():
            try:
                self.pub_progress.publish(String(data=json.dumps(
                    {"node": self.get_fully_qualified_name(), "stamp_ns": oldest})))
            except RCLError:
                # SIGINT/SIGTERM shut the context down while this batch was being
                # taken: the messages are written; nobody needs the progress now.
                if self.loop.ok():
                    raise

    def _route(self, stamp: int):
        """The open bag whose time span holds ``stamp`` (newest first)."""
        for bag in reversed(self.bags):
            if stamp >= bag.start_ns and (bag.end is None or stamp < bag.end.stamp_ns
                                          or bag.notice is None):
                return bag
            if bag.end is not None and stamp == bag.end.stamp_ns:
                return bag  # the end notice itself
        return None

    def _on_episode(self, cdr: bytes):
        (n,) = struct.unpack_from("<I", cdr, 4)
        text = cdr[8:8 + max(0, n - 1)].decode("utf-8", "replace")
        try:
            notice = EpisodeNotice.from_json(text)
        except EpisodeError as e:
            self.get_logger().error(f"ignoring bad episode notice: {e}")
            return None
        if self.mode != "episodes":
            return notice
        if notice.event == "start":
            for bag in list(self.bags):
                if bag.notice is not None and bag.end is None:
                    self.get_logger().warning(
                        f"episode {notice.index} started before episode {bag.notice.index} ended")
                    bag.end = EpisodeNotice(event="end", index=bag.notice.index,
                                            stamp_ns=notice.stamp_ns, outcome="aborted",
                                            deterministic=False)
                    bag.end_seen_wall = time.monotonic()
            if not any(b.notice is not None and b.notice.index == notice.index for b in self.bags):
                try:
                    self._open(self.name_template.format(index=notice.index), notice.stamp_ns, notice)
                except (OSError, BagError) as e:
                    self.get_logger().error(f"not recording episode {notice.index}: {e}")
        else:
            for bag in self.bags:
                if bag.notice is not None and bag.notice.index == notice.index:
                    bag.end = notice
                    bag.end_seen_wall = time.monotonic()
        return notice

    def _close_settled(self):
        now = time.monotonic()
        for bag in list(self.bags):
            if bag.end is None:
                continue
            quiet = now - bag.last_write_wall >= self.settle_s
            if quiet or now - bag.end_seen_wall >= self.grace_s:
                self._finish_logged(bag)

    def _finish_logged(self, bag: _Bag, **kw):
        """Finish a bag; an error is logged, never allowed to stop the recorder
        (the bag's messages are already on disk and `bag recover` can index them)."""
        try:
            self._finish(bag, **kw)
        except Exception as e:  # noqa: BLE001 - keep recording the next demonstration
            self.get_logger().error(f"could not finish {bag.path} cleanly: {e}")
            if bag in self.bags:
                self.bags.remove(bag)

    # -- services -------------------------------------------------------------------
    def on_start(self, request, response):
        if self.mode != "manual":
            response.success, response.message = False, "recorder is in episodes mode"
            return response
        if self.bags:
            response.success, response.message = False, f"already recording {self.bags[-1].path}"
            return response
        name = f"manual_{self._manual_n:03d}.mcap"
        try:
            bag = self._open(name, 0)
        except (OSError, ValueError, BagError) as e:
            response.success, response.message = False, str(e)
            return response
        response.success, response.message = True, bag.path
        return response

    def on_stop(self, request, response):
        if not self.bags:
            response.success, response.message = False, "not recording"
            return response
        path = self.bags[-1].path
        self._finish(self.bags[-1], outcome_if_open="stopped")
        self._manual_n += 1
        response.success, response.message = True, path
        return response

    def run(self):
        while True:
            handled = self.loop.spin_once(0.05)
            if handled:
                self._publish_progress()
            if self._undiscovered and time.monotonic() >= self._next_discovery:
                self._next_discovery = time.monotonic() + 0.5
                self._discover()
            if self.bags:
                for bag in self.bags:
                    if bag.failed is None:
                        try:
                            bag.writer.flush_if_due()
                        except BagWriteError as e:
                            self._write_failed(bag, e)
                self._close_settled()
            if handled and self.batch_s:
                # Let the next messages accumulate: one wake then takes a batch
                # (each wake costs two thread switches: DDS's receive thread,
                # then this one), instead of one wake per message.
                time.sleep(self.batch_s)

    def close(self):
        for bag in list(self.bags):
            self._finish_logged(bag)
        if self._unrouted:
            self.get_logger().info(f"{self._unrouted} message(s) arrived outside any episode")


def main(args=None):
    run_node(RecorderNode, args)


if __name__ == "__main__":
    main()

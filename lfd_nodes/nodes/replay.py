"""`replay` node: ``ros2 bag play`` for our bags (there is no rosbag2 on pip, DESIGN.md §7).

Plays a bag, or a dataset folder's bags in name order, onto the recorded
topics with the recorded timing (log times = sim time), and publishes
``/clock`` from the bag's time so every ``use_sim_time`` node follows the
recording. What is played when is :mod:`lfd_nodes.bag.replay_core`; this
node only publishes. Payloads go out as the recorded CDR bytes
(``Publisher.publish(bytes)`` publishes serialized data in Jazzy), each
topic with the QoS its recorded publishers offered.

**Never beside ``sim``**: both own ``/clock`` and a domain has one clock
(DESIGN.md §2). If another node publishes ``/clock`` when playback starts,
the replay refuses to publish its clock, says so, and plays the messages
only (useful for a remapped topic next to a live rig).

Parameters: ``bag`` (file or folder), ``rate`` (1.0), ``loop`` (false),
``start_s`` (0.0, skipped per bag), ``topics`` ("a,b"; "" = all), ``remap``
("from:=to,..."), ``publish_clock`` (true), ``wait_for_subscribers`` (each
played topic needs this many subscribers before playback; 0), and
``start_timeout_s``. Exits 0 at the end (never, with ``loop``).

Command line (what ``scripts/replay.sh`` runs)::

    python -m lfd_nodes.nodes.replay BAG_OR_FOLDER [--rate F] [--loop] [--start S]
        [--topics a,b] [--remap from:=to ...] [--no-clock] [--wait-for-subscribers N]
        [--ros-args ...]
"""
from __future__ import annotations

import argparse
import os
import sys
import time

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from lfd_nodes import topics
from lfd_nodes.bag.errors import BagError
from lfd_nodes.bag.replay_core import (
    CLOCK_TOPIC, ReplayError, ReplayOptions, is_unset_duration, load_bag, parse_remaps, parse_topics, playlist,
)
from lfd_nodes.nodes import qos
from lfd_nodes.nodes.runtime import NodeLoop, run_node

_HISTORY = {"keep_last": HistoryPolicy.KEEP_LAST, "keep_all": HistoryPolicy.KEEP_ALL,
            "system_default": HistoryPolicy.SYSTEM_DEFAULT}
_RELIABILITY = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT,
                "system_default": ReliabilityPolicy.SYSTEM_DEFAULT}
_DURABILITY = {"volatile": DurabilityPolicy.VOLATILE, "transient_local": DurabilityPolicy.TRANSIENT_LOCAL,
               "system_default": DurabilityPolicy.SYSTEM_DEFAULT}
_LIVELINESS = {"automatic": LivelinessPolicy.AUTOMATIC, "manual_by_topic": LivelinessPolicy.MANUAL_BY_TOPIC,
               "system_default": LivelinessPolicy.SYSTEM_DEFAULT}
CLOCK_DISCOVERY_S = 1.0  # look this long for another /clock publisher before playing
CLOCK_CHECK_PERIOD_S = 0.25  # and again this often while playing (discovery can be slower)


def rclpy_qos(profile: dict) -> QoSProfile:
    """A bag QoS dict (:func:`lfd_nodes.bag.replay_core.replay_qos`) as an rclpy QoSProfile;
    policies rclpy cannot offer ("unknown", "best_available") fall back to our stream profile's."""
    out = QoSProfile(
        history=_HISTORY.get(profile["history"], HistoryPolicy.KEEP_LAST),
        depth=max(1, int(profile["depth"])),
        reliability=_RELIABILITY.get(profile["reliability"], qos.STREAM.reliability),
        durability=_DURABILITY.get(profile["durability"], qos.STREAM.durability),
        liveliness=_LIVELINESS.get(profile["liveliness"], LivelinessPolicy.AUTOMATIC),
    )
    for key in ("deadline", "lifespan", "liveliness_lease_duration"):
        d = profile[key]
        if not is_unset_duration(d):
            setattr(out, key, Duration(seconds=d["sec"], nanoseconds=d["nsec"]))
    return out


class ReplayNode(Node):
    def __init__(self):
        super().__init__("replay")
        d = ParameterDescriptor
        self.declare_parameter("bag", "", d(description="bag file or dataset folder"))
        self.declare_parameter("rate", 1.0, d(description="playback speed factor"))
        self.declare_parameter("loop", False, d(description="start again after the last bag"))
        self.declare_parameter("start_s", 0.0, d(description="skip this much log time of each bag [s]"))
        self.declare_parameter("topics", "", d(description="comma-separated recorded topics; '' = all"))
        self.declare_parameter("remap", "", d(description="comma-separated from:=to of recorded topic names"))
        self.declare_parameter("publish_clock", True, d(description="publish /clock from the bag's time"))
        self.declare_parameter("wait_for_subscribers", 0, d(description="subscribers each topic needs before playback"))
        self.declare_parameter("start_timeout_s", 30.0, d(description="longest wait for subscribers [s]"))
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        if not g("bag"):
            raise ReplayError("replay: parameter bag is empty; give a bag file or a dataset folder")
        self.options = replay_options(g)
        self.bags = playlist(g("bag"))
        self.wait_for_subscribers = int(g("wait_for_subscribers"))
        self.start_timeout_s = float(g("start_timeout_s"))
        self.loop = NodeLoop(self)
        self.publishers_by_topic: dict[str, tuple] = {}  # published name -> (publisher, type)
        self.played: dict[str, int] = {}
        self.pub_clock = None
        self._first = load_bag(self.bags[0], self.options)  # fail early on a bad first bag or topic
        self._ensure_publishers(self._first[0], self.bags[0])
        if self.options.clock:
            self.pub_clock = self.create_publisher(Clock, topics.CLOCK, qos.CLOCK)
        self.get_logger().info(
            f"replaying {len(self.bags)} bag(s) from {g('bag')} at rate {self.options.rate}"
            f"{', looping' if self.options.loop else ''}: "
            + ", ".join(p.published for p in self._first[0]))

    def _ensure_publishers(self, plans, path):
        for plan in plans:
            have = self.publishers_by_topic.get(plan.published)
            if have is not None:
                if have[1] != plan.msg_type:
                    raise ReplayError(f"replay: {path} has {plan.recorded} of type {plan.msg_type}, "
                                      f"an earlier bag published {plan.published} as {have[1]}")
                continue
            try:
                cls = topics.msg_class(plan.msg_type)
            except (ImportError, AttributeError, ValueError):
                self.get_logger().warning(f"not replaying {plan.recorded}: no installed type {plan.msg_type!r}")
                self.publishers_by_topic[plan.published] = (None, plan.msg_type)
                continue
            pub = self.create_publisher(cls, plan.published, rclpy_qos(plan.qos))
            self.publishers_by_topic[plan.published] = (pub, plan.msg_type)

    def _other_clock_publishers(self) -> list[str]:
        me = (self.get_name(), self.get_namespace())
        return [f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                for i in self.get_publishers_info_by_topic(CLOCK_TOPIC)
                if (i.node_name, i.node_namespace) != me]

    def _wait_for_graph(self):
        deadline = time.monotonic() + self.start_timeout_s
        discovery_end = time.monotonic() + (CLOCK_DISCOVERY_S if self.pub_clock else 0.0)
        while True:
            short = [t for t, (pub, _) in self.publishers_by_topic.items()
                     if pub is not None and pub.get_subscription_count() < self.wait_for_subscribers]
            if not short and time.monotonic() >= discovery_end:
                break
            if time.monotonic() > deadline:
                raise ReplayError(f"replay: gave up after {self.start_timeout_s} s waiting for "
                                  f"{self.wait_for_subscribers} subscriber(s) on {short}")
            self.loop.spin_once(0.02)
        self._check_clock()

    def _check_clock(self):
        """Stop publishing /clock (for good) once another /clock publisher is seen."""
        if self.pub_clock is None:
            return
        others = self._other_clock_publishers()
        # An endpoint is discovered before its node's name (which comes on ros_discovery_info);
        # wait up to a second for the names, so the message can say who publishes the clock
        # and our own publisher is not taken for another one.
        names_by = time.monotonic() + 1.0
        while any("_NODE_NAME_UNKNOWN_" in o for o in others) and time.monotonic() < names_by:
            self.loop.spin_once(0.02)
            others = self._other_clock_publishers()
        if others:
            self.get_logger().error(
                f"{', '.join(others)} already publish(es) {CLOCK_TOPIC}: refusing to publish the bag's "
                "clock (a domain has one clock; never run replay beside sim). Playing the messages "
                "without /clock.")
            self.destroy_publisher(self.pub_clock)
            self.pub_clock = None

    def _play(self, plans, scheduled, path):
        self._ensure_publishers(plans, path)
        pubs = {t: p for t, (p, _) in self.publishers_by_topic.items()}
        clock_msg = Clock()
        last_clock = None
        t0 = time.monotonic()
        next_check = t0 + CLOCK_CHECK_PERIOD_S
        for n, m in enumerate(scheduled):
            due = t0 + m.due_s
            while (slack := due - time.monotonic()) > 2e-4:
                self.loop.spin_once(min(slack, 0.1))
            if n % 64 == 0:
                if not self.loop.ok():
                    return
                if self.pub_clock is not None and time.monotonic() >= next_check:
                    self._check_clock()
                    next_check = time.monotonic() + CLOCK_CHECK_PERIOD_S
            if self.pub_clock is not None and m.log_time_ns != last_clock:
                clock_msg.clock.sec, clock_msg.clock.nanosec = divmod(m.log_time_ns, 1_000_000_000)
                self.pub_clock.publish(clock_msg)
                last_clock = m.log_time_ns
            pub = pubs.get(m.published)
            if pub is not None:
                pub.publish(m.data)
                self.played[m.published] = self.played.get(m.published, 0) + 1

    def run(self):
        self._wait_for_graph()
        t0 = time.monotonic()
        passes = 0
        while True:
            for i, path in enumerate(self.bags):
                plans, scheduled = self._first if (i == 0 and passes == 0) else load_bag(path, self.options)
                self.get_logger().info(f"playing {path}: {len(scheduled)} messages")
                self._play(plans, scheduled, path)
                if not self.loop.ok():
                    return
            passes += 1
            self._first = None
            if not self.options.loop:
                break
        for pub, _ in self.publishers_by_topic.values():
            if pub is not None:
                pub.wait_for_all_acked(Duration(seconds=5.0))
        total = sum(self.played.values())
        self.get_logger().info(f"replay done: {total} messages from {len(self.bags)} bag(s) in "
                               f"{time.monotonic() - t0:.2f} s ({self.played})")


def replay_options(get) -> ReplayOptions:
    """The playback options of the node's parameters, ``get(name)`` giving each value (the node's
    own, or the command line's before the node starts)."""
    return ReplayOptions(rate=float(get("rate")), loop=bool(get("loop")), start_s=float(get("start_s")),
                         topics=tuple(parse_topics(get("topics"))), remap=parse_remaps(get("remap")),
                         clock=bool(get("publish_clock")))


def check_request(params: dict) -> None:
    """Everything the node would refuse of its parameters ``params``, refused before ROS starts
    (one ``replay: ...`` line, exit 1, instead of a traceback from rclpy or a refusal after the
    node was up): the domain, rate and start, topic and remap names, the playlist, and the first
    bag with its topics."""
    from lfd_nodes.bag.reader import open_bag
    from lfd_nodes.bag.replay_core import plan_topics
    from lfd_nodes.launch import LaunchError, domain_id_from_env

    try:
        domain_id_from_env(os.environ)
    except LaunchError as e:
        raise ReplayError(f"replay: {e}") from None
    options = replay_options(params.get)
    first = playlist(params["bag"])[0]
    bag = open_bag(first)
    try:
        plan_topics(bag.topics, options, path=first)
    finally:
        bag.close()


def ros_args_from_cli(argv: list[str]) -> list[str]:
    """``BAG [--rate F] ...`` -> the node's ``--ros-args -p ...`` (rest after ``--ros-args`` kept)."""
    from lfd_nodes.launch import _param_arg

    extra = []
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        argv, extra = argv[:i], argv[i + 1:]
    ap = argparse.ArgumentParser(prog="scripts/replay.sh",
                                 description="Play lfd_nodes bags onto their recorded topics with /clock.")
    ap.add_argument("bag", help="bag file or dataset folder (its *.mcap in name order)")
    ap.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1)")
    ap.add_argument("--loop", action="store_true", help="play again after the last bag, until Ctrl-C")
    ap.add_argument("--start", type=float, default=0.0, metavar="S", help="skip the first S s of each bag")
    ap.add_argument("--topics", default="", help="comma-separated recorded topics to play (default all)")
    ap.add_argument("--remap", action="append", default=[], metavar="FROM:=TO",
                    help="publish recorded topic FROM on TO (repeatable)")
    ap.add_argument("--no-clock", action="store_true", help="do not publish /clock")
    ap.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                    help="wait until every played topic has N subscribers")
    a = ap.parse_args(argv)
    if a.wait_for_subscribers < 0:
        ap.error(f"argument --wait-for-subscribers: must be a whole number >= 0, got {a.wait_for_subscribers}")
    params = {"bag": a.bag, "rate": float(a.rate), "loop": a.loop, "start_s": float(a.start),
              "topics": a.topics, "remap": ",".join(a.remap), "publish_clock": not a.no_clock,
              "wait_for_subscribers": a.wait_for_subscribers}
    check_request(params)
    out = ["replay", "--ros-args"]
    for k, v in params.items():
        out += ["-p", _param_arg(k, v)]
    return out + extra


def main(args=None):
    argv = sys.argv if args is None else args
    try:
        if len(argv) > 1 and argv[1] != "--ros-args":
            argv = ros_args_from_cli(argv[1:])
        run_node(ReplayNode, argv)
    except (BagError, ReplayError) as e:
        print(str(e) if str(e).startswith("replay:") else f"replay: {e}", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()

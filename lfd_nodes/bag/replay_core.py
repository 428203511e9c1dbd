"""What the `replay` node plays and when, as plain Python (no ROS).

A playlist is one bag or a dataset folder's bags in name order. Each bag is
played with its recorded timing: message i is due ``(t_i - t_first) / rate``
of wall time after the bag's first played message, where ``t`` is the log
time (sim time in our bags) and messages with equal log times keep file
order. Bags follow one another back to back; ``loop`` starts the playlist
again after the last one (and the bag's clock jumps back, as ``ros2 bag play
--loop`` does).

Options:

- ``start_s``: skip the first ``start_s`` seconds of log time of every bag
  (measured from the bag's first message);
- ``topics``: play only these (names as recorded, with or without the
  leading ``/``); an unknown name is an error naming the bag's topics;
- ``remap``: ``{from: to}`` of recorded names to published names;
- ``clock``: publish ``/clock`` = the log time of each message before it.
  A recorded ``/clock`` is never replayed verbatim while ``clock`` is on.

:func:`replay_qos` chooses a topic's QoS from the bag's
``offered_qos_profiles`` the way rosbag2's player does.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

from .errors import BagUsageError
from .qos import DURATION_INFINITE, DURATION_UNSPECIFIED, qos_profile
from .reader import open_bag

CLOCK_TOPIC = "/clock"
#: Used when a bag stores no offered QoS for a topic: our recorded-stream
#: profile (reliable, keep-last 200 = 200 ms at 1 kHz, DESIGN.md §2).
DEFAULT_QOS = qos_profile(history="keep_last", depth=200, reliability="reliable", durability="volatile")


class ReplayError(BagUsageError):
    """A replay request that cannot be met (no bags, unknown topic, bad option)."""


#: A fully qualified ROS 2 topic name (rmw_validate_full_topic_name): tokens of letters, digits
#: and underscores, none starting with a digit, separated by single slashes.
_FULL_TOPIC = re.compile(r"(/[A-Za-z_][A-Za-z0-9_]*)+")


def absolute(name: str) -> str:
    """``joint_states`` -> ``/joint_states`` (bags store fully qualified names). A name ROS
    cannot publish on (``a b``, ``a:=b``, ``/1a``, ``a//b``, ``a/``) is a ReplayError naming
    it, not rclpy's InvalidTopicNameException after the node started."""
    name = name.strip()
    if not name:
        raise ReplayError("empty topic name")
    full = name if name.startswith("/") else "/" + name
    if not _FULL_TOPIC.fullmatch(full):
        raise ReplayError(f"{name!r} is not a valid topic name (letters, digits and '_' in tokens separated "
                          "by '/', no token starting with a digit)")
    return full


def parse_topics(text: str) -> list[str]:
    """``"a, /b"`` -> ``["/a", "/b"]``; ``""`` -> ``[]`` (all topics)."""
    return [absolute(t) for t in text.split(",") if t.strip()]


def parse_remaps(items) -> dict[str, str]:
    """``["from:=to", ...]`` (or one comma-separated string) -> ``{"/from": "/to"}``.
    A remap without ``:=``, with an empty side or an invalid name (:func:`absolute`), or a
    topic remapped twice, is a ReplayError naming it."""
    if isinstance(items, str):
        items = [i for i in items.split(",") if i.strip()]
    out = {}
    for item in items:
        src, sep, dst = item.partition(":=")
        if not sep or not src.strip() or not dst.strip():
            raise ReplayError(f"remap {item!r} is not 'from:=to'")
        try:
            a, b = absolute(src), absolute(dst)
        except ReplayError as e:
            raise ReplayError(f"remap {item!r}: {e}") from None
        if a in out and out[a] != b:
            raise ReplayError(f"remap {item!r}: {a} is already remapped to {out[a]}")
        out[a] = b
    return out


@dataclass(frozen=True)
class ReplayOptions:
    """Validated replay options (see the module docstring)."""

    rate: float = 1.0
    loop: bool = False
    start_s: float = 0.0
    topics: tuple = ()
    remap: dict = field(default_factory=dict)
    clock: bool = True

    def __post_init__(self):
        if not (self.rate > 0) or self.rate == float("inf"):
            raise ReplayError(f"rate must be a finite number > 0, got {self.rate!r}")
        if not (self.start_s >= 0) or self.start_s == float("inf"):
            raise ReplayError(f"start must be a finite number of seconds >= 0, got {self.start_s!r}")
        object.__setattr__(self, "topics", tuple(absolute(t) for t in self.topics))
        object.__setattr__(self, "remap", {absolute(a): absolute(b) for a, b in dict(self.remap).items()})


def playlist(path) -> list[str]:
    """The bags to play: ``path`` itself, or the ``*.mcap`` files of a folder in name order
    (``*.recovered.mcap`` copies are played instead of their originals)."""
    p = Path(path)
    if p.is_dir():
        bags = sorted(str(b) for b in p.glob("*.mcap"))
        recovered = {b[: -len(".recovered.mcap")] + ".mcap" for b in bags if b.endswith(".recovered.mcap")}
        bags = [b for b in bags if b not in recovered]
        if not bags:
            raise ReplayError(f"replay: folder {p} holds no .mcap bag")
        return bags
    if not p.exists():
        raise ReplayError(f"replay: {p} does not exist")
    return [str(p)]


@dataclass(frozen=True)
class TopicPlan:
    """One played topic: recorded name, published name, type, QoS dict."""

    recorded: str
    published: str
    msg_type: str
    qos: dict


@dataclass(frozen=True)
class Scheduled:
    """One message to publish ``due_s`` after its bag's playback started."""

    due_s: float
    log_time_ns: int
    recorded: str
    published: str
    data: bytes


def replay_qos(profiles: list) -> dict:
    """The QoS to publish a topic with, from its offered profiles (rosbag2's player rule:
    reliable/transient-local only if every publisher offered it; the deepest history).

    Returns a profile dict (:func:`lfd_nodes.bag.qos.qos_profile` keys)."""
    if not profiles:
        return dict(DEFAULT_QOS)
    reliable = all(p["reliability"] == "reliable" for p in profiles)
    latched = all(p["durability"] == "transient_local" for p in profiles)
    keep_all = any(p["history"] == "keep_all" for p in profiles)
    depth = max(int(p["depth"]) for p in profiles) or DEFAULT_QOS["depth"]
    first = profiles[0]
    return qos_profile(
        history="keep_all" if keep_all else "keep_last",
        depth=depth,
        reliability="reliable" if reliable else "best_effort",
        durability="transient_local" if latched else "volatile",
        deadline=first["deadline"], lifespan=first["lifespan"], liveliness=first["liveliness"],
        liveliness_lease_duration=first["liveliness_lease_duration"],
    )


def is_unset_duration(d: dict) -> bool:
    """Unspecified or infinite: leave the rclpy default."""
    return d == DURATION_UNSPECIFIED or d == DURATION_INFINITE


def plan_topics(bag_topics: dict, options: ReplayOptions, *, path: str = "") -> list[TopicPlan]:
    """Which of a bag's topics to play and how.

    Parameters
    ----------
    bag_topics : dict
        ``Bag.topics`` (name -> TopicInfo with ``msg_type`` and ``offered_qos``).
    """
    names = list(bag_topics)
    if options.topics:
        unknown = [t for t in options.topics if t not in bag_topics]
        if unknown:
            raise ReplayError(f"replay: {path} has no topic {unknown} (topics: {sorted(names)})")
        names = [t for t in names if t in options.topics]
    if options.clock:
        names = [t for t in names if t != CLOCK_TOPIC]
    unplayed = [t for t in options.remap if t not in names]
    if unplayed:
        why = ("not played" if all(t in bag_topics for t in unplayed) else "not in the bag")
        raise ReplayError(f"replay: cannot remap {unplayed}: {why} (played topics of {path}: {sorted(names)})")
    published = {}
    out = []
    for name in names:
        target = options.remap.get(name, name)
        if options.clock and target == CLOCK_TOPIC:
            raise ReplayError(f"replay: remapping {name} onto {CLOCK_TOPIC} clashes with the replayed clock "
                              "(use --no-clock)")
        if target in published:
            raise ReplayError(f"replay: {name} and {published[target]} would both be published on {target}")
        published[target] = name
        info = bag_topics[name]
        out.append(TopicPlan(name, target, info.msg_type, replay_qos(info.offered_qos)))
    return out


def schedule(messages, plans: list[TopicPlan], options: ReplayOptions) -> Iterator[Scheduled]:
    """The messages of one bag with their due times.

    Parameters
    ----------
    messages : iterable of (topic, msg_type, log_time_ns, data)
        In file order (``Bag.messages()``).
    """
    by_topic = {p.recorded: p.published for p in plans}
    selected = [(int(t), i, topic, data) for i, (topic, _type, t, data) in enumerate(messages) if topic in by_topic]
    if not selected:
        return
    selected.sort(key=lambda m: (m[0], m[1]))  # log-time order; ties keep file order
    first = selected[0][0]
    skip_before = first + int(round(options.start_s * 1e9))
    origin = None
    for t, _i, topic, data in selected:
        if t < skip_before:
            continue
        if origin is None:
            origin = t
        yield Scheduled((t - origin) / 1e9 / options.rate, t, topic, by_topic[topic], bytes(data))


def load_bag(path: str, options: ReplayOptions):
    """Open one bag of the playlist: ``(plans, scheduled list)``.

    Raises BagError subclasses naming the file (unreadable, truncated: run
    ``recover`` first) and ReplayError for an unknown topic."""
    bag = open_bag(path)
    try:
        plans = plan_topics(bag.topics, options, path=path)
        return plans, list(schedule(bag.messages(), plans, options))
    finally:
        bag.close()

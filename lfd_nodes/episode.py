"""The episode protocol (DESIGN.md §3), as plain data.

The `sim` node owns episodes: at a demonstration or trial boundary it
publishes an :class:`EpisodeNotice` on the ``episode`` topic (std_msgs/String
carrying JSON, transient-local so a late joiner sees the current one), waits
until every subscriber has acknowledged it, and only then publishes the
episode's first tick. Every stateful node (filter history, GMRa's forward
variable, the teacher's random stream, the recorder's bag) resets on
``start`` before it answers any tick of the new episode; the node loop
dispatches the episode topic before data topics to keep that order.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

EPISODE_TOPIC = "episode"
SCHEMA_VERSION = 1


class EpisodeError(ValueError):
    """An episode notice that cannot be parsed; the message says why."""


@dataclass(frozen=True)
class EpisodeNotice:
    """One boundary of an episode.

    Attributes
    ----------
    event : "start" or "end".
    index : episode number within the run (0-based).
    stamp_ns : sim time of the episode's first tick ("start") or of the
        tick after its last ("end"), integer nanoseconds.
    rig : rig name.
    seed : the seed every random stream of the episode derives from.
    initial_condition : what the rig was reset to (rig-specific JSON).
    split : "train", "query" or "test" (dataset role; "" when not a dataset).
    pacing : "realtime" or "lockstep".
    command_delay_ticks : d of DESIGN.md §3.
    outcome : on "end": "success", "timeout", or "aborted".
    deterministic : on "end": False when a lockstep wait timed out.
    published : on "end": messages the sim published per topic this episode.
    received : on "end": commands the sim took per input topic, stamped within this
        episode (in lockstep, every command it waited for): what a recorder of those
        topics must hold at least. Absent from notices before 2026-12-21 (default {}).
    extra : anything else the run attaches (operator profile, task parameter).
    """

    event: str
    index: int
    stamp_ns: int
    rig: str = ""
    seed: int = 0
    initial_condition: object = None
    split: str = ""
    pacing: str = ""
    command_delay_ticks: int = 0
    outcome: str = ""
    deterministic: bool = True
    published: dict = field(default_factory=dict)
    received: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)

    def to_json(self) -> str:
        d = asdict(self)
        d["schema_version"] = SCHEMA_VERSION
        return json.dumps(d, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> "EpisodeNotice":
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise EpisodeError(f"episode notice is not JSON: {e}: {text[:80]!r}") from None
        if not isinstance(d, dict):
            raise EpisodeError(f"episode notice is not a JSON object: {text[:80]!r}")
        version = d.pop("schema_version", None)
        if version != SCHEMA_VERSION:
            raise EpisodeError(
                f"episode notice has schema_version {version!r}, this build reads {SCHEMA_VERSION}")
        if d.get("event") not in ("start", "end"):
            raise EpisodeError(f"episode notice event must be 'start' or 'end', got {d.get('event')!r}")
        try:
            return cls(**d)
        except TypeError as e:
            raise EpisodeError(f"episode notice has unexpected fields: {e}") from None

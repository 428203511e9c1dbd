"""The ``lfd_demo`` metadata record: what a demonstration bag is, in one versioned record.

Stored as one MCAP metadata record named ``lfd_demo`` whose values are all
strings (MCAP metadata is string to string): strings as they are, everything
else JSON-encoded. ``schema_version`` says how to read the rest; a reader
meeting a newer version refuses it with a clear message rather than guess.

The recorder writes the record when recording starts (``outcome`` =
``"recording"``) and again at the end with the final counts; readers take the
last record of the name, so a killed recording still says what it was.
"""

import dataclasses
import hashlib
import json
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from .errors import MetadataError

RECORD_NAME = "lfd_demo"
SCHEMA_VERSION = "1"
SPLITS = ("train", "query", "test")
#: ``split`` of a manual recording that belongs to no dataset.
NO_SPLIT = ""

# Fields stored as plain strings; every other field is JSON.
_STRING_FIELDS = ("rig", "split", "operator_profile", "outcome", "software_version", "config_hash")


@dataclass(frozen=True)
class DemoMetadata:
    """Facts about one demonstration (or evaluation trial) bag.

    Attributes
    ----------
    rig : str
        ``ball_in_box``, ``pouring`` or ``table_assembly``.
    index : int
        Demonstration number within its dataset.
    split : str
        ``train``, ``query`` or ``test``; ``""`` for a manual recording outside a dataset.
    initial_condition : dict
        The rig's initial state (JSON-serialisable).
    task_parameter : object
        The task parameter (e.g. the leg frame of table assembly), JSON-serialisable, or None.
    operator_profile : str
        Which scripted teacher produced it.
    seed : int
    command_delay_ticks : int
        d of the lockstep protocol (DESIGN.md §3).
    outcome : str
        ``recording`` while in progress, then e.g. ``success``, ``failure``, ``timeout``.
    message_counts : dict
        topic -> messages recorded.
    losses : dict
        topic -> messages known lost (timeouts, drops).
    software_version : str
        Git SHA of the code that recorded it.
    config_hash : str
        :func:`config_hash` of the parameters used.
    start_ns, end_ns : int
        Sim-time stamps of the first and last tick recorded [ns].
    extra : dict
        Further string-valued facts, kept as they are.
    """

    rig: str
    index: int
    split: str
    initial_condition: dict = field(default_factory=dict)
    task_parameter: object = None
    operator_profile: str = ""
    seed: int = 0
    command_delay_ticks: int = 2
    outcome: str = "recording"
    message_counts: dict = field(default_factory=dict)
    losses: dict = field(default_factory=dict)
    software_version: str = "unknown"
    config_hash: str = ""
    start_ns: int = 0
    end_ns: int = 0
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.split not in SPLITS and self.split != NO_SPLIT:
            raise MetadataError(f"{RECORD_NAME}: split {self.split!r} is not one of {SPLITS} (or '' outside a dataset)")
        for name in ("index", "seed", "command_delay_ticks", "start_ns", "end_ns"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool):
                raise MetadataError(f"{RECORD_NAME}: {name} {value!r} is not an int")
        for name in _STRING_FIELDS:
            if not isinstance(getattr(self, name), str):
                raise MetadataError(f"{RECORD_NAME}: {name} {getattr(self, name)!r} is not a str")

    def to_record(self):
        """The metadata record's string map, ``schema_version`` included."""
        out = {"schema_version": SCHEMA_VERSION}
        for f in dataclasses.fields(self):
            if f.name == "extra":
                continue
            value = getattr(self, f.name)
            if f.name in _STRING_FIELDS:
                out[f.name] = value
            else:
                try:
                    out[f.name] = json.dumps(value, sort_keys=True, allow_nan=False)
                except (TypeError, ValueError) as exc:
                    raise MetadataError(f"{RECORD_NAME}: {f.name} {value!r} is not JSON-serialisable: {exc}") from exc
        for key, value in self.extra.items():
            if key in out or not isinstance(value, str):
                raise MetadataError(f"{RECORD_NAME}: extra entry {key!r}={value!r} clashes with a field or is not a str")
            out[key] = value
        return out

    @classmethod
    def from_record(cls, record, *, source="metadata record"):
        """Rebuild from a record's string map.

        Parameters
        ----------
        record : dict of str
        source : str
            Names the bag in error messages.

        Raises
        ------
        MetadataError
            If ``schema_version`` is missing or newer than this code, a field
            is missing, or a value is not the JSON it should be.
        """
        version = record.get("schema_version")
        if version is None:
            raise MetadataError(f"{source}: {RECORD_NAME} has no schema_version")
        if version != SCHEMA_VERSION:
            try:
                newer = int(version) > int(SCHEMA_VERSION)
            except ValueError:
                newer = False
            hint = "written by newer lfd_nodes; update this checkout" if newer else "not a version this code knows"
            raise MetadataError(f"{source}: {RECORD_NAME} schema_version {version!r} is {hint} (this code reads {SCHEMA_VERSION!r})")
        kwargs = {}
        names = [f.name for f in dataclasses.fields(cls) if f.name != "extra"]
        for name in names:
            if name not in record:
                if name in ("rig", "index", "split"):
                    raise MetadataError(f"{source}: {RECORD_NAME} has no {name!r}")
                continue
            text = record[name]
            if name in _STRING_FIELDS:
                kwargs[name] = text
                continue
            try:
                kwargs[name] = json.loads(text)
            except (TypeError, ValueError) as exc:
                raise MetadataError(f"{source}: {RECORD_NAME} {name}={text!r} is not JSON: {exc}") from exc
        kwargs["extra"] = {k: v for k, v in record.items() if k not in names and k != "schema_version"}
        try:
            return cls(**kwargs)
        except TypeError as exc:
            raise MetadataError(f"{source}: {RECORD_NAME} does not build a DemoMetadata: {exc}") from exc

    def replace(self, **changes):
        """A copy with some fields changed (e.g. the final outcome and counts)."""
        return dataclasses.replace(self, **changes)


#: The metadata record ``recover`` writes into the bag it rebuilds (lfd_nodes.bag.tools.recover_bag).
RECOVERY_RECORD = "lfd_recovery"


def recovery_bytes_lost(metadata) -> str | None:
    """The bytes of its source a bag written by ``recover`` lost (as recorded), or None when the
    bag was not recovered or lost nothing: what both ``bag info`` and the dataset loader say."""
    info = metadata.get(RECOVERY_RECORD)
    if not info:
        return None
    lost = info.get("bytes_lost", "?")
    return None if str(lost) == "0" else lost


def read_demo_metadata(bag):
    """The :class:`DemoMetadata` of an opened bag (the last ``lfd_demo`` record).

    Raises
    ------
    MetadataError
        If the bag has no ``lfd_demo`` record or it does not parse.
    """
    record = bag.metadata.get(RECORD_NAME)
    if record is None:
        raise MetadataError(f"{bag.path}: no {RECORD_NAME!r} metadata record (records: {sorted(bag.metadata)})")
    return DemoMetadata.from_record(record, source=bag.path)


def git_sha(path=None):
    """SHA of the checkout's HEAD (``+dirty`` appended when files differ), or ``"unknown"``.

    Parameters
    ----------
    path : path-like, optional
        A folder inside the repository; defaults to this package's folder.
    """
    cwd = Path(path) if path is not None else Path(__file__).resolve().parent
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=cwd, capture_output=True, text=True, timeout=5, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return sha + ("+dirty" if dirty else "") if sha else "unknown"


def config_hash(config):
    """SHA-256 (hex) of a configuration dict's canonical JSON (sorted keys, no spaces).

    Raises
    ------
    MetadataError
        If the configuration is not JSON-serialisable.
    """
    try:
        text = json.dumps(config, sort_keys=True, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise MetadataError(f"configuration is not JSON-serialisable for hashing: {exc}") from exc
    return hashlib.sha256(text.encode("utf-8")).hexdigest()

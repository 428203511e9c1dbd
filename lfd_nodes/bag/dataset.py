"""A dataset folder of demonstration bags, resampled to the learning rate (DESIGN.md §3, §4).

:func:`load_dataset` reads every ``*.mcap`` of a folder (sorted by name),
keeps the bags whose ``lfd_demo`` metadata has the requested ``split``, and
puts each demonstration on a time grid at the learning rate:

- **inputs**: the wrench of ``ft_sensor/compensated`` (Fx, Fy, Fz [N],
  Tx, Ty, Tz [N m]);
- **outputs**: the commanded joint velocities, ``velocity`` of
  ``robot/joint_command`` [rad/s], in the order of ``joint_states``;
- **q**: the measured joint positions of ``joint_states`` [rad] (the pouring
  rig learns q(t) → q(t+1)).

Resampling
----------
The bags tick at 1 kHz; the learning period is ``T = 1/rate_hz``. Grid point
``k`` of a demonstration covers the samples stamped in
``[t0 + k T, t0 + (k+1) T)``, where ``t0`` is the first stamp every needed
topic has reached; only complete periods are kept. With
``decimation="mean"`` (the default) inputs and outputs are the **mean over
the period**: a boxcar anti-alias filter before taking one sample in
``T / dt``, which a controller reproduces online by averaging its last
``T / dt`` inputs (DESIGN.md §3: "controllers decimate their input the same
way"). With ``decimation="sample"`` they are the value at the period's last
tick, i.e. the already low-passed signal taken at the grid. ``q`` is always
taken at the period's last tick: it is a state, and a mean would lag it by
half a period and blur q(t) → q(t+1). Each grid point is stamped with the
stamp of that last tick.

What is never read
------------------
``task/...`` topics (the ground truth a person watching the scene has,
DESIGN.md §2) are never decoded and cannot be asked for: the learner may not
use them. A model learned from bags with them stripped is identical.

Errors
------
Every problem raises :class:`DatasetError` naming the file and what is wrong:
no bags, no bag of the split, a bag missing a topic, non-finite samples, a
gap longer than a learning period, an unreadable or truncated bag (with the
command that recovers it). A dataset is never silently repaired.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lfd_nodes import topics as topic_names

from .errors import BagError, BagTruncatedError
from .metadata import read_demo_metadata, recovery_bytes_lost
from .reader import JOINT_STATE_TYPE, WRENCH_TYPE, Bag, read_joint_states, read_wrench
from lfd_nodes.signal.ft_filter_core import MAX_READING   # the filter's bound on a sample, for a demo's wrench too

WRENCH_NAMES = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
DECIMATIONS = ("mean", "sample")
#: Topics under this prefix hold ground truth the learner may not read (DESIGN.md §2).
FORBIDDEN_PREFIX = "task/"


class DatasetError(BagError):
    """A dataset folder cannot be turned into training data; the message names the file."""


@dataclass(frozen=True, eq=False)
class Dataset:
    """Demonstrations on a common grid, stacked (hmmlearn convention: one array plus ``lengths``).

    Attributes
    ----------
    inputs : numpy.ndarray, shape (N, 6)
        Wrench per grid point (Fx, Fy, Fz [N], Tx, Ty, Tz [N m]).
    outputs : numpy.ndarray, shape (N, J)
        Commanded joint velocities [rad/s].
    q : numpy.ndarray, shape (N, J)
        Measured joint positions at the grid points [rad].
    stamps_ns : numpy.ndarray, shape (N,), int64
        Sim-time stamp of each grid point (its period's last tick) [ns].
    lengths : numpy.ndarray, shape (M,), int
        Grid points per demonstration, in bag order.
    input_names : tuple of str, length 6
    output_names : tuple of str, length J
        ``<joint>/velocity``.
    joint_names : tuple of str, length J
    rate_hz : float
        Learning rate.
    decimation : str
        ``"mean"`` or ``"sample"`` (see the module notes).
    topics : dict
        ``{"inputs": ..., "outputs": ..., "joint_states": ...}``: the bag topics read (of the first bag).
    bags : tuple of str
        Source bag paths.
    sha256 : tuple of str
        SHA-256 (hex) of each bag file.
    metadata : tuple of DemoMetadata
        The ``lfd_demo`` record of each bag.
    notes : tuple of str
        What a learner should say about the bags it learns from: each bag rewritten by
        ``recover`` from a cut recording (bytes lost, its outcome if never written), which may
        end before its task did (:func:`recovery_note`).
    """

    inputs: np.ndarray
    outputs: np.ndarray
    q: np.ndarray
    stamps_ns: np.ndarray
    lengths: np.ndarray
    input_names: tuple
    output_names: tuple
    joint_names: tuple
    rate_hz: float
    decimation: str
    topics: dict
    bags: tuple
    sha256: tuple
    metadata: tuple
    notes: tuple = ()

    @property
    def n_demos(self) -> int:
        return len(self.lengths)

    @property
    def n_samples(self) -> int:
        return int(self.lengths.sum())

    def demo_slices(self) -> list:
        """One ``slice`` into the stacked arrays per demonstration."""
        ends = np.cumsum(self.lengths)
        return [slice(int(e - n), int(e)) for e, n in zip(ends, self.lengths)]


# ----------------------------------------------------------------------------- helpers
def recover_advice(path) -> str:
    return (f"run `scripts/bag.sh recover {path} OUT.mcap` (or `python -m lfd_nodes.bag recover {path} OUT.mcap`) "
            "and put the recovered bag in the dataset instead")


def check_rig(path, meta, rig) -> None:
    """Refuse a demonstration of another rig by name (``rig`` None: any rig)."""
    if rig is not None and meta.rig != rig:
        raise DatasetError(f"{path}: a {meta.rig!r} demonstration in a dataset learned for rig {rig!r}")


def recovery_note(path, bag, meta) -> str | None:
    """A line about a bag that ``recover`` rewrote from a cut recording, or None: the bytes lost
    and, when the recording never wrote its outcome, that it may end before its task did."""
    lost = recovery_bytes_lost(bag.metadata)
    if lost is None:
        return None
    unfinished = "; its outcome was never written, so it may end before its task did" \
        if meta.outcome in ("", "recording", None) else ""
    return f"{Path(path).name} was recovered from a cut recording ({lost} bytes lost{unfinished})"


def is_forbidden_topic(name: str) -> bool:
    """True for ``task/...`` under any namespace (``/rig/task/events``)."""
    bare = name.lstrip("/")
    return bare.startswith(FORBIDDEN_PREFIX) or f"/{FORBIDDEN_PREFIX}" in f"/{bare}"


def resolve_topic(available, name: str, path) -> str:
    """The bag topic for a relative ``name`` (``/name`` or ``/<ns>/name``), or an absolute one as is.

    Raises
    ------
    DatasetError
        If the name is a ``task/...`` topic, is absent, or matches several namespaced topics.
    """
    if is_forbidden_topic(name):
        raise DatasetError(f"{path}: topic {name!r} is ground truth (task/...), which the learner may not read (DESIGN.md §2)")
    if name.startswith("/"):
        found = [name] if name in available else []
    else:
        found = [t for t in available if t == "/" + name or t.endswith("/" + name)]
    if not found:
        raise DatasetError(f"{path}: no topic {name!r} (topics: {sorted(available)})")
    if len(found) > 1:
        raise DatasetError(f"{path}: topic {name!r} is ambiguous, it matches {sorted(found)}; pass the full name")
    return found[0]


def _check_finite(path, topic, stamps, values, columns, limit=None):
    """Refuse non-finite samples (and, with ``limit``, samples whose magnitude exceeds it), naming
    the first one."""
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(values) | (False if limit is None else np.abs(values) > limit)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        what = "not finite" if limit is None else f"not finite or beyond ±{limit:g}"
        raise DatasetError(
            f"{path}: {topic} message {row} (stamp {int(stamps[row])} ns) has {values[row, col]} in {columns[col]}; "
            f"{int(bad.any(axis=1).sum())} message(s) are {what} — never trained on")


def _sorted(stamps, *arrays):
    order = np.argsort(stamps, kind="stable")
    return (stamps[order],) + tuple(a[order] for a in arrays)


def _bins(path, topic, stamps, t0, period_ns, n_bins):
    """Period index of every sample kept and the index of the last sample of each period."""
    index = (stamps - t0) // period_ns
    keep = (index >= 0) & (index < n_bins)
    index = index[keep]
    counts = np.bincount(index, minlength=n_bins)
    empty = np.flatnonzero(counts == 0)
    if empty.size:
        k = int(empty[0])
        raise DatasetError(
            f"{path}: {topic} has no sample in learning period {k} "
            f"([{t0 + k * period_ns}, {t0 + (k + 1) * period_ns}) ns, {int(empty.size)} empty period(s)): "
            "a gap longer than a learning period; the bag lost data")
    last = np.cumsum(counts) - 1
    return keep, index, counts, last


def _decimate(values, keep, index, counts, last, how):
    values = values[keep]
    if how == "sample":
        return values[last]
    sums = np.zeros((len(counts), values.shape[1]))
    np.add.at(sums, index, values)
    return sums / counts[:, None]


def _file_sha256(buf) -> str:
    return hashlib.sha256(buf).hexdigest()


def open_demo_bag(path):
    """(Bag, sha256) of a demonstration bag; a truncated or unreadable one is a DatasetError
    naming it, with the recover command."""
    try:
        buf = Path(path).read_bytes()
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read the bag ({exc.strerror or exc})") from exc
    try:
        bag = Bag(path, buf)
    except BagTruncatedError as exc:
        raise DatasetError(f"{path}: the bag is truncated or unfinished ({exc.__class__.__name__}); {recover_advice(path)}") from exc
    except BagError as exc:
        raise DatasetError(f"{path}: unreadable bag: {exc}; if it was cut short, {recover_advice(path)}") from exc
    return bag, _file_sha256(buf)


#: The frame each wrench topic a learner reads is published in (DESIGN.md §2): the filter's output
#: in base-aligned axes about the sensor, the sensor's raw reading in its own frame.
WRENCH_FRAMES = {topic_names.FT_COMPENSATED: topic_names.FRAME_FT_BASE_ALIGNED,
                 topic_names.FT_RAW: topic_names.FRAME_FT}


def check_wrench_frames(path, topic, frame_ids) -> None:
    """Refuse wrench messages in a frame other than their topic's (:data:`WRENCH_FRAMES`), by
    name: learning from a wrench in the wrong axes gives a model that is silently wrong."""
    want = WRENCH_FRAMES.get(str(topic).lstrip("/"))
    if want is None:
        return
    frames, counts = np.unique(np.asarray(frame_ids, dtype=object).astype(str), return_counts=True)
    bad = {str(f): int(c) for f, c in zip(frames, counts) if f != want}
    if bad:
        raise DatasetError(f"{path}: {topic} is in frame " + ", ".join(f"{f!r} ({c} messages)" for f, c in bad.items())
                           + f", expected {want!r}")


def _load_demo(bag, path, rate_hz, inputs, outputs, joint_states, decimation):
    available = bag.topics
    names = {"inputs": resolve_topic(available, inputs, path),
             "outputs": resolve_topic(available, outputs, path),
             "joint_states": resolve_topic(available, joint_states, path)}
    for role, want in (("inputs", WRENCH_TYPE), ("outputs", JOINT_STATE_TYPE), ("joint_states", JOINT_STATE_TYPE)):
        got = available[names[role]].msg_type
        if got != want:
            raise DatasetError(f"{path}: topic {names[role]} ({role}) has type {got}, expected {want}")
    try:
        w_t, wrench, w_frames = read_wrench(bag, names["inputs"])
        c_t, c_names, _, c_vel, _ = read_joint_states(bag, names["outputs"])
        j_t, j_names, j_pos, _, _ = read_joint_states(bag, names["joint_states"])
    except BagError as exc:
        raise DatasetError(f"{path}: {exc}") from exc
    check_wrench_frames(path, names["inputs"], w_frames)
    for topic, stamps in ((names["inputs"], w_t), (names["outputs"], c_t), (names["joint_states"], j_t)):
        if len(stamps) < 2:
            raise DatasetError(f"{path}: topic {topic} has {len(stamps)} message(s); a demonstration needs many")
    if sorted(c_names) != sorted(j_names):
        raise DatasetError(f"{path}: {names['outputs']} commands joints {c_names}, {names['joint_states']} has {j_names}")
    c_vel = c_vel[:, [c_names.index(n) for n in j_names]]
    _check_finite(path, names["inputs"], w_t, wrench, WRENCH_NAMES, limit=MAX_READING)   # as the filter
    _check_finite(path, names["outputs"], c_t, c_vel, [f"{n}/velocity" for n in j_names])
    _check_finite(path, names["joint_states"], j_t, j_pos, [f"{n}/position" for n in j_names])
    w_t, wrench = _sorted(w_t, wrench)
    c_t, c_vel = _sorted(c_t, c_vel)
    j_t, j_pos = _sorted(j_t, j_pos)

    dt_ns = int(np.median(np.diff(w_t)))
    period_ns = int(round(1e9 / rate_hz))
    if dt_ns <= 0 or period_ns < dt_ns:
        raise DatasetError(f"{path}: learning rate {rate_hz} Hz is above the bag's sample rate "
                           f"({1e9 / dt_ns if dt_ns > 0 else float('inf'):.1f} Hz on {names['inputs']})")
    t0 = int(max(w_t[0], c_t[0], j_t[0]))
    t_last = int(min(w_t[-1], c_t[-1], j_t[-1]))
    n_bins = (t_last - t0 + dt_ns) // period_ns
    if n_bins < 2:
        raise DatasetError(f"{path}: the topics overlap for {(t_last - t0) * 1e-9:.3f} s, "
                           f"shorter than two learning periods at {rate_hz} Hz")
    wk = _bins(path, names["inputs"], w_t, t0, period_ns, n_bins)
    ck = _bins(path, names["outputs"], c_t, t0, period_ns, n_bins)
    jk = _bins(path, names["joint_states"], j_t, t0, period_ns, n_bins)
    x = _decimate(wrench, *wk, decimation)
    y = _decimate(c_vel, *ck, decimation)
    q = _decimate(j_pos, *jk, "sample")
    stamps = w_t[wk[0]][wk[3]]
    return names, tuple(j_names), x, y, q, stamps


# ----------------------------------------------------------------------------- API
def dataset_bags(folder) -> list:
    """The ``*.mcap`` files of a dataset folder in name order; DatasetError naming the path when it
    does not exist, is a file (a bag given for its folder) or holds no bag."""
    folder = Path(folder)
    if not folder.exists():
        raise DatasetError(f"{folder}: no such dataset folder")
    if not folder.is_dir():
        raise DatasetError(f"{folder}: a file, not a dataset folder; give the folder of its bags "
                           f"({folder.parent})")
    paths = sorted(folder.glob("*.mcap"))
    if not paths:
        raise DatasetError(f"{folder}: no *.mcap bags in the dataset folder")
    return paths


def load_dataset(folder, *, split="train", rate_hz, inputs=topic_names.FT_COMPENSATED,
                 outputs=topic_names.JOINT_COMMAND, joint_states=topic_names.JOINT_STATES,
                 decimation="mean", rig=None) -> Dataset:
    """Read a dataset folder and resample every demonstration of ``split`` to ``rate_hz``.

    Parameters
    ----------
    folder : str or path-like
        A folder of ``*.mcap`` bags (e.g. ``data/ball_in_box/<name>``).
    split : str or None
        Keep the bags whose ``lfd_demo`` split is this (``train``, ``query``,
        ``test``, ``""`` for manual recordings); None keeps every bag.
    rate_hz : float
        Learning rate [Hz], at most the bags' rate.
    inputs : str
        WrenchStamped topic of the inputs, relative (``ft_sensor/compensated``,
        or ``ft_sensor/raw`` for the plain ``arm`` rig) or absolute.
    outputs : str
        JointState topic whose ``velocity`` is the output.
    joint_states : str
        JointState topic whose ``position`` is the measured q.
    decimation : {"mean", "sample"}
        Period mean (anti-alias boxcar) or the value at the period's last tick.
    rig : str, optional
        Refuse bags whose metadata names another rig.

    Returns
    -------
    Dataset

    Raises
    ------
    DatasetError
    """
    folder = Path(folder)
    if decimation not in DECIMATIONS:
        raise DatasetError(f"{folder}: decimation {decimation!r} is not one of {DECIMATIONS}")
    try:
        rate_hz = float(rate_hz)
    except (TypeError, ValueError):
        raise DatasetError(f"{folder}: rate_hz {rate_hz!r} is not a number") from None
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise DatasetError(f"{folder}: rate_hz {rate_hz!r} must be a positive number of Hz")
    for name in (inputs, outputs, joint_states):
        if is_forbidden_topic(name):
            raise DatasetError(f"{folder}: topic {name!r} is ground truth (task/...), which the learner may not read (DESIGN.md §2)")
    paths = dataset_bags(folder)
    kept, splits_seen, notes = [], {}, []
    for path in paths:
        bag, sha = open_demo_bag(path)
        try:
            meta = read_demo_metadata(bag)
        except BagError as exc:
            raise DatasetError(f"{path}: {exc}") from exc
        splits_seen[meta.split] = splits_seen.get(meta.split, 0) + 1
        if split is not None and meta.split != split:
            bag.close()
            continue
        check_rig(path, meta, rig)
        kept.append((path, bag, sha, meta))
        note = recovery_note(path, bag, meta)
        if note:
            notes.append(note)
    if not kept:
        seen = ", ".join(f"{n} {s!r}" for s, n in sorted(splits_seen.items()))
        raise DatasetError(f"{folder}: no bag of split {split!r} among {len(paths)} bag(s) ({seen})")
    xs, ys, qs, ts, lengths, first = [], [], [], [], [], None
    for path, bag, _, _ in kept:
        with bag:
            names, joints, x, y, q, stamps = _load_demo(bag, path, rate_hz, inputs, outputs, joint_states, decimation)
        if first is None:
            first = (names, joints)
        elif joints != first[1]:
            raise DatasetError(f"{path}: joints {list(joints)}, the first bag {kept[0][0].name} has {list(first[1])}")
        xs.append(x)
        ys.append(y)
        qs.append(q)
        ts.append(stamps)
        lengths.append(len(x))
    names, joints = first
    return Dataset(
        inputs=np.concatenate(xs), outputs=np.concatenate(ys), q=np.concatenate(qs),
        stamps_ns=np.concatenate(ts).astype(np.int64), lengths=np.asarray(lengths, dtype=int),
        input_names=WRENCH_NAMES, output_names=tuple(f"{j}/velocity" for j in joints), joint_names=joints,
        rate_hz=rate_hz, decimation=decimation, topics=names,
        bags=tuple(str(p) for p, _, _, _ in kept), sha256=tuple(s for _, _, s, _ in kept),
        metadata=tuple(m for _, _, _, m in kept), notes=tuple(notes),
    )


__all__ = ["Dataset", "DatasetError", "load_dataset", "resolve_topic", "is_forbidden_topic", "WRENCH_NAMES"]

"""Force-based reproduction, one input sample at a time (thesis §4.3.2–4.3.3).

:class:`GMRaPolicy` turns the stream of compensated wrenches (1 kHz, frame
``ft_sensor_base_aligned``) into joint-velocity commands with a model
learned by the learner (DESIGN.md §3, "Time and rates"):

1. keep the selected wrench components (``PolicySpec.selected_inputs``);
2. decimate to the model's learning rate exactly as the learner resampled its
   bags (:mod:`lfd_nodes.bag.dataset`): period ``j`` holds the samples whose
   control tick ``m`` (counted from the first sample after
   :meth:`GMRaPolicy.reset`) satisfies ``j N <= m < (j + 1) N``,
   ``N = control_rate_hz / learning_rate_hz``, and is reduced to its MEAN
   (``"decimation": "mean"``, the learner's default: a boxcar anti-alias
   filter) or to its last sample (``"sample"``), whichever the model header
   says;
3. standardise with the stored scaling, step the model once per period (at
   the period's last tick), un-standardise, clip to the joint velocity
   limits, and hold that output until the next period is complete. Before the
   first period of an episode is complete the output is zero. (The learner
   pairs the inputs and outputs of one period; causally, the output of
   period ``j`` is commanded during period ``j + 1``.)

Models (``kind`` from the model file): ``GaussianHMM`` → GMRa, Eq. (4.11),
with the forward variable as memory; ``GaussianMixture`` → plain GMR,
Eq. (4.5), every step independent (the baseline); and
``LocallyWeightedRegression`` → Eq. (4.2). HMM and GMM are over the joint
space ``[selected inputs, outputs]`` of standardised columns; LWR maps the
standardised inputs to the standardised outputs.

Also here, pure so a test can drive them tick by tick: :class:`InputValidator`
(what the controller refuses to feed its model) and :class:`Watchdog`
(stale input → zero velocity).

The model-header keys a controller reads (``header_extra`` of
:func:`lfd_nodes.learning.model_io.save_model`, as :mod:`lfd_nodes.jobs.learn`
writes it) are read and validated in ONE place, :meth:`PolicySpec.from_header`;
:meth:`PolicySpec.to_header` writes them; :data:`HEADER_KEYS` lists them.
"""
from __future__ import annotations

import math
import numbers
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from lfd_nodes.bag.dataset import DECIMATIONS, WRENCH_NAMES
from lfd_nodes.learning.errors import LearningError, ModelFileError
from lfd_nodes.learning.gmr import GMRa
from lfd_nodes.sim.kinematics import ARM_JOINTS
from lfd_nodes.topics import FRAME_FT_BASE_ALIGNED

__all__ = ["WRENCH_COMPONENTS", "DECIMATIONS", "HEADER_KEYS", "PolicySpec",
           "GMRaPolicy", "InputValidator", "Rejection", "Watchdog"]

#: Names of the compensated wrench components, in message order (N, N·m).
WRENCH_COMPONENTS = WRENCH_NAMES
#: An output column ``<joint>/velocity`` is that joint's velocity, rad/s (commanded as is).
_VELOCITY_SUFFIX = "/velocity"
#: An output column ``<joint>/pose_lead`` is the joint's angle since the episode start, rad, that the
#: demonstrated arm reached ``output_lead_s`` later (the intended pose, :func:`lfd_nodes.jobs.learn.pose_lead`);
#: the policy servoes its own integrated command to it (see :class:`GMRaPolicy`).
_POSE_SUFFIX = "/pose_lead"
OUTPUT_KINDS = {"velocity": _VELOCITY_SUFFIX, "pose": _POSE_SUFFIX}
#: Prefix of a wrench rate candidate: ``dTy`` is the rate of ``Ty`` over ``features.rate_window_s``.
RATE_PREFIX = "d"
RATE_NAMES = tuple(RATE_PREFIX + n for n in WRENCH_NAMES)

#: The model-header keys (dotted paths into ``header_extra``) a controller
#: reads, and what they must hold.
HEADER_KEYS = {
    "learning_rate_hz": "float > 0, dividing the control rate: one model step per learning period",
    "decimation": f"one of {list(DECIMATIONS)}: each learning sample is the mean over its period, "
                  "or the value at the period's last tick",
    "features.selected": f"list of distinct names from {list(WRENCH_NAMES)}: the model's input columns, in order",
    "features.outputs": "list of distinct '<joint>/velocity' (rad/s) or, all of them, '<joint>/pose_lead' (rad) "
                        "names: the model's output columns, in order",
    "scaling.mean": "I+O floats, per column of [features.selected, features.outputs]: model data = (raw - mean) / scale",
    "scaling.scale": "I+O floats > 0, same columns",
}
# Optional: "features.rate_window_s" (s; needed when features.selected names a rate 'dFx'..'dTz'),
# "servo.gain_per_s" (1/s; the pose servo's gain, default DEFAULT_SERVO_GAIN_PER_S).
#: Gain [1/s] of the servo from the policy's own integrated command to a pose output: the
#: teleoperation's arm-to-handle servo of the demonstrations (teachers/haptic_device.PoseMapping, 12/s),
#: so the arm follows a learned pose with the lag it had when it was demonstrated.
DEFAULT_SERVO_GAIN_PER_S = 12.0
# Checked when present: they must agree with the layout above.
_OPTIONAL_LAYOUT_KEYS = ("features.columns", "scaling.columns", "features.input_columns",
                         "features.output_columns")

_MODEL_KINDS = ("GaussianHMM", "GaussianMixture", "LocallyWeightedRegression")
_MISSING = object()


def _fail(key, problem):
    raise ModelFileError(f"model header key {key!r} {problem}")


def _lookup(extra, path):
    node = extra
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return _MISSING
        node = node[part]
    return node


def _float_list(key, value, length):
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or len(value) != length:
        _fail(key, f"must be a list of {length} numbers, got {value!r}")
    if any(isinstance(v, bool) or not isinstance(v, numbers.Real) for v in value):
        _fail(key, f"must hold numbers only, got {value!r}")
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        _fail(key, f"must be finite, got {value!r}")
    return arr


def rate_window_periods(rate_hz, window_s) -> int:
    """Learning periods spanned by a wrench rate of ``window_s`` at ``rate_hz`` (at least 1): the
    one rule for the learner (:func:`lfd_nodes.jobs.learn.candidate_inputs`) and the controller."""
    return max(1, int(round(window_s * rate_hz)))


@dataclass(frozen=True, eq=False)
class PolicySpec:
    """What a controller must know about a learned model besides its parameters.

    Attributes
    ----------
    learning_rate_hz : float
        Rate of the learning samples (Hz); the model steps once per sample.
    selected_inputs : tuple of str
        Model input columns, names from :data:`WRENCH_COMPONENTS`.
    outputs : tuple of str
        Model output columns: joint names, each column that joint's velocity (rad/s).
    scale_mean, scale_std : ndarray, shape (I + O,)
        Per column of ``[selected_inputs, outputs]``, raw units; the model
        sees ``(raw - mean) / std`` (header ``scaling.mean``, ``scaling.scale``).
    decimation : str
        One of :data:`DECIMATIONS`.

    Raises
    ------
    ModelFileError
        (a ``ValueError``) naming the header key and the bad value.
    """

    learning_rate_hz: float
    selected_inputs: tuple
    outputs: tuple
    scale_mean: np.ndarray
    scale_std: np.ndarray
    decimation: str = "mean"
    rate_window_s: float | None = None
    output_kind: str = "velocity"
    servo_gain_per_s: float = DEFAULT_SERVO_GAIN_PER_S
    input_index: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        rate = self.learning_rate_hz
        if isinstance(rate, bool) or not isinstance(rate, numbers.Real) or not math.isfinite(rate) or rate <= 0:
            _fail("learning_rate_hz", f"must be a number > 0, got {rate!r}")
        window = self.rate_window_s
        if window is not None and (isinstance(window, bool) or not isinstance(window, numbers.Real)
                                   or not math.isfinite(window) or not 0 < window <= 10.0
                                   or round(window * rate) < 1):
            _fail("features.rate_window_s", f"must be a number of s in (0, 10] spanning at least one learning "
                                            f"period (1/{rate!r} s), got {window!r}")
        candidates = WRENCH_NAMES + (RATE_NAMES if window is not None else ())
        inputs = self.selected_inputs
        if (not isinstance(inputs, (list, tuple)) or not inputs
                or any(n not in candidates for n in inputs) or len(set(inputs)) != len(inputs)):
            _fail("features.selected", f"must be a non-empty list of distinct names from "
                                       f"{list(candidates)}"
                                       f"{'' if window is not None else ' (rates need features.rate_window_s)'}"
                                       f", got {inputs!r}")
        if self.output_kind not in OUTPUT_KINDS:
            _fail("features.outputs", f"kind must be one of {list(OUTPUT_KINDS)}, got {self.output_kind!r}")
        gain = self.servo_gain_per_s
        if isinstance(gain, bool) or not isinstance(gain, numbers.Real) or not math.isfinite(gain) or gain <= 0:
            _fail("servo.gain_per_s", f"must be a number > 0 (1/s), got {gain!r}")
        outputs = self.outputs
        if (not isinstance(outputs, (list, tuple)) or not outputs
                or any(not isinstance(n, str) or not n for n in outputs) or len(set(outputs)) != len(outputs)):
            _fail("features.outputs", f"must name distinct joints, got {outputs!r}")
        if self.decimation not in DECIMATIONS:
            _fail("decimation", f"must be one of {list(DECIMATIONS)}, got {self.decimation!r}")
        n = len(inputs) + len(outputs)
        mean = _float_list("scaling.mean", self.scale_mean, n)
        std = _float_list("scaling.scale", self.scale_std, n)
        if np.any(std <= 0):
            _fail("scaling.scale", f"must be > 0 for every column, got {std.tolist()}")
        s = object.__setattr__
        s(self, "learning_rate_hz", float(rate))
        s(self, "selected_inputs", tuple(inputs))
        s(self, "outputs", tuple(outputs))
        s(self, "scale_mean", mean)
        s(self, "scale_std", std)
        s(self, "rate_window_s", None if window is None else float(window))
        s(self, "servo_gain_per_s", float(gain))
        # index into the per-period feature vector [wrench (6), rates (6)]
        s(self, "input_index", np.array([candidates.index(c) for c in inputs], dtype=np.intp))

    @property
    def rate_window_periods(self) -> int:
        """Learning periods spanned by a rate (0: no rates)."""
        return 0 if self.rate_window_s is None else rate_window_periods(self.learning_rate_hz, self.rate_window_s)

    @property
    def n_inputs(self) -> int:
        return len(self.selected_inputs)

    @property
    def n_outputs(self) -> int:
        return len(self.outputs)

    @property
    def columns(self) -> list:
        """Model columns as the learner names them: inputs, then ``<joint>/velocity`` (or ``/pose_lead``)."""
        return list(self.selected_inputs) + [j + OUTPUT_KINDS[self.output_kind] for j in self.outputs]

    @classmethod
    def from_header(cls, extra: dict, *, source=None) -> "PolicySpec":
        """Validate and read the controller's keys of a model header's ``extra``.

        Parameters
        ----------
        extra : dict
            ``model.header_extra_`` of a loaded model (the ``header_extra``
            given to ``save_model``); keys other than :data:`HEADER_KEYS`
            (and the layout keys checked when present) are ignored.
        source : str or path, optional
            The model file, named in error messages.

        Raises
        ------
        ModelFileError
            Naming the file, the missing or bad key and its value.
        """
        prefix = f"{source}: " if source is not None else ""
        try:
            if not isinstance(extra, dict):
                raise ModelFileError(f"model header extra must be a JSON object, got {type(extra).__name__}")
            missing = [k for k in HEADER_KEYS if _lookup(extra, k) is _MISSING]
            if missing:
                raise ModelFileError(
                    f"model header lacks key(s) {missing} that a controller needs "
                    f"(lfd_nodes.control.gmra_policy.HEADER_KEYS)")
            outputs = _lookup(extra, "features.outputs")
            kind = None
            if isinstance(outputs, list) and outputs and all(isinstance(o, str) for o in outputs):
                kinds = {k for k, suffix in OUTPUT_KINDS.items() if all(o.endswith(suffix) for o in outputs)}
                kind = kinds.pop() if len(kinds) == 1 else None
            if kind is None:
                _fail("features.outputs", f"must be a list of '<joint>{_VELOCITY_SUFFIX}' names, or of "
                                          f"'<joint>{_POSE_SUFFIX}' names (this controller commands joint "
                                          f"velocities), got {outputs!r}")
            window = _lookup(extra, "features.rate_window_s")
            gain = _lookup(extra, "servo.gain_per_s")
            suffix = OUTPUT_KINDS[kind]
            spec = cls(learning_rate_hz=extra["learning_rate_hz"],
                       selected_inputs=_lookup(extra, "features.selected"),
                       outputs=[o[: -len(suffix)] for o in outputs],
                       scale_mean=_lookup(extra, "scaling.mean"), scale_std=_lookup(extra, "scaling.scale"),
                       decimation=extra["decimation"], rate_window_s=None if window is _MISSING else window,
                       output_kind=kind, servo_gain_per_s=DEFAULT_SERVO_GAIN_PER_S if gain is _MISSING else gain)
            expected = spec.to_header()
            for key in _OPTIONAL_LAYOUT_KEYS:
                value = _lookup(extra, key)
                if value is not _MISSING and value != _lookup(expected, key):
                    _fail(key, f"is {value!r}, but features.selected and features.outputs give "
                               f"{_lookup(expected, key)!r}")
            return spec
        except ModelFileError as e:
            raise ModelFileError(f"{prefix}{e}") from None

    def to_header(self) -> dict:
        """The controller's keys in the learner's layout, to merge into
        ``save_model(..., header_extra=...)``."""
        i, n = self.n_inputs, self.n_inputs + self.n_outputs
        out = {"learning_rate_hz": self.learning_rate_hz, "decimation": self.decimation,
               "features": {"selected": list(self.selected_inputs), "outputs": self.columns[i:],
                            "columns": self.columns, "input_columns": list(range(i)),
                            "output_columns": list(range(i, n))},
               "scaling": {"columns": self.columns, "mean": self.scale_mean.tolist(),
                           "scale": self.scale_std.tolist()}}
        if self.rate_window_s is not None:
            out["features"]["rate_window_s"] = self.rate_window_s
        if self.output_kind == "pose":
            out["servo"] = {"gain_per_s": self.servo_gain_per_s}
        return out


class _LWRStep:
    """LWR behind the ``reset()/step(x)`` interface of :class:`GMRa` (no memory)."""

    def __init__(self, model):
        self.model = model

    def reset(self):
        pass

    def step(self, x):
        return self.model.predict(x[None, :])[0]


def _make_regressor(model, spec: PolicySpec, min_transition: float):
    kind = getattr(type(model), "_model_kind", type(model).__name__)
    n_in, n_out = spec.n_inputs, spec.n_outputs
    if kind in ("GaussianHMM", "GaussianMixture"):
        d = np.shape(getattr(model, "means_", None))
        if len(d) != 2 or d[1] != n_in + n_out:
            raise LearningError(
                f"{kind} has {d[-1] if d else '?'} features, but the header names {n_in} inputs "
                f"{list(spec.selected_inputs)} and {n_out} outputs {list(spec.outputs)}")
        return kind, GMRa(model, np.arange(n_in), np.arange(n_in, n_in + n_out),
                          min_transition=min_transition)
    if kind == "LocallyWeightedRegression":
        coefs = np.shape(getattr(model, "coefs_", None))
        if getattr(model, "n_features_in_", None) != n_in or len(coefs) != 3 or coefs[2] != n_out:
            raise LearningError(
                f"{kind} maps {getattr(model, 'n_features_in_', '?')} inputs to "
                f"{coefs[2] if len(coefs) == 3 else '?'} outputs, but the header names {n_in} inputs "
                f"and {n_out} outputs")
        return kind, _LWRStep(model)
    raise LearningError(f"model kind {kind!r} cannot drive this controller; expected one of {list(_MODEL_KINDS)}")



def check_rates_and_joints(control_rate_hz, learning_rate_hz, joint_names, velocity_limits, model_joints,
                           what="joints"):
    """The checks every model-driven policy makes at construction; returns
    ``(joint_names tuple, velocity limits array, control ticks per model step)``. Raises ``ValueError`` naming the problem:
    a control rate that is not a positive integer multiple of the model's learning rate
    (DESIGN §3: the controller decimates by a whole number of ticks), velocity limits that are
    not one positive value per joint, or model joints the robot does not have."""
    if not (math.isfinite(control_rate_hz) and control_rate_hz > 0):
        raise ValueError(f"control_rate_hz must be > 0, got {control_rate_hz!r}")
    ratio = control_rate_hz / learning_rate_hz
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9 * ratio:
        raise ValueError(
            f"control_rate_hz={control_rate_hz} must be an integer multiple of the model's "
            f"learning_rate_hz={learning_rate_hz}")
    joint_names = tuple(joint_names)
    limits = np.asarray(velocity_limits, dtype=float)
    if limits.shape != (len(joint_names),) or not np.all(np.isfinite(limits)) or np.any(limits <= 0):
        raise ValueError(f"velocity_limits must be {len(joint_names)} positive rad/s values, "
                         f"got {velocity_limits!r}")
    unknown = [j for j in model_joints if j not in joint_names]
    if unknown:
        raise ValueError(f"model {what} {unknown} are not joints of this robot {list(joint_names)}")
    return joint_names, limits, n

class GMRaPolicy:
    """Wrench stream at the control rate → held joint-velocity command.

    Parameters
    ----------
    model : GaussianHMM, GaussianMixture or LocallyWeightedRegression
        Fitted on standardised ``[selected inputs, outputs]`` (see module doc).
    spec : PolicySpec
    control_rate_hz : float, default 1000
        Rate of :meth:`update` calls; must be an integer multiple of
        ``spec.learning_rate_hz``.
    velocity_limits : array_like, shape (len(joint_names),)
        rad/s, symmetric bound on every commanded joint velocity.
    joint_names : sequence of str, default ``joint_1..joint_6``
        Joints of the command, in command order; ``spec.outputs`` must be
        among them, the others are commanded 0.
    min_transition : float, default 1e-4
        HMM only: the floor on transition and start probabilities that lets
        the forward variable leave a state it wrongly settled in (the
        recovery when the ball overshoots the hole, thesis §4.3.3.2); see
        :class:`lfd_nodes.learning.gmr.GMRa`.

    Attributes
    ----------
    kind : str
        Model kind.
    period_ticks : int
        ``N``, control ticks per learning period.
    n_steps : int
        Model steps since the last :meth:`reset`.
    """

    def __init__(self, model, spec: PolicySpec, *, control_rate_hz: float = 1000.0, velocity_limits,
                 joint_names=ARM_JOINTS,
                 min_transition: float = 1e-4):
        self.joint_names, limits, n = check_rates_and_joints(
            control_rate_hz, spec.learning_rate_hz, joint_names, velocity_limits, spec.outputs, "outputs")
        self.spec = spec
        self.kind, self._regressor = _make_regressor(model, spec, min_transition)
        self.control_rate_hz = float(control_rate_hz)
        self.period_ticks = n
        self.velocity_limits = limits
        self._dt_ns = 1e9 / control_rate_hz
        self._out_cols = np.array([self.joint_names.index(j) for j in spec.outputs], dtype=np.intp)
        self._in_idx = spec.input_index
        self._window = spec.rate_window_periods
        self._pose = spec.output_kind == "pose"
        self._dt_s = 1.0 / control_rate_hz
        self._sample = spec.decimation == "sample"
        i = spec.n_inputs
        self._in_mean, self._in_std = spec.scale_mean[:i], spec.scale_std[:i]
        self._out_mean, self._out_std = spec.scale_mean[i:], spec.scale_std[i:]
        self.n_nonfinite = 0
        self.reset()

    @classmethod
    def from_file(cls, path, **kwargs) -> "GMRaPolicy":
        """Load a model file and its header; every failure is a
        :class:`ModelFileError` naming ``path``."""
        from lfd_nodes.learning.model_io import load_model

        model = load_model(path)
        spec = PolicySpec.from_header(model.header_extra_, source=path)
        try:
            return cls(model, spec, **kwargs)
        except LearningError as e:
            raise ModelFileError(f"{path}: {e}") from None

    def reset(self) -> None:
        """Episode boundary: forget the decimation block, the model's memory
        (GMRa's forward variable) and the held output (back to zero)."""
        self._regressor.reset()
        self._origin_ns = None
        self._last_stamp_ns = None
        self._block = None
        self._sum = np.zeros(6)
        self._latest = np.zeros(6)
        self._count = 0
        self._held = np.zeros(len(self.joint_names))
        self._history = deque(maxlen=self._window + 1)
        self._own = np.zeros(len(self.joint_names))   # pose outputs: own command integrated since reset
        self._target = None
        self.n_steps = 0

    @property
    def output(self) -> np.ndarray:
        """The held command, rad/s, shape (len(joint_names),)."""
        return self._held.copy()

    @property
    def target(self):
        """Pose outputs: the learned pose of the last model step (rad, since the episode's start,
        one per ``spec.outputs``), which the servo drives to; None for a velocity model or before
        the first step."""
        return None if self._target is None else np.array(self._target, dtype=float)

    @property
    def state_probabilities(self):
        """HMM models: the normalised forward variable ``h`` after the last model step (Eq. (4.11),
        one per state; the start distribution before the first step); None for models without
        memory (GMM, LWR). For diagnosis (``bench/diag_ball_in_box_trial.py``)."""
        if self.kind != "GaussianHMM":
            return None
        return np.array(self._regressor.h, dtype=float)

    def update(self, stamp_ns: int, wrench) -> np.ndarray:
        """Take one control-rate sample and return the command for its tick.

        Parameters
        ----------
        stamp_ns : int
            Sample stamp, increasing; expected on the control grid.
        wrench : array_like, shape (6,)
            ``[Fx, Fy, Fz, Tx, Ty, Tz]`` (N, N·m), finite (validate first:
            :class:`InputValidator`).

        Returns
        -------
        qdot : ndarray, shape (len(joint_names),)
            rad/s: the output of the last complete learning period (of this
            sample's period when it is the last one of it), held.
        """
        w = np.asarray(wrench, dtype=float)
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            raise ValueError(f"wrench must be 6 finite numbers, got {wrench!r}")
        if self._last_stamp_ns is not None and stamp_ns <= self._last_stamp_ns:
            raise ValueError(f"stamp {stamp_ns} ns is not after the previous {self._last_stamp_ns} ns")
        if self._origin_ns is None:
            self._origin_ns = stamp_ns
        if self._pose and self._last_stamp_ns is not None:
            # the pose the arm was sent to: what was commanded since the last sample, integrated
            ticks = max(1, int(round((stamp_ns - self._last_stamp_ns) / self._dt_ns)))
            self._own += self._held * (ticks * self._dt_s)
        self._last_stamp_ns = stamp_ns
        tick = int(round((stamp_ns - self._origin_ns) / self._dt_ns))
        block = tick // self.period_ticks
        if self._count and block != self._block:
            # The previous block's last sample never came (rejected or lost):
            # step on what it had, so its period is not skipped.
            self._step_model()
        self._block = block
        self._latest = w
        self._sum += w
        self._count += 1
        if tick % self.period_ticks == self.period_ticks - 1:
            self._step_model()
        if self._pose and self._target is not None:
            self._servo()
        return self._held.copy()

    def features(self, period_wrench) -> np.ndarray:
        """The candidate features of one learning period, ``[wrench (6), rates (6)]``
        (rates only with ``spec.rate_window_s``), from the period's decimated wrench; appends it
        to the rate history. The learner's twin is :func:`lfd_nodes.jobs.learn.candidate_inputs`:
        the rate of period ``j`` is ``(w_j - w_{j-W}) / (W / rate)``, ``W`` = the window in periods,
        and 0 for the first ``W`` periods of an episode."""
        w = np.asarray(period_wrench, dtype=float)
        if not self._window:
            return w
        self._history.append(w)
        if len(self._history) <= self._window:
            return np.concatenate([w, np.zeros(6)])
        rate = (w - self._history[0]) * (self.spec.learning_rate_hz / self._window)
        return np.concatenate([w, rate])

    def _step_model(self):
        f = self.features(self._latest if self._sample else self._sum / self._count)
        with np.errstate(over="ignore", invalid="ignore"):
            x = (f[self._in_idx] - self._in_mean) / self._in_std
        # an input beyond float range once standardised has no output (a regressor would raise on it)
        y = (np.asarray(self._regressor.step(x), dtype=float) * self._out_std + self._out_mean
             if np.all(np.isfinite(x)) else np.full(self._out_mean.shape, np.nan))
        self.n_steps += 1
        self._sum[:] = 0.0
        self._count = 0
        if not np.all(np.isfinite(y)):
            # A NaN velocity would mean "not commanded" downstream: stop instead (a pose model holds).
            self.n_nonfinite += 1
            self._target = None
            self._held = np.zeros(len(self.joint_names))
            return
        if self._pose:
            self._target = y
            return
        qdot = np.zeros(len(self.joint_names))
        qdot[self._out_cols] = y
        self._held = np.clip(qdot, -self.velocity_limits, self.velocity_limits)

    def _servo(self):
        """Pose outputs: velocity = gain x (learned pose - own integrated command), clipped."""
        qdot = np.zeros(len(self.joint_names))
        qdot[self._out_cols] = self.spec.servo_gain_per_s * (self._target - self._own[self._out_cols])
        self._held = np.clip(qdot, -self.velocity_limits, self.velocity_limits)


@dataclass(frozen=True)
class Rejection:
    """Why an input sample is not fed to the model.

    Attributes
    ----------
    kind : str
        ``"stamp"``, ``"frame"``, ``"shape"``, ``"non_finite"`` (the node adds
        ``"decode"`` and ``"joints"``; logs are throttled per kind).
    reason : str
    answer : bool
        True: the sample's tick still gets the safe answer (zero velocity).
        False: its stamp is not a new tick (unstamped, repeated or older than
        one already answered), so it gets no answer: answering a tick twice
        would overwrite its first answer in a lockstep sim.
    """

    kind: str
    reason: str
    answer: bool


class InputValidator:
    """Checks of each compensated-wrench sample before the model sees it.

    Parameters
    ----------
    expected_frame : str, default ``ft_sensor_base_aligned``
    """

    def __init__(self, expected_frame: str = FRAME_FT_BASE_ALIGNED):
        self.expected_frame = expected_frame
        self.reset()

    def reset(self) -> None:
        self._last_stamp_ns = None

    def check(self, stamp_ns: int, frame_id: str, wrench) -> Rejection | None:
        """``None`` if the sample may be used, else the :class:`Rejection`."""
        if stamp_ns <= 0:
            return Rejection("stamp", f"unstamped sample (stamp {stamp_ns} ns)", answer=False)
        if self._last_stamp_ns is not None and stamp_ns <= self._last_stamp_ns:
            return Rejection("stamp", f"stamp {stamp_ns} ns is not after the previous sample's "
                             f"{self._last_stamp_ns} ns", answer=False)
        self._last_stamp_ns = stamp_ns
        if frame_id != self.expected_frame:
            return Rejection("frame", f"wrench in frame {frame_id!r}, expected {self.expected_frame!r}", answer=True)
        w = np.asarray(wrench, dtype=float)
        if w.shape != (6,):
            return Rejection("shape", f"wrench has shape {w.shape}, expected (6,)", answer=True)
        bad = [WRENCH_COMPONENTS[i] for i in np.flatnonzero(~np.isfinite(w))]
        if bad:
            return Rejection("non_finite", f"non-finite wrench component(s) {bad}: {w.tolist()}", answer=True)
        return None


class Watchdog:
    """Input staleness on the sim clock: zero velocity when input stops.

    The input is stale when ``now - last_input_stamp > timeout``. Polled every
    control cycle, a stall is therefore detected within ``timeout`` plus one
    cycle of the last input. Before the first input nothing is stale (nothing
    was commanded; the robot holds).

    Parameters
    ----------
    timeout_s : float
        Seconds of sim time.

    Attributes
    ----------
    stalled : bool
        True from the first stale poll until the next :meth:`feed`.
    """

    def __init__(self, timeout_s: float):
        if isinstance(timeout_s, bool) or not (math.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(f"watchdog timeout must be > 0 s, got {timeout_s!r}")
        self.timeout_ns = int(round(timeout_s * 1e9))
        self.last_ns = None
        self.stalled = False

    def feed(self, stamp_ns: int) -> bool:
        """A usable input stamped ``stamp_ns``; True if it ends a stall."""
        resumed = self.stalled
        self.stalled = False
        if self.last_ns is None or stamp_ns > self.last_ns:
            self.last_ns = stamp_ns
        return resumed

    def poll(self, now_ns: int) -> tuple[bool, bool]:
        """``(stale, stall_began)`` at sim time ``now_ns``."""
        if self.last_ns is None or now_ns - self.last_ns <= self.timeout_ns:
            return False, False
        began = not self.stalled
        self.stalled = True
        return True, began

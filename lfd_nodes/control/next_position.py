"""Position-output reproduction: ``q(t+1)`` targets from ``[wrench(t), q(t)]`` (thesis §4.4.2).

The pouring task (§1.4.2, §4.4.2.1) changes the policy's outputs: the
inputs are the MI-selected compensated wrench components AND the measured
joints ``q(t)``, the outputs the joints one learning step later,
``q(t+1)``; the controller sends them as position targets
(``robot/joint_command.position``). :class:`NextPositionPolicy` is the
sibling of :class:`~lfd_nodes.control.gmra_policy.GMRaPolicy` for that
layout; what is the same is reused from there, not rewritten: GMRa
(Eq. (4.11)), the header helpers, :class:`InputValidator`,
:class:`Watchdog`, the decimation rule.

Decimation (the learner's, :mod:`lfd_nodes.bag.dataset`, as GMRaPolicy):
control tick ``m`` (counted from the first sample after :meth:`reset`)
belongs to learning period ``j = m // N``, ``N = control_rate /
learning_rate``; the wrench of a period is its MEAN (or last sample, as the
header's ``decimation`` says) and ``q`` its LAST sample (the dataset takes
joint positions as ``"sample"``). The model steps at a period's last tick;
its ``q(t+1)`` is the target during the next period (held).

Models: a ``GaussianHMM`` (GMRa over it) or a ``ParametricHMM``. For the
PHMM, θ comes from the wrench at the start of the drink, never from ground
truth: the mean of the θ components (header ``theta.components``, the
thesis's ``[F_z, T_x]``) over the compensated samples of ``theta.window_s``
from the episode start ([0.3, 0.6) s in :mod:`lfd_nodes.jobs.learn_pouring`:
at rest at the start pose, after the compensation filter has settled from
its reset, which takes ≈ 0.4 s with an overshoot; the learner averaged θ
over the 0.3 s of rest before each drink's onset). Both models hold still
for ``start.hold_s`` (0.6 s, and at least to the end of the θ window): the
model is not stepped; then GMRa runs, on ``phmm.at(θ)`` (Eq. (4.12)) for
the PHMM, and the learning periods count from that tick.

Safety (the same as the velocity controller's, for positions):

* a target is clipped to the joint limits, and to at most
  ``max_step_factor`` × (velocity limit × period) from the measured ``q``
  (a wild model output cannot fling the arm);
* a non-finite model output is never sent: the policy holds (``None``:
  the controller commands zero velocity, the servo keeps its target) and
  counts it in :attr:`n_nonfinite`;
* validation, watchdog and episode reset as for GMRaPolicy.
"""
from __future__ import annotations

import math

import numpy as np

from lfd_nodes.bag.dataset import DECIMATIONS, WRENCH_NAMES
from lfd_nodes.control.gmra_policy import _MISSING, _fail, _float_list, _lookup, check_rates_and_joints
from lfd_nodes.learning.errors import LearningError, ModelFileError
from lfd_nodes.learning.gmr import GMRa, _conditioning_terms
from lfd_nodes.sim.kinematics import ARM_JOINTS

__all__ = ["NEXT_POSITION_HEADER_KEYS", "NextPositionSpec", "NextPositionPolicy"]

_POSITION = "/position"
_NEXT = "/position_next"

#: The header keys (dotted paths into ``header_extra``) this controller reads.
NEXT_POSITION_HEADER_KEYS = {
    "learning_rate_hz": "float > 0, dividing the control rate",
    "decimation": f"one of {list(DECIMATIONS)} (the wrench; q is always the period's last sample)",
    "features.selected": f"distinct names from {list(WRENCH_NAMES)}: the wrench input columns",
    "features.joints": "joint names: q(t) input columns '<joint>/position' follow the wrench",
    "features.outputs": "'<joint>/position_next' per joint, in features.joints order",
    "scaling.mean": "per column of [selected, joints/position, joints/position_next]",
    "scaling.scale": "same columns, > 0",
}


class NextPositionSpec:
    """What the controller must know about a ``q(t+1)`` model (see the module doc).

    Attributes
    ----------
    learning_rate_hz, decimation, selected_inputs (wrench names), joints,
    scale_mean, scale_std (``I + 2J``), theta_components (tuple or None:
    PHMM only), theta_window_s ((start, end) s), hold_s (s), max_step (rad per step or None), input_index (wrench indices).
    """

    def __init__(self, *, learning_rate_hz, selected_inputs, joints, scale_mean, scale_std,
                 decimation="mean", theta_components=None, theta_window_s=(0.0, 0.3), hold_s=0.0,
                 max_step=None, forward_inputs="all", q_range=None):
        rate = learning_rate_hz
        if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not math.isfinite(rate) or rate <= 0:
            _fail("learning_rate_hz", f"must be a number > 0, got {rate!r}")
        if (not isinstance(selected_inputs, (list, tuple)) or not selected_inputs
                or any(n not in WRENCH_NAMES for n in selected_inputs)
                or len(set(selected_inputs)) != len(selected_inputs)):
            _fail("features.selected", f"must be distinct names from {list(WRENCH_NAMES)}, got {selected_inputs!r}")
        if (not isinstance(joints, (list, tuple)) or not joints
                or any(not isinstance(j, str) or not j for j in joints) or len(set(joints)) != len(joints)):
            _fail("features.joints", f"must name distinct joints, got {joints!r}")
        if decimation not in DECIMATIONS:
            _fail("decimation", f"must be one of {list(DECIMATIONS)}, got {decimation!r}")
        n = len(selected_inputs) + 2 * len(joints)
        self.scale_mean = _float_list("scaling.mean", scale_mean, n)
        self.scale_std = _float_list("scaling.scale", scale_std, n)
        if np.any(self.scale_std <= 0):
            _fail("scaling.scale", f"must be > 0 for every column, got {self.scale_std.tolist()}")
        if theta_components is not None:
            if (not isinstance(theta_components, (list, tuple)) or not theta_components
                    or any(c not in WRENCH_NAMES for c in theta_components)):
                _fail("theta.components", f"must be names from {list(WRENCH_NAMES)}, got {theta_components!r}")
            win = theta_window_s
            if (not isinstance(win, (list, tuple)) or len(win) != 2
                    or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in win)
                    or not (0 <= win[0] < win[1] <= 10.0)):
                _fail("theta.window_s", f"must be [start, end] s with 0 <= start < end <= 10, got {win!r}")
        if isinstance(hold_s, bool) or not isinstance(hold_s, (int, float)) or not (0 <= hold_s <= 10.0):
            _fail("start.hold_s", f"must be in [0, 10] s, got {hold_s!r}")
        if max_step is not None:
            max_step = _float_list("limits.max_step", max_step, len(joints))
            if np.any(max_step <= 0):
                _fail("limits.max_step", f"must be > 0 rad per step, got {max_step.tolist()}")
        self.max_step = max_step
        if q_range is not None:
            if not isinstance(q_range, (list, tuple)) or len(q_range) != 2:
                _fail("limits.q_range", f"must be [lower list, upper list], got {q_range!r}")
            lo = _float_list("limits.q_range", q_range[0], len(joints))
            hi = _float_list("limits.q_range", q_range[1], len(joints))
            if np.any(lo >= hi):
                _fail("limits.q_range", f"lower must be < upper, got {q_range!r}")
            q_range = (lo, hi)
        self.q_range = q_range
        if forward_inputs not in FORWARD_INPUTS:
            _fail("gmra.forward_inputs", f"must be one of {list(FORWARD_INPUTS)}, got {forward_inputs!r}")
        self.forward_inputs = forward_inputs
        self.learning_rate_hz = float(rate)
        self.decimation = decimation
        self.selected_inputs = tuple(selected_inputs)
        self.joints = tuple(joints)
        self.theta_components = None if theta_components is None else tuple(theta_components)
        self.theta_window_s = tuple(float(v) for v in theta_window_s)
        # the model starts once the θ window is over (and not before the hold)
        self.hold_s = max(float(hold_s), self.theta_window_s[1] if self.theta_components else 0.0)
        self.input_index = np.array([WRENCH_NAMES.index(c) for c in self.selected_inputs], dtype=np.intp)
        self.theta_index = (None if self.theta_components is None else
                            np.array([WRENCH_NAMES.index(c) for c in self.theta_components], dtype=np.intp))

    @property
    def columns(self) -> list:
        return (list(self.selected_inputs) + [j + _POSITION for j in self.joints]
                + [j + _NEXT for j in self.joints])

    @classmethod
    def from_header(cls, extra: dict, *, source=None, parametric: bool = False) -> "NextPositionSpec":
        """Validate and read the keys of :data:`NEXT_POSITION_HEADER_KEYS` (and
        ``theta.components``, ``theta.window_s`` when ``parametric``; ``start.hold_s``
        and ``limits.max_step`` when present)."""
        prefix = f"{source}: " if source is not None else ""
        try:
            if not isinstance(extra, dict):
                raise ModelFileError(f"model header extra must be a JSON object, got {type(extra).__name__}")
            keys = list(NEXT_POSITION_HEADER_KEYS) + (["theta.components", "theta.window_s"] if parametric else [])
            missing = [k for k in keys if _lookup(extra, k) is _MISSING]
            if missing:
                raise ModelFileError(f"model header lacks key(s) {missing} that a position controller needs "
                                     f"(lfd_nodes.control.next_position.NEXT_POSITION_HEADER_KEYS)")
            joints = _lookup(extra, "features.joints")
            outputs = _lookup(extra, "features.outputs")
            if not isinstance(joints, list) or outputs != [f"{j}{_NEXT}" for j in joints]:
                _fail("features.outputs", f"must be '<joint>{_NEXT}' for each of features.joints {joints!r} "
                                          f"(this controller commands q(t+1) positions), got {outputs!r}")
            spec = cls(learning_rate_hz=extra["learning_rate_hz"], selected_inputs=_lookup(extra, "features.selected"),
                       joints=joints, scale_mean=_lookup(extra, "scaling.mean"),
                       scale_std=_lookup(extra, "scaling.scale"), decimation=extra["decimation"],
                       theta_components=_lookup(extra, "theta.components") if parametric else None,
                       theta_window_s=_lookup(extra, "theta.window_s") if parametric else (0.0, 0.3),
                       hold_s=0.0 if _lookup(extra, "start.hold_s") is _MISSING else _lookup(extra, "start.hold_s"),
                       max_step=None if _lookup(extra, "limits.max_step") is _MISSING
                       else _lookup(extra, "limits.max_step"),
                       forward_inputs="all" if _lookup(extra, "gmra.forward_inputs") is _MISSING
                       else _lookup(extra, "gmra.forward_inputs"),
                       q_range=None if _lookup(extra, "limits.q_range") is _MISSING
                       else _lookup(extra, "limits.q_range"))
            for key in ("features.columns", "scaling.columns"):
                value = _lookup(extra, key)
                if value is not _MISSING and value != spec.columns:
                    _fail(key, f"is {value!r}, but features.selected and features.joints give {spec.columns!r}")
            return spec
        except ModelFileError as e:
            raise ModelFileError(f"{prefix}{e}") from None


FORWARD_INPUTS = ("all", "wrench")


class PerceptionGMRa:
    """GMRa whose forward variable (Eq. (4.9)) sees the perceptions only, while
    the regression of Eq. (4.11) uses every input (the perceptions and q(t)).

    Why (measured with the first pouring models through the rig): with q(t)
    in the forward variable the state the robot is in explains its own q so
    well (a rest or hold state is narrow in q, the next state wide) that the
    forward variable never leaves it: the HMM never started to tilt and the
    PHMM never returned. The perceptions alone (the wrench) do not pin the
    state while the robot has not moved, so the learned transitions carry it
    on at the demonstrations' pace, and the load leaving the bottle moves it
    to the return. ``forward="all"`` (header ``gmra.forward_inputs``) is the
    thesis's plain form, :class:`lfd_nodes.learning.gmr.GMRa`.

    With the session-2 ergodic 25 Hz models this alone did not make the
    bottle come back; with the left-to-right 5 Hz models of
    :mod:`lfd_nodes.jobs.learn_pouring` (module docstring "Topology") it is
    the learner's default (header ``gmra.forward_inputs: wrench``).
    """

    def __init__(self, model, forward_idx, in_idx, out_idx, *, min_transition):
        self._forward = GMRa(model, forward_idx, out_idx, min_transition=min_transition)
        means = np.asarray(model.means_, dtype=float)
        in_idx, out_idx = np.asarray(in_idx), np.asarray(out_idx)
        _, _, regression, _ = _conditioning_terms(means, np.asarray(model.covars_, dtype=float), in_idx, out_idx)
        self._regression = regression
        self._mu_in, self._mu_out = means[:, in_idx], means[:, out_idx]
        self._forward_pos = np.searchsorted(in_idx, forward_idx)
        self.h = self._forward.h

    def reset(self):
        self._forward.reset()
        self.h = self._forward.h

    def step(self, x):
        x = np.asarray(x, dtype=float)
        y_forward = self._forward.step(x[self._forward_pos])
        self.h = self._forward.h
        if not np.all(np.isfinite(y_forward)):      # the forward variable was lost (GMRa.step): no output
            return np.full(self._mu_out.shape[1], np.nan)
        diff = x - self._mu_in
        return self.h @ (self._mu_out + np.einsum("koi,ki->ko", self._regression, diff))


#: rad a measured joint may lie beyond its limit before the reading is refused (the sim's joint
#: limits are soft: a joint pushed against one passes it by a few mrad).
JOINT_LIMIT_MARGIN = 0.1


class NextPositionPolicy:
    """``(wrench, q)`` samples at the control rate → held ``q(t+1)`` target.

    Parameters
    ----------
    model : GaussianHMM or ParametricHMM, fitted on the standardised columns
        of ``spec``.
    spec : :class:`NextPositionSpec` (``theta_components`` set for a PHMM).
    control_rate_hz : an integer multiple of ``spec.learning_rate_hz``.
    velocity_limits : (len(joint_names),) rad/s.
    position_limits : ((lower...), (upper...)) rad, or None (no clip).
    joint_names : the command's joints; ``spec.joints`` must be among them.
    min_transition : GMRa's floor (:class:`lfd_nodes.learning.gmr.GMRa`).
    max_step_factor : a target is at most this × velocity limit × period
        from the measured q, and at most the header's ``limits.max_step``
        (the learner's bound from the demonstrations' own steps) when given.

    Joints of the command that the model does not drive are held where the
    episode started (their first measured q).

    Attributes
    ----------
    kind : ``"GaussianHMM"`` or ``"ParametricHMM"``; period_ticks ; n_steps ;
    theta : the θ of this episode (PHMM, after the window) or None;
    h : (K,) GMRa's normalised forward variable after the last step (the
        component activation, thesis Fig. 4.11(b)), None before the first.
    """

    def __init__(self, model, spec: NextPositionSpec, *, control_rate_hz: float = 1000.0, velocity_limits,
                 position_limits=None, joint_names=ARM_JOINTS, min_transition: float = 1e-4,
                 max_step_factor: float = 3.0, forward: str | None = None):
        self.joint_names, limits, n = check_rates_and_joints(
            control_rate_hz, spec.learning_rate_hz, joint_names, velocity_limits, spec.joints)
        kind = getattr(type(model), "_model_kind", type(model).__name__)
        if kind not in ("GaussianHMM", "ParametricHMM"):
            raise LearningError(f"model kind {kind!r} cannot drive the position controller; "
                                "expected GaussianHMM or ParametricHMM")
        if (kind == "ParametricHMM") != (spec.theta_components is not None):
            raise LearningError(f"a {kind} needs theta.components in its header iff it is parametric")
        width = len(spec.selected_inputs) + 2 * len(spec.joints)
        d = np.shape(model.mu_bar_ if kind == "ParametricHMM" else getattr(model, "means_", None))
        if len(d) != 2 or d[1] != width:
            raise LearningError(f"{kind} has {d[-1] if d else '?'} features, the header's columns are {width}")
        if kind == "ParametricHMM" and model.W_.shape[2] != len(spec.theta_components):
            raise LearningError(f"PHMM θ has {model.W_.shape[2]} components, the header {spec.theta_components}")
        self.model, self.spec, self.kind = model, spec, kind
        self.min_transition = float(min_transition)
        self.control_rate_hz = float(control_rate_hz)
        self.period_ticks = n
        self.velocity_limits = limits
        self.max_step = float(max_step_factor) * limits * (n / control_rate_hz)
        self._cols = np.array([self.joint_names.index(j) for j in spec.joints], dtype=np.intp)
        if spec.max_step is not None:
            self.max_step[self._cols] = np.minimum(self.max_step[self._cols], spec.max_step)
        if position_limits is None:
            self.lower = np.full(len(self.joint_names), -np.inf)
            self.upper = np.full(len(self.joint_names), np.inf)
        else:
            self.lower, self.upper = (np.array(x, dtype=float) for x in position_limits)
        # the arm's limits widened by the margin, as Python floats for a per-tick check (joints_problem)
        self._q_bounds = list(zip((self.lower - JOINT_LIMIT_MARGIN).tolist(), (self.upper + JOINT_LIMIT_MARGIN).tolist()))
        if spec.q_range is not None:      # the demonstrations' range (+ margin) bounds the targets too
            self.lower[self._cols] = np.maximum(self.lower[self._cols], spec.q_range[0])
            self.upper[self._cols] = np.minimum(self.upper[self._cols], spec.q_range[1])
        self._dt_ns = 1e9 / control_rate_hz
        i, nj = len(spec.selected_inputs), len(spec.joints)
        self._w_mean, self._w_std = spec.scale_mean[:i], spec.scale_std[:i]
        self._q_mean, self._q_std = spec.scale_mean[i:i + nj], spec.scale_std[i:i + nj]
        self._o_mean, self._o_std = spec.scale_mean[i + nj:], spec.scale_std[i + nj:]
        self._hold_ticks = int(round(spec.hold_s * control_rate_hz))
        self._theta_from = int(round(spec.theta_window_s[0] * control_rate_hz))
        self._in_idx = np.arange(i + nj)
        self._out_idx = np.arange(i + nj, i + 2 * nj)
        forward = spec.forward_inputs if forward is None else forward
        if forward not in FORWARD_INPUTS:
            raise ValueError(f"forward must be one of {list(FORWARD_INPUTS)}, got {forward!r}")
        self.forward = forward
        self._hmm_gmra = self._make_gmra(model) if kind == "GaussianHMM" else None
        self.n_nonfinite = 0
        self.reset()

    def _make_gmra(self, hmm):
        if self.forward == "all":
            return GMRa(hmm, self._in_idx, self._out_idx, min_transition=self.min_transition)
        return PerceptionGMRa(hmm, np.arange(len(self.spec.selected_inputs)), self._in_idx, self._out_idx,
                              min_transition=self.min_transition)

    @classmethod
    def from_file(cls, path, **kwargs) -> "NextPositionPolicy":
        """Load a model file written by :mod:`lfd_nodes.jobs.learn_pouring`; every
        failure is a :class:`ModelFileError` naming ``path``."""
        from lfd_nodes.learning.model_io import load_model

        model = load_model(path)
        parametric = getattr(type(model), "_model_kind", type(model).__name__) == "ParametricHMM"
        spec = NextPositionSpec.from_header(model.header_extra_, source=path, parametric=parametric)
        try:
            return cls(model, spec, **kwargs)
        except LearningError as e:
            raise ModelFileError(f"{path}: {e}") from None

    def reset(self) -> None:
        """Episode boundary: forget the period, θ, GMRa's forward variable, the target."""
        self._origin_ns = None
        self._last_stamp_ns = None
        self._block = None
        self._sum = np.zeros(len(self.spec.selected_inputs))
        self._latest = self._sum.copy()
        self._q = None
        self._q_start = None
        self._count = 0
        self._target = None
        self.n_steps = 0
        self.h = None
        self.theta = None
        self._theta_sum = None if self.spec.theta_index is None else np.zeros(len(self.spec.theta_index))
        self._theta_n = 0
        self._gmra = None
        if self._hmm_gmra is not None:
            self._hmm_gmra.reset()

    @property
    def target(self):
        """The held target (len(joint_names),) rad, or None (hold still)."""
        return None if self._target is None else self._target.copy()

    def update(self, stamp_ns: int, wrench, q):
        """One control-rate sample; returns the target for its tick (or None: hold).

        Parameters
        ----------
        stamp_ns : int, increasing, on the control grid.
        wrench : (6,) ``[Fx, Fy, Fz, Tx, Ty, Tz]`` finite (validate first).
        q : (len(joint_names),) rad, the measured joints of the same tick.
        """
        w = np.asarray(wrench, dtype=float)
        q = np.asarray(q, dtype=float)
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            raise ValueError(f"wrench must be 6 finite numbers, got {wrench!r}")
        if q.shape != (len(self.joint_names),) or not np.all(np.isfinite(q)):
            raise ValueError(f"q must be {len(self.joint_names)} finite joint angles, got {q!r}")
        if self._last_stamp_ns is not None and stamp_ns <= self._last_stamp_ns:
            raise ValueError(f"stamp {stamp_ns} ns is not after the previous {self._last_stamp_ns} ns")
        if self._origin_ns is None:
            self._origin_ns = stamp_ns
            self._q_start = q.copy()
        self._last_stamp_ns = stamp_ns
        tick = int(round((stamp_ns - self._origin_ns) / self._dt_ns))
        if self._gmra is None:                     # the start: hold still; PHMM: θ from these samples
            if tick < self._hold_ticks:
                if self._theta_sum is not None and tick >= self._theta_from:
                    self._theta_sum += w[self.spec.theta_index]
                    self._theta_n += 1
                return None
            if self._hmm_gmra is not None:
                self._gmra = self._hmm_gmra
            else:
                self.theta = self._theta_sum / max(self._theta_n, 1)
                self._gmra = self._make_gmra(self.model.at(self.theta))
            self._origin_ns = stamp_ns             # the periods start with the model
            tick = 0
        block = tick // self.period_ticks
        if self._count and block != self._block:
            self._step_model()                     # that period's last sample never came
        self._block = block
        self._latest = w[self.spec.input_index]
        self._sum += self._latest
        self._q = q
        self._count += 1
        if tick % self.period_ticks == self.period_ticks - 1:
            self._step_model()
        return self.target

    def joints_problem(self, q) -> str | None:
        """Why the measured joint positions ``q`` (rad, ``joint_names`` order) cannot be the arm's,
        or None: a joint more than :data:`JOINT_LIMIT_MARGIN` beyond its limit (a corrupted
        reading; stepping the model on it would command the joint limits)."""
        for j, (v, (lo, hi)) in enumerate(zip(q, self._q_bounds)):
            if not lo <= v <= hi:
                return (f"joint_states {self.joint_names[j]} = {float(v):.6g} rad is outside its limits "
                        f"[{lo + JOINT_LIMIT_MARGIN:.3f}, {hi - JOINT_LIMIT_MARGIN:.3f}] (+- {JOINT_LIMIT_MARGIN} rad)")
        return None

    def _step_model(self):
        x_w = self._latest if self.spec.decimation == "sample" else self._sum / self._count
        q_now = self._q
        x = np.concatenate(((x_w - self._w_mean) / self._w_std,
                            (q_now[self._cols] - self._q_mean) / self._q_std))
        y = np.asarray(self._gmra.step(x), dtype=float) * self._o_std + self._o_mean
        self.h = np.asarray(self._gmra.h, dtype=float).copy()
        self.n_steps += 1
        self._sum[:] = 0.0
        self._count = 0
        if not np.all(np.isfinite(y)):
            self.n_nonfinite += 1
            self._target = None                    # hold: never send a NaN target
            return
        target = self._q_start.copy()             # joints the model does not drive: held
        step = np.clip(y - q_now[self._cols], -self.max_step[self._cols], self.max_step[self._cols])
        target[self._cols] = q_now[self._cols] + step
        self._target = np.clip(target, self.lower, self.upper)

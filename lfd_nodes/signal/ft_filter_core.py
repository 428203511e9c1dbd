"""What the `ft_filter` node does to each sample, as plain Python (thesis §3.1).

Per (raw wrench, joint state) pair with the same stamp:

1. reject bad input with a reason (:class:`InputRejected`): non-finite
   values, a wrench not in the ``ft_sensor`` frame, joints missing;
2. kinematics of the sensor frame from the joint state
   (:class:`lfd_nodes.sim.kinematics.ArmKinematics`: R, v, ω);
3. bias: the calibration's bias (identified with the empty tool, like a
   real rig's tare before the task's load goes in). Optionally
   (``tare_samples`` > 0) re-tared at each episode start from the first
   samples, for a tool that carries no task load at the start: a tare with
   the ball in the container would remove the ball's torque, and with it
   what the wrench says about where the ball is;
4. :class:`lfd_nodes.signal.compensation.ForceCompensator`: remove bias and
   the tool's own gravity and dynamics (Eqs. 3.1–3.4), rotate to base axes,
   low-pass.

The tool parameters come from a calibration file written by
``scripts/calibrate.sh`` (:mod:`lfd_nodes.jobs.calibrate`), never from the MJCF.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lfd_nodes.signal.compensation import ForceCompensator, ToolParameters, physical_inertia, tool_wrench
from lfd_nodes.signal.filters import design_default, design_thesis_cls

CALIBRATION_VERSION = 1


def _bounded(values: list, limit: float) -> bool:
    """Every value finite and within ``±limit`` (on Python floats: cheaper than a numpy reduction
    over six values, on the 1 kHz path; NaN fails ``abs(v) <= limit`` too)."""
    return all(abs(v) <= limit for v in values)


#: Where a rig's calibration lives unless a path is given: ``$LFD_CALIBRATION_DIR/<rig>.json``
#: when that variable is set (the test suite points it at a folder of its own, so a checkout's
#: files are never read or written by a test), else ``data/calibration/<rig>.json`` in the checkout.
CALIBRATION_DIR_ENV = "LFD_CALIBRATION_DIR"


def calibration_path(rig: str) -> Path:
    """The default calibration file of ``rig`` (see :data:`CALIBRATION_DIR_ENV`)."""
    folder = os.environ.get(CALIBRATION_DIR_ENV)
    root = Path(folder) if folder else Path(__file__).resolve().parents[2] / "data" / "calibration"
    return root / f"{rig}.json"


class InputRejected(ValueError):
    """A sample the filter will not use; the message says why."""


class CalibrationError(ValueError):
    """A calibration file that is missing, corrupt or of another version."""


@dataclass(frozen=True)
class Calibration:
    """Identified tool (thesis §3.1) and sensor bias, as written by the calibration job."""

    tool: ToolParameters
    bias: np.ndarray  # (6,) N, N·m
    rig: str = ""
    info: dict | None = None

    def to_json(self) -> str:
        return json.dumps({
            "format": "lfd_nodes.tool_calibration", "version": CALIBRATION_VERSION,
            "rig": self.rig, "mass": self.tool.mass, "com": self.tool.com.tolist(),
            "inertia": np.asarray(self.tool.inertia).tolist(), "bias": self.bias.tolist(),
            "info": self.info or {}}, indent=2)

    @classmethod
    def load(cls, path, rig: str | None = None) -> "Calibration":
        """Read a calibration file; ``rig`` (optional): the rig the filter runs, which a file
        naming another rig's tool is refused for (its compensation would be silently wrong)."""
        path = Path(path)
        try:
            d = json.loads(path.read_text())
        except FileNotFoundError:
            raise CalibrationError(f"calibration file {path} does not exist; run "
                                   f"scripts/calibrate.sh {rig or '<rig>'} to identify the tool") from None
        except (OSError, json.JSONDecodeError, UnicodeDecodeError) as e:
            raise CalibrationError(f"calibration file {path} is unreadable: {e}") from None
        if not isinstance(d, dict) or d.get("format") != "lfd_nodes.tool_calibration":
            raise CalibrationError(f"{path} is not an lfd_nodes tool calibration file")
        if d.get("version") != CALIBRATION_VERSION:
            raise CalibrationError(f"{path} has calibration version {d.get('version')!r}; "
                                   f"this build reads {CALIBRATION_VERSION}")
        def field(name, convert):
            if name not in d:
                raise CalibrationError(f"{path}: missing field {name!r}")
            try:
                return convert(d[name])
            except (TypeError, ValueError) as e:
                raise CalibrationError(f"{path}: field {name!r} = {d[name]!r} is not a number or an array "
                                       f"of numbers: {e}") from None

        as_array = lambda v: np.asarray(v, float)  # noqa: E731
        mass, com, inertia = field("mass", float), field("com", as_array), field("inertia", as_array)
        bias = field("bias", as_array)
        try:
            tool = ToolParameters(mass=mass, com=com, inertia=inertia)
        except ValueError as e:
            raise CalibrationError(f"{path}: {e}") from None
        if tool.inertia.any() and not physical_inertia(tool.inertia):
            # the calibration job writes the identified inertia only when it is physical (else the
            # nominal one): this one was edited or corrupted, and would compensate the wrong dynamics
            raise CalibrationError(
                f"{path}: inertia {tool.inertia.tolist()} is not a rigid body's (principal moments "
                f"{np.round(np.linalg.eigvalsh(tool.inertia), 8).tolist()} kg m^2: each must be > 0 and "
                "none above the sum of the other two); all zeros means no inertial compensation")
        if bias.shape != (6,) or not np.all(np.isfinite(bias)):
            raise CalibrationError(f"{path}: bias must be 6 finite numbers, got {d['bias']!r}")
        file_rig = str(d.get("rig", ""))
        if rig and file_rig and file_rig != rig:
            raise CalibrationError(f"{path} is the tool of rig {file_rig!r} ({tool.mass:.3f} kg); this filter runs "
                                   f"rig {rig!r}: identify its tool with scripts/calibrate.sh {rig}")
        return cls(tool=tool, bias=bias, rig=file_rig, info=d.get("info"))


def make_design(name: str, fs: float):
    """The low-pass by name: ``default`` (≥ 20 dB at the container mode),
    ``thesis`` (CLS order 75, 7.5 Hz; cannot remove the mode, DESIGN.md §7),
    or ``none``."""
    if name == "default":
        return design_default(fs)
    if name == "thesis":
        return design_thesis_cls(fs)
    if name == "none":
        return None
    raise ValueError(f"filter must be 'default', 'thesis' or 'none', got {name!r}")


#: Largest |force| (N) or |torque| (N m) a raw sample may carry. A real sensor saturates at its
#: calibrated range (ours: ±290 N, ±20 N m at most, lfd_nodes.sim.ft_sensor); a sample beyond
#: this is a corrupted one, and let into the filter's history it would swamp the compensated
#: wrench for the filter's length (a 1e200 N sample left ~1e145 N after 20 s, by cancellation).
MAX_READING = 1e6
#: Largest |joint position| (rad) or |joint velocity| (rad/s) a joint state may carry, for the same
#: reason (the velocities enter the compensation's inertial terms).
MAX_JOINT = 1e3


class FTFilterCore:
    """Raw wrench + joint state → compensated wrench in base-aligned axes.

    Parameters
    ----------
    calibration : Calibration
    kinematics : an object with ``sensor_frame(q) -> (R, p, J (6, n))``,
        J's rows [v; ω], and ``joint_names`` (n; ArmKinematics, LwrKinematics:
        :func:`lfd_nodes.sim.kinematics_for`).
    filter_name : see :func:`make_design`.
    fs : Hz, the sample rate (the control rate).
    tare_samples : samples averaged at each episode start to re-tare the bias
        (0: keep the calibration's bias).
    """

    def __init__(self, calibration: Calibration, kinematics, *, filter_name: str = "default",
                 fs: float = 1000.0, tare_samples: int = 0):
        self.calibration = calibration
        self.kinematics = kinematics
        self._n_joints = len(getattr(kinematics, "joint_names", ())) or 6
        self.tare_samples = int(tare_samples)
        self._comp = ForceCompensator(calibration.tool, calibration.bias,
                                      make_design(filter_name, fs), fs=fs)
        self.filter_name = filter_name
        self.group_delay_s = self._comp.group_delay_s
        self.reset()

    def reset(self) -> None:
        """Episode boundary: clear filter history and start a new tare."""
        self._comp.reset()
        self._tare_sum = np.zeros(6)
        self._tare_n = 0

    def process(self, raw, q, qdot) -> np.ndarray:
        """One sample. Raises InputRejected (and leaves all state unchanged)."""
        raw = np.asarray(raw, dtype=float)
        q = np.asarray(q, dtype=float)
        qdot = np.asarray(qdot, dtype=float)
        raw_l = raw.tolist()
        if raw.shape != (6,) or not _bounded(raw_l, MAX_READING):
            if raw.shape == (6,) and all(map(math.isfinite, raw_l)):
                raise InputRejected(f"raw wrench beyond any F/T sensor's range (|value| > {MAX_READING:g} N or "
                                    f"N m): {raw_l}")
            raise InputRejected(f"raw wrench is not 6 finite numbers: {raw_l}")
        n = self._n_joints
        q_l, qdot_l = q.tolist(), qdot.tolist()
        if not (q.shape == (n,) and qdot.shape == (n,) and _bounded(q_l, MAX_JOINT) and _bounded(qdot_l, MAX_JOINT)):
            if q.shape == (n,) and qdot.shape == (n,) and all(map(math.isfinite, q_l + qdot_l)):
                raise InputRejected(f"joint state beyond any arm's (|position| or |velocity| > {MAX_JOINT:g} rad, "
                                    f"rad/s): positions {q_l}, velocities {qdot_l}")
            raise InputRejected(f"joint state without {n} finite positions and velocities")
        R, _, J = self.kinematics.sensor_frame(q)
        twist = J @ qdot
        if self._tare_n < self.tare_samples:
            # Bias = reading minus the identified tool's static wrench at this pose.
            self._tare_sum += raw - tool_wrench(self.calibration.tool, R)
            self._tare_n += 1
            self._comp.set_bias(self._tare_sum / self._tare_n)
        out = self._comp.step(raw, R, twist[3:], twist[:3])
        return out.copy()


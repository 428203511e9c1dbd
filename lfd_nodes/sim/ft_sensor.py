"""The wrist force/torque sensor: MuJoCo's convention, ours, and its imperfections.

This module is the ONE place that converts MuJoCo's force/torque sensor
readings to the wrench the package publishes on ``ft_sensor/raw``.

MuJoCo's convention (``<force>`` / ``<torque>`` sensors on a site)
------------------------------------------------------------------
MuJoCo computes them from ``cfrc_int`` of the site's body, i.e. from the
interaction wrench between that body's subtree (the *child* side: everything
hanging below the sensing plane) and its parent, after the constraint
forces are known (``mj_rnePostConstraint``). The force is expressed in the
site frame and the torque is taken about the site origin. The sign is that
of the force the PARENT exerts ON the child subtree (the support): a mass
``m`` hanging at rest under a site whose z axis points down reads
``Fz = -m·g`` (``test_sim_arm.py::test_static_wrench_convention`` checks
this, and the torque of an off-centre mass). MuJoCo's documentation words
this as "the force points from the child towards the parent".

Our convention (``ft_sensor/raw``, DESIGN.md §2)
------------------------------------------------
The wrench the tool side exerts ON the sensor, in the ``ft_sensor`` frame,
moments about its origin: ``[Fx, Fy, Fz, Tx, Ty, Tz]`` in N and N·m. It is
the negative of MuJoCo's reading. With the tool pointing down (site z axis
along -z of the world) a hanging tool of mass ``m`` reads ``Fz = +m·g``,
which is what a real wrist sensor tared with no tool would show.

Sensor imperfections
--------------------
:func:`add_sensor_imperfections` is the one function that turns the ideal
wrench into what the sensor reports: bias (drawn at reset, drifting as a
slow random walk), white Gaussian noise, saturation at the calibrated range
and quantisation to the resolution. (The MJCF ``noise`` attribute adds
nothing, DESIGN.md §7.) The default numbers model a Schunk FTC-050 (thesis
§1.4.1), which we take to be an ATI Mini45-class transducer with the
SI-145-5 calibration: range ±145 N (Fx, Fy), ±290 N (Fz), ±5 N·m; resolution
1/16 N and 1/752 N·m. These figures are quoted from memory of the ATI
datasheet and are APPROXIMATE. The noise σ is set to one resolution count
(ATI's "resolution" is the noise-limited smallest detectable change); the
bias and drift magnitudes are our assumptions for an untared sensor.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# Schunk FTC-050 ≈ ATI Mini45 SI-145-5 (approximate, see module docstring).
FTC050_FORCE_RESOLUTION = 1.0 / 16.0    # N
FTC050_TORQUE_RESOLUTION = 1.0 / 752.0  # N·m
FTC050_RANGE = (145.0, 145.0, 290.0, 5.0, 5.0, 5.0)  # N, N, N, N·m, N·m, N·m


def _six(value, key):
    arr = np.asarray(value, dtype=float)
    if arr.shape == ():
        arr = np.full(6, float(arr))
    if arr.shape != (6,):
        raise ValueError(f"{key} must be a scalar or 6 values, got {value!r}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{key} must be finite and >= 0, got {value!r}")
    return arr


@dataclass(frozen=True)
class FTSensorSpec:
    """Imperfections of the F/T sensor, per axis ``[Fx, Fy, Fz, Tx, Ty, Tz]``.

    Attributes
    ----------
    noise_sigma : (6,) N, N·m — σ of the white Gaussian noise of one sample.
    bias_sigma : (6,) N, N·m — σ of the bias drawn at each reset.
    bias_drift : (6,) N/√s, N·m/√s — random-walk intensity of the bias
        (σ of the drift after t seconds is ``bias_drift·√t``).
    resolution : (6,) N, N·m — quantisation step (0: no quantisation).
    range : (6,) N, N·m — the reading saturates at ±range.
    """

    noise_sigma: tuple = (FTC050_FORCE_RESOLUTION,) * 3 + (FTC050_TORQUE_RESOLUTION,) * 3
    bias_sigma: tuple = (0.5, 0.5, 0.5, 0.01, 0.01, 0.01)
    bias_drift: tuple = (0.002, 0.002, 0.002, 4e-5, 4e-5, 4e-5)
    resolution: tuple = (FTC050_FORCE_RESOLUTION,) * 3 + (FTC050_TORQUE_RESOLUTION,) * 3
    range: tuple = FTC050_RANGE

    def __post_init__(self):
        for key in ("noise_sigma", "bias_sigma", "bias_drift", "resolution", "range"):
            arr = _six(getattr(self, key), f"ft_sensor.{key}")
            object.__setattr__(self, key, tuple(float(v) for v in arr))
        if any(r <= 0 for r in self.range):
            raise ValueError(f"ft_sensor.range must be > 0, got {self.range!r}")
        # the fields as read-only arrays, for the per-tick functions below
        # (not dataclass fields: equality, hashing and repr ignore them)
        for key in ("noise_sigma", "bias_drift", "resolution", "range"):
            arr = np.array(getattr(self, key))
            arr.flags.writeable = False
            object.__setattr__(self, f"_{key}", arr)
        object.__setattr__(self, "_quantised", self._resolution > 0)
        object.__setattr__(self, "_all_quantised", bool(self._quantised.all()))

    @classmethod
    def coerce(cls, value) -> "FTSensorSpec":
        """A rig's ``ft_sensor`` parameter as a spec: a spec as it is, a dict (YAML) by its
        fields; anything else, or an unknown field, is a ``ValueError`` naming the parameter."""
        if isinstance(value, cls):
            return value
        if isinstance(value, dict):
            try:
                return cls(**value)
            except TypeError as exc:
                raise ValueError(f"ft_sensor has an unknown field: {exc}") from None
        raise ValueError(f"ft_sensor must be an FTSensorSpec or a dict, got {value!r}")

    @classmethod
    def ideal(cls) -> "FTSensorSpec":
        """A perfect sensor (no noise, bias, quantisation; huge range)."""
        return cls(noise_sigma=0.0, bias_sigma=0.0, bias_drift=0.0,
                   resolution=0.0, range=1e9)


def mujoco_to_raw(force_site, torque_site) -> np.ndarray:
    """MuJoCo's ``force``/``torque`` sensor values → our ``ft_sensor/raw``.

    Parameters
    ----------
    force_site, torque_site : (3,) MuJoCo sensor data (wrench the parent
        exerts on the child subtree, site frame, about the site origin).

    Returns
    -------
    (6,) [Fx, Fy, Fz, Tx, Ty, Tz], N and N·m: the wrench the tool side
    exerts on the sensor, in the ``ft_sensor`` frame.
    """
    out = np.empty(6)
    out[:3] = force_site
    out[3:] = torque_site
    return -out


def draw_bias(rng: np.random.Generator, spec: FTSensorSpec) -> np.ndarray:
    """A reset-time bias, (6,) N and N·m, Gaussian with ``spec.bias_sigma``."""
    return rng.standard_normal(6) * np.asarray(spec.bias_sigma)


def drift_bias(bias: np.ndarray, rng: np.random.Generator, spec: FTSensorSpec,
               dt: float) -> np.ndarray:
    """The bias after ``dt`` seconds of random-walk drift (returns a new array)."""
    return bias + rng.standard_normal(6) * spec._bias_drift * math.sqrt(dt)


def add_sensor_imperfections(wrench, rng: np.random.Generator, spec: FTSensorSpec,
                             bias=None) -> np.ndarray:
    """What the sensor reports for the ideal ``wrench``: the ONE place for this.

    ``reading = quantise(clip(wrench + bias + noise, ±range), resolution)``
    with ``noise ~ N(0, diag(noise_sigma²))`` drawn from ``rng`` (six normals
    per call, so a seeded ``rng`` gives a reproducible stream).

    Parameters
    ----------
    wrench : (6,) ideal wrench in our convention (:func:`mujoco_to_raw`).
    rng : numpy Generator, the sensor's noise stream.
    spec : the imperfections.
    bias : (6,) current bias (e.g. :func:`draw_bias` at reset, moved by
        :func:`drift_bias`); None: no bias.

    Returns
    -------
    (6,) the reported wrench, N and N·m.
    """
    out = np.asarray(wrench, dtype=float) + rng.standard_normal(6) * spec._noise_sigma
    if bias is not None:
        out += bias
    rng_limit = spec._range
    np.minimum(np.maximum(out, -rng_limit, out=out), rng_limit, out=out)  # np.clip
    res = spec._resolution
    if spec._all_quantised:
        return np.round(out / res) * res
    quantised = spec._quantised
    out[quantised] = np.round(out[quantised] / res[quantised]) * res[quantised]
    return out


@dataclass
class FTSensorReader:
    """Reads the ideal wrench at the ``ft_sensor`` site of a MuJoCo model.

    The ``sensordata`` it reads must belong to the current state: the caller
    runs ``mj_forward`` (or ``mj_rnePostConstraint`` after the position and
    velocity stages) first. See :meth:`lfd_nodes.sim.arm.ArmRig.step`.
    """

    model: object
    data: object
    force_name: str = "ft_force"
    torque_name: str = "ft_torque"
    _force: slice = field(init=False, repr=False)
    _torque: slice = field(init=False, repr=False)

    def __post_init__(self):
        self._force = _sensor_slice(self.model, self.force_name, 3)
        self._torque = _sensor_slice(self.model, self.torque_name, 3)

    def read_raw(self) -> np.ndarray:
        """(6,) ideal ``ft_sensor/raw`` wrench (our convention), N and N·m."""
        sd = self.data.sensordata
        return mujoco_to_raw(sd[self._force], sd[self._torque])


def _sensor_slice(model, name: str, dim: int) -> slice:
    sensor = model.sensor(name)
    if int(sensor.dim[0]) != dim:
        raise ValueError(f"sensor {name!r} has dimension {int(sensor.dim[0])}, expected {dim}")
    adr = int(sensor.adr[0])
    return slice(adr, adr + dim)

"""Force compensation: remove the tool's own gravity and dynamics (thesis §3.1).

Sign convention
---------------
``ft_sensor/raw`` is the wrench the tool side exerts ON the sensor, in the
``ft_sensor`` frame, moments about the sensor origin (DESIGN.md §2;
``lfd_nodes.sim.ft_sensor`` converts MuJoCo's reading to it). The thesis
writes Newton-Euler for the tool with ``F_s`` the force the sensor exerts on
the tool (Eq. (3.1): ``m p'' = m g + F_e + F_s``), i.e. the opposite sign.

Derivation. The tool is a rigid body fixed to the sensor: mass ``m``, centre
of mass ``c`` (sensor frame), inertia ``I`` about the COM (sensor axes). All
vectors below are in the sensor frame: ``g`` gravity (``R^T g_base``), ``a``
the acceleration of the sensor origin, ``omega``, ``alpha`` the angular
velocity and acceleration, ``a_c = a + alpha x c + omega x (omega x c)`` the
acceleration of the COM. Newton for the tool, with ``f`` the force from the
sensor and ``F_e`` the external force: ``m a_c = m g + f + F_e``. The
sensor reads ``F = -f``, so

    F = m (g - a_c) + F_e.

Euler about the COM, with ``mu`` the couple of the sensor on the tool about
the sensor origin (its moment about the COM is ``mu - c x f``) and
``T_e,c`` the external moment about the COM:
``I alpha + omega x I omega = mu - c x f + T_e,c``. The sensor reads
``T = -mu``, so

    T = c x m (g - a_c) - I alpha - omega x (I omega) + (T_e,c + c x F_e).

The tool's own part -- :func:`tool_wrench` -- is
``[m (g - a_c), c x m (g - a_c) - I alpha - omega x I omega]``; a static
hanging mass reads ``F = m g`` (pulling the sensor down) and
``T = c x m g``. What is left after subtracting it and the bias
(:func:`compensate`) is the external wrench on the tool, ``F_e`` and its
moment about the sensor origin ``T_e,c + c x F_e``. At low speed this is the
thesis's Eqs. (3.3)-(3.4).

Identification (:func:`identify_tool`, :func:`identify_inertia`) uses the
same model written linearly in the parameters (the regressor of Atkeson,
An & Hollerbach 1986): ``tool_wrench = Y(g, a, alpha, omega) pi`` with
``pi = [m, m c, I_O]`` and ``I_O = I - m [c]x [c]x`` the inertia about the
sensor origin (:func:`tool_regressor`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .filters import FilterDesign, StreamingFilter, design_default, design_derivative

#: Gravity in ``base_link`` (z up), m/s^2.
GRAVITY_BASE = (0.0, 0.0, -9.81)


@dataclass(frozen=True, eq=False)  # array fields: compare by identity
class ToolParameters:
    """The tool (or container, bottle, table) hanging from the sensor.

    Attributes
    ----------
    mass : float, kg.
    com : (3,) centre of mass in the sensor frame, m.
    inertia : (3, 3) inertia about the centre of mass, sensor axes, kg m^2.
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray = None

    def __post_init__(self):
        if not (math.isfinite(self.mass) and self.mass >= 0.0):
            raise ValueError(f"tool mass must be finite and >= 0 kg, got {self.mass!r}")
        com = np.asarray(self.com, dtype=float).copy()
        if com.shape != (3,) or not np.isfinite(com).all():
            raise ValueError(f"tool com must be 3 finite values (m), got {self.com!r}")
        inertia = np.zeros((3, 3)) if self.inertia is None else \
            np.asarray(self.inertia, dtype=float).copy()
        if inertia.shape != (3, 3) or not np.isfinite(inertia).all():
            raise ValueError(f"tool inertia must be a finite (3, 3) matrix, got {self.inertia!r}")
        if not np.allclose(inertia, inertia.T, atol=1e-12):
            raise ValueError(f"tool inertia must be symmetric, got {inertia.tolist()}")
        com.setflags(write=False)
        inertia.setflags(write=False)
        object.__setattr__(self, "mass", float(self.mass))
        object.__setattr__(self, "com", com)
        object.__setattr__(self, "inertia", inertia)

    def inertia_about_sensor(self) -> np.ndarray:
        """(3, 3) inertia about the sensor origin, ``I - m [c]x [c]x`` (parallel axes)."""
        cx = _skew(self.com)
        return self.inertia - self.mass * cx @ cx

    def parameter_vector(self) -> np.ndarray:
        """(10,) ``[m, m cx, m cy, m cz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` with the
        inertia about the sensor origin: the ``pi`` of :func:`tool_regressor`."""
        i_o = self.inertia_about_sensor()
        return np.concatenate([[self.mass], self.mass * self.com,
                               [i_o[0, 0], i_o[1, 1], i_o[2, 2], i_o[0, 1], i_o[0, 2], i_o[1, 2]]])


def physical_inertia(inertia) -> bool:
    """Whether a (3, 3) inertia about the centre of mass is one a rigid body can have: positive
    definite, and its principal moments obey the triangle inequality (``2 max <= sum``)."""
    eig = np.linalg.eigvalsh(np.asarray(inertia, dtype=float))
    return bool(eig.min() > 0 and 2 * eig.max() <= eig.sum() * (1 + 1e-6))


def _skew(v) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) with ``_skew(a) @ b == a x b``."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def _inertia_map(v) -> np.ndarray:
    """(..., 3) -> (..., 3, 6) with ``_inertia_map(v) @ [xx, yy, zz, xy, xz, yz] == I v``."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 6))
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    out[..., 0, 0], out[..., 0, 3], out[..., 0, 4] = x, y, z
    out[..., 1, 1], out[..., 1, 3], out[..., 1, 5] = y, x, z
    out[..., 2, 2], out[..., 2, 4], out[..., 2, 5] = z, x, y
    return out


def _vec3(value, key):
    if value is None:
        return (0.0, 0.0, 0.0)
    v = np.asarray(value, dtype=float)
    if v.shape != (3,):
        raise ValueError(f"{key} must have shape (3,), got {v.shape}")
    return tuple(v.tolist())


def tool_wrench(params: ToolParameters, R_base_sensor, omega_s=None, alpha_s=None, acc_s=None,
                g_base=GRAVITY_BASE) -> np.ndarray:
    """The wrench the tool's own gravity and motion exert on the sensor.

    ``[m (g - a_c), c x m (g - a_c) - I alpha - omega x (I omega)]`` with
    ``a_c = a + alpha x c + omega x (omega x c)`` (module docstring; thesis
    Eqs. (3.1)-(3.2) in the sensor's sign convention). Written in scalar
    arithmetic: one sample costs a few microseconds.

    Parameters
    ----------
    params : ToolParameters
    R_base_sensor : (3, 3) orientation of the sensor frame in ``base_link``
        (columns: sensor axes in base coordinates).
    omega_s, alpha_s : (3,) angular velocity (rad/s) and acceleration
        (rad/s^2) of the sensor, in sensor axes; None = 0.
    acc_s : (3,) linear acceleration of the sensor origin (m/s^2, gravity
        not included), in sensor axes; None = 0 (quasi-static, Eqs. (3.3)-(3.4)).
    g_base : (3,) gravity in ``base_link``, m/s^2.

    Returns
    -------
    (6,) ``[Fx, Fy, Fz, Tx, Ty, Tz]`` in the sensor frame, N and N m about
    the sensor origin.
    """
    r = np.asarray(R_base_sensor, dtype=float)
    if r.shape != (3, 3):
        raise ValueError(f"R_base_sensor must have shape (3, 3), got {r.shape}")
    return _tool_wrench_scalar(params.mass, params.com.tolist(), params.inertia.tolist(),
                               r.tolist(), _vec3(g_base, "g_base"), _vec3(omega_s, "omega_s"),
                               _vec3(alpha_s, "alpha_s"), _vec3(acc_s, "acc_s"))


def _tool_wrench_scalar(m, c, inertia, r, g_base, w, al, a):
    """:func:`tool_wrench` on Python floats (``r`` nested lists, sensor-frame
    ``w``, ``al``, ``a``); returns a new (6,) array."""
    cx, cy, cz = c
    wx, wy, wz = w
    ax_, ay_, az_ = al
    # gravity in sensor axes: R^T g
    gx = r[0][0] * g_base[0] + r[1][0] * g_base[1] + r[2][0] * g_base[2]
    gy = r[0][1] * g_base[0] + r[1][1] * g_base[1] + r[2][1] * g_base[2]
    gz = r[0][2] * g_base[0] + r[1][2] * g_base[1] + r[2][2] * g_base[2]
    # omega x c, then omega x (omega x c), alpha x c
    ux, uy, uz = wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx
    vx, vy, vz = wy * uz - wz * uy, wz * ux - wx * uz, wx * uy - wy * ux
    px, py, pz = ay_ * cz - az_ * cy, az_ * cx - ax_ * cz, ax_ * cy - ay_ * cx
    fx = m * (gx - (a[0] + px + vx))
    fy = m * (gy - (a[1] + py + vy))
    fz = m * (gz - (a[2] + pz + vz))
    i0, i1, i2 = inertia
    iwx = i0[0] * wx + i0[1] * wy + i0[2] * wz
    iwy = i1[0] * wx + i1[1] * wy + i1[2] * wz
    iwz = i2[0] * wx + i2[1] * wy + i2[2] * wz
    tx = (cy * fz - cz * fy) - (i0[0] * ax_ + i0[1] * ay_ + i0[2] * az_) - (wy * iwz - wz * iwy)
    ty = (cz * fx - cx * fz) - (i1[0] * ax_ + i1[1] * ay_ + i1[2] * az_) - (wz * iwx - wx * iwz)
    tz = (cx * fy - cy * fx) - (i2[0] * ax_ + i2[1] * ay_ + i2[2] * az_) - (wx * iwy - wy * iwx)
    return np.array((fx, fy, fz, tx, ty, tz))


def tool_regressor(R_base_sensor, omega_s=None, alpha_s=None, acc_s=None,
                   g_base=GRAVITY_BASE) -> np.ndarray:
    """The tool wrench as linear in the parameters: ``Y @ params.parameter_vector()``.

    ``F = m (g - a) - (alpha x + omega x omega x)(m c)``,
    ``T = (m c) x (g - a) - I_O alpha - omega x (I_O omega)`` with ``I_O``
    the inertia about the sensor origin. Vectorised over samples.

    Parameters
    ----------
    R_base_sensor : (N, 3, 3) or (3, 3)
    omega_s, alpha_s, acc_s : (N, 3) or (3,), sensor axes; None = 0.
    g_base : (3,) gravity in ``base_link``.

    Returns
    -------
    (N, 6, 10) (or (6, 10) for one sample).
    """
    r = np.asarray(R_base_sensor, dtype=float)
    single = r.ndim == 2
    r = r.reshape(-1, 3, 3)
    n = r.shape[0]

    def stack(v):
        return np.zeros((n, 3)) if v is None else np.broadcast_to(
            np.asarray(v, dtype=float).reshape(-1, 3), (n, 3))

    w, al, a = stack(omega_s), stack(alpha_s), stack(acc_s)
    g_s = np.einsum("nji,j->ni", r, np.asarray(g_base, dtype=float))
    y = np.zeros((n, 6, 10))
    y[:, :3, 0] = g_s - a
    wx = _skew(w)
    y[:, :3, 1:4] = -(_skew(al) + wx @ wx)
    y[:, 3:, 1:4] = -_skew(g_s - a)
    y[:, 3:, 4:] = -(_inertia_map(al) + wx @ _inertia_map(w))
    return y[0] if single else y


def to_base_aligned(wrench_s, R_base_sensor) -> np.ndarray:
    """Rotate a sensor-frame wrench ``(6,)`` (or ``(N, 6)`` with ``(N, 3, 3)``)
    to ``base_link`` axes; moments stay about the sensor origin
    (``ft_sensor_base_aligned``, DESIGN.md §2)."""
    w = np.asarray(wrench_s, dtype=float)
    r = np.asarray(R_base_sensor, dtype=float)
    out = np.empty_like(w)
    out[..., :3] = np.einsum("...ij,...j->...i", r, w[..., :3])
    out[..., 3:] = np.einsum("...ij,...j->...i", r, w[..., 3:])
    return out


def compensate(raw, bias, params: ToolParameters, R_base_sensor, omega_s=None, alpha_s=None,
               acc_s=None, g_base=GRAVITY_BASE) -> np.ndarray:
    """External wrench in the sensor frame: ``raw - bias - tool_wrench(...)``.

    ``raw``, ``bias`` : (6,) sensor frame. The other arguments are those of
    :func:`tool_wrench`. Pass the result through :func:`to_base_aligned`
    for ``ft_sensor/compensated``.
    """
    raw = np.asarray(raw, dtype=float)
    bias = np.asarray(bias, dtype=float)
    if raw.shape != (6,) or bias.shape != (6,):
        raise ValueError(f"raw and bias must have shape (6,), got {raw.shape} and {bias.shape}")
    return raw - bias - tool_wrench(params, R_base_sensor, omega_s, alpha_s, acc_s, g_base)


# --------------------------------------------------------------------------
# identification
# --------------------------------------------------------------------------

def _static_regressor(r, g_base):
    """(N, 6, 10): columns ``[m, m c (3), b_F (3), b_T (3)]`` for static poses."""
    y = tool_regressor(r, g_base=g_base)
    n = y.shape[0]
    out = np.zeros((n, 6, 10))
    out[:, :, :4] = y[:, :, :4]
    out[:, :, 4:] = np.eye(6)
    return out


def _column_scaled_cond(a: np.ndarray) -> float:
    norms = np.linalg.norm(a, axis=0)
    if np.any(norms == 0):
        return math.inf
    return float(np.linalg.cond(a / norms))


def static_condition_number(R_list, g: float = 9.81) -> float:
    """Condition number of the column-scaled regressor of :func:`identify_tool`
    for the sensor orientations ``R_list`` (N, 3, 3): 1 is ideal, the full
    sphere gives ~2, and :func:`identify_tool` refuses above 1e6."""
    r = np.asarray(R_list, dtype=float)
    return _column_scaled_cond(_static_regressor(r, (0.0, 0.0, -g)).reshape(-1, 10))


def identify_tool(R_list, wrench_list, g: float = 9.81):
    """Mass, centre of mass and sensor bias from static poses (linear LS).

    At rest ``F_i = m g_i + b_F`` and ``T_i = (m c) x g_i + b_T`` with
    ``g_i = R_i^T g_base`` -- linear in ``[m, m c, b_F, b_T]`` (10 unknowns,
    6 equations a pose). Needs gravity in at least three non-coplanar sensor
    directions for ``c`` and to tell ``b_F`` from ``m``
    (:func:`calibration_poses`).

    Parameters
    ----------
    R_list : (N, 3, 3) sensor orientations in ``base_link``.
    wrench_list : (N, 6) raw readings (mean over a still window per pose).
    g : float, gravity magnitude, m/s^2 (along -z of ``base_link``).

    Returns
    -------
    params : ToolParameters with mass and com (inertia zero).
    bias : (6,) sensor bias, N and N m.
    """
    r = np.asarray(R_list, dtype=float)
    wr = np.asarray(wrench_list, dtype=float)
    if r.ndim != 3 or r.shape[1:] != (3, 3) or wr.shape != (r.shape[0], 6):
        raise ValueError(f"R_list must be (N, 3, 3) and wrench_list (N, 6), "
                         f"got {r.shape} and {wr.shape}")
    a = _static_regressor(r, (0.0, 0.0, -g)).reshape(-1, 10)
    if _column_scaled_cond(a) > 1e6:
        raise ValueError(f"the {r.shape[0]} calibration poses do not excite every parameter "
                         f"(condition number {_column_scaled_cond(a):.3g}); use "
                         f"calibration_poses() or vary the orientation more")
    x = np.linalg.lstsq(a, wr.reshape(-1), rcond=None)[0]
    m = x[0]
    if m <= 0:
        raise ValueError(f"identified tool mass {m:.4g} kg is not positive; are the wrench "
                         f"signs those of ft_sensor/raw (tool on sensor)?")
    return ToolParameters(mass=m, com=x[1:4] / m), x[4:].copy()


def identify_inertia(params: ToolParameters, bias, R_list, omega_s, alpha_s, acc_s,
                     wrench_list, g: float = 9.81) -> ToolParameters:
    """Inertia about the COM from dynamic samples, given mass, COM and bias.

    After removing the bias and the mass/COM part of :func:`tool_regressor`,
    the torque rows are ``-(I_O alpha + omega x I_O omega)``: linear in the 6
    entries of ``I_O`` (about the sensor origin), solved by least squares and
    moved to the COM (``I = I_O + m [c]x [c]x``). Needs angular
    accelerations and velocities about all axes; the force rows carry no
    inertia information and are not used.

    Parameters
    ----------
    params : ToolParameters (mass and com used; inertia ignored).
    bias : (6,)
    R_list : (N, 3, 3); omega_s, alpha_s, acc_s : (N, 3) sensor axes;
    wrench_list : (N, 6) raw readings; g : gravity magnitude.

    Returns
    -------
    ToolParameters with the identified inertia.
    """
    y = tool_regressor(R_list, omega_s, alpha_s, acc_s, g_base=(0.0, 0.0, -g))
    y = y.reshape(-1, 6, 10)
    wr = np.asarray(wrench_list, dtype=float).reshape(-1, 6) - np.asarray(bias, dtype=float)
    known = np.concatenate([[params.mass], params.mass * params.com])
    rhs = (wr - y[:, :, :4] @ known)[:, 3:].reshape(-1)
    a = y[:, 3:, 4:].reshape(-1, 6)
    if _column_scaled_cond(a) > 1e6:
        raise ValueError(f"the dynamic samples do not excite all inertia parameters "
                         f"(condition number {_column_scaled_cond(a):.3g}); rotate about "
                         f"every axis with varying speed")
    p = np.linalg.lstsq(a, rhs, rcond=None)[0]
    i_o = np.array([[p[0], p[3], p[4]], [p[3], p[1], p[5]], [p[4], p[5], p[2]]])
    cx = _skew(params.com)
    return ToolParameters(mass=params.mass, com=params.com,
                          inertia=i_o + params.mass * cx @ cx)


def _rotation_taking(u, v) -> np.ndarray:
    """The smallest rotation R with ``R u = v`` (unit vectors)."""
    u = np.asarray(u, dtype=float) / np.linalg.norm(u)
    v = np.asarray(v, dtype=float) / np.linalg.norm(v)
    k = np.cross(u, v)
    s, c = np.linalg.norm(k), float(u @ v)
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        axis = np.cross(u, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(u, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    kx = _skew(k / s)
    return np.eye(3) + s * kx + (1.0 - c) * kx @ kx


def _rot_z(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def calibration_poses(n: int = 12, seed: int = 0, *, max_tilt_deg: float = 180.0,
                      nominal_gravity_s=(0.0, 0.0, 1.0), g: float = 9.81):
    """Sensor orientations for :func:`identify_tool`, and how well they condition it.

    Gravity seen in the sensor frame is spread evenly (a Fibonacci spiral)
    over the spherical cap of half-angle ``max_tilt_deg`` around
    ``nominal_gravity_s`` (default sensor +z: the tool pointing down).
    Rotations about the vertical do not change what a static pose measures;
    each pose gets a seeded random yaw, which the arm may replace by any yaw
    it can reach. Turning orientations into joint configurations is the
    simulator's business (inverse kinematics of ``lfd_nodes.sim``).

    Returns
    -------
    R : (n, 3, 3) desired ``R_base_sensor``.
    cond : float, condition number of the column-scaled static regressor
        (1 is ideal; the full sphere with 12 poses gives ~2).
    """
    if n < 3:
        raise ValueError(f"calibration needs at least 3 poses, got n={n!r}")
    if not 0.0 < max_tilt_deg <= 180.0:
        raise ValueError(f"max_tilt_deg must lie in (0, 180], got {max_tilt_deg!r}")
    rng = np.random.default_rng(seed)
    cos_min = math.cos(math.radians(max_tilt_deg))
    golden = math.pi * (3.0 - math.sqrt(5.0))
    k = np.arange(n)
    z = 1.0 - (k + 0.5) / n * (1.0 - cos_min)      # evenly in area over the cap
    rho = np.sqrt(np.maximum(0.0, 1.0 - z ** 2))
    dirs_cap = np.stack([rho * np.cos(golden * k), rho * np.sin(golden * k), z], axis=1)
    to_nominal = _rotation_taking([0.0, 0.0, 1.0], nominal_gravity_s)
    dirs = dirs_cap @ to_nominal.T                  # gravity directions in the sensor frame
    down = np.array([0.0, 0.0, -1.0])
    rs = np.empty((n, 3, 3))
    for i, d in enumerate(dirs):
        # R d = down, i.e. R^T g_base is along d
        rs[i] = _rot_z(rng.uniform(-math.pi, math.pi)) @ _rotation_taking(d, down)
    cond = _column_scaled_cond(_static_regressor(rs, (0.0, 0.0, -g)).reshape(-1, 10))
    return rs, cond


# --------------------------------------------------------------------------
# streaming
# --------------------------------------------------------------------------

class KinematicsEstimator:
    """Angular and linear acceleration of the sensor by causal differentiation.

    Takes, once per sample, the sensor's angular velocity and the linear
    velocity of its origin in ``base_link`` (both from the joint state:
    ``J(q) qdot``) and differentiates them with the FIR of
    :func:`~lfd_nodes.signal.filters.design_derivative`: the derivative at
    the newest sample of a least-squares quadratic through the last
    ``window`` samples. It is exact for velocities quadratic in time, so it
    has no lag at the task's frequencies (``delay_s``, the group delay at
    1 Hz: ~0.02 ms for the default 25 samples at 1 kHz; a line fit,
    ``degree=1``, would lag 12 ms); the price is noise, ~107 times the
    velocity noise per second, which the low-pass after compensation takes
    out. Differentiating in base axes keeps the frame's own rotation out of
    ``d/dt``; rotate the result with ``R^T`` for the sensor frame. The first
    sample after :meth:`reset` primes the history with itself, so a motion
    that starts at rest gives no spurious step.
    """

    def __init__(self, fs: float = 1000.0, window: int = 25, degree: int = 2):
        design = design_derivative(fs, window, degree)
        self._filter = StreamingFilter(design, 6)
        self.delay_s = float(design.group_delay_s(1.0))
        self._x = np.zeros(6)
        self._primed = False

    def reset(self) -> None:
        """Forget the history (episode boundary)."""
        self._primed = False

    def update(self, omega_base, v_base):
        """Add one sample; returns ``(alpha_base (3,), acc_base (3,))``, views
        of a buffer the next call overwrites."""
        x = self._x
        x[:3] = omega_base
        x[3:] = v_base
        if not self._primed:
            self._filter.reset(initial=x)
            self._primed = True
        out = self._filter.process(x)
        return out[:3], out[3:]


class ForceCompensator:
    """Raw wrench -> ``ft_sensor/compensated``, one sample at a time (thesis §3.1).

    Per sample: subtract the bias and the tool's own wrench
    (:func:`tool_wrench`, with accelerations from a
    :class:`KinematicsEstimator` unless given), rotate to base axes
    (:func:`to_base_aligned`), then low-pass (:class:`StreamingFilter`).
    Filtering last, in base axes, delays the external wrench as a whole: the
    tool model is evaluated at the pose the raw sample was taken in, and a
    rotation of the arm does not smear gravity through the filter.

    Parameters
    ----------
    tool_params : ToolParameters
    bias : (6,) sensor bias, N and N m.
    filter_design : FilterDesign, default :func:`design_default`; None = no
        filter.
    fs : float, sample rate, Hz.
    derivative_window : int, samples of the acceleration estimator
        (:class:`KinematicsEstimator`).
    g_base : (3,) gravity in ``base_link``.
    """

    def __init__(self, tool_params: ToolParameters, bias=None,
                 filter_design: FilterDesign | None | str = "default", *, fs: float = 1000.0,
                 derivative_window: int = 25, g_base=GRAVITY_BASE):
        self.tool_params = tool_params
        self.bias = np.zeros(6) if bias is None else np.asarray(bias, dtype=float).copy()
        if self.bias.shape != (6,):
            raise ValueError(f"bias must have shape (6,), got {self.bias.shape}")
        if isinstance(filter_design, str):
            if filter_design != "default":
                raise ValueError(f"filter_design must be a FilterDesign, None or 'default', "
                                 f"got {filter_design!r}")
            filter_design = design_default(fs)
        if filter_design is not None and abs(filter_design.fs - fs) > 1e-9 * fs:
            raise ValueError(f"filter design is for {filter_design.fs} Hz but fs is {fs} Hz")
        self._filter = None if filter_design is None else StreamingFilter(filter_design, 6)
        self.kinematics = KinematicsEstimator(fs, derivative_window)
        self._g = tuple(float(v) for v in g_base)
        self._m = tool_params.mass
        self._c = tool_params.com.tolist()
        self._inertia = tool_params.inertia.tolist()
        self._bias = self.bias.tolist()
        self._x = np.zeros(6)

    @property
    def group_delay_s(self) -> float:
        """Delay of the low-pass at DC, seconds (0 without a filter)."""
        return 0.0 if self._filter is None else self._filter.group_delay_s

    def set_bias(self, bias) -> None:
        """Replace the sensor bias (6,), e.g. after a tare at an episode start."""
        bias = np.asarray(bias, dtype=float)
        if bias.shape != (6,) or not np.all(np.isfinite(bias)):
            raise ValueError(f"bias must be 6 finite numbers, got {bias!r}")
        self.bias = bias.copy()
        self._bias = bias.tolist()

    def reset(self) -> None:
        """Episode boundary: clear the filter and the differentiator."""
        if self._filter is not None:
            self._filter.reset()
        self.kinematics.reset()

    def step(self, raw, R_base_sensor, omega_base=None, v_base=None, *, alpha_base=None,
             acc_base=None) -> np.ndarray:
        """One sample: ``raw`` (6,) sensor frame -> compensated (6,) in base axes.

        Parameters
        ----------
        raw : (6,) ``ft_sensor/raw``.
        R_base_sensor : (3, 3) sensor orientation at the sample.
        omega_base : (3,) sensor angular velocity in base axes, rad/s; None = 0.
        v_base : (3,) velocity of the sensor origin in base axes, m/s; with
            ``omega_base`` it feeds the acceleration estimator. None (and no
            ``acc_base``) = quasi-static compensation, Eqs. (3.3)-(3.4).
        alpha_base, acc_base : (3,) accelerations in base axes when known
            (they bypass the estimator).

        Returns
        -------
        (6,) the filter's output buffer (overwritten by the next call).
        """
        r = R_base_sensor.tolist() if isinstance(R_base_sensor, np.ndarray) else R_base_sensor
        raw = raw.tolist() if isinstance(raw, np.ndarray) else raw
        if alpha_base is None and acc_base is None and v_base is not None:
            alpha_base, acc_base = self.kinematics.update(
                (0.0, 0.0, 0.0) if omega_base is None else omega_base, v_base)
        w = _to_sensor(r, omega_base)
        al = _to_sensor(r, alpha_base)
        a = _to_sensor(r, acc_base)
        t = _tool_wrench_scalar(self._m, self._c, self._inertia, r, self._g, w, al, a)
        b = self._bias
        e = [raw[i] - b[i] - t[i] for i in range(6)]
        x = self._x
        x[0] = r[0][0] * e[0] + r[0][1] * e[1] + r[0][2] * e[2]
        x[1] = r[1][0] * e[0] + r[1][1] * e[1] + r[1][2] * e[2]
        x[2] = r[2][0] * e[0] + r[2][1] * e[1] + r[2][2] * e[2]
        x[3] = r[0][0] * e[3] + r[0][1] * e[4] + r[0][2] * e[5]
        x[4] = r[1][0] * e[3] + r[1][1] * e[4] + r[1][2] * e[5]
        x[5] = r[2][0] * e[3] + r[2][1] * e[4] + r[2][2] * e[5]
        if self._filter is None:
            return x
        return self._filter.process(x)


def _to_sensor(r, v_base):
    """``R^T v`` on floats; None -> zeros."""
    if v_base is None:
        return (0.0, 0.0, 0.0)
    x, y, z = v_base.tolist() if isinstance(v_base, np.ndarray) else v_base
    return (r[0][0] * x + r[1][0] * y + r[2][0] * z,
            r[0][1] * x + r[1][1] * y + r[2][1] * z,
            r[0][2] * x + r[1][2] * y + r[2][2] * z)

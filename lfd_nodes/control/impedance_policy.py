"""Reproduction of a learned impedance behaviour: virtual springs on a PGMM (thesis §5.2, Table 5.1).

The collaborative table-assembly rig (§1.4.3, §5.3): the robot holds the
table; its behaviour is a set of virtual springs, one per PGMM component,
each pulling the end effector towards the component's positional centre
with a learned stiffness, Eq. (5.4):

    F_d = sum_i h_i K_i^P (mu^x_i - x)

with the influences ``h_i`` of Eq. (5.2) computed from the current
datapoint ``xi = [x, selected wrench components]`` and the current candidate
frames (Eq. (5.1)). ``F_d`` goes to the arm's inner Cartesian impedance law
(inside the sim, ``tau = J^T F_d + D + compensation``) on
``robot/wrench_command``; its torque part is zero (the orientation is held
by the rig's documented rotational stiffness).

Frames (``N_P = 2``, §5.3.1) — :func:`frames_for`:

* robot: the fixed base frame, ``A = I``, ``b = 0``;
* leg: the mocap pose of the leg being assembled (``mocap/leg``).
  ``A`` carries the leg's *swing* rotation on the position block and
  ``b`` its position (the thesis's rule: "a 3D coordinate frame is replicated
  for x and F, the offset only set to x"; here the wrench features are
  single selected components, not 3-vectors, so ``A`` leaves them alone).
  CHOICE: the swing rotation (the rotation that takes the nominal leg axis
  to the observed one, :func:`swing_rotation`) instead of the full
  orientation, because a leg is symmetric about its axis: turning it while
  it is screwed changes the mocap orientation by whole turns without
  changing the task, and would smear a stiff component around a ring in the
  leg frame. A TILT changes the swing rotation, so a leg tilted in a thread
  (§5.3.2, Fig. 5.7b) is far from every stiff component in its frame —
  but Eq. (5.2) normalises the influences, and when the compliant
  components are farther still the nearest stiff one wins anyway (measured
  in session 5: docs/results_table_assembly.md). Hence the leg-frame gate
  below.

The leg-frame gate (CHOICE, beyond the thesis; :meth:`ImpedanceModel.influences`).
A component acts only where its Gaussian in the LEG frame covers where the
end effector is relative to the leg: a component whose leg-frame position
block gives a Mahalanobis distance beyond the chi-square quantile
``PolicyLimits.leg_gate`` (3 degrees of freedom; 0.999 -> d² = 16.27) has its
influence removed, and the removed share is compliant (it pulls with no
spring; the rest is NOT renormalised, so a leg seen where no component has
seen it leaves the arm compliant, the safe state of issue 7 item 4). Why:
in the thesis one broad compliant component "encodes the remaining points in
the data space" (§5.3.1), so an unexplained leg pose falls to it; our
demonstrations have two narrow compliant behaviours (learn_table notes,
step 3) and Eq. (5.2)'s normalisation then hands a tilted leg to the nearest
(stiff) component although its leg-frame d² is ~10³. Measured before the
gate was written (session 6, model ``s5/full``, the 18 trial bags of session
5, every 20 ms: ``bench/diag_table_novelty.py``): the winning component's
leg-frame d² while screwing, max 8.5 over the 12 assembly trials (no
influence gated in the screwing windows, <= 0.7 % outside them); in the
tilted trials' push windows median 587–1053 (98–100 % of the influence
gated). Models without a leg frame (force_only) are not gated:
nothing to see with. ``leg_gate = 1.0`` turns the gate off (the thesis's
Eq. (5.2) alone).

Learning rate. The controller decimates its inputs exactly as the learner
resampled the bags (:mod:`lfd_nodes.jobs.learn_table`): the wrench is the
mean over each learning period, the end-effector position and the leg pose
are the values at the period's last tick. The model (``h_i``, ``mu^x_i``)
is stepped once per period; the spring force is recomputed every control
tick from the held ``h_i``, ``mu^x_i`` and the CURRENT ``x`` (the springs
are continuous in ``x``; holding ``F_d`` constant for a period would feed
the arm a delayed, stiffer-looking command).

Safety (issue 7 item 4: "a stale or invalid input leaves the arm
compliant, never stiff"): ``F_d = 0`` — the arm in pure gravity and load
compensation, the compliant state — whenever

* the wrench or the joint-derived position is non-finite,
* the leg pose is missing, non-finite or older than ``stale_s`` (models
  with a leg frame),
* the model's responsibilities are not finite;

``|F_d|`` is clipped to ``force_limit`` (N), and each ``K_i`` to eigenvalues
in ``[0, stiffness_limit]`` N/m when the policy is built.

Model file: :class:`ImpedanceModel` (registered with
:mod:`lfd_nodes.learning.model_io`), the PGMM, the springs of both
estimators and the feature layout in one ``.npz``.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from lfd_nodes.bag.dataset import WRENCH_NAMES
from lfd_nodes.learning.errors import LearningError, ModelFileError
from lfd_nodes.learning.model_io import load_model, register_model
from lfd_nodes.learning.pgmm import ParametricGMM, project_to_frames

__all__ = ["FRAMES", "ImpedanceModel", "ImpedancePolicy", "PolicyLimits", "frames_for",
           "swing_rotation", "quat_to_matrix", "model_columns", "leg_gate_d2", "DEFAULT_LEG_GATE"]

#: Candidate frame names a model may use, in the order they enter the PGMM.
FRAMES = ("robot", "leg")
#: The leg-frame gate's default chi-square quantile (module notes; 1.0 = off).
DEFAULT_LEG_GATE = 0.999
#: The leg's symmetry axis in its own body frame, and the direction it has
#: in base axes when the leg stands upright in its thread (the reference of
#: the swing rotation). CHOICE, matching a leg modelled along its body z;
#: models store their own values in the header.
LEG_AXIS_BODY = (0.0, 0.0, 1.0)
LEG_AXIS_REF = (0.0, 0.0, 1.0)


# ------------------------------------------------------------------ geometry

def quat_to_matrix(q):
    """Rotation matrices from ROS-order quaternions ``[qx, qy, qz, qw]``.

    Parameters
    ----------
    q : array_like, shape (4,) or (N, 4)
        Normalised on the way (a zero quaternion raises).

    Returns
    -------
    ndarray, shape (3, 3) or (N, 3, 3)
    """
    q = np.asarray(q, dtype=float)
    single = q.ndim == 1
    q = np.atleast_2d(q)
    n = np.linalg.norm(q, axis=1, keepdims=True)
    if np.any(n < 1e-9):
        raise LearningError("a leg pose has a zero quaternion")
    x, y, z, w = (q / n).T
    R = np.empty((q.shape[0], 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - z * w)
    R[:, 0, 2] = 2 * (x * z + y * w)
    R[:, 1, 0] = 2 * (x * y + z * w)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - x * w)
    R[:, 2, 0] = 2 * (x * z - y * w)
    R[:, 2, 1] = 2 * (y * z + x * w)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R[0] if single else R


def swing_rotation(R, axis_body=LEG_AXIS_BODY, axis_ref=LEG_AXIS_REF):
    """The rotation taking ``axis_ref`` to the observed leg axis ``R @ axis_body``, without twist.

    Rodrigues' formula about ``axis_ref x a``; at ``a = -axis_ref`` (the leg
    upside down) a half turn about a fixed perpendicular.

    Parameters
    ----------
    R : array_like, shape (3, 3) or (N, 3, 3)
        Leg orientation in base axes.

    Returns
    -------
    ndarray, same shape as ``R``
    """
    R = np.asarray(R, dtype=float)
    single = R.ndim == 2
    R = np.atleast_3d(R) if not single else R[None]
    u = np.asarray(axis_body, dtype=float)
    r = np.asarray(axis_ref, dtype=float)
    r = r / np.linalg.norm(r)
    a = R @ (u / np.linalg.norm(u))                                    # (N, 3)
    v = np.cross(r, a)
    c = a @ r
    out = np.empty_like(R)
    for k in range(R.shape[0]):
        if c[k] < -1.0 + 1e-9:
            perp = np.cross(r, [1.0, 0.0, 0.0])
            if np.linalg.norm(perp) < 1e-6:
                perp = np.cross(r, [0.0, 1.0, 0.0])
            perp /= np.linalg.norm(perp)
            out[k] = 2.0 * np.outer(perp, perp) - np.eye(3)
            continue
        vx = np.array([[0.0, -v[k, 2], v[k, 1]], [v[k, 2], 0.0, -v[k, 0]], [-v[k, 1], v[k, 0], 0.0]])
        out[k] = np.eye(3) + vx + vx @ vx / (1.0 + c[k])
    return out[0] if single else out


def frames_for(frames, n_features, leg_pose7=None, n=None, *, axis_body=LEG_AXIS_BODY,
               axis_ref=LEG_AXIS_REF):
    """Task parameters ``{A_{n,j}, b_{n,j}}`` of the table rig (§5.3, Table 5.1 step 1).

    Parameters
    ----------
    frames : sequence of str
        Subset of :data:`FRAMES`, in model order.
    n_features : int
        D; the position is features 0..2.
    leg_pose7 : array_like, shape (N, 7), optional
        ``[x, y, z, qx, qy, qz, qw]`` of the leg in base coordinates (m).
        Needed when ``"leg"`` is a frame.
    n : int, optional
        N when no leg frame is used.

    Returns
    -------
    A : ndarray, shape (N, P, D, D)
    b : ndarray, shape (N, P, D)
    """
    frames = tuple(frames)
    bad = [f for f in frames if f not in FRAMES]
    if bad or not frames:
        raise LearningError(f"frames must be a non-empty subset of {FRAMES}, got {frames}")
    if "leg" in frames:
        if leg_pose7 is None:
            raise LearningError("a leg frame needs the leg poses (mocap/leg)")
        leg = np.atleast_2d(np.asarray(leg_pose7, dtype=float))
        if leg.shape[1] != 7:
            raise LearningError(f"leg poses must be (N, 7), got {leg.shape}")
        n = leg.shape[0]
    if n is None:
        raise LearningError("n is required when no leg frame is used")
    A = np.broadcast_to(np.eye(n_features), (n, len(frames), n_features, n_features)).copy()
    b = np.zeros((n, len(frames), n_features))
    if "leg" in frames:
        j = frames.index("leg")
        A[:, j, :3, :3] = swing_rotation(quat_to_matrix(leg[:, 3:]), axis_body, axis_ref)
        b[:, j, :3] = leg[:, :3]
    return A, b


@functools.lru_cache(maxsize=8)
def leg_gate_d2(quantile):
    """The leg-frame gate's bound: the chi-square quantile with 3 degrees of freedom (d²)."""
    from scipy.stats import chi2
    return float(chi2.ppf(quantile, 3))


def model_columns(positions, wrench, selected):
    """The datapoints ``xi = [x, wrench[selected]]`` (§5.1.2), shape (N, 3 + len(selected))."""
    x = np.atleast_2d(np.asarray(positions, dtype=float))
    w = np.atleast_2d(np.asarray(wrench, dtype=float))
    return np.hstack([x, w[:, list(selected)]])


# ------------------------------------------------------------------ model file

@register_model
class ImpedanceModel:
    """A PGMM with one virtual spring per component, and the feature layout (Table 5.1).

    Parameters
    ----------
    pgmm : ParametricGMM
        Fitted on ``xi = [x (m), wrench components in `selected`]``.
    stiffness : array_like, shape (K, 3, 3)
        ``K_i^P`` used in reproduction, N/m (WLS + nearest SPSD, Eq. (5.5)).
    stiffness_inv : array_like, shape (K, 3, 3)
        The inverse-covariance estimate (§5.3.2 baseline), 1/m² (kept for the report).
    selected : sequence of int
        Indices into ``WRENCH_NAMES`` of the wrench features, in column order.
    frames : sequence of str
        Candidate frames of the PGMM, in order (subset of :data:`FRAMES`).
    learning_rate_hz : float
    axis_body, axis_ref : 3-sequences
        Of :func:`swing_rotation`.
    """

    def __init__(self, pgmm, stiffness, stiffness_inv, *, selected, frames, learning_rate_hz,
                 axis_body=LEG_AXIS_BODY, axis_ref=LEG_AXIS_REF):
        self.pgmm = pgmm
        self.stiffness = np.asarray(stiffness, dtype=float)
        self.stiffness_inv = np.asarray(stiffness_inv, dtype=float)
        self.selected = tuple(int(i) for i in selected)
        self.frames = tuple(frames)
        self.learning_rate_hz = float(learning_rate_hz)
        self.axis_body = tuple(float(v) for v in axis_body)
        self.axis_ref = tuple(float(v) for v in axis_ref)
        self._validate()

    def _validate(self):
        k, p, d = self.pgmm.means_.shape
        if self.stiffness.shape != (k, 3, 3) or self.stiffness_inv.shape != (k, 3, 3):
            raise LearningError(f"stiffness arrays must be ({k}, 3, 3), got {self.stiffness.shape} "
                                f"and {self.stiffness_inv.shape}")
        if any(not 0 <= i < 6 for i in self.selected) or len(set(self.selected)) != len(self.selected):
            raise LearningError(f"selected must be distinct wrench indices 0..5, got {self.selected}")
        if d != 3 + len(self.selected):
            raise LearningError(f"the PGMM has {d} features but x + {len(self.selected)} selected "
                                f"wrench components make {3 + len(self.selected)}")
        if len(self.frames) != p or any(f not in FRAMES for f in self.frames):
            raise LearningError(f"frames {self.frames} do not match the PGMM's {p} frames of {FRAMES}")
        if not (math.isfinite(self.learning_rate_hz) and self.learning_rate_hz > 0):
            raise LearningError(f"learning_rate_hz must be > 0, got {self.learning_rate_hz}")

    @property
    def selected_names(self):
        return tuple(WRENCH_NAMES[i] for i in self.selected)

    @property
    def n_components(self):
        return self.pgmm.means_.shape[0]

    def frames_for(self, leg_pose7=None, n=None):
        return frames_for(self.frames, 3 + len(self.selected), leg_pose7, n,
                          axis_body=self.axis_body, axis_ref=self.axis_ref)

    def responsibilities(self, positions, wrench, leg_pose7=None):
        """``h_{n,i}`` (Eq. (5.2)) and the product centres' positions ``mu^x_{n,i}`` (Eq. (5.1)).

        Returns
        -------
        h : ndarray, shape (N, K)
        mu_x : ndarray, shape (N, K, 3)
        """
        h, mu, _, _ = self._eq52(positions, wrench, leg_pose7)
        return h, mu

    def _eq52(self, positions, wrench, leg_pose7):
        """Eq. (5.2)'s ``h``, the centres ``mu^x``, and the datapoints and frames they came from."""
        X = model_columns(positions, wrench, self.selected)
        A, b = self.frames_for(leg_pose7, n=X.shape[0])
        means, _ = self.pgmm.product(A, b)
        return self.pgmm.predict_proba(X, A, b), means[..., :3], X, (A, b)

    def _leg_frame_d2(self, X, frames):
        j = self.frames.index("leg")
        xl = project_to_frames(X, *frames)[:, j, :3]                # x^(L) = A_L^-1 (x - b_L)
        d = xl[:, None, :] - self.pgmm.means_[None, :, j, :3]         # (N, K, 3)
        prec = np.linalg.inv(self.pgmm.covars_[:, j, :3, :3])         # (K, 3, 3)
        return np.einsum("nki,kij,nkj->nk", d, prec, d)

    def leg_frame_d2(self, positions, leg_pose7):
        """Mahalanobis distance² of ``x`` to each component's leg-frame position block, (N, K).

        ``(x^(L) - Z^mu_{i,L,x})^T (Z^Sigma_{i,L,xx})^-1 (x^(L) - Z^mu_{i,L,x})`` with
        ``x^(L) = A_L^-1 (x - b_L)`` (the argument of Eq. (5.3), position block only).
        """
        if "leg" not in self.frames:
            raise LearningError("the model has no leg frame")
        x = np.atleast_2d(np.asarray(positions, dtype=float))
        X = model_columns(x, np.zeros((x.shape[0], 6)), self.selected)   # the wrench does not enter
        return self._leg_frame_d2(X, self.frames_for(leg_pose7, n=x.shape[0]))

    def influences(self, positions, wrench, leg_pose7=None, *, leg_gate=DEFAULT_LEG_GATE):
        """The influences the springs use: Eq. (5.2) with the leg-frame gate (module notes).

        Returns
        -------
        h : ndarray, shape (N, K)
            ``h_{n,i}``, zero for the components gated out (rows sum to <= 1).
        mu_x : ndarray, shape (N, K, 3)
        gated : ndarray of bool, shape (N, K)
        """
        h, mu, X, frames = self._eq52(positions, wrench, leg_pose7)
        gated = np.zeros(h.shape, dtype=bool)
        if "leg" in self.frames and leg_gate < 1.0:
            gated = self._leg_frame_d2(X, frames) > leg_gate_d2(leg_gate)
            h = np.where(gated, 0.0, h)
        return h, mu, gated

    def _to_arrays(self):
        gp, ga = self.pgmm._to_arrays()
        params = {"pgmm": gp, "selected": list(self.selected), "frames": list(self.frames),
                  "learning_rate_hz": self.learning_rate_hz, "axis_body": list(self.axis_body),
                  "axis_ref": list(self.axis_ref)}
        arrays = {f"pgmm_{k}": v for k, v in ga.items()}
        arrays["stiffness"] = self.stiffness
        arrays["stiffness_inv"] = self.stiffness_inv
        return params, arrays

    @classmethod
    def _from_arrays(cls, params, arrays):
        ga = {k[len("pgmm_"):]: v for k, v in arrays.items() if k.startswith("pgmm_")}
        pgmm = ParametricGMM._from_arrays(params["pgmm"], ga)
        return cls(pgmm, arrays["stiffness"], arrays["stiffness_inv"], selected=params["selected"],
                   frames=params["frames"], learning_rate_hz=params["learning_rate_hz"],
                   axis_body=params.get("axis_body", LEG_AXIS_BODY),
                   axis_ref=params.get("axis_ref", LEG_AXIS_REF))


# ------------------------------------------------------------------ policy

@dataclass(frozen=True)
class PolicyLimits:
    """Limits of the impedance mode (issue 7 item 4).

    Attributes
    ----------
    force_limit : N, the largest ``|F_d|`` commanded (the KUKA LWR's
        Cartesian impedance mode is used with tens of N; 60 N is a safe cap
        for a person working at the table).
    stiffness_limit : N/m, largest eigenvalue of any ``K_i`` (the LWR's
        Cartesian stiffness range tops at 5000 N/m; 3000 leaves margin).
    stale_s : s of sim time after which a leg pose is too old (the mocap
        runs at 30 Hz: 0.2 s is six frames lost).
    leg_gate : the leg-frame gate's chi-square quantile (module notes), in
        (0, 1]; 1.0 turns the gate off.
    """

    force_limit: float = 60.0
    stiffness_limit: float = 3000.0
    stale_s: float = 0.2
    leg_gate: float = DEFAULT_LEG_GATE

    def __post_init__(self):
        for key in ("force_limit", "stiffness_limit", "stale_s"):
            v = getattr(self, key)
            if isinstance(v, bool) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"{key} must be a positive number, got {v!r}")
        g = self.leg_gate
        if isinstance(g, bool) or not (isinstance(g, (int, float)) and 0.0 < g <= 1.0):
            raise ValueError(f"leg_gate must be a quantile in (0, 1] (1 = off), got {g!r}")


def clip_stiffness(K, limit):
    """Each ``K_i`` symmetrised with its eigenvalues clipped to ``[0, limit]``, shape (K, 3, 3)."""
    K = 0.5 * (K + np.swapaxes(K, -1, -2))
    w, V = np.linalg.eigh(K)
    w = np.clip(w, 0.0, limit)
    return (V * w[..., None, :]) @ np.swapaxes(V, -1, -2)


class ImpedancePolicy:
    """Table 5.1 step 4, one control tick at a time.

    Parameters
    ----------
    model : ImpedanceModel
    control_rate_hz : float
        Rate of :meth:`update` calls (the sim's 1 kHz).
    limits : PolicyLimits

    Attributes
    ----------
    h : ndarray, shape (K,)
        Influences of the last model step (zeros while compliant by safety;
        zero for the components the leg-frame gate removed, ``gated``).
    stiffness_now : ndarray, shape (3, 3)
        ``sum_i h_i K_i`` of the last model step (Fig. 5.5), N/m.
    reason : str
        Why the last command was forced to zero ("" when it was not).
    """

    kind = "impedance"

    def __init__(self, model: ImpedanceModel, *, control_rate_hz: float = 1000.0,
                 limits: PolicyLimits = PolicyLimits()):
        self.model = model
        self.limits = limits
        ratio = control_rate_hz / model.learning_rate_hz
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(f"learning rate {model.learning_rate_hz} Hz must divide the control rate "
                             f"{control_rate_hz} Hz")
        self.period_ticks = int(round(ratio))
        self.K = clip_stiffness(model.stiffness, limits.stiffness_limit)
        self.uses_leg = "leg" in model.frames
        self.stale_ns = int(round(limits.stale_s * 1e9))
        self.n_nonfinite = 0
        # One model step now, on a neutral input, so its first-call costs are paid before any
        # tick: the leg gate's chi-square bound imports scipy.stats, 14 s of wall time at load
        # average ~10 on 2 cores, and a full trial's first model step held the lockstep sim
        # past its 2 s timeout (two held commands, the trial marked non-deterministic).
        self.model.influences(np.zeros((1, 3)), np.zeros((1, 6)),
                              np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]]) if self.uses_leg else None,
                              leg_gate=limits.leg_gate)
        self.reset()

    @classmethod
    def from_file(cls, path, **kwargs):
        model = load_model(path)
        if not isinstance(model, ImpedanceModel):
            raise ModelFileError(f"{path}: a {type(model).__name__} model, the impedance mode needs "
                                 "an ImpedanceModel (lfd_nodes.jobs.learn_table)")
        return cls(model, **kwargs)

    def reset(self):
        k = self.model.n_components
        self._sum = np.zeros(6)
        self._count = 0
        self.h = np.zeros(k)
        self.gated = np.zeros(k, dtype=bool)
        self.mu_x = np.zeros((k, 3))
        self.stiffness_now = np.zeros((3, 3))
        self._engaged = False
        self.reason = "no model step yet"

    @property
    def engaged(self) -> bool:
        """A model step has run since the last refusal (the springs act)."""
        return self._engaged

    def _disengage(self, reason):
        self._engaged = False
        self.h = np.zeros_like(self.h)
        self.stiffness_now = np.zeros((3, 3))
        self.reason = reason
        self._sum[:] = 0.0
        self._count = 0
        return np.zeros(6)

    def update(self, stamp_ns: int, wrench, position, leg_pose7=None, leg_stamp_ns=None):
        """One control tick: the wrench command ``[Fx, Fy, Fz, 0, 0, 0]`` (N), base axes.

        Parameters
        ----------
        stamp_ns : int
            This tick's stamp.
        wrench : 6 floats
            Compensated wrench (frame ``ft_sensor_base_aligned``).
        position : 3 floats
            End-effector position ``x`` in base coordinates (fk of the joints), m.
        leg_pose7 : 7 floats or None
            Latest leg pose (base coordinates), with its stamp ``leg_stamp_ns``.
        """
        w = np.asarray(wrench, dtype=float)
        x = np.asarray(position, dtype=float)
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            return self._disengage("non-finite or malformed wrench")
        if x.shape != (3,) or not np.all(np.isfinite(x)):
            return self._disengage("non-finite end-effector position")
        leg = None
        if self.uses_leg:
            if leg_pose7 is None or leg_stamp_ns is None:
                return self._disengage("no leg pose (mocap/leg) yet")
            leg = np.asarray(leg_pose7, dtype=float)
            if leg.shape != (7,) or not np.all(np.isfinite(leg)) or np.linalg.norm(leg[3:]) < 1e-6:
                return self._disengage("invalid leg pose")
            if stamp_ns - leg_stamp_ns > self.stale_ns:
                return self._disengage(f"leg pose {(stamp_ns - leg_stamp_ns) * 1e-6:.0f} ms old "
                                       f"(limit {self.limits.stale_s * 1e3:g} ms)")
        self._sum += w          # (1 kHz: no errstate here; a sum that overflows is caught at the period's end)
        self._count += 1
        if self._count >= self.period_ticks:
            with np.errstate(over="ignore", invalid="ignore"):
                mean = self._sum / self._count
            self._sum[:] = 0.0
            self._count = 0
            if not np.all(np.isfinite(mean)):         # finite samples whose sum overflowed: no model step
                self.n_nonfinite += 1
                return self._disengage(f"the period's mean wrench is beyond float range ({mean.tolist()})")
            h, mu, gated = self.model.influences(x[None], mean[None], None if leg is None else leg[None],
                                                 leg_gate=self.limits.leg_gate)
            h, mu = h[0], mu[0]
            self.gated = gated[0]
            if not (np.all(np.isfinite(h)) and np.all(np.isfinite(mu))):
                self.n_nonfinite += 1
                return self._disengage("non-finite model output")
            self.h, self.mu_x = h, mu
            self.stiffness_now = np.tensordot(h, self.K, axes=(0, 0))
            self._engaged = True
            self.reason = ""
        if not self._engaged:
            return np.zeros(6)
        f = np.einsum("k,kij,kj->i", self.h, self.K, self.mu_x - x)
        norm = float(np.linalg.norm(f))
        if norm > self.limits.force_limit:
            f *= self.limits.force_limit / norm
        return np.concatenate([f, np.zeros(3)])

"""The `table_assembly` rig: a KUKA LWR-like arm holding a table, two people, four legs.

Thesis §1.4.3 and §5.3. Pure Python + MuJoCo, no ROS; the `sim` node runs it
(``make_rig("table_assembly")``), and tests or the scripted people can run a
closed loop in-process.

Scene (``models/table_assembly_scene.xml`` + ``models/lwr4.xml`` +
``models/table_assembly_table.xml``): the LWR 4-like arm (link lengths
0.31/0.40/0.39/0.078 m, ≈ 16 kg), an ATI Mini45-like F/T sensor on its
flange, a 0.10 m post and a 0.80 × 0.50 m, ≈ 4 kg table top with four
threaded inserts near its corners, four free legs (0.40 m, 0.45 kg) standing
on a stand beside the table. World = ``base_link`` = ``mocap`` frame.

RIG API (what the `sim` node, the controller and the people use)
================================================================
``TableAssemblyRig(**params)`` (:class:`TableAssemblyParams`; unknown keys
are rejected by name). ``name = "table_assembly"``, ``joint_names =
("lwr_joint_1", ..., "lwr_joint_7")``, ``dt = 0.001`` s, ``accepts =
("wrench_command", "partner_wrench", "teacher_wrench")``.

``reset(initial_condition=None, seed=0) -> dict``
    ``initial_condition``: None or a dict with optional keys
    ``"leg"`` (int 0..3, the leg to assemble; default 0),
    ``"table_position"`` ((3,) m, the table frame's origin in base_link;
    default :data:`HOME_TABLE_POSITION` = (0.50, 0, 0.45); the arm posture
    is solved by IK with the table level), ``"leg_pose"`` ((7,) ``[x, y, z,
    qx, qy, qz, qw]``, the active leg's initial pose; default standing on
    the stand) and ``"assembled"`` (list of OTHER legs already screwed home,
    leg i in thread i; default []). Returns the condition used (JSON).
    ``seed`` drives the sensor noise/bias and the mocap noise/phase only.
``apply_wrench_command(wrench6, frame_id="ft_sensor_base_aligned")``
    F_d of the inner impedance law (below), ``[Fx, Fy, Fz, Mx, My, Mz]`` N and
    N·m, about the ``ft_sensor`` origin (the end-effector point of
    :func:`lwr_kinematics.fk`), in base_link axes for
    ``"ft_sensor_base_aligned"`` or sensor axes for ``"ft_sensor"``. Held
    until the next call. The first call switches the arm from
    gravity-compensation mode to impedance mode; ``None`` switches back
    (F_d = 0, the safe, compliant state). Clipped to ``max_command_force`` /
    ``max_command_torque``.
``apply_partner_wrench(wrench6, frame_id)``
    A person's hand, base_link axes, ONE point at a time (a call replaces
    the held wrench at both points). ``"table"``: on the table at the grasp
    point (site ``table_grasp``: centre of the table's +x edge, the side
    facing the partner). ``"leg"``: on the active leg at its top (leg frame
    z = 0.40 m). Held until the next call (the node zeroes it when stale).
    To screw a leg in, turn it clockwise seen from above: a moment about
    -z of the leg frame. The free leg falls unless the hand carries it; with
    ``hold_leg_gravity=True`` the rig adds the leg's weight to the hand's
    wrench while the leg is not in a thread (default False: the partner's
    wrench must carry it).
``apply_teacher_wrench(wrench6, frame_id="flange_base_aligned")``
    The teacher's hands on the robot's flange (site ``flange``, on the
    robot side of the F/T sensor: the sensor does not measure it), base_link
    axes, about the flange origin.
``apply_joint_command(JointCommand)`` (in-process only, not in ``accepts``)
    The LWR's joint impedance mode (1000/500 N·m/rad), for the tool
    calibration (:mod:`lfd_nodes.jobs.calibrate`); ``joint_targets``.
``hold_input(name)`` the safe value of a stale input: None for the
    wrench command (gravity compensation), zeros for the people.
``step()`` one tick of 1 ms: the inner impedance law at 1 kHz, MuJoCo, the
    thread capture, the sensors.
``read_sensors() -> SensorFrame``
    ``position``/``velocity``/``effort`` (7,) rad, rad/s, N·m (joint torque
    sensors); ``wrench`` (6,) the ``ft_sensor/raw`` reading (table side on
    the sensor, sensor frame; :mod:`lfd_nodes.sim.ft_sensor`) with noise,
    bias, drift; ``extra = {"leg": (7,) pose}`` ONLY on the ticks of a 30 Hz
    mocap frame: the active leg frame's pose in ``mocap``, measured
    ``mocap_latency_s`` earlier, with noise (below).
``ground_truth() -> dict`` ``"table"`` (7,) pose of the table frame,
    ``"leg"`` (7,) true pose of the active leg frame, ``"assembly"`` (3,)
    ``[active leg, thread it is captured in (-1: none), screwing progress in
    turns]`` (published as ``task/assembly``, a PointStamped x, y, z).
``pop_events() -> list`` ``{"event": "captured", "leg", "thread"}``,
    ``{"event": "capture_refused", "leg", "thread", "reason": "tilted",
    "tilt_deg"}`` (once per approach), ``{"event": "seated", "leg", "thread"}``
    (a tilted tip held in an insert's mouth), ``{"event": "unseated", "leg", "thread"}``
    (let go when straightened), ``{"event": "screwed_home", "leg",
    "thread", "turns"}``.
``done()`` True ``done_delay_s`` after the active leg is screwed home.
Constants: :data:`THREADS_IN_TABLE`, :data:`TABLE_GRASP_IN_TABLE` (table
frame, m), :data:`LEG_LENGTH`, :data:`HOME_Q`, :data:`STAND_SLOTS`.
Also: :attr:`mode` ("gravity_compensation" | "impedance" | "joint_position"),
:meth:`true_wrench` (ideal F/T reading), :meth:`thread_state`,
:attr:`nominal_payload`/:meth:`rigid_payload`/:meth:`true_payload`.

Forward kinematics and Jacobian of the nominal arm, for the controller and
the people: :mod:`lfd_nodes.sim.lwr_kinematics` (``fk(q, frame)``,
``jacobian(q, frame)``), exact for this model.

xfrc_applied convention (stated once, here)
-------------------------------------------
MuJoCo's ``xfrc_applied[b] = [f, t]`` is a force ``f`` applied at body b's
centre of mass and a torque ``t``, both in world axes. A wrench ``(F, M)``
about a point ``p`` (our messages) becomes ``f = F``,
``t = M + (p - com_b) × F`` (:func:`_wrench_at_com`).

The inner Cartesian impedance law (thesis §5.3, the τ_d equation after Eq. 5.5)
------------------------------------------------------------------------
Run at 1 kHz inside the rig, as the LWR's controller does, from the current
joint state and the nominal model::

    τ = Jᵀ [F_d − D_t ẋ ; M_d + K_rot·log(R_ref Rᵀ) − D_rot ω]
        + N (K_null (q_home − q) − D_null q̇) + τ_g(q) + J_cᵀ m_load g

* J, ẋ, ω, R: Jacobian, velocity and orientation of the ``ft_sensor`` frame.
* F_d, M_d: the command (``robot/wrench_command``); 0 with no command:
  gravity-compensation mode, used in demonstrations (thesis §1.4.3).
* Translational damping D(K): impedance mode D_t = 2ζ√(K·m_eff) for the
  design stiffness K = ``damping_stiffness`` (1000 N/m), ζ = 0.7,
  m_eff = ``cartesian_mass`` (8 kg: table ≈ 4.4 kg + the arm's reflected
  mass at the wrist, estimated): 125 N·s/m. The rig does not know the
  controller's K (Eq. 5.4 sends a force only), so D is designed for the
  stiffest springs expected (the thesis's stiff phase); the FRI computes D
  from a damping ratio the same way. Gravity-compensation mode:
  D_t = ``gc_damping`` (10 N·s/m, the residual viscous drag of the LWR's
  hand-guiding mode, assumed).
* Rotational stiffness K_rot = ``rot_stiffness`` = 150 N·m/rad in both modes
  towards R_ref = the orientation at reset (table level), D_rot =
  2ζ√(K_rot·I_rot), I_rot = 0.5 kg·m² (table about the flange): 12 N·m·s/rad.
  CHOICE: the thesis learns translational stiffness only (Eq. 5.4); the
  orientation is held by the controller, as a Cartesian impedance controller
  with zero translational stiffness would, so the table stays level while
  it is moved (a 20 N push on a leg at a corner, ≈ 8 N·m, tilts it ≈ 3°).
  150 N·m/rad is within the LWR's Cartesian range (0.01-300 N·m/rad, KUKA
  FRI documentation as remembered).
* Null space: N = I − Jᵀ J#ᵀ, J# = Jᵀ (J Jᵀ + λ²I)⁻¹ (λ = 0.01),
  K_null = 10 N·m/rad, D_null = 1 N·m·s/rad towards :data:`HOME_Q`.
* τ_g: the arm's own gravity, exact (MuJoCo gravcomp through the actuators);
  J_cᵀ m_load g: the table's load from its NOMINAL mass and centre of mass
  (what the robot is told, like the LWR's load data), the Jacobian of that
  point. The TRUE table differs by ``mass_tolerance`` etc. (drawn from
  ``unit_seed``) and a leg in a thread is not compensated: both make the
  arm drift in gravity-compensation mode unless someone holds it.

The threads
-----------
Each insert is a "nut" body of the table with a slide (``nut_j_sink``, into
the board) and a hinge (``nut_j_turn``) on the thread axis. Turning and
sinking are coupled by the pitch: each tick the rig moves the reference of
the slide's axial spring to sink = pitch·turn/2π (``thread_pitch`` = 4 mm,
``thread_turns`` = 3: home at 12 mm; the hinge stops at 0 and at home), the
spring (``thread_stiffness`` 2·10⁵ N/m, ``thread_damping`` 300 N·s/m) carrying
the axial push to the table, so pushing alone never sinks the leg (a
screw of this lead does not back-drive). CHOICE: MuJoCo's joint equality
would express the coupling directly, but as a soft constraint it let the
nut sag ~0.5 mm/N under a push, sinking without turning; the spring
gives 0.1 mm under a 20 N push. The slide's armature (0.5 kg) is
numerical: it keeps that spring stable at dt = 1 ms. Turning meets dry
friction ``thread_friction`` (1 N·m) and viscous drag
``thread_turn_damping`` (0 by default) plus ``hand_turn_damping`` (below):
with the defaults a 2 N·m twist turns ≈ 0.3 rev/s (assumed figures for a
hanger bolt in a wooden insert).

The hand's turning drag. ``hand_turn_damping`` (0.5 N·m·s/rad) is an
implicit MuJoCo ``dof_damping`` on each leg's free joint, on its rotational
dof about the leg's own axis (free-joint angular dofs are body-local; the
leg body's z is its axis). Physically it is the torque–velocity limit of a
turning wrist (a Hill-type muscle gives less torque the faster it turns):
a person's twist of 3–4 N·m turns a free leg at ≈ 7 rad/s, not without
bound. CHOICE, and why it is needed: about its axis a leg has ≈ 1e-4 kg·m²
of inertia; a twist on a leg that is NOT in a thread (the unseen
situations: pushed at the table's centre, or tilted over a thread) met
nothing else — MuJoCo's default contacts carry no torsional friction — and
spun the leg up to 6·10⁴ rad/s until it was thrown off the table (measured
in every unseen-situation trial before this fix). A damper written into
the person's wrench instead would act on a rate seen at 100 Hz and be
unstable at this inertia; the implicit dof damping is stable at dt = 1 ms.
Once captured the leg turns with the nut, so the same drag is the thread's
viscous drag (``thread_turn_damping`` was 0.5 before and is now 0, keeping
the screwing rate); after release it stands in for the leg's torsional
friction on whatever it rests on. While
the active leg is free, each tick the rig checks every free thread: the
leg's screw end within ``capture_radius`` (6 mm) of the thread axis,
within ``capture_height`` (4 mm) above the face, and the leg's axis within
``capture_tilt_deg`` (4°) of the thread axis. Then it switches the capture
on: the nut's joints at zero, a weld equality between leg and nut activated
(``data.eq_active``) at the leg's current relative pose, and the leg's
contacts off (it now passes through the board as it sinks). A leg that is
in position but tilted is refused (event ``capture_refused``) and never
captured until it is straightened. CHOICE: such a leg is nevertheless
"in the thread" as the thesis's unseen situation has it (§5.3.2): the rig
has no hole geometry, so a tilted tip resting on the face within
``seat_radius`` (15 mm, the insert's countersunk mouth) of a free thread is
held there by a connect equality (``seat_leg_i_thread_j``, event
``seated``): it can pivot and turn but not slide or roll away (without it,
twisting a tilted leg rolled its rim across the board, up to 18 cm, which
no insert allows). Straightened to within the tilt tolerance it is let go
(event ``unseated``) and captured as usual if its tip is within
``capture_radius``, else free to be placed; a seated, still tilted leg is
not lifted out in this rig (no person here does so) — a limitation. Screwed home: the sink reference within
0.1 mm of ``thread_pitch·thread_turns``.

The mocap stand-in (OptiTrack-like, thesis §1.4.3: 12 cameras, 30 fps)
-----------------------------------------------------------------------
Frames at ``mocap_rate_hz`` = 30 Hz with a seeded phase; each reports the
true pose ``mocap_latency_s`` = 5 ms earlier (NaturalPoint quotes a few ms
of camera-to-software latency for its systems, as remembered: an
ASSUMPTION), plus white noise of σ = ``mocap_position_sigma`` = 0.2 mm per
axis and a random rotation of σ = ``mocap_rotation_sigma_deg`` = 0.1° per
axis (rigid-body jitter of a well-calibrated OptiTrack volume is typically
quoted at sub-millimetre and ~0.1°: APPROXIMATE, from memory).

The F/T sensor
--------------
ATI Mini45 (thesis §1.4.3), with the SI-580-20 calibration
(:data:`MINI45_SI580_20`: ±580/±1160 N, ±20 N·m, resolution 1/4 N and
1/188 N·m, ATI's figures as remembered: APPROXIMATE). CHOICE: the thesis
does not name the calibration; the table (4.4 kg, 0.11 m below the sensing
plane) alone puts 4.6 N·m on the sensor when tilted, and a partner pushing
a leg at a corner (20 N at 0.38 m) adds 7.6 N·m, so the ±5 N·m SI-145-5
(the package's default sensor) would saturate and ±10 N·m would be
marginal. Noise σ = one count, bias and drift as the default
:class:`FTSensorSpec`, all through :func:`add_sensor_imperfections`.
``ft_sensor`` (a dict of FTSensorSpec fields) overrides.
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from . import lwr_kinematics as kin
from .arm import (BodyInertia, EPISODE_BIAS_FRACTION, _quiet_empty_prefix, attach_payload, perturb_inertia,
                  step_reusing_stages)
from .ft_sensor import FTSensorReader, FTSensorSpec, add_sensor_imperfections, draw_bias, drift_bias
from .rig import JointCommand, Rig, RigParamsMixin, SensorFrame, check_unit_seed

MODELS_DIR = Path(__file__).resolve().parent / "models"
SCENE = MODELS_DIR / "table_assembly_scene.xml"
TABLE = MODELS_DIR / "table_assembly_table.xml"
N_LEGS = 4
LEG_LENGTH = 0.40  # m, leg frame origin (screw end) to its top
#: Thread entries in the table frame (m): what a person sees of the table
#: (with ``task/table``); thread j is leg j's in an ``assembled`` start.
THREADS_IN_TABLE = ((0.19, 0.33, 0.0), (-0.19, 0.33, 0.0), (-0.19, -0.33, 0.0), (0.19, -0.33, 0.0))
#: The partner's grasp point on the table (``partner/wrench`` frame "table"), table frame, m.
TABLE_GRASP_IN_TABLE = (0.25, 0.0, -0.011)
HOME_Q = kin.HOME_Q
HOME_TABLE_POSITION = (0.50, 0.0, 0.45)
#: Where each leg stands on the stand (leg frame origin, world), upright.
STAND_SLOTS = tuple((0.95, -0.60 + 0.10 * i, -0.20) for i in range(N_LEGS))
WRENCH_COMMAND_FRAMES = ("ft_sensor_base_aligned", "ft_sensor")
PARTNER_FRAMES = ("table", "leg")
TEACHER_FRAMES = ("flange_base_aligned",)
MODES = ("gravity_compensation", "impedance", "joint_position")
#: Joint impedance mode (calibration): stiffness N·m/rad and damping N·m·s/rad per joint (assumed,
#: within the LWR's joint-impedance range).
JOINT_STIFFNESS = np.array([1000.0] * 4 + [500.0] * 3)
JOINT_DAMPING = np.array([40.0] * 4 + [15.0] * 3)
_G = 9.81
#: ATI Mini45 with the SI-580-20 calibration (module docstring): range ±580 N
#: (Fx, Fy), ±1160 N (Fz), ±20 N·m; resolution 1/4 N, 1/188 N·m; noise σ one
#: count; bias and drift as the package's default sensor.
MINI45_SI580_20 = FTSensorSpec(noise_sigma=(0.25,) * 3 + (1.0 / 188.0,) * 3,
                               resolution=(0.25,) * 3 + (1.0 / 188.0,) * 3,
                               range=(580.0, 580.0, 1160.0, 20.0, 20.0, 20.0))
#: solref of the welds (leg-nut, parking) and of the thread's turn stops:
#: time constant 5 ms, critically damped (MuJoCo's default 20 ms lets a
#: weld sag ~16x more under the same load: violation ∝ timeconst²).
STIFF_SOLREF = (0.005, 1.0)


def _finite_number(key, v, lo=None, hi=None, lo_open=False):
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if ok and lo is not None:
        ok = v > lo if lo_open else v >= lo
    if ok and hi is not None:
        ok = v <= hi
    if not ok:
        rng = f" in {'(' if lo_open else '['}{lo}, {hi}]" if lo is not None else ""
        raise ValueError(f"{key} must be a finite number{rng}, got {v!r}")


@dataclass(frozen=True)
class TableAssemblyParams(RigParamsMixin):
    """Parameters of the `table_assembly` rig (units in the module docstring;
    ``ValueError`` names a bad key and value)."""

    # inner impedance law
    rot_stiffness: float = 150.0          # N·m/rad
    rot_inertia: float = 0.5              # kg·m², for the rotational damping
    damping_stiffness: float = 1000.0     # N/m, the K of D(K)
    cartesian_mass: float = 8.0           # kg, the m_eff of D(K)
    damping_ratio: float = 0.7
    gc_damping: float = 10.0              # N·s/m, gravity-compensation mode
    null_stiffness: float = 10.0          # N·m/rad
    null_damping: float = 1.0             # N·m·s/rad
    max_command_force: float = 150.0      # N, |F_d| clip
    max_command_torque: float = 20.0      # N·m, |M_d| clip
    # threads
    thread_pitch: float = 0.004           # m per turn
    thread_turns: float = 3.0             # turns to home
    thread_friction: float = 1.0          # N·m, dry friction of the turning thread
    thread_turn_damping: float = 0.0      # N·m·s/rad, viscous drag of the thread in wood (beyond the hand's)
    hand_turn_damping: float = 0.5        # N·m·s/rad, on each leg about its own axis (module notes)
    thread_stiffness: float = 2.0e5       # N/m, axial stiffness of the engaged thread
    thread_damping: float = 300.0         # N·s/m
    capture_radius: float = 0.006         # m
    capture_height: float = 0.004         # m
    capture_tilt_deg: float = 4.0         # deg
    seat_radius: float = 0.015            # m, the insert's mouth: a tilted tip this close is held there
    # mocap
    mocap_rate_hz: float = 30.0
    mocap_latency_s: float = 0.005
    mocap_position_sigma: float = 0.0002  # m
    mocap_rotation_sigma_deg: float = 0.1
    # the physical unit
    mass_tolerance: float = 0.02
    com_tolerance: float = 0.003
    inertia_tolerance: float = 0.10
    ft_sensor: FTSensorSpec = field(default_factory=lambda: MINI45_SI580_20)
    encoder_resolution: float = 2.0 * math.pi / 2 ** 20
    hold_leg_gravity: bool = False        # the hand carries the free leg's weight
    done_delay_s: float = 1.0
    unit_seed: int = 0

    def __post_init__(self):
        for key in ("rot_stiffness", "rot_inertia", "damping_stiffness", "cartesian_mass",
                    "gc_damping", "null_stiffness", "null_damping", "thread_friction",
                    "thread_stiffness", "thread_damping", "thread_turn_damping", "hand_turn_damping", "done_delay_s", "mocap_latency_s",
                    "mocap_position_sigma", "mocap_rotation_sigma_deg"):
            _finite_number(key, getattr(self, key), 0.0)
        for key in ("max_command_force", "max_command_torque", "thread_pitch", "thread_turns",
                    "capture_radius", "capture_height", "seat_radius", "mocap_rate_hz"):
            _finite_number(key, getattr(self, key), 0.0, lo_open=True)
        _finite_number("damping_ratio", self.damping_ratio, 0.0, 5.0)
        _finite_number("capture_tilt_deg", self.capture_tilt_deg, 0.0, 45.0)
        _finite_number("mocap_rate_hz", self.mocap_rate_hz, 0.0, 1000.0, lo_open=True)
        _finite_number("mocap_latency_s", self.mocap_latency_s, 0.0, 0.2)
        for key in ("mass_tolerance", "inertia_tolerance"):
            _finite_number(key, getattr(self, key), 0.0, 0.49)
        _finite_number("com_tolerance", self.com_tolerance, 0.0, 0.05)
        _finite_number("encoder_resolution", self.encoder_resolution, 0.0, 0.01)
        if not isinstance(self.hold_leg_gravity, bool):
            raise ValueError(f"hold_leg_gravity must be true or false, got {self.hold_leg_gravity!r}")
        object.__setattr__(self, "ft_sensor", FTSensorSpec.coerce(self.ft_sensor))
        check_unit_seed(self.unit_seed)



def pose7(p, R) -> np.ndarray:
    """(7,) ``[x, y, z, qx, qy, qz, qw]`` from a position and a rotation matrix."""
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R, dtype=float).reshape(-1))
    return np.concatenate((p, quat[1:], quat[:1]))


def _wrench_at_com(F, M, point, com):
    """xfrc_applied row for a wrench (F, M) about ``point`` (module docstring)."""
    return np.concatenate((F, M + np.cross(point - com, F)))


def _check_wrench(wrench, what) -> np.ndarray:
    w = np.asarray(wrench, dtype=float)
    if w.shape != (6,):
        raise ValueError(f"{what} must have 6 values [Fx, Fy, Fz, Mx, My, Mz], got shape {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError(f"{what} must be finite, got {w.tolist()}")
    return w


class TableAssemblyRig(Rig):
    """The collaborative table-assembly rig (module docstring: the API)."""

    name = "table_assembly"
    joint_names = kin.LWR_JOINTS
    accepts = ("wrench_command", "partner_wrench", "teacher_wrench")
    extras = {"leg": 7}   # the 30 Hz mocap frame of the active leg (Rig.extras)
    skip_stages = True   # False: a full mj_step every tick (the reference for a test)
    #: the frame_id each input accepts (the sim node rejects others)
    input_frames = {"wrench_command": WRENCH_COMMAND_FRAMES, "partner_wrench": PARTNER_FRAMES,
                    "teacher_wrench": TEACHER_FRAMES}

    def __init__(self, **params):
        self.params = p = TableAssemblyParams.from_kwargs(**params)
        spec = mujoco.MjSpec.from_file(str(SCENE))
        attach_payload(spec, TABLE, "table")
        self._add_threads(spec)
        with _quiet_empty_prefix():
            self.model = spec.compile()
        m = self.model
        self.data = mujoco.MjData(m)
        if abs(m.opt.timestep - self.dt) > 1e-12:
            raise ValueError(f"model timestep {m.opt.timestep} s != rig dt {self.dt} s")
        self._qpos = np.array([int(m.joint(n).qposadr[0]) for n in self.joint_names])
        self._dofs = np.array([int(m.joint(n).dofadr[0]) for n in self.joint_names])
        if not np.array_equal(self._dofs, np.arange(7)) or not np.array_equal(self._qpos, np.arange(7)):
            raise RuntimeError("the arm's joints must be the model's first 7 dofs")
        self._act = np.array([int(m.actuator(f"lwr_act_{i}").id) for i in range(1, 8)])
        self._site_ft = int(m.site("ft_sensor").id)
        self._site_flange = int(m.site("flange").id)
        self._site_table = int(m.site("table_frame").id)
        self._site_grasp = int(m.site("table_grasp").id)
        self._body_ft = int(m.body("ft_sensor_body").id)
        self._body_link7 = int(m.body("lwr_link_7").id)
        self._body_top = int(m.body("table_top").id)
        self._legs = [int(m.body(f"leg_{i}").id) for i in range(N_LEGS)]
        self._leg_geoms = [int(m.geom(f"leg_{i}_geom").id) for i in range(N_LEGS)]
        self._leg_qpos = [int(m.joint(f"leg_{i}_free").qposadr[0]) for i in range(N_LEGS)]
        self._leg_dofs = [int(m.joint(f"leg_{i}_free").dofadr[0]) for i in range(N_LEGS)]
        for dof in self._leg_dofs:   # the hand's turning drag (module notes): dof 5 = about the leg's z
            m.dof_damping[dof + 5] = p.hand_turn_damping
        self._leg_top = [int(m.site(f"leg_{i}_top").id) for i in range(N_LEGS)]
        self._threads = [int(m.site(f"thread_{j}").id) for j in range(N_LEGS)]
        self._sink = [int(m.joint(f"nut_{j}_sink").id) for j in range(N_LEGS)]
        self._turn = [int(m.joint(f"nut_{j}_turn").id) for j in range(N_LEGS)]
        self._weld = [[int(m.equality(f"weld_leg_{i}_thread_{j}").id) for j in range(N_LEGS)]
                      for i in range(N_LEGS)]
        self._park = [int(m.equality(f"park_leg_{i}").id) for i in range(N_LEGS)]
        self._seat = [[int(m.equality(f"seat_leg_{i}_thread_{j}").id) for j in range(N_LEGS)]
                      for i in range(N_LEGS)]
        self._contype = m.geom_contype[self._leg_geoms].copy()
        self._conaffinity = m.geom_conaffinity[self._leg_geoms].copy()
        self._ft = FTSensorReader(m, self.data)
        self._q_sens = _sensor_block(m, [f"lwr_q_{i}" for i in range(1, 8)])
        self._qd_sens = _sensor_block(m, [f"lwr_qd_{i}" for i in range(1, 8)])
        self._tau_sens = _sensor_block(m, [f"lwr_tau_{i}" for i in range(1, 8)])
        self._depth = p.thread_pitch * p.thread_turns
        zeta = p.damping_ratio
        self._d_imp = 2.0 * zeta * math.sqrt(p.damping_stiffness * p.cartesian_mass)
        self._d_rot = 2.0 * zeta * math.sqrt(p.rot_stiffness * p.rot_inertia)
        self._latency_ticks = int(round(p.mocap_latency_s / self.dt))
        # the nominal load (what the robot's controller is told): the table
        # subtree as compiled from the MJCF, before the unit's perturbation
        self._nominal = {"table_top": self._body_inertia(self._body_top)}
        self._load_mass, self._load_com = self._subtree_load()
        rng_unit = np.random.default_rng(np.random.SeedSequence(int(p.unit_seed)))
        true = perturb_inertia(self._nominal["table_top"], rng_unit, p)
        m.body_mass[self._body_top] = true.mass
        m.body_ipos[self._body_top] = true.com
        m.body_inertia[self._body_top] = true.inertia
        self._true = {"table_top": true}
        self._unit_bias = draw_bias(rng_unit, p.ft_sensor)
        mujoco.mj_setConst(m, self.data)
        self._leg_mass = float(m.body_mass[self._legs[0]])
        self._leg_radius = float(m.geom_size[self._leg_geoms[0], 0])
        self._stages_of = None
        # per-tick buffers
        self._jacp = np.zeros((3, m.nv))
        self._jacr = np.zeros((3, m.nv))
        self._jcp = np.zeros((3, m.nv))
        self._J = np.zeros((6, 7))
        self.reset()

    # -- model ------------------------------------------------------------------
    def _add_threads(self, spec) -> None:
        p = self.params
        for j in range(N_LEGS):
            sink, turn = spec.joint(f"nut_{j}_sink"), spec.joint(f"nut_{j}_turn")
            sink.stiffness = [p.thread_stiffness, 0.0, 0.0]
            sink.damping = [p.thread_damping, 0.0, 0.0]
            sink.limited = mujoco.mjtLimited.mjLIMITED_FALSE
            turn.range = [0.0, 2.0 * math.pi * p.thread_turns]
            turn.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            turn.solref_limit = STIFF_SOLREF
            turn.frictionloss = p.thread_friction
            turn.damping = [p.thread_turn_damping, 0.0, 0.0]
        for i in range(N_LEGS):
            for j in range(N_LEGS):
                e = spec.add_equality()
                e.name = f"weld_leg_{i}_thread_{j}"
                e.type = mujoco.mjtEq.mjEQ_WELD
                e.objtype = mujoco.mjtObj.mjOBJ_BODY
                e.name1, e.name2 = f"nut_{j}", f"leg_{i}"
                e.active = False
                e.data[6] = 1.0  # an explicit relpose (set at capture)
                e.solref = STIFF_SOLREF
            for j in range(N_LEGS):
                e = spec.add_equality()
                e.name = f"seat_leg_{i}_thread_{j}"   # the tip in the insert's mouth (module notes)
                e.type = mujoco.mjtEq.mjEQ_CONNECT
                e.objtype = mujoco.mjtObj.mjOBJ_BODY
                e.name1, e.name2 = f"nut_{j}", f"leg_{i}"
                e.active = False
                e.solref = STIFF_SOLREF
            e = spec.add_equality()
            e.name = f"park_leg_{i}"
            e.type = mujoco.mjtEq.mjEQ_WELD
            e.objtype = mujoco.mjtObj.mjOBJ_BODY
            e.name1, e.name2 = "world", f"leg_{i}"
            e.active = False
            e.data[6] = 1.0
            e.solref = STIFF_SOLREF

    def _body_inertia(self, bid) -> BodyInertia:
        m = self.model
        return BodyInertia(mass=float(m.body_mass[bid]), com=tuple(float(x) for x in m.body_ipos[bid]),
                           inertia=tuple(float(x) for x in m.body_inertia[bid]))

    def _subtree_load(self):
        """Nominal mass (kg) and centre of mass ((3,) m, ft_sensor frame) of
        everything below the sensor (table, post, nuts), from the compiled
        model at its reference pose."""
        m = self.model
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        R_ws = d.site_xmat[self._site_ft].reshape(3, 3)
        p_ws = d.site_xpos[self._site_ft]
        bodies = [b for b in range(m.nbody) if self._below(b, self._body_ft)]
        mass = sum(float(m.body_mass[b]) for b in bodies)
        first = sum(float(m.body_mass[b]) * (R_ws.T @ (d.xipos[b] - p_ws)) for b in bodies)
        return mass, first / mass

    def _below(self, b, ancestor) -> bool:
        while b > 0:
            if b == ancestor:
                return True
            b = int(self.model.body_parentid[b])
        return False

    @property
    def nominal_payload(self) -> dict:
        """Nominal inertia of the body below the sensing plane whose mass is
        uncertain (the table top), by name. The post and the nuts are exact."""
        return dict(self._nominal)

    def true_payload(self) -> dict:
        """TRUE inertia of this unit's table top (tests/evaluation only)."""
        return dict(self._true)

    def rigid_payload(self, payload: dict):
        """Everything below the sensor as one rigid body, with the table top
        given by ``payload`` (e.g. :attr:`nominal_payload`): (mass kg, com (3,)
        m, inertia (3, 3) kg·m² about the COM), ``ft_sensor`` axes, nuts at zero."""
        m = self.model
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        R_ws = d.site_xmat[self._site_ft].reshape(3, 3)
        p_ws = d.site_xpos[self._site_ft]
        parts = []
        for b in range(m.nbody):
            if not self._below(b, self._body_ft):
                continue
            name = m.body(b).name
            inert = payload.get(name) or self._body_inertia(b)
            if name == "table_top" and name in payload:
                inert = payload[name]
            R_sb = R_ws.T @ d.xmat[b].reshape(3, 3)
            iq = np.empty(9)
            mujoco.mju_quat2Mat(iq, m.body_iquat[b])
            R_si = R_sb @ iq.reshape(3, 3)
            com = R_ws.T @ (d.xpos[b] - p_ws) + R_sb @ np.asarray(inert.com)
            parts.append((inert.mass, com, R_si @ np.diag(inert.inertia) @ R_si.T))
        total = sum(x[0] for x in parts)
        com = sum(x[0] * x[1] for x in parts) / total
        inertia = np.zeros((3, 3))
        for mass, c, i_c in parts:
            r = c - com
            inertia += i_c + mass * (r @ r * np.eye(3) - np.outer(r, r))
        return total, com, inertia

    # -- Rig interface --------------------------------------------------------------
    def reset(self, initial_condition=None, seed: int = 0) -> dict:
        m, d, p = self.model, self.data, self.params
        ic = self._check_ic(initial_condition)
        seq = np.random.SeedSequence(int(seed))
        self._rng_sensor, self._rng_mocap = (np.random.default_rng(s) for s in seq.spawn(2))
        mujoco.mj_resetData(m, d)
        leg = ic["leg"]
        q0 = HOME_Q.copy()
        if ic["table_position"] != list(HOME_TABLE_POSITION):
            q0 = kin.ik(ic["table_position"], kin.fk(HOME_Q, "table")[1], HOME_Q, frame="table")
        d.qpos[self._qpos] = q0
        self._q_home = HOME_Q.copy()
        # legs: the active one where asked, the assembled ones in their
        # threads, the others parked on the stand
        m.geom_contype[self._leg_geoms] = self._contype
        m.geom_conaffinity[self._leg_geoms] = self._conaffinity
        d.eq_active[:] = m.eq_active0
        for i in range(N_LEGS):
            qa = self._leg_qpos[i]
            slot = STAND_SLOTS[i]
            d.qpos[qa:qa + 7] = [*slot, 1.0, 0.0, 0.0, 0.0]
            if i == leg:
                pose = ic["leg_pose"]
                d.qpos[qa:qa + 3] = pose[:3]
                d.qpos[qa + 3:qa + 7] = [pose[6], *pose[3:6]]
        mujoco.mj_kinematics(m, d)
        for i in range(N_LEGS):
            if i != leg and i not in ic["assembled"]:
                self._set_weld(self._park[i], None, i)
                d.eq_active[self._park[i]] = 1
        for j in range(N_LEGS):
            m.qpos_spring[m.jnt_qposadr[self._sink[j]]] = 0.0
        for i in ic["assembled"]:
            j = i
            d.qpos[m.jnt_qposadr[self._sink[j]]] = self._depth
            m.qpos_spring[m.jnt_qposadr[self._sink[j]]] = self._depth
            d.qpos[m.jnt_qposadr[self._turn[j]]] = 2.0 * math.pi * p.thread_turns
            mujoco.mj_kinematics(m, d)
            bid = int(m.body(f"nut_{j}").id)
            qa = self._leg_qpos[i]
            d.qpos[qa:qa + 3] = d.xpos[bid]
            d.qpos[qa + 3:qa + 7] = d.xquat[bid]
            mujoco.mj_kinematics(m, d)
            self._set_weld(self._weld[i][j], bid, i)
            d.eq_active[self._weld[i][j]] = 1
            m.geom_contype[self._leg_geoms[i]] = 0
            m.geom_conaffinity[self._leg_geoms[i]] = 0
        mujoco.mj_forward(m, d)
        self._R_ref = d.site_xmat[self._site_ft].reshape(3, 3).copy()
        self._leg = leg
        self._assembled = list(ic["assembled"])
        self._captured = None           # thread of the active leg, or None
        self._refused = set()           # threads that refused this approach
        self._seated = None             # thread whose mouth holds the active leg's tip, or None
        self._home_at = None            # tick the active leg was screwed home
        self._mode = "gravity_compensation"
        self._F_cmd = np.zeros(6)
        self._q_target = q0.copy()
        self._q_vel = np.zeros(7)
        self._w_table = np.zeros(6)
        self._w_leg = np.zeros(6)
        self._w_teacher = np.zeros(6)
        self._events = []
        self.ticks = 0
        self._bias = self._unit_bias + EPISODE_BIAS_FRACTION * draw_bias(self._rng_sensor, p.ft_sensor)
        self._mocap_phase = float(self._rng_mocap.uniform(0.0, 1.0))
        self._mocap_count = math.floor(self._mocap_phase)
        self._mocap_buffer = collections.deque(maxlen=self._latency_ticks + 1)
        self._mocap_sample = None
        self._sense(None)
        self._sample()
        return {"leg": leg, "table_position": [float(x) for x in ic["table_position"]],
                "leg_pose": [float(x) for x in ic["leg_pose"]], "assembled": self._assembled,
                "q": [float(x) for x in q0]}

    def _check_ic(self, ic) -> dict:
        if ic is None:
            ic = {}
        if not isinstance(ic, dict):
            raise ValueError(f"initial_condition must be a dict or None, got {ic!r}")
        unknown = sorted(set(ic) - {"leg", "table_position", "leg_pose", "assembled"})
        if unknown:
            raise ValueError(f"initial_condition has unknown key(s) {unknown}; known: "
                             "['assembled', 'leg', 'leg_pose', 'table_position']")
        leg = ic.get("leg", 0)
        if isinstance(leg, bool) or not isinstance(leg, (int, np.integer)) or not 0 <= leg < N_LEGS:
            raise ValueError(f"initial_condition leg must be an integer 0..{N_LEGS - 1}, got {leg!r}")
        tp = np.asarray(ic.get("table_position", HOME_TABLE_POSITION), dtype=float)
        if tp.shape != (3,) or not np.all(np.isfinite(tp)):
            raise ValueError(f"initial_condition table_position must be 3 finite values (m), "
                             f"got {ic.get('table_position')!r}")
        default_pose = [*STAND_SLOTS[int(leg)], 0.0, 0.0, 0.0, 1.0]
        lp = np.asarray(ic.get("leg_pose", default_pose), dtype=float)
        if lp.shape != (7,) or not np.all(np.isfinite(lp)) or np.linalg.norm(lp[3:]) < 1e-6:
            raise ValueError(f"initial_condition leg_pose must be [x, y, z, qx, qy, qz, qw] with a "
                             f"non-zero quaternion, got {ic.get('leg_pose')!r}")
        lp[3:] /= np.linalg.norm(lp[3:])
        assembled = ic.get("assembled", [])
        if (not isinstance(assembled, (list, tuple))
                or any(isinstance(a, bool) or not isinstance(a, (int, np.integer)) or not 0 <= a < N_LEGS
                       or a == leg for a in assembled) or len(set(assembled)) != len(assembled)):
            raise ValueError(f"initial_condition assembled must list distinct legs 0..{N_LEGS - 1} other "
                             f"than the active leg {leg}, got {assembled!r}")
        return {"leg": int(leg), "table_position": tp.tolist(), "leg_pose": lp.tolist(),
                "assembled": sorted(int(a) for a in assembled)}

    def apply_joint_command(self, command: JointCommand) -> None:
        """Joint impedance mode (the LWR's, used in-process by the tool
        calibration, :mod:`lfd_nodes.jobs.calibrate`; not a graph input):
        finite ``position`` = target, else finite ``velocity`` integrated
        into it, else the joint keeps its target. Targets are clamped to the
        joint limits. Leaves the Cartesian modes until the next
        :meth:`apply_wrench_command`."""
        pos = np.asarray(command.position, dtype=float)
        vel = np.asarray(command.velocity, dtype=float)
        if pos.shape != (7,) or vel.shape != (7,):
            raise ValueError(f"JointCommand must have 7 positions and velocities, got {pos.shape} and {vel.shape}")
        if self._mode != "joint_position":
            self._q_target = self.data.qpos[:7].copy()
            self._mode = "joint_position"
        self._q_vel = np.where(np.isfinite(pos), 0.0, np.nan_to_num(vel, nan=0.0))
        self._q_target = np.where(np.isfinite(pos), pos, self._q_target)
        np.clip(self._q_target, kin.JOINT_LIMITS[:, 0], kin.JOINT_LIMITS[:, 1], out=self._q_target)

    @property
    def joint_targets(self) -> np.ndarray:
        """(7,) rad: the joint impedance mode's targets (the current joint
        positions when another mode is active)."""
        if self._mode == "joint_position":
            return self._q_target.copy()
        return self.data.qpos[:7].copy()

    def apply_wrench_command(self, wrench6, frame_id: str = "ft_sensor_base_aligned") -> None:
        if wrench6 is None:
            self._mode = "gravity_compensation"
            self._F_cmd = np.zeros(6)
            return
        if self._mode == "joint_position":
            self._R_ref = self.data.site_xmat[self._site_ft].reshape(3, 3).copy()
        w = _check_wrench(wrench6, "wrench command")
        if frame_id not in WRENCH_COMMAND_FRAMES:
            raise ValueError(f"wrench command frame_id must be one of {WRENCH_COMMAND_FRAMES}, got {frame_id!r}")
        if frame_id == "ft_sensor":
            R = self.data.site_xmat[self._site_ft].reshape(3, 3)
            w = np.concatenate((R @ w[:3], R @ w[3:]))
        f, t = w[:3], w[3:]
        nf, nt = np.linalg.norm(f), np.linalg.norm(t)
        if nf > self.params.max_command_force:
            f = f * (self.params.max_command_force / nf)
        if nt > self.params.max_command_torque:
            t = t * (self.params.max_command_torque / nt)
        self._F_cmd = np.concatenate((f, t))
        self._mode = "impedance"

    def apply_partner_wrench(self, wrench6, frame_id: str) -> None:
        """The partner's hand: on the table or on the leg, one at a time (a
        call replaces the held wrench at both points)."""
        w = _check_wrench(wrench6, "partner wrench")
        if frame_id == "table":
            self._w_table, self._w_leg = w, np.zeros(6)
        elif frame_id == "leg":
            self._w_table, self._w_leg = np.zeros(6), w
        else:
            raise ValueError(f"partner wrench frame_id must be one of {PARTNER_FRAMES}, got {frame_id!r}")

    def apply_teacher_wrench(self, wrench6, frame_id: str = "flange_base_aligned") -> None:
        if frame_id not in TEACHER_FRAMES:
            raise ValueError(f"teacher wrench frame_id must be one of {TEACHER_FRAMES}, got {frame_id!r}")
        self._w_teacher = _check_wrench(wrench6, "teacher wrench")

    def hold_input(self, name: str):
        """The safe value of an input gone stale: the arm compliant
        (gravity-compensation mode), the people's hands off."""
        if name == "wrench_command":
            return None
        if name in ("partner_wrench", "teacher_wrench"):
            return np.zeros(6)
        raise ValueError(f"unknown input {name!r}; this rig accepts {self.accepts}")

    def step(self) -> None:
        d = self.data
        self._control()
        self._external_wrenches()
        qvel_before = d.qvel.copy()
        self._advance()
        self._thread_follows_turn()
        self._sense(qvel_before)
        self.ticks += 1
        self._task()
        self._bias = drift_bias(self._bias, self._rng_sensor, self.params.ft_sensor, self.dt)
        self._sample()

    def read_sensors(self) -> SensorFrame:
        pos, vel, eff, wrench = self._last
        extra = {}
        if self._mocap_sample is not None and self._mocap_sample[0] == self.ticks:
            extra["leg"] = self._mocap_sample[1].copy()
        return SensorFrame(position=pos.copy(), velocity=vel.copy(), effort=eff.copy(),
                           wrench=wrench.copy(), extra=extra)

    def ground_truth(self) -> dict:
        d = self.data
        thread = -1 if self._captured is None else self._captured
        turns = 0.0 if self._captured is None else float(
            d.qpos[self.model.jnt_qposadr[self._turn[self._captured]]] / (2.0 * math.pi))
        return {"table": self.table_pose7(), "leg": self.leg_pose7(),
                "assembly": np.array([float(self._leg), float(thread), turns])}

    def pop_events(self) -> list:
        events, self._events = self._events, []
        return events

    def done(self) -> bool:
        return (self._home_at is not None
                and self.ticks - self._home_at >= int(round(self.params.done_delay_s / self.dt)))

    # -- physics ---------------------------------------------------------------------
    def _control(self) -> None:
        """The inner Cartesian impedance law (module docstring), into ``ctrl``."""
        m, d, p = self.model, self.data, self.params
        mujoco.mj_jacSite(m, d, self._jacp, self._jacr, self._site_ft)
        J = self._J
        J[:3] = self._jacp[:, :7]
        J[3:] = self._jacr[:, :7]
        q = d.qpos[:7]
        qd = d.qvel[:7]
        R = d.site_xmat[self._site_ft].reshape(3, 3)
        if self._mode == "joint_position":
            self._q_target = np.clip(self._q_target + self._q_vel * self.dt,
                                     kin.JOINT_LIMITS[:, 0], kin.JOINT_LIMITS[:, 1])
            tau = JOINT_STIFFNESS * (self._q_target - q) - JOINT_DAMPING * qd
            d.ctrl[self._act] = tau + self._load_torque(R)
            return
        twist = J @ qd
        d_t = self._d_imp if self._mode == "impedance" else p.gc_damping
        W = np.empty(6)
        W[:3] = self._F_cmd[:3] - d_t * twist[:3]
        W[3:] = (self._F_cmd[3:] + p.rot_stiffness * kin.rotation_error(self._R_ref, R)
                 - self._d_rot * twist[3:])
        tau = J.T @ W
        # null space: N = I - Jᵀ J#ᵀ, J# = Jᵀ (J Jᵀ + λ² I)⁻¹
        A = J @ J.T
        A.flat[::7] += 1e-4
        Jpinv_T = np.linalg.solve(A, J)          # (J#)ᵀ
        tau0 = p.null_stiffness * (self._q_home - q) - p.null_damping * qd
        tau += tau0 - J.T @ (Jpinv_T @ tau0)
        d.ctrl[self._act] = tau + self._load_torque(R)

    def _load_torque(self, R) -> np.ndarray:
        """(7,) joint torques holding the table's NOMINAL load against gravity."""
        d = self.data
        com = d.site_xpos[self._site_ft] + R @ self._load_com
        mujoco.mj_jac(self.model, d, self._jcp, None, com, self._body_ft)
        return self._jcp[2, :7] * (self._load_mass * _G)

    def _external_wrenches(self) -> None:
        d = self.data
        x = d.xfrc_applied
        x[:] = 0.0
        if self._w_table.any():
            b = self._body_top
            x[b] += _wrench_at_com(self._w_table[:3], self._w_table[3:],
                                   d.site_xpos[self._site_grasp], d.xipos[b])
        leg = self._legs[self._leg]
        if self._w_leg.any():
            x[leg] += _wrench_at_com(self._w_leg[:3], self._w_leg[3:],
                                     d.site_xpos[self._leg_top[self._leg]], d.xipos[leg])
        if self.params.hold_leg_gravity and self._captured is None:
            x[leg, 2] += self._leg_mass * _G
        if self._w_teacher.any():
            b = self._body_link7
            x[b] += _wrench_at_com(self._w_teacher[:3], self._w_teacher[3:],
                                   d.site_xpos[self._site_flange], d.xipos[b])

    def _sense(self, qvel_before) -> None:
        """Sensors for the state after the step, with the acceleration the
        integrator realised (as :meth:`lfd_nodes.sim.arm.ArmRig._sense_after_step`)."""
        m, d = self.model, self.data
        mujoco.mj_forwardSkip(m, d, mujoco.mjtStage.mjSTAGE_NONE, 1)
        mujoco.mj_sensorPos(m, d)
        mujoco.mj_sensorVel(m, d)
        if qvel_before is not None:
            np.subtract(d.qvel, qvel_before, out=d.qacc)
            d.qacc /= self.dt
            mujoco.mj_rnePostConstraint(m, d)
        mujoco.mj_sensorAcc(m, d)
        self._stages_of = (d.qpos.tobytes(), d.qvel.tobytes())

    def _advance(self) -> None:
        """``mj_step``; its position and velocity stages are skipped
        (``mj_step2`` alone) when the last sensing pass computed them for this
        very state: between the two only ``ctrl`` and ``xfrc_applied`` change,
        which enter at the acceleration stage (as in
        :meth:`lfd_nodes.sim.arm.ArmRig._advance`; bit for bit the same
        state, ``test_skipped_stages_change_nothing``). The thread's spring
        reference (a passive force) is moved before the sensing pass."""
        d = self.data
        stages, self._stages_of = self._stages_of, None
        step_reusing_stages(self.model, d, self.skip_stages
                            and stages == (d.qpos.tobytes(), d.qvel.tobytes()))

    def _thread_follows_turn(self) -> None:
        """The captured nut's axial spring reference: sink = pitch·turn/2π,
        between the entry and home (module docstring, "The threads")."""
        j = self._captured
        if j is None:
            return
        m, d, p = self.model, self.data, self.params
        turn = float(d.qpos[m.jnt_qposadr[self._turn[j]]])
        ref = min(max(turn * p.thread_pitch / (2.0 * math.pi), 0.0), self._depth)
        m.qpos_spring[m.jnt_qposadr[self._sink[j]]] = ref

    def _task(self) -> None:
        """Thread capture, screwing progress, events."""
        m, d, p = self.model, self.data, self.params
        i = self._leg
        if self._captured is None:
            R_t = d.site_xmat[self._site_table].reshape(3, 3)
            tip = d.xpos[self._legs[i]]
            axis = d.xmat[self._legs[i]].reshape(3, 3)[:, 2]
            tilt = math.degrees(math.acos(max(-1.0, min(1.0, float(axis @ R_t[:, 2])))))
            if self._seated is not None and tilt <= p.capture_tilt_deg:
                # straightened: the mouth lets go (captured below this tick if it is close enough,
                # else free to be placed; it was held up to seat_radius off the axis)
                d.eq_active[self._seat[i][self._seated]] = 0
                self._events.append({"event": "unseated", "leg": i, "thread": self._seated})
                self._seated = None
            # a tilted leg rests on the rim of its end: its centre stands r·sin(tilt) higher
            rim = self._leg_radius * math.sin(math.radians(tilt))
            for j in range(N_LEGS):
                if j in self._assembled:
                    continue
                rel = R_t.T @ (tip - d.site_xpos[self._threads[j]])
                lateral = math.hypot(rel[0], rel[1])
                in_mouth = lateral <= p.seat_radius and -0.003 <= rel[2] <= rim + 0.002   # on the face
                if self._seated is None and tilt > p.capture_tilt_deg and in_mouth:
                    self._seat_tip(i, j)
                near = lateral <= p.capture_radius and -0.003 <= rel[2] <= p.capture_height
                if not near:
                    self._refused.discard(j)
                    continue
                if tilt <= p.capture_tilt_deg:
                    self._capture(i, j)
                    break
                if j not in self._refused:
                    self._refused.add(j)
                    self._events.append({"event": "capture_refused", "leg": i, "thread": j,
                                         "reason": "tilted", "tilt_deg": round(tilt, 2)})
        else:
            j = self._captured
            ref = float(m.qpos_spring[m.jnt_qposadr[self._sink[j]]])
            if self._home_at is None and ref >= self._depth - 1e-4:
                self._home_at = self.ticks
                turns = float(d.qpos[m.jnt_qposadr[self._turn[j]]] / (2.0 * math.pi))
                self._events.append({"event": "screwed_home", "leg": i, "thread": j,
                                     "turns": round(turns, 3)})

    def _capture(self, i, j) -> None:
        m, d = self.model, self.data
        nut = int(m.body(f"nut_{j}").id)
        d.qpos[m.jnt_qposadr[self._sink[j]]] = 0.0
        d.qpos[m.jnt_qposadr[self._turn[j]]] = 0.0
        d.qvel[m.jnt_dofadr[self._sink[j]]] = 0.0
        d.qvel[m.jnt_dofadr[self._turn[j]]] = 0.0
        mujoco.mj_kinematics(m, d)
        self._set_weld(self._weld[i][j], nut, i)
        d.eq_active[self._weld[i][j]] = 1
        m.geom_contype[self._leg_geoms[i]] = 0
        m.geom_conaffinity[self._leg_geoms[i]] = 0
        self._captured = j
        self._events.append({"event": "captured", "leg": i, "thread": j})
        self._sense(None)

    def _seat_tip(self, i, j) -> None:
        """The tilted tip enters the insert's mouth: pinned where it is (module notes)."""
        m, d = self.model, self.data
        nut = int(m.body(f"nut_{j}").id)
        eq = self._seat[i][j]
        R = d.xmat[nut].reshape(3, 3)
        m.eq_data[eq, 0:3] = R.T @ (d.xpos[self._legs[i]] - d.xpos[nut])   # anchor on the nut
        m.eq_data[eq, 3:6] = 0.0                                            # the leg's tip
        d.eq_active[eq] = 1
        self._seated = j
        self._events.append({"event": "seated", "leg": i, "thread": j})

    def _set_weld(self, eq, body1, leg) -> None:
        """Weld ``leg`` to ``body1`` (None: the world) at their current relative pose."""
        m, d = self.model, self.data
        b2 = self._legs[leg]
        if body1 is None:
            p1, q1 = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
            R1 = np.eye(3)
        else:
            p1, q1 = d.xpos[body1], d.xquat[body1]
            R1 = d.xmat[body1].reshape(3, 3)
        rel = np.empty(4)
        q1_inv = np.empty(4)
        mujoco.mju_negQuat(q1_inv, q1)
        mujoco.mju_mulQuat(rel, q1_inv, d.xquat[b2])
        data = m.eq_data[eq]
        data[:3] = 0.0
        data[3:6] = R1.T @ (d.xpos[b2] - p1)
        data[6:10] = rel
        data[10] = 1.0

    def _sample(self) -> None:
        sd = self.data.sensordata
        res = self.params.encoder_resolution
        pos = sd[self._q_sens]
        if res > 0:
            pos = np.round(pos / res) * res
        wrench = add_sensor_imperfections(self._ft.read_raw(), self._rng_sensor,
                                          self.params.ft_sensor, self._bias)
        self._last = (pos, sd[self._qd_sens].copy(), sd[self._tau_sens].copy(), wrench)
        # mocap: a frame when the 30 Hz clock (seeded phase) ticks over
        self._mocap_buffer.append(self.leg_pose7())
        count = math.floor(self.ticks * self.dt * self.params.mocap_rate_hz + self._mocap_phase)
        if count > self._mocap_count:
            self._mocap_count = count
            self._mocap_sample = (self.ticks, self._mocap_noise(self._mocap_buffer[0]))

    def _mocap_noise(self, pose) -> np.ndarray:
        p, rng = self.params, self._rng_mocap
        out = pose.copy()
        out[:3] += rng.standard_normal(3) * p.mocap_position_sigma
        rv = rng.standard_normal(3) * math.radians(p.mocap_rotation_sigma_deg)
        dq = np.empty(4)
        mujoco.mju_axisAngle2Quat(dq, rv / (np.linalg.norm(rv) + 1e-300), float(np.linalg.norm(rv)))
        q = np.array([pose[6], *pose[3:6]])
        qn = np.empty(4)
        mujoco.mju_mulQuat(qn, dq, q)
        out[3:6], out[6] = qn[1:], qn[0]
        return out

    # -- helpers --------------------------------------------------------------------
    @property
    def mode(self) -> str:
        """"gravity_compensation" (no wrench command), "impedance" or "joint_position"."""
        return self._mode

    @property
    def active_leg(self) -> int:
        return self._leg

    def true_wrench(self) -> np.ndarray:
        """(6,) the ideal ``ft_sensor/raw`` wrench now (tests only)."""
        return self._ft.read_raw()

    def table_pose7(self) -> np.ndarray:
        d = self.data
        return pose7(d.site_xpos[self._site_table], d.site_xmat[self._site_table].reshape(3, 3))

    def leg_pose7(self, leg: int | None = None) -> np.ndarray:
        b = self._legs[self._leg if leg is None else leg]
        d = self.data
        return pose7(d.xpos[b], d.xmat[b].reshape(3, 3))

    def thread_state(self, j: int) -> dict:
        """``{"sink": m, "turns": turns}`` of thread ``j`` (tests)."""
        m, d = self.model, self.data
        return {"sink": float(d.qpos[m.jnt_qposadr[self._sink[j]]]),
                "turns": float(d.qpos[m.jnt_qposadr[self._turn[j]]] / (2.0 * math.pi))}

    def thread_position(self, j: int) -> np.ndarray:
        """(3,) world position of thread ``j``'s entry (tests, the people)."""
        return self.data.site_xpos[self._threads[j]].copy()


def _sensor_block(model, names) -> np.ndarray:
    return np.array([int(model.sensor(n).adr[0]) for n in names])

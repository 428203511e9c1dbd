"""The `arm` rig: a Stäubli RX60-like arm with a wrist F/T sensor and a tool.

Physics (``models/arm_scene.xml`` + ``models/rx60.xml`` + ``models/tool_plate.xml``)
at dt = 1 ms. Each joint is a stiff position loop (MuJoCo ``position``
actuator, kp/kv per drive class in rx60.xml, gravity of the arm's own links
fed forward); the JointCommand rule of DESIGN.md §2 sets its target:

* finite ``position`` → the target (clamped to the joint limits);
* else finite ``velocity`` → clipped to ``velocity_limits`` and integrated
  into the target every tick (target clamped to the limits) until the next
  command, with the velocity also fed forward to the loop's damping term
  (``ctrl = target + kv/kp · v``) so a ramp is tracked without lag;
* both NaN → the joint keeps its current target and stops moving it.

Payload: everything below the sensing plane (here: the tool) has a NOMINAL
inertia (:data:`NOMINAL_TOOL`, what a calibration routine is told) and a
TRUE inertia that differs from it by a seeded tolerance. The true values
are drawn ONCE, at construction, from ``unit_seed``: they belong to the
physical unit, which is the same tool in every demonstration, so the tool
calibrated once (:mod:`lfd_nodes.jobs.calibrate`) is the tool of every
episode. The episode seed of :meth:`ArmRig.reset` drives only the sensor
(bias, drift, noise) and the task. The true values are reachable only
through :meth:`ArmRig.true_payload` (tests, evaluation), never through
sensors or ground truth.

Sensor timing and consistency (DESIGN.md §7): ``mj_step`` leaves
``sensordata`` for the state at the START of the step, so
:meth:`ArmRig.step` recomputes the sensors for the state after the step
(:meth:`ArmRig._sense_after_step`). The F/T reading is an acceleration-stage
quantity, and the acceleration it must see is the one the integrator
REALISED over the step, ``qacc = (qvel_after - qvel_before) / dt``, not the
one ``mj_forward`` would compute at the new state: with ``implicitfast``
and the stiff joint loops the implicit damping shrinks the applied
acceleration, and the new state's ``mj_forward`` evaluates the loops under
the previous tick's target, while the next step uses a target advanced by
``v·dt`` (``kp·v·dt`` is up to 4 N·m on a wrist joint). Measured on the
joint-6 sinusoid of ``test_compensation_from_joint_states_on_the_arm_rig``:
``mj_forward``'s qacc 47 rad/s² where the joints realised 9; the tool's
inertial wrench then left 3 N (max) after an exact compensation from the
joint states; with the realised acceleration 0.011 N. The contact forces
(ball in the box) are those ``mj_forward`` solves at the new state.

That sensing pass leaves the position and velocity stages (kinematics,
collisions, passive and bias forces) of the new state current, and the
next tick changes only ``ctrl``, which enters at the acceleration stage: so
the next step is ``mj_step2`` alone (``mj_step`` = ``mj_step1`` +
``mj_step2`` for our integrator), bit for bit the same state. A rig whose
``_task_before_step`` edits the model (the pouring rig's liquid) or any
code that moves ``qpos``/``qvel`` between steps gets the full ``mj_step``.
"""
from __future__ import annotations

import collections
import contextlib
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from .ft_sensor import (FTSensorReader, FTSensorSpec, add_sensor_imperfections,
                        draw_bias, drift_bias)
from .kinematics import ARM_JOINTS, BASE_BODY, SENSOR_SITE, joint_dof_indices, joint_qpos_indices
from .rig import JointCommand, Rig, RigParamsMixin, SensorFrame, check_unit_seed

MODELS_DIR = Path(__file__).resolve().parent / "models"
ARM_SCENE = MODELS_DIR / "arm_scene.xml"
TOOL_PLATE = MODELS_DIR / "tool_plate.xml"

# RX60 nominal joint speeds (deg/s), datasheet as remembered: APPROXIMATE.
RX60_MAX_SPEED_DEG = (287.0, 287.0, 319.0, 410.0, 320.0, 700.0)


@dataclass(frozen=True)
class BodyInertia:
    """Inertia of one rigid body below the sensing plane.

    Attributes
    ----------
    mass : kg.
    com : (3,) m, centre of mass in the body frame (for a body bolted to the
        sensor, the body frame is the ``ft_sensor`` frame).
    inertia : (3,) kg·m², principal moments about the COM, body axes.
    """

    mass: float
    com: tuple
    inertia: tuple


EPISODE_BIAS_FRACTION = 0.05  # assumed: run-to-run offset change of a warmed-up F/T sensor

# The tool of tool_plate.xml, NOMINAL (what the calibration is told).
NOMINAL_TOOL = BodyInertia(mass=0.65, com=(0.0, 0.0, 0.030),
                           inertia=(0.00075, 0.00075, 0.00065))


def step_reusing_stages(m, d, stages_current: bool) -> None:
    """One ``mj_step``, skipping ``mj_step1``'s position/velocity stages when the caller's
    last sensing pass left them current for this state (``stages_current``): bit for bit
    the same state as a full step. Else a full ``mj_step``."""
    if not stages_current:
        mujoco.mj_step(m, d)
        return
    # mj_step1's checks; a bad state is reset by them, and then needs its stages
    warnings = (d.warning[mujoco.mjtWarning.mjWARN_BADQPOS].number,
                d.warning[mujoco.mjtWarning.mjWARN_BADQVEL].number)
    mujoco.mj_checkPos(m, d)
    mujoco.mj_checkVel(m, d)
    if warnings != (d.warning[mujoco.mjtWarning.mjWARN_BADQPOS].number,
                    d.warning[mujoco.mjtWarning.mjWARN_BADQVEL].number):
        mujoco.mj_step1(m, d)
    mujoco.mj_step2(m, d)


@dataclass(frozen=True)
class ArmParams(RigParamsMixin):
    """Parameters of the `arm` rig (validated; ``ValueError`` names key and value).

    Attributes
    ----------
    mass_tolerance : relative; true mass = nominal·(1+u), u ~ U(-tol, tol).
    com_tolerance : m; each COM coordinate moves by U(-tol, tol).
    inertia_tolerance : relative; each principal moment scales by (1+u).
    ft_sensor : :class:`FTSensorSpec` (or a dict of its fields).
    encoder_resolution : rad, joint position quantum (assumed: 2π/2²⁰,
        a 20-bit-per-revolution joint-side resolution).
    velocity_limits : (6,) rad/s, bound on commanded joint velocities
        (default: RX60 nominal speeds, approximate).
    publish_every : physics ticks per published sensor frame; with > 1,
        :meth:`ArmRig.read_sensors` returns the mean of the last
        ``publish_every`` physics samples (= those since the last read when
        the node reads every ``publish_every`` ticks).
    unit_seed : integer >= 0, seeds the TRUE payload (and any other
        physical object of the rig, e.g. the ball) once, at construction:
        which physical unit this rig is. Episode seeds never change it.
    """

    mass_tolerance: float = 0.05
    com_tolerance: float = 0.005
    inertia_tolerance: float = 0.10
    ft_sensor: FTSensorSpec = field(default_factory=FTSensorSpec)
    encoder_resolution: float = 2.0 * math.pi / 2 ** 20
    velocity_limits: tuple = tuple(math.radians(v) for v in RX60_MAX_SPEED_DEG)
    publish_every: int = 1
    unit_seed: int = 0

    def __post_init__(self):
        for key in ("mass_tolerance", "inertia_tolerance"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v < 0.5):
                raise ValueError(f"{key} must be a number in [0, 0.5), got {v!r}")
        v = self.com_tolerance
        if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= 0.05):
            raise ValueError(f"com_tolerance must be in [0, 0.05] m, got {v!r}")
        v = self.encoder_resolution
        if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v < 0.01):
            raise ValueError(f"encoder_resolution must be in [0, 0.01) rad, got {v!r}")
        object.__setattr__(self, "ft_sensor", FTSensorSpec.coerce(self.ft_sensor))
        vl = np.asarray(self.velocity_limits, dtype=float)
        if vl.shape == ():
            vl = np.full(6, float(vl))
        if vl.shape != (6,) or not np.all(np.isfinite(vl)) or np.any(vl <= 0):
            raise ValueError(f"velocity_limits must be 6 positive rad/s values, got {self.velocity_limits!r}")
        object.__setattr__(self, "velocity_limits", tuple(float(x) for x in vl))
        pe = self.publish_every
        if isinstance(pe, bool) or not isinstance(pe, (int, np.integer)) or pe < 1:
            raise ValueError(f"publish_every must be an integer >= 1, got {pe!r}")
        check_unit_seed(self.unit_seed)



def perturb_inertia(nominal: BodyInertia, rng: np.random.Generator, params) -> BodyInertia:
    """The TRUE inertia: ``nominal`` moved by the seeded tolerances of ``params``."""
    mass = nominal.mass * (1.0 + rng.uniform(-params.mass_tolerance, params.mass_tolerance))
    com = np.asarray(nominal.com) + rng.uniform(-params.com_tolerance, params.com_tolerance, 3)
    inertia = np.asarray(nominal.inertia) * (
        1.0 + rng.uniform(-params.inertia_tolerance, params.inertia_tolerance, 3))
    # keep the moments physical (triangle inequality) after scaling
    for i in range(3):
        others = inertia.sum() - inertia[i]
        inertia[i] = min(inertia[i], 0.999 * others)
    return BodyInertia(mass=float(mass), com=tuple(float(c) for c in com),
                       inertia=tuple(float(c) for c in inertia))


def attach_payload(spec: mujoco.MjSpec, payload_file: Path, body: str) -> None:
    """Attach body ``body`` of ``payload_file`` under ``ft_sensor_body``,
    its frame coinciding with the ``ft_sensor`` frame."""
    payload = mujoco.MjSpec.from_file(str(payload_file))
    frame = spec.body("ft_sensor_body").add_frame()
    with _quiet_empty_prefix():
        frame.attach_body(payload.body(body), "", "")


@contextlib.contextmanager
def _quiet_empty_prefix():
    """Silence MuJoCo's "empty prefix" warning (attach and compile): it says
    the model may not save back to XML; we never save it, and the
    unprefixed names are the contract."""
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda message: None)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            yield
    finally:
        mujoco.set_mju_user_warning(previous)


class ArmRig(Rig):
    """The RX60-like arm with an F/T sensor and a tool (rig name ``"arm"``).

    Subclasses (task rigs on the same arm) override :attr:`SCENE`,
    :attr:`PAYLOAD`, :attr:`nominal_payload`, :attr:`params_class` and the
    ``_configure_model``/``_perturb_extra``/``_task_*`` hooks.
    """

    name = "arm"
    joint_names = ARM_JOINTS
    SCENE = ARM_SCENE
    PAYLOAD = (TOOL_PLATE, "tool")  # (MJCF file, body attached under ft_sensor_body)
    params_class = ArmParams

    def __init__(self, **params):
        self.params = self.params_class.from_kwargs(**params)
        spec = self._build_spec()
        with _quiet_empty_prefix():
            self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        if abs(self.model.opt.timestep - self.dt) > 1e-12:
            raise ValueError(f"model timestep {self.model.opt.timestep} s != rig dt {self.dt} s")
        self._qpos = joint_qpos_indices(self.model)
        self._dofs = joint_dof_indices(self.model)
        self._act = np.array([int(self.model.actuator(f"act_{i}").id) for i in range(1, 7)])
        self._kp = self.model.actuator_gainprm[self._act, 0].copy()
        self._kv = -self.model.actuator_biasprm[self._act, 2].copy()
        self._limits = self.model.jnt_range[[int(self.model.joint(n).id) for n in ARM_JOINTS]].copy()
        self._vel_limits = np.asarray(self.params.velocity_limits)
        # the per-tick command and target arithmetic runs on Python floats
        # (six joints: numpy's per-call cost would dominate)
        self._lower, self._upper = self._limits[:, 0].tolist(), self._limits[:, 1].tolist()
        self._speed_limits = self._vel_limits.tolist()
        self._kv_kp = (self._kv / self._kp).tolist()
        self._home = int(self.model.key("home").id)
        self._sensor_site = int(self.model.site(SENSOR_SITE).id)
        self._base = int(self.model.body(BASE_BODY).id)
        self._ft = FTSensorReader(self.model, self.data)
        self._q_sens = _sensor_block(self.model, [f"q_{i}" for i in range(1, 7)])
        self._qd_sens = _sensor_block(self.model, [f"qd_{i}" for i in range(1, 7)])
        self._tau_sens = _sensor_block(self.model, [f"tau_{i}" for i in range(1, 7)])
        self._payload_ids = {n: int(self.model.body(n).id) for n in self.nominal_payload}
        self._true_payload = dict(self.nominal_payload)
        self.publish_every = self.params.publish_every
        self._edits_before_step = type(self)._task_before_step is not ArmRig._task_before_step
        self._stages_of = None   # (qpos, qvel) bytes whose pos/vel stages are current
        self._configure_model()
        self._draw_unit(np.random.default_rng(np.random.SeedSequence(int(self.params.unit_seed))))
        self.reset()

    # -- model ------------------------------------------------------------
    @property
    def nominal_payload(self) -> dict:
        """Nominal inertia of each body below the sensing plane, by body name."""
        return {"tool": NOMINAL_TOOL}

    def _build_spec(self) -> mujoco.MjSpec:
        spec = mujoco.MjSpec.from_file(str(self.SCENE))
        attach_payload(spec, *self.PAYLOAD)
        return spec

    def true_payload(self) -> dict:
        """The TRUE payload inertias of this unit (tests/evaluation only;
        a calibration routine must not read them)."""
        return dict(self._true_payload)

    def rigid_payload(self, payload: dict):
        """The bodies ``payload`` (name → :class:`BodyInertia`, e.g.
        :attr:`nominal_payload` or :meth:`true_payload`) as ONE rigid body in
        the ``ft_sensor`` frame, with any compliant mount at zero angle
        (the undeflected geometry; a static load bends the ball_in_box
        mount by ~1°, which no rigid model holds).

        Uses only the model's frames (body positions and orientations, never
        its masses), so it is what a calibration may be told when given
        :attr:`nominal_payload`.

        Returns
        -------
        (mass kg, com (3,) m, inertia (3, 3) kg·m² about the COM, sensor axes)
        """
        m = self.model
        d = mujoco.MjData(m)
        d.qpos[:] = m.qpos0
        mujoco.mj_kinematics(m, d)
        R_ws = d.site_xmat[self._sensor_site].reshape(3, 3)
        p_ws = d.site_xpos[self._sensor_site]
        total, first, parts = 0.0, np.zeros(3), []
        for name, body in payload.items():
            bid = int(m.body(name).id)
            R_sb = R_ws.T @ d.xmat[bid].reshape(3, 3)
            iquat = np.empty(9)
            mujoco.mju_quat2Mat(iquat, m.body_iquat[bid])
            R_si = R_sb @ iquat.reshape(3, 3)
            com = R_ws.T @ (d.xpos[bid] - p_ws) + R_sb @ np.asarray(body.com)
            parts.append((body.mass, com, R_si @ np.diag(body.inertia) @ R_si.T))
            total += body.mass
            first += body.mass * com
        com = first / total
        inertia = np.zeros((3, 3))
        for mass, c, i_c in parts:
            r = c - com
            inertia += i_c + mass * (r @ r * np.eye(3) - np.outer(r, r))
        return total, com, inertia

    def _draw_unit(self, rng: np.random.Generator) -> None:
        """Once, at construction: the true payload of this physical unit."""
        for body, nominal in self.nominal_payload.items():
            true = perturb_inertia(nominal, rng, self.params)
            bid = self._payload_ids[body]
            self.model.body_mass[bid] = true.mass
            self.model.body_ipos[bid] = true.com
            self.model.body_inertia[bid] = true.inertia
            self._true_payload[body] = true
        self._perturb_extra(rng)
        # The sensor's offset belongs to the unit too (the calibration job
        # identifies it); drawn last so the payload draws stay as they were.
        self._unit_bias = draw_bias(rng, self.params.ft_sensor)
        mujoco.mj_setConst(self.model, self.data)

    # -- Rig interface ----------------------------------------------------
    def reset(self, initial_condition=None, seed: int = 0) -> dict:
        seq = np.random.SeedSequence(int(seed))
        rng_sensor, rng_task = (np.random.default_rng(s) for s in seq.spawn(2))
        self._rng_sensor = rng_sensor
        self._rng_task = rng_task
        mujoco.mj_resetDataKeyframe(self.model, self.data, self._home)
        q0 = self._initial_joints(initial_condition)
        self.data.qpos[self._qpos] = q0
        self.data.qvel[:] = 0.0
        self._target = q0.copy()
        self._vel_cmd = np.zeros(6)
        used = {"q": [float(x) for x in q0]}
        used.update(self._task_reset(initial_condition, rng_task))
        self._update_ctrl([0.0] * 6)
        mujoco.mj_forward(self.model, self.data)
        self._mark_stages()
        # Between runs a strain-gauge offset moves a little (temperature): a
        # per-episode shift of EPISODE_BIAS_FRACTION of the bias spread, on top
        # of the unit's offset, then the random-walk drift within the episode.
        # (Redrawing the whole offset each episode would force a tare with the
        # task's load on the sensor - the ball - and erase what the torques say.)
        self._bias = self._unit_bias + EPISODE_BIAS_FRACTION * draw_bias(rng_sensor, self.params.ft_sensor)
        self.ticks = 0
        self._events = []
        self._window = collections.deque(maxlen=self.params.publish_every)
        self._sample(restart=True)
        return used

    def apply_joint_command(self, command: JointCommand) -> None:
        pos = np.asarray(command.position, dtype=float)
        vel = np.asarray(command.velocity, dtype=float)
        if pos.shape != (6,) or vel.shape != (6,):
            raise ValueError(f"JointCommand must have 6 positions and velocities, "
                             f"got {pos.shape} and {vel.shape}")
        target, vel_cmd = self._target, [0.0] * 6
        for i, (p, v) in enumerate(zip(pos.tolist(), vel.tolist())):
            if math.isfinite(p):
                target[i] = min(max(p, self._lower[i]), self._upper[i])
            elif math.isfinite(v):
                limit = self._speed_limits[i]
                vel_cmd[i] = min(max(v, -limit), limit)
        self._vel_cmd[:] = vel_cmd

    def step(self) -> None:
        dt, clamped, v_ff = self.dt, [], []
        for x, v, lower, upper in zip(self._target.tolist(), self._vel_cmd.tolist(),
                                      self._lower, self._upper):
            target = x + v * dt
            c = min(max(target, lower), upper)
            clamped.append(c)
            v_ff.append(v if c == target else 0.0)
        self._target = np.array(clamped)
        self._update_ctrl(v_ff)
        self._task_before_step()
        qvel_before = self.data.qvel.copy()
        self._advance()
        self._sense_after_step(qvel_before)
        self.ticks += 1
        self._bias = drift_bias(self._bias, self._rng_sensor, self.params.ft_sensor, self.dt)
        self._sample()
        self._task_after_step()

    def _mark_stages(self) -> None:
        """The position and velocity stages of the current state are computed."""
        self._stages_of = (self.data.qpos.tobytes(), self.data.qvel.tobytes())

    def _advance(self) -> None:
        """``mj_step``, skipping its position and velocity stages when the
        last sensing pass left them current for this state (module docstring)."""
        stages, self._stages_of = self._stages_of, None
        step_reusing_stages(self.model, self.data, not self._edits_before_step and stages is not None
                            and stages == (self.data.qpos.tobytes(), self.data.qvel.tobytes()))

    def _sense_after_step(self, qvel_before: np.ndarray) -> None:
        """Sensors for the state after the step, with the acceleration the
        integrator realised over it (module docstring): positions, velocities
        and contact forces from ``mj_forward`` at the new state (sensors
        skipped there), then ``qacc`` replaced and the acceleration-stage
        quantities (``cacc``, ``cfrc_int``: the F/T reading) recomputed."""
        m, d = self.model, self.data
        mujoco.mj_forwardSkip(m, d, mujoco.mjtStage.mjSTAGE_NONE, 1)
        mujoco.mj_sensorPos(m, d)
        mujoco.mj_sensorVel(m, d)
        np.subtract(d.qvel, qvel_before, out=d.qacc)
        d.qacc /= self.dt
        mujoco.mj_rnePostConstraint(m, d)
        mujoco.mj_sensorAcc(m, d)
        self._mark_stages()

    def read_sensors(self) -> SensorFrame:
        """The mean of the last ``publish_every`` samples (the latest one when
        ``publish_every == 1``; fewer right after a reset)."""
        window = self._window
        if len(window) == 1:
            pos, vel, eff, wrench = (a.copy() for a in window[0])
        else:
            pos, vel, eff, wrench = (np.mean(a, axis=0) for a in zip(*window))
        return SensorFrame(position=pos, velocity=vel, effort=eff, wrench=wrench)

    def ground_truth(self) -> dict:
        """``tool``: (7,) pose of the ``ft_sensor`` frame in base_link,
        ``[x, y, z, qx, qy, qz, qw]`` (m; ROS quaternion order)."""
        return {"tool": self.sensor_pose7()}

    def pop_events(self) -> list:
        events, self._events = self._events, []
        return events

    # -- helpers ----------------------------------------------------------
    @property
    def joint_targets(self) -> np.ndarray:
        """(6,) rad, the current position targets of the joint loops."""
        return self._target.copy()

    @property
    def joint_limits(self) -> np.ndarray:
        """(6, 2) rad, [lower, upper] per joint."""
        return self._limits.copy()

    def true_wrench(self) -> np.ndarray:
        """(6,) the ideal (noise-free) ``ft_sensor/raw`` wrench now (tests only)."""
        return self._ft.read_raw()

    def sensor_pose7(self) -> np.ndarray:
        """(7,) ``[x, y, z, qx, qy, qz, qw]`` of the ``ft_sensor`` site in base_link."""
        R_wb = self.data.xmat[self._base].reshape(3, 3)
        R = R_wb.T @ self.data.site_xmat[self._sensor_site].reshape(3, 3)
        p = R_wb.T @ (self.data.site_xpos[self._sensor_site] - self.data.xpos[self._base])
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, R.reshape(-1))
        return np.concatenate((p, quat[1:], quat[:1]))

    def _initial_joints(self, initial_condition) -> np.ndarray:
        q0 = self.model.key_qpos[self._home][self._qpos].copy()
        if isinstance(initial_condition, dict) and "q" in initial_condition:
            q = np.asarray(initial_condition["q"], dtype=float)
            if q.shape != (6,) or not np.all(np.isfinite(q)):
                raise ValueError(f"initial_condition q must be 6 finite angles, got {initial_condition['q']!r}")
            if np.any(q < self._limits[:, 0]) or np.any(q > self._limits[:, 1]):
                raise ValueError(f"initial_condition q {q.tolist()} is outside the joint limits")
            q0 = q
        return q0

    def _update_ctrl(self, v_ff) -> None:
        """Loop setpoints: the target plus the velocity feed-forward ``v_ff`` (6 floats)."""
        self.data.ctrl[self._act] = [x + g * v for x, g, v in
                                     zip(self._target.tolist(), self._kv_kp, v_ff)]

    def _sample(self, restart: bool = False) -> None:
        """Take one sensor sample of the current state (imperfections included)
        into the window that :meth:`read_sensors` averages; ``restart``
        empties the window first (at reset)."""
        sd = self.data.sensordata
        res = self.params.encoder_resolution
        pos = sd[self._q_sens]
        if res > 0:
            pos = np.round(pos / res) * res
        wrench = add_sensor_imperfections(self._ft.read_raw(), self._rng_sensor,
                                          self.params.ft_sensor, self._bias)
        if restart:
            self._window.clear()
        self._window.append((pos, sd[self._qd_sens], sd[self._tau_sens], wrench))

    # -- hooks (the plain arm has no task) --------------------------------
    def _configure_model(self) -> None:
        """Once, after compiling and before the first reset."""

    def _perturb_extra(self, rng: np.random.Generator) -> None:
        """At construction: perturb task bodies outside the payload (e.g. a free ball)."""

    def _task_reset(self, initial_condition, rng: np.random.Generator) -> dict:
        return {}

    def _task_before_step(self) -> None:
        pass

    def _task_after_step(self) -> None:
        pass


def _sensor_block(model, names) -> np.ndarray:
    """sensordata indices of scalar sensors, in the order given."""
    idx = []
    for n in names:
        s = model.sensor(n)
        if int(s.dim[0]) != 1:
            raise ValueError(f"sensor {n!r} is not scalar")
        idx.append(int(s.adr[0]))
    return np.array(idx)

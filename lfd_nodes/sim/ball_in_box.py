"""The `ball_in_box` rig (thesis §1.4.1, §3.4.1, Fig. 1.4).

The RX60-like arm (:mod:`lfd_nodes.sim.arm`) holds a plastic container on
a compliant mount under its wrist F/T sensor, with the tool axis
horizontal (home pose). A steel ball lies inside; the task is to take it
out through a hole in the left wall by tilting the box: rolling the
wrist (``joint_6``, about the tool axis) moves the ball across the box
(towards or away from the hole wall), pitching it (``joint_5``) moves it
along the box. The teacher (and only the teacher) sees the ball:
``ground_truth()["ball"]``; the learner sees the wrench.

Physical numbers (models/ball_box.xml, models/ball_in_box_scene.xml)
--------------------------------------------------------------------
* container: polypropylene, inner 0.200 × 0.140 × 0.060 m, 4 mm walls,
  0.26 kg, on an aluminium bracket of 0.097 kg; payload below the sensing
  plane 0.357 kg (nominal; the true values differ by the seeded tolerances
  of :class:`~lfd_nodes.sim.arm.ArmParams`).
* compliant mount: three spring-damper hinges at the back wall; the
  fundamental (vertical bending, pitch) mode is 7.5 Hz with the ball inside
  (thesis §3.4.1), ζ = 0.04; lateral bending ≈ 10 Hz, torsion ≈ 14 Hz.
  ``test_sim_ball_in_box.py`` measures the fundamental from the simulated
  raw wrench after a tap (:func:`measure_container_mode`).
* ball: steel, Ø 20 mm, 0.0329 kg. Hole: a 21.6 mm square opening at floor
  level in the middle of the left wall (clearance 8 % of the diameter).
* SNR: the ball's static weight is 0.32 N against a force noise σ of
  0.0625 N (FTC-050-like, :mod:`lfd_nodes.sim.ft_sensor`): ≈ 5 per sample.
  Its moment changes are larger: a ball at the front edge, ≈ 0.20 m along
  the tool axis from the sensing plane, adds ≈ 0.065 N·m to the bending
  torque, and moving it from the right to the left wall (0.113 m) changes
  the torque about the tool axis by ≈ 0.036 N·m, against a torque σ of
  0.0013 N·m: SNR ≈ 50 and ≈ 27 per sample. The container itself weighs
  3.5 N, 11 × the ball: its mass dominates the raw wrench (thesis §3.1).
* contacts: one sphere against seven boxes and the table plane (condim 6:
  the ball's spin and rolling friction are the Hertzian contact's, 2e-5 m and
  5e-6 m, not MuJoCo's defaults 0.005 m, which made the ball stick to the hole
  wall, and 1e-4 m, a 0.57° dead band in which a slowly rolling ball stopped
  short of the hole: ball_in_box_scene.xml); the physics step stays well below
  the 1 ms budget.

The physical unit (container, bracket and ball masses) is drawn once, from
the rig parameter ``unit_seed`` (:class:`~lfd_nodes.sim.arm.ArmParams`);
episode seeds drive only the sensor and the ball's start.

Without the ball (rig parameter ``with_ball: false``, for the tool
calibration of :mod:`lfd_nodes.jobs.calibrate` and the compensation checks):
the ball body is REMOVED from the model before compiling (not parked
somewhere in the scene), so nothing of it reaches the sensor; the unit is
otherwise the same (same container, same pre-bent mount spring: the empty
floor then tilts up by ≈ 0.16°, nominal unit), there are no task events and no ``ball``
ground truth, and an initial condition may only give ``q``.

Initial conditions: the ten predefined resting positions along the walls
(``{"position": 1..10}``, our numbering in the spirit of Fig. 1.4, whose
exact layout the thesis text does not give), an explicit floor position
(``{"ball_uv": [u, v]}``, m, floor-centred box frame), or ``None`` /
``{"position": "random"}``: a seeded random floor position at least one
ball diameter from every predefined one. Any of these may add
``"ball_uv_velocity": [du, dv]`` (m/s, box frame, each within ±0.5): the ball
then starts ROLLING (no slip: ω = n × v / r) at that velocity, for the
evaluation's overshoot starts (a ball sent past the hole, thesis §4.3.3.2:
"the ball reached and surpassed the hole"). Events: ``ball_out`` when the
ball has passed through the hole (then :meth:`BallInBoxRig.done`), and
``ball_escaped`` if it leaves the box any other way.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from .arm import MODELS_DIR, ArmParams, ArmRig, BodyInertia, attach_payload

BALL_IN_BOX_SCENE = MODELS_DIR / "ball_in_box_scene.xml"
BALL_BOX = MODELS_DIR / "ball_box.xml"

# NOMINAL inertials, equal to the MJCF (a test checks it).
NOMINAL_ADAPTER = BodyInertia(mass=0.0972, com=(0.003, 0.0, -0.0275),
                              inertia=(1.10e-4, 8.13e-5, 2.95e-5))
NOMINAL_CONTAINER = BodyInertia(mass=0.26, com=(0.104, 0.0, -0.0115),
                                inertia=(8.7e-4, 1.46e-3, 2.11e-3))
NOMINAL_BALL = BodyInertia(mass=0.0329, com=(0.0, 0.0, 0.0), inertia=(1.316e-6,) * 3)

BALL_RADIUS = 0.010                   # m (ball_in_box_scene.xml)
WALL = 0.004                          # m, wall thickness (ball_box.xml)
FLOOR_CENTRE = np.array([0.104, 0.0, -0.028])  # m, inner floor centre, container frame
FLOOR_HALF = (0.100, 0.070)           # m, inner half-extents (u along x, v along y)
WALL_HEIGHT = 0.060                   # m, inner
HOLE_HALF_WIDTH = 0.0108              # m, half the 21.6 mm opening (u), centred at u = 0
_REST = 0.0135                        # m, ball centre to inner wall face at rest (r + 3.5 mm)

# Ten predefined resting positions (u, v) on the floor, m, along the walls:
# right wall (opposite the hole) 1-4, front 5, hole wall 6-9, back 10.
_U, _V = FLOOR_HALF[0] - _REST, FLOOR_HALF[1] - _REST
INITIAL_POSITIONS = {
    1: (-_U, -_V), 2: (-0.030, -_V), 3: (0.030, -_V), 4: (_U, -_V),
    5: (_U, 0.0),
    6: (_U, _V), 7: (0.050, _V), 8: (-0.050, _V), 9: (-_U, _V),
    10: (-_U, 0.0),
}


@dataclass(frozen=True)
class BallInBoxParams(ArmParams):
    """:class:`~lfd_nodes.sim.arm.ArmParams` plus ``with_ball`` (bool,
    default True): False removes the ball from the scene (module docstring)."""

    with_ball: bool = True

    def __post_init__(self):
        super().__post_init__()
        if not isinstance(self.with_ball, bool):
            raise ValueError(f"with_ball must be true or false, got {self.with_ball!r}")


class BallInBoxRig(ArmRig):
    """The arm with the vibrating container and the ball (rig ``"ball_in_box"``)."""

    name = "ball_in_box"
    SCENE = BALL_IN_BOX_SCENE
    PAYLOAD = (BALL_BOX, "box_adapter")
    params_class = BallInBoxParams

    @property
    def with_ball(self) -> bool:
        """False when the ball was removed from the scene (``with_ball: false``)."""
        return self.params.with_ball

    @property
    def nominal_payload(self) -> dict:
        return {"box_adapter": NOMINAL_ADAPTER, "container": NOMINAL_CONTAINER}

    @property
    def nominal_ball(self) -> BodyInertia:
        return NOMINAL_BALL

    # -- model ------------------------------------------------------------
    def _build_spec(self) -> mujoco.MjSpec:
        spec = mujoco.MjSpec.from_file(str(self.SCENE))
        if not self.with_ball:
            spec.delete(spec.body("ball"))
            for key in spec.keys:       # drop the ball's free-joint entries (the last 7)
                key.qpos = list(key.qpos)[:-7]
        attach_payload(spec, *self.PAYLOAD)
        return spec

    def _configure_model(self) -> None:
        m = self.model
        self._container = int(m.body("container").id)
        if self.with_ball:
            self._ball = int(m.body("ball").id)
            ball_joint = m.joint("ball_joint")
            self._ball_qpos = int(ball_joint.qposadr[0])
            self._ball_dof = int(ball_joint.dofadr[0])
        self._mount = {n: m.joint(n) for n in ("mount_pitch", "mount_yaw", "mount_roll")}
        self._level_floor()
        self._done = False

    def _level_floor(self) -> None:
        """Pre-bend the pitch spring so the floor is level at home under the
        nominal container with the nominal ball at the floor centre."""
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, int(m.key("home").id))
        mujoco.mj_forward(m, d)
        pitch = self._mount["mount_pitch"]
        dof, adr = int(pitch.dofadr[0]), int(pitch.qposadr[0])
        R = d.xmat[self._container].reshape(3, 3)
        ball_world = d.xpos[self._container] + R @ (FLOOR_CENTRE + [0, 0, BALL_RADIUS])
        axis_world = d.xaxis[int(pitch.id)]
        anchor = d.xanchor[int(pitch.id)]
        weight = np.array([0.0, 0.0, -NOMINAL_BALL.mass * 9.81])
        tau_ball = float(np.cross(ball_world - anchor, weight) @ axis_world)
        stiffness = float(m.jnt_stiffness[int(pitch.id)])
        m.qpos_spring[adr] = (d.qfrc_bias[dof] - tau_ball) / stiffness

    def _perturb_extra(self, rng: np.random.Generator) -> None:
        p = self.params
        mass = NOMINAL_BALL.mass * (1.0 + rng.uniform(-p.mass_tolerance, p.mass_tolerance))
        if self.with_ball:
            self.model.body_mass[self._ball] = mass
            self.model.body_inertia[self._ball] = 0.4 * mass * BALL_RADIUS ** 2
        self._true_ball = BodyInertia(mass=float(mass), com=(0.0, 0.0, 0.0),
                                      inertia=(0.4 * mass * BALL_RADIUS ** 2,) * 3)

    def true_payload(self) -> dict:
        """The unit's true container and bracket, and ``ball`` when it is in
        the scene (tests/evaluation only)."""
        out = super().true_payload()
        if self.with_ball:
            out["ball"] = self._true_ball
        return out

    # -- task -------------------------------------------------------------
    def _task_reset(self, initial_condition, rng: np.random.Generator) -> dict:
        self._done = False
        if not self.with_ball:
            asked = sorted(set(initial_condition or {}) - {"q"})
            if asked:
                raise ValueError(f"initial_condition {asked} needs the ball, but this rig "
                                 f"has with_ball: false")
            self._rest_mount(None)
            return {"with_ball": False}
        position, uv = _resolve_ball_position(initial_condition, rng)
        velocity = _resolve_ball_velocity(initial_condition)
        self._rest_mount(uv)
        used = {"ball_position": position, "ball_uv": [float(uv[0]), float(uv[1])]}
        if velocity is not None:
            self._roll_ball(velocity)
            used["ball_uv_velocity"] = [float(velocity[0]), float(velocity[1])]
        return used

    def _roll_ball(self, velocity_uv) -> None:
        """Set the placed ball rolling without slip at ``velocity_uv`` (m/s,
        along the floor, box frame): linear velocity v and angular velocity
        ω = n × v / r, so the contact point is at rest (v + ω × (−r n) = 0).
        A free joint's angular velocity is in the body frame, which is the
        world frame here (:meth:`_place_ball` sets the identity orientation)."""
        d = self.data
        R = d.xmat[self._container].reshape(3, 3)
        v = R @ np.array([velocity_uv[0], velocity_uv[1], 0.0])
        n = R[:, 2]
        d.qvel[self._ball_dof:self._ball_dof + 3] = v
        d.qvel[self._ball_dof + 3:self._ball_dof + 6] = np.cross(n, v) / BALL_RADIUS

    def _place_ball(self, uv) -> None:
        """The ball at rest on the floor at ``uv``, for the current container
        pose (kinematics must be current). It starts 0.1 mm INTO the floor,
        the soft contact's resting penetration (measured): dropped from
        0.2 mm above, its impact rang the raw wrench by 0.40 N·m
        peak-to-peak in the first 50 ms (ball at position 5), 0.03 N·m
        from here."""
        d = self.data
        R = d.xmat[self._container].reshape(3, 3)
        local = FLOOR_CENTRE + np.array([uv[0], uv[1], BALL_RADIUS - 0.0001])
        d.qpos[self._ball_qpos:self._ball_qpos + 3] = d.xpos[self._container] + R @ local
        d.qpos[self._ball_qpos + 3:self._ball_qpos + 7] = (1.0, 0.0, 0.0, 0.0)
        d.qvel[self._ball_dof:self._ball_dof + 6] = 0.0

    def _rest_mount(self, uv, iterations: int = 4) -> None:
        """Start the mount at its static deflection under the container and
        the ball (at ``uv``; None: no ball), so an episode does not start
        with the container ringing (a tare at the episode start would
        catch it). Fixed point of ``q = q_spring + (τ_ball − qfrc_bias)/k``
        per mount hinge, the ball's weight taken at its floor position."""
        m, d = self.model, self.data
        for joint in self._mount.values():
            d.qpos[int(joint.qposadr[0])] = 0.0
        weight = np.array([0.0, 0.0, -float(m.body_mass[self._ball]) * 9.81]) \
            if uv is not None else None
        for _ in range(iterations):
            mujoco.mj_kinematics(m, d)
            if uv is not None:
                self._place_ball(uv)
                mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_rne(m, d, 0, d.qfrc_bias)   # gravity only: the rig is at rest
            for joint in self._mount.values():
                jid, dof, adr = int(joint.id), int(joint.dofadr[0]), int(joint.qposadr[0])
                tau_ball = 0.0
                if weight is not None:
                    arm = d.xpos[self._ball] - d.xanchor[jid]
                    tau_ball = float(np.cross(arm, weight) @ d.xaxis[jid])
                d.qpos[adr] = m.qpos_spring[adr] + (tau_ball - d.qfrc_bias[dof]) / float(
                    m.jnt_stiffness[jid])
        mujoco.mj_kinematics(m, d)
        if uv is not None:
            self._place_ball(uv)

    def _task_after_step(self) -> None:
        if self._done or not self.with_ball:
            return
        u, v, w = self.ball_in_box().tolist()
        r = BALL_RADIUS
        if v > FLOOR_HALF[1] + WALL and abs(u) < HOLE_HALF_WIDTH:
            self._finish("ball_out")
        elif (abs(u) > FLOOR_HALF[0] + WALL + r or abs(v) > FLOOR_HALF[1] + WALL + r
              or w < -WALL - r or w > WALL_HEIGHT + 3 * r):
            self._finish("ball_escaped")

    def _finish(self, event: str) -> None:
        self._done = True
        self._events.append({"event": event, "t": self.time,
                             "ball": [float(x) for x in self.data.xpos[self._ball]]})

    def done(self) -> bool:
        return self._done

    def ground_truth(self) -> dict:
        """``tool`` (7, sensor pose), ``ball`` (3, world position, m),
        ``ball_in_box`` (3, floor-centred container frame: u along the box,
        v towards the hole wall, w up from the floor, m), ``container`` (7,
        pose of the container frame) — poses ``[x, y, z, qx, qy, qz, qw]``."""
        truth = super().ground_truth()
        if self.with_ball:
            truth["ball"] = self.data.xpos[self._ball].copy()
            truth["ball_in_box"] = self.ball_in_box()
        quat = self.data.xquat[self._container]
        truth["container"] = np.concatenate((self.data.xpos[self._container], quat[1:], quat[:1]))
        return truth

    def ball_in_box(self) -> np.ndarray:
        """(3,) the ball centre in the floor-centred container frame, m."""
        if not self.with_ball:
            raise ValueError("this ball_in_box rig has no ball (with_ball: false)")
        d = self.data
        R = d.xmat[self._container].reshape(3, 3)
        local = R.T @ (d.xpos[self._ball] - d.xpos[self._container]) - FLOOR_CENTRE
        return local

    def floor_normal(self) -> np.ndarray:
        """(3,) world direction of the container floor's upward normal."""
        return self.data.xmat[self._container].reshape(3, 3)[:, 2].copy()


def _resolve_ball_position(initial_condition, rng: np.random.Generator):
    """(predefined index or None, (u, v)) from an initial condition."""
    ic = initial_condition if initial_condition is not None else {}
    if not isinstance(ic, dict):
        raise ValueError(f"initial_condition must be a dict or None, got {initial_condition!r}")
    if "ball_uv" in ic:
        uv = np.asarray(ic["ball_uv"], dtype=float)
        limit = np.array(FLOOR_HALF) - BALL_RADIUS - 0.0005
        if uv.shape != (2,) or not np.all(np.isfinite(uv)) or np.any(np.abs(uv) > limit):
            raise ValueError(f"initial_condition ball_uv must be 2 values within ±{limit.tolist()} m, "
                             f"got {ic['ball_uv']!r}")
        return None, (float(uv[0]), float(uv[1]))
    position = ic.get("position", "random")
    if position == "random":
        return None, random_ball_position(rng)
    if isinstance(position, bool) or position not in INITIAL_POSITIONS:
        raise ValueError(f"initial_condition position must be 1..10 or 'random', got {position!r}")
    return int(position), INITIAL_POSITIONS[position]


MAX_START_SPEED = 0.5   # m/s, the largest ``ball_uv_velocity`` component a start may give


def _resolve_ball_velocity(initial_condition):
    """(2,) the start velocity of ``ball_uv_velocity`` (m/s, box frame), or None."""
    ic = initial_condition or {}
    if "ball_uv_velocity" not in ic:
        return None
    vel = np.asarray(ic["ball_uv_velocity"], dtype=float)
    if vel.shape != (2,) or not np.all(np.isfinite(vel)) or np.any(np.abs(vel) > MAX_START_SPEED):
        raise ValueError(f"initial_condition ball_uv_velocity must be 2 values within ±{MAX_START_SPEED} m/s, "
                         f"got {ic['ball_uv_velocity']!r}")
    return vel


def random_ball_position(rng: np.random.Generator, min_distance: float = 2 * BALL_RADIUS):
    """A seeded random floor position (u, v), m: the ball fully on the floor
    and at least ``min_distance`` (one diameter) from every predefined one."""
    limit = np.array(FLOOR_HALF) - _REST
    predefined = np.array(list(INITIAL_POSITIONS.values()))
    while True:
        uv = rng.uniform(-limit, limit)
        if np.min(np.linalg.norm(predefined - uv, axis=1)) >= min_distance:
            return float(uv[0]), float(uv[1])


def measure_container_mode(rig: BallInBoxRig, impulse: float = 0.02, duration: float = 2.0,
                           channel: int = 4):
    """Tap the container and return its fundamental frequency from the raw wrench.

    As in thesis §3.4.1: a short force perpendicular to the container's base
    at its front edge (``impulse`` N·s over 5 ms, along the floor normal),
    then ``duration`` s of the ideal raw wrench channel ``channel`` (default
    Ty, the bending moment) through a Hann window and a zero-padded FFT.
    Steps ``rig`` (call it right after a reset).

    Returns
    -------
    (peak frequency in Hz within 2-40 Hz, frequencies (k,), magnitudes (k,))
    """
    m, d = rig.model, rig.data
    cid = rig._container
    tap_ticks = 5
    force_mag = impulse / (tap_ticks * rig.dt)
    samples = []
    for k in range(int(round(duration / rig.dt))):
        d.qfrc_applied[:] = 0.0
        if k < tap_ticks:
            R = d.xmat[cid].reshape(3, 3)
            edge = d.xpos[cid] + R @ np.array([FLOOR_CENTRE[0] + FLOOR_HALF[0], 0.0, FLOOR_CENTRE[2]])
            mujoco.mj_applyFT(m, d, force_mag * R[:, 2], np.zeros(3), edge, cid, d.qfrc_applied)
        rig.step()
        samples.append(rig.true_wrench()[channel])
    d.qfrc_applied[:] = 0.0
    x = np.asarray(samples[tap_ticks:])
    x = (x - x.mean()) * np.hanning(len(x))
    n = 1 << 16
    spectrum = np.abs(np.fft.rfft(x, n))
    freqs = np.fft.rfftfreq(n, rig.dt)
    band = (freqs >= 2.0) & (freqs <= 40.0)
    peak = float(freqs[band][np.argmax(spectrum[band])])
    return peak, freqs, spectrum

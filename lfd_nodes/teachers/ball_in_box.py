"""The person demonstrating the ball-in-box task through the haptic device.

Thesis §1.4.1: "Starting at some predefined initial positions, the ball is
driven towards the wall adjacent to the hole, and then forced to roll along
this wall to the hole." The person holds the handle of a delta.6-like
device (:mod:`lfd_nodes.teachers.haptic_device`), watches the scene (the
ball and the arm, through :class:`Perception`: late and noisy) and feels the
compensated wrench on the handle. Pure Python, no ROS.

The strategy, as phases (:attr:`BallInBoxOperator.phase`, for evaluation
only; it must never reach a message or a bag):

``"to_wall"``
    Tilt the container so that the floor slopes down towards the hole wall
    (the ``+v`` wall of the floor-centred box frame of
    :mod:`lfd_nodes.sim.ball_in_box`), rolling the ball across the box; ease
    the tilt as the ball nears the wall. Over when the person has seen the
    ball resting against the hole wall for a dwell time.
``"along_wall"``
    Keep a smaller tilt towards the wall (the ball stays pressed against it)
    and pitch the container so that the ball rolls along the wall towards
    the hole, slowing it as it nears the hole (a visual servo on the seen
    position and speed, late by the perception delay, so it can overshoot
    and come back: the "surpassing" of thesis §4.3.3.2). Over when the ball
    is seen outside the box.
``"done"``
    Bring the handle back to neutral (the container to its start pose).

The same ball position calls for different actions in different phases
(perceptual aliasing, thesis §4.2.2): that follows from the phases; nothing
in the code looks at the wrench to produce it.

The person as a controller (per tick, dt = 1 ms)
------------------------------------------------
* Eyes (:class:`Perception`): the ball position and the arm's joint angles,
  each late by the person's perception delay (100–200 ms, drawn per
  demonstration), the ball with visual error (a slowly wandering offset plus
  jitter); the ball's speed is judged from the change of the seen position
  over 150 ms. The container pose follows from the seen joints and the
  NOMINAL geometry of the rig (:class:`ContainerGeometry`: what the person
  who built the set-up knows); no simulator state is read.
* Decision (every ``decision_period``, 10 ms): the phase logic above gives a
  wanted container tilt; the teleoperation is position–position
  (:class:`~lfd_nodes.teachers.haptic_device.PoseTeleoperation`, the handle's
  rotation is the container's rotation about its floor centre), so the
  person turns the handle by the wanted tilt and holds its position.
* Hand: a deliberate movement at a bounded handle speed, a first-order
  neuromuscular lag, signal-dependent motor noise (Harris & Wolpert 1998) as
  a coloured (Ornstein–Uhlenbeck) process, a small physiological tremor
  (8–12 Hz), and the felt wrench: the person braces against a steady load
  within ~0.4 s, and what is left (the ball rolling, hitting a wall) pushes
  the handle through the hand's mass–spring–damper (≈ 6–7 Hz), so what the
  person feels moves what they command (:class:`~lfd_nodes.teachers.hand.Hand`,
  shared with the pouring person).
* Variability: per-profile ranges (:data:`PROFILES`: ``careful``,
  ``brisk``, ``novice``) for delay, visual error, hesitation, tilts, wanted
  ball speeds, dwell time and handle speed, a per-demonstration speed
  factor on tilts, speeds and times; the seed fixes all
  (:class:`PersonDraw`).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import mujoco
import numpy as np

from lfd_nodes.sim.arm import ArmParams
from lfd_nodes.sim.ball_in_box import (BALL_BOX, BALL_RADIUS, FLOOR_CENTRE, FLOOR_HALF,
                                       HOLE_HALF_WIDTH, WALL)
from lfd_nodes.teachers.hand import Hand, TeleoperatingPerson
from lfd_nodes.teachers.haptic_device import (DeviceSpec, HapticDevice, PoseMapping,
                                              PoseTeleoperation)

PHASES = ("to_wall", "along_wall", "done")


# -- nominal geometry -----------------------------------------------------------

@dataclass(frozen=True, eq=False)
class ContainerGeometry:
    """The container as its builder knows it (nominal, from ``ball_box.xml``).

    Attributes
    ----------
    R_sensor_box : (3, 3) orientation of the floor-centred box frame in the
        ``ft_sensor`` frame (u along the box, v towards the hole wall, w up).
    p_sensor_box : (3,) m, origin of that frame (the inner floor centre).
    floor_half : (u, v) m, inner half-extents of the floor.
    hole_half_width : m, half the opening along u (centred at u = 0).
    ball_radius, wall : m.
    """

    R_sensor_box: np.ndarray
    p_sensor_box: np.ndarray
    floor_half: tuple = FLOOR_HALF
    hole_half_width: float = HOLE_HALF_WIDTH
    ball_radius: float = BALL_RADIUS
    wall: float = WALL

    @classmethod
    def nominal(cls, model_path=BALL_BOX) -> "ContainerGeometry":
        """Read the undeflected mount (every mount hinge at zero) from the MJCF."""
        model = mujoco.MjModel.from_xml_path(str(model_path))
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        bid = int(model.body("container").id)
        R = data.xmat[bid].reshape(3, 3).copy()
        p = data.xpos[bid] + R @ FLOOR_CENTRE
        return cls(R_sensor_box=R, p_sensor_box=p.copy())

    @property
    def wall_rest_v(self) -> float:
        """m, v of the ball centre resting against the hole wall."""
        return self.floor_half[1] - self.ball_radius


# -- perception -----------------------------------------------------------------

class Perception:
    """What a person perceives of a stamped ground-truth stream.

    A sample observed with stamp ``s`` becomes perceivable at ``s + delay``;
    :meth:`perceive` returns the latest perceivable sample, with noise:
    white (``noise_std``) plus a slowly wandering offset (``drift_std``, an
    Ornstein–Uhlenbeck process with time constant ``drift_time``), both drawn
    when the sample is observed, so the result depends only on the stream
    and the seed.

    Parameters
    ----------
    delay : s (typical human visual reaction 0.1–0.2 s).
    noise_std, drift_std : in the stream's units (m for positions).
    drift_time : s.
    rng : numpy Generator (None: a noise-free stream).
    """

    def __init__(self, delay: float, *, noise_std: float = 0.0, drift_std: float = 0.0,
                 drift_time: float = 0.3, rng: np.random.Generator | None = None):
        if not (math.isfinite(delay) and delay >= 0):
            raise ValueError(f"delay must be finite and >= 0 s, got {delay!r}")
        if rng is None and (noise_std > 0 or drift_std > 0):
            raise ValueError("a noisy Perception needs an rng")
        self.delay = float(delay)
        self.noise_std = float(noise_std)
        self.drift_std = float(drift_std)
        self.drift_time = float(drift_time)
        self._rng = rng
        self._queue = deque()
        self._current = None
        self._drift = None
        self._last_stamp = None

    def observe(self, stamp: float, value) -> None:
        """Add one ground-truth sample (stamps must not decrease)."""
        value = np.asarray(value, dtype=float)
        if self._last_stamp is not None and stamp < self._last_stamp:
            raise ValueError(f"stamp {stamp} is before the previous one {self._last_stamp}")
        seen = value.copy()
        if self.drift_std > 0:
            if self._drift is None:
                self._drift = self._rng.normal(0.0, self.drift_std, value.shape)
            else:
                a = math.exp(-(stamp - self._last_stamp) / self.drift_time)
                self._drift = a * self._drift + math.sqrt(1 - a * a) * self.drift_std * \
                    self._rng.standard_normal(value.shape)
            seen += self._drift
        if self.noise_std > 0:
            seen += self._rng.normal(0.0, self.noise_std, value.shape)
        self._last_stamp = stamp
        self._queue.append((float(stamp), seen))

    def perceive(self, t: float):
        """``(stamp, value)`` of the latest sample perceivable at time ``t``, or None."""
        horizon = t - self.delay + 1e-9
        q = self._queue
        while q and q[0][0] <= horizon:
            self._current = q.popleft()
        return self._current


# -- the person -----------------------------------------------------------------

@dataclass(frozen=True)
class BallInBoxProfile:
    """How one person does the task. Ranges ``(low, high)`` are drawn per
    demonstration; angles in degrees, times in s, lengths in m.

    Attributes
    ----------
    perception_delay : s, visual delay (ball and arm).
    ball_noise, ball_drift : m, white and wandering error of the seen ball
        position; ball_drift_time : s, how slowly the wandering part changes.
    hesitation : s before the first move.
    speed : this demonstration's factor on the crossing and rolling tilts,
        the wanted ball speeds, the handle speed, and (divided) on the
        hesitation and dwell times.
    cross_tilt : deg, tilt towards the hole wall while the ball crosses the box.
    diagonal : fraction of the cross tilt spent sloping towards the hole's
        side along the box in ``to_wall`` (0: straight across).
    hold_tilt : deg, tilt towards the wall while rolling the ball along it.
    along_tilt : deg, largest pitch used to roll the ball along the wall.
    breakaway_tilt : deg, the pitch the person adds to get a resting ball rolling.
    approach_rate : 1/s, wanted ball speed per metre of distance to the hole.
    approach_speed : m/s, the largest wanted ball speed along the wall.
    speed_gain : deg of pitch per m/s of (wanted − seen) ball speed.
    dwell : s the ball must be seen resting at the wall before ``along_wall``.
    handle_rate : deg/s, how fast the person turns the handle at most.
    hand_lag : s, neuromuscular time constant of the hand.
    motor_noise : rad, handle rotation noise at rest (the position noise is
        that times a 0.1 m lever); motor_noise_gain : relative extra noise
        per rad of intended rotation.
    tremor : handle rotation tremor amplitude, rad; tremor_hz : Hz.
    hand_stiffness : (N/m, N·m/rad), the arm's stiffness against the rendered wrench.
    hand_mass : (kg, kg·m²), handle plus hand, effective (≈ 6–7 Hz with the
        stiffness); hand_damping_ratio : of that mass-spring.
    load_adaptation : s, time constant with which the person braces against a
        steady rendered load (only its changes move the hand).

    Why the along-wall numbers are small (``along_tilt`` 2-3 deg,
    ``breakaway_tilt`` 0.4-0.6 deg, ``speed_gain`` 10-15 deg per m/s): the
    ball rolls along the hole wall from about 0.2 deg of pitch (the rig's
    Hertzian spin friction, ``ball_in_box_scene.xml``), and each degree
    accelerates it by about 0.12 m/s². The person's loop on the seen speed
    lags by about 0.4 s (perception delay, the 150 ms speed judgement, the
    hand's lag and bounded handle speed); a gain of 30 deg per m/s, the
    value used while the rig's ball stuck to the wall, then has almost no
    phase margin (measured: the ball raced end to end for 13 s), and
    10-15 deg per m/s keeps about 50 deg.
    """

    name: str
    perception_delay: tuple = (0.13, 0.17)
    ball_noise: float = 0.0005
    ball_drift: float = 0.0015
    ball_drift_time: float = 1.0
    hesitation: tuple = (0.3, 0.6)
    speed: tuple = (0.9, 1.1)
    cross_tilt: tuple = (7.0, 9.0)
    diagonal: tuple = (0.0, 0.15)
    hold_tilt: tuple = (3.5, 4.5)
    along_tilt: tuple = (2.0, 3.0)
    breakaway_tilt: tuple = (0.4, 0.6)
    approach_rate: tuple = (2.0, 2.5)
    approach_speed: tuple = (0.06, 0.08)
    speed_gain: tuple = (10.0, 15.0)
    dwell: tuple = (0.2, 0.4)
    handle_rate: tuple = (15.0, 20.0)
    hand_lag: float = 0.08
    motor_noise: float = math.radians(0.3)
    motor_noise_gain: float = 0.08
    tremor: float = math.radians(0.08)
    tremor_hz: tuple = (8.0, 12.0)
    hand_stiffness: tuple = (300.0, 2.0)
    hand_mass: tuple = (0.25, 1.5e-3)
    hand_damping_ratio: float = 0.7
    load_adaptation: float = 0.4


PROFILES = {
    "careful": BallInBoxProfile(
        name="careful", perception_delay=(0.15, 0.19), hesitation=(0.5, 0.9),
        cross_tilt=(6.0, 7.5), diagonal=(0.0, 0.05), along_tilt=(1.5, 2.5),
        approach_rate=(1.6, 2.0), approach_speed=(0.04, 0.06), dwell=(0.35, 0.6),
        handle_rate=(8.0, 12.0)),
    "brisk": BallInBoxProfile(
        name="brisk", perception_delay=(0.10, 0.14), hesitation=(0.15, 0.35),
        speed=(1.0, 1.25), cross_tilt=(9.0, 11.0), diagonal=(0.1, 0.3),
        along_tilt=(2.5, 3.5), approach_rate=(2.5, 3.0), approach_speed=(0.08, 0.10),
        dwell=(0.1, 0.25), handle_rate=(25.0, 35.0), hand_lag=0.06),
    "novice": BallInBoxProfile(
        name="novice", perception_delay=(0.16, 0.21), ball_noise=0.0008, ball_drift=0.0025,
        hesitation=(0.6, 1.2), speed=(0.75, 1.25), cross_tilt=(6.0, 11.0),
        diagonal=(0.0, 0.3), hold_tilt=(3.0, 5.5), along_tilt=(1.5, 3.5),
        approach_rate=(1.5, 3.0), approach_speed=(0.05, 0.10), speed_gain=(8.0, 18.0),
        dwell=(0.15, 0.5), handle_rate=(8.0, 25.0), hand_lag=0.11, motor_noise=math.radians(0.6),
        motor_noise_gain=0.15, tremor=math.radians(0.15)),
}


@dataclass(frozen=True)
class PersonDraw:
    """One demonstration's person, drawn from a profile (SI units: s, rad, m)."""

    delay: float
    hesitation: float
    speed: float
    cross_tilt: float
    diagonal: float
    hold_tilt: float
    along_tilt: float
    breakaway_tilt: float
    approach_rate: float
    approach_speed: float
    speed_gain: float
    dwell: float
    handle_rate: float
    tremor_hz: float

    @classmethod
    def from_profile(cls, profile: BallInBoxProfile, rng: np.random.Generator) -> "PersonDraw":
        u = lambda r: float(rng.uniform(*r))  # noqa: E731
        deg = math.radians
        speed = u(profile.speed)
        return cls(
            delay=u(profile.perception_delay), hesitation=u(profile.hesitation) / speed,
            speed=speed, cross_tilt=deg(u(profile.cross_tilt)) * speed,
            diagonal=u(profile.diagonal), hold_tilt=deg(u(profile.hold_tilt)),
            along_tilt=deg(u(profile.along_tilt)) * speed,
            breakaway_tilt=deg(u(profile.breakaway_tilt)),
            approach_rate=u(profile.approach_rate) * speed,
            approach_speed=u(profile.approach_speed) * speed,
            speed_gain=deg(u(profile.speed_gain)), dwell=u(profile.dwell) / speed,
            handle_rate=deg(u(profile.handle_rate)) * speed, tremor_hz=u(profile.tremor_hz))


class BallInBoxOperator(TeleoperatingPerson):
    """The scripted person at the haptic device, for the ``ball_in_box`` rig.

    Parameters
    ----------
    kinematics : :class:`lfd_nodes.sim.kinematics.ArmKinematics`.
    profile : a :class:`BallInBoxProfile` or the name of one in :data:`PROFILES`.
    dt : s, the control period at which :meth:`step` is called.
    velocity_limits : (6,) rad/s joint speed limits (default: the arm rig's).
    geometry : :class:`ContainerGeometry` (default: the nominal one).
    device_spec, mapping : of the device and the teleoperation mapping.
    decision_period : s between two decisions of the person.

    Attributes
    ----------
    device : :class:`HapticDevice`, the handle (render feedback with
        ``device.render(wrench)``; publish ``device.pose7()``).
    teleoperation : :class:`PoseTeleoperation` (engaged at the first step).
    phase : the current phase, one of :data:`PHASES` (evaluation only).
    phase_log : list of ``(t, phase)``, the phase entered at each change
        since the reset, ``t`` in the caller's time (evaluation only).
    person : this demonstration's :class:`PersonDraw` (evaluation only).
    """

    SPEED_WINDOW = 0.15  # s over which the person judges the ball's speed

    def __init__(self, kinematics, *, profile="careful", dt: float = 0.001,
                 velocity_limits=None, geometry: ContainerGeometry | None = None,
                 device_spec: DeviceSpec = DeviceSpec(), mapping: PoseMapping = PoseMapping(),
                 decision_period: float = 0.01):
        if isinstance(profile, str):
            if profile not in PROFILES:
                raise ValueError(f"profile must be one of {sorted(PROFILES)}, got {profile!r}")
            profile = PROFILES[profile]
        if not isinstance(profile, BallInBoxProfile):
            raise ValueError(f"profile must be a BallInBoxProfile or a name, got {profile!r}")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        self.profile = profile
        self.dt = float(dt)
        self.geometry = geometry if geometry is not None else ContainerGeometry.nominal()
        if velocity_limits is None:
            velocity_limits = ArmParams().velocity_limits
        self.kinematics = kinematics
        self.device = HapticDevice(device_spec)
        self.teleoperation = PoseTeleoperation(kinematics, velocity_limits,
                                               control_point=self.geometry.p_sensor_box,
                                               mapping=mapping)
        self._decide_every = max(1, int(round(decision_period / dt)))
        self.hand = Hand(profile, self.dt)
        self.reset(seed=0)

    # -- episode ----------------------------------------------------------
    def reset(self, seed: int, q0=None) -> None:
        """Start a demonstration: reseed, draw this demonstration's person
        from the profile, forget what was seen, handle back at the centre.

        ``q0`` : (6,) joint angles at the start; the teleoperation is engaged
        there (default: at the first :meth:`step`).
        """
        seq = np.random.SeedSequence(int(seed))
        rng_draw, rng_eye, rng_hand = (np.random.default_rng(s) for s in seq.spawn(3))
        p = self.profile
        self.person = PersonDraw.from_profile(p, rng_draw)
        self._ball_eye = Perception(self.person.delay, noise_std=p.ball_noise,
                                    drift_std=p.ball_drift, drift_time=p.ball_drift_time,
                                    rng=rng_eye)
        self._arm_eye = Perception(self.person.delay)
        self.hand.reset(rng_hand, rng_hand.uniform(0.0, 2.0 * math.pi, 3))
        self._intent = [0.0] * 6       # the handle pose the person intends
        self._ticks = 0
        self._t0 = 0.0
        self._ball_history = deque()   # (stamp, (3,)) seen ball, box frame
        self._ball_speed = np.zeros(3)
        self._at_wall_since = None
        self._box_reference = None
        self.teleoperation.reference = None
        self.phase = PHASES[0]
        self.phase_log = []
        self.device.reset()
        if q0 is not None:
            self._engage(np.asarray(q0, dtype=float))

    def _engage(self, q) -> None:
        self.teleoperation.engage(q)
        self._box_reference = self._box_pose(q)[0]

    # -- eyes ---------------------------------------------------------------
    def _box_pose(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(R_base_box, p_base_box) from joint angles and the nominal geometry."""
        R, p = self.kinematics.sensor_pose(q)
        g = self.geometry
        return R @ g.R_sensor_box, p + R @ g.p_sensor_box

    def _see_ball(self, t: float):
        """The ball in the box frame as seen now, or None; updates the seen
        speed, the change of the seen position over ``SPEED_WINDOW``."""
        arm = self._arm_eye.perceive(t)
        ball = self._ball_eye.perceive(t)
        if arm is None or ball is None:
            return None
        R_box, p_box = self._box_pose(arm[1])
        local = R_box.T @ (ball[1] - p_box)
        history = self._ball_history
        if not history or ball[0] > history[-1][0]:
            history.append((ball[0], local))
        while len(history) > 2 and history[-1][0] - history[1][0] >= self.SPEED_WINDOW:
            history.popleft()
        span = history[-1][0] - history[0][0]
        self._ball_speed = (history[-1][1] - history[0][1]) / span if span > 0 else np.zeros(3)
        return local

    # -- the person's decision ---------------------------------------------
    def _set_phase(self, t: float, phase: str) -> None:
        if phase != self.phase or not self.phase_log:
            self.phase = phase
            self.phase_log.append((t, phase))

    def _desired_tilt(self, t: float, ball) -> np.ndarray:
        """(2,) the wanted container tilt, rad, as a rotation vector about the
        box's u and v axes; a floor sloping down by ``α`` towards the floor
        direction ``d`` is the tilt ``α (ẑ × d) = α (−d_v, d_u)``."""
        d, g = self.person, self.geometry
        u, v = ball[0], ball[1]
        su = self._ball_speed[0]
        if v > g.floor_half[1] + g.wall + 0.5 * g.ball_radius or ball[2] < -g.ball_radius - g.wall:
            self._set_phase(t, "done")
        if self.phase == "done":
            return np.zeros(2)
        if self.phase == "to_wall":
            gap = g.wall_rest_v - v
            ease = min(1.0, max(0.0, gap / 0.04))
            tilt = d.hold_tilt + (d.cross_tilt - d.hold_tilt) * ease
            slope_u = -d.diagonal * math.copysign(min(1.0, abs(u) / 0.05), u) * ease
            if gap < 0.005:  # seen against the wall; resting there once it stays
                if self._at_wall_since is None:
                    self._at_wall_since = t
                elif t - self._at_wall_since >= d.dwell:
                    self._set_phase(t, "along_wall")
            else:
                self._at_wall_since = None
            return tilt * np.array([-1.0, slope_u])
        # along_wall: pressed against the wall, rolled towards the hole at a
        # speed that shrinks with the distance left (and a nudge to break a
        # resting ball loose)
        wanted = -math.copysign(min(d.approach_speed, d.approach_rate * abs(u)), u)
        pitch = d.speed_gain * (wanted - su)
        if abs(su) < 0.01 and abs(u) > 0.5 * g.hole_half_width:
            pitch += math.copysign(d.breakaway_tilt, wanted)
        pitch = max(-d.along_tilt, min(d.along_tilt, pitch))
        return np.array([-d.hold_tilt, pitch])

    def _decide(self, t: float) -> None:
        """Update the intended handle pose (every ``decision_period``)."""
        ball = self._see_ball(t)
        if ball is None:
            return
        if t - self._t0 < self.person.hesitation:
            tilt = np.zeros(2)
        else:
            if not self.phase_log:
                self._set_phase(t, self.phase)
            tilt = self._desired_tilt(t, ball)
        # the person knows the mapping: handle rotation (base axes) = wanted tilt
        rot = self._box_reference @ np.array([tilt[0], tilt[1], 0.0])
        rot = rot / self.teleoperation.mapping.rotation_scale
        self._intent = [0.0, 0.0, 0.0] + rot.tolist()

    # -- one tick -------------------------------------------------------------
    def step(self, t: float, ball_truth, felt_force, q) -> np.ndarray:
        """One control period: the joint velocities (rad/s) the teleoperation commands.

        Parameters
        ----------
        t : s, sim time of this tick (the stamp of ``q``).
        ball_truth : (3,) m, the ``task/ball`` sample stamped ``t`` (world
            frame, ground truth), or None when none arrived this tick; the
            person's eyes delay it and add their error.
        felt_force : (6,) the wrench the device renders on the handle now
            (:meth:`HapticDevice.render` of the compensated wrench).
        q : (6,) rad, measured joint positions (the person sees the arm).
        """
        return self._tick(t, ball_truth, felt_force, q)

    def _observe(self, t: float, ball_truth) -> None:
        if ball_truth is not None:
            self._ball_eye.observe(t, ball_truth)


def profile_names() -> list:
    """Names of the operator profiles."""
    return sorted(PROFILES)

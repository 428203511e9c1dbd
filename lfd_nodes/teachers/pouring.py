"""The person pouring four 100 ml drinks through the haptic device (thesis §1.4.2, §4.4.2.1).

Thesis §1.4.2: "every sample of the task starts from a unique predefined
initial pose of the bottle, which is also the stop configuration once the
robot has poured a drink. Initially, the bottle is completely full, and the
teacher carries out several demonstrations until the bottle is empty";
§4.4.2.1: a "complete execution" serves four 100 ml drinks consecutively.
Pure Python, no ROS.

One glass, four drinks in it
----------------------------
The thesis does not say whether the glass was emptied or replaced between
drinks, and the rig has one glass at a fixed place (Ø 90 mm, 95 mm deep:
≈ 600 ml, so it holds the four drinks). We model that honestly and simply:
the four drinks go into the SAME glass and nobody touches it. A drink is
"the level rose by 100 ml": the person remembers the level they saw when
the drink began and stops when they judge it 100 ml higher. Per-drink
volumes are measured the same way (:class:`DrinkLog`, from the rig's glass
volume between two arrivals at the start pose). Nothing in the rig is
changed for this.

Teleoperation (the same device and mapping as the first rig)
------------------------------------------------------------
The person holds the handle of the delta.6-like device
(:mod:`lfd_nodes.teachers.haptic_device`); :class:`PoseTeleoperation` maps
the handle pose onto the pose of the ``ft_sensor`` origin (joint 6's axis,
the bottle's tilt axis, passes through it: base +y at home), position to
position. The delta.6 wrist turns ±22.5° and the drinks need 60-90° of
tilt, so the rotation is scaled (:data:`POURING_MAPPING`, ×4.5). A pure
handle turn about base +y then turns joint 6 only, and the neutral handle
is the start pose: "back to the same start pose after each drink" is the
hand letting the handle return to neutral, up to the hand's own noise.
The compensated wrench (the tool calibrated with the EMPTY bottle, so what
is left is the content) is rendered on the handle (:data:`POURING_DEVICE`:
the liquid's weight at 1:1, its moment at 1:50, since the moment of a
litre at 0.1 m is ≈ 1 N·m against the wrist's 0.15 N·m).

The strategy, as phases (:attr:`PouringOperator.phase`, evaluation only;
never in a message or a bag):

``"rest"``
    At the start pose: a hesitation before the first drink, a pause between
    drinks; the person also waits until the glass looks settled.
``"tilt"``
    Turn the bottle quickly to where the last pour began (the first time:
    to a cautious guess well short of it), then creep on slowly until the
    level in the glass is SEEN to rise ("the emptier, the further it
    turns", §4.4.2: nobody tells the person the lip angle).
``"pour"``
    Pour like a careful person: a comfortable flow while far from 100 ml,
    then, over the last ``slow_zone`` ml, a flow that shrinks in
    proportion to what is still missing, down to a trickle (the tilt eased
    back as the level nears the mark): turn further while the seen level
    rises slower than the flow wanted now, back when faster. Stop when the
    seen rise plus what the person anticipates is still coming (seen rate ×
    their lead time: what is in flight and not yet seen) reaches their idea
    of 100 ml. Slowing down is what makes people accurate: the anticipated
    remainder is a few ml at a trickle, where a misjudged lead costs little.
``"return"``
    Turn the handle back to neutral; over when the person sees the arm back
    at the start pose. After the fourth drink: ``"done"`` (stay there).

The person as a controller (per tick, dt = 1 ms)
------------------------------------------------
* Eyes: the glass level from ``task/volumes`` (only its glass entry: the
  person sees the liquid in the glass, neither the flow law nor what is in
  flight), through :class:`~lfd_nodes.teachers.ball_in_box.Perception`:
  late by the visual delay, with a reading error (a 1 mm misread of the
  level is 6.4 ml in this glass) that is partly white, partly a slowly
  wandering offset; the rate of rise judged over :attr:`RATE_WINDOW`. The
  arm, through the same delay (to see it back at the start pose).
* Decision every ``decision_period`` (10 ms): the phase logic above gives
  the intended tilt; the handle turn is that tilt over the rotation scale.
* Hand: the intent is turned at a bounded rate, followed with the
  neuromuscular lag, with signal-dependent coloured motor noise, tremor and
  the compliance of the arm to the rendered wrench (braced against the
  steady part): :class:`~lfd_nodes.teachers.hand.Hand`, the ball-in-box
  person's hand model, with this profile's numbers; one tremor phase for
  the three axes (as this person has had since the first pouring dataset).
* Variability: per-profile ranges for delay, hesitation, pauses, turning
  speeds, flow, lead and a per-drink misjudgement of "100 ml"; a speed
  factor drawn per DRINK (people are not equally quick each time); the
  seed fixes all.
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np

from lfd_nodes.teachers.ball_in_box import Perception
from lfd_nodes.teachers.hand import Hand, TeleoperatingPerson
from lfd_nodes.teachers.haptic_device import (DeviceSpec, HapticDevice, PoseMapping,
                                              PoseTeleoperation)

PHASES = ("rest", "tilt", "pour", "return", "done")
DRINK_ML = 100.0            # thesis §1.4.2: "pour 100 ml drinks"
N_DRINKS = 4                # thesis §4.4.2.1: a complete execution serves four drinks
TILT_AXIS_HOME = np.array([0.0, 1.0, 0.0])   # joint 6 in base axes at home (the mouth tilts to +x)
POURING_MAPPING = PoseMapping(rotation_scale=4.5, max_angular_speed=2.0)
POURING_DEVICE = DeviceSpec(force_scale=1.0, torque_scale=0.02)


@dataclass(frozen=True)
class PouringProfile:
    """How one person pours. Ranges ``(low, high)`` are drawn per execution
    (or per drink where said); angles in degrees, times in s, volumes in ml.

    Attributes
    ----------
    perception_delay : s, visual delay.
    level_noise, level_drift : ml, white and wandering error of the seen
        glass volume; level_drift_time : s.
    hesitation : s before the first drink; pause : s at the start pose
        between drinks (per drink).
    speed : factor on every turning rate and the flow (per drink).
    first_guess : deg, where the first tilt stops being quick.
    guess_margin : deg short of the last pour's start where later tilts
        stop being quick.
    approach_rate, creep_rate, return_rate : deg/s of bottle tilt.
    flow : ml/s, the flow the person likes.
    flow_gain : deg/s of tilt per ml/s of flow error while pouring,
        bounded by pour_rate (deg/s, turning on) and back_rate (deg/s,
        turning back: too much coming is corrected quicker).
    lead : s, how far ahead the person extrapolates the seen rise.
    slow_zone : ml still missing below which the person slows the flow.
    trickle : ml/s, the flow wanted at the mark (per drink).
    misjudge : ml, standard deviation of the person's idea of 100 ml (per drink).
    notice : ml, the seen rise that tells the person the pour has begun.
    handle_rate : deg/s of HANDLE rotation the hand turns at most.
    hand_lag : s; motor_noise : rad of handle noise at rest;
    motor_noise_gain : per rad of intended handle rotation (0.6 %, not the
        ball-in-box person's 8 %: the handle is held at 13-20° while pouring
        and the rotation is scaled ×4.5, so 3 % was a 2.4° tilt noise, a
        ±25 ml/s flow noise near the lip that no careful pourer shows; a
        person holding a tilted bottle keeps it within ≈ 0.5°, which 0.6 %
        gives: 0.45° of tilt at 80°, beside the 0.45° of the rest noise);
    tremor : rad; tremor_hz : Hz; hand_stiffness : (N/m, N·m/rad);
    hand_mass : (kg, kg·m²); hand_damping_ratio; load_adaptation : s
        (the hand model, :class:`~lfd_nodes.teachers.hand.Hand`).
    """

    name: str
    perception_delay: tuple = (0.13, 0.17)
    level_noise: float = 1.0
    level_drift: float = 1.0
    level_drift_time: float = 10.0
    hesitation: tuple = (0.4, 0.8)
    pause: tuple = (0.6, 1.0)
    speed: tuple = (0.9, 1.1)
    first_guess: tuple = (45.0, 52.0)
    guess_margin: tuple = (10.0, 14.0)
    approach_rate: tuple = (45.0, 60.0)
    creep_rate: tuple = (4.0, 6.0)
    return_rate: tuple = (70.0, 90.0)
    flow: tuple = (32.0, 38.0)
    flow_gain: tuple = (0.15, 0.25)
    pour_rate: tuple = (1.5, 2.5)
    back_rate: tuple = (12.0, 18.0)
    lead: tuple = (0.36, 0.44)
    slow_zone: tuple = (45.0, 60.0)
    trickle: tuple = (5.0, 8.0)
    misjudge: float = 3.0
    notice: float = 3.0
    handle_rate: tuple = (25.0, 30.0)
    hand_lag: float = 0.06
    motor_noise: float = math.radians(0.10)
    motor_noise_gain: float = 0.006
    tremor: float = math.radians(0.04)
    tremor_hz: tuple = (8.0, 12.0)
    hand_stiffness: tuple = (300.0, 2.0)
    hand_mass: tuple = (0.25, 1.5e-3)
    hand_damping_ratio: float = 0.7
    load_adaptation: float = 0.4


PROFILES = {
    "careful": PouringProfile(name="careful", perception_delay=(0.15, 0.19),
                              hesitation=(0.6, 1.0), pause=(0.8, 1.2), approach_rate=(35.0, 45.0),
                              creep_rate=(3.5, 5.0), flow=(27.0, 33.0), lead=(0.38, 0.46)),
    "brisk": PouringProfile(name="brisk", perception_delay=(0.10, 0.14), hesitation=(0.2, 0.4),
                            pause=(0.5, 0.9), speed=(1.0, 1.2), approach_rate=(60.0, 75.0),
                            creep_rate=(5.0, 7.0), flow=(36.0, 42.0), lead=(0.34, 0.42),
                            hand_lag=0.05),
    "novice": PouringProfile(name="novice", perception_delay=(0.16, 0.21), level_noise=1.5,
                             level_drift=1.5, hesitation=(0.8, 1.4), pause=(0.9, 1.5),
                             speed=(0.8, 1.2), first_guess=(40.0, 50.0), approach_rate=(30.0, 50.0),
                             creep_rate=(3.5, 7.0), flow=(26.0, 42.0), flow_gain=(0.12, 0.28),
                             lead=(0.32, 0.48), misjudge=5.0, hand_lag=0.08,
                             motor_noise=math.radians(0.2), motor_noise_gain=0.012,
                             tremor=math.radians(0.08)),
}


@dataclass(frozen=True)
class DrinkDraw:
    """One drink's person (SI: s, rad, ml)."""

    pause: float
    speed: float
    approach_rate: float
    creep_rate: float
    return_rate: float
    flow: float
    flow_gain: float
    pour_rate: float
    back_rate: float
    lead: float
    slow_zone: float
    trickle: float
    target: float


@dataclass(frozen=True)
class PouringPersonDraw:
    """One execution's person, drawn from a profile: the per-execution
    values and the four drinks'."""

    delay: float
    hesitation: float
    first_guess: float
    guess_margin: float
    handle_rate: float
    tremor_hz: float
    drinks: tuple

    @classmethod
    def from_profile(cls, profile: PouringProfile, rng: np.random.Generator,
                     n_drinks: int = N_DRINKS) -> "PouringPersonDraw":
        u = lambda r: float(rng.uniform(*r))  # noqa: E731
        deg = math.radians
        head = dict(delay=u(profile.perception_delay), hesitation=u(profile.hesitation),
                    first_guess=deg(u(profile.first_guess)), guess_margin=deg(u(profile.guess_margin)),
                    handle_rate=deg(u(profile.handle_rate)), tremor_hz=u(profile.tremor_hz))
        drinks = []
        for _ in range(n_drinks):
            s = u(profile.speed)
            drinks.append(DrinkDraw(
                pause=u(profile.pause) / s, speed=s, approach_rate=deg(u(profile.approach_rate)) * s,
                creep_rate=deg(u(profile.creep_rate)) * s, return_rate=deg(u(profile.return_rate)) * s,
                flow=u(profile.flow) * s, flow_gain=deg(u(profile.flow_gain)),
                pour_rate=deg(u(profile.pour_rate)) * s, back_rate=deg(u(profile.back_rate)) * s,
                lead=u(profile.lead), slow_zone=u(profile.slow_zone), trickle=u(profile.trickle),
                target=DRINK_ML + float(rng.normal(0.0, profile.misjudge))))
        return cls(drinks=tuple(drinks), **head)


class PouringOperator(TeleoperatingPerson):
    """The scripted person at the haptic device, for the ``pouring`` rig.

    Parameters
    ----------
    kinematics : :class:`lfd_nodes.sim.kinematics.ArmKinematics`.
    profile : a :class:`PouringProfile` or the name of one in :data:`PROFILES`.
    dt : s, the control period of :meth:`step`.
    velocity_limits : (6,) rad/s (default: the arm rig's).
    n_drinks : drinks in one execution (the thesis: 4).
    device_spec, mapping : of the device and the teleoperation.
    decision_period : s between two decisions.

    Attributes
    ----------
    device, teleoperation : as :class:`~lfd_nodes.teachers.ball_in_box.BallInBoxOperator`.
    phase : one of :data:`PHASES`; phase_log : ``(t, phase, drink)`` at each
        change; drink : index of the current drink (evaluation only).
    person : this execution's :class:`PouringPersonDraw` (evaluation only).
    """

    RATE_WINDOW = 0.4       # s over which the person judges how fast the level rises
    AT_START = math.radians(1.5)   # rad: seen this close to the start pose = back

    def __init__(self, kinematics, *, profile="careful", dt: float = 0.001, velocity_limits=None,
                 n_drinks: int = N_DRINKS, device_spec: DeviceSpec = POURING_DEVICE,
                 mapping: PoseMapping = POURING_MAPPING, decision_period: float = 0.01):
        if isinstance(profile, str):
            if profile not in PROFILES:
                raise ValueError(f"profile must be one of {sorted(PROFILES)}, got {profile!r}")
            profile = PROFILES[profile]
        if not isinstance(n_drinks, int) or n_drinks < 1:
            raise ValueError(f"n_drinks must be an integer >= 1, got {n_drinks!r}")
        if velocity_limits is None:
            from lfd_nodes.sim.arm import ArmParams
            velocity_limits = ArmParams().velocity_limits
        self.kinematics = kinematics
        self.profile = profile
        self.dt = float(dt)
        self.n_drinks = n_drinks
        self.device = HapticDevice(device_spec)
        self.teleoperation = PoseTeleoperation(kinematics, velocity_limits, mapping=mapping)
        self._decide_every = max(1, int(round(decision_period / dt)))
        self.hand = Hand(profile, self.dt)
        self.reset(seed=0)

    def reset(self, seed: int) -> None:
        """A new execution: reseed, redraw the person, forget what was seen."""
        rng = np.random.default_rng([int(seed), 0x90B])
        self.person = PouringPersonDraw.from_profile(self.profile, rng, self.n_drinks)
        p, d = self.profile, self.person
        self._level_eye = Perception(d.delay, noise_std=p.level_noise, drift_std=p.level_drift,
                                     drift_time=p.level_drift_time, rng=rng)
        self._arm_eye = Perception(d.delay)
        rng_hand = np.random.default_rng(rng.integers(2 ** 63))
        self.hand.reset(rng_hand, [float(rng.uniform(0.0, 2.0 * math.pi))] * 3)
        self.teleoperation.reference = None
        self.device.reset()
        self._seen_levels = collections.deque()
        self._ticks = 0
        self._t0 = 0.0
        self.phase = "rest"
        self.phase_log = []
        self.drink = 0
        self._phase_t = 0.0
        self._tilt = 0.0            # rad, intended bottle tilt
        self._last_start = None     # rad, intended tilt at which the last pour was seen to begin
        self._level0 = None         # ml, seen level when the drink began
        self._q_start = None
        self._intent = [0.0] * 6    # the handle pose the person intends

    # -- what the person sees ---------------------------------------------------
    def _seen_level(self, t: float):
        """(level ml, rate ml/s) seen at ``t``: a straight line through the
        samples perceived over :attr:`RATE_WINDOW` (the person judges the
        level and how fast it rises together), evaluated at the latest; None
        before the first sample."""
        seen = self._level_eye.perceive(t)
        if seen is None:
            return None
        stamp, value = seen
        levels = self._seen_levels
        if not levels or levels[-1][0] != stamp:
            levels.append((stamp, float(value[0])))
        while levels and levels[0][0] < stamp - self.RATE_WINDOW:
            levels.popleft()
        if levels[-1][0] - levels[0][0] < 0.75 * self.RATE_WINDOW:
            return float(np.mean([v for _, v in levels])), 0.0   # not watched long enough
        ts = np.array([s for s, _ in levels])
        vs = np.array([v for _, v in levels])
        rate, level = np.polyfit(ts - ts[-1], vs, 1)
        return float(level), float(rate)

    def _seen_back_at_start(self, t: float) -> bool:
        seen = self._arm_eye.perceive(t)
        return seen is not None and float(np.max(np.abs(seen[1] - self._q_start))) < self.AT_START

    # -- decisions ----------------------------------------------------------------
    def _set_phase(self, t: float, phase: str) -> None:
        self.phase = phase
        self._phase_t = t
        self.phase_log.append((t, phase, self.drink))

    def _decide(self, t: float) -> None:
        seen = self._seen_level(t)
        if seen is None:
            return
        level, rate = seen
        step = self._decide_every * self.dt
        d = self.person.drinks[min(self.drink, self.n_drinks - 1)]
        if not self.phase_log:
            self._set_phase(t, "rest")
        phase = self.phase
        if phase == "rest":
            wait = self.person.hesitation if self.drink == 0 else d.pause
            if t - self._phase_t >= wait and abs(rate) < 5.0:
                self._level0 = level
                self._set_phase(t, "tilt")
        elif phase == "tilt":
            quick_to = (self.person.first_guess if self._last_start is None
                        else self._last_start - self.person.guess_margin)
            rate_now = d.approach_rate if self._tilt < quick_to else d.creep_rate
            self._tilt += rate_now * step
            if level - self._level0 >= self.profile.notice and rate >= 0.3 * d.flow:
                self._last_start = self._tilt
                self._set_phase(t, "pour")
        elif phase == "pour":
            poured = level - self._level0
            if poured + max(rate, 0.0) * d.lead >= d.target:
                self._set_phase(t, "return")
            else:
                missing = d.target - poured - max(rate, 0.0) * d.lead
                wanted = min(d.flow, max(d.trickle, d.flow * missing / d.slow_zone))
                turn = d.flow_gain * (wanted - rate)
                turn = max(-d.back_rate, min(d.pour_rate, turn))
                self._tilt += turn * step
        elif phase == "return":
            self._tilt = max(0.0, self._tilt - d.return_rate * step)
            if self._tilt == 0.0 and self._seen_back_at_start(t):
                self.drink += 1
                self._set_phase(t, "done" if self.drink >= self.n_drinks else "rest")
        self._tilt = min(self._tilt, math.radians(100.0))
        rot = TILT_AXIS_HOME * (self._tilt / self.teleoperation.mapping.rotation_scale)
        self._intent = [0.0, 0.0, 0.0] + rot.tolist()

    # -- one tick -----------------------------------------------------------------
    def step(self, t: float, volumes_truth, felt_force, q) -> np.ndarray:
        """One control period: the joint velocities (rad/s) the teleoperation commands.

        Parameters
        ----------
        t : s, sim time of this tick (the stamp of ``q``).
        volumes_truth : (3,) ml, the ``task/volumes`` sample stamped ``t``
            (``[bottle, glass, in flight]``; the person looks at the glass
            only), or None on ticks without one.
        felt_force : (6,) the wrench the device renders on the handle now.
        q : (6,) rad, measured joint positions (the person sees the arm).
        """
        return self._tick(t, volumes_truth, felt_force, q)

    def _engage(self, q) -> None:
        self.teleoperation.engage(q)
        self._q_start = q.copy()

    def _observe(self, t: float, volumes_truth) -> None:
        if volumes_truth is not None:
            v = np.asarray(volumes_truth, dtype=float)
            if v.shape != (3,):
                raise ValueError(f"volumes_truth must be 3 values (ml), got shape {v.shape}")
            self._level_eye.observe(t, v[1:2])


def profile_names() -> list:
    """Names of the operator profiles."""
    return sorted(PROFILES)


# -- closed loop without ROS ------------------------------------------------------

@dataclass
class ExecutionResult:
    """One closed-loop execution (rig + stand-in filter + operator in one process).

    Attributes
    ----------
    drinks_ml : ml that reached the glass per drink (the glass's rise from
        the start of one drink's tilt to the next's, or to the end).
    phases : ``(t, phase, drink)``, t from the execution start.
    q : (T, 6) rad, measured joints per tick; qdot : (T, 6) rad/s commanded;
    wrench : (T, 6) the stand-in filter's compensated wrench (base-aligned axes).
    glass_ml : (T,) ml in the glass per tick.
    spilled_ml, bottle_ml : at the end.
    duration : s of sim time.
    person : the operator's draw.
    """

    drinks_ml: list
    phases: list
    q: np.ndarray
    qdot: np.ndarray
    wrench: np.ndarray
    glass_ml: np.ndarray
    spilled_ml: float
    bottle_ml: float
    duration: float
    person: object


def drink_volumes(phases, glass_ml, dt: float) -> list:
    """ml per drink from the phase log (t from the start) and the glass volume per tick."""
    starts = [t for t, phase, _ in phases if phase == "tilt"]
    ends = starts[1:] + [len(glass_ml) * dt]
    index = lambda t: min(len(glass_ml) - 1, int(round(t / dt)))  # noqa: E731
    return [float(glass_ml[index(b)] - glass_ml[index(a)]) for a, b in zip(starts, ends)]


def run_pouring_execution(rig, operator: PouringOperator, fill_ml: float | None, seed: int, *,
                          time_cap: float = 45.0, command_delay_ticks: int = 2,
                          task_every: int = 10, start_time: float = 0.0) -> ExecutionResult:
    """One execution of ``operator`` on ``rig`` (a :class:`~lfd_nodes.sim.pouring.PouringRig`),
    what the graph does (DESIGN.md §2–3) in one process: the rig at 1 ms, a
    stand-in ``ft_filter`` (static/dynamic compensation of the NOMINAL
    gripper + EMPTY bottle and the default low-pass, on the noise-free raw
    wrench), ``task/volumes`` every ``task_every`` ticks, the command applied
    ``command_delay_ticks`` later. Runs until the operator is ``"done"`` and
    the glass has settled, or ``time_cap``."""
    from lfd_nodes.signal.compensation import ForceCompensator, ToolParameters
    from lfd_nodes.sim.rig import JointCommand

    rig.reset(None if fill_ml is None else {"fill_ml": float(fill_ml)}, seed=seed)
    mass, com, inertia = rig.rigid_payload(rig.nominal_payload)
    compensator = ForceCompensator(ToolParameters(mass=mass, com=com, inertia=inertia), np.zeros(6))
    operator.reset(seed)
    nan = np.full(len(rig.joint_names), np.nan)
    in_flight = collections.deque([rig.hold_command()] * command_delay_ticks)
    qs, qdots, wrenches, glass = [], [], [], []
    done_at = None
    for k in range(int(round(time_cap / rig.dt))):
        frame = rig.read_sensors()
        R, _ = operator.kinematics.sensor_pose(frame.position)
        compensated = compensator.step(rig.true_wrench(), R)
        felt = operator.device.render(compensated)
        volumes = rig.volumes()
        qdot = operator.step(start_time + rig.time, volumes if k % task_every == 0 else None,
                             felt, frame.position)
        in_flight.append(JointCommand(position=nan, velocity=qdot))
        rig.apply_joint_command(in_flight.popleft())
        rig.step()
        qs.append(frame.position)
        qdots.append(qdot)
        wrenches.append(np.array(compensated))      # the compensator reuses its buffer
        glass.append(volumes[1])
        if operator.phase == "done":
            done_at = rig.time if done_at is None else done_at
            if rig.time - done_at > 0.5:
                break
    phases = [(t - start_time, p, i) for t, p, i in operator.phase_log]
    glass = np.array(glass)
    bottle, _, _ = rig.volumes()
    return ExecutionResult(drinks_ml=drink_volumes(phases, glass, rig.dt), phases=phases,
                           q=np.array(qs), qdot=np.array(qdots), wrench=np.array(wrenches),
                           glass_ml=glass,
                           spilled_ml=rig.spilled_ml, bottle_ml=float(bottle),
                           duration=rig.time, person=operator.person)

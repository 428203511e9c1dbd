"""The two people of the collaborative table assembly (thesis §1.4.3, §5.3). Pure Python, no ROS.

Kinesthetic teaching with two people (§1.4.3, Fig. 1.8): the robot holds the
table (upside down, legs screwed in pointing up) through the F/T sensor.

* **Person 1** (D_L, :class:`AssemblyPartner`) first moves the table to a
  pose comfortable for the work, then takes the leg, brings it over its
  thread, inserts it and screws it (pushing down, turning), and lets go.
  Output: a wrench on the table or on the leg (``partner/wrench``, frame
  ``table`` or ``leg``: the wrench acts at that body's origin, in base
  axes).
* **Person 2** (the teacher, :class:`ArmTeacher`) guides the robot through
  its flange (``teacher/wrench``, base axes, at the flange): compliant while
  the table is positioned — the hand follows the flange, its equilibrium
  trailing the flange through a first-order lag, relaxed arm stiffness —
  and firm while a leg is screwed — the equilibrium frozen where the flange
  was when the teacher saw the leg go into its thread (after a reaction
  delay), co-contracted arm stiffness. During demonstrations the arm is in
  gravity-compensation mode: the robot commands no wrench.

In reproduction only person 1 remains (:class:`TablePeople` with
``teacher=False``); the controller takes the teacher's role.

The teacher's arm stiffness (:data:`TEACHER_STIFFNESS`), fixed before any
training, from published human arm endpoint-stiffness measurements (values
as ranges reported in the papers, rounded; the z axis, not measured in
these planar studies, is given the value of the larger planar axis —
CHOICE):

* relaxed posture: Mussa-Ivaldi, Hogan & Bizzi (1985), J. Neurosci.
  5:2732–2743, and Shadmehr & Mussa-Ivaldi's manipulandum data: hand
  stiffness ellipses of a few hundred N/m, major/minor axis ratio about
  2–4. Here diag(150, 300, 300) N/m.
* co-contracted, holding against a push: Burdet et al. (2001), Nature
  414:446–449 (stiffness raised selectively along an unstable direction,
  roughly doubling), Perreault, Kirsch & Crago (2004), Exp. Brain Res.
  157:507–517 (endpoint stiffness grows several-fold with voluntary
  co-contraction/force, to over 1000 N/m). Here diag(700, 900, 1200) N/m.
* damping: endpoint viscosity of tens of N·s/m (Tsuji et al. 1995, Biol.
  Cybern. 72:475–485); here 20 N·s/m relaxed and 40 N·s/m co-contracted
  (the upper end: the simulated hand has no mass of its own).

Each demonstration scales the teacher's stiffness by a per-person factor
(0.85–1.15, :class:`PersonDraw`): what the learner should recover is the
demonstration's true stiffness, written in :attr:`ArmTeacher.true_stiffness`
(for the evaluation; it never reaches a message).

What the people perceive: the scene (:class:`Scene`, from ``task/...`` and
``mocap/leg``: a person watching may see everything there), late by a
perception delay and with visual noise; the teacher feels the flange
directly (the spring is the arm's own, no delay). Human variability
(:class:`PersonDraw`, seeded per demonstration like
:mod:`lfd_nodes.teachers.ball_in_box`): timing (a speed factor, pauses),
the comfortable table pose, push force and turning torque, reaction delays,
motor noise (Ornstein–Uhlenbeck), and the teacher's stiffness factor.

Scenarios (``scenario``): ``"assemble"`` (demonstrations and reproduction),
and the two situations never demonstrated (§5.3.2, Fig. 5.7): ``"centre"``
(the leg pushed and turned at the centre of the table) and ``"tilted"``
(the leg set in its thread but tilted so it cannot be screwed). Both last
a fixed pushing time, then the person gives up.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

PARTNER_PHASES = ("position_table", "bring_leg", "insert", "screw", "release", "done")
TEACHER_PHASES = ("follow", "hold")
SCENARIOS = ("assemble", "centre", "tilted")
G = 9.81

#: Per-phase human arm stiffness of the teacher, N/m, base axes (module notes: sources).
TEACHER_STIFFNESS = {"follow": (150.0, 300.0, 300.0), "hold": (700.0, 900.0, 1200.0)}
#: Endpoint viscosity per phase, N·s/m.
TEACHER_DAMPING = {"follow": 20.0, "hold": 40.0}
#: s, time constant of the relaxed hand's equilibrium trailing the flange while the table is moved.
FOLLOW_LAG_S = 0.25
#: Threads in the table frame (m), as the table's builder knows them (``table_assembly_table.xml``).
THREADS_TABLE = np.array([[0.19, 0.33, 0.0], [-0.19, 0.33, 0.0], [-0.19, -0.33, 0.0], [0.19, -0.33, 0.0]])
#: Where person 1 holds the table (site ``table_grasp``, table frame) and the leg (its top, leg frame), m.
TABLE_GRASP = np.array([0.25, 0.0, -0.011])
LEG_TOP = np.array([0.0, 0.0, 0.40])


@dataclass(frozen=True)
class Scene:
    """What the people know of the scene at one tick (base coordinates, m, s).

    Attributes
    ----------
    t : s, sim time.
    flange : (3,) end-effector (flange) position; flange_vel : (3,) m/s.
    table : (7,) table pose ``[x, y, z, qx, qy, qz, qw]``; table_vel : (3,) m/s.
    leg : (7,) pose of the leg being assembled (frame origin = its screw end, z along it);
        leg_vel : (3,) m/s; leg_w : (3,) rad/s or None.
    threads : (4, 3) thread positions in the TABLE frame (nominal: the table's builder knows
        them, :data:`THREADS_TABLE`).
    leg_index : which leg/thread this episode is about.
    in_thread : the leg is captured by a thread (ground truth).
    progress : screwing progress 0..1 (ground truth).
    leg_mass : kg (nominal).
    """

    t: float
    flange: np.ndarray
    flange_vel: np.ndarray
    table: np.ndarray
    table_vel: np.ndarray
    leg: np.ndarray
    leg_vel: np.ndarray
    threads: np.ndarray
    leg_index: int
    in_thread: bool = False
    progress: float = 0.0
    leg_mass: float = 0.45
    leg_w: object = None


def quat_matrix(q) -> np.ndarray:
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@dataclass(frozen=True)
class Profile:
    """Ranges a person is drawn from (uniform)."""

    speed: tuple = (0.8, 1.25)            # factor on every duration and speed
    table_offset: tuple = (0.10, 0.10, 0.06)  # m, +- comfortable table position about where it starts
    push: tuple = (8.0, 16.0)             # N, peak push down while inserting/screwing (at a corner,
                                          # 0.38 m off the sensor: within the SI-580-20's 20 N·m)
    turn: tuple = (3.0, 4.0)              # N·m, peak turning torque of a stroke about the leg axis
    delay_partner: tuple = (0.12, 0.25)   # s, visual delay of person 1
    delay_teacher: tuple = (0.2, 0.4)     # s, reaction of the teacher to the leg entering the thread
    noise: float = 0.1                    # relative motor noise (of the current force)
    stiffness_factor: tuple = (0.85, 1.15)
    pause: tuple = (0.3, 1.0)             # s, pauses between steps


PROFILES = {"steady": Profile(),
            "quick": Profile(speed=(1.15, 1.5), push=(12.0, 20.0), delay_teacher=(0.15, 0.3)),
            "hesitant": Profile(speed=(0.6, 0.9), push=(6.0, 12.0), pause=(0.8, 1.8),
                                delay_teacher=(0.3, 0.5), noise=0.15)}


@dataclass(frozen=True)
class PersonDraw:
    """One demonstration's draws for both people (the seed fixes all)."""

    speed: float
    table_target: np.ndarray              # (3,) m, offset of the comfortable table position
    push: float
    turn: float
    delay_partner: float
    delay_teacher: float
    noise: float
    stiffness_factor: float
    pauses: tuple
    tilt_axis: float                      # rad, direction of the tilt in the "tilted" scenario

    @classmethod
    def draw(cls, profile: Profile, rng: np.random.Generator) -> "PersonDraw":
        u = lambda r: float(rng.uniform(*r))  # noqa: E731
        off = np.asarray(profile.table_offset)
        return cls(speed=u(profile.speed), table_target=rng.uniform(-off, off),
                   push=u(profile.push), turn=u(profile.turn), delay_partner=u(profile.delay_partner),
                   delay_teacher=u(profile.delay_teacher), noise=profile.noise,
                   stiffness_factor=u(profile.stiffness_factor),
                   pauses=tuple(u(profile.pause) for _ in range(4)),
                   tilt_axis=float(rng.uniform(0, 2 * math.pi)))


class _Noise:
    """Ornstein–Uhlenbeck motor noise, unit variance, time constant ``tau`` s."""

    def __init__(self, rng, dim, tau=0.15, dt=0.001):
        self.rng, self.a = rng, math.exp(-dt / tau)
        self.b = math.sqrt(1 - self.a * self.a)
        self.x = np.zeros(dim)

    def step(self):
        self.x = self.a * self.x + self.b * self.rng.standard_normal(self.x.size)
        return self.x


class _Delayed:
    """A person's view of the scene, late by ``delay`` s (zero-order hold of past scenes)."""

    def __init__(self, delay, dt):
        self.n = max(0, int(round(delay / dt)))
        self.buf = []

    def see(self, scene):
        self.buf.append(scene)
        if len(self.buf) > self.n + 1:
            self.buf.pop(0)
        return self.buf[0]


def _saturate(v, limit):
    n = float(np.linalg.norm(v))
    return v if n <= limit else v * (limit / n)


class ArmTeacher:
    """Person 2: the arm's stiffness and damping at the flange, switched by what they see.

    ``step(scene) -> (3,)`` force on the flange, N (torques zero: the teacher
    does not turn the flange). ``phase`` is ``follow`` or ``hold``.
    """

    def __init__(self, draw: PersonDraw, rng, dt=0.001):
        self.draw, self.dt = draw, dt
        self.noise = _Noise(rng, 3, dt=dt)
        self.phase = "follow"
        self.x_eq = None
        self._seen = _Delayed(draw.delay_teacher, dt)
        self.true_stiffness = {p: np.diag(TEACHER_STIFFNESS[p]) * draw.stiffness_factor
                               for p in TEACHER_PHASES}

    def step(self, scene: Scene) -> np.ndarray:
        x, v = np.asarray(scene.flange, float), np.asarray(scene.flange_vel, float)
        if self.x_eq is None:
            self.x_eq = x.copy()
        seen = self._seen.see(scene)
        screwing = seen.in_thread and seen.progress < 1.0
        if self.phase == "follow" and screwing:
            self.phase = "hold"
            self.x_eq = np.asarray(seen.flange, float).copy()   # where the flange was when seen
        elif self.phase == "hold" and not screwing:
            self.phase = "follow"
        if self.phase == "follow":
            self.x_eq += (x - self.x_eq) * (self.dt / FOLLOW_LAG_S)
        K = self.true_stiffness[self.phase]
        f = K @ (self.x_eq - x) - TEACHER_DAMPING[self.phase] * v
        return f * (1.0 + self.draw.noise * 0.5 * self.noise.step())


class AssemblyPartner:
    """Person 1: table positioning, then one leg (or an unseen situation), §1.4.3.

    ``step(scene) -> (wrench (6,), frame)`` with frame ``"table"`` (about the
    rig's table grasp point) or ``"leg"`` (about the leg's top), base axes.

    The table: pushed at its grasp towards a comfortable POSITION (the rig's
    controller holds the table's orientation, so the person does not turn it).
    The leg: the hand is a spring-damper on the leg's centre of mass (what is
    felt in the hand) and an orientation spring keeping it upright, plus its
    weight; its set-point moves at a bounded speed along waypoints judged by
    eye (late): up beside the table, over the target, down above it.
    """

    KP_TABLE, KD_TABLE, F_TABLE = 200.0, 40.0, 30.0     # N/m, N·s/m, N: pushing a table around
    KP_LEG, KD_LEG, F_LEG = 250.0, 20.0, 25.0            # the hand carrying a leg
    KR_LEG, DR_LEG = 1.0, 0.05                           # N·m/rad, N·m·s/rad: keeping it upright
    LEG_COM = 0.20                                       # m, the leg's centre of mass along its axis
    CLEARANCE = 0.03                                     # m above the target before inserting
    OVER = 0.12                                          # m, height of the tip over the table while carried
    HAND_SPEED = 0.3                                     # m/s, the hand carrying the leg
    GIVE_UP_S = 5.0                                      # s of pushing in an unseen situation
    STROKE_S = 0.9                                       # s, one turning stroke and regrip
    TILT = math.radians(25.0)                            # rad, the "tilted" scenario

    def __init__(self, draw: PersonDraw, rng, *, scenario="assemble", dt=0.001):
        if scenario not in SCENARIOS:
            raise ValueError(f"scenario must be one of {SCENARIOS}, got {scenario!r}")
        self.draw, self.dt, self.scenario = draw, dt, scenario
        self.noise = _Noise(rng, 6, dt=dt)
        self.phase = "position_table"
        self._since = None
        self._settled = 0.0
        self._seen = _Delayed(draw.delay_partner, dt)
        self._target = None
        self._hand = None
        self._waypoints = None

    def _enter(self, phase, t):
        self.phase, self._since = phase, t

    def _leg_goal(self, scene):
        """Where the leg's screw end should go (thread or centre, base coordinates) and its axis."""
        R = quat_matrix(scene.table[3:])
        local = np.zeros(3) if self.scenario == "centre" else np.asarray(scene.threads[scene.leg_index])
        point = np.asarray(scene.table[:3]) + R @ local
        axis = R[:, 2].copy()
        if self.scenario == "tilted":
            a = self.draw.tilt_axis
            tilt = np.array([math.sin(self.TILT) * math.cos(a), math.sin(self.TILT) * math.sin(a),
                             math.cos(self.TILT)])
            axis = R @ tilt
        return point, axis

    def _hold_leg(self, scene, target, axis, extra_force=np.zeros(3), twist=0.0):
        """The hand on the leg (class notes): ``target`` is where the screw end should go."""
        R = quat_matrix(scene.leg[3:])
        a = R[:, 2]
        tip = np.asarray(scene.leg[:3])
        com = tip + self.LEG_COM * a
        v = np.asarray(scene.leg_vel)
        w_leg = np.zeros(3) if scene.leg_w is None else np.asarray(scene.leg_w)
        goal_com = target + self.LEG_COM * axis
        if self._hand is None:
            self._hand = com.copy()
        self._hand = self._hand + _saturate(goal_com - self._hand, self.HAND_SPEED * self.draw.speed * self.dt)
        f = _saturate(self.KP_LEG * (self._hand - com) - self.KD_LEG * v, self.F_LEG)
        f = f + np.array([0.0, 0.0, scene.leg_mass * G]) + extra_force
        # screwing in = turning clockwise seen from above: a moment about -z of the leg
        # damping of the tilting rate only: about its own axis a leg has almost no inertia
        # (~1e-4 kg·m²) and a damper there, on a rate seen at 100 Hz, would be unstable
        w_tilt = w_leg - (w_leg @ a) * a
        m = self.KR_LEG * np.cross(a, axis) - self.DR_LEG * w_tilt - twist * a
        top = tip + R @ LEG_TOP
        return np.concatenate([f, m + np.cross(com - top, f)])   # designed about the COM, applied at the top

    def step(self, scene: Scene):
        t = scene.t
        if self._since is None:
            self._since = t
        seen = self._seen.see(scene)
        d = self.draw
        wait = lambda k: d.pauses[k] / d.speed  # noqa: E731
        if self.phase == "position_table":
            if self._target is None:
                self._target = np.asarray(seen.table[:3]) + d.table_target
            # hands on the table: its motion is felt; its position judged by eye (late)
            err = self._target - np.asarray(seen.table[:3])
            v = np.asarray(scene.table_vel)
            f = _saturate(self.KP_TABLE * d.speed * err - self.KD_TABLE * v, self.F_TABLE * d.speed)
            still = np.linalg.norm(err) < 0.01 and np.linalg.norm(v) < 0.01
            self._settled = self._settled + self.dt if still else 0.0
            if self._settled > wait(0) or t - self._since > 8.0 / d.speed:
                self._enter("bring_leg", t)
            f = f * (1.0 + d.noise * self.noise.step()[:3])
            Rt = quat_matrix(scene.table[3:])
            grasp = np.asarray(scene.table[:3]) + Rt @ TABLE_GRASP
            # a push through the table's centre line, applied at the grasp point
            return np.concatenate([f, np.cross(np.asarray(scene.table[:3]) - grasp, f)]), "table"
        goal, axis = self._leg_goal(seen)
        if self.phase == "bring_leg":
            if self._waypoints is None:
                tip = np.asarray(seen.leg[:3])
                high = goal[2] + self.OVER
                self._waypoints = [np.array([tip[0], tip[1], high]), np.array([goal[0], goal[1], high])]
            above = goal + axis * self.CLEARANCE
            target = self._waypoints[0] if self._waypoints else above
            w = self._hold_leg(scene, target, axis)
            if self._waypoints and np.linalg.norm(np.asarray(seen.leg[:3]) - target) < 0.03:
                self._waypoints.pop(0)
            if not self._waypoints and np.linalg.norm(np.asarray(seen.leg[:3]) - above) < 0.005 \
                    and t - self._since > wait(1):
                self._enter("insert", t)
            return self._noisy(w), "leg"
        # pushing down ALONG THE LEG, as a person pressing a screw does: through the tip, no
        # moment (straight down, on a leg tilted 25 deg, it tipped the leg further against the
        # hand's weak hold of its tilt). The tip's sliding off the thread was the twist ROLLING
        # the tilted rim across the board; the rig's seat in the insert's mouth stops that.
        R_leg = quat_matrix(scene.leg[3:])
        push = -d.push * R_leg[:, 2]
        if self.phase == "insert":
            w = self._hold_leg(scene, goal, axis, extra_force=push)
            if seen.in_thread or t - self._since > 1.0 / d.speed + wait(2):
                self._enter("screw", t)
            return self._noisy(w), "leg"
        if self.phase == "screw":
            k = self._stroke(t - self._since)
            w = self._hold_leg(scene, goal, axis, extra_force=push * k, twist=d.turn * k)
            over = seen.progress >= 0.99 if self.scenario == "assemble" else \
                t - self._since > self.GIVE_UP_S
            if over or t - self._since > 30.0:
                self._enter("release", t)
            return self._noisy(w), "leg"
        if self.phase == "release":
            if t - self._since > wait(3):
                self._enter("done", t)
        return np.zeros(6), "leg"

    def _noisy(self, w):
        return w * (1.0 + self.draw.noise * self.noise.step())

    def _stroke(self, t_in):
        """Screwing by strokes: push and twist rise and fall over each turning stroke (a
        half sine over 70 % of ``STROKE_S``), then a regrip at 15 % of them. The push varies,
        so the displacement of the held table varies with it (what Eq. (5.4)'s WLS needs)."""
        period = self.STROKE_S / self.draw.speed
        s = (t_in % period) / period
        return math.sin(math.pi * s / 0.7) if s < 0.7 else 0.15


@dataclass
class TablePeople:
    """Both people of one episode (or person 1 alone in reproduction: ``teacher=False``).

    ``reset(seed, scenario)`` draws the episode's people; ``step(scene)``
    returns ``(partner_wrench (6,), partner_frame, teacher_wrench (6,) or None)``.
    """

    profile: str = "steady"
    teacher: bool = True
    dt: float = 0.001
    partner: AssemblyPartner = field(init=False, default=None)
    arm_teacher: ArmTeacher = field(init=False, default=None)

    def __post_init__(self):
        if self.profile not in PROFILES:
            raise ValueError(f"profile must be one of {sorted(PROFILES)}, got {self.profile!r}")
        self.reset(0)

    def reset(self, seed: int, scenario: str = "assemble", profile: str | None = None):
        if profile is not None:
            if profile not in PROFILES:
                raise ValueError(f"profile must be one of {sorted(PROFILES)}, got {profile!r}")
            self.profile = profile
        rng = np.random.default_rng([int(seed), 7])
        self.draw = PersonDraw.draw(PROFILES[self.profile], rng)
        self.partner = AssemblyPartner(self.draw, rng, scenario=scenario, dt=self.dt)
        self.arm_teacher = ArmTeacher(self.draw, rng, dt=self.dt) if self.teacher else None
        self._frame = None

    def step(self, scene: Scene):
        w, frame = self.partner.step(scene)
        if self._frame is not None and frame != self._frame:
            # the rig holds one wrench per body until the next one for that body: let go of the
            # old body for one tick (a zero wrench on it) before taking hold of the other
            w, frame = np.zeros(6), self._frame
            self._frame = None
        else:
            self._frame = frame
        tw = None
        if self.arm_teacher is not None:
            tw = np.concatenate([self.arm_teacher.step(scene), np.zeros(3)])
        return w, frame, tw

    @property
    def done(self) -> bool:
        return self.partner.phase == "done"


class SceneTracker:
    """Builds each tick's :class:`Scene` from what the people perceive (the partner node's core).

    Every tick: the joint state (the people see the arm and the table on it: the table pose and
    the flange follow from the NOMINAL kinematics, :mod:`lfd_nodes.sim.lwr_kinematics`). Every
    ``task_every`` ticks: the leg's pose (``task/leg``) and the assembly state (``task/assembly``:
    ``[active leg, thread (-1 none), turns]``). Between leg samples the pose is extrapolated
    with the velocity of the last two samples.

    Parameters
    ----------
    thread_turns : turns to screw a leg home (the rig's ``thread_turns``).
    """

    def __init__(self, thread_turns: float = 3.0, leg_mass: float = 0.45, jacobian_every: int = 10):
        from lfd_nodes.sim import lwr_kinematics as kin

        self.kin = kin
        self.jacobian_every = int(jacobian_every)
        self.thread_turns = float(thread_turns)
        self.leg_mass = leg_mass
        self.reset()

    def reset(self, leg_index: int = 0):
        self.leg_index = int(leg_index)
        self._leg = None                      # (t, pose7)
        self._leg_prev = None
        self._assembly = (float(self.leg_index), -1.0, 0.0)
        self._J = None
        self._ticks = 0

    def leg_sample(self, t: float, pose7):
        pose7 = np.asarray(pose7, dtype=float)
        if pose7.shape != (7,) or not np.all(np.isfinite(pose7)):
            return
        self._leg_prev, self._leg = self._leg, (t, pose7)

    def assembly_sample(self, values):
        v = np.asarray(values, dtype=float)
        if v.shape == (3,) and np.all(np.isfinite(v)):
            self._assembly = tuple(float(x) for x in v)

    def _leg_state(self, t):
        if self._leg is None:
            return None, np.zeros(3), np.zeros(3)
        t1, p1 = self._leg
        if self._leg_prev is None or t1 <= self._leg_prev[0]:
            return p1, np.zeros(3), np.zeros(3)
        t0, p0 = self._leg_prev
        v = (p1[:3] - p0[:3]) / (t1 - t0)
        dR = quat_matrix(p1[3:]) @ quat_matrix(p0[3:]).T
        angle = math.acos(max(-1.0, min(1.0, (np.trace(dR) - 1.0) / 2.0)))
        axis = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]])
        n = np.linalg.norm(axis)
        w = axis / n * angle / (t1 - t0) if n > 1e-12 else np.zeros(3)
        pose = p1.copy()
        pose[:3] += v * min(t - t1, 0.05)
        return pose, v, w

    def scene(self, t: float, q, qd) -> Scene | None:
        """The scene at sim time ``t`` (s) from the joint state; None before the first leg sample.

        One forward-kinematics pass per tick (the flange); the Jacobian is refreshed every
        ``jacobian_every`` ticks (it changes slowly; the velocities use the current ``qd``);
        the table frame follows from the flange by the nominal mount (sensor + post, flipped)."""
        kin = self.kin
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        leg, v_leg, w_leg = self._leg_state(t)
        if leg is None:
            return None
        p_f, R_f = kin.fk(q, "flange")
        if self._ticks % self.jacobian_every == 0 or self._J is None:
            self._J = kin.jacobian(q, "flange")
        self._ticks += 1
        v_f = self._J[:3] @ qd
        w_f = self._J[3:] @ qd
        p_t = p_f + R_f[:, 2] * (kin.SENSOR_HEIGHT + kin.TABLE_POST)
        R_t = R_f @ np.diag([-1.0, 1.0, -1.0])
        v_t = v_f + np.cross(w_f, p_t - p_f)
        table = np.concatenate([p_t, _matrix_quat(R_t)])
        leg_index, thread, turns = self._assembly
        return Scene(t=t, flange=p_f, flange_vel=v_f, table=table, table_vel=v_t,
                     leg=leg, leg_vel=v_leg, leg_w=w_leg, threads=THREADS_TABLE,
                     leg_index=int(leg_index), in_thread=thread >= 0,
                     progress=turns / self.thread_turns, leg_mass=self.leg_mass)


def _matrix_quat(R) -> np.ndarray:
    """ROS-order quaternion ``[qx, qy, qz, qw]`` of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1e-12, 1.0 + R[i, i] - R[j, j] - R[k, k]))
        q = [0.0, 0.0, 0.0, (R[k, j] - R[j, k]) / s]
        q[i] = 0.25 * s
        q[j] = (R[j, i] + R[i, j]) / s
        q[k] = (R[k, i] + R[i, k]) / s
    return np.asarray(q)

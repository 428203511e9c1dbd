"""The person's hand on the haptic handle: one model for every scripted operator.

Both teleoperating people (:class:`~lfd_nodes.teachers.ball_in_box.BallInBoxOperator`,
:class:`~lfd_nodes.teachers.pouring.PouringOperator`) decide an intended
handle pose every decision period; this hand turns that intent into the
pose the handle really takes at every tick (dt = 1 ms):

1. the intent is approached at a bounded rotation rate (``handle_rate``,
   rad/s of handle rotation: a deliberate movement is not instant);
2. the hand follows that plan with the neuromuscular lag (first order,
   ``hand_lag`` s);
3. signal-dependent coloured motor noise is added (Ornstein–Uhlenbeck with
   a 50 ms correlation time; rotation σ = ``motor_noise`` +
   ``motor_noise_gain`` · |rotation|, position σ that over a 0.1 m lever);
4. physiological tremor on the rotation (``tremor`` rad at ``tremor_hz``,
   8–12 Hz, one phase per axis);
5. the rendered wrench pushes the handle away from the hand: the person
   braces against a steady load within ``load_adaptation`` s, and what is
   left drives the handle-plus-hand mass (``hand_mass``) on the arm's
   stiffness (``hand_stiffness``) and damping (``hand_damping_ratio``),
   integrated semi-implicitly — which also keeps the bilateral loop from
   chattering at the tick rate.

The numbers come from the operator's profile (any object with the fields
``hand_lag, motor_noise, motor_noise_gain, tremor, hand_stiffness,
hand_mass, hand_damping_ratio, load_adaptation``); the per-person draws
(``handle_rate``, ``tremor_hz``) are passed to :meth:`Hand.move`. State and
constants are Python floats: the hand runs every tick on six numbers, where
numpy's per-call cost would dominate. Pose vectors are
``[position (3) m, rotation vector (3) rad]``, handle frame of the device.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["Hand", "HAND_FIELDS", "TeleoperatingPerson"]

HAND_FIELDS = ("hand_lag", "motor_noise", "motor_noise_gain", "tremor", "hand_stiffness", "hand_mass",
               "hand_damping_ratio", "load_adaptation")
MOTOR_NOISE_TIME = 0.05   # s, correlation time of the motor noise
NOISE_LEVER = 0.1         # m of handle position noise per rad of rotation noise


class Hand:
    """One person's hand (module docstring): :meth:`reset`, then :meth:`move` every tick.

    Parameters
    ----------
    profile : the operator's profile (the fields of :data:`HAND_FIELDS`).
    dt : s, the tick.
    """

    def __init__(self, profile, dt: float):
        missing = [f for f in HAND_FIELDS if not hasattr(profile, f)]
        if missing:
            raise ValueError(f"a hand needs the profile fields {missing}")
        self.profile = profile
        self.dt = float(dt)
        k_lin, k_rot = profile.hand_stiffness
        m_lin, m_rot = profile.hand_mass
        self._stiffness = [k_lin] * 3 + [k_rot] * 3
        self._mass = [m_lin] * 3 + [m_rot] * 3
        self._damping = [2.0 * profile.hand_damping_ratio * math.sqrt(k * m)
                         for k, m in zip(self._stiffness, self._mass)]
        self._lag_gain = self.dt / (profile.hand_lag + self.dt)
        self._brace_gain = self.dt / (profile.load_adaptation + self.dt)
        self._noise_decay = math.exp(-self.dt / MOTOR_NOISE_TIME)
        self._noise_drive = math.sqrt(1 - self._noise_decay * self._noise_decay)
        self._rng = None

    def reset(self, rng, tremor_phase) -> None:
        """A new person or demonstration: the hand at rest at the handle's centre.

        ``rng`` : numpy Generator of the motor noise (six normals a tick);
        ``tremor_phase`` : three rad, the tremor's phase about each axis.
        """
        phase = [float(v) for v in tremor_phase]
        if len(phase) != 3:
            raise ValueError(f"tremor_phase must be 3 angles, got {len(phase)}")
        self._rng = rng
        self._tremor_phase = phase
        self.plan = [0.0] * 6          # the movement the person has under way
        self.pose = [0.0] * 6          # the hand's pose
        self._motor = [0.0] * 6
        self._push = [0.0] * 6         # handle offset from the hand under the rendered wrench
        self._push_rate = [0.0] * 6
        self._felt_adapted = [0.0] * 6

    def brace(self, felt) -> None:
        """Take the handle already braced against ``felt`` (6,): only later
        changes of the rendered wrench move the hand (a demonstration's first tick)."""
        self._felt_adapted = [float(v) for v in felt]

    def move(self, t: float, intent, handle_rate: float, tremor_hz: float, felt) -> list:
        """The handle pose (6 floats) this tick.

        ``t`` : s (the tremor's time); ``intent`` : (6,) the intended handle
        pose; ``handle_rate`` : rad/s, largest rotation rate of the plan;
        ``tremor_hz`` : Hz; ``felt`` : the wrench the device renders now, 6 Python floats
        (a list: this runs every tick, on floats, not numpy scalars).
        """
        if self._rng is None:
            raise RuntimeError("Hand.move before Hand.reset")
        p, dt = self.profile, self.dt
        # a deliberate movement turns the handle at a bounded rate ...
        step = [i - q for i, q in zip(intent, self.plan)]
        rx, ry, rz = step[3:]
        rot_step = math.sqrt(rx * rx + ry * ry + rz * rz)
        limit = handle_rate * dt
        if rot_step > limit:
            k = limit / rot_step
            step[3:] = [s * k for s in step[3:]]
        plan = self.plan = [q + s for q, s in zip(self.plan, step)]
        # ... and the hand follows the plan with the neuromuscular lag
        a = self._lag_gain
        hand = self.pose = [h + a * (q - h) for h, q in zip(self.pose, plan)]
        # signal-dependent coloured noise
        rot_sigma = [p.motor_noise + p.motor_noise_gain * abs(h) for h in hand[3:]]
        sigma = [NOISE_LEVER * s for s in rot_sigma] + rot_sigma
        b, kb = self._noise_decay, self._noise_drive
        noise = self._rng.standard_normal(6).tolist()
        motor = self._motor = [b * m + kb * s * n for m, s, n in zip(self._motor, sigma, noise)]
        w = 2 * math.pi * tremor_hz * t
        tremor = [p.tremor * math.sin(w + phase) for phase in self._tremor_phase]
        # braced against the steady load; the rest pushes the handle (semi-implicit Euler)
        c = self._brace_gain
        adapted = self._felt_adapted = [fa + c * (f - fa) for f, fa in zip(felt, self._felt_adapted)]
        rate = self._push_rate = [
            v + (((f - fa) - k * x - d * v) / m) * dt for f, fa, k, x, d, v, m in zip(
                felt, adapted, self._stiffness, self._push, self._damping, self._push_rate,
                self._mass)]
        push = self._push = [x + v * dt for x, v in zip(self._push, rate)]
        handle = [h + m + x for h, m, x in zip(hand, motor, push)]
        for i in range(3):
            handle[3 + i] += tremor[i]
        return handle


class TeleoperatingPerson:
    """The tick loop every scripted person at the haptic device shares (:meth:`_tick`).

    Each tick: check the inputs; at the first tick of a demonstration engage
    the teleoperation where the arm is and take the handle braced against the
    rendered wrench; the eyes take in the arm and the task's ground truth;
    every decision period the person updates the intended handle pose
    ``_intent``; the :class:`Hand` moves the handle towards it; the device
    and the teleoperation turn the handle into joint velocities.

    A subclass sets ``device``, ``teleoperation``, ``hand``, ``person`` (with
    ``handle_rate`` and ``tremor_hz``), ``_arm_eye``, ``_decide_every``, and
    on reset ``_ticks = 0`` and ``_intent``; it defines ``_engage(q)``,
    ``_observe(t, truth)`` (``truth`` may be None on ticks without a sample)
    and ``_decide(t)``.
    """

    def _tick(self, t: float, truth, felt_force, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (6,):
            raise ValueError(f"q must have 6 joint angles, got shape {q.shape}")
        felt = np.asarray(felt_force, dtype=float)
        if felt.shape != (6,):
            raise ValueError(f"felt_force must be 6 values, got shape {felt.shape}")
        if self.teleoperation.reference is None:
            self._engage(q)
        felt = felt.tolist()
        if self._ticks == 0:
            self._t0 = float(t)               # episodes start at any sim time
            self.hand.brace(felt)
        self._arm_eye.observe(t, q)
        self._observe(t, truth)
        if self._ticks % self._decide_every == 0:
            self._decide(t)
        self._ticks += 1
        handle = self.hand.move(t, self._intent, self.person.handle_rate, self.person.tremor_hz, felt)
        pos, rot = self.device.move_handle(handle[:3], handle[3:])
        return self.teleoperation.joint_velocity(pos, rot, q)

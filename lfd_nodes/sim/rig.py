"""The rig interface: what the `sim` node needs from a rig, and nothing of ROS.

A rig is MJCF files (``lfd_nodes/sim/models/``) plus one subclass of
:class:`Rig`. The `sim` node owns time and calls, once per physics tick
(dt = 1 ms, DESIGN.md §3)::

    rig.apply_joint_command(cmd)      # when a command is due at this tick
    rig.step()                        # one physics step
    frame = rig.read_sensors()        # what the robot senses, noise included
    truth = rig.ground_truth()        # what a person watching the scene knows
    events = rig.pop_events()         # task events (e.g. ball left the box)

and ``rig.reset(initial_condition, seed)`` at each episode boundary.

Everything the learner or the controller may see goes through
:meth:`Rig.read_sensors`; everything only the teacher and the evaluation may
see goes through :meth:`Rig.ground_truth` (``task/...`` topics).
"""
from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field, fields

import numpy as np


class CommandError(ValueError):
    """A joint command that cannot be applied; the message says why."""


@dataclass(frozen=True)
class JointCommand:
    """A resolved joint command: one entry per rig joint, in rig order.

    ``position[i]`` is a target (rad) where finite; else ``velocity[i]``
    (rad/s) is integrated into the target where finite; joints with both NaN
    are not commanded and keep their current target.
    """

    position: np.ndarray  # (n_joints,), NaN = not commanded
    velocity: np.ndarray  # (n_joints,), NaN = not commanded


def resolve_joint_command(joint_names, names, position, velocity) -> JointCommand:
    """Map a `sensor_msgs/JointState` command onto the rig's joints.

    The rule of DESIGN.md §2 (the ros2_control convention): NaN marks a field
    that is not commanded; finite ``position`` is a target, else finite
    ``velocity`` is integrated into one. Raises :class:`CommandError` for
    unknown names, duplicate names, wrong lengths, infinities, or a command
    that commands nothing.

    Parameters
    ----------
    joint_names : sequence of str, the rig's joints in rig order.
    names : sequence of str, the joints named in the message.
    position, velocity : sequences of float, same length as ``names``
        (``velocity`` may also be empty when every position is finite).
    """
    names = list(names)
    position = np.asarray(position, dtype=float)
    velocity = np.asarray(velocity, dtype=float)
    if not names:
        raise CommandError("joint command names no joint")
    if len(set(names)) != len(names):
        raise CommandError(f"joint command repeats a joint name: {names}")
    if position.shape != (len(names),):
        raise CommandError(
            f"joint command has {len(names)} names but {position.size} positions")
    if velocity.shape != (len(names),):
        raise CommandError(
            f"joint command has {len(names)} names but {velocity.size} velocities")
    if np.isinf(position).any() or np.isinf(velocity).any():
        raise CommandError("joint command contains an infinite value")
    index = {n: i for i, n in enumerate(joint_names)}
    unknown = [n for n in names if n not in index]
    if unknown:
        raise CommandError(f"joint command names unknown joint(s) {unknown}; "
                           f"this rig has {list(joint_names)}")
    pos = np.full(len(joint_names), np.nan)
    vel = np.full(len(joint_names), np.nan)
    for k, n in enumerate(names):
        pos[index[n]] = position[k]
        vel[index[n]] = velocity[k]
    if np.all(np.isnan(pos) & np.isnan(vel)):
        raise CommandError("joint command commands nothing (every position and velocity is NaN)")
    return JointCommand(position=pos, velocity=vel)


@dataclass
class SensorFrame:
    """What the robot's own sensors read at one tick (noise, bias included).

    Attributes
    ----------
    position, velocity, effort : (n_joints,) rad, rad/s, N·m.
    wrench : (6,) [Fx, Fy, Fz, Tx, Ty, Tz] in N and N·m, the wrench the tool
        side exerts on the F/T sensor, expressed in the ``ft_sensor`` frame
        (see :mod:`lfd_nodes.sim.ft_sensor` for the one conversion from
        MuJoCo's convention).
    extra : named sensor readings a rig adds (e.g. mocap poses), each a
        1-D array; published by the sim node under ``mocap/<name>``.
    """

    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    wrench: np.ndarray
    extra: dict = field(default_factory=dict)


class Rig(abc.ABC):
    """One rig: model, physics step, sensors, ground truth, commands.

    Subclasses set :attr:`name`, :attr:`joint_names`, and implement the
    abstract methods. Time is counted in ticks of :attr:`dt` seconds.
    """

    name: str = ""
    joint_names: tuple = ()
    dt: float = 0.001  # s, the 1 kHz physics and control rate (thesis §1.4.1)
    accepts = ("joint_command",)  # command topics this rig accepts
    #: The named readings of :attr:`SensorFrame.extra` and their sizes (3 or 7), even
    #: those that come only on some ticks (the table's 30 Hz mocap): the sim makes their
    #: ``mocap/<name>`` publishers before the run, so subscribers match them before the
    #: first tick (a publisher made at its first sample delayed that sample by a discovery
    #: round, and the controller used the leg pose a few ticks late in a run's first trial).
    extras: dict = {}

    @abc.abstractmethod
    def reset(self, initial_condition=None, seed: int = 0) -> dict:
        """Reset to an initial condition (None: the rig's default, or a seeded
        random one) and reseed every random stream (sensor noise included).
        The physical unit (true payload masses) is not an episode's: a rig
        fixes it at construction (``unit_seed``) and ``seed`` never changes it.

        Returns the initial condition actually used, JSON-serialisable, so it
        can be stored in the demonstration metadata."""

    @abc.abstractmethod
    def apply_joint_command(self, command: JointCommand) -> None:
        """Set the joint targets from a resolved command (held until the next)."""

    @abc.abstractmethod
    def step(self) -> None:
        """Advance the physics by one tick (``dt``)."""

    @abc.abstractmethod
    def read_sensors(self) -> SensorFrame:
        """The sensor readings for the state after the last :meth:`step`."""

    def hold_command(self) -> JointCommand:
        """The safe command: every joint holds its current target (zero velocity)."""
        n = len(self.joint_names)
        return JointCommand(position=np.full(n, np.nan), velocity=np.zeros(n))

    def ground_truth(self) -> dict:
        """Named ground-truth arrays for ``task/<name>``: 3 values → PointStamped
        (m), 7 → PoseStamped ``[x, y, z, qx, qy, qz, qw]`` (m; ROS quaternion
        order), in the world (``mocap``) frame."""
        return {}

    def pop_events(self) -> list:
        """Task events since the last call, each a JSON-serialisable dict with
        at least ``{"event": str}``; published on ``task/events``."""
        return []

    def done(self) -> bool:
        """True when the episode's task is over (e.g. the ball left the box)."""
        return False

    @property
    def time(self) -> float:
        """Simulated time since the last reset, in seconds."""
        return self.ticks * self.dt

    ticks: int = 0


def ticks_for(seconds: float, dt: float) -> int:
    """Whole ticks in ``seconds`` (rounded to the nearest tick)."""
    return int(math.floor(seconds / dt + 0.5))


def check_unit_seed(unit_seed) -> None:
    """Raise ``ValueError`` unless ``unit_seed`` (which physical unit of a rig) is an integer >= 0."""
    if isinstance(unit_seed, bool) or not isinstance(unit_seed, (int, np.integer)) or unit_seed < 0:
        raise ValueError(f"unit_seed must be an integer >= 0, got {unit_seed!r}")


class RigParamsMixin:
    """For a rig's parameter dataclass: :meth:`from_kwargs` rejects unknown keys by name."""

    @classmethod
    def from_kwargs(cls, **params):
        """Build from keyword parameters, rejecting unknown keys by name."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(params) - known)
        if unknown:
            raise ValueError(f"unknown rig parameter(s) {unknown}; known: {sorted(known)}")
        return cls(**params)

"""A scripted teacher on a rig, closed loop, without ROS.

What the graph does for one demonstration (DESIGN.md §2–3), in one process:
the rig steps at 1 ms; a stand-in for the ``ft_filter`` node compensates the
wrench (static model of the NOMINAL payload plus the default low-pass, with
:class:`lfd_nodes.signal.compensation.ForceCompensator`); the ``haptic``
node renders it on the handle and asks the operator for the joint
velocities; the command reaches the rig ``command_delay_ticks`` later. Used
by the tests and by ``bench/bench_teacher_ball_in_box.py``; the graph itself
is the reference, this is its quick double.

The stand-in filter is fed the noise-free raw wrench (no bias to tare); the
operator only ever gets the compensated, filtered wrench, the joint
positions and the ``task/ball`` ground truth, as through the topics.
"""
from __future__ import annotations

import collections
from dataclasses import dataclass

import numpy as np

from lfd_nodes.signal.compensation import ForceCompensator, ToolParameters
from lfd_nodes.sim.rig import JointCommand


@dataclass
class EpisodeResult:
    """One closed-loop demonstration.

    Attributes
    ----------
    duration : s of sim time until the rig was done or the cap.
    events : the rig's task events (e.g. ``["ball_out"]``).
    initial_condition : what the rig's reset used.
    qdot : (T, 6) rad/s, the joint velocities commanded, one row per tick.
    phases : ``(t, phase)`` of the operator's phase log, t from the episode start.
    person : the operator's draw for this demonstration.
    """

    duration: float
    events: list
    initial_condition: dict
    qdot: np.ndarray
    phases: list
    person: object

    @property
    def succeeded(self) -> bool:
        return self.events == ["ball_out"]


def nominal_compensator(rig) -> ForceCompensator:
    """The stand-in ``ft_filter``: the rig's NOMINAL payload as one rigid body,
    static/dynamic compensation and the default low-pass."""
    mass, com, inertia = rig.rigid_payload(rig.nominal_payload)
    return ForceCompensator(ToolParameters(mass=mass, com=com, inertia=inertia), np.zeros(6))


def run_ball_in_box_episode(rig, operator, initial_condition, seed: int, *, time_cap: float = 30.0,
                            command_delay_ticks: int = 2, start_time: float = 0.0) -> EpisodeResult:
    """Run one demonstration of ``operator`` (a
    :class:`~lfd_nodes.teachers.ball_in_box.BallInBoxOperator`) on ``rig`` (a
    :class:`~lfd_nodes.sim.ball_in_box.BallInBoxRig`).

    ``seed`` seeds both the rig and the operator; ``start_time`` is the time
    the operator is given at the episode's first tick: 0, as the haptic node
    gives it (episode time, so an episode rounds alike wherever it falls in a run).
    """
    used = rig.reset(initial_condition, seed=seed)
    compensator = nominal_compensator(rig)
    operator.reset(seed)
    nan = np.full(len(rig.joint_names), np.nan)
    in_flight = collections.deque([rig.hold_command()] * command_delay_ticks)
    qdots = []
    for _ in range(int(round(time_cap / rig.dt))):
        frame = rig.read_sensors()
        R, _ = operator.kinematics.sensor_pose(frame.position)
        felt = operator.device.render(compensator.step(rig.true_wrench(), R))
        qdot = operator.step(start_time + rig.time, rig.ground_truth()["ball"], felt,
                             frame.position)
        in_flight.append(JointCommand(position=nan, velocity=qdot))
        rig.apply_joint_command(in_flight.popleft())
        rig.step()
        qdots.append(qdot)
        if rig.done():
            break
    events = [e["event"] for e in rig.pop_events()]
    return EpisodeResult(duration=rig.time, events=events, initial_condition=used,
                         qdot=np.array(qdots),
                         phases=[(t - start_time, p) for t, p in operator.phase_log],
                         person=operator.person)

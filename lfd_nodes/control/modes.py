"""The policy object of each ``controller`` mode, as plain Python (no ROS).

One factory for the node (:func:`lfd_nodes.nodes.controller.make_policy`
passes its parameters) and for the in-process loops that must run the very
policy the node would build (:mod:`lfd_nodes.eval.pouring_offline`).
"""
from __future__ import annotations

from lfd_nodes.sim.kinematics import ARM_JOINTS

__all__ = ["build_policy"]


def build_policy(mode: str, model, *, control_rate_hz: float, velocity_limits, min_transition: float,
                 seed: int = 0, forward: str | None = None, leg_gate: float | None = None):
    """The policy of ``mode`` (``reset()``, ``update(...)``) on the 6-DoF arm.

    ``model``: the model file (ignored by ``rules`` and ``random``); ``forward``
    overrides a ``gmra_position`` model's header ``gmra.forward_inputs`` (None:
    the header's, as the node does); ``leg_gate`` is the ``impedance`` mode's
    leg-frame gate (:class:`lfd_nodes.control.impedance_policy.PolicyLimits`; None: its default).
    """
    common = dict(control_rate_hz=control_rate_hz, velocity_limits=velocity_limits, joint_names=ARM_JOINTS)
    if mode == "rules":
        from lfd_nodes.control.rules import IfThenRules

        return IfThenRules(**common)
    if mode == "random":
        from lfd_nodes.control.random_policy import RandomStrategy

        return RandomStrategy(seed, **common)
    if mode == "gmra_position":
        from lfd_nodes.control.next_position import NextPositionPolicy
        from lfd_nodes.sim.kinematics import ArmKinematics

        limits = ArmKinematics().joint_limits
        return NextPositionPolicy.from_file(model, min_transition=min_transition,
                                            position_limits=(limits[:, 0], limits[:, 1]), forward=forward,
                                            **common)
    if mode == "impedance":  # the table rig: virtual springs on a PGMM (nodes/controller_impedance.py)
        from lfd_nodes.control.impedance_policy import ImpedancePolicy, PolicyLimits

        limits = PolicyLimits() if leg_gate is None else PolicyLimits(leg_gate=leg_gate)
        return ImpedancePolicy.from_file(model, control_rate_hz=control_rate_hz, limits=limits)
    from lfd_nodes.control.gmra_policy import GMRaPolicy

    return GMRaPolicy.from_file(model, min_transition=min_transition, **common)

"""The independent check of a joint reference against the robot's limits:
velocities from the reference itself, torques from Drake's inverse
dynamics of the plant (not from the TOPP's own path coefficients)."""

from __future__ import annotations

import numpy as np
from pydrake.multibody.tree import MultibodyForces

from kinteach_drake.robot import NUM_JOINTS


def reference_limit_ratios(plant, trajectory, limits) -> dict:
    """The largest |q̇|/q̇_max and |τ|/τ_max over every sample of
    ``trajectory`` (a ``plan.Trajectory``: q rad, q̇ rad/s, q̈ rad/s²).

    τ = M(q)q̈ + C(q, q̇)q̇ − τ_g(q) comes from ``CalcInverseDynamics`` of
    ``plant`` (the FR3 with the tool, finalized) with gravity as the only
    applied force. ``limits`` has ``velocity`` (rad/s, 7) and ``torque``
    (N·m, 7, or None: no torque ratio). Returns {"max_joint_velocity_ratio",
    "max_torque_ratio" (None without a torque limit)}.
    """
    velocity = np.asarray(limits.velocity, dtype=float)
    torque = None if limits.torque is None else np.asarray(limits.torque,
                                                           dtype=float)
    for name, value in (("velocity", velocity), ("torque", torque)):
        if value is not None and (value.shape != (NUM_JOINTS,) or not np.all(
                value > 0)):
            raise ValueError(f"limits: {name} must be 7 values > 0")
    worst_tau = None
    if torque is not None:
        context = plant.CreateDefaultContext()
        forces = MultibodyForces(plant)
        zero = np.zeros(NUM_JOINTS)
        worst_tau = 0.0
        for q, v, a in zip(trajectory.q, trajectory.dq, trajectory.ddq):
            plant.SetPositions(context, q)
            plant.SetVelocities(context, zero)
            forces.SetZero()
            plant.CalcForceElementsContribution(context, forces)  # gravity
            plant.SetVelocities(context, v)
            tau = plant.CalcInverseDynamics(context, a, forces)
            worst_tau = max(worst_tau, float(np.max(np.abs(tau) / torque)))
    return {"max_joint_velocity_ratio": float(np.max(
                np.abs(trajectory.dq) / velocity)),
            "max_torque_ratio": worst_tau}

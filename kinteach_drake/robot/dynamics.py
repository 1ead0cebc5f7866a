"""The FR3's inverse dynamics along a sampled motion: the torques our model
needs, the one definition that the recording's torque-based contact
estimate subtracts and that test logs are generated with."""

from __future__ import annotations

import numpy as np

from kinteach_drake.robot.model import NUM_JOINTS, SharedFr3Plant


def inverse_dynamics(q, v, vdot, *, with_tool: bool = True, plant=None,
                     damping: bool = True) -> np.ndarray:
    """τ = M(q)v̇ + C(q, v)v − τ_g(q) − τ_d(v) at every sample, N·m (N × 7):
    Drake's ``CalcInverseDynamics`` of the shared FR3 plant
    (``SharedFr3Plant(with_tool)``, or the finalized ``plant`` given) with
    its force elements applied — gravity and the joints' viscous damping
    τ_d; with ``damping=False`` gravity only (the rigid-body torque a
    command stream asks for). ``q`` (rad), ``v`` (rad/s) and ``vdot``
    (rad/s²) are N × 7 arrays; at v = v̇ = 0 this is −τ_g(q), the torque
    that holds the arm against gravity."""
    from pydrake.multibody.tree import MultibodyForces

    arrays = []
    for name, value in (("q", q), ("v", v), ("vdot", vdot)):
        value = np.asarray(value, dtype=float)
        if value.ndim != 2 or value.shape[1] != NUM_JOINTS:
            raise ValueError(
                f"{name}: expected an N × {NUM_JOINTS} array, got shape "
                f"{value.shape}")
        if not np.all(np.isfinite(value)):
            raise ValueError(f"{name}: contains NaN or inf")
        arrays.append(value)
    q, v, vdot = arrays
    if not q.shape == v.shape == vdot.shape:
        raise ValueError(
            f"v, vdot: expected the shape of q {q.shape}, got {v.shape} and "
            f"{vdot.shape}")
    if plant is None:
        plant = SharedFr3Plant(with_tool=with_tool)
    context = plant.CreateDefaultContext()
    forces = MultibodyForces(plant)
    out = np.empty_like(q)
    state = np.hstack([q, v])
    # One recursive pass per sample: the force elements (gravity as body
    # forces, the joints' damping as generalized forces) go into the same
    # inverse dynamics (≈ 30 % cheaper than a second pass for τ_g).
    for k in range(q.shape[0]):
        plant.SetPositionsAndVelocities(context, state[k])
        forces.SetZero()
        plant.CalcForceElementsContribution(context, forces)
        out[k] = plant.CalcInverseDynamics(context, vdot[k], forces)
    if not damping:  # F held the damping torque −D·v: τ = rigid + D·v
        out -= joint_damping(plant) * v
    return out


def joint_damping(plant) -> np.ndarray:
    """The joints' viscous damping D of each velocity of ``plant``
    (N·m·s/rad; the damping torque is −D·v)."""
    from pydrake.multibody.plant import MultibodyPlant

    if not isinstance(plant, MultibodyPlant) or not plant.is_finalized():
        raise ValueError("plant: must be a finalized MultibodyPlant")
    damping = np.zeros(plant.num_velocities())
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        start, n = joint.velocity_start(), joint.num_velocities()
        if n:
            damping[start:start + n] = joint.default_damping_vector()
    return damping

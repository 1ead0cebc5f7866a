"""Small kinematic helpers on the FR3 + tool plant: TCP inverse kinematics
and joint velocities for a desired TCP velocity (used to set up
experiments)."""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable

from kinteach_drake.robot.model import (FR3_READY_Q, NUM_JOINTS, Fr3Limits,
                                        GetTcpFrame)


def _vector(value, name: str, size: int, unit: str) -> np.ndarray:
    """``value`` as a finite float vector of ``size``; ValueError naming
    ``name`` otherwise."""
    try:
        vector = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {size} numbers ({unit})") \
            from None
    if vector.shape != (size,) or not np.all(np.isfinite(vector)):
        raise ValueError(f"{name}: expected {size} finite numbers ({unit}), "
                         f"got shape {vector.shape}")
    return vector


def tcp_jacobian(plant, context, frame=None) -> np.ndarray:
    """The 6×7 TCP Jacobian in the paper's order (v_WT; ω_WT), world frame:
    rows m/s and rad/s per rad/s of joint velocity."""
    frame = GetTcpFrame(plant) if frame is None else frame
    W = plant.world_frame()
    J = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV,
                                          frame, np.zeros(3), W, W)
    return np.vstack([J[3:], J[:3]])


def solve_tcp_pose(plant, p_WT, R_WT: RotationMatrix | None = None, *,
                   q_guess=None, tol: float = 1e-10,
                   max_iterations: int = 200) -> np.ndarray:
    """Joint positions (rad) that put the TCP at ``p_WT`` (m) with
    orientation ``R_WT`` (default: tool pointing straight down), by damped
    Newton steps from ``q_guess`` (default: the ready pose) that stay inside
    the joint limits and prefer postures near the guess.

    Raises ValueError when the pose is not reached to ``tol`` (m, rad).
    """
    p_WT = _vector(p_WT, "p_WT", 3, "m")
    if R_WT is None:
        R_WT = RotationMatrix(np.diag([1.0, -1.0, -1.0]))
    elif not isinstance(R_WT, RotationMatrix):
        raise ValueError("R_WT: expected a pydrake RotationMatrix or None")
    q = _vector(FR3_READY_Q if q_guess is None else q_guess, "q_guess",
                NUM_JOINTS, "rad").copy()
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol: must be a tolerance > 0 (m, rad), got {tol!r}")
    if not (isinstance(max_iterations, int) and max_iterations >= 1):
        raise ValueError(f"max_iterations: must be an integer ≥ 1, got "
                         f"{max_iterations!r}")
    q_home = q.copy()
    limits = Fr3Limits.from_plant(plant)
    lower, upper = limits.position_lower + 1e-3, limits.position_upper - 1e-3
    context = plant.CreateDefaultContext()
    frame = GetTcpFrame(plant)
    target = RigidTransform(R_WT, p_WT)
    error_norm = np.inf
    for _ in range(max_iterations):
        plant.SetPositions(context, q)
        X = frame.CalcPoseInWorld(context)
        R_err = target.rotation().multiply(X.rotation().inverse())
        angle_axis = R_err.ToAngleAxis()
        error = np.concatenate([target.translation() - X.translation(),
                                angle_axis.axis() * angle_axis.angle()])
        error_norm = np.linalg.norm(error)
        if error_norm < tol:
            return q
        J = tcp_jacobian(plant, context, frame)
        J_pinv = np.linalg.pinv(J, rcond=1e-6)
        step = J_pinv @ error + (np.eye(7) - J_pinv @ J) @ (
            0.1 * (q_home - q))
        q = np.clip(q + step, lower, upper)
    raise ValueError(
        f"p_WT: the TCP pose {p_WT} could not be reached (error "
        f"{error_norm:.3g}); choose a pose inside the FR3 workspace")


def joint_velocity_for_tcp_velocity(plant, q, v_WT, w_WT=None) -> np.ndarray:
    """q̇ (rad/s) = J⁺(v_WT, ω_WT): the minimum-norm joint velocity giving
    the TCP linear velocity ``v_WT`` (m/s) and angular ``w_WT`` (rad/s,
    default zero)."""
    q = _vector(q, "q", NUM_JOINTS, "rad")
    twist = np.concatenate([_vector(v_WT, "v_WT", 3, "m/s"),
                            np.zeros(3) if w_WT is None
                            else _vector(w_WT, "w_WT", 3, "rad/s")])
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    J = tcp_jacobian(plant, context)
    return np.linalg.pinv(J) @ twist

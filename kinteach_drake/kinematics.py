"""Small kinematic helpers on the FR3 + tool plant: TCP inverse kinematics
and joint velocities for a desired TCP velocity (used to set up
experiments)."""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable

from kinteach_drake.models import FR3_READY_Q, Fr3Limits, GetTcpFrame


def tcp_jacobian(plant, context, frame=None) -> np.ndarray:
    """The 6×7 TCP Jacobian in the paper's order (v_WT; ω_WT), world frame."""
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
    p_WT = np.asarray(p_WT, dtype=float).reshape(3)
    if R_WT is None:
        R_WT = RotationMatrix(np.diag([1.0, -1.0, -1.0]))
    q = np.array(FR3_READY_Q if q_guess is None else q_guess, dtype=float)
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
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, np.asarray(q, dtype=float))
    J = tcp_jacobian(plant, context)
    twist = np.concatenate([np.asarray(v_WT, dtype=float).reshape(3),
                            np.zeros(3) if w_WT is None
                            else np.asarray(w_WT, dtype=float).reshape(3)])
    return np.linalg.pinv(J) @ twist

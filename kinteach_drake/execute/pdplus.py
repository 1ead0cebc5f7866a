"""Joint-space PD+ control (Paden & Panja 1988) of a time-optimal
reference (paper §V-D), with damping matched to the mass matrix."""

from __future__ import annotations

import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import LeafSystem

from kinteach_drake.robot import NUM_JOINTS, Fr3Limits

# Franka's joint-impedance example stiffness, N·m/rad.
DEFAULT_KP = (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0)


def matched_damping(M, sqrt_kp, ratio: float = 1.0) -> np.ndarray:
    """K_d(q) = ζ(M^½ K_p^½ + K_p^½ M^½) (N·m·s/rad, 7×7 SPD): damping of
    the error dynamics M ë + K_d ė + K_p e = 0 matched to the mass matrix
    in the matrix sense (critical for ζ = 1 when K_p ∝ M), the
    factorization design of Albu-Schäffer et al. (2003) in joint space.

    A constant diagonal K_d cannot be right for every posture: where joints
    1 and 3 align (q2 ≈ 0) their difference is a mode of only ≈ 0.02 kg·m²,
    and the diagonal damping of the ready pose (≈ 35–48 N·m·s/rad) makes
    the 1 kHz loop oscillate at the Nyquist frequency (K_d·T/m > 2). Our
    model, like the URDF, has no reflected rotor inertia, which on the real
    FR3 masks this."""
    values, vectors = np.linalg.eigh(M)
    root = (vectors * np.sqrt(np.maximum(values, 0.0))) @ vectors.T
    half = root * sqrt_kp[None, :]
    return ratio * (half + half.T)


def _gains(values, name):
    gains = np.asarray(values, dtype=float)
    if gains.shape != (NUM_JOINTS,) or not np.all(np.isfinite(gains)) or \
            np.any(gains < 0):
        raise ValueError(f"{name}: expected 7 finite gains ≥ 0, got "
                         f"{values!r}")
    return gains


class JointPdPlusController(LeafSystem):
    """PD+ joint control (Paden & Panja 1988) at a fixed rate:

        τ = M(q)q̈_ref + C(q, q̇)q̇_ref + g(q) + K_p(q_ref − q) + K_d(q̇_ref − q̇),

    with K_p diagonal (default: Franka's joint-impedance example stiffness)
    and K_d either the given diagonal or, by default, ``matched_damping``
    (symmetric positive definite in every posture, so the PD+ argument
    holds).

    Ports: input ``fr3.state`` (q, v: 14), input ``reference`` (21: q_ref
    rad, q̇_ref rad/s, q̈_ref rad/s²), output ``fr3.actuation`` (7 N·m, held
    between updates; clipped to the effort limits). C(q, q̇)q̇_ref comes from
    two bias terms, ¼[b(q̇ + q̇_ref) − b(q̇ − q̇_ref)] (Christoffel C).
    """

    def __init__(self, plant: MultibodyPlant, kp=DEFAULT_KP, kd=None, *,
                 period: float = 0.001):
        LeafSystem.__init__(self)
        if not isinstance(plant, MultibodyPlant) or not plant.is_finalized():
            raise ValueError("plant: must be a finalized MultibodyPlant")
        kp = _gains(kp, "kp")
        kd = None if kd is None else _gains(kd, "kd")
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period: must be > 0 s, got {period!r}")
        self.kp, self.kd = kp, kd
        self._sqrt_kp = np.sqrt(kp)
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self._effort = Fr3Limits.from_plant(plant).effort
        self._state = self.DeclareVectorInputPort("fr3.state", 2 * NUM_JOINTS)
        self._reference = self.DeclareVectorInputPort("reference",
                                                      3 * NUM_JOINTS)
        self._tau = self.DeclareDiscreteState(NUM_JOINTS)
        self.DeclareStateOutputPort("fr3.actuation", self._tau)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _update(self, context, discrete_state):
        x = self._state.Eval(context)
        reference = self._reference.Eval(context)
        q, v = x[:NUM_JOINTS], x[NUM_JOINTS:]
        q_ref, v_ref, a_ref = (reference[:7], reference[7:14],
                               reference[14:])
        plant, ctx = self._plant, self._context
        plant.SetPositions(ctx, q)
        M = plant.CalcMassMatrix(ctx)
        g = -plant.CalcGravityGeneralizedForces(ctx)
        plant.SetVelocities(ctx, v + v_ref)
        b1 = plant.CalcBiasTerm(ctx)
        plant.SetVelocities(ctx, v - v_ref)
        b2 = plant.CalcBiasTerm(ctx)
        tau = M @ a_ref + 0.25 * (b1 - b2) + g + self.kp * (q_ref - q) \
            + (self.kd * (v_ref - v) if self.kd is not None else
               matched_damping(M, self._sqrt_kp) @ (v_ref - v))
        discrete_state.set_value(self._tau, np.minimum(
            np.maximum(tau, -self._effort), self._effort))

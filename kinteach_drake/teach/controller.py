"""Controllers: the impact-aware Cartesian compliance law for teaching
(paper §III-B, §IV-B–D, eq. 3) and its baselines.

Task-space quantities use the paper's order, translation first:
ẋ = J q̇ = (v_WT, ω_WT) with J the 6×7 Jacobian of the TCP frame T of the
wiping tool, measured and expressed in the world frame W. (Inside the 1 kHz
update the law works in Drake's spatial order (ω_WT, v_WT), a permutation
eq. 3 does not depend on.)
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.common.containers import namedview
from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import LeafSystem
from scipy.linalg import lapack

from kinteach_drake.robot import (NUM_JOINTS, Fr3Limits, GetTcpFrame,
                                  MakeWeldMergedPlant, is_real, joint_damping)
from kinteach_drake.teach.damping import (PROFILES, ForceProfile,
                                          closed_loop_damping)
from kinteach_drake.teach.surfaces import SCENE_QUERIES, SceneQuery, Surface

METHODS = ("free", "constant", "potential_field", "state_dependent")
INERTIA_MODELS = ("paper", "constrained")
# The fields of ImpactAwareParams a context may change without a new
# controller (``ImpactAwareComplianceController.SetParams``): the surface
# term's. The others shape the system (ports, events, held directions).
PER_CONTEXT_PARAMS = ("surfaces", "profile", "p_ths", "v_ths", "eps",
                      "d_max", "constant_damping", "potential_gain",
                      "potential_force_max")

# Layout of the diagnostics vector held in discrete state.
DIAGNOSTICS = ("zeta", "zeta_dot", "d_star", "f_imp", "rho", "fault",
               "saturated", "n_x", "n_y", "n_z")
# The diagnostics vector (or a logged row of it) by name:
# Diagnostics(values).f_imp.
Diagnostics = namedview("Diagnostics", DIAGNOSTICS)
_DIAG = {name: i for i, name in enumerate(DIAGNOSTICS)}
# The entries a surface fills (ζ, ζ̇, d*, f_IMP, ϱ: contiguous, in order).
_SURFACE_DIAG = slice(_DIAG["zeta"], _DIAG["rho"] + 1)
# The nearest surface's normal n (world; NaN while no surface is known).
_NORMAL_DIAG = slice(_DIAG["n_x"], _DIAG["n_z"] + 1)
TCP_STATE_SIZE = 18  # p_WT (3), v_WT (3), ω_WT (3), R_WT row-major (9)
_NO_SURFACE = [math.inf] + [0.0] * (_DIAG["n_x"] - 1) + [math.nan] * 3
# Several surfaces within p_ths are stacked (their normals braked together
# through the k×k constrained inertia) when each normal is at least this
# far (sin 30°) from the span of the nearer stacked ones; a normal closer
# to it is nearly redundant and would make the k×k problem ill-posed.
STACK_INDEPENDENCE = 0.5
# Held world axes that are not orthogonal to the normals N: while the free
# axes reach every normal — the smallest singular value σ of N's rows on
# the free axes (k ≤ their number) at least HOLD_AS_IS[1] — the virtual
# constraints hold the held axes as they are, so that braking moves the
# TCP along the free axes only and leaves the holds' springs unloaded; at
# σ ≤ HOLD_AS_IS[0] (a normal nearly within the held span, which an
# approach then has to push through the holds) they hold the held axes
# projected off span N, so that n itself stays free; a smooth step in σ
# blends the two in between (see ``_stack_inertia``).
HOLD_AS_IS = (0.2, 0.4)
# Drake's spatial vectors are (rotation, translation); the paper's task
# vectors are (translation, rotation).
_PAPER_ORDER = np.array([3, 4, 5, 0, 1, 2])


@dataclasses.dataclass(frozen=True)
class ImpactAwareParams:
    """Parameters of :class:`ImpactAwareComplianceController`.

    Attributes:
        method: the damping term near the surface — ``"state_dependent"``
            (ours, eq. 13: d* from ``closed_loop_damping``),
            ``"constant"`` (d* = constant_damping, same activation),
            ``"potential_field"`` (Khatib-style repulsive force, no damping),
            ``"free"`` (gravity compensation only, no surface term).
        profile: force profile h (a ``ForceProfile`` or a key of
            ``PROFILES``); h5 is the paper's choice.
        surfaces: the surfaces to protect (``surfaces.Surface``), world
            frame: analytic ones (``Hyperplane``) and ``SceneSurface``s,
            geometries of the scene read through SceneGraph.
        p_ths: distance threshold, m (> 0); the law acts for ζ ≤ p_ths.
        v_ths: speed threshold, m/s (< 0); target approach speed at contact,
            and the law acts only while ζ̇ < v_ths.
        eps: distance safeguard ζ ← max(eps, ζ), m.
        d_max: upper clip of d*, N·s/m (None: no clip). The default keeps
            d*·T/ϱ < 1 at the 1 kHz rate for ϱ ≥ 1 kg.
        constant_damping: d for ``method="constant"``, N·s/m.
        potential_gain: η of the potential field F = η(1/ζ − 1/p_ths)/ζ², N·m².
        potential_force_max: cap of the potential-field force, N.
        inertia: effective inertia along n: ``"paper"`` (eq. 11, other task
            directions free), ``"constrained"`` (Schur complement with the
            directions the virtual stiffness holds), or None: constrained
            whenever the law holds directions, else paper.
        translational_stiffness: K of the held world axes x, y, z, N/m
            (0 = free). Default: translation free.
        rotational_stiffness: K holding the tool orientation, N·m/rad
            (0 = free).
        damping_ratio: damping ratio of the held directions; D is matched
            to the task inertia in the matrix sense (see ``_HeldDirections``).
        null_space_damping: joint damping projected into the null space,
            N·m·s/rad.
        null_space_stiffness: joint stiffness toward the initial posture,
            projected into the null space, N·m/rad.
        torque_rate_limit: |Δτ|/T bound on the commanded torque, N·m/s
            (None: no limit; the FR3 allows 1000 N·m/s).
        period: control period T, s (1 kHz like the FR3's loop).
        normal_decoupling: beyond the paper, for ``state_dependent``
            (default on): make the normal channel the exact 1-D system of
            the damping analysis, ϱ ζ̈ = −d*ζ̇ (eq. 7 with η = ϱ). While the
            TCP approaches within p_ths, the modelled accelerations along n
            that the rest of eq. 3 produces — the task-space Coriolis
            coupling Γẋ, the springs and dampers of the held directions,
            the model's joint damping — are cancelled where they push
            toward the surface (never where they push away: the term only
            adds force along +n, so it only dissipates; for a surface on a
            moving body both ways, so that the relative approach is the
            1-D system: see ``_decoupled``), blended in by a
            smooth step over the first tenth of the region and by the
            approach speed up to |v_ths|. Without it a persistent push of a
            few tenths of a newton along −n, which motion off the normal
            with free translation readily produces, raises the touch-down
            speed to several |v_ths| (the safety campaign). Costs one more
            bias evaluation per update while it acts.
        hold_reaction: beyond the paper, with the constrained inertia
            (default on): apply F_IMP together with the reaction that rigid
            virtual constraints on the held directions would add to it (a
            wrench in the held directions only), so that F_IMP accelerates
            no held direction and ϱ_S is exactly the inertia it meets. The
            paper's pure force (False) deflects the compliant hold, whose
            spring then pushes the TCP on toward the surface. Normal
            decoupling with the constrained inertia needs it.
        scene_query: how ``SceneSurface``s are queried (``SCENE_QUERIES``):
            ``"private"`` (copies of the marked geometries, default; the
            cheaper) or ``"shared"`` (the teaching scene's SceneGraph query
            port); see ``surfaces.SceneQuery``.
        For eq. 3 and eq. 13 exactly as in the paper, set
        ``normal_decoupling=False, hold_reaction=False`` (Experiment A does).

    With several surfaces within p_ths, the default law (state-dependent,
    normal decoupling) brakes their normals together: each normal follows
    its own 1-D analysis, through the k×k constrained inertia of the
    stacked normals (``constrained_inertia``; see the README). With one it
    is the law above, exactly.
    """

    method: str = "state_dependent"
    profile: ForceProfile | str = "h5"
    surfaces: tuple[Surface, ...] = ()
    p_ths: float = 0.15
    v_ths: float = -0.002
    eps: float = 1e-4
    d_max: float | None = 1000.0
    constant_damping: float = 60.0
    potential_gain: float = 1e-3
    potential_force_max: float = 30.0
    inertia: str | None = None
    translational_stiffness: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotational_stiffness: float = 10.0
    damping_ratio: float = 1.0
    null_space_damping: float = 8.94
    null_space_stiffness: float = 20.0
    torque_rate_limit: float | None = None
    period: float = 0.001
    normal_decoupling: bool = True
    hold_reaction: bool = True
    scene_query: str = "private"

    def validated(self) -> "ImpactAwareParams":
        """Checks every field; returns a copy with the profile resolved and
        the surfaces as a tuple. Raises ValueError naming the field."""
        if self.method not in METHODS:
            raise ValueError(
                f"method: must be one of {METHODS}, got {self.method!r}")
        profile = self.profile
        if isinstance(profile, str):
            if profile not in PROFILES:
                raise ValueError(
                    f"profile: unknown name {profile!r}; choose one of "
                    f"{sorted(PROFILES)}")
            profile = PROFILES[profile]
        elif not isinstance(profile, ForceProfile):
            raise ValueError(
                "profile: must be a ForceProfile or a name in "
                f"PROFILES, got {type(profile).__name__}")
        surfaces = self.surfaces
        if isinstance(surfaces, Surface):
            surfaces = (surfaces,)
        if surfaces is None or isinstance(surfaces, (str, bytes)) or \
                not hasattr(surfaces, "__iter__"):
            raise ValueError(
                "surfaces: must be a Surface or a sequence of them (use () "
                f"for none), got {surfaces!r}")
        surfaces = tuple(surfaces)
        if not all(isinstance(s, Surface) for s in surfaces):
            raise ValueError(
                "surfaces: each must be a kinteach_drake.surfaces.Surface "
                "(e.g. Hyperplane)")

        def positive(name, allow_zero=False, allow_none=False):
            value = getattr(self, name)
            if value is None and allow_none:
                return
            ok = is_real(value) and math.isfinite(value) and (
                value >= 0 if allow_zero else value > 0)
            if not ok:
                bound = "≥ 0" if allow_zero else "> 0"
                raise ValueError(f"{name}: must be finite and {bound}, got "
                                 f"{value!r}")

        positive("p_ths")
        if not (is_real(self.v_ths) and
                math.isfinite(self.v_ths) and self.v_ths < 0):
            raise ValueError(
                f"v_ths: must be a negative speed (approach), got "
                f"{self.v_ths!r}; e.g. -0.002 m/s")
        positive("eps")
        if self.method == "state_dependent" and not self.eps < self.p_ths:
            # eq. 10 needs ε ≤ ζ_s ≤ p_ths; closed_loop_damping would
            # otherwise reject every update once the simulation runs.
            raise ValueError(
                f"eps: the safeguard distance must be below p_ths "
                f"({self.p_ths!r} m), got {self.eps!r}")
        positive("d_max", allow_none=True)
        positive("constant_damping", allow_zero=True)
        positive("potential_gain", allow_zero=True)
        positive("potential_force_max")
        positive("rotational_stiffness", allow_zero=True)
        positive("damping_ratio", allow_zero=True)
        positive("null_space_damping", allow_zero=True)
        positive("null_space_stiffness", allow_zero=True)
        positive("torque_rate_limit", allow_none=True)
        positive("period")
        stiffness = np.asarray(self.translational_stiffness, dtype=float)
        if stiffness.shape != (3,) or not np.all(np.isfinite(stiffness)) \
                or np.any(stiffness < 0):
            raise ValueError(
                "translational_stiffness: must be 3 finite values ≥ 0 (N/m, "
                f"world x, y, z), got {self.translational_stiffness!r}")
        if self.inertia is not None and self.inertia not in INERTIA_MODELS:
            raise ValueError(
                f"inertia: must be one of {INERTIA_MODELS} or None, got "
                f"{self.inertia!r}")
        if not isinstance(self.normal_decoupling, bool):
            raise ValueError("normal_decoupling: must be True or False")
        if not isinstance(self.hold_reaction, bool):
            raise ValueError("hold_reaction: must be True or False")
        if self.scene_query not in SCENE_QUERIES:
            raise ValueError(
                f"scene_query: must be one of {SCENE_QUERIES}, got "
                f"{self.scene_query!r}")
        if (self.normal_decoupling and not self.hold_reaction
                and self.method == "state_dependent"
                and (self.inertia == "constrained"
                     or (self.inertia is None and _HeldDirections(self).any))):
            raise ValueError(
                "hold_reaction: normal decoupling with the constrained "
                "inertia needs hold_reaction=True (the decoupling would "
                "cancel the hold's reaction that ϱ_S counts on); or use "
                "inertia='paper'")
        scalars = {name: float(getattr(self, name)) for name in (
            "p_ths", "v_ths", "eps", "constant_damping", "potential_gain",
            "potential_force_max", "rotational_stiffness", "damping_ratio",
            "null_space_damping", "null_space_stiffness", "period")}
        for name in ("d_max", "torque_rate_limit"):
            if getattr(self, name) is not None:
                scalars[name] = float(getattr(self, name))
        return dataclasses.replace(
            self, profile=profile, surfaces=surfaces,
            translational_stiffness=tuple(float(k) for k in stiffness),
            **scalars)


class _HeldDirections:
    """The task directions the virtual stiffness K holds (K > 0), with the
    matching damping D.

    D follows the factorization design of Albu-Schäffer et al. (2003), per
    block (translation, rotation): D_b = ζ(Λ_b^½ K_b^½ + K_b^½ Λ_b^½), which
    is critical damping in the matrix sense (2ζ√k·Λ_b^½ for K_b = k·I). Λ_b
    is the inertia the block feels while the other directions move freely,
    (Λ⁻¹)_bb⁻¹; it is the smaller choice, so D·T/Λ stays below the discrete
    stability limit. A scalar D would diverge at 1 kHz about the tool axis
    (inertia ≈ 1.5e-4 kg·m²).
    """

    def __init__(self, params: ImpactAwareParams):
        k_t = np.asarray(params.translational_stiffness)
        self.trans_axes = [int(i) for i in np.flatnonzero(k_t > 0)]
        self.k_trans = [float(k_t[i]) for i in self.trans_axes]
        self.sqrt_k_trans = [math.sqrt(k) for k in self.k_trans]
        self.k_rot = float(params.rotational_stiffness)
        self.ratio = float(params.damping_ratio)
        self._rot_gain = 2 * self.ratio * math.sqrt(self.k_rot)
        # K_b = k·I: D_b·y = 2ζ√k·Λ_b^½·y, one product instead of two.
        self._isotropic = len(set(self.k_trans)) == 1
        self._trans_gain = (2 * self.ratio * self.sqrt_k_trans[0]
                            if self._isotropic else None)
        # Drake task indices of the held translations, and (index, world
        # axis, k, √k) of each.
        self._trans_index = [3 + i for i in self.trans_axes]
        self._trans = list(zip(self._trans_index, self.trans_axes,
                               self.k_trans, self.sqrt_k_trans))
        # S in the paper's task order (translation first), as
        # effective_inertia takes it.
        columns = [np.eye(6)[:, i] for i in self.trans_axes]
        if self.k_rot > 0:
            columns += [np.eye(6)[:, 3 + i] for i in range(3)]
        self.S = np.array(columns).T.reshape(6, len(columns))
        self.any = self.S.shape[1] > 0

    def force(self, L, xd, X, hold):
        """−D·ẋ − K·x̃ (6 floats, N·m then N, in Drake's task order (ω; v))
        for Λ⁻¹ ``L`` (6×6) and TCP velocity ``xd`` (ω_WT rad/s, v_WT m/s),
        both in Drake's order, the TCP pose ``X`` = [R_WT | p_WT] (3×4, m),
        toward the held pose ``hold`` = (p (3), R row-major (9)). All nested
        lists of floats: numpy's per-call overhead dominates at this size
        (and a list comprehension costs ~0.4 µs: plain loops here)."""
        F = [0.0] * 6
        if self._trans:
            A, y = _sub_block(L, xd, self._trans_index)
            # D·y = ζ(Λ_b^½ K^½ + K^½ Λ_b^½)·y with Λ_b^½ = (Λ⁻¹)_bb^-½.
            if self._isotropic:
                Dy = _inverse_sqrt_times(A, y)
                gain = self._trans_gain
                a = 0
                for i, axis, k, _ in self._trans:
                    F[i] = -gain * Dy[a] - k * (X[axis][3] - hold[axis])
                    a += 1
            else:
                y_k = y[:]
                a = 0
                for *_, root_k in self._trans:
                    y_k[a] *= root_k
                    a += 1
                first = _inverse_sqrt_times(A, y_k)  # Λ_b^½ K^½ y
                second = _inverse_sqrt_times(A, y)   # Λ_b^½ y
                ratio = self.ratio
                a = 0
                for i, axis, k, root_k in self._trans:
                    F[i] = -ratio * (first[a] + root_k * second[a]) \
                        - k * (X[axis][3] - hold[axis])
                    a += 1
        if self.k_rot > 0:
            w = _inverse_sqrt_times([L[0][:3], L[1][:3], L[2][:3]], xd[:3])
            ex, ey, ez = _rotation_error(X, hold[3:12])
            gain, k = self._rot_gain, self.k_rot
            F[0] = -gain * w[0] - k * ex
            F[1] = -gain * w[1] - k * ey
            F[2] = -gain * w[2] - k * ez
        return F


def _sub_block(L, xd, index):
    """(L_bb, xd_b) for 1–3 indices b, as nested lists."""
    if len(index) == 2:
        i, j = index
        Li, Lj = L[i], L[j]
        return [[Li[i], Li[j]], [Lj[i], Lj[j]]], [xd[i], xd[j]]
    if len(index) == 1:
        i, = index
        return [[L[i][i]]], [xd[i]]
    i, j, k = index
    Li, Lj, Lk = L[i], L[j], L[k]
    return ([[Li[i], Li[j], Li[k]], [Lj[i], Lj[j], Lj[k]],
             [Lk[i], Lk[j], Lk[k]]], [xd[i], xd[j], xd[k]])


_TWO_PI_3 = 2.0 * math.pi / 3.0


def _inverse_sqrt_times(A, y):
    """A^-½·y for a symmetric positive definite A of size 1, 2 or 3 (nested
    lists of floats), in closed form: the controller's hot path (numpy's
    eigh costs ~10 µs per call; this, 0.5–1.5 µs).

    A^-½ is a polynomial in A, k0·I + k1·A + k2·A². For size 3 the
    eigenvalues come from Smith (1961) (inline: a call costs as much as the
    arithmetic), U = A^½ from Franca's (1989) formula in the invariants
    I1, I2, I3 of U, and U⁻¹ = (A − I1·U + I2·I)/I3 by Cayley–Hamilton;
    size 2 uses U = (A + r·I)/s with r = √det A, s = √(tr A + 2r), and
    U⁻¹ = (tr U·I − U)/r.
    """
    m = len(y)
    if m == 1:
        return [y[0] / math.sqrt(A[0][0])]
    if m == 2:
        (a00, a01), (_, a11) = A
        y0, y1 = y
        trace = a00 + a11
        r = math.sqrt(max(a00 * a11 - a01 * a01, 1e-300))
        sr = math.sqrt(trace + 2 * r) * r
        k0, k1 = (trace + r) / sr, -1.0 / sr
        return [k0 * y0 + k1 * (a00 * y0 + a01 * y1),
                k0 * y1 + k1 * (a01 * y0 + a11 * y1)]
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = A
    y0, y1, y2 = y
    # Eigenvalues l1 ≥ l2 ≥ l3 (Smith 1961).
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p2 = (b00 * b00 + b11 * b11 + b22 * b22
          + 2.0 * (a01 * a01 + a02 * a02 + a12 * a12))
    if p2 <= 1e-30 * q * q:
        l1 = l2 = l3 = q
    else:
        p = math.sqrt(p2 / 6.0)
        half_det = 0.5 * (b00 * (b11 * b22 - a12 * a12)
                          - a01 * (a01 * b22 - a12 * a02)
                          + a02 * (a01 * a12 - b11 * a02)) / (p * p * p)
        phi = math.acos(1.0 if half_det > 1.0 else
                        -1.0 if half_det < -1.0 else half_det) / 3.0
        l1 = q + 2.0 * p * math.cos(phi)
        l3 = q + 2.0 * p * math.cos(phi + _TWO_PI_3)
        l2 = 3.0 * q - l1 - l3
    s1 = math.sqrt(l1 if l1 > 1e-300 else 1e-300)
    s2 = math.sqrt(l2 if l2 > 1e-300 else 1e-300)
    s3 = math.sqrt(l3 if l3 > 1e-300 else 1e-300)
    I1, I2, I3 = s1 + s2 + s3, s1 * s2 + s1 * s3 + s2 * s3, s1 * s2 * s3
    d = I1 * I2 - I3
    c0, c1, c2 = I1 * I3 / d, (I1 * I1 - I2) / d, -1.0 / d
    k0, k1, k2 = (I2 - I1 * c0) / I3, (1.0 - I1 * c1) / I3, -I1 * c2 / I3
    z0 = a00 * y0 + a01 * y1 + a02 * y2  # A·y
    z1 = a01 * y0 + a11 * y1 + a12 * y2
    z2 = a02 * y0 + a12 * y1 + a22 * y2
    return [k0 * y0 + k1 * z0 + k2 * (a00 * z0 + a01 * z1 + a02 * z2),
            k0 * y1 + k1 * z1 + k2 * (a01 * z0 + a11 * z1 + a12 * z2),
            k0 * y2 + k1 * z2 + k2 * (a02 * z0 + a12 * z1 + a22 * z2)]


def _rotation_error(X, R_d):
    """θ·k (rad, world frame) of R·R_dᵀ for X = [R | p] (3 rows of 4
    floats) and R_d (9 floats, row-major): the rotation from the held to the
    current orientation, as an axis-angle vector (θ < π)."""
    (r00, r01, r02, _), (r10, r11, r12, _), (r20, r21, r22, _) = X
    d00, d01, d02, d10, d11, d12, d20, d21, d22 = R_d
    # E = R·R_dᵀ; only its trace and skew part are needed.
    e01 = r00 * d10 + r01 * d11 + r02 * d12
    e02 = r00 * d20 + r01 * d21 + r02 * d22
    e10 = r10 * d00 + r11 * d01 + r12 * d02
    e12 = r10 * d20 + r11 * d21 + r12 * d22
    e20 = r20 * d00 + r21 * d01 + r22 * d02
    e21 = r20 * d10 + r21 * d11 + r22 * d12
    trace = (r00 * d00 + r01 * d01 + r02 * d02 + r10 * d10 + r11 * d11
             + r12 * d12 + r20 * d20 + r21 * d21 + r22 * d22)
    sx, sy, sz = 0.5 * (e21 - e12), 0.5 * (e02 - e20), 0.5 * (e10 - e01)
    sin_theta = math.sqrt(sx * sx + sy * sy + sz * sz)
    cos_theta = 0.5 * (trace - 1.0)
    if sin_theta < 1e-12:
        return sx, sy, sz
    scale = math.atan2(sin_theta, cos_theta) / sin_theta
    return scale * sx, scale * sy, scale * sz


_EYE6 = np.eye(6)
_CACHED_NORMALS = 64  # ϱ products kept per controller (one per normal)
_HALF6 = np.full(6, 0.5)
# tcp_state = (p_WT, v_WT, ω_WT, R_WT row-major) gathered from
# (X_WT = [R_WT | p_WT] flattened column by column, ẋ = (ω_WT, v_WT)).
_TCP_ORDER = np.array([9, 10, 11, 15, 16, 17, 12, 13, 14,
                       0, 3, 6, 1, 4, 7, 2, 5, 8])
_KV = JacobianWrtVariable.kV
_dposv = lapack.dposv


# Near a kinematic singularity JM⁻¹Jᵀ loses rank and Λ = (JM⁻¹Jᵀ)⁻¹ grows
# without bound. When a Cholesky pivot of JM⁻¹Jᵀ falls below √μ (or the
# factorization fails), Λ is computed as (JM⁻¹Jᵀ + μI)⁻¹ instead: a damped
# inverse that caps the task inertia at about 1/μ = 1e4 kg (kg·m²). Away
# from singularities the FR3's pivots are ≥ 0.1, so the law is unchanged.
TASK_INERTIA_DAMPING = 1e-4


def _task_inertia_solve(Lambda_inv, rhs):
    """Λ·rhs with Λ = (JM⁻¹Jᵀ)⁻¹, damped near singularities; returns
    (solution, damped)."""
    factor, X, info = _dposv(Lambda_inv, rhs)
    if info == 0 and \
            min(factor.diagonal().tolist()) ** 2 >= TASK_INERTIA_DAMPING:
        return X, False
    damped = Lambda_inv + TASK_INERTIA_DAMPING * _EYE6
    return _spd_solve(damped, rhs, "JM⁻¹Jᵀ + μI"), True


def _spd_solve(A, B, what):
    """A⁻¹B for symmetric positive definite A by LAPACK's dposv (≈ 1.5 µs;
    numpy.linalg.solve costs several times more per call at this size)."""
    _, X, info = _dposv(A, B)
    if info != 0:
        raise ValueError(f"{what} is not positive definite (LAPACK info "
                         f"{info}); the configuration is singular")
    return X


def _free_basis(S, n):
    """An orthonormal basis Q (6×q) of the task directions that are neither
    (n, 0) nor held (span S): the directions left free besides n."""
    n6 = np.concatenate([n, np.zeros(3)])
    taken = np.column_stack([n6, S])
    u, sigma, _ = np.linalg.svd(taken, full_matrices=True)
    rank = int(np.sum(sigma > 1e-9))
    return u[:, rank:]


def effective_inertia(Lambda_inv, n, S=None) -> float:
    """Effective inertia ϱ (kg) along the unit translational direction n.

    Without ``S`` it is eq. 11, ϱ = [(n,0)ᵀ Λ⁻¹ (n,0)]⁻¹: the inertia felt
    along n when every other task direction is free. With held directions
    ``S`` (6×m, orthonormal columns; (n, 0) not in their span; the paper's
    S is orthogonal to it) it is the Schur complement
    ϱ_S = [nᵀΛ⁻¹n − nᵀΛ⁻¹S (SᵀΛ⁻¹S)⁻¹ SᵀΛ⁻¹n]⁻¹, the inertia felt along n
    while the virtual constraints hold S (= Λ_nn when all five other
    directions are held). Task order (v; ω), as in the paper.
    """
    L_n = Lambda_inv[:, :3] @ n
    inverse = float(n @ L_n[:3])
    if S is not None and S.shape[1]:
        b = S.T @ L_n
        inverse -= float(b @ np.linalg.solve(S.T @ Lambda_inv @ S, b))
    return 1.0 / inverse


def constrained_inertia(Lambda_inv, N, S=None) -> np.ndarray:
    """The k×k constrained task inertia Λ_N (kg) of the unit translational
    directions N (3×k, linearly independent; the normals of k surfaces)
    while the virtual constraints hold ``S`` (6×m, orthonormal columns;
    no (n_i, 0) in their span; None: nothing held). Task order (v; ω).

    A wrench F on the task coordinates, with the rigid constraints' reaction
    Sλ keeping Sᵀẍ = 0, accelerates them by ẍ = Φ_S F,
    Φ_S = Λ⁻¹ − Λ⁻¹S(SᵀΛ⁻¹S)⁻¹SᵀΛ⁻¹, so forces α (k) along the normals give
    normal accelerations ζ̈ = NᵀΦ_S N·α (N as (n_i, 0)): Λ_N = (NᵀΦ_S N)⁻¹.
    For k = 1 it is ϱ_S of ``effective_inertia`` (eq. 11 without ``S``).
    """
    N = np.asarray(N, dtype=float).reshape(3, -1)
    N6 = np.vstack([N, np.zeros_like(N)])
    Phi = np.array(Lambda_inv, dtype=float)
    if S is not None and S.shape[1]:
        L_S = Lambda_inv @ S
        Phi = Phi - L_S @ np.linalg.solve(S.T @ L_S, L_S.T)
    return np.linalg.inv(N6.T @ Phi @ N6)


def _schur_inertia(G) -> float:
    """ϱ_S of :func:`effective_inertia` from G = PᵀΛP (flattened column by
    column; a list of floats), with
    P = [(n, 0) | Q] and Q (q ≥ 0 columns) the directions left free
    (``_free_basis``): by the block-inverse identity, ϱ_S = Λ_nn −
    Λ_nQ Λ_QQ⁻¹ Λ_Qn (``_schur_and_coefficients``)."""
    return _schur_and_coefficients(G)[0]


def _times3(A, x):
    """A·x for a 3×3 A and a 3-vector x (nested lists, tuples)."""
    x0, x1, x2 = x
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = A
    return [a00 * x0 + a01 * x1 + a02 * x2, a10 * x0 + a11 * x1 + a12 * x2,
            a20 * x0 + a21 * x1 + a22 * x2]


def _gram(N, Z):
    """[[n_iᵀz_j]] for 3-vectors n_i, z_j."""
    return [[n[0] * z[0] + n[1] * z[1] + n[2] * z[2] for z in Z] for n in N]


def _inverse3(A):
    """The inverse of a symmetric positive definite 3×3 A (nested lists),
    by its adjugate."""
    (a, b, c), (_, d, e), (_, _, f) = A
    A00, A01, A02 = d * f - e * e, c * e - b * f, b * e - c * d
    A11, A12, A22 = a * f - c * c, b * c - a * e, a * d - b * b
    inv = 1.0 / (a * A00 + b * A01 + c * A02)
    return [[A00 * inv, A01 * inv, A02 * inv],
            [A01 * inv, A11 * inv, A12 * inv],
            [A02 * inv, A12 * inv, A22 * inv]]


def _inverse2(a, b, d):
    """The inverse of the symmetric 2×2 [[a, b], [b, d]] (nested lists)."""
    inv = 1.0 / (a * d - b * b)
    return [[d * inv, -b * inv], [-b * inv, a * inv]]


def _solve_small(M, a):
    """M⁻¹a for a 2×2 or 3×3 M (nested lists of floats; the stacked
    surfaces' system, well conditioned by STACK_INDEPENDENCE), by Cramer's
    rule: numpy's solve costs several µs at this size."""
    if len(a) == 2:
        (m00, m01), (m10, m11) = M
        det = m00 * m11 - m01 * m10
        return [(m11 * a[0] - m01 * a[1]) / det,
                (m00 * a[1] - m10 * a[0]) / det]
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = M
    c00, c01, c02 = (m11 * m22 - m12 * m21, m12 * m20 - m10 * m22,
                     m10 * m21 - m11 * m20)
    det = m00 * c00 + m01 * c01 + m02 * c02
    a0, a1, a2 = a
    return [(a0 * c00 + a1 * (m02 * m21 - m01 * m22)
             + a2 * (m01 * m12 - m02 * m11)) / det,
            (a0 * c01 + a1 * (m00 * m22 - m02 * m20)
             + a2 * (m02 * m10 - m00 * m12)) / det,
            (a0 * c02 + a1 * (m01 * m20 - m00 * m21)
             + a2 * (m00 * m11 - m01 * m10)) / det]


def _schur_and_coefficients(G):
    """(ϱ_S, c) from G as in :func:`_schur_inertia`, with c = Λ_QQ⁻¹Λ_Qn
    (a list of q floats): the free directions' part of the acceleration
    under a rigid hold, for the hold's reaction. q ≤ 2 in the usual cases,
    in closed form for the 1 kHz loop."""
    if len(G) == 1:
        return G[0], []
    if len(G) == 4:
        c = G[1] / G[3]
        return G[0] - G[2] * c, [c]
    if len(G) == 9:
        b0, b1 = G[1], G[2]
        c00, c01, c11 = G[4], G[5], G[8]
        det = c00 * c11 - c01 * c01
        c0, c1 = (c11 * b0 - c01 * b1) / det, (c00 * b1 - c01 * b0) / det
        return G[0] - (b0 * c0 + b1 * c1), [c0, c1]
    m = math.isqrt(len(G))
    G = np.array(G).reshape((m, m), order="F")
    c = np.linalg.solve(G[1:, 1:], G[1:, 0])
    return float(G[0, 0] - G[0, 1:] @ c), c.tolist()


class ImpactAwareComplianceController(LeafSystem):
    """The impact-aware Cartesian compliance controller of the paper, eq. 3:

        τ = g(q) + τ_null + JᵀΛ(JM⁻¹C − J̇)q̇
            + Jᵀ[−(Γ + D + diag(D_IMP, 0))·ẋ̃ − K·x̃],

    with Λ = (JM⁻¹Jᵀ)⁻¹ and Γ = Λ(JM⁻¹C − J̇)M⁻¹JᵀΛ (eq. 2), ẋ̃ = ẋ (no
    desired velocity while teaching), x̃ the pose error to the pose held by
    K (captured at initialization), τ_null a joint damping (and optional
    stiffness) torque projected into ker(JM⁻¹) with the dynamically
    consistent projector I − JᵀΛJM⁻¹, and D_IMP = d*·nnᵀ (eq. 13).

    By default two additions beyond the paper make the 1-D analysis behind
    d* hold on the arm (see ``ImpactAwareParams``): F_IMP comes with the
    reaction of rigid virtual constraints on the held directions
    (``hold_reaction``), and the other modelled accelerations toward the
    surface are cancelled while approaching (``normal_decoupling``).
    ``normal_decoupling=False, hold_reaction=False`` is the paper's law.

    Ports: input ``fr3.state`` (q rad, v rad/s: 14); optional input
    ``surface_offset`` (one per surface, unused for a ``SceneSurface``,
    which moves with its body: how far it moved along its normal,
    m; unconnected = 0); output
    ``fr3.actuation`` (7 N·m, the commanded torque, held between updates);
    ``diagnostics`` (10: ζ m, ζ̇ m/s, d* N·s/m, f_IMP N (surface force along
    n; with several surfaces stacked, its coefficient α along n), ϱ kg
    (effective inertia used), fault (1 while the state input is not
    finite), saturated (1 when a torque hit its effort limit), n (3, the
    surface's unit normal, world; NaN while none is known); named by
    ``Diagnostics``), and ``tcp_state`` (18: p_WT m, v_WT m/s, ω_WT rad/s,
    R_WT row-major). With several surfaces the diagnostics describe the
    nearest one; with none, ζ is +inf. With ``SceneSurface``s (given with
    ``scene_graph``, the SceneGraph the plant's geometry is registered
    with, and ``scene_plant``, the plant that holds it when it is not
    ``plant``): input ``scene_query`` (the scene's QueryObject, shared
    query only) and ``scene_state`` (the scene plant's state, when a
    marked body moves).

    The law runs as a periodic discrete update (period T, 1 kHz by default)
    with its own plant context; the torque is held in discrete state like
    the real robot's 1 kHz loop. Commanded torques are clipped to the
    plant's effort limits (and rate-limited when asked).
    """

    def __init__(self, plant: MultibodyPlant,
                 params: ImpactAwareParams = ImpactAwareParams(), *,
                 tcp_frame=None, scene_graph=None, scene_plant=None):
        LeafSystem.__init__(self)
        if not isinstance(plant, MultibodyPlant) or not plant.is_finalized():
            raise ValueError("plant: must be a finalized MultibodyPlant")
        if plant.num_positions() != NUM_JOINTS or \
                plant.num_velocities() != NUM_JOINTS:
            raise ValueError(
                "plant: expected the 7-DoF FR3 alone (7 positions, 7 "
                f"velocities), got {plant.num_positions()} positions")
        if not isinstance(params, ImpactAwareParams):
            raise ValueError("params: must be an ImpactAwareParams")
        self.params = params = params.validated()
        tcp_frame = tcp_frame if tcp_frame is not None else GetTcpFrame(plant)
        # The law's own model: the plant with its welded bodies merged (the
        # same dynamics, three bodies fewer for the recursive algorithms),
        # and a private context of it.
        self._plant, self._tcp = MakeWeldMergedPlant(plant, tcp_frame)
        self._context = self._plant.CreateDefaultContext()
        self._world = self._plant.world_frame()
        # A model in zero gravity (a robot that compensates gravity itself,
        # ``hardware.TeachingLaw``) has g(q) = 0: no gravity evaluation.
        self._zero_gravity = not np.any(
            self._plant.gravity_field().gravity_vector())
        self._no_gravity = np.zeros(NUM_JOINTS)
        self._effort = Fr3Limits.from_plant(plant).effort
        self._neg_effort = -self._effort
        self._effort_list = self._effort.tolist()
        self._held = _HeldDirections(params)
        self._decouple = (params.normal_decoupling
                          and params.method == "state_dependent")
        self._use_constrained = (
            params.inertia == "constrained" or (
                params.inertia is None and self._held.any))
        # The model's joint viscous damping (N·m·s/rad), which the normal
        # decoupling accounts for.
        self._joint_damping = joint_damping(plant)
        self.inertia_model = "constrained" if self._use_constrained \
            else "paper"
        self._inertia_basis = {}
        # The hold's reaction belongs to the state-dependent law (whose ϱ_S
        # it makes exact); the baselines apply their force as published.
        self._hold_reaction = (self._use_constrained and params.hold_reaction
                               and params.method == "state_dependent")
        self._null_stiffness = params.null_space_stiffness
        self._null_damping = params.null_space_damping
        # numpy multiplies by a constant array faster than by a Python float.
        self._minus_null_damping = np.full(NUM_JOINTS, -self._null_damping)
        self._max_step = (None if params.torque_rate_limit is None
                          else params.torque_rate_limit * params.period)
        self._needs_hold = self._held.any or self._null_stiffness > 0
        self._surfaces = params.surfaces
        # Analytic surfaces (index in params.surfaces, surface) and the
        # scene's (SceneSurface: one query for all of them).
        self._analytic = [i for i, surface in enumerate(params.surfaces)
                          if not surface.from_scene]
        self._scene = self._scene_query(params, plant, scene_graph,
                                        scene_plant)
        # Several surfaces within p_ths are braked together by the default
        # law (the k×k generalization of ϱ_S and the decoupling).
        self._stacking = self._decouple
        # Held world axes for the k×k inertia (Drake's task index 3 + axis).
        self._held_axes = self._held.trans_axes
        self._free_axes = [i for i in range(3) if i not in self._held_axes]
        self._free_task_index = [3 + i for i in self._free_axes]
        # Right-hand sides [I | ẋ/2] of the Λ solve (Fortran order, as
        # LAPACK takes it); column 6 is set per update.
        self._rhs = np.asfortranarray(np.hstack([_EYE6, np.zeros((6, 1))]))
        self._rhs_column = self._rhs[:, 6]  # a view
        self._zero3 = np.zeros(3)

        # The surface term's parameters (PER_CONTEXT_PARAMS), per context:
        # one diagram serves many simulations (``SetParams``).
        self._law_params = self.DeclareAbstractParameter(
            AbstractValue.Make(params))
        self._state = self.DeclareVectorInputPort("fr3.state", 2 * NUM_JOINTS)
        # Optional: how far (m) each surface has moved along its normal
        # since the parameters were set (e.g. a surface moved during
        # teaching); unconnected means 0.
        self._offset_port = (self.DeclareVectorInputPort(
            "surface_offset", len(params.surfaces)) if params.surfaces
            else None)
        # The teaching scene's QueryObject (SceneSurfaces, shared query) and
        # the plant's state (SceneSurfaces on moving bodies).
        self._query_port = (self.DeclareAbstractInputPort(
            "scene_query", AbstractValue.Make(QueryObject()))
            if self._scene is not None and self._scene.mode == "shared"
            else None)
        self._scene_state_port = (self.DeclareVectorInputPort(
            "scene_state", self._scene.num_states)
            if self._scene is not None and self._scene.moves else None)
        tau = self.DeclareDiscreteState(NUM_JOINTS)
        diag = self.DeclareDiscreteState(len(DIAGNOSTICS))
        tcp_state = self.DeclareDiscreteState(TCP_STATE_SIZE)
        # τ_g(q) = −g(q) (Drake's generalized gravity force) at the last
        # valid q, the fallback for a bad input; and the held pose (p_WT,
        # R_WT row-major) and posture.
        memory = self.DeclareDiscreteState(NUM_JOINTS)
        hold = self.DeclareDiscreteState(3 + 9 + NUM_JOINTS)
        # State output ports are copied in C++: no Python per logged sample.
        self.DeclareStateOutputPort("fr3.actuation", tau)
        self.DeclareStateOutputPort("diagnostics", diag)
        self.DeclareStateOutputPort("tcp_state", tcp_state)
        # The group indices as plain ints: pybind converts a
        # DiscreteStateIndex argument through __index__, ≈ 1 µs per call.
        self._tau, self._diag, self._tcp_state, self._memory, self._hold = (
            int(i) for i in (tau, diag, tcp_state, memory, hold))
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(params.period, 0.0,
                                                self._update)

    @staticmethod
    def _scene_query(params, plant, scene_graph, scene_plant):
        """The SceneQuery of the params' SceneSurfaces (None without)."""
        marked = [s for s in params.surfaces if s.from_scene]
        if not marked:
            return None
        if scene_graph is None:
            raise ValueError(
                f"scene_graph: {marked[0]!r} reads the scene; give the "
                "SceneGraph the plant's geometry is registered with")
        scene_plant = plant if scene_plant is None else scene_plant
        if not isinstance(scene_plant, MultibodyPlant) or \
                not scene_plant.is_finalized():
            raise ValueError("scene_plant: must be a finalized "
                             "MultibodyPlant (the teaching plant)")
        return SceneQuery(scene_plant, scene_graph, marked, params.p_ths,
                          mode=params.scene_query)

    @property
    def scene_query(self):
        """The law's ``SceneQuery`` of its SceneSurfaces (ζ, n, ζ̇ of the
        marked geometries), or None when it has none."""
        return self._scene

    def SetHeldPose(self, context, X_WT, q_posture=None):
        """Sets the TCP pose X_WT the virtual stiffness K holds (and the
        posture the null-space stiffness pulls toward, rad) in this
        system's ``context``; the initialization event sets both from the
        initial state."""
        q_posture = (context.get_discrete_state(self._hold).value()[12:]
                     if q_posture is None else np.asarray(q_posture, float))
        if q_posture.shape != (NUM_JOINTS,):
            raise ValueError("q_posture: expected 7 joint positions (rad)")
        context.SetDiscreteState(self._hold, np.concatenate([
            X_WT.translation(), X_WT.rotation().matrix().ravel(),
            q_posture]))

    def SetParams(self, context, params: ImpactAwareParams):
        """Sets, in this system's ``context``, the parameters of the law's
        surface term: the fields PER_CONTEXT_PARAMS of ``params`` (the
        surfaces, as many as the constructor's; the profile; p_ths, m;
        v_ths, m/s; eps, d_max and the baselines' constants). One
        controller, and so one diagram, then serves simulations with
        different surfaces and thresholds: a new context per simulation,
        not a new diagram. The other fields shape the system (ports, events,
        held directions) and must equal the constructor's. A new context
        holds the constructor's parameters. Raises ValueError naming the
        field that is invalid or would need another controller."""
        if not isinstance(params, ImpactAwareParams):
            raise ValueError("params: must be an ImpactAwareParams")
        params = params.validated()
        for field in dataclasses.fields(ImpactAwareParams):
            name = field.name
            if name not in PER_CONTEXT_PARAMS and \
                    getattr(params, name) != getattr(self.params, name):
                raise ValueError(
                    f"{name}: {getattr(params, name)!r} differs from this "
                    f"controller's {getattr(self.params, name)!r}; only "
                    f"{', '.join(PER_CONTEXT_PARAMS)} can change per "
                    "context (build another controller for the rest)")
        if len(params.surfaces) != len(self.params.surfaces):
            raise ValueError(
                f"surfaces: this controller was built for "
                f"{len(self.params.surfaces)} surface(s), got "
                f"{len(params.surfaces)}")
        for mine, theirs in zip(self.params.surfaces, params.surfaces):
            if (mine.from_scene or theirs.from_scene) and mine != theirs:
                raise ValueError(
                    f"surfaces: {theirs!r} in place of {mine!r}; the scene's "
                    "surfaces are read by this controller's SceneQuery and "
                    "cannot change per context (build another controller)")
        if self._scene is not None and params.p_ths > self.params.p_ths:
            raise ValueError(
                f"p_ths: {params.p_ths} m exceeds the {self.params.p_ths} m "
                "this controller's scene query looks within; build the "
                "controller with the largest p_ths")
        context.get_mutable_abstract_parameter(self._law_params).set_value(
            params)

    # -- events -----------------------------------------------------------

    def _initialize(self, context, discrete_state):
        x = self._state.Eval(context)
        if not np.all(np.isfinite(x)):
            raise ValueError(
                "fr3.state: the initial state must be finite (got NaN/inf)")
        q = x[:NUM_JOINTS]
        self._plant.SetPositions(self._context, q)
        X_WT = self._tcp.CalcPoseInWorld(self._context)
        hold = np.concatenate([X_WT.translation(),
                               X_WT.rotation().matrix().ravel(), q])
        discrete_state.set_value(self._hold, hold)
        self._store(discrete_state, None, *self._law(
            q, x[NUM_JOINTS:], hold, self._surface_params(context), None,
            self._scene_inputs(context)))

    def _update(self, context, discrete_state):
        # Read only the state groups this configuration uses (≈ 1 µs each).
        tau_prev = (None if self._max_step is None
                    else context.get_discrete_state(self._tau).value())
        self._store(discrete_state, tau_prev,
                    *self._command(context, self._state.Eval(context)))

    def CalcCommand(self, context, x):
        """The law's command at the state ``x`` (q rad, v rad/s: 14) with
        ``context``'s parameters (``SetParams``) and held pose, without a
        discrete update: (τ (7, N·m, clipped to the effort limits; not
        rate-limited), diagnostics (a list, ``DIAGNOSTICS``)). The
        arithmetic of one update without the framework's event dispatch
        and state writes, for a 1 kHz loop outside a Simulator that keeps
        its own rate limit (``hardware.TeachingLaw``); the context's
        state, including the fallback of a non-finite ``x`` (gravity
        compensation at the last valid q that an update stored), is not
        changed."""
        if x.__class__ is not np.ndarray or x.shape != (2 * NUM_JOINTS,):
            x = np.asarray(x, dtype=float)  # ≈ 0.1 µs when it already is
            if x.shape != (2 * NUM_JOINTS,):
                raise ValueError(f"x: expected the state (q, v), "
                                 f"{2 * NUM_JOINTS} values, got shape "
                                 f"{x.shape}")
        tau, diag, _, _ = self._command(context, x, tcp_state=False)
        return self._clip(tau, None, diag), diag

    def _command(self, context, x, tcp_state=True):
        """(τ before clipping, diagnostics, TCP state (None unless
        ``tcp_state``), τ_g or None when x is not finite: the fault's
        command, which keeps the last τ_g)."""
        if math.isfinite(sum(x.tolist())):  # 3× cheaper than x.sum()
            hold = (context.get_discrete_state(self._hold).value()
                    if self._needs_hold else None)
            offsets = (self._offset_port.Eval(context).tolist()
                       if self._offset_port is not None
                       and self._offset_port.HasValue(context) else None)
            scene = (self._scene_inputs(context) if self._scene is not None
                     else None)
            return self._law(x[:NUM_JOINTS], x[NUM_JOINTS:], hold,
                             self._surface_params(context), offsets, scene,
                             tcp_state)
        return (*self._fault_command(context, x), None)

    def _scene_inputs(self, context):
        """(QueryObject or None, plant state or None) for the SceneQuery."""
        if self._scene is None:
            return None
        return ((self._query_port.Eval(context)
                 if self._query_port is not None else None),
                (self._scene_state_port.Eval(context)
                 if self._scene_state_port is not None else None))

    def _store(self, discrete_state, tau_prev, tau, diag, tcp_state, tau_g):
        """Writes an update's command (clipped), diagnostics, TCP state and
        τ_g (kept as it was when None: a fault's update)."""
        discrete_state.set_value(self._tau, self._clip(tau, tau_prev, diag))
        discrete_state.set_value(self._diag, diag)
        discrete_state.set_value(self._tcp_state, tcp_state)
        if tau_g is not None:
            discrete_state.set_value(self._memory, tau_g)

    def _fault_command(self, context, x):
        """Bad (non-finite) state: gravity compensation at the last valid q
        plus joint damping on the finite velocities; flags the fault (the
        law recovers by itself once the input is valid again). (τ,
        diagnostics, TCP state)."""
        memory = context.get_discrete_state(self._memory).value()
        v = np.where(np.isfinite(x[NUM_JOINTS:]), x[NUM_JOINTS:], 0.0)
        tau = -memory - self._null_damping * v  # g(q) − D·v
        diag = [math.nan, math.nan, 0.0, 0.0, math.nan, 1.0, 0.0,
                math.nan, math.nan, math.nan]
        return tau, diag, np.full(TCP_STATE_SIZE, math.nan)

    # -- the law ------------------------------------------------------------

    def _surface_params(self, context):
        """The context's ImpactAwareParams for the surface term (None when
        the law has no surfaces: nothing reads them)."""
        if not self._surfaces:
            return None
        return context.get_abstract_parameter(self._law_params).get_value()

    def _law(self, q, v, hold, params, offsets=None, scene=None,
             tcp_state=True):
        """Eq. 3 at (q, v) with the surface term of ``params`` (the
        context's, see ``SetParams``); returns (τ (N·m, before clipping),
        diagnostics (list), TCP state (18; None unless ``tcp_state``),
        τ_g(q) = −g(q)).

        Task vectors here are in Drake's spatial order (ω; v), a row
        permutation of the paper's (v; ω) that eq. 3 does not depend on:
        Drake's Jacobian and bias accelerations are used as they come,
        without reindexing copies."""
        plant, ctx, tcp, world = (self._plant, self._context, self._tcp,
                                  self._world)
        plant.SetPositions(ctx, q)
        M = plant.CalcMassMatrix(ctx)
        J = plant.CalcJacobianSpatialVelocity(ctx, _KV, tcp, self._zero3,
                                              world, world)
        X_WT = tcp.CalcPoseInWorld(ctx).GetAsMatrix34()  # [R_WT | p_WT]
        tau_g = (self._no_gravity if self._zero_gravity
                 else plant.CalcGravityGeneralizedForces(ctx))  # −g(q)

        # np.dot is cheaper than the @ operator on arrays this small.
        M_inv_Jt = _spd_solve(M, J.T, "the mass matrix M")
        Lambda_inv = np.dot(J, M_inv_Jt)
        xdot = np.dot(J, v)
        # Λ (eq. 2) and Λẋ/2 from one solve with right-hand sides [I | ẋ/2].
        np.multiply(xdot, _HALF6, self._rhs_column)  # positional out: faster
        solution, _ = _task_inertia_solve(Lambda_inv, self._rhs)
        Lambda = solution[:, :6]

        # JᵀΛ(JM⁻¹C − J̇)q̇ − JᵀΓẋ̃ = JᵀΛ(JM⁻¹C − J̇)u, u = q̇ − J̄ẋ with
        # J̄ = M⁻¹JᵀΛ: only the null-space part of q̇ (Ju = 0) is left to
        # compensate. C(q, q̇)u and J̇u come from the bias terms at
        # q̇ − h and h, h = J̄ẋ/2 (``_coriolis_products``).
        h = np.dot(M_inv_Jt, solution[:, 6])
        C_u, Jdot_u = self._coriolis_products(v - h, h)

        # Null-space torque τ_null = Nᵀτ₀ with Nᵀ = I − JᵀΛJM⁻¹, folded
        # in with the Coriolis term: JᵀΛ(JM⁻¹C − J̇)u + Nᵀτ₀ =
        # τ₀ + JᵀΛ[(M⁻¹Jᵀ)ᵀ(Cu − τ₀) − J̇u].
        tau_0 = v * self._minus_null_damping
        if self._null_stiffness > 0:
            tau_0 -= self._null_stiffness * (q - hold[12:])
        C_u -= tau_0
        r = np.dot(C_u, M_inv_Jt)
        r -= Jdot_u
        F = np.dot(Lambda, r)

        diag = list(_NO_SURFACE)
        if self._held.any:
            # −(D + K) terms of the held directions, in floats (Drake order).
            F += self._held.force(Lambda_inv.tolist(), xdot.tolist(),
                                  X_WT.tolist(), hold.tolist())
        tau = np.dot(F, J)
        tau += tau_0
        if self._surfaces:
            # −diag(D_IMP, 0)·ẋ (eq. 13), or a baseline's surface force; τ
            # so far is the command without it (for the decoupling).
            wrench = self._surface_force(
                params, X_WT[:, 3], xdot[3:], Lambda_inv, Lambda, diag,
                (tau, M_inv_Jt, v) if self._decouple else None, offsets,
                scene)
            if wrench is not None:
                tau += np.dot(wrench, J)
        if not self._zero_gravity:
            tau -= tau_g
        # One concatenation and one gather (3 µs less than four pieces).
        tcp = (np.concatenate((X_WT.ravel("F"), xdot))[_TCP_ORDER]
               if tcp_state else None)
        return tau, diag, tcp, tau_g

    def _unforced_acceleration(self, tau, M_inv_Jt, v):
        """The TCP's linear acceleration (m/s², world) that the command
        ``tau`` (N·m, eq. 3 without the surface term and without the
        gravity compensation, which cancels gravity) gives on the model:
        ẍ = J M⁻¹(τ − C(q, q̇)q̇ − D_j q̇) + J̇q̇, D_j the joint damping."""
        plant, ctx = self._plant, self._context
        plant.SetVelocities(ctx, v)
        joint_force = tau - plant.CalcBiasTerm(ctx)
        joint_force -= self._joint_damping * v
        a = plant.CalcBiasSpatialAcceleration(
            ctx, _KV, self._tcp, self._zero3, self._world,
            self._world).get_coeffs()
        a += np.dot(joint_force, M_inv_Jt)
        return a[3:]

    def _coriolis_products(self, v_minus_h, h):
        """C(q, v)·u and J̇(q, v)·u (Drake's task order) for u = v − 2h, from
        the two bias evaluations at v − h and h.

        Drake gives C(q, w)·w (``CalcBiasTerm``) and J̇(q, w)·w
        (``CalcBiasSpatialAcceleration``), both quadratic in w. With the
        Christoffel-symbol C, C(q, v)u is the symmetric bilinear form of the
        bias, ¼[b(v+u) − b(v−u)] = b(v − h) − b(h), since v + u = 2(v − h),
        v − u = 2h and b(2w) = 4b(w). J̇(q, v)u is the same polarisation plus
        an antisymmetric part that only the rotation rows have, ½ ω_v × ω_u
        (for revolute joints J̇_ω(v)u − J̇_ω(u)v = ω_v × ω_u); it vanishes
        here because u = (I − J̄J)q̇ lies in the null space of J (ω_u = 0).
        The translation rows (a Hessian of p_WT) are symmetric anyway.
        """
        plant, ctx, tcp, world = (self._plant, self._context, self._tcp,
                                  self._world)
        zero3 = self._zero3
        plant.SetVelocities(ctx, v_minus_h)
        b1 = plant.CalcBiasTerm(ctx)
        A1 = plant.CalcBiasSpatialAcceleration(
            ctx, _KV, tcp, zero3, world, world).get_coeffs()
        plant.SetVelocities(ctx, h)
        b1 -= plant.CalcBiasTerm(ctx)
        A1 -= plant.CalcBiasSpatialAcceleration(
            ctx, _KV, tcp, zero3, world, world).get_coeffs()
        return b1, A1

    def _surface_force(self, params, p_WT, v_WT, Lambda_inv, Lambda, diag,
                       unforced=None, offsets=None, scene=None):
        """F_IMP = −D_IMP·ẋ = −d*·n nᵀẋ (eq. 13), or the baseline's force,
        summed over the surfaces, as a task wrench (6 values, Drake order:
        moment N·m, then force N, world frame; with ``hold_reaction`` it
        includes the held directions' reaction), or None when no surface
        pushes; fills the diagnostics of the nearest surface. ``unforced``
        (normal decoupling) holds the arguments of
        ``_unforced_acceleration``; ``scene`` the SceneQuery's inputs.

        The default law brakes several surfaces within p_ths together
        (``_stacked_force``); every other surface, and every surface of
        the other laws, gets its own force (``_single_force``)."""
        # (ζ, ζ̇, n, from the scene, moving): n an array (analytic
        # surfaces, whose inertia basis is cached per normal) or a tuple
        # (the scene's); moving: on a body that moves.
        entries = []
        for i in self._analytic:
            surface = params.surfaces[i]
            zeta, zeta_dot, n = surface.evaluate(p_WT, v_WT)
            if offsets is not None:
                zeta -= offsets[i]
            entries.append((zeta, zeta_dot, n, False, False))
        if self._scene is not None:
            for zeta, zeta_dot, n, moving in self._scene.evaluate(
                    p_WT, v_WT, *scene):
                entries.append((zeta, zeta_dot, n, True, moving))
        cache = [None]  # the unforced acceleration, computed once
        F = None
        stacked = ()
        if self._stacking and len(entries) > 1:
            stacked = self._stack_members(params, entries)
            if len(stacked) > 1:
                F = self._stacked_force(params, entries, stacked,
                                        Lambda_inv, Lambda, diag, unforced,
                                        cache)
            else:
                stacked = ()
            if len(stacked) == len(entries):
                return F
        for j, entry in enumerate(entries):
            if j in stacked:
                continue
            F = self._single_force(params, entry, Lambda_inv, Lambda, diag,
                                   unforced, cache, F)
        return F

    def _single_force(self, params, entry, Lambda_inv, Lambda, diag, unforced,
                      cache, F):
        """F plus the force of one surface (eq. 13, with the default law's
        additions; or the baseline's); updates the nearest surface's
        diagnostics."""
        method = params.method
        zeta, zeta_dot, n, from_scene, moving = entry
        d_star = f = 0.0
        if from_scene:
            rho, reaction = self._scene_inertia(Lambda_inv, Lambda, n)
        else:
            rho, reaction = self._effective_inertia(Lambda_inv, Lambda, n)
        if method == "potential_field":
            f = self._potential_field(params, zeta)
        elif method != "free":
            if method == "state_dependent":
                d_star = closed_loop_damping(
                    zeta, zeta_dot, rho, params.p_ths, params.v_ths,
                    params.profile, eps=params.eps, d_max=params.d_max)
            elif zeta <= params.p_ths and zeta_dot < params.v_ths:
                d_star = params.constant_damping
            f = -d_star * zeta_dot
            if unforced is not None and zeta <= params.p_ths and \
                    zeta_dot < 0.0:
                f = self._decoupled(params, f, zeta, zeta_dot, n, rho,
                                    unforced, cache, moving)
        if f != 0.0:
            if reaction is not None:  # f·(n₆ + r): force and reaction
                if from_scene:
                    LU, z = reaction
                    wrench = np.dot(LU, [f * c for c in z])
                else:
                    weights, rows = reaction
                    wrench = np.dot(weights, rows)
                    wrench *= f
                F = wrench if F is None else F + wrench
            else:
                nx, ny, nz = n.tolist() if not from_scene else n
                if F is None:
                    F = [0.0, 0.0, 0.0, f * nx, f * ny, f * nz]
                else:
                    F = F + np.array([0.0, 0.0, 0.0, f * nx, f * ny,
                                      f * nz])
        if zeta < diag[_SURFACE_DIAG.start]:  # the nearest surface
            diag[_SURFACE_DIAG] = zeta, zeta_dot, d_star, f, rho
            diag[_NORMAL_DIAG] = n if from_scene else n.tolist()
        return F

    def _decoupled(self, params, f, zeta, zeta_dot, n, rho, unforced,
                   cache, moving=False):
        """f with the normal decoupling (while approaching within p_ths):
        minus what else accelerates the TCP toward the surface, so that
        ϱ ζ̈ = −d*ζ̇ (the 1-D analysis); for a ``moving`` surface also
        what accelerates it away (the 1-D analysis of the relative
        approach: the TCP has to be carried along with the surface).
        Blended in over the first tenth of the region (a smooth step, no
        force jump at the entry) and by the approach speed up to
        |v_ths|."""
        y = min(10.0 * (params.p_ths - zeta) / params.p_ths, 1.0)
        blend = y * y * (3.0 - 2.0 * y) * min(1.0, zeta_dot / params.v_ths)
        if cache[0] is None:
            cache[0] = self._unforced_acceleration(*unforced).tolist()
        # ζ̈ = nᵀẍ in floats (n an array, a list or a tuple): np.dot on a
        # tuple costs 2 µs.
        ax, ay, az = cache[0]
        nx, ny, nz = n.tolist() if n.__class__ is np.ndarray else n
        zeta_ddot = ax * nx + ay * ny + az * nz
        if (zeta_ddot < 0.0 or moving) and blend > 0.0:
            f -= blend * rho * zeta_ddot
        return f

    def _stack_members(self, params, entries):
        """Indices of the entries within p_ths whose normals are stacked:
        nearest first, each at least STACK_INDEPENDENCE from the span of
        the nearer ones (Gram–Schmidt on 3-vectors, at most three)."""
        p_ths = params.p_ths
        active = [(entry[0], j) for j, entry in enumerate(entries)
                  if entry[0] <= p_ths]
        if len(active) < 2:
            return ()
        if len(active) == 2:  # the common case: |n₁ × n₂| ≥ STACK_…
            (_, i), (_, j) = active
            a, b = entries[i][2], entries[j][2]
            ax, ay, az = a if entries[i][3] else a.tolist()
            bx, by, bz = b if entries[j][3] else b.tolist()
            c = ax * bx + ay * by + az * bz
            if 1.0 - c * c < STACK_INDEPENDENCE * STACK_INDEPENDENCE:
                return ()
            return (i, j) if active[0][0] <= active[1][0] else (j, i)
        active.sort()
        members, basis = [], []
        for _, j in active:
            n = entries[j][2]
            rx, ry, rz = n if entries[j][3] else n.tolist()
            for ex, ey, ez in basis:
                c = ex * rx + ey * ry + ez * rz
                rx, ry, rz = rx - c * ex, ry - c * ey, rz - c * ez
            norm = math.sqrt(rx * rx + ry * ry + rz * rz)
            if norm >= STACK_INDEPENDENCE:
                members.append(j)
                basis.append((rx / norm, ry / norm, rz / norm))
                if len(basis) == 3:
                    break
        return members

    def _stacked_force(self, params, entries, members, Lambda_inv, Lambda,
                       diag, unforced, cache):
        """The default law's force for k ≥ 2 stacked surfaces (task wrench,
        Drake order).

        With G = NᵀΦN (k×k, the inverse of the constrained inertia Λ_N of
        ``constrained_inertia``) and ϱ_i = 1/G_ii (surface i's ϱ_S), each
        surface's force f_i is the single-surface law's (eq. 13 with ϱ_i,
        and the decoupling); its target normal acceleration is a_i =
        f_i/ϱ_i. Forces α along the normals, applied with the hold's
        reaction, give ζ̈ = Gα, so α = G⁻¹a makes every normal the 1-D
        system ϱ_i ζ̈_i = f_i. A surface entering the region is blended in
        by w_i (a smooth step over the first tenth, as the decoupling):
        row i of [W G + (I − W) diag(G_ii)]·α = a asks ζ̈_i = a_i for
        w_i = 1 and α_i = f_i (its own force alone, as with one surface)
        for w_i = 0, continuously in between."""
        p_ths = params.p_ths
        normals = [entries[j][2] if entries[j][3] else entries[j][2].tolist()
                   for j in members]
        G, LU, Z = self._stack_inertia(Lambda_inv, Lambda, normals)
        a, M, rows = [], [], []
        for i, j in enumerate(members):
            zeta, zeta_dot, n, _, moving = entries[j]
            g_ii = G[i][i]
            rho = 1.0 / g_ii
            d_star = closed_loop_damping(
                zeta, zeta_dot, rho, p_ths, params.v_ths, params.profile,
                eps=params.eps, d_max=params.d_max)
            f = -d_star * zeta_dot
            if unforced is not None and zeta_dot < 0.0:
                f = self._decoupled(params, f, zeta, zeta_dot, normals[i],
                                    rho, unforced, cache, moving)
            a.append(f * g_ii)
            y = min(10.0 * (p_ths - zeta) / p_ths, 1.0)
            w = y * y * (3.0 - 2.0 * y)
            row = [w * g for g in G[i]]
            row[i] += (1.0 - w) * g_ii
            M.append(row)
            rows.append((zeta, zeta_dot, d_star, rho))
        alpha = _solve_small(M, a)
        for i, j in enumerate(members):
            zeta, zeta_dot, d_star, rho = rows[i]
            if zeta < diag[_SURFACE_DIAG.start]:
                diag[_SURFACE_DIAG] = zeta, zeta_dot, d_star, alpha[i], rho
                diag[_NORMAL_DIAG] = normals[i]
        if LU is None:  # forces along the normals alone
            force = np.dot(alpha, normals)
            return np.concatenate([np.zeros(3), force])
        # R·α = LU·(Z α)
        u = [0.0] * len(Z[0])
        for a_j, z in zip(alpha, Z):
            for r, c in enumerate(z):
                u[r] += a_j * c
        return np.dot(LU, u)

    def _scene_inertia(self, Lambda_inv, Lambda, n):
        """(ϱ, (LU, z) or None) for a scene surface's normal n (a tuple; it
        changes every update, so nothing is cached): ``_stack_inertia``
        with k = 1, the ϱ and reaction of ``_effective_inertia``; the
        wrench per newton is LU·z."""
        G, LU, Z = self._stack_inertia(Lambda_inv, Lambda, [n])
        return 1.0 / G[0][0], (None if LU is None else (LU, Z[0]))

    def _stack_inertia(self, Lambda_inv, Lambda, normals):
        """(G, LU, Z) for the unit normals (k 3-vectors, world): G = NᵀΦN
        (k×k nested lists, 1/kg), the normal accelerations per newton along
        each normal, and the task wrenches per newton along each normal
        with the hold's reaction, R = LU·Z (Drake order; LU 6×m, Z its k
        columns of m floats; LU None: the pure forces (0, n_i)).

        Φ = Λ⁻¹ for eq. 11's free directions; with the virtual constraints
        holding S', Φ = U(UᵀΛU)⁻¹Uᵀ for a basis U of S'^⊥, and R = ΛΦN,
        so that R·α accelerates no held direction (and has no component
        along the free directions besides N). S' is the held set with
        span N projected out, or, for held world axes that are not
        orthogonal to N while the free axes reach every normal, the held
        set as it is (U the free axes: braking moves the TCP along them
        only); ``HOLD_AS_IS`` blends the two (G and R weighted). The
        teaching default (orientation held, translation free: U the
        translations) is done in floats."""
        if not self._use_constrained:  # eq. 11: every other direction free
            Z = [_times3(Lambda_inv[3:, 3:].tolist(), n) for n in normals]
            return _gram(normals, Z), None, None
        if self._held.k_rot > 0 and not self._held_axes:
            # Φ_vv = (Λ_vv)⁻¹: U = the three translations.
            Phi = _inverse3(Lambda[3:, 3:].tolist())
            Z = [_times3(Phi, n) for n in normals]
            return (_gram(normals, Z),
                    Lambda[:, 3:] if self._hold_reaction else None, Z)
        held = self._held_axes
        if self._held.k_rot > 0 and all(abs(n[a]) < 1e-12 for n in normals
                                        for a in held):
            # Held world axes ⊥ every normal (Experiment A's): U = the free
            # world axes, 1 or 2 of them.
            free = self._free_axes
            L = Lambda[3:, 3:].tolist()
            B = [[n[i] for i in free] for n in normals]  # Uᵀn per normal
            if len(free) == 1:
                y = 1.0 / L[free[0]][free[0]]
                Z = [[b[0] * y] for b in B]
            else:
                i, j = free
                Y_inv = _inverse2(L[i][i], L[i][j], L[j][j])
                Z = [[Y_inv[0][0] * b[0] + Y_inv[0][1] * b[1],
                      Y_inv[1][0] * b[0] + Y_inv[1][1] * b[1]] for b in B]
            G = [[sum(bi * zi for bi, zi in zip(b, z)) for z in Z]
                 for b in B]
            return G, (Lambda[:, self._free_task_index]
                       if self._hold_reaction else None), Z
        N = np.array(normals, dtype=float).T  # 3×k
        return self._held_inertia(N, Lambda, self._as_is_weight(N))

    def _held_inertia(self, N, Lambda, w):
        """(G, LU, Z) of ``_stack_inertia`` for the normals N (3×k) with
        the held axes held as they are at weight ``w`` (``_as_is_weight``)
        and projected off span N at 1 − w."""
        if w == 0.0:
            return self._inertia_for(self._free_translations(N), N, Lambda)
        as_is = self._inertia_for(np.eye(3)[:, self._free_axes], N, Lambda)
        if w == 1.0:
            return as_is
        # Blended: G and the wrenches R = LU·Z of both models, weighted.
        projected = self._inertia_for(self._free_translations(N), N, Lambda)
        G = [[w * a + (1.0 - w) * b for a, b in zip(r1, r2)]
             for r1, r2 in zip(as_is[0], projected[0])]
        if as_is[1] is None:
            return G, None, None
        LU = np.hstack([as_is[1], projected[1]])
        Z = [[w * c for c in z1] + [(1.0 - w) * c for c in z2]
             for z1, z2 in zip(as_is[2], projected[2])]
        return G, LU, Z

    def _as_is_weight(self, N):
        """The weight (0…1) of holding the held world axes as they are,
        for the unit normals N (3×k) that are not all orthogonal to them
        (``HOLD_AS_IS``)."""
        free = self._free_axes
        if len(free) < N.shape[1]:
            return 0.0
        if N.shape[1] == 1:  # one normal: the norm of its free part
            sigma = math.sqrt(sum(N[i, 0] * N[i, 0] for i in free))
        else:
            sigma = float(np.linalg.svd(N[free, :], compute_uv=False)[-1])
        lo, hi = HOLD_AS_IS
        y = min(max((sigma - lo) / (hi - lo), 0.0), 1.0)
        return y * y * (3.0 - 2.0 * y)

    def _inertia_for(self, U_t, N, Lambda):
        """(G, LU, Z) of ``_stack_inertia`` for the free translations U_t
        (3×m, None: all three) and the normals N (3×k)."""
        if self._held.k_rot > 0:  # rotation held: U = translations only
            B = np.dot(U_t.T, N)
            Y = np.dot(U_t.T, np.dot(Lambda[3:, 3:], U_t))
            LU = np.dot(Lambda[:, 3:], U_t)
        else:  # rotation free: U = [rotations | translations U_t]
            U = np.zeros((6, 3 + (3 if U_t is None else U_t.shape[1])))
            U[:3, :3] = np.eye(3)
            U[3:, 3:] = np.eye(3) if U_t is None else U_t
            B = np.dot(U[3:].T, N)
            Y = np.dot(U.T, np.dot(Lambda, U))
            LU = np.dot(Lambda, U)
        Z = _spd_solve(np.asfortranarray(Y), B, "UᵀΛU")
        G = np.dot(B.T, Z).tolist()
        return G, (LU if self._hold_reaction else None), Z.T.tolist()

    def _free_translations(self, N):
        """A basis (3×m, not necessarily orthonormal: Φ depends only on its
        span) of the translations not held once the held world axes are
        projected off span N: span N plus the complement of span(N, held
        axes). None when no axis is held (all three)."""
        axes = self._held_axes
        if not axes:
            return None
        overlap = np.dot(N.T, np.eye(3)[:, axes])
        if not np.any(np.abs(overlap) > 1e-12):  # held axes ⊥ every normal
            return np.eye(3)[:, self._free_axes]
        # An orthonormal basis of span(N, held axes), Gram–Schmidt.
        basis = []
        for vector in [*N.T.tolist(), *np.eye(3)[axes].tolist()]:
            rx, ry, rz = vector
            for ex, ey, ez in basis:
                c = ex * rx + ey * ry + ez * rz
                rx, ry, rz = rx - c * ex, ry - c * ey, rz - c * ez
            norm = math.sqrt(rx * rx + ry * ry + rz * rz)
            if norm > 1e-9:
                basis.append((rx / norm, ry / norm, rz / norm))
        if len(basis) == 3:
            return N
        if len(basis) == 2:
            return np.column_stack([N, np.cross(*basis)])
        e = np.array(basis[0])
        other = np.cross(e, np.eye(3)[int(np.argmin(np.abs(e)))])
        return np.column_stack([N, other, np.cross(e, other)])

    def _potential_field(self, params, zeta):
        """Khatib's FIRAS repulsion η(1/ζ − 1/p_ths)/ζ², capped (N)."""
        if zeta > params.p_ths:
            return 0.0
        zeta = max(zeta, params.eps)
        f = params.potential_gain * (1 / zeta - 1 / params.p_ths) / zeta ** 2
        return min(f, params.potential_force_max)

    def _effective_inertia(self, Lambda_inv, Lambda, n):
        """(ϱ, wrench) along the unit normal n for Λ⁻¹ and Λ in Drake's task
        order.

        ϱ (kg) is eq. 11, or the constrained ϱ_S (``_schur_inertia``): both
        come from G = PᵀΛ⁽⁻¹⁾P for P = (0, n) or [(0, n) | Q] (Q: the free
        directions), as one product W·vec(Λ⁽⁻¹⁾) with W = Pᵀ ⊗ Pᵀ cached per
        normal.

        ``wrench`` is None when the law applies the paper's pure force
        f·(0, n). With ``hold_reaction`` (constrained ϱ_S) it is (weights,
        rows), whose product is the task wrench per newton of F_IMP,
        (0, n) + r (6 values; formed only when a force acts): r is the
        reaction
        that rigid virtual constraints on the held directions S would add,
        Λ(n₆ − Q·Λ_QQ⁻¹Λ_Qn)/ϱ_S − n₆. The wrench has normal component 1, none
        along Q, and gives no acceleration along S, so its normal
        acceleration is exactly 1/ϱ_S. ΛP comes from the same product
        (rows Pᵀ ⊗ I of W).

        Where held world axes are not orthogonal to n and the free axes
        reach it (``HOLD_AS_IS``), the held axes are held as they are:
        ``_held_inertia`` with k = 1, its wrench per newton LU·z as
        (z, LUᵀ)."""
        if self._use_constrained and self._held_axes:
            c = n.tolist()
            if any(abs(c[a]) > 1e-12 for a in self._held_axes):
                N = n.reshape(3, 1)
                w = self._as_is_weight(N)
                if w > 0.0:
                    G, LU, Z = self._held_inertia(N, Lambda, w)
                    return 1.0 / G[0][0], (None if LU is None
                                           else (Z[0], LU.T))
        key = n.tobytes()
        basis = self._inertia_basis.get(key)
        if basis is None:
            if len(self._inertia_basis) >= _CACHED_NORMALS:
                # Normals change per simulation (SetParams) or along a
                # curved surface: keep the cache bounded.
                self._inertia_basis.clear()
            n6 = np.concatenate([np.zeros(3), n])  # (0, n): Drake's order
            if self._use_constrained:
                Q = _free_basis(self._held.S, n)[_PAPER_ORDER]
                P = np.column_stack([n6, Q])
                W = np.kron(P.T, P.T)
                if self._hold_reaction:
                    W = np.vstack([W, np.kron(P.T, _EYE6)])
                m = P.shape[1]
            else:
                W, m = np.kron(n6, n6), 1
            basis = self._inertia_basis[key] = W, m
        W, m = basis
        if not self._use_constrained:  # eq. 11; Λ⁻¹ is C-ordered
            return 1.0 / float(np.dot(W, Lambda_inv.ravel())), None
        # Λ is a Fortran-ordered view: column-major vec without a copy.
        Y = np.dot(W, Lambda.ravel("F"))
        G = Y[:m * m].tolist()  # m = 1 + q columns of P
        if not self._hold_reaction:
            return _schur_inertia(G), None
        # (n₆ + r) = Λ(n₆ − Q c)/ϱ_S with c = Λ_QQ⁻¹Λ_Qn: the columns of ΛP
        # (rows m² on of Y) weighted by (1, −c)/ϱ_S.
        rho, c = _schur_and_coefficients(G)
        inverse = 1.0 / rho
        weights = [inverse]
        for ck in c:
            weights.append(-ck * inverse)
        return rho, (weights, Y[m * m:].reshape(m, 6))

    def _clip(self, tau, tau_prev, diag):
        """Rate limit (if any), then the effort limits; flags saturation."""
        if self._max_step is not None and tau_prev is not None:
            tau = np.minimum(np.maximum(tau, tau_prev - self._max_step),
                             tau_prev + self._max_step)
        # |τ_i| > limit_i in one pass over floats: cheaper than numpy's
        # abs/compare/any on 7 values.
        for t, limit in zip(tau.tolist(), self._effort_list):
            if t > limit or t < -limit:
                diag[_DIAG["saturated"]] = 1.0
                return np.minimum(np.maximum(tau, self._neg_effort),
                                  self._effort)
        return tau

"""The TOPP on one grid: bounds, presolve, pins, program, diagnosis.

The public entry point is :func:`kinteach_drake.plan.topp.solve_topp`; the
docstring of :mod:`kinteach_drake.plan.topp` describes the method.

On a grid 0 = s_0 < … < s_K = 1 with b_k = ṡ²(s_k): the path dynamics at
the grid points, τ = m a + c b + g with m = M q′, c = M q″ + C(q, q′) q′
and g = −τ_g, and the contact rows nᵀ J_tra; the bounds on b from the joint
velocity limit (eq. 14: b ≤ q̇_max,i² / q′_i²) and the contact approach
speed limit (eq. 15: (nᵀ J_tra q′)² b ≤ ζ̇_max²); the rows of the torque and
acceleration limits at both ends of every interval with that interval's
a_k = (b_{k+1} − b_k)/(2Δs_k); the maximum velocity curve and the
propagation of acceleration bounds; the presolve; the pins and their
certificate; the MathematicalProgram (the LP objective, or the paper's
traversal time with rotated Lorentz cones, Verscheure et al. 2009); the
diagnosis of an infeasible problem; the slack; and ``solve_grid``, which
builds and solves all of it on one grid.

TOPPError and ConstraintSlack are defined here and re-exported by
kinteach_drake.plan.topp (the same objects).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import scipy.optimize
import scipy.sparse
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import (ClarabelSolver, MathematicalProgram, OsqpSolver,
                             RotatedLorentzConeConstraint, SolutionResult,
                             SolverOptions)

from kinteach_drake import robot
from kinteach_drake.errors import KinteachError
from kinteach_drake.plan.path import JointPath
from kinteach_drake.robot import NUM_JOINTS

# Clarabel: its default tolerances, stated; iterative refinement off (the LP
# is well scaled, and refinement costs a third of the solve time).
CLARABEL_OPTIONS = {
    "tol_gap_abs": 1e-8,
    "tol_gap_rel": 1e-8,
    "tol_feas": 1e-8,
    "iterative_refinement_enable": 0,
}
# OSQP (LP objective only, first order): solution polishing makes the answer
# exact once the active set is found; where torque binds along most of the
# path it needs many iterations (benchmarks/RESULTS.md). Clarabel is the
# default.
OSQP_OPTIONS = {
    "eps_abs": 1e-6,
    "eps_rel": 1e-6,
    "polishing": 1,
    "max_iter": 100000,
}
# A constraint is reported as binding where its normalised slack is below this.
BINDING_SLACK = 1e-4
# Rounds of bound propagation (each tightens the acceleration bounds).
PROPAGATION_ROUNDS = 2
# Pins are tried when at least this fraction of the grid qualifies; a pin
# is certified when its multiplier is ≤ this times the largest gradient
# entry of the objective (solver tolerance).
PIN_MIN_FRACTION = 0.1
CERTIFICATE_TOL = 1e-6
# After the solve every limit is checked, also those the presolve dropped
# (they hold by construction): a violation beyond this (units of the limit)
# rejects the pins, or, without pins, is a solver failure.
VERIFY_SLACK = 1e-6


class TOPPError(KinteachError):
    """The TOPP cannot be solved: infeasible limits or a solver failure.

    Attributes:
        index: the first grid index where the problem fails (None when the
            solver failed without an infeasibility).
        constraint: which constraint cannot be met: "velocity", "torque",
            "acceleration", "contact_speed", "end_speed" or "solver".
        joint: the joint (1..7) for joint limits, else None.
    """

    def __init__(self, message: str, *, index: int | None, constraint: str,
                 joint: int | None = None):
        super().__init__(message)
        self.index = index
        self.constraint = constraint
        self.joint = joint


@dataclasses.dataclass(frozen=True)
class ConstraintSlack:
    """Normalised slack 1 − |value|/limit of one constraint family.

    Attributes:
        name: "velocity", "torque", "acceleration" or "contact_speed".
        values: (K+1,) slack at each grid point, the smallest over the joints
            and over the (one or two) intervals meeting there; NaN where the
            family does not apply (contact_speed away from contacts).
        minimum: the smallest slack (negative: a violation).
        index: the grid index of the smallest slack.
        binding: grid indices where the slack is below BINDING_SLACK.
    """

    name: str
    values: np.ndarray
    minimum: float
    index: int
    binding: np.ndarray


# ---------------------------------------------------------------------------
# Path dynamics


def path_dynamics(plant, q, dq, ddq, context=None):
    """(m, c, g) of path_torque_coefficients, and the mass matrices M(q)
    (N, 7, 7) and the velocity products C(q, q′)q′ (N, 7) they come from."""
    if context is None:
        context = plant.CreateDefaultContext()
    n = q.shape[0]
    x = np.hstack([q, dq])
    mass = np.empty((n, NUM_JOINTS, NUM_JOINTS))
    bias = np.empty((n, NUM_JOINTS))
    gravity = np.empty((n, NUM_JOINTS))
    set_state = plant.SetPositionsAndVelocities
    calc_mass = plant.CalcMassMatrix
    calc_bias = plant.CalcBiasTerm
    calc_gravity = plant.CalcGravityGeneralizedForces
    for k, x_k in enumerate(x):
        set_state(context, x_k)
        mass[k] = calc_mass(context)
        bias[k] = calc_bias(context)
        gravity[k] = calc_gravity(context)
    m = np.einsum("kij,kj->ki", mass, dq)
    c = np.einsum("kij,kj->ki", mass, ddq) + bias
    return m, c, -gravity, mass, bias


def contact_terms(plant, q, dq, normals, context):
    """(ζ′ (N,), the rows nᵀ J_tra (N, 7), NaN for an unknown normal)."""
    tcp = robot.GetTcpFrame(plant)
    base = plant.GetFrameByName(
        "fr3_link0", plant.GetModelInstanceByName(robot.FR3_MODEL_NAME))
    n = q.shape[0]
    jacobians = np.empty((n, 3, NUM_JOINTS))
    set_positions = plant.SetPositions
    jacobian = plant.CalcJacobianTranslationalVelocity
    origin, world = np.zeros(3), plant.world_frame()
    for k in range(n):
        set_positions(context, q[k])
        jacobians[k] = jacobian(context, JacobianWrtVariable.kV, tcp, origin,
                                world, base)
    v = np.einsum("kij,kj->ki", jacobians, dq)
    out = np.linalg.norm(v, axis=1)
    rows = np.full((n, NUM_JOINTS), np.nan)
    known = np.array([normal is not None for normal in normals], dtype=bool)
    if known.any():
        directions = np.array([normal for normal in normals
                               if normal is not None], dtype=float)
        rows[known] = np.einsum("ki,kij->kj", directions, jacobians[known])
        out[known] = np.sum(directions * v[known], axis=1)
    return out, rows


def velocity_in_direction(limits, q, dq):
    """The joint speed limit (N, 7), rad/s, in the direction of q′ (ṡ ≥ 0):
    the constant q̇_max, and with a position-dependent formula
    (``limits.velocity_formula``) the smaller of the two at q."""
    if limits.velocity_formula is None:
        return np.broadcast_to(limits.velocity, q.shape).copy()
    # the formula's upper limit where q′ ≥ 0, minus its lower one elsewhere
    # (Fr3VelocityFormula.upper/lower, evaluated on the one side needed)
    formula = limits.velocity_formula
    room = np.sqrt(np.maximum(0.0, 2.0 * formula.deceleration * np.where(
        dq >= 0, formula.q_max - q, q - formula.q_min)))
    speed = np.minimum(formula.velocity, np.maximum(0.0, room
                                                    - formula.offset))
    return np.minimum(limits.velocity, speed)


# ---------------------------------------------------------------------------
# Problem data


def _contact_grid_indices(path: JointPath, s: np.ndarray):
    """(grid index, contact) of each contact: the knot index when the grid is
    the knots, else the grid point nearest to the contact's s."""
    on_knots = s.shape == path.s.shape and np.array_equal(s, path.s)
    out = []
    for contact in path.contacts:
        if on_knots:
            index = contact.index
        else:
            index = int(np.argmin(np.abs(s - contact.s)))
        out.append((index, contact))
    return out


@dataclasses.dataclass
class _Rows:
    """One family of rows lower ≤ α b_k + β b_{k+1} ≤ upper: the limit at both
    ends (axis 1: 0 at s_k, 1 at s_{k+1}) of each interval k, per joint;
    arrays (K, 2, 7) in units of the limit. ``m``, ``c``, ``g`` (K+1, 7) are
    the per-point coefficients of |m a + c b + g| ≤ 1, also in units of the
    limit."""

    name: str
    alpha: np.ndarray
    beta: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    m: np.ndarray
    c: np.ndarray
    g: np.ndarray

    def value(self, b):
        """α b_k + β b_{k+1}, (K, 2, 7)."""
        return self.alpha * b[:-1, None, None] + self.beta * b[1:, None, None]


def _interval_rows(name, m, c, g, limit, ds) -> _Rows:
    """Rows of |m a + c b + g| ≤ limit with a_k = (b_{k+1} − b_k)/(2Δs_k),
    at s_k and s_{k+1} with the interval's a (interpolation scheme)."""
    scale = 1.0 / limit
    m, c, g = m * scale, c * scale, g * scale
    h = (0.5 / ds)[:, None]
    K = ds.shape[0]
    alpha = np.empty((K, 2, NUM_JOINTS))
    beta = np.empty((K, 2, NUM_JOINTS))
    alpha[:, 0] = c[:-1] - m[:-1] * h
    beta[:, 0] = m[:-1] * h
    alpha[:, 1] = -m[1:] * h
    beta[:, 1] = c[1:] + m[1:] * h
    gs = np.stack([g[:-1], g[1:]], axis=1)
    return _Rows(name, alpha, beta, -1.0 - gs, 1.0 - gs, m, c, g)


def _acceleration_bounds(rows_list, lo, hi):
    """Valid bounds amin_k ≤ a_k ≤ amax_k for every feasible point: each row
    |m a + c b + g| ≤ 1 at s_p bounds a for every b in [lo_p, hi_p] (its
    bound is linear in b, so extreme at lo_p or hi_p); both intervals that
    meet at s_p are bound by it."""
    n = lo.shape[0]
    amax = np.full(n, np.inf)
    amin = np.full(n, -np.inf)
    for rows in rows_list:
        m, c, g = rows.m, rows.c, rows.g
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(m != 0.0, 1.0 / m, 0.0)
        ends = []
        for b in (lo, hi):
            cb = c * b[:, None]
            up = (1.0 - g - cb) * inv   # the m a ≤ … side divided by m
            dn = (-1.0 - g - cb) * inv
            ends.append((np.maximum(up, dn), np.minimum(up, dn)))
        point_max = np.maximum(ends[0][0], ends[1][0])
        point_min = np.minimum(ends[0][1], ends[1][1])
        free = m == 0.0
        point_max[free] = np.inf
        point_min[free] = -np.inf
        amax = np.minimum(amax, point_max.min(axis=1))
        amin = np.maximum(amin, point_min.max(axis=1))
    return (np.minimum(amax[:-1], amax[1:]), np.maximum(amin[:-1], amin[1:]))


def _needed_lines(F0, F1, cap):
    """For lines y ≤ f_i(x) on an interval, given by their values F0 at its
    start and F1 at its end, (K, L) (inf: no line), and the cap y ≤ cap
    (K,): the lines that min(cap, lines) needs. A line is dropped when it is
    above the cap, or above the envelope of the two lines that are lowest at
    the ends (checked at the ends and at the kinks of that envelope, where
    their difference, a convex function, is smallest) — exact, never a line
    that could bind."""
    K = F0.shape[0]
    ar = np.arange(K)
    above = np.minimum(F0, F1) >= cap[:, None]
    j0 = np.argmin(F0, axis=1)
    j1 = np.argmin(F1, axis=1)
    a0, b0 = F0[ar, j0], F1[ar, j0]
    a1, b1 = F0[ar, j1], F1[ar, j1]

    def crossing(p0, p1, q0, q1):
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (p0 - q0) / ((p0 - q0) - (p1 - q1))
        return np.clip(np.nan_to_num(t, nan=0.0, posinf=1.0, neginf=0.0),
                       0.0, 1.0)

    ts = np.stack([np.zeros(K), np.ones(K), crossing(a0, b0, a1, b1),
                   crossing(a0, b0, cap, cap), crossing(a1, b1, cap, cap)],
                  axis=1)
    envelope = np.minimum(np.minimum(a0[:, None] + (b0 - a0)[:, None] * ts,
                                     a1[:, None] + (b1 - a1)[:, None] * ts),
                          cap[:, None])
    floor = envelope - 1e-12 * (1.0 + np.abs(envelope))
    with np.errstate(invalid="ignore"):
        lines = F0[:, :, None] + (F1 - F0)[:, :, None] * ts[:, None, :]
        dominated = np.all(lines >= floor[:, None, :], axis=2)
    keep = ~(above | dominated)
    keep[ar, j0] = ~above[ar, j0]
    keep[ar, j1] = ~above[ar, j1]
    return keep & np.isfinite(F0)


def _presolve(rows_list, lo, hi, intervals=None):
    """The sides of the rows that the box lo ≤ b ≤ hi and the other rows of
    the same interval do not already imply; [(upper mask, lower mask)] of
    (K, 2, 7) per family. In the (b_k, b_{k+1}) plane each row is an upper
    and a lower line for b_{k+1} over b_k ∈ [lo_k, hi_k]; see _needed_lines.
    Typically 90 % of the sides go. Only the intervals selected by the
    boolean (K,) ``intervals`` are looked at (the others get empty masks).
    """
    K = lo.shape[0] - 1
    sel = np.arange(K) if intervals is None else np.flatnonzero(intervals)
    n = sel.size
    alpha = np.concatenate([r.alpha[sel].reshape(n, -1) for r in rows_list],
                           1)
    beta = np.concatenate([r.beta[sel].reshape(n, -1) for r in rows_list], 1)
    lower = np.concatenate([r.lower[sel].reshape(n, -1) for r in rows_list],
                           1)
    upper = np.concatenate([r.upper[sel].reshape(n, -1) for r in rows_list],
                           1)
    pos = beta > 0
    flat = beta == 0
    inv = 1.0 / np.where(flat, 1.0, beta)
    top = np.where(pos, upper, lower)  # α x + β y ≤ top ⇔ y ≤ (top − α x)/β
    bottom = np.where(pos, lower, upper)
    x0, x1 = lo[sel, None], hi[sel, None]
    with np.errstate(invalid="ignore"):
        up0 = np.where(flat, np.inf, (top - alpha * x0) * inv)
        up1 = np.where(flat, np.inf, (top - alpha * x1) * inv)
        # lower lines y ≥ g(x), as −y ≤ −g(x)
        dn0 = np.where(flat, np.inf, (alpha * x0 - bottom) * inv)
        dn1 = np.where(flat, np.inf, (alpha * x1 - bottom) * inv)
    keep_top = _needed_lines(np.nan_to_num(up0, nan=np.inf),
                             np.nan_to_num(up1, nan=np.inf), hi[sel + 1])
    keep_bottom = _needed_lines(np.nan_to_num(dn0, nan=np.inf),
                                np.nan_to_num(dn1, nan=np.inf), -lo[sel + 1])
    # rows that do not involve b_{k+1} (β = 0) are kept as they are
    up_side = (np.where(pos, keep_top, keep_bottom) | flat) & \
        np.isfinite(upper)
    lo_side = (np.where(pos, keep_bottom, keep_top) | flat) & \
        np.isfinite(lower)
    out, start = [], 0
    for rows in rows_list:
        width = rows.alpha[0].size
        up_mask = np.zeros(rows.alpha.shape, dtype=bool)
        lo_mask = np.zeros(rows.alpha.shape, dtype=bool)
        up_mask[sel] = up_side[:, start:start + width].reshape(
            (n,) + rows.alpha.shape[1:])
        lo_mask[sel] = lo_side[:, start:start + width].reshape(
            (n,) + rows.alpha.shape[1:])
        out.append((up_mask, lo_mask))
        start += width
    return out


def _max_velocity_curve(rows_list, hi):
    """The largest b ≤ hi at each grid point for which some a satisfies all
    rows there (TOPP's maximum velocity curve; a valid bound, since a_k and
    a_{k−1} both must). Row i allows a ∈ [l_i(b), r_i(b)], affine in b; each
    pair needs l_i(b) ≤ r_j(b)."""
    l0, l1, r0, r1, b_max = [], [], [], [], hi.copy()
    for rows in rows_list:
        m, c, g = rows.m, rows.c, rows.g
        free = m == 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(free, 0.0, 1.0 / m)
            # rows with m = 0 bound b directly: |c b + g| ≤ 1
            direct = np.where(c > 0, (1.0 - g) / c,
                              np.where(c < 0, (-1.0 - g) / c, np.inf))
        b_max = np.minimum(b_max, np.min(np.where(free, direct, np.inf),
                                         axis=1))
        pos = m > 0
        # a = (±1 − g − c b)/m; which end is the lower depends on sign(m)
        lo_const = np.where(pos, -1.0 - g, 1.0 - g) * inv
        hi_const = np.where(pos, 1.0 - g, -1.0 - g) * inv
        slope = -c * inv
        big = np.where(free, -np.inf, lo_const)
        l0.append(big)
        r0.append(np.where(free, np.inf, hi_const))
        l1.append(np.where(free, 0.0, slope))
        r1.append(np.where(free, 0.0, slope))
    l0, l1 = np.concatenate(l0, axis=1), np.concatenate(l1, axis=1)
    r0, r1 = np.concatenate(r0, axis=1), np.concatenate(r1, axis=1)
    sigma = l1[:, :, None] - r1[:, None, :]
    kappa = l0[:, :, None] - r0[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = np.where(sigma > 0, -kappa / sigma, np.inf)
    bound = np.where(np.isnan(bound), np.inf, bound)
    return np.minimum(b_max, bound.min(axis=(1, 2)))


def _propagate(lo, hi, ds, amax, amin):
    """Tightens the upper bounds hi with b_{k+1} ≤ b_k + 2Δs_k amax_k
    (forward) and b_k ≤ b_{k+1} − 2Δs_k amin_k (backward); valid for every
    feasible b. Both recurrences u_{k+1} = min(hi_{k+1}, u_k + d_k) are
    solved at once: u_k = C_k + min_{j ≤ k} (hi_j − C_j), C = cumsum(d)."""
    cap = 2.0 * float(np.max(hi)) + 1.0  # a step this large never binds
    d = np.clip(2.0 * ds * amax, -cap, cap)
    C = np.concatenate([[0.0], np.cumsum(d)])
    u = np.minimum(hi, C + np.minimum.accumulate(hi - C))
    e = np.clip(-2.0 * ds * amin, -cap, cap)
    E = np.concatenate([[0.0], np.cumsum(e)])
    back = np.minimum.accumulate((u + E)[::-1])[::-1] - E
    return np.minimum(u, back)


@dataclasses.dataclass
class _Problem:
    s: np.ndarray
    ds: np.ndarray
    lo: np.ndarray  # box of b, with the end values pinned
    hi: np.ndarray
    u: np.ndarray  # hi tightened by _propagate (the program's upper bound)
    b_upper: np.ndarray  # min(b_velocity, b_contact)
    b_velocity: np.ndarray
    b_contact: np.ndarray
    contact_indices: np.ndarray
    contact_coeff: np.ndarray
    dq: np.ndarray
    rows: list
    m: np.ndarray | None
    c: np.ndarray | None
    g: np.ndarray | None


def contact_windows(path, s, limits):
    """[(s_lo, s_hi, normal)] per contact: the s range of its grid point and
    the j neighbours on each side on the grid ``s`` (the limit applies at
    every grid point in it, also at points inserted later)."""
    if limits.contact_speed is None or not path.contacts:
        return []
    K = s.shape[0] - 1
    j = limits.contact_neighbors
    kinds = ("touchdown",) if limits.contact_limit_at == "touchdowns" else \
        ("touchdown", "liftoff")
    return [(s[max(0, index - j)], s[min(K, index + j)], contact.normal)
            for index, contact in _contact_grid_indices(path, s)
            if contact.kind in kinds]


def contact_points(windows, s):
    """Indices of the points of ``s`` inside a contact window and the normal
    at each (a known normal wins over an unknown one where windows
    overlap)."""
    normal_at = {}
    for lo, hi, normal in windows:
        for k in np.flatnonzero((s >= lo) & (s <= hi)).tolist():
            if k not in normal_at or normal_at[k] is None:
                normal_at[k] = normal
    idx = np.array(sorted(normal_at), dtype=int)
    return idx, [normal_at[k] for k in idx.tolist()]


@dataclasses.dataclass
class _Terms:
    """The path and its dynamics at the grid points ``s``: q′, q″ (N, 7);
    the torque coefficients m, c, g (N, 7) with the mass matrices (N, 7, 7)
    and C(q, q′)q′ (N, 7) they come from (None without a torque limit); the
    contact points (indices) and their ζ′."""

    s: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    m: np.ndarray | None
    c: np.ndarray | None
    g: np.ndarray | None
    mass: np.ndarray | None
    bias: np.ndarray | None
    contact_idx: np.ndarray
    contact_coeff: np.ndarray
    contact_rows: np.ndarray
    velocity: np.ndarray | None = None  # (N, 7) limit in the direction of q′
    tcp_coeff: np.ndarray | None = None  # (N,) ‖J_tra q′‖, m


class _PointStore:
    """Values of ``compute(s)`` (a tuple of arrays over the points s) at
    points of the path, each point computed once; ``seconds`` accumulates
    the time spent computing."""

    def __init__(self, compute):
        self.compute = compute
        self.seconds = 0.0
        self._blocks = []  # (s, values)
        self._where = {}   # s → (block, row), for the blocks indexed
        self._indexed = 0

    def _index(self):
        for i in range(self._indexed, len(self._blocks)):
            x = self._blocks[i][0].tolist()
            self._where.update(zip(x, zip([i] * len(x), range(len(x)))))
        self._indexed = len(self._blocks)

    def _add(self, s):
        tic = time.perf_counter()
        values = self.compute(s)
        self.seconds += time.perf_counter() - tic
        self._blocks.append((s, values))
        return values

    def get(self, s):
        """The values at the points ``s`` (1-D), in that order."""
        s = np.asarray(s, dtype=float).ravel()
        if not self._blocks:  # nothing known yet
            unique, inverse = np.unique(s, return_inverse=True)
            values = self._add(unique)
            if unique.size == s.size and np.array_equal(unique, s):
                return values
            return tuple(v[inverse] for v in values)
        self._index()
        keys = s.tolist()
        where = self._where
        new = [x for x in dict.fromkeys(keys) if x not in where]
        if new:
            self._add(np.array(new))
            self._index()
        at = np.array([where[x] for x in keys], dtype=int).reshape(-1, 2)
        out = []
        for j in range(len(self._blocks[0][1])):
            first = self._blocks[at[0, 0]][1][j]
            value = np.empty((s.size,) + first.shape[1:])
            for i in np.unique(at[:, 0]).tolist():
                mine = at[:, 0] == i
                value[mine] = self._blocks[i][1][j][at[mine, 1]]
            out.append(value)
        return tuple(out)


class Evaluator:
    """Dynamics and contact coefficients at points of the path, each point
    computed once: check points evaluated exactly and then inserted into the
    grid are not computed again."""

    def __init__(self, path, limits, plant, context, windows):
        self.path, self.limits = path, limits
        self.windows = windows
        self._dynamics = _PointStore(lambda x: path_dynamics(
            plant, path.position(x), path.velocity(x), path.acceleration(x),
            context))

        def zeta(x):
            _, normals = contact_points(windows, x)
            return contact_terms(plant, path.position(x), path.velocity(x),
                                 normals, context)
        self._contact = _PointStore(zeta)
        self._tcp = _PointStore(lambda x: contact_terms(
            plant, path.position(x), path.velocity(x), [None] * len(x),
            context))

    @property
    def seconds(self) -> float:
        """Time spent computing dynamics and contact coefficients, s."""
        return (self._dynamics.seconds + self._contact.seconds
                + self._tcp.seconds)

    def dynamics(self, s):
        """(m, c, g, mass, bias) at the points ``s`` (1-D)."""
        return self._dynamics.get(s)

    def contact(self, s):
        """ζ′ = nᵀ J_tra q′ at the points ``s``, each inside a contact
        window (its normal is the window's)."""
        return self._contact.get(s)[0]

    def grid(self, s) -> _Terms:
        """Everything the program needs on the grid ``s``."""
        path, limits = self.path, self.limits
        dq, ddq = path.velocity(s), path.acceleration(s)
        m = c = g = mass = bias = None
        if limits.torque is not None or limits.torque_rate is not None:
            m, c, g, mass, bias = self.dynamics(s)
        contact_idx, _ = contact_points(self.windows, s)
        contact_coeff, contact_rows = self._contact.get(s[contact_idx]) \
            if contact_idx.size else (np.zeros(0), np.zeros((0, NUM_JOINTS)))
        velocity = velocity_in_direction(limits, path.position(s), dq)
        tcp = self._tcp.get(s)[0] if limits.tcp_speed is not None else None
        return _Terms(s, dq, ddq, m, c, g, mass, bias, contact_idx,
                      contact_coeff, contact_rows, velocity, tcp)


def _build_problem(s, limits, dq, ddq, m, c, g, contact_idx, contact_coeff,
                   velocity=None, tcp_coeff=None):
    ds = np.diff(s)
    if velocity is None:
        velocity = limits.velocity
    with np.errstate(divide="ignore"):
        # eq. 14: b ≤ q̇_max,i² / q′_i² (q̇_max,i at q where it depends on q)
        b_velocity = np.min((velocity / np.abs(dq)) ** 2, axis=1)
        if tcp_coeff is not None:  # ‖J_tra q′‖² b ≤ v_tcp²
            b_velocity = np.minimum(b_velocity,
                                    limits.tcp_speed ** 2 / tcp_coeff ** 2)
    if not np.all(np.isfinite(b_velocity)):
        k = int(np.flatnonzero(~np.isfinite(b_velocity))[0])
        raise ValueError(
            f"path: q′ = 0 at grid index {k} (s = {s[k]:.6g}), a stop on the "
            "path, where no velocity limit bounds ṡ; parameterize the path "
            "by arc length (JointPath.from_knots does) or remove the stop")
    b_contact = np.full(s.shape, np.inf)
    if contact_idx.size:
        with np.errstate(divide="ignore"):
            # eq. 15: (nᵀ J_tra q′)² b ≤ ζ̇_max²
            b_contact[contact_idx] = limits.contact_speed ** 2 / \
                contact_coeff ** 2
    b_upper = np.minimum(b_velocity, b_contact)
    lo = np.zeros_like(b_upper)
    hi = b_upper.copy()
    lo[0] = hi[0] = limits.sd_start ** 2
    lo[-1] = hi[-1] = limits.sd_end ** 2
    rows = []
    if limits.torque is not None:
        rows.append(_interval_rows("torque", m, c, g, limits.torque, ds))
    if limits.acceleration is not None:
        rows.append(_interval_rows("acceleration", dq, ddq,
                                   np.zeros_like(dq), limits.acceleration, ds))
    return _Problem(s=s, ds=ds, lo=lo, hi=hi, u=hi, b_upper=b_upper,
                    b_velocity=b_velocity, b_contact=b_contact,
                    contact_indices=contact_idx, contact_coeff=contact_coeff,
                    dq=dq, rows=rows, m=m, c=c, g=g)


def _bound_source(problem, k):
    return "contact_speed" if problem.b_contact[k] < problem.b_velocity[k] \
        else "velocity"


def _check_bounds(problem, limits):
    """Fixed end speeds inside their bounds; no interior point forced to
    rest (that would make the traversal time unbounded)."""
    K = problem.s.shape[0] - 1
    for k, name in ((0, "sd_start"), (K, "sd_end")):
        value = getattr(limits, name) ** 2
        if value > problem.b_upper[k] * (1 + 1e-9):
            source = _bound_source(problem, k)
            raise TOPPError(
                f"{name}: ṡ = {getattr(limits, name):.6g} 1/s at grid index "
                f"{k} exceeds the {source} limit there (ṡ ≤ "
                f"{np.sqrt(problem.b_upper[k]):.6g} 1/s); lower {name}",
                index=k, constraint=source)
    zero = np.flatnonzero(problem.b_upper[1:-1] <= 0.0)
    if zero.size:
        k = int(zero[0]) + 1
        source = _bound_source(problem, k)
        hint = ("give contact_speed > 0" if source == "contact_speed" else
                "check the limits")
        raise TOPPError(
            f"{source}: a limit of 0 at grid index {k} (s = "
            f"{problem.s[k]:.6g}) forces the robot to stop on the path, so "
            f"the traversal time is unbounded; {hint}",
            index=k, constraint=source)


_SOLVERS: dict = {}


def solver_and_options(name):
    """(solver, SolverOptions) for ``name``, made once."""
    if name not in _SOLVERS:
        if name == "clarabel":
            solver, table = ClarabelSolver(), CLARABEL_OPTIONS
        else:
            solver, table = OsqpSolver(), OSQP_OPTIONS
        options = SolverOptions()
        for key, value in table.items():
            options.SetOption(solver.solver_id(), key, value)
        _SOLVERS[name] = (solver, options)
    return _SOLVERS[name]


def _safe_acceleration(rows_list, u):
    """For each interval, the accelerations a that satisfy all its rows for
    every b_k ∈ [0, u_k] and b_{k+1} ∈ [0, u_{k+1}] (rows are affine in b, so
    b = 0 and b = u suffice): (a_hi, a_lo), empty where a_hi < a_lo."""
    n = u.shape[0]
    a_hi = np.full(n, np.inf)
    a_lo = np.full(n, -np.inf)
    for rows in rows_list:
        m, c, g = rows.m, rows.c, rows.g
        free = m == 0.0
        inv = np.where(free, 0.0, 1.0 / np.where(free, 1.0, m))
        for b in (np.zeros(n), u):
            value = c * b[:, None] + g
            up = (1.0 - value) * inv
            dn = (-1.0 - value) * inv
            ok = np.abs(value) <= 1.0
            a_hi = np.minimum(a_hi, np.where(
                free, np.where(ok, np.inf, -np.inf),
                np.maximum(up, dn)).min(1))
            a_lo = np.maximum(a_lo, np.where(
                free, np.where(ok, -np.inf, np.inf),
                np.minimum(up, dn)).max(1))
    return np.minimum(a_hi[:-1], a_hi[1:]), np.maximum(a_lo[:-1], a_lo[1:])


def _pin_candidates(problem):
    """Interior grid points where the optimum is expected at its upper bound
    u: a profile ramped up and down with safe accelerations (valid for any
    speed below u) reaches u there. A guess, certified after the solve; None
    when too few points qualify."""
    n = problem.lo.shape[0]
    if problem.rows:
        a_hi, a_lo = _safe_acceleration(problem.rows, problem.u)
        p = _propagate(problem.lo, problem.u, problem.ds, a_hi, a_lo)
        bad = a_hi < a_lo
        for rows in problem.rows:
            v = rows.value(np.maximum(p, 0.0))
            bad |= np.any((v > rows.upper) | (v < rows.lower), axis=(1, 2))
        bad_points = np.zeros(n, dtype=bool)
        bad_points[:-1] |= bad
        bad_points[1:] |= bad
        for _ in range(2):
            bad_points[1:] |= bad_points[:-1].copy()
            bad_points[:-1] |= bad_points[1:].copy()
    else:
        p = problem.u
        bad_points = np.zeros(n, dtype=bool)
    pinned = (p >= problem.u * (1.0 - 1e-12)) & ~bad_points & \
        (problem.u > 0.0)
    # The ends are fixed; a pin next to one shares its rows with a fixed
    # point, which leaves their multipliers undetermined (degenerate).
    pinned[:2] = pinned[-2:] = False
    return pinned if pinned.sum() >= PIN_MIN_FRACTION * n else None


class _Program:
    """The MathematicalProgram over b (the unpinned grid points), with the
    sides selected by ``masks`` as one sparse linear constraint in units of
    the limit. Pinned points hold b = u and are constants."""

    def __init__(self, problem, objective, solver, masks, pinned=None):
        lo, u, ds = problem.lo, problem.u, problem.ds
        n = lo.shape[0]
        self.problem, self.objective = problem, objective
        free = np.ones(n, dtype=bool) if pinned is None else ~pinned
        self.free = free
        index = np.flatnonzero(free)
        column = np.full(n, -1)
        column[index] = np.arange(index.size)
        fixed = np.where(free, 0.0, u)
        self.fixed = fixed
        self.prog = prog = MathematicalProgram()
        self.x = x = prog.NewContinuousVariables(index.size, "b")
        prog.AddBoundingBoxConstraint(lo[index], u[index], x)
        # the selected sides with at least one free end
        alphas, betas, lows, ups, ks = [], [], [], [], []
        for rows, (up_mask, lo_mask) in zip(problem.rows, masks):
            sel = (up_mask | lo_mask) & (free[:-1] | free[1:])[:, None, None]
            if not np.any(sel):
                continue
            idx = np.nonzero(sel)
            alphas.append(rows.alpha[idx])
            betas.append(rows.beta[idx])
            lows.append(np.where(lo_mask[idx], rows.lower[idx], -np.inf))
            ups.append(np.where(up_mask[idx], rows.upper[idx], np.inf))
            ks.append(idx[0])
        self.binding = None
        self.num_rows = 0
        if ks:
            k = np.concatenate(ks)
            alpha, beta = np.concatenate(alphas), np.concatenate(betas)
            constant = alpha * fixed[k] + beta * fixed[k + 1]
            self.row_k, self.row_alpha, self.row_beta = k, alpha, beta
            r = np.arange(k.size)
            left, right = free[k], free[k + 1]
            A = scipy.sparse.csc_matrix(
                (np.concatenate([alpha[left], beta[right]]),
                 (np.concatenate([r[left], r[right]]),
                  np.concatenate([column[k[left]], column[k[right] + 1]]))),
                shape=(k.size, index.size))
            self.binding = prog.AddLinearConstraint(
                A, np.concatenate(lows) - constant,
                np.concatenate(ups) - constant, x)
            self.num_rows = int(sum(np.count_nonzero(np.isfinite(v))
                                    for v in lows + ups))
        if objective == "lp":
            # Σ w_k b_k with trapezoid weights (≈ ∫ b ds, independent of K).
            w = np.zeros(n)
            w[:-1] += 0.5 * ds
            w[1:] += 0.5 * ds
            self.weights = w
            prog.AddLinearCost(-w[index], 0.0, x)
            if solver == "osqp":
                # Drake's OSQP wrapper requires a quadratic cost; a zero one
                # keeps the problem an LP.
                prog.AddQuadraticCost(np.zeros((1, 1)), np.zeros(1), x[:1])
            return
        # Paper's objective: min Σ 2Δs_k d_k, d_k ≥ 1/(e_k + e_{k+1}),
        # e_k ≤ √b_k, as rotated Lorentz cones (Verscheure et al. 2009).
        # Intervals with both ends pinned add a constant and are left out.
        e = prog.NewContinuousVariables(index.size, "e")
        root = RotatedLorentzConeConstraint(  # b_k · 1 ≥ e_k²
            np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]]),
            np.array([0.0, 1.0, 0.0]))
        root_vars = np.stack([x, e], axis=1)
        for i in range(index.size):
            prog.AddConstraint(root, root_vars[i])
        both = free[:-1] & free[1:]
        one = free[:-1] ^ free[1:]
        intervals = np.flatnonzero(both | one)
        d = prog.NewContinuousVariables(intervals.size, "d")
        inverse = RotatedLorentzConeConstraint(  # d_k (e_k + e_{k+1}) ≥ 1
            np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0], [0.0, 0.0, 0.0]]),
            np.array([0.0, 0.0, 1.0]))
        select = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
        root_u = np.sqrt(u)
        for j, k in enumerate(intervals):
            if both[k]:
                prog.AddConstraint(inverse, [d[j], e[column[k]],
                                             e[column[k + 1]]])
            else:  # d_k (e_free + √u_pinned) ≥ 1
                kf, kp = (k, k + 1) if free[k] else (k + 1, k)
                prog.AddRotatedLorentzConeConstraint(
                    select, np.array([0.0, root_u[kp], 1.0]),
                    [d[j], e[column[kf]]])
        prog.AddLinearCost(2.0 * ds[intervals], 0.0, d)

    def solution(self, result):
        b = self.fixed.copy()
        b[self.free] = result.GetSolution(self.x)
        return b

    def certified(self, result, b):
        """True when b (with its pinned points) is optimal for the problem
        without pins: each pin must act as the upper bound b_k ≤ u_k, i.e.
        its multiplier ∂f/∂b_k − Σ_r λ_r A_rk (Drake's sign convention,
        ∇f = Σ λ ∇g) must be ≤ 0. Then b satisfies the KKT conditions of
        the convex problem without pins."""
        pinned = ~self.free
        ds = self.problem.ds
        if self.objective == "lp":
            grad = -self.weights
        else:
            root = np.sqrt(np.maximum(b, 0.0))
            term = ds / (root[:-1] + root[1:]) ** 2
            with np.errstate(divide="ignore"):
                grad = -(np.concatenate([term, [0.0]])
                         + np.concatenate([[0.0], term])) / root
        contribution = np.zeros_like(b)
        if self.binding is not None:
            lam = result.GetDualSolution(self.binding)
            contribution += np.bincount(self.row_k, lam * self.row_alpha,
                                        minlength=b.size)
            contribution[1:] += np.bincount(
                self.row_k, lam * self.row_beta, minlength=b.size - 1)
        multiplier = grad[pinned] - contribution[pinned]
        scale = np.max(np.abs(grad[np.isfinite(grad)]))
        return bool(np.all(multiplier <= CERTIFICATE_TOL * scale))


# ---------------------------------------------------------------------------
# Diagnosis of an infeasible problem


def _step_range(rows_at, x_range, y_box, over_x=False):
    """Range of y (or x when over_x) on the polygon x ∈ x_range, y ∈ y_box,
    lower ≤ α x + β y ≤ upper; None when empty. ``rows_at`` is a list of
    (α, β, lower, upper) arrays."""
    A, ub = [], []
    for alpha, beta, lower, upper in rows_at:
        ok = np.isfinite(upper)
        A.append(np.stack([alpha[ok], beta[ok]], 1))
        ub.append(upper[ok])
        ok = np.isfinite(lower)
        A.append(-np.stack([alpha[ok], beta[ok]], 1))
        ub.append(-lower[ok])
    A = np.concatenate(A) if A else np.zeros((0, 2))
    ub = np.concatenate(ub) if ub else np.zeros(0)
    bounds = [tuple(x_range), tuple(y_box)]
    out = []
    for sign in (1.0, -1.0):
        cost = np.array([sign, 0.0]) if over_x else np.array([0.0, sign])
        res = scipy.optimize.linprog(cost, A_ub=A if len(ub) else None,
                                     b_ub=ub if len(ub) else None,
                                     bounds=bounds, method="highs")
        if res.status != 0:
            return None
        out.append(res.x[0] if over_x else res.x[1])
    return out[0], out[1]


def _relative_slack(rows_at):
    """Tolerance-padded copies of the rows (infeasibility by a hair is
    numerical noise, not a finding)."""
    return [(a, b, lo - 1e-9, up + 1e-9) for a, b, lo, up in rows_at]


def _rows_of_interval(problem, k, skip=(), ends=(0, 1)):
    """The rows of interval k as (α, β, lower, upper) arrays, without the
    (family, end, joint) groups in ``skip``."""
    out = []
    for rows in problem.rows:
        for end in ends:
            for joint in range(NUM_JOINTS):
                if (rows.name, end, joint) in skip:
                    continue
                out.append((rows.alpha[k, end, joint:joint + 1],
                            rows.beta[k, end, joint:joint + 1],
                            rows.lower[k, end, joint:joint + 1],
                            rows.upper[k, end, joint:joint + 1]))
    return _relative_slack(out)


def _culprit(problem, k, feasible):
    """Which constraint group of interval k, when removed, makes the step
    feasible: (grid index, constraint, joint). One joint at one end first,
    then one joint at both ends (reported at s_{k+1}); joint None when no
    single joint is to blame (the index is then s_k if its rows alone
    cannot be met, else s_{k+1})."""
    for rows in problem.rows:
        for end in (0, 1):
            for joint in range(NUM_JOINTS):
                skip = {(rows.name, end, joint)}
                if feasible(_rows_of_interval(problem, k, skip=skip)):
                    return k + end, rows.name, joint + 1
    for rows in problem.rows:
        for joint in range(NUM_JOINTS):
            skip = {(rows.name, 0, joint), (rows.name, 1, joint)}
            if feasible(_rows_of_interval(problem, k, skip=skip)):
                return k + 1, rows.name, joint + 1
    name = "/".join(r.name for r in problem.rows) or "velocity"
    at_start = not feasible(_rows_of_interval(problem, k, ends=(0,)))
    return (k if at_start else k + 1), name, None


def _diagnose(problem, limits):
    """Finds the first grid index that cannot be reached (forward
    reachability of the 1-D sets of feasible b, then backward from the end)
    and raises the TOPPError naming it."""
    s, lo, hi = problem.s, problem.lo, problem.hi
    K = s.shape[0] - 1
    if problem.g is not None and limits.torque is not None:
        over = np.abs(problem.g) > limits.torque
        if np.any(over):
            k, i = np.argwhere(over)[0]
            raise TOPPError(
                f"torque: the limit of joint {i + 1} ({limits.torque[i]:.4g} "
                f"N·m) is below its gravity load ({abs(problem.g[k, i]):.4g} "
                f"N·m) at grid index {k} (s = {s[k]:.6g}); the problem is "
                f"infeasible: raise the torque limit",
                index=int(k), constraint="torque", joint=int(i) + 1)

    def fail(index, constraint, joint, why):
        where = f" limit of joint {joint}" if joint else \
            " limits (of several joints together)"
        raise TOPPError(
            f"{constraint}: the{where} cannot be met at grid index "
            f"{index} (s = {s[index]:.6g}): {why}; relax the "
            f"{constraint} limit or change the path",
            index=int(index), constraint=constraint, joint=joint)

    def limiting(joint, family):
        if family is None:
            return "the torque/acceleration limits"
        return f"the {family} limit" + (f" of joint {joint}" if joint else
                                        "s of several joints together")

    reach = [(lo[0], hi[0])]
    for k in range(K):
        y_box = (lo[k + 1], hi[k + 1])
        rows_k = _rows_of_interval(problem, k)
        step = _step_range(rows_k, reach[k], y_box)
        if step is None:
            x_range = reach[k]

            def feasible(rows_at):
                return _step_range(rows_at, x_range, y_box) is not None
            index, family, joint = _culprit(problem, k, feasible)
            unbounded = _step_range(rows_k, x_range, (0.0, np.inf))
            if unbounded is None:  # the rows alone cannot be met
                fail(index, family, joint,
                     "no path speed reachable from the start satisfies it")
            if problem.rows and unbounded[0] > y_box[1]:
                # too fast: a speed bound there cannot be reached in time
                source = _bound_source(problem, k + 1)
                raise TOPPError(
                    f"{source}: the limit at grid index {k + 1} (s = "
                    f"{s[k + 1]:.6g}) cannot be met: "
                    f"{limiting(joint, family)} cannot slow the path down "
                    f"to it in time; relax one of them or lower sd_start",
                    index=k + 1, constraint=source)
            name = "end_speed" if k + 1 == K else family
            raise TOPPError(
                f"{name}: ṡ = {np.sqrt(y_box[0]):.6g} 1/s at grid index "
                f"{k + 1} (s = {s[k + 1]:.6g}) cannot be reached: "
                f"{limiting(joint, family)} cannot speed the path up to it",
                index=k + 1, constraint=name, joint=joint)
        reach.append((min(step), max(step)))
    back = (lo[K], hi[K])
    for k in range(K - 1, -1, -1):
        x_box = (lo[k], hi[k])
        step = _step_range(_rows_of_interval(problem, k), x_box, back,
                           over_x=True)
        if step is None:
            y_range = back

            def feasible(rows_at):
                return _step_range(rows_at, x_box, y_range,
                                   over_x=True) is not None
            index, constraint, joint = _culprit(problem, k, feasible)
            fail(index, constraint, joint,
                 "the path cannot be slowed down to the end speed from here")
        back = (min(step), max(step))
    end_ok = reach[K][0] - 1e-9 <= lo[K] <= reach[K][1] + 1e-9
    if not end_ok:
        constraint = "/".join(r.name for r in problem.rows) or "velocity"
        raise TOPPError(
            f"end_speed: ṡ = {limits.sd_end:.6g} 1/s at s = 1 (grid index "
            f"{K}) cannot be reached under the {constraint} limits "
            f"(reachable ṡ there: {np.sqrt(max(reach[K][0], 0)):.6g} to "
            f"{np.sqrt(max(reach[K][1], 0)):.6g} 1/s)",
            index=K, constraint="end_speed")
    return None


# ---------------------------------------------------------------------------
# Slack


def constraint_slack(problem, limits, b, a):
    K = problem.s.shape[0] - 1
    out = {}
    sd = np.sqrt(b)

    def family(name, values):
        k = int(np.nanargmin(values))
        binding = np.flatnonzero(values < BINDING_SLACK)
        out[name] = ConstraintSlack(name, values, float(values[k]), k,
                                    binding)

    family("velocity", np.min(1.0 - np.abs(problem.dq) * sd[:, None]
                              / limits.velocity, axis=1))
    for rows in problem.rows:
        value = rows.alpha * b[:-1, None, None] + rows.beta * b[1:, None, None]
        # value is in units of the limit; |τ|/τ_max = |value + g/τ_max|.
        offset = 0.5 * (rows.lower + rows.upper)
        ratio = np.abs(value - offset)
        per_point = np.full(K + 1, -np.inf)
        per_point[:-1] = np.max(ratio[:, 0], axis=1)
        per_point[1:] = np.maximum(per_point[1:], np.max(ratio[:, 1], axis=1))
        family(rows.name, 1.0 - per_point)
    if problem.contact_indices.size:
        values = np.full(K + 1, np.nan)
        idx = problem.contact_indices
        values[idx] = 1.0 - np.abs(problem.contact_coeff) * sd[idx] / \
            limits.contact_speed
        family("contact_speed", values)
    return out


# ---------------------------------------------------------------------------
# Solving on one grid


@dataclasses.dataclass
class _GridSolution:
    problem: _Problem
    b: np.ndarray
    a: np.ndarray
    rows_total: int
    rows_kept: int
    solves: int
    pinned: int
    build_time: float
    solve_time: float


def solve_grid(terms, limits, objective, solver, *, presolve: bool = True,
               pins: bool = True) -> _GridSolution:
    """The program on the grid of ``terms``, built and solved; without
    ``presolve`` every finite torque/acceleration row is kept, without
    ``pins`` no grid point is pinned to its upper bound (both are exact
    speed-ups: the answer is the same)."""
    started = time.perf_counter()
    s = terms.s
    problem = _build_problem(s, limits, terms.dq, terms.ddq, terms.m,
                             terms.c, terms.g, terms.contact_idx,
                             terms.contact_coeff, terms.velocity,
                             terms.tcp_coeff)
    _check_bounds(problem, limits)
    u = problem.hi
    if problem.rows:
        u = np.maximum(_max_velocity_curve(problem.rows, u), problem.lo)
        u[0], u[-1] = problem.hi[0], problem.hi[-1]
    for _ in range(PROPAGATION_ROUNDS if problem.rows else 0):
        amax, amin = _acceleration_bounds(problem.rows, problem.lo, u)
        u = _propagate(problem.lo, u, problem.ds, amax, amin)
    if np.any(u < problem.lo - 1e-12 * (1.0 + problem.lo)):
        _diagnose(problem, limits)
    problem.u = np.maximum(u, problem.lo)
    rows_total = 2 * sum(rows.alpha.size for rows in problem.rows)
    pinned = _pin_candidates(problem) if pins else None
    the_solver, options = solver_and_options(solver)
    build_time = time.perf_counter() - started
    solve_time = 0.0
    solves = 0
    # First with the pins (if any); if they cannot be certified, or left a
    # limit violated, without them. The presolve is exact, so the problem
    # without pins needs no further check; it is checked anyway.
    attempts = [pinned, None] if pinned is not None else [None]
    for pins in attempts:
        tic = time.perf_counter()
        if not problem.rows:
            masks = []
        elif not presolve:
            masks = [(np.isfinite(rows.upper), np.isfinite(rows.lower))
                     for rows in problem.rows]
        elif pins is None:
            masks = _presolve(problem.rows, problem.lo, problem.u)
        else:
            masks = _presolve(problem.rows, problem.lo, problem.u,
                              intervals=~(pins[:-1] & pins[1:]))
        program = _Program(problem, objective, solver, masks, pins)
        toc = time.perf_counter()
        result = the_solver.Solve(program.prog, None, options)
        solve_time += time.perf_counter() - toc
        build_time += toc - tic
        solves += 1
        tic = time.perf_counter()
        ok = result.get_solution_result() == SolutionResult.kSolutionFound
        if ok:
            b = program.solution(result)
            worst = max((max(np.max(rows.value(b) - rows.upper),
                             np.max(rows.lower - rows.value(b)))
                         for rows in problem.rows), default=-np.inf)
            ok = worst <= VERIFY_SLACK and (
                pins is None or program.certified(result, b))
        build_time += time.perf_counter() - tic
        if ok:
            break
        if pins is None:
            status = result.get_solution_result()
            if status == SolutionResult.kSolutionFound:
                raise TOPPError(
                    f"solver: a limit is violated by {worst:.3g} (units of "
                    f"the limit) at the {solver} solution; try the other "
                    f"solver", index=None, constraint="solver")
            _diagnose(problem, limits)
            raise TOPPError(
                f"solver: {solver} failed ({status.name}) although the "
                f"limits are feasible; try the other solver or objective",
                index=None, constraint="solver")
    rows_kept = program.num_rows
    pinned_count = int(np.count_nonzero(~program.free))
    b = np.clip(b, problem.lo, problem.u)
    a = np.diff(b) / (2.0 * problem.ds)
    both_zero = np.flatnonzero((b[:-1] <= 0.0) & (b[1:] <= 0.0))
    if both_zero.size:
        k = int(both_zero[0])
        raise TOPPError(
            f"solver: the path speed is 0 on the whole interval {k}–{k + 1} "
            f"(s = {s[k]:.6g}); the limits leave no motion there",
            index=k, constraint="solver")
    return _GridSolution(problem, b, a, rows_total, rows_kept, solves,
                         pinned_count, build_time, solve_time)

"""The smooth profile: a C¹ ṡ²(s) under jerk and torque-rate limits, by
sequential convex programming.

The public entry point is :func:`kinteach_drake.plan.topp.solve_topp`
(``profile="smooth"``, the default); the docstring of
:mod:`kinteach_drake.plan.topp` describes the method.

Unknowns on the grid: b_k = ṡ² and a_k = s̈ at every grid point. Between
grid points s̈ is linear in s, so b is quadratic and C¹:
b_{k+1} − b_k = Δs_k (a_k + a_{k+1}), and a′ = (a_{k+1} − a_k)/Δs_k is
constant on the interval. From rest (b = 0 at an end) the first interval is
the constant-s⃛ ramp s = s_0 + J t³/6: b = b_1 u^{4/3} with u = (s − s_0)/Δs,
s̈ = ⅔ (b_1/Δs) u^{1/3}, s⃛ = (2/9) b_1^{3/2}/Δs² (the last interval the same
backwards), which ties a_1 = ⅔ b_1/Δs_0 and makes every limit on that
interval a bound on b_1 alone.

Constraints, each at every grid point (the margin: limits × (1 − margin)):
- velocity (eq. 14, constant or position dependent), contact approach speed
  (eq. 15), TCP speed: bounds on b;
- acceleration q′a + q″b and torque m a + c b + g: linear rows;
- jerk q⃛ = √b (q′a′ + 3q″a + q‴b) and torque rate
  τ̇ = √b (m a′ + (m′ + 2c) a + c′ b + g′), at both ends of every interval
  with its a′: √b · L(a′, a, b) ≤ r, i.e. L ≤ r/√b, convex–concave. The
  concave side r/√b is replaced by its tangent at the previous iterate b̄,
  r (3/2 b̄^{−1/2} − ½ b̄^{−3/2} b) ≤ r/√b, an inner approximation: every
  iterate is feasible and the objective cannot decrease (Debrouwere et al.,
  T-RO 2013);
- 0 ≤ b inside every interval, and b below the velocity bound: the
  middle Bernstein coefficient of the quadratic, b_k + a_k Δs_k, lies in
  [0, the smallest bound on the interval] (b stays inside the convex hull
  of its Bernstein coefficients).

m′, c′, g′ come from the grid's dynamics: M′, (C(q, q′)q′)′ and g′ are the
chords of M, C(q, q′)q′ and g over the interval, and q′, q″, q‴ are the
spline's (m′ = M′q′ + Mq″, c′ = M′q″ + Mq‴ + (Cq′)′).

Rows are generated as needed: the program holds the rows within
ACTIVE_RATIO of their limit at the current iterate, the acceleration row
of the joint whose s̈ weighs most at every grid point and, for jerk and
torque rate, the row of the joint whose a′ weighs most on every interval
(the acceleration rows between grid points, which the check between grid
points holds, only where a solution exceeds them);
after each solve every row is evaluated (the true √b · L for jerk and
torque rate); violated rows join and the program is solved again. The
sparse program is built once per grid and its coefficients are updated
(``UpdateCoefficients``).

The first linearization point is the warm start (the bang-bang profile)
with its isolated near-stops filled to the lower neighbour; on a refined
grid it is the previous profile, with its s̈.

Stopping rule: the SCP stops when an iteration improves Σ w_k b_k by less
than the tolerance (relative), or when the next one cannot, to first
order: relinearized at the new iterate b, each √b row's right side rises
there by Δ = φ(b) − φ̃(b) ≥ 0 (φ = b^{−1/2} convex, φ̃ its tangent at the
old point), and the optimum of the LP by at most Σ |λ| Δ (λ: the rows'
multipliers; an LP's optimum is concave in its right sides). The tangents
also tilt, so this is a first-order estimate, not a bound: on the seeded
benchmark path it predicts the second iteration's gain to 1 % (1.950e-5
predicted, 1.961e-5 made), and one iteration suffices there.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import scipy.sparse
from pydrake.solvers import MathematicalProgram, SolutionResult

from kinteach_drake.plan._program import (BINDING_SLACK, ConstraintSlack,
                                          TOPPError, contact_points,
                                          velocity_in_direction)
from kinteach_drake.robot import NUM_JOINTS

# A row enters the program when its value at the current iterate is above
# this fraction of its (margined) limit.
ACTIVE_RATIO = 0.9
# With a violated row, the rows of its family this many grid points around
# it join the program.
ACTIVE_REACH = 4
# Rows are checked at the solution to this (units of the limit).
ROW_SLACK = 1e-7
# The linearization point never goes below this fraction of the largest b̄.
LINEARIZATION_FLOOR = 1e-9
# b_k / max b below this counts as this in the objective's weights.
WEIGHT_FLOOR = 1e-6
# Acceleration rows also at these fractions of every interval (they join
# the program where needed; the check between grid points holds them).
INNER_FRACTIONS = (0.25, 0.5, 0.75)
# Sample points on a rest interval (the constant-s⃛ ramp), u ∈ (0, 1].
RAMP_SAMPLES = 12


@dataclasses.dataclass
class SmoothData:
    """The path on the grid for the smooth profile: the _Terms of the grid
    and what the jerk and torque-rate rows need (all (K, 7) per interval,
    ``*0`` at s_k, ``*1`` at s_{k+1})."""

    terms: object
    ds: np.ndarray
    jerk0: np.ndarray  # q‴ just inside the interval at s_k
    jerk1: np.ndarray  # q‴ just inside the interval at s_{k+1}
    velocity: np.ndarray  # (N, 7) the velocity limit in the direction of q′
    b_bound: np.ndarray  # (N,) velocity, contact, TCP bounds on b (margined)
    mid_bound: np.ndarray  # (K,) bound on b_k + a_k Δs_k
    dq_in: np.ndarray  # (len(INNER_FRACTIONS), K, 7) q′ inside intervals
    ddq_in: np.ndarray  # the same for q″
    dm0: np.ndarray | None = None
    dm1: np.ndarray | None = None
    dc0: np.ndarray | None = None
    dc1: np.ndarray | None = None
    dg: np.ndarray | None = None


def third_derivatives(path, s):
    """q‴ of the spline just inside each interval of the grid ``s``, at its
    start and at its end ((K, 7) each): constant inside a cubic piece."""
    ds = np.diff(s)
    eps = 1e-7 * ds
    return (path.spline(s[:-1] + eps, 3), path.spline(s[1:] - eps, 3))


def dynamics_slopes(terms, jerk0, jerk1):
    """(m′, c′) at both ends of each interval and g′ (K, 7): chords of M,
    C(q, q′)q′ and g, the spline's q′, q″, q‴."""
    ds = np.diff(terms.s)[:, None]
    mass, bias, g = terms.mass, terms.bias, terms.g
    dmass = (mass[1:] - mass[:-1]) / ds[:, :, None]
    dbias = (bias[1:] - bias[:-1]) / ds
    dq, ddq = terms.dq, terms.ddq
    mv = np.einsum

    def at(p, jerk):
        M = mass[p]
        dm = mv("kij,kj->ki", dmass, dq[p]) + mv("kij,kj->ki", M, ddq[p])
        dc = mv("kij,kj->ki", dmass, ddq[p]) + mv("kij,kj->ki", M, jerk) \
            + dbias
        return dm, dc

    K = ds.shape[0]
    dm0, dc0 = at(np.arange(K), jerk0)
    dm1, dc1 = at(np.arange(1, K + 1), jerk1)
    return dm0, dm1, dc0, dc1, (g[1:] - g[:-1]) / ds


@dataclasses.dataclass
class _Family:
    """Rows |α·x + γ| ≤ 1 over x = [b, a] of one limit, at points or
    interval ends: ``A`` sparse (n, 2N), γ (n,), and for the √b rows the
    index ``p`` of the b they carry (None: plain linear rows)."""

    name: str
    A: scipy.sparse.csr_matrix
    gamma: np.ndarray
    p: np.ndarray | None
    joint: np.ndarray
    where: np.ndarray  # grid index each row is reported at
    tag: np.ndarray | None = None  # which kind of row at that point
    # the row that bounds the path's s̈ (acceleration: the joint whose a
    # weighs most at each point) or a′ (√b rows: on each interval) most
    strong: np.ndarray | None = None
    # rows between grid points, which the check holds (not the program)
    inner: bool = False

    def keys(self, s):
        """An int64 key per row — its point's s, joint and kind — that
        names the same row on a refined grid."""
        tag = np.zeros(self.joint.size, dtype=np.int64) if self.tag is None \
            else self.tag
        return (np.round(s[self.where] * 2.0 ** 40).astype(np.int64) * 64
                + self.joint.astype(np.int64) * 8 + tag)

    def value(self, x):
        """|value|/limit of every row at x (the true one for √b rows)."""
        v = self.A @ x + self.gamma
        if self.p is not None:
            v = v * np.sqrt(np.maximum(x[self.p], 0.0))
        return np.abs(v)


def _rows(cols, values, N):
    """A CSR matrix (rows, 2N) from the columns and values of each row,
    (rows, nnz) arrays, columns increasing along each row."""
    rows, nnz = cols.shape
    return scipy.sparse.csr_matrix(
        (values.ravel(), cols.ravel(), np.arange(0, rows * nnz + 1, nnz)),
        shape=(rows, 2 * N))


def _point_family(name, N, points, alpha_a, beta_b, gamma, limit,
                  strong=False):
    """Rows (α a_p + β b_p + γ)/limit at the ``points`` (n,), per joint;
    ``strong``: mark the row of the joint whose a weighs most at each
    point."""
    n = points.size
    scale = 1.0 / limit
    p = np.repeat(points, NUM_JOINTS)
    A = _rows(np.stack([p, N + p], axis=1),
              np.stack([(beta_b * scale).ravel(), (alpha_a * scale).ravel()],
                       axis=1), N)
    marked = None
    if strong:
        weight = np.abs(alpha_a * scale)
        marked = (weight == np.max(weight, axis=1, keepdims=True)).ravel()
    return _Family(name, A, (gamma * scale).ravel(), None,
                   np.tile(np.arange(NUM_JOINTS), n), p, strong=marked)


def _inner_acceleration_family(N, ks, data, limit):
    """Rows q̈/limit at the fractions INNER_FRACTIONS λ of the intervals
    ``ks``: q′_λ a(λ) + q″_λ b(λ) with a(λ) = (1 − λ) a_k + λ a_{k+1} and
    b(λ) = b_k + Δs ((2λ − λ²) a_k + λ² a_{k+1}) (linear in b_k, a_k,
    a_{k+1})."""
    ds = data.ds[ks][:, None]
    n = ks.size
    k = np.repeat(ks, NUM_JOINTS)
    cols, values = [], []
    for j, lam in enumerate(INNER_FRACTIONS):
        dq, ddq = data.dq_in[j][ks] / limit, data.ddq_in[j][ks] / limit
        values.append(np.stack([
            ddq.ravel(), ((1 - lam) * dq + (2 * lam - lam * lam) * ds
                          * ddq).ravel(),
            (lam * dq + lam * lam * ds * ddq).ravel()], axis=1))
        cols.append(np.stack([k, N + k, N + k + 1], axis=1))
    m = len(INNER_FRACTIONS)
    return _Family("acceleration", _rows(np.concatenate(cols),
                                         np.concatenate(values), N),
                   np.zeros(m * n * NUM_JOINTS), None,
                   np.tile(np.arange(NUM_JOINTS), m * n), np.tile(k, m),
                   np.repeat(np.arange(1, m + 1), n * NUM_JOINTS),
                   inner=True)


def _end_family(name, N, ks, ds, mu0, nu0, rho0, kappa0, mu1, nu1, rho1,
                kappa1, limit):
    """Rows L/limit at both ends of the intervals ``ks``, with
    L = μ (a_{k+1} − a_k)/Δs + ν a_p + ρ b_p + κ (to be multiplied by √b_p):
    coefficients (n, 7) for the end at s_k (``*0``) and at s_{k+1}."""
    scale = 1.0 / limit
    blocks = []
    for end, (mu, nu, rho, kappa) in enumerate(((mu0, nu0, rho0, kappa0),
                                                (mu1, nu1, rho1, kappa1))):
        n = ks.size
        k = np.repeat(ks, NUM_JOINTS)
        p = k + end
        h = np.repeat(1.0 / ds[ks], NUM_JOINTS)
        m = (mu * scale).ravel() * h
        nu_ = (nu * scale).ravel()
        # columns b_p, a_k, a_{k+1}; a_p is a_k (end 0) or a_{k+1}
        A = _rows(np.stack([p, N + k, N + k + 1], axis=1),
                  np.stack([(rho * scale).ravel(), -m + nu_ * (end == 0),
                            m + nu_ * (end == 1)], axis=1), N)
        weight = np.abs(mu * scale)
        # one row per interval: a′ is one number there
        strong = (weight == np.max(weight, axis=1, keepdims=True)) & \
            (end == 0)
        blocks.append((A, (kappa * scale).ravel(), p,
                       np.tile(np.arange(NUM_JOINTS), n), strong.ravel()))
    return _Family(name, scipy.sparse.vstack([b[0] for b in blocks],
                                             format="csr"),
                   np.concatenate([b[1] for b in blocks]),
                   np.concatenate([b[2] for b in blocks]),
                   np.concatenate([b[3] for b in blocks]),
                   np.concatenate([b[2] for b in blocks]),
                   np.repeat([0, 1], blocks[0][2].size),
                   np.concatenate([b[4] for b in blocks]))


def _rest_bound(data, limits, end, margin, path):
    """The largest b at the grid point next to a rest end (end 0: the
    first interval, 1: the last) for which every limit holds on the
    constant-s⃛ ramp (sampled at RAMP_SAMPLES points, the dynamics linear
    between the interval's ends)."""
    terms = data.terms
    K = terms.s.shape[0] - 1
    k = 0 if end == 0 else K - 1
    ds = data.ds[k]
    sign = 1.0 if end == 0 else -1.0
    u = np.linspace(1.0 / RAMP_SAMPLES, 1.0, RAMP_SAMPLES)
    # λ: position in the interval from s_k; u measured from the rest end
    lam = u if end == 0 else 1.0 - u
    sigma = terms.s[k] + lam * ds
    q, dq, ddq = (path.position(sigma), path.velocity(sigma),
                  path.acceleration(sigma))
    jerk = path.spline(np.clip(sigma, terms.s[k] + 1e-7 * ds,
                               terms.s[k + 1] - 1e-7 * ds), 3)
    U = u[:, None]
    f = 1.0 - margin
    bounds = [np.inf]
    # velocity: |q′| √b u^{2/3} ≤ v(q)
    v = velocity_in_direction(limits, q, dq) * f
    with np.errstate(divide="ignore"):
        bounds.append(np.min((v / (np.abs(dq) * U ** (2 / 3))) ** 2))
    # acceleration: b (±⅔ q′ u^{1/3}/Δs + q″ u^{4/3})
    acc = sign * (2 / 3) * dq * U ** (1 / 3) / ds + ddq * U ** (4 / 3)
    if limits.acceleration is not None:
        with np.errstate(divide="ignore"):
            bounds.append(np.min(limits.acceleration * f / np.abs(acc)))
    # jerk: b^{3/2} (q‴ u² ± 2 q″ u/Δs + (2/9) q′/Δs²)
    if limits.jerk is not None:
        j = jerk * U ** 2 + sign * 2.0 * ddq * U / ds + (2 / 9) * dq / ds ** 2
        with np.errstate(divide="ignore"):
            bounds.append(np.min((limits.jerk * f / np.abs(j)) ** (2 / 3)))
    if terms.mass is not None:
        L = lam[:, None, None]
        M = (1 - L) * terms.mass[k] + L * terms.mass[k + 1]
        bias = (1 - lam[:, None]) * terms.bias[k] + lam[:, None] * \
            terms.bias[k + 1]
        g = (1 - lam[:, None]) * terms.g[k] + lam[:, None] * terms.g[k + 1]
        m = np.einsum("nij,nj->ni", M, dq)
        c = np.einsum("nij,nj->ni", M, ddq) + bias
        if limits.torque is not None:
            coef = sign * (2 / 3) * m * U ** (1 / 3) / ds + c * U ** (4 / 3)
            T = limits.torque * f
            with np.errstate(divide="ignore", invalid="ignore"):
                room = np.where(coef > 0, T - g, T + g) / np.abs(coef)
            room = np.where(coef == 0, np.inf, room)
            bounds.append(np.min(np.maximum(room, 0.0)))
        if limits.torque_rate is not None:
            dmass = (terms.mass[k + 1] - terms.mass[k]) / ds
            dbias = (terms.bias[k + 1] - terms.bias[k]) / ds
            dm = dq @ dmass.T + np.einsum("nij,nj->ni", M, ddq)
            dc = ddq @ dmass.T + np.einsum("nij,nj->ni", M, jerk) + dbias
            dg = (terms.g[k + 1] - terms.g[k]) / ds
            Q = np.abs((2 / 9) * m / ds ** 2 + sign * (2 / 3) * (dm + 2 * c)
                       * U / ds + dc * U ** 2)
            G = np.abs(dg[None, :] * U ** (2 / 3))
            R = limits.torque_rate * f
            # largest x = √b with Q x³ + G x ≤ R (monotone): Newton from
            # above
            x = np.minimum((R / np.maximum(Q, 1e-300)) ** (1 / 3),
                           R / np.maximum(G, 1e-300))
            for _ in range(30):
                F = Q * x ** 3 + G * x - R
                x = x - F / (3 * Q * x * x + G + 1e-300)
            bounds.append(float(np.min(x)) ** 2)
    return float(min(bounds))


def build_data(path, terms, limits, margin, tcp_speed_coeff=None):
    """The SmoothData of the grid of ``terms`` (bounds margined)."""
    s = terms.s
    ds = np.diff(s)
    jerk0, jerk1 = third_derivatives(path, s)
    f = 1.0 - margin
    q = path.position(s)
    velocity = velocity_in_direction(limits, q, terms.dq)
    with np.errstate(divide="ignore"):
        # eq. 14: b ≤ q̇_max,i² / q′_i²
        bound = np.min((f * velocity / np.abs(terms.dq)) ** 2, axis=1)
    if terms.contact_idx.size:
        with np.errstate(divide="ignore"):
            # eq. 15: (nᵀ J_tra q′)² b ≤ ζ̇_max²
            bound[terms.contact_idx] = np.minimum(
                bound[terms.contact_idx],
                (f * limits.contact_speed) ** 2 / terms.contact_coeff ** 2)
    if tcp_speed_coeff is not None:
        with np.errstate(divide="ignore"):
            bound = np.minimum(bound, (f * limits.tcp_speed) ** 2
                               / tcp_speed_coeff ** 2)
    mid = 0.5 * (s[:-1] + s[1:])
    dq_mid = path.velocity(mid)
    inner = s[:-1, None] + ds[:, None] * np.array(INNER_FRACTIONS)
    dq_in = path.velocity(inner).transpose(1, 0, 2)
    ddq_in = path.acceleration(inner).transpose(1, 0, 2)
    v_mid = velocity_in_direction(limits, path.position(mid), dq_mid)
    with np.errstate(divide="ignore"):
        mid_bound = np.min((f * v_mid / np.abs(dq_mid)) ** 2, axis=1)
    # the middle Bernstein coefficient of b on each interval stays below
    # this: with both ends below their bounds, b stays below the larger
    # (convex hull)
    mid_bound = np.minimum(mid_bound, np.minimum(bound[:-1], bound[1:]))
    data = SmoothData(terms, ds, jerk0, jerk1, velocity, bound, mid_bound,
                      dq_in, ddq_in)
    if terms.mass is not None:
        (data.dm0, data.dm1, data.dc0, data.dc1,
         data.dg) = dynamics_slopes(terms, jerk0, jerk1)
    return data


def _families(data, limits, margin, interior, ends):
    """Every row family: (linear point rows, √b interval-end rows)."""
    terms = data.terms
    N = terms.s.shape[0]
    f = 1.0 - margin
    dq, ddq = terms.dq, terms.ddq
    p = interior
    linear, rooted = [], []
    if limits.acceleration is not None:
        linear.append(_point_family("acceleration", N, p, dq[p], ddq[p],
                                    np.zeros_like(dq[p]),
                                    f * limits.acceleration, strong=True))
    if limits.torque is not None:
        linear.append(_point_family("torque", N, p, terms.m[p], terms.c[p],
                                    terms.g[p], f * limits.torque))
    ks = ends
    if ks.size and limits.acceleration is not None:
        # and inside every interval (q̈ is a cubic in between)
        linear.append(_inner_acceleration_family(
            N, ks, data, f * limits.acceleration))
    if ks.size and limits.jerk is not None:
        zero = np.zeros((ks.size, NUM_JOINTS))
        rooted.append(_end_family(
            "jerk", N, ks, data.ds,
            dq[ks], 3 * ddq[ks], data.jerk0[ks], zero,
            dq[ks + 1], 3 * ddq[ks + 1], data.jerk1[ks], zero,
            f * limits.jerk))
    if ks.size and limits.torque_rate is not None:
        m, c = terms.m, terms.c
        rooted.append(_end_family(
            "torque_rate", N, ks, data.ds,
            m[ks], data.dm0[ks] + 2 * c[ks], data.dc0[ks], data.dg[ks],
            m[ks + 1], data.dm1[ks] + 2 * c[ks + 1], data.dc1[ks],
            data.dg[ks], f * limits.torque_rate))
    return linear, rooted


@dataclasses.dataclass
class SmoothSolution:
    b: np.ndarray
    a: np.ndarray
    iterations: int
    solves: int
    objectives: list
    rows_total: int
    rows_kept: int
    build_time: float
    solve_time: float
    converged: bool
    active_keys: dict  # family name → keys of the rows near their limits
    # per iteration: the gain of the next one that its multipliers predict,
    # relative to its objective (see _predicted_gain)
    gains: list = dataclasses.field(default_factory=list)
    # the row families of the program (units of the margined limits)
    families: list = dataclasses.field(default_factory=list)


def b_warm_weights(warm_b, lo_b, hi_b):
    """The warm start inside the box of b, for the objective's weights; at
    the rest ends (b fixed) its neighbour's value."""
    ref = np.clip(np.asarray(warm_b, dtype=float), lo_b, hi_b)
    if ref.size > 2:
        ref[0] = max(ref[0], ref[1])
        ref[-1] = max(ref[-1], ref[-2])
    return ref


def solve_smooth(path, data, limits, solver_pair, *, warm_b, margin,
                 tolerance, max_iterations, solver_name="clarabel",
                 active_keys=None, warm_a=None, fresh=None):
    """The SCP on one grid, linearized first around ``warm_b`` (N,)
    (with s̈ ``warm_a`` (N,) there, or None: from b's differences;
    ``fresh``: indices of the grid points new since the previous grid);
    returns a SmoothSolution. Stops when the relative improvement of the
    objective Σ w_k b_k is below ``tolerance`` or after
    ``max_iterations``."""
    started = time.perf_counter()
    terms = data.terms
    s = terms.s
    N = s.shape[0]
    K = N - 1
    ds = data.ds
    rest0 = limits.sd_start == 0.0
    rest1 = limits.sd_end == 0.0
    if K < 3 and (rest0 or rest1):
        raise TOPPError("solver: the smooth profile needs at least 4 grid "
                        "points", index=None, constraint="solver")
    # box of b and a
    lo_b = np.zeros(N)
    hi_b = data.b_bound.copy()
    lo_b[0] = hi_b[0] = limits.sd_start ** 2
    lo_b[-1] = hi_b[-1] = limits.sd_end ** 2
    if rest0:
        hi_b[1] = min(hi_b[1], _rest_bound(data, limits, 0, margin, path))
    if rest1:
        hi_b[K - 1] = min(hi_b[K - 1], _rest_bound(data, limits, 1, margin,
                                                   path))
    lo_a = np.full(N, -np.inf)
    hi_a = np.full(N, np.inf)
    if rest0:
        lo_a[0] = hi_a[0] = 0.0
    if rest1:
        lo_a[-1] = hi_a[-1] = 0.0
    # equalities: b_{k+1} − b_k − Δs (a_k + a_{k+1}) = 0 (interior), and
    # the ramps a_1 = ⅔ b_1/Δs_0, a_{K−1} = −⅔ b_{K−1}/Δs_{K−1}
    first = 1 if rest0 else 0
    last = K - 1 if rest1 else K
    ks = np.arange(first, last)
    r = np.arange(ks.size)
    rows = [np.concatenate([r, r, r, r])]
    cols = [np.concatenate([ks + 1, ks, N + ks, N + ks + 1])]
    vals = [np.concatenate([np.ones(ks.size), -np.ones(ks.size),
                            -ds[ks], -ds[ks]])]
    n_eq = ks.size
    if rest0:
        rows.append(np.array([n_eq, n_eq]))
        cols.append(np.array([N + 1, 1]))
        vals.append(np.array([1.0, -(2 / 3) / ds[0]]))
        n_eq += 1
    if rest1:
        rows.append(np.array([n_eq, n_eq]))
        cols.append(np.array([N + K - 1, K - 1]))
        vals.append(np.array([1.0, (2 / 3) / ds[K - 1]]))
        n_eq += 1
    E = scipy.sparse.csc_matrix((np.concatenate(vals), (np.concatenate(rows),
                                np.concatenate(cols))), shape=(n_eq, 2 * N))
    # b ≥ 0 inside every interior interval: b_k + a_k Δs_k ≥ 0
    B = scipy.sparse.csr_matrix((np.concatenate([np.ones(ks.size), ds[ks]]),
                                 (np.concatenate([r, r]),
                                  np.concatenate([ks, N + ks]))),
                                shape=(ks.size, 2 * N))
    interior = np.arange(1 if rest0 else 0, K if rest1 else K + 1)
    linear, rooted = _families(data, limits, margin, interior, ks)
    rows_total = 2 * sum(f.A.shape[0] for f in linear + rooted)

    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(2 * N, "x")
    prog.AddBoundingBoxConstraint(np.concatenate([lo_b, lo_a]),
                                  np.concatenate([hi_b, hi_a]), x)
    prog.AddLinearEqualityConstraint(E, np.zeros(n_eq), x)
    prog.AddLinearConstraint(B.tocsc(), np.zeros(ks.size),
                             data.mid_bound[ks], x)
    w = np.zeros(N)
    w[:-1] += 0.5 * ds
    w[1:] += 0.5 * ds
    # Σ w_k b_k with w_k ∝ Δs alone is blind to a near-stop at a point of
    # short intervals: lowering such a b_k to ≈ 0 costs the sum almost
    # nothing and relaxes its neighbours' jerk rows, but ṡ² then has a
    # double root there and the traversal takes (almost) forever; and the
    # linearization of the √b rows at b̄ ≈ 0 cannot climb back out. The
    # weights are therefore the traversal time's sensitivity −∂T/∂b_k ∝
    # Δs b_k^{−3/2} at the warm start (fixed during the SCP, so each
    # iteration still improves one objective), its ratio floored at
    # WEIGHT_FLOOR of the largest b.
    ref = np.maximum(b_warm_weights(warm_b, lo_b, hi_b), 0.0)
    top = max(float(np.max(ref)), 1e-300)
    w *= np.maximum(ref / top, WEIGHT_FLOOR) ** -1.5
    w /= np.max(w)
    prog.AddLinearCost(np.concatenate([-w, np.zeros(N)]), 0.0, x)
    if solver_name == "osqp":
        prog.AddQuadraticCost(np.zeros((1, 1)), np.zeros(1), x[:1])
    placeholder = scipy.sparse.csc_matrix((1, 2 * N))
    lin_binding = prog.AddLinearConstraint(placeholder, -np.ones(1),
                                           np.ones(1), x)
    root_binding = prog.AddLinearConstraint(placeholder, -np.ones(1),
                                            np.ones(1), x)
    solver, options = solver_pair

    # the current iterate: b̄ from the warm start, ā from b̄'s differences
    b_bar = np.clip(warm_b, lo_b, hi_b)
    if N > 2:
        # the linearization point: the warm start with its isolated dips
        # filled to the lower neighbour. At a sharp corner of a taught
        # path the bang-bang profile nearly stops (b ≈ 1e−11 where the
        # smooth profile passes at 1e−3), and the tangent at b̄, zero at
        # 3 b̄, lets b grow at most threefold per iteration there.
        b_bar[1:-1] = np.maximum(b_bar[1:-1], np.minimum(b_bar[:-2],
                                                         b_bar[2:]))
    x_cur = None
    lin_active = [np.zeros(f.A.shape[0], dtype=bool) for f in linear]
    root_active = [np.zeros(f.A.shape[0], dtype=bool) for f in rooted]
    # the rows near their limit at the warm start (s̈ at a grid point: the
    # mean of the warm start's two intervals) join first
    if warm_a is not None:
        a0 = np.clip(np.asarray(warm_a, dtype=float), lo_a, hi_a)
    else:
        a0 = np.zeros(N)
        slope = np.diff(b_bar) / (2 * ds)
        a0[1:-1] = 0.5 * (slope[:-1] + slope[1:])
    xw = np.concatenate([b_bar, a0])
    # Rows between grid points are held by the check between grid points
    # (at 1 − margin/2); the program takes them only where a solution
    # exceeds them by a quarter of the margin (where the acceleration
    # binds along the path they are many and nearly redundant with the
    # grid points' rows: at K = 3000 they were half the program).
    join = [1.0 + 0.25 * margin if fam.inner else 1.0 + ROW_SLACK
            for fam in linear + rooted]
    for fam, act in zip(linear + rooted, lin_active + root_active):
        if fam.inner:
            continue
        act |= fam.value(xw) > ACTIVE_RATIO
        if fam.strong is not None:
            # where the warm start's s̈ is constant its √b rows are far
            # from their limits, but the LP, free to let s̈ jump there,
            # does so at the edge of the rows it has (without them
            # violations creep outwards, a re-solve each); where it is slow
            # it is far from its acceleration limits, but the LP, without
            # those rows, lets s̈ swing to several times the limit. The rows
            # of the joint whose a′ (a) weighs most on every interval (at
            # every point) prevent both.
            act |= fam.strong
    if active_keys is not None:  # the rows active on the previous grid
        for fam, act in zip(linear + rooted, lin_active + root_active):
            known = active_keys.get(fam.name)
            if known is not None and known.size:
                act |= np.isin(fam.keys(s), known)
    if fresh is not None and fresh.size:
        # the rows at and near the points inserted by the refinement: the
        # profile, free there now, moves most there
        near = np.zeros(N, dtype=bool)
        for shift in (-1, 0, 1):
            near[np.clip(fresh + shift, 0, N - 1)] = True
        for fam, act in zip(linear + rooted, lin_active + root_active):
            act |= near[fam.where]
    objectives, gains = [], []
    build_time = time.perf_counter() - started
    solve_time = 0.0
    solves = 0
    iterations = 0
    converged = False
    while iterations < max_iterations:
        iterations += 1
        floor = LINEARIZATION_FLOOR * max(float(np.max(b_bar)), 1e-300)
        bl = np.maximum(b_bar, floor)
        while True:
            tic = time.perf_counter()
            # linear rows
            As, los, his = [], [], []
            for fam, act in zip(linear, lin_active):
                if act.any():
                    As.append(fam.A[act])
                    los.append(-1.0 - fam.gamma[act])
                    his.append(1.0 - fam.gamma[act])
            if As:
                lin_binding.evaluator().UpdateCoefficients(
                    scipy.sparse.vstack(As).tocsc(), np.concatenate(los),
                    np.concatenate(his))
            # √b rows, linearized at b̄: −φ ≤ L ≤ φ,
            # φ = 3/2 b̄^{−1/2} − ½ b̄^{−3/2} b_p
            As, his, root_p = [], [], []
            for fam, act in zip(rooted, root_active):
                if not act.any():
                    continue
                A = fam.A[act]
                p = fam.p[act]
                g = fam.gamma[act]
                slope = 0.5 * bl[p] ** -1.5
                level = 1.5 / np.sqrt(bl[p])
                n = p.size
                D = scipy.sparse.csr_matrix((slope, (np.arange(n), p)),
                                            shape=(n, 2 * N))
                As += [A + D, -A + D]
                his += [level - g, level + g]
                root_p += [p, p]
            if As:
                Ar = scipy.sparse.vstack(As).tocsc()
                root_binding.evaluator().UpdateCoefficients(
                    Ar, np.full(Ar.shape[0], -np.inf), np.concatenate(his))
            toc = time.perf_counter()
            build_time += toc - tic
            # the current iterate as the initial guess (OSQP warm-starts
            # from it; Clarabel, an interior-point method, ignores it)
            guess = x_cur if x_cur is not None else xw
            result = solver.Solve(prog, np.nan_to_num(guess), options)
            solve_time += time.perf_counter() - toc
            solves += 1
            tic = time.perf_counter()
            if result.get_solution_result() != SolutionResult.kSolutionFound:
                build_time += time.perf_counter() - tic
                if x_cur is not None:
                    # keep the last feasible iterate
                    break
                _fail(result, solver_name)
            x_new = result.GetSolution(x)
            added = False
            for fam, act, level in zip(linear + rooted,
                                       lin_active + root_active, join):
                over = (fam.value(x_new) > level) & ~act
                if over.any():
                    # violations cluster: the rows of the family within
                    # ACTIVE_REACH grid points of each one join
                    near = np.zeros(N + 2 * ACTIVE_REACH + 1)
                    np.add.at(near, fam.where[over], 1.0)
                    near = np.convolve(near, np.ones(2 * ACTIVE_REACH + 1),
                                       "same")[:N]
                    act |= over | (near[fam.where] > 0)
                    added = True
            build_time += time.perf_counter() - tic
            if not added:
                x_cur = x_new
                break
        if result.get_solution_result() != SolutionResult.kSolutionFound:
            break
        objective = float(w @ np.maximum(x_cur[:N], 0.0))
        objectives.append(objective)
        gain = _predicted_gain(result, root_binding, root_p, bl,
                               x_cur[:N], floor) if root_p else 0.0
        gains.append(gain / max(abs(objective), 1e-300))
        b_bar = np.maximum(x_cur[:N], 0.0)
        # rows near their limit at the new iterate join
        for fam, act in zip(rooted, root_active):
            act |= fam.value(x_cur) > ACTIVE_RATIO
        if len(objectives) > 1 and (objectives[-1] - objectives[-2]) <= \
                tolerance * abs(objectives[-2]) or gains[-1] <= tolerance:
            converged = True
            break
        if not rooted:  # no linearization: one solve is the optimum
            converged = True
            break
    rows_kept = 2 * (sum(int(a.sum()) for a in lin_active)
                     + sum(int(a.sum()) for a in root_active))
    b = np.clip(x_cur[:N], lo_b, hi_b)
    a = x_cur[N:].copy()
    if rest0:
        a[0] = 0.0
    if rest1:
        a[-1] = 0.0
    # the rows that bind or nearly do carry over to a refined grid (not
    # those the warm start's errors brought in)
    keys = {}
    for fam, act in zip(linear + rooted, lin_active + root_active):
        near = act & (fam.value(x_cur) > ACTIVE_RATIO)
        keys[fam.name] = np.concatenate([keys.get(fam.name, np.zeros(
            0, dtype=np.int64)), fam.keys(s)[near]])
    return SmoothSolution(b, a, iterations, solves, objectives, rows_total,
                          rows_kept, build_time, solve_time, converged, keys,
                          gains, linear + rooted)


def _predicted_gain(result, binding, root_p, b_lin, b_new, floor):
    """The gain of Σ w_k b_k that the next iteration can make, to first
    order: relinearized at the new iterate, each √b row's right side rises
    there by Δ = φ(b) − φ̃(b) ≥ 0 (φ = b^{−1/2} is convex, so its tangent
    φ̃ at the old point is below it), and the program's optimum by at most
    Σ |λ| Δ for a change of the right sides alone (λ: the multipliers;
    the optimum of an LP is concave in them). The new tangents also tilt,
    so this is an estimate, not a bound."""
    lam = np.abs(result.GetDualSolution(binding))
    p = np.concatenate(root_p)
    old = b_lin[p]
    new = np.maximum(b_new[p], floor)
    delta = new ** -0.5 - (1.5 * old ** -0.5 - 0.5 * old ** -1.5 * new)
    return float(lam @ np.maximum(delta, 0.0))


def _fail(result, solver_name):
    status = result.get_solution_result()
    if solver_name == "osqp":
        raise TOPPError(
            f"solver: OSQP (first order) did not solve the smooth "
            f"profile's LP ({status.name}); use solver='clarabel' (or the "
            f"bang-bang profile with OSQP)", index=None, constraint="solver")
    raise TOPPError(
        f"solver: the smooth profile's program failed ({status.name}) "
        f"although the limits without jerk and torque rate are feasible; "
        f"try other limits or grid", index=None, constraint="solver")


# ---------------------------------------------------------------------------
# Between grid points


def profile_at(s, b, a, sigma, k):
    """b, a and a′ at the points ``sigma`` inside the intervals ``k`` of
    the smooth profile (interior intervals: s̈ linear in s)."""
    ds = s[k + 1] - s[k]
    x = sigma - s[k]
    slope = (a[k + 1] - a[k]) / ds
    return b[k] + 2 * a[k] * x + slope * x * x, a[k] + slope * x, slope


@dataclasses.dataclass
class SmoothCheck:
    bound: dict
    insert: np.ndarray
    converged: bool
    exact_points: int = 0


def _acceleration_peaks(terms, data, b, a, ks):
    """max |q̈| over each interval ``ks`` and where, σ from s_k ((n, 7)
    each): q̈ = q′a + q″b is the cubic c0 + c1 σ + c2 σ² + c3 σ³ with
    c0 = q′a + q″b, c1 = q′a′ + 3q″a + q‴b, c2 = 2q″a′ + 5/2 q‴a,
    c3 = 3/2 q‴a′ (at s_k), largest at an end or where its derivative
    vanishes."""
    ds = data.ds[ks][:, None]
    dq, ddq, jerk = terms.dq[ks], terms.ddq[ks], data.jerk0[ks]
    ak, bk = a[ks][:, None], b[ks][:, None]
    slope = ((a[ks + 1] - a[ks]) / data.ds[ks])[:, None]
    c0 = dq * ak + ddq * bk
    c1 = dq * slope + 3 * ddq * ak + jerk * bk
    c2 = 2 * ddq * slope + 2.5 * jerk * ak
    c3 = 1.5 * jerk * slope

    def value(x):
        return np.abs(c0 + x * (c1 + x * (c2 + x * c3)))

    start, end = value(np.zeros_like(ds)), value(ds)
    out = np.maximum(start, end)
    where = np.where(end > start, np.broadcast_to(ds, out.shape), 0.0)
    # roots of c1 + 2 c2 x + 3 c3 x²
    A, B, C = 3 * c3, 2 * c2, c1
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = np.sqrt(np.maximum(B * B - 4 * A * C, 0.0))
        roots = [np.where(A != 0, (-B + disc) / (2 * A), -C / B),
                 np.where(A != 0, (-B - disc) / (2 * A), np.nan)]
        real = B * B - 4 * A * C >= 0
    for x in roots:
        ok = real & np.isfinite(x) & (x > 0) & (x < ds)
        v = np.where(ok, value(np.where(ok, x, 0.0)), 0.0)
        where = np.where(v > out, x, where)
        out = np.maximum(out, v)
    return out, where


def profile_values(s, b, a, x, rest0, rest1):
    """b = ṡ² of the smooth profile at the points ``x`` (the constant-s⃛
    ramps on rest intervals, quadratic elsewhere)."""
    K = s.shape[0] - 1
    k = np.clip(np.searchsorted(s, x, side="right") - 1, 0, K - 1)
    out, _, _ = profile_at(s, b, a, x, k)
    u = (x - s[k]) / (s[k + 1] - s[k])
    if rest0:
        first = k == 0
        out[first] = b[1] * u[first] ** (4 / 3)
    if rest1:
        end = k == K - 1
        out[end] = b[K - 1] * (1 - u[end]) ** (4 / 3)
    return np.maximum(out, 0.0)


def smooth_slack(data, limits, b, a, rest0, rest1, families=None,
                 margin=0.0):
    """ConstraintSlack per family (1 − |value|/limit at each grid point,
    the true limits, not the margined ones) of the smooth solution;
    ``families``: the program's (in units of the limits × (1 − margin)),
    or None to make them."""
    terms = data.terms
    N = terms.s.shape[0]
    K = N - 1
    if families is None:
        ks = np.arange(1 if rest0 else 0, K - 1 if rest1 else K)
        interior = np.arange(1 if rest0 else 0, K if rest1 else K + 1)
        linear, rooted = _families(data, limits, 0.0, interior, ks)
        families, margin = linear + rooted, 0.0
    x = np.concatenate([b, a])
    out = {}

    def family(name, values):
        k = int(np.nanargmin(values))
        out[name] = ConstraintSlack(name, values, float(values[k]), k,
                                    np.flatnonzero(values < BINDING_SLACK))

    root = np.sqrt(np.maximum(b, 0.0))
    family("velocity", np.min(1.0 - np.abs(terms.dq) * root[:, None]
                              / data.velocity, axis=1))
    for fam in families:
        ratio = np.zeros(N)
        np.maximum.at(ratio, fam.where, (1.0 - margin) * fam.value(x))
        family(fam.name, 1.0 - ratio)
    if terms.contact_idx.size:
        values = np.full(N, np.nan)
        idx = terms.contact_idx
        values[idx] = 1.0 - np.abs(terms.contact_coeff) * root[idx] / \
            limits.contact_speed
        family("contact_speed", values)
    return out


def check_smooth_between(path, data, b, a, limits, sub_points, margin,
                         evaluator, windows, rest0, rest1, screen=True):
    """Every limit at ``sub_points`` check points inside every interior
    interval (the rest intervals are bounded as a whole by the program):
    velocity, acceleration and jerk exact from the spline and the profile;
    torque from the dynamics linear between the grid points (exact where
    that model comes within 2·margin of the limit), torque rate from the
    same model, each first bounded over the whole interval (where the
    bound clears, its check points are not evaluated and the bound counts
    for them; ``screen`` False: every check point); the contact speed
    exact. Returns the largest |value|/limit
    per family (an upper bound where only the interval's bound was
    computed) and the check points to insert where a value exceeds
    1 − margin/2."""
    terms = data.terms
    s = terms.s
    K = s.shape[0] - 1
    first = 1 if rest0 else 0
    last = K - 1 if rest1 else K
    ks = np.arange(first, last)
    out = {}
    exact = 0
    if not ks.size:
        return SmoothCheck(out, np.zeros(0), True)
    n_sub = 2 * sub_points + 1
    lam = np.arange(1, n_sub + 1) / (n_sub + 1)
    ds = data.ds[ks]
    sigma = (s[ks, None] + ds[:, None] * lam).ravel()
    kk = np.repeat(ks, lam.size)
    bb, aa, slope = profile_at(s, b, a, sigma, kk)
    bb = np.maximum(bb, 0.0)
    root = np.sqrt(bb)
    # the path at the check points from its cubic piece (the grid holds
    # the knots, so q‴ is constant on each interval): Taylor at s_k;
    # arrays (intervals, points, 7) reshaped to (points, 7)
    shape = (sigma.size, NUM_JOINTS)
    x = (ds[:, None] * lam)[:, :, None]
    dq0, ddq0, j0 = terms.dq[ks, None], terms.ddq[ks, None], \
        data.jerk0[ks, None]
    q = (path.position(s[ks])[:, None] + x * (dq0 + x * (
        0.5 * ddq0 + j0 * x / 6.0))).reshape(shape)
    dq = (dq0 + x * (ddq0 + 0.5 * j0 * x)).reshape(shape)
    ddq = (ddq0 + j0 * x).reshape(shape)
    jerk = np.repeat(data.jerk0[ks], lam.size, axis=0)
    ratios = {}
    velocity = velocity_in_direction(limits, q, dq)
    ratios["velocity"] = np.max(np.abs(dq) * root[:, None] / velocity, axis=1)
    acc = dq * aa[:, None] + ddq * bb[:, None]
    if limits.acceleration is not None:
        ratios["acceleration"] = np.max(np.abs(acc) / limits.acceleration,
                                        axis=1)
        # exact on the whole interval: q̈ is a cubic in σ = s − s_k (q‴
        # constant between grid points, which include the knots)
        peak, where = _acceleration_peaks(terms, data, b, a, ks)
        peak = peak / limits.acceleration
        # at the check point nearest to the worst joint's peak (where a
        # point is inserted if it exceeds the level)
        joint = np.argmax(peak, axis=1)
        rows = np.arange(ks.size)
        near = np.clip(np.rint(where[rows, joint] / ds * (n_sub + 1))
                       .astype(int) - 1, 0, n_sub - 1)
        acc_ratio = ratios["acceleration"].reshape(ks.size, n_sub)
        acc_ratio[rows, near] = np.maximum(acc_ratio[rows, near],
                                           peak[rows, joint])
    if limits.jerk is not None:
        j = root[:, None] * (dq * slope[:, None] + 3 * ddq * aa[:, None]
                             + jerk * bb[:, None])
        ratios["jerk"] = np.max(np.abs(j) / limits.jerk, axis=1)
    if terms.mass is not None:
        # M(λ) = (1 − λ) M_k + λ M_{k+1} and its chord M′ times q′, q″, q‴
        # at the check points: polynomials in σ whose coefficients are
        # M_k and M_{k+1} times q′_k, q″_k and q‴ (per interval)
        prods = [np.einsum("kij,kj->ki", terms.mass[ks + e], v)
                 for e in (0, 1) for v in (terms.dq[ks], terms.ddq[ks],
                                           data.jerk0[ks])]
        # First a bound over each whole interval (triangle inequalities on
        # those polynomials, |s̈| and ṡ² at their largest): where it clears
        # the level the check points need not be evaluated (the bound is
        # reported for them); for the torque, where it stays below
        # 1 − 2·margin, no point needs the exact dynamics either.
        H = ds[:, None]
        A0, B0, C0, A1, B1, C1 = [np.abs(v) for v in prods]
        bias0, bias1 = terms.bias[ks], terms.bias[ks + 1]
        M_dq_max = np.maximum(A0 + H * (B0 + 0.5 * C0 * H),
                              A1 + H * (B1 + 0.5 * C1 * H))
        M_ddq_max = np.maximum(B0 + C0 * H, B1 + C1 * H)
        bias_max = np.maximum(np.abs(bias0), np.abs(bias1))
        a_max = np.maximum(np.abs(a[ks]), np.abs(a[ks + 1]))[:, None]
        b_max = np.max(bb.reshape(ks.size, lam.size), axis=1)
        b_max = np.maximum(np.maximum(b[ks], b[ks + 1]), b_max)[:, None]
        # b is quadratic in σ: its largest value on the interval is at an
        # end or at the vertex
        a_k, slope_k = a[ks], (a[ks + 1] - a[ks]) / ds
        with np.errstate(divide="ignore", invalid="ignore"):
            vertex = np.where(slope_k < 0, -a_k / slope_k, -1.0)
        inside = (vertex > 0) & (vertex < ds)
        top = b[ks] + vertex * (2 * a_k + slope_k * vertex)
        b_max = np.maximum(b_max, np.where(inside, top, 0.0)[:, None])
        b_max = np.maximum(b_max, 0.0)
        level = 1.0 - 0.5 * margin
        n_ = lam.size

        def points(rows):  # the check points of the intervals ``rows``
            return (rows[:, None] * n_ + np.arange(n_)).ravel()

        def products(rows):
            """M(λ) q′, M(λ) q″ and the interpolated bias and g at the
            check points of the intervals ``rows`` (points, 7)."""
            lam3 = lam[None, :, None]
            xr = x[rows]
            p0 = [v[rows][:, None] for v in prods]
            shape_r = (rows.size * n_, NUM_JOINTS)

            def mix(q0, q1):  # (1 − λ) q0 + λ q1
                return ((1 - lam3) * q0 + lam3 * q1).reshape(shape_r)

            P0, Q0, R0, P1, Q1, R1 = p0
            kr = np.repeat(ks[rows], n_)
            L1 = np.tile(lam, rows.size)[:, None]
            return (mix(P0 + xr * (Q0 + 0.5 * R0 * xr),
                        P1 + xr * (Q1 + 0.5 * R1 * xr)),
                    mix(Q0 + R0 * xr, Q1 + R1 * xr),
                    (1 - L1) * terms.bias[kr] + L1 * terms.bias[kr + 1],
                    (1 - L1) * terms.g[kr] + L1 * terms.g[kr + 1],
                    mix, p0, xr, kr)

        if limits.torque is not None:
            g_max = np.maximum(np.abs(terms.g[ks]), np.abs(terms.g[ks + 1]))
            bound = np.max((M_dq_max * a_max + (M_ddq_max + bias_max)
                            * b_max + g_max) / limits.torque, axis=1)
            rows = np.flatnonzero((bound > 1.0 - 2.0 * margin) | (not screen))
            ratio = np.repeat(bound, n_)
            if rows.size:
                M_dq, M_ddq, bias, g, *_ = products(rows)
                at = points(rows)
                # M(λ) q̈ with q̈ = q′ s̈ + q″ ṡ²
                tau = M_dq * aa[at, None] + M_ddq * bb[at, None] \
                    + bias * bb[at, None] + g
                r = np.max(np.abs(tau) / limits.torque, axis=1)
                close = np.flatnonzero(r > 1.0 - 2.0 * margin)
                exact = close.size
                if close.size:
                    m, c, g_, _, _ = evaluator.dynamics(sigma[at[close]])
                    tau = m * aa[at[close], None] + c * bb[at[close], None] \
                        + g_
                    r[close] = np.max(np.abs(tau) / limits.torque, axis=1)
                ratio[at] = r
            ratios["torque"] = ratio
        if limits.torque_rate is not None:
            dA = np.abs(prods[3] - prods[0])
            dB = np.abs(prods[4] - prods[1])
            dC = np.abs(prods[5] - prods[2])
            dM_dq_max = (dA + H * (dB + 0.5 * dC * H)) / H
            dM_ddq_max = (dB + dC * H) / H
            M_j_max = np.maximum(C0, C1)
            dbias_max = np.abs(bias1 - bias0) / H
            dg_max = np.abs(terms.g[ks + 1] - terms.g[ks]) / H
            bound = np.max(np.sqrt(b_max) * (
                M_dq_max * np.abs(slope_k)[:, None]
                + (dM_dq_max + M_ddq_max + 2 * (M_ddq_max + bias_max))
                * a_max + (dM_ddq_max + M_j_max + dbias_max) * b_max
                + dg_max) / limits.torque_rate, axis=1)
            rows = np.flatnonzero((bound > level) | (not screen))
            ratio = np.repeat(bound, n_)
            if rows.size:
                M_dq, M_ddq, bias, g, mix, p0, xr, kr = products(rows)
                at = points(rows)
                P0, Q0, R0, P1, Q1, R1 = p0
                hr = ds[rows][:, None, None]
                hp = np.repeat(ds[rows], n_)[:, None]
                shape_r = M_dq.shape
                dbias = (terms.bias[kr + 1] - terms.bias[kr]) / hp
                dg = (terms.g[kr + 1] - terms.g[kr]) / hp
                m = M_dq
                c = M_ddq + bias
                dM_dq = (((P1 - P0) + xr * ((Q1 - Q0) + 0.5 * (R1 - R0)
                                            * xr)) / hr).reshape(shape_r)
                dM_ddq = (((Q1 - Q0) + (R1 - R0) * xr) / hr).reshape(
                    shape_r)
                dm = dM_dq + M_ddq
                dc = dM_ddq + mix(R0, R1) + dbias
                rate = root[at, None] * (
                    m * slope[at, None] + (dm + 2 * c) * aa[at, None]
                    + dc * bb[at, None] + dg)
                ratio[at] = np.max(np.abs(rate) / limits.torque_rate, axis=1)
            ratios["torque_rate"] = ratio
    if windows:
        idx, _ = contact_points(windows, sigma)
        contact = np.zeros(sigma.size)
        if idx.size:
            zeta = evaluator.contact(sigma[idx])
            contact[idx] = np.abs(zeta) * root[idx] / limits.contact_speed
            ratios["contact_speed"] = contact
    worst = np.max(np.stack(list(ratios.values())), axis=0)
    for name, value in ratios.items():
        out[name] = float(np.max(value))
    level = 1.0 - 0.5 * margin
    over = worst > level
    if not over.any():
        return SmoothCheck(out, np.zeros(0), True, exact)
    # in each interval with a point over the level: its worst point, and,
    # since between grid points the excess shrinks with the square of the
    # spacing, the check points that split it into r equal parts with
    # r² ≥ excess/(margin/2) (r = 2, 4, … while r divides sub_points + 1)
    per = worst.reshape(ks.size, lam.size)
    bad = np.flatnonzero(np.any(per > level, axis=1))
    chosen = np.zeros((bad.size, lam.size), dtype=bool)
    chosen[np.arange(bad.size), np.argmax(per[bad], axis=1)] = True
    excess = np.max(per[bad], axis=1) - level
    unit = max(0.5 * margin, 1e-3)
    n = lam.size
    r = 2
    while r <= n + 1 and (n + 1) % r == 0:
        step = (n + 1) // r
        need = excess > (r // 2) ** 2 * unit
        chosen[np.ix_(need, np.arange(step - 1, n, step))] = True
        r *= 2
    insert = sigma.reshape(ks.size, lam.size)[bad][chosen]
    return SmoothCheck(out, np.unique(insert), False, exact)

"""Time-optimal, contact-aware path parameterization (paper §V-C).

The convex TOPP of Verscheure et al. (2009) on Drake's MathematicalProgram.
On a grid 0 = s_0 < … < s_K = 1 the unknowns are b_k = ṡ²(s_k) ≥ 0; the path
acceleration a_k = s̈ is constant on [s_k, s_{k+1}], so that
b_{k+1} − b_k = 2 a_k Δs_k, and a is eliminated: b is the only variable.

Constraints (each evaluated at both ends of every interval, with that
interval's a — the "interpolation" discretization of TOPP-RA; between grid
points see below):

- joint velocity (eq. 14) |q′_i ṡ| ≤ q̇_max,i, a bound b_k ≤ q̇_max,i²/q′_i²;
- joint torque |τ_i| ≤ τ_max,i with τ(s) = m(s) a + c(s) b + g(s), where
  m = M q′, c = M q″ + C(q, q′) q′ and g is the gravity torque of the FR3 with
  its wiping tool (rigid-body dynamics; see :func:`path_torque_coefficients`);
- optionally joint acceleration |q′_i a + q″_i b| ≤ q̈_max,i;
- contact approach (eq. 15): (nᵀ J_tra(q) q′)² b_k ≤ ζ̇_max² at each contact
  sample and its j neighbours on each side, a bound on b_k.

Two objectives with the same optimum: the paper's traversal time
Σ 2Δs_k/(√b_k + √b_{k+1}) as an SOCP with rotated Lorentz cones (Clarabel),
and the linear "maximise Σ w_k b_k" (Clarabel or OSQP). When each row
bounds one of its two b's from above and the other from below (true except
where |m_i| < 2Δs|c_i|, near a sign change of m_i), the feasible b's have a
pointwise maximum, which is optimal for both (Verscheure et al. 2009); the
tests check that the two agree. The LP is the default: it solves 2–5 times
faster (benchmarks/RESULTS.md).

Speed (see benchmarks/topp.py), every step exact:

- the velocity and contact limits are bounds on b, tightened by the maximum
  velocity curve of the torque limits and by propagating valid acceleration
  bounds along the path;
- presolve: in the (b_k, b_{k+1}) plane each torque row is a pair of lines;
  a side implied by the box and the other rows of its interval is dropped
  (typically 90 % go); the rest, scaled to units of the limit, go into one
  sparse AddLinearConstraint;
- pins: where a profile ramped with accelerations that are safe at any
  speed below the bound reaches the bound, b is expected at it and is made
  a constant. The pins are then certified from the solver's multipliers
  (each must act as an upper bound: the KKT conditions of the problem
  without pins hold); otherwise the problem is solved again without them.

Between grid points. On a smooth path the interpolation discretization
keeps the limits between grid points to < 0.1 % at a few hundred points,
but a taught path has sharp corners: near-stops at the contacts become, in
arc length, knots where q″ changes sign and size within one interval while
b drops tenfold, and mid-interval the torque of the grid solution reached
2.7× its limit (and the velocity 1.06×, the contact speed 1.7×). So after
the solve every limit is checked between the grid points, with the
solution itself: on interval k, s̈ = a_k is constant and
b(s) = b_k + 2 a_k (s − s_k) exactly, and q′, q″ come from the spline.
Where a limit is exceeded by more than ``Refinement.tolerance`` (0.5 %:
then the 1 kHz reference stays within 1 %), the offending check points are
inserted into the grid (the spline is unchanged; the contact limit keeps
its s range, the contact's grid point and j neighbours of the original
grid) and the problem is solved again, for at most ``max_rounds`` rounds;
the TOPPResult's RefinementReport says what was inserted and how close
each limit comes. Inserting grid points (rather than adding rows at the
check points, also linear in b and also exact there) lets the profile
follow the dynamics instead of forcing one s̈ over the whole interval,
which at a corner slows the path down; and it leaves the program as it is.

The check costs little where nothing can be violated (5–15 % of a solve
on the benchmark paths):

- first a bound over each whole interval: inside one cubic piece of the
  spline q′ is quadratic, q″ linear and b linear, so the velocity, the
  acceleration and a torque model (M, C(q, q′)q′ and g linear between the
  interval's ends, q′ and q″ exact — which keeps the sharp corners) are
  their chords minus λ(1 − λ) times known bulges (¼ Δu Δv for two linear
  factors); an interval across one knot is split there. The same for the
  contact speed with the row nᵀ J_tra linear between the ends;
- the torque model misses the curvature of M, C q′ and g along the path
  (the contact model that of nᵀ J_tra): an estimate of it — ESTIMATE_FACTOR
  (4) × Δs²/8 |h″| with h″ from second differences along the grid, plus
  the effect of the bend of q′ on the quadratic C q′, plus ESTIMATE_FLOOR
  (0.1 % of the limit) — is added. This estimate is the one part that is
  not a bound. It is tested against the exact value at the midpoints of the
  (up to 4) intervals closest to the limit among those where twice the
  estimate would change the decision, and at every check point evaluated
  exactly anyway; if it fails a test, it is dropped and every check point is
  evaluated exactly (``RefinementReport.screened`` False;
  ``Refinement(screen=False)`` asks for this from the start);
- intervals the bounds do not clear are evaluated at ``sub_points`` (7)
  check points: velocity and acceleration from the spline, the contact
  speed with the TCP Jacobian, the torque with the model and its estimate,
  and with the exact dynamics (the batched terms of the grid, each point
  once) at every check point they do not clear.

On the smooth benchmark paths nothing (or, on a coarse grid, a few points)
is inserted; on the taught wiping path the refinement inserts a few hundred
points in 4 rounds (benchmarks/RESULTS.md).

The joint damping of the URDF (a force element of the plant) is left out of
the torque model, as in the paper: its torque D q′ √b is not linear in b. At
the paper's velocity limits it is at most 0.75 % of the torque limits.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import scipy.optimize
import scipy.sparse
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import (ClarabelSolver, MathematicalProgram, OsqpSolver,
                             RotatedLorentzConeConstraint, SolutionResult,
                             SolverOptions)

from kinteach_drake import models
from kinteach_drake.errors import KinteachError
from kinteach_drake.path import Path
from kinteach_drake.trajectory import reconstruct_time

NUM_JOINTS = 7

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

OBJECTIVES = ("time", "lp")
SOLVERS = ("clarabel", "osqp")
# The screen between grid points (see the module docstring): its error
# estimate is this factor times the predicted interpolation error, plus this
# fraction of the limit; up to this many intervals it clears (closest to the
# limit, where twice the estimate would not) test the estimate exactly.
ESTIMATE_FACTOR = 4.0
ESTIMATE_FLOOR = 1e-3
VALIDATION_INTERVALS = 4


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


def _fr3_velocity():
    return models.GetFr3Limits().velocity.copy()


def _fr3_effort():
    return models.GetFr3Limits().effort.copy()


@dataclasses.dataclass(frozen=True)
class TOPPLimits:
    """The limits of the TOPP (defaults: the FR3 model's velocity and effort
    limits, no acceleration or contact limit; the paper's q̇_max/τ_max are
    passed explicitly by the experiments).

    Attributes:
        velocity: joint speed limits q̇_max, (7,) rad/s, > 0 (eq. 14).
        torque: joint torque limits τ_max, (7,) N·m, > 0, or None.
        acceleration: joint acceleration limits q̈_max, (7,) rad/s², > 0, or
            None.
        contact_speed: ζ̇_max, the TCP speed along the surface normal allowed
            at each contact sample, m/s, ≥ 0, or None for no limit (eq. 15).
        contact_neighbors: j, the limit also holds at the j grid points on
            each side of a contact sample (1: on both intervals that meet
            there, so also between grid points).
        sd_start, sd_end: path speed ṡ at s = 0 and s = 1, 1/s, ≥ 0.
    """

    velocity: np.ndarray = dataclasses.field(default_factory=_fr3_velocity)
    torque: np.ndarray | None = dataclasses.field(default_factory=_fr3_effort)
    acceleration: np.ndarray | None = None
    contact_speed: float | None = None
    contact_neighbors: int = 1
    sd_start: float = 0.0
    sd_end: float = 0.0

    def __post_init__(self):
        def set_(name, value):
            object.__setattr__(self, name, value)

        set_("velocity", _joint_vector(self.velocity, "velocity", "rad/s"))
        for name, unit in (("torque", "N·m"), ("acceleration", "rad/s²")):
            value = getattr(self, name)
            if value is not None:
                set_(name, _joint_vector(value, name, unit))
        if self.contact_speed is not None:
            speed = _scalar(self.contact_speed, "contact_speed")
            if speed < 0:
                raise ValueError(
                    f"contact_speed: must be ≥ 0 m/s (or None for no limit), "
                    f"got {speed}")
            set_("contact_speed", speed)
        j = self.contact_neighbors
        if isinstance(j, bool) or not isinstance(j, (int, np.integer)) or \
                j < 0:
            raise ValueError(
                f"contact_neighbors: must be an integer ≥ 0, got {j!r}")
        set_("contact_neighbors", int(j))
        for name in ("sd_start", "sd_end"):
            value = _scalar(getattr(self, name), name)
            if value < 0:
                raise ValueError(f"{name}: path speed must be ≥ 0 1/s, got "
                                 f"{value}")
            set_(name, value)


def _joint_vector(value, name, unit) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected 7 numbers in {unit}, got "
                         f"{value!r}") from None
    if array.shape != (NUM_JOINTS,):
        raise ValueError(f"{name}: expected shape (7,) in {unit}, got "
                         f"{array.shape}")
    if not np.all(np.isfinite(array)) or np.any(array <= 0):
        raise ValueError(f"{name}: limits must be finite and > 0 {unit}, got "
                         f"{array}")
    return array


def _scalar(value, name) -> float:
    if isinstance(value, bool):
        raise ValueError(f"{name}: expected a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number, got {value!r}") from None
    if not np.isfinite(number):
        raise ValueError(f"{name}: must be finite, got {number}")
    return number


@dataclasses.dataclass(frozen=True)
class Refinement:
    """How :func:`solve_topp` enforces the limits between grid points.

    Attributes:
        tolerance: each limit may be exceeded by this fraction of it at the
            check points (0.005: |value| ≤ 1.005 · limit); > 0.
        sub_points: check points inside every interval, equally spaced
            (s_k + i Δs_k/(sub_points + 1)); ≥ 1.
        max_rounds: re-solves with the violating check points inserted into
            the grid; ≥ 0 (0: check and report only).
        screen: True: the torque and the contact speed at a check point
            are computed exactly (dynamics, TCP Jacobian) only where a model
            with an error estimate cannot clear its interval (see the module
            docstring); False: at every check point (about sub_points × the
            dynamics of the grid).
    """

    tolerance: float = 0.005
    sub_points: int = 7
    max_rounds: int = 6
    screen: bool = True

    def __post_init__(self):
        tolerance = _scalar(self.tolerance, "tolerance")
        if tolerance <= 0:
            raise ValueError(f"tolerance: must be > 0 (a fraction of the "
                             f"limit, e.g. 0.005), got {tolerance}")
        object.__setattr__(self, "tolerance", tolerance)
        for name, least in (("sub_points", 1), ("max_rounds", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(
                    value, (int, np.integer)) or value < least:
                raise ValueError(f"{name}: must be an integer ≥ {least}, got "
                                 f"{value!r}")
            object.__setattr__(self, name, int(value))
        if not isinstance(self.screen, (bool, np.bool_)):
            raise ValueError(f"screen: expected True or False, got "
                             f"{self.screen!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class RefinementReport:
    """What the check between grid points found, for the final grid.

    Attributes:
        tolerance, sub_points: as in the Refinement.
        rounds: re-solves after inserting grid points.
        inserted_s: path coordinates of the inserted grid points, sorted.
        bound: per constraint family ("velocity", "torque",
            "acceleration", "contact_speed"), an upper bound of
            |value|/limit over the check points of the final solution: the
            largest value where it was computed at the check points, else
            the interval's bound (for torque: the screen's model plus its
            error estimate).
        exact_points: points between grid points where the torque was
            computed with the exact dynamics (all rounds; each point once).
        screened: False when an error estimate of the screen failed its
            test (or screen=False), so that from then on every check point
            was evaluated exactly (torque, or contact speed).
        converged: every limit holds to the tolerance at the check points.
    """

    tolerance: float
    sub_points: int
    rounds: int
    inserted_s: np.ndarray
    bound: dict
    exact_points: int
    screened: bool
    converged: bool

    @property
    def inserted(self) -> int:
        """How many grid points were inserted."""
        return int(self.inserted_s.size)

    @property
    def worst_ratio(self) -> float:
        """The largest bound of |value|/limit at the check points, any
        family."""
        return max(self.bound.values(), default=0.0)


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


@dataclasses.dataclass(frozen=True, eq=False)
class TOPPResult:
    """The solved parameterization ṡ²(s) on the grid.

    Attributes:
        status: "optimal".
        message: a one-line summary.
        solver, objective: as requested.
        s: grid, (K+1,), from 0 to 1: the requested grid and the points
            the refinement inserted.
        b: ṡ² at the grid points, (K+1,), 1/s².
        a: s̈ on each interval, (K,), 1/s².
        t: time at each grid point, (K+1,), s (§V-D).
        traversal_time: t[-1], s.
        b_upper: the bound on b from the velocity and contact limits, (K+1,).
        b_velocity: the bound from the velocity limit alone, (K+1,).
        contact_indices: grid indices where the contact limit applies.
        slack: ConstraintSlack per constraint family.
        rows_total: one-sided torque/acceleration limits (2 per joint at
            both ends of every interval).
        rows_kept: how many of them were in the (final) program; the
            presolve and the pins drop the others, which hold.
        solves: solver calls, all rounds (one more in a round where the
            pins could not be certified).
        pinned: grid points held at their upper bound (not variables).
        dynamics_time: path evaluation, dynamics and contact Jacobians at
            the grid points (including inserted ones), s.
        build_time: bounds, presolve and MathematicalProgram (all rounds), s.
        solve_time: the solver call(s) (all rounds), s.
        check_time: the check between grid points (all rounds, including
            its exact dynamics), s; 0 without refinement.
        refinement: a RefinementReport, or None when not requested.
    """

    status: str
    message: str
    solver: str
    objective: str
    s: np.ndarray
    b: np.ndarray
    a: np.ndarray
    t: np.ndarray
    traversal_time: float
    b_upper: np.ndarray
    b_velocity: np.ndarray
    contact_indices: np.ndarray
    slack: dict
    rows_total: int
    rows_kept: int
    solves: int
    pinned: int
    dynamics_time: float
    build_time: float
    solve_time: float
    check_time: float = 0.0
    refinement: RefinementReport | None = None

    @property
    def sd(self) -> np.ndarray:
        """ṡ at the grid points, 1/s."""
        return np.sqrt(self.b)

    @property
    def total_time(self) -> float:
        """dynamics + build + solve + check, s."""
        return (self.dynamics_time + self.build_time + self.solve_time
                + self.check_time)


# ---------------------------------------------------------------------------
# Path dynamics


def path_torque_coefficients(plant, q, dq, ddq, context=None):
    """τ(s) = m(s) s̈ + c(s) ṡ² + g(s) along a path, from Drake's dynamics.

    ``q``, ``dq`` = q′, ``ddq`` = q″: (N, 7) arrays (rad, rad, rad). Returns
    (m, c, g), each (N, 7) N·m: m = M(q) q′, c = M(q) q″ + C(q, q′) q′,
    g = −τ_g(q) (the torque that holds the arm against gravity). Uses
    CalcMassMatrix, CalcBiasTerm with the velocities set to q′ (C is
    quadratic in the velocity, so C(q, ṡq′)ṡq′ = ṡ² C(q, q′)q′), and
    CalcGravityGeneralizedForces. Joint damping is not included.
    """
    m, c, g, _, _ = _path_dynamics(plant, q, dq, ddq, context)
    return m, c, g


def _path_dynamics(plant, q, dq, ddq, context=None):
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


def contact_speed_coefficients(plant, q, dq, normals, context=None):
    """ζ′(s) = nᵀ J_tra(q) q′ at contact samples: the TCP speed along the
    surface normal is |ζ′| ṡ (eq. 15).

    ``q``, ``dq``: (N, 7); ``normals``: N unit vectors in the FR3 base frame
    (fr3_link0), or None entries for an unknown normal, where the whole TCP
    speed ‖J_tra q′‖ is used instead (a conservative bound). J_tra is the
    translational Jacobian of the TCP frame, measured in the world and
    expressed in the base frame. Returns (N,), m.
    """
    if context is None:
        context = plant.CreateDefaultContext()
    return _contact_terms(plant, q, dq, normals, context)[0]


def _contact_terms(plant, q, dq, normals, context):
    """(ζ′ (N,), the rows nᵀ J_tra (N, 7), NaN for an unknown normal)."""
    tcp = models.GetTcpFrame(plant)
    base = plant.GetFrameByName(
        "fr3_link0", plant.GetModelInstanceByName(models.FR3_MODEL_NAME))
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


_DEFAULT_PLANT = None


def _default_plant():
    global _DEFAULT_PLANT
    if _DEFAULT_PLANT is None:
        plant = models.MakeFr3Plant(with_tool=True)
        _DEFAULT_PLANT = (plant, plant.CreateDefaultContext())
    return _DEFAULT_PLANT


# ---------------------------------------------------------------------------
# Problem data


def make_grid(path: Path, grid="knots") -> np.ndarray:
    """The TOPP grid: the path's knots (``"knots"``), ``n`` uniform points
    (an int ≥ 3) or an explicit increasing array from 0 to 1."""
    if isinstance(grid, str):
        if grid != "knots":
            raise ValueError(
                f"grid: expected 'knots', a number of points or an array of "
                f"s values, got {grid!r}")
        return np.array(path.s, dtype=float)
    if isinstance(grid, (int, np.integer)) and not isinstance(grid, bool):
        if grid < 3:
            raise ValueError(f"grid: need at least 3 points, got {grid}")
        return np.linspace(0.0, 1.0, int(grid))
    try:
        s = np.array(grid, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"grid: expected 'knots', a number of points or an "
                         f"array of s values, got {grid!r}") from None
    if s.ndim != 1 or s.shape[0] < 3 or not np.all(np.isfinite(s)) or \
            np.any(np.diff(s) <= 0) or s[0] != 0.0 or s[-1] != 1.0:
        raise ValueError(
            "grid: an array grid must be finite, strictly increasing, from "
            "exactly 0 to 1, with at least 3 points")
    return s


def _contact_grid_indices(path: Path, s: np.ndarray):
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


def _contact_windows(path, s, limits):
    """[(s_lo, s_hi, normal)] per contact: the s range of its grid point and
    the j neighbours on each side on the grid ``s`` (the limit applies at
    every grid point in it, also at points inserted later)."""
    if limits.contact_speed is None or not path.contacts:
        return []
    K = s.shape[0] - 1
    j = limits.contact_neighbors
    return [(s[max(0, index - j)], s[min(K, index + j)], contact.normal)
            for index, contact in _contact_grid_indices(path, s)]


def _contact_points(windows, s):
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


class _Evaluator:
    """Dynamics and contact coefficients at points of the path, each point
    computed once: check points evaluated exactly and then inserted into the
    grid are not computed again."""

    def __init__(self, path, limits, plant, context, windows):
        self.path, self.limits = path, limits
        self.windows = windows
        self._dynamics = _PointStore(lambda x: _path_dynamics(
            plant, path.position(x), path.velocity(x), path.acceleration(x),
            context))

        def zeta(x):
            _, normals = _contact_points(windows, x)
            return _contact_terms(plant, path.position(x), path.velocity(x),
                                  normals, context)
        self._contact = _PointStore(zeta)

    @property
    def seconds(self) -> float:
        """Time spent computing dynamics and contact coefficients, s."""
        return self._dynamics.seconds + self._contact.seconds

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
        if limits.torque is not None:
            m, c, g, mass, bias = self.dynamics(s)
        contact_idx, _ = _contact_points(self.windows, s)
        contact_coeff, contact_rows = self._contact.get(s[contact_idx]) \
            if contact_idx.size else (np.zeros(0), np.zeros((0, NUM_JOINTS)))
        return _Terms(s, dq, ddq, m, c, g, mass, bias, contact_idx,
                      contact_coeff, contact_rows)


def _build_problem(s, limits, dq, ddq, m, c, g, contact_idx, contact_coeff):
    ds = np.diff(s)
    with np.errstate(divide="ignore"):
        # eq. 14: b ≤ q̇_max,i² / q′_i²
        b_velocity = np.min((limits.velocity / np.abs(dq)) ** 2, axis=1)
    if not np.all(np.isfinite(b_velocity)):
        k = int(np.flatnonzero(~np.isfinite(b_velocity))[0])
        raise ValueError(
            f"path: q′ = 0 at grid index {k} (s = {s[k]:.6g}), a stop on the "
            "path, where no velocity limit bounds ṡ; parameterize the path "
            "by arc length (Path.from_knots does) or remove the stop")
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


def _solver(name):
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
    if problem.g is not None:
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


def _slack(problem, limits, b, a):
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
# Between grid points


@dataclasses.dataclass
class _CheckState:
    """Carried across the rounds of one solve: whether the torque screen is
    trusted, and the check points evaluated with the exact dynamics."""

    screen: bool
    contact_screen: bool = True
    exact: set = dataclasses.field(default_factory=set)

    @property
    def exact_points(self) -> int:
        return len(self.exact)


@dataclasses.dataclass
class _Check:
    bound: dict
    insert: np.ndarray
    converged: bool


@dataclasses.dataclass
class _Shape:
    """The spline on each interval of a grid: ``inside`` one cubic piece
    (K,), where q‴ = ``jerk`` (K, 7) is constant, q′ quadratic and q″
    linear; ``bend`` (K, 7) bounds |q′ − its chord| (Δs²/8 |q‴|, also
    across knots with the larger |q‴|; inf across more than one knot).
    ``one``: the intervals across exactly one knot, at ``knot`` (s), with
    q′, q″ there and q‴ of the pieces before and after it."""

    inside: np.ndarray
    jerk: np.ndarray
    bend: np.ndarray
    one: np.ndarray
    knot: np.ndarray
    dq_knot: np.ndarray
    ddq_knot: np.ndarray
    jerk_before: np.ndarray
    jerk_after: np.ndarray


def _spline_shape(path, s) -> _Shape:
    """The _Shape of the path's cubic spline on the grid ``s``."""
    knots, coefficients = path.s, path.spline.c  # (4, pieces, 7), cubic first
    last = knots.shape[0] - 2
    first = np.clip(np.searchsorted(knots, s[:-1], side="right") - 1, 0, last)
    end = np.clip(np.searchsorted(knots, s[1:], side="left") - 1, 0, last)
    across = end - first
    ds = np.diff(s)
    jerk = 6.0 * coefficients[0, first]
    size = 6.0 * np.maximum(np.abs(coefficients[0, first]),
                            np.abs(coefficients[0, end]))
    size[across > 1] = np.inf
    one = np.flatnonzero(across == 1)
    after = first[one] + 1
    return _Shape(
        inside=across == 0, jerk=jerk, bend=(ds * ds / 8.0)[:, None] * size,
        one=one, knot=knots[after], dq_knot=coefficients[2, after],
        ddq_knot=2.0 * coefficients[1, after],
        jerk_before=6.0 * coefficients[0, first[one]],
        jerk_after=6.0 * coefficients[0, after])


def _lerp(h0, h1, lam):
    """(1 − λ) h0 + λ h1 with λ (n,) over the first axis."""
    lam = lam.reshape((-1,) + (1,) * (h0.ndim - 1))
    return (1.0 - lam) * h0 + lam * h1


def _stretch_bounds(dq0, dq1, ddq0, ddq1, jerk, h, b0, b1, a, model=None):
    """Bounds over stretches of the path inside one cubic piece (arrays over
    the stretches: q′, q″ and b at both ends, q‴, length h, s̈ = a). With
    λ ∈ [0, 1] along a stretch, b and q″ are linear and q′ is quadratic, so
    each quantity is its chord (through its end values) minus λ(1 − λ)
    times a known bulge, at most ¼ of it:

    - q̈ = q′ a + q″ b: bulge E = ½ a h² q‴ + Δq″ Δb;
    - q′² b: its chord part ℓ² b (ℓ the chord of q′) is a cubic whose chord
      it leaves by at most 1/8 of its second derivative
      2 Δℓ² b + 4 ℓ Δℓ Δb, and |q′ − ℓ| ≤ h²/8 |q‴| adds to it;
    - the torque model M̂ q̈ + Ĉ b + ĝ (``model``: M, C(q, q′)q′ and g at
      the ends, linear in between): bulge ΔM Δq̈ + ΔC Δb + M̂ E.

    Returns (|q′| ṡ bound (n, 7), |q̈| bound (n, 7), |model| bound (n, 7) or
    None, X = (q̈ at both ends, E) as (n, 3, 7), (M X at both ends, (n, 3,
    7) each) or None)."""
    B0, B1 = b0[:, None], b1[:, None]
    db = B1 - B0
    b_max = np.maximum(B0, B1)
    hh = (h * h)[:, None]
    bend = 0.125 * hh * np.abs(jerk)
    step = dq1 - dq0
    big = np.maximum(np.abs(dq0), np.abs(dq1))
    squared = np.maximum(dq0 * dq0 * B0, dq1 * dq1 * B1)
    squared += (0.25 * step * step + (2.0 * big + bend) * bend) * b_max
    squared += 0.5 * big * np.abs(step * db)
    speed = np.sqrt(squared, out=squared)
    A = a[:, None]
    w0 = dq0 * A + ddq0 * B0
    w1 = dq1 * A + ddq1 * B1
    E = 0.5 * hh * A * jerk + (ddq1 - ddq0) * db
    acceleration = np.maximum(np.abs(w0), np.abs(w1))
    acceleration += 0.25 * np.abs(E)
    X = np.stack([w0, w1, E], axis=1)
    if model is None:
        return speed, acceleration, None, X, None
    M0, M1, C0, C1, g0, g1 = model
    # rows M w0, M w1, M E: X M = (M Xᵀ)ᵀ, M symmetric (Drake fills both
    # halves with the same values)
    left, right = X @ M0, X @ M1
    ends = np.maximum(np.abs(left[:, 0] + C0 * B0 + g0),
                      np.abs(right[:, 1] + C1 * B1 + g1))
    bulge = right[:, 1] - right[:, 0] - left[:, 1] + left[:, 0]
    bulge += (C1 - C0) * db
    np.abs(bulge, out=bulge)
    bulge += np.maximum(np.abs(left[:, 2]), np.abs(right[:, 2]))
    bulge *= 0.25
    ends += bulge
    return speed, acceleration, ends, X, (left, right)


def _second_difference_weights(s):
    """(α, β, γ), each (K−1,): h″(s_p) ≈ α h_{p−1} + β h_p + γ h_{p+1} at
    the interior grid points p = 1 … K−1."""
    ds = np.diff(s)
    alpha = 2.0 / (ds[:-1] * (ds[:-1] + ds[1:]))
    gamma = 2.0 / (ds[1:] * (ds[:-1] + ds[1:]))
    return alpha, -(alpha + gamma), gamma


def _at_both_ends(left, right):
    """Per interval, the larger of a value at its left end (``left``: at
    the interior points that are left ends, intervals 1 … K−1) and at its
    right end (``right``: intervals 0 … K−2); the first and the last
    interval have one of them."""
    out = np.empty((left.shape[0] + 1,) + left.shape[1:])
    out[0] = right[0]
    out[-1] = left[-1]
    np.maximum(left[:-1], right[1:], out=out[1:-1])
    return out


def _check_between(path, terms, b, limits, options, evaluator, state):
    """Every limit between the grid points of the solution ``b`` on the grid
    of ``terms``, to ``options.tolerance``: on each interval b(s) = b_k +
    2 a_k (s − s_k) exactly (s̈ = a_k is constant), q′ and q″ come from the
    spline. First a bound over the whole interval (for an interval inside
    one cubic piece: products of linear functions bulge by at most ¼ of the
    product of their changes); where it does not clear the interval, the
    values at the ``sub_points`` check points σ. Returns the bound of
    |value|/limit per family over the check points, and the check points to
    insert into the grid."""
    s = terms.s
    K = s.shape[0] - 1
    ds = np.diff(s)
    b = np.maximum(b, 0.0)
    a = np.diff(b) / (2.0 * ds)
    db = np.diff(b)
    limit = 1.0 + options.tolerance
    shape = _spline_shape(path, s)
    torque = limits.torque is not None
    mass, bias, g = terms.mass, terms.bias, terms.g
    model = (mass[:-1], mass[1:], bias[:-1], bias[1:], g[:-1], g[1:]) \
        if torque else None
    speed, acceleration, torque_bound, X, MX = _stretch_bounds(
        terms.dq[:-1], terms.dq[1:], terms.ddq[:-1], terms.ddq[1:],
        shape.jerk, ds, b[:-1], b[1:], a, model)
    # across one knot: the same on both sides of it (q′, q″ at the knot
    # from the spline; b and the model's M, C, g linear through it), both
    # sides in one batch
    k = shape.one
    if k.size:
        lam = (shape.knot - s[k]) / ds[k]
        b_knot = b[k] + lam * (b[k + 1] - b[k])
        both = np.concatenate
        halves_model = None
        if torque:
            at = [_lerp(h[k], h[k + 1], lam) for h in (mass, bias, g)]
            halves_model = (both([mass[k], at[0]]), both([at[0], mass[k + 1]]),
                            both([bias[k], at[1]]), both([at[1], bias[k + 1]]),
                            both([g[k], at[2]]), both([at[2], g[k + 1]]))
        halves = _stretch_bounds(
            both([terms.dq[k], shape.dq_knot]),
            both([shape.dq_knot, terms.dq[k + 1]]),
            both([terms.ddq[k], shape.ddq_knot]),
            both([shape.ddq_knot, terms.ddq[k + 1]]),
            both([shape.jerk_before, shape.jerk_after]),
            both([lam * ds[k], (1 - lam) * ds[k]]),
            both([b[k], b_knot]), both([b_knot, b[k + 1]]),
            both([a[k], a[k]]), halves_model)
        n = k.size
        speed[k] = np.maximum(halves[0][:n], halves[0][n:])
        acceleration[k] = np.maximum(halves[1][:n], halves[1][n:])
        if torque:
            torque_bound[k] = np.maximum(halves[2][:n], halves[2][n:])
    many = ~shape.inside
    many[k] = False
    speed[many] = acceleration[many] = np.inf
    bounds = {"velocity": np.max(speed / limits.velocity, axis=1)}
    if limits.acceleration is not None:
        bounds["acceleration"] = np.max(acceleration / limits.acceleration,
                                        axis=1)
    curvature = None
    bend = shape.bend
    if torque:
        # what the model misses: an estimate (see _model_error)
        curvature = _interpolation_terms(s, mass, bias, g, X, *MX,
                                         np.maximum(b[:-1], b[1:]))
        error = _model_error(terms, b, curvature,
                             np.linalg.norm(bend, axis=1), limits.torque)
        torque_bound[many] = np.inf
        model_bound = torque_bound / limits.torque
        bounds["torque"] = np.max(model_bound + error, axis=1)
        # where twice the estimate would not clear an interval, it matters
        sensitive = np.max(model_bound + 2.0 * error, axis=1) > limit
        if not state.screen:  # the estimate is not trusted: no bound
            bounds["torque"][:] = np.inf
    # Check points: where the bounds do not clear an interval.
    cleared = np.all([value <= limit for value in bounds.values()], axis=0)
    if "torque" in bounds and state.screen:
        tested = _tests(bounds["torque"], cleared, sensitive)
        if tested.size and not _estimate_holds(path, terms, tested, b, a,
                                               curvature, limits, evaluator,
                                               state):
            state.screen = False
            return _check_between(path, terms, b, limits, options,
                                  evaluator, state)
    in_window = np.zeros(K, dtype=bool)
    for lo, hi, _ in evaluator.windows:
        in_window |= (s[:-1] >= lo) & (s[1:] <= hi)
    contact = np.full(K, -np.inf)
    if in_window.any():
        wk = np.flatnonzero(in_window)
        contact[wk], doubled, missed = _contact_bound(terms, wk, b, shape,
                                                      limits, state)
        if state.contact_screen:
            order = _tests(contact[wk], contact[wk] <= limit, doubled > limit)
            if order.size and not _contact_estimate_holds(
                    path, terms, wk[order], b, missed[order], limits,
                    evaluator):
                state.contact_screen = False
                return _check_between(path, terms, b, limits, options,
                                      evaluator, state)
    contact_cleared = contact <= limit
    ks = np.flatnonzero(~cleared | ~contact_cleared)
    if not ks.size:  # the bounds clear every interval
        out = {name: float(np.max(value, initial=0.0))
               for name, value in bounds.items()}
        if in_window.any():
            out["contact_speed"] = float(np.max(contact))
        return _Check(out, np.zeros(0), True)
    lam = np.arange(1, options.sub_points + 1) / (options.sub_points + 1)
    sigma = s[ks, None] + (s[ks + 1] - s[ks])[:, None] * lam
    b_in = b[ks, None] + db[ks, None] * lam
    sampled = {}
    rows = np.flatnonzero(~cleared[ks])
    if rows.size:
        trusted = state.screen
        sampled.update(_sample_limits(path, terms, ks[rows], sigma[rows],
                                      lam, b, a, b_in[rows], curvature,
                                      limits, options, evaluator, state))
        if trusted and not state.screen:
            # the estimate failed its test: check again without it
            return _check_between(path, terms, b, limits, options,
                                  evaluator, state)
    worst_at = np.full(sigma.shape, np.nan)
    out = {}
    for name, value in bounds.items():
        value = np.where(cleared, value, -np.inf)
        if name in sampled:
            value[ks[rows]] = np.max(sampled[name], axis=1)
            worst_at[rows] = np.fmax(worst_at[rows], sampled[name])
        out[name] = float(np.max(value, initial=0.0))
    rows_c = np.flatnonzero(~contact_cleared[ks])
    if rows_c.size:
        at = _contact_at(sigma[rows_c], b_in[rows_c], limits, evaluator)
        contact[ks[rows_c]] = np.max(at, axis=1)
        worst_at[rows_c] = np.fmax(worst_at[rows_c], at)
    if in_window.any():
        out["contact_speed"] = float(np.max(contact))
    insert = _insertion_points(sigma, worst_at, options)
    return _Check(out, insert, not insert.size)


def _sample_limits(path, terms, ks, sigma, lam, b, a, b_in, curvature,
                   limits, options, evaluator, state):
    """|value|/limit at the check points ``sigma`` (len, n) of the
    intervals ``ks`` for velocity, acceleration and torque. Torque: the
    screen's model where it and its error estimate stay below
    1 + tolerance, the exact dynamics elsewhere (module docstring)."""
    a = a[ks]
    dq = path.velocity(sigma)
    out = {"velocity": np.max(np.abs(dq) * np.sqrt(b_in)[..., None]
                              / limits.velocity, axis=2)}
    if limits.acceleration is not None or limits.torque is not None:
        # q̈ = q′ s̈ + q″ ṡ² at the check points
        ddq = dq * a[:, None, None] + path.acceleration(sigma) * \
            b_in[..., None]
    if limits.acceleration is not None:
        out["acceleration"] = np.max(np.abs(ddq) / limits.acceleration,
                                     axis=2)
    if limits.torque is not None:
        L = lam[None, :, None]
        chord = (1 - L) * terms.dq[ks, None] + L * terms.dq[ks + 1, None]
        bend = np.max(np.linalg.norm(dq - chord, axis=2), axis=1)
        error_ks = _model_error(terms, b, curvature, bend, limits.torque,
                                ks)
        out["torque"] = _torque_at(terms, ks, sigma, lam, a, b_in, ddq,
                                   error_ks, limits, options, evaluator,
                                   state)
    return out


def _tests(bound, cleared, sensitive):
    """The intervals where an error estimate is tested against the exact
    value: of those the bound clears and twice the estimate would not (where
    it matters), the VALIDATION_INTERVALS that come closest."""
    order = np.flatnonzero(cleared & sensitive)
    return order[np.argsort(bound[order])[-VALIDATION_INTERVALS:]]


def _estimate_holds(path, terms, ks, b, a, curvature, limits, evaluator,
                    state):
    """Whether the torque model is within its error estimate at the
    midpoints of the intervals ``ks``, against the exact dynamics there."""
    s = terms.s
    sigma = 0.5 * (s[ks] + s[ks + 1])
    b_mid = 0.5 * (b[ks] + b[ks + 1])
    dq = path.velocity(sigma)
    ddq = dq * a[ks, None] + path.acceleration(sigma) * b_mid[:, None]
    mass, bias, g = terms.mass, terms.bias, terms.g
    model = (0.5 * np.einsum("kij,kj->ki", mass[ks] + mass[ks + 1], ddq)
             + 0.5 * (bias[ks] + bias[ks + 1]) * b_mid[:, None]
             + 0.5 * (g[ks] + g[ks + 1])) / limits.torque
    bend = np.linalg.norm(dq - 0.5 * (terms.dq[ks] + terms.dq[ks + 1]),
                          axis=1)
    error = _model_error(terms, b, curvature, bend, limits.torque, ks)
    m, c, g_, _, _ = evaluator.dynamics(sigma)
    state.exact.update(sigma.tolist())
    tau = (m * a[ks, None] + c * b_mid[:, None] + g_) / limits.torque
    return bool(np.all(np.abs(tau - model) <= error))


def _torque_at(terms, ks, sigma, lam, a, b_in, ddq, error, limits, options,
               evaluator, state):
    """|τ|/τ_max at the check points (len, n) of the intervals ``ks``."""
    tau_max = limits.torque
    n = lam.size
    L = lam[None, :, None]
    mass, bias, g = terms.mass, terms.bias, terms.g
    # The model: M, C(q, q′)q′ and g linear in s between the interval's
    # ends, q′ and q″ (in q̈) from the spline.
    model = ((1 - L) * (ddq @ mass[ks]) + L * (ddq @ mass[ks + 1])
             + ((1 - L) * bias[ks, None] + L * bias[ks + 1, None])
             * b_in[..., None]
             + (1 - L) * g[ks, None] + L * g[ks + 1, None]) / tau_max
    model = model.reshape(-1, NUM_JOINTS)
    error = np.repeat(error, n, axis=0)
    ratio = np.max(np.abs(model), axis=1)
    flat_sigma = sigma.ravel()
    flat_a, flat_b = np.repeat(a, n), b_in.ravel()

    def exact(points):
        m, c, g_, _, _ = evaluator.dynamics(flat_sigma[points])
        state.exact.update(flat_sigma[points].tolist())
        return (m * flat_a[points, None] + c * flat_b[points, None] + g_) \
            / tau_max

    if state.screen:
        points = np.flatnonzero(np.max(np.abs(model) + error, axis=1)
                                > 1.0 + options.tolerance)
    else:
        points = np.arange(flat_sigma.size)
    if not points.size:
        return ratio.reshape(sigma.shape)
    tau = exact(points)
    if state.screen and np.any(np.abs(tau - model[points]) > error[points]):
        # a test of the estimate (free where the exact value is needed
        # anyway) failed: from now on no check point or interval is cleared
        # with it (the caller checks again)
        state.screen = False
    ratio[points] = np.max(np.abs(tau), axis=1)
    return ratio.reshape(sigma.shape)


def _interpolation_terms(s, mass, bias, g, X, left, right, b_max):
    """Δs²/8 (|M″ q̈| + |C″| b + |g″|) per interval (K, 7), N·m: what the
    linear interpolation of M, C(q, q′)q′ and g misses, from second
    differences along the grid at the interval's ends (h″ from the three
    grid points around each end; the larger end), with q̈ at either end of
    the interval and its largest b. ``X`` (K, 3, 7) holds q̈ at both ends
    (and E), ``left``/``right`` (K, 3, 7) = M_k X and M_{k+1} X (rows)."""
    alpha, beta, gamma = _second_difference_weights(s)
    K = X.shape[0]
    if K < 2:
        return np.zeros((K, NUM_JOINTS))
    ends = X[:, :2]
    # M″(s_p) q̈ at p = k (intervals 1 … K−1) and p = k + 1 (0 … K−2), as
    # (K−1, 14) rows: q̈ at s_k, then at s_{k+1}
    below = (ends[1:] @ mass[:-2]).reshape(K - 1, -1)
    above = (ends[:-1] @ mass[2:]).reshape(K - 1, -1)
    left2 = left[:, :2].reshape(K, -1)
    right2 = right[:, :2].reshape(K, -1)
    a2, b2, c2 = alpha[:, None], beta[:, None], gamma[:, None]
    at_left = np.abs(a2 * below + b2 * left2[1:] + c2 * right2[1:])
    at_right = np.abs(a2 * left2[:-1] + b2 * right2[:-1] + c2 * above)
    at_left = np.maximum(at_left[:, :NUM_JOINTS], at_left[:, NUM_JOINTS:])
    at_right = np.maximum(at_right[:, :NUM_JOINTS], at_right[:, NUM_JOINTS:])
    d2_mass = _at_both_ends(at_left, at_right)

    def d2(h):
        value = np.abs(alpha[:, None] * h[:-2] + beta[:, None] * h[1:-1]
                       + gamma[:, None] * h[2:])
        return _at_both_ends(value, value)

    ds = np.diff(s)
    return (ds * ds / 8.0)[:, None] * (d2_mass + d2(bias) * b_max[:, None]
                                       + d2(g))


def _model_error(terms, b, interpolation, bend, tau_max, ks=None):
    """An estimate of |τ − model|/τ_max on the intervals ``ks`` (default:
    all), (len, 7): the ``interpolation`` terms (from _interpolation_terms,
    for all intervals), plus the effect of the bend of q′ from its chord
    (``bend``, rad, per interval of ``ks``) on the quadratic C(q, q′)q′;
    times ESTIMATE_FACTOR, plus ESTIMATE_FLOOR."""
    ks = np.arange(interpolation.shape[0]) if ks is None else ks
    bias = terms.bias
    b_max = np.maximum(b[ks], b[ks + 1])
    speed = np.linalg.norm(terms.dq, axis=1)
    x = bend / np.maximum(np.minimum(speed[ks], speed[ks + 1]), 1e-300)
    # a quadratic form changes by at most (2x + x²) of its size when its
    # argument moves by a fraction x of its length
    quadratic = b_max[:, None] * np.maximum(np.abs(bias[ks]),
                                            np.abs(bias[ks + 1])) \
        * (2.0 * x + x * x)[:, None]
    return ESTIMATE_FACTOR * (interpolation[ks] + quadratic) / tau_max + \
        ESTIMATE_FLOOR


def _contact_bound(terms, ks, b, shape, limits, state):
    """A bound of |ζ′| ṡ / ζ̇_max over each interval ``ks`` inside a contact
    window, from a model: ζ′ = r q′ with the row r = nᵀ J_tra linear in s
    between the interval's ends and q′ from the spline (ζ′ then bulges
    from its chord by −λ(1 − λ)(Δr Δq′ + ½ Δs² r q‴) inside a piece),
    plus an estimate of what the linear r misses (ESTIMATE_FACTOR × Δs²/8
    |r″| |q′|, r″ from second differences along the window), plus
    ESTIMATE_FLOOR. inf where the model does not apply (an unknown normal,
    a window too short for r″) or its estimate is not trusted. Returns
    (bound, the bound with twice the estimate, the allowance for what the
    linear r misses, m)."""
    s = terms.s
    if not state.contact_screen:
        return (np.full(ks.shape, np.inf),) * 3
    n = s.shape[0]
    ds = s[ks + 1] - s[ks]
    rows = np.full((n, NUM_JOINTS), np.nan)
    rows[terms.contact_idx] = terms.contact_rows
    r0, r1 = rows[ks], rows[ks + 1]
    dq0, dq1 = terms.dq[ks], terms.dq[ks + 1]
    zeta0 = np.einsum("ki,ki->k", r0, dq0)
    zeta1 = np.einsum("ki,ki->k", r1, dq1)
    cross = np.abs(np.einsum("ki,ki->k", r1 - r0, dq1 - dq0))
    bend = shape.bend[ks]
    jerk = shape.jerk[ks]
    inside = shape.inside[ks]
    # inside a piece r̂ q′ leaves r̂ ℓ by ½λ(1 − λ) Δs² r̂ q‴; across a knot
    # by at most |r| |bend|
    with np.errstate(invalid="ignore"):
        curve = 0.5 * ds * ds * np.maximum(
            np.abs(np.einsum("ki,ki->k", r0, jerk)),
            np.abs(np.einsum("ki,ki->k", r1, jerk)))
    if not inside.all():
        out = ~inside
        size = np.maximum(np.linalg.norm(r0[out], axis=1),
                          np.linalg.norm(r1[out], axis=1))
        curve[out] = 4.0 * size * np.linalg.norm(bend[out], axis=1)
    bulge = 0.25 * (cross + curve)
    # r″ at both ends of each interval from the window's grid points (NaN
    # where a neighbour is outside the window)
    alpha, beta, gamma = _second_difference_weights(s)
    inner = np.full((n, NUM_JOINTS), np.nan)
    inner[1:-1] = np.abs(alpha[:, None] * rows[:-2] + beta[:, None]
                         * rows[1:-1] + gamma[:, None] * rows[2:])
    with np.errstate(invalid="ignore"):
        d2 = np.fmax(inner[ks], inner[ks + 1])
        speed = np.maximum(np.abs(dq0), np.abs(dq1)) + bend
        missed = ESTIMATE_FACTOR * ds * ds / 8.0 * np.einsum("ki,ki->k",
                                                             d2, speed)
    missed = np.nan_to_num(missed, nan=np.inf)
    b0, b1 = b[ks], b[ks + 1]
    step = zeta1 - zeta0
    big = np.maximum(np.abs(zeta0), np.abs(zeta1))
    b_max = np.maximum(b0, b1)
    # as for the velocity: (ℓ² b) bulges by 1/8 (2 Δℓ² b + 4 ℓ Δℓ Δb)
    chord = (np.maximum(zeta0 * zeta0 * b0, zeta1 * zeta1 * b1)
             + 0.25 * step * step * b_max
             + 0.5 * big * np.abs(step * (b1 - b0)))
    out = []
    for factor in (1.0, 2.0):  # the estimate, and twice it
        deviation = bulge + factor * missed
        squared = chord + (2.0 * big + deviation) * deviation * b_max
        out.append(np.nan_to_num(np.sqrt(squared) / limits.contact_speed
                                 + factor * ESTIMATE_FLOOR, nan=np.inf))
    return out[0], out[1], missed


def _contact_estimate_holds(path, terms, ks, b, missed, limits, evaluator):
    """Whether the contact model is within the allowance its bound gave
    (``missed`` per interval, m, and ESTIMATE_FLOOR) at the midpoints of
    the intervals ``ks``, against the exact TCP Jacobian there."""
    s = terms.s
    sigma = 0.5 * (s[ks] + s[ks + 1])
    rows = np.full((s.shape[0], NUM_JOINTS), np.nan)
    rows[terms.contact_idx] = terms.contact_rows
    r_mid = 0.5 * (rows[ks] + rows[ks + 1])
    model = np.sum(r_mid * path.velocity(sigma), axis=1)
    scale = np.sqrt(0.5 * (b[ks] + b[ks + 1])) / limits.contact_speed
    error = np.abs(evaluator.contact(sigma) - model) * scale
    return bool(np.all(error <= missed * scale + ESTIMATE_FLOOR))


def _contact_at(sigma, b_in, limits, evaluator):
    """|nᵀ J_tra q′| ṡ / ζ̇_max at the check points inside a contact window
    (exact: the TCP Jacobian at each; the windows are few), NaN elsewhere."""
    flat = sigma.ravel()
    out = np.full(flat.shape, np.nan)
    idx, _ = _contact_points(evaluator.windows, flat)
    if idx.size:
        zeta = evaluator.contact(flat[idx])
        out[idx] = np.abs(zeta) * np.sqrt(b_in.ravel()[idx]) / \
            limits.contact_speed
    return out.reshape(sigma.shape)


def _insertion_points(sigma, worst_at, options):
    """The check points to insert: in each interval with a ratio beyond
    1 + tolerance, its worst check point, and, since between grid points the
    excess shrinks with the square of the spacing, the check points that
    split the interval into r equal parts, r² ≥ excess/tolerance (r = 2, 4,
    … while r divides sub_points + 1)."""
    n = sigma.shape[1]
    over = worst_at > 1.0 + options.tolerance  # NaN: not over
    if not over.any():
        return np.zeros(0)
    excess = np.max(np.nan_to_num(worst_at, nan=-np.inf), axis=1) - 1.0
    bad = np.flatnonzero(excess > options.tolerance)
    chosen = np.zeros((bad.size, n), dtype=bool)
    chosen[np.arange(bad.size), np.argmax(np.nan_to_num(
        worst_at[bad], nan=-np.inf), axis=1)] = True
    r = 2
    while r <= n + 1 and (n + 1) % r == 0:
        step = (n + 1) // r
        need = excess[bad] > (r // 2) ** 2 * options.tolerance
        chosen[np.ix_(need, np.arange(step - 1, n, step))] = True
        r *= 2
    return sigma[bad][chosen]


# ---------------------------------------------------------------------------
# Entry point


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


def _solve_grid(terms, limits, objective, solver) -> _GridSolution:
    """The program on the grid of ``terms``, built and solved."""
    started = time.perf_counter()
    s = terms.s
    problem = _build_problem(s, limits, terms.dq, terms.ddq, terms.m,
                             terms.c, terms.g, terms.contact_idx,
                             terms.contact_coeff)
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
    pinned = _pin_candidates(problem)
    the_solver, options = _solver(solver)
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


def solve_topp(path: Path, *, limits: TOPPLimits | None = None,
               grid="knots", objective: str = "lp",
               solver: str = "clarabel", plant=None, context=None,
               refinement: Refinement | None = Refinement()) -> TOPPResult:
    """Time-optimal parameterization of ``path`` under ``limits`` (§V-C).

    Args:
        path: the joint-space path q(s), s ∈ [0, 1].
        limits: TOPPLimits (default: the FR3 velocity and torque limits).
        grid: "knots" (the path's knots), a number of uniform grid points, or
            an increasing array of s values from 0 to 1. Contacts map to their
            knot, or to the nearest point of another grid.
        objective: "lp" (maximise Σ w_k b_k: the same optimum, and 2–5
            times faster) or "time" (the paper's traversal time, an SOCP).
        solver: "clarabel" or "osqp" (OSQP: "lp" only).
        plant: a finalized FR3 MultibodyPlant with the wiping tool (default:
            ``models.MakeFr3Plant(with_tool=True)``, continuous).
        context: a context of ``plant`` to reuse (optional).
        refinement: how the limits are enforced between grid points
            (default: to 0.5 % at 7 points inside every interval, inserting
            grid points where needed; see the module docstring), or None
            for the grid points only.

    Returns a TOPPResult (on the refined grid: the initial grid and the
    inserted points). Raises ValueError for a bad argument and TOPPError
    (naming the grid index and constraint) when the limits cannot be met.
    """
    if not isinstance(path, Path):
        raise ValueError(
            f"path: expected a kinteach_drake.path.Path, got "
            f"{type(path).__name__}")
    if limits is None:
        limits = TOPPLimits()
    if not isinstance(limits, TOPPLimits):
        raise ValueError(
            f"limits: expected a TOPPLimits, got {type(limits).__name__}")
    if objective not in OBJECTIVES:
        raise ValueError(f"objective: expected one of {OBJECTIVES}, got "
                         f"{objective!r}")
    if solver not in SOLVERS:
        raise ValueError(f"solver: expected one of {SOLVERS}, got "
                         f"{solver!r}")
    if refinement is not None and not isinstance(refinement, Refinement):
        raise ValueError(
            f"refinement: expected a Refinement or None, got "
            f"{type(refinement).__name__}")
    if solver == "osqp" and objective != "lp":
        raise ValueError(
            "solver: OSQP cannot solve the SOCP time objective; use "
            "objective='lp' (same optimum) or solver='clarabel'")
    if plant is None:
        plant, default_context = _default_plant()
        context = default_context if context is None else context
    else:
        if not isinstance(plant, MultibodyPlant) or not plant.is_finalized() \
                or plant.num_positions() != NUM_JOINTS \
                or plant.num_velocities() != NUM_JOINTS:
            raise ValueError(
                "plant: expected a finalized FR3 MultibodyPlant with 7 "
                "positions (see models.MakeFr3Plant)")
        if limits.contact_speed is not None and path.contacts and \
                not plant.HasModelInstanceNamed(models.TOOL_MODEL_NAME):
            raise ValueError(
                "plant: the contact limit needs the wiping tool's TCP frame; "
                "use models.MakeFr3Plant(with_tool=True)")
        if context is None:
            context = plant.CreateDefaultContext()
    s = make_grid(path, grid)

    start = time.perf_counter()
    evaluator = _Evaluator(path, limits, plant, context,
                           _contact_windows(path, s, limits))
    terms = evaluator.grid(s)
    dynamics_time = time.perf_counter() - start
    solution = _solve_grid(terms, limits, objective, solver)
    build_time, solve_time = solution.build_time, solution.solve_time
    solves = solution.solves
    check_time = 0.0
    report = None
    if refinement is not None:
        state = _CheckState(screen=refinement.screen,
                            contact_screen=refinement.screen)
        inserted = []
        rounds = 0
        while True:
            tic = time.perf_counter()
            check = _check_between(path, terms, solution.b, limits,
                                   refinement, evaluator, state)
            check_time += time.perf_counter() - tic
            if check.converged or rounds == refinement.max_rounds:
                break
            inserted.append(check.insert)
            tic = time.perf_counter()
            seconds = evaluator.seconds
            terms = evaluator.grid(np.union1d(terms.s, check.insert))
            # dynamics of check points that become grid points were counted
            # in the check (they are not computed again)
            dynamics_time += evaluator.seconds - seconds
            grid_time = time.perf_counter() - tic - (evaluator.seconds
                                                     - seconds)
            solution = _solve_grid(terms, limits, objective, solver)
            build_time += solution.build_time + grid_time
            solve_time += solution.solve_time
            solves += solution.solves
            rounds += 1
        report = RefinementReport(
            tolerance=refinement.tolerance,
            sub_points=refinement.sub_points, rounds=rounds,
            inserted_s=np.sort(np.concatenate(inserted)) if inserted
            else np.zeros(0),
            bound=check.bound, exact_points=state.exact_points,
            screened=state.screen and state.contact_screen,
            converged=check.converged)
    s, b, a, problem = terms.s, solution.b, solution.a, solution.problem
    rows_total, rows_kept = solution.rows_total, solution.rows_kept
    pinned_count = solution.pinned
    t = reconstruct_time(s, b)
    slack = _slack(problem, limits, b, a)
    message = (f"{objective} objective, {solver}: {t[-1]:.6g} s over "
               f"{s.shape[0]} grid points, {rows_kept} of {rows_total} "
               f"torque/acceleration limit sides and "
               f"{s.shape[0] - pinned_count} free grid points in the "
               f"program, {solves} solve(s)")
    if report is not None:
        message += (
            f"; between grid points: {report.inserted} inserted in "
            f"{report.rounds} round(s), |value|/limit ≤ "
            f"{report.worst_ratio:.5f} "
            + ("(within" if report.converged else "(NOT within")
            + f" the tolerance {1 + report.tolerance:.5g})")
    return TOPPResult(
        status="optimal", message=message, solver=solver,
        objective=objective, s=s, b=b, a=a, t=t, traversal_time=float(t[-1]),
        b_upper=problem.b_upper, b_velocity=problem.b_velocity,
        contact_indices=problem.contact_indices, slack=slack,
        rows_total=rows_total, rows_kept=rows_kept, solves=solves,
        pinned=pinned_count,
        dynamics_time=dynamics_time, build_time=build_time,
        solve_time=solve_time, check_time=check_time, refinement=report)

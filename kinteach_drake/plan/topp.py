"""Time-optimal, contact-aware path parameterization (paper §V-C).

Two profiles share the limits (``TOPPLimits``: position, velocity —
constant or the FR3's position-dependent limit —, acceleration, jerk,
torque, torque rate, the contact-approach speed of eq. 15 and a TCP speed
cap, each optional and per joint; presets "paper" and "fr3"):

- "smooth" (the default, :mod:`kinteach_drake.plan._smooth`): s̈ linear in
  s and continuous between grid points, jerk and torque-rate limits by
  sequential convex programming, warm-started from the bang-bang profile
  without them; every limit held with a margin (``Refinement.margin``);
- "bang-bang" (the paper's, below): s̈ constant on each interval, no jerk
  or torque-rate limits.

The bang-bang profile is the convex TOPP of Verscheure et al. (2009) on
Drake's MathematicalProgram.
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

Code layout: this module is the public API (the limits, the refinement
options, the result types, the path coefficients, the grid and
:func:`solve_topp`). The program on one grid — bounds, presolve, pins, the
MathematicalProgram, the diagnosis of an infeasible problem and the slack —
is in :mod:`kinteach_drake.plan._program`; the check of every limit between
grid points, which chooses the points to insert, in
:mod:`kinteach_drake.plan._check`.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from pydrake.multibody.plant import MultibodyPlant

from kinteach_drake import robot
from kinteach_drake.plan._check import CheckState, check_between
from kinteach_drake.plan._program import (Evaluator, TOPPError,
                                          constraint_slack, contact_terms,
                                          contact_windows, path_dynamics,
                                          solve_grid, solver_and_options)
from kinteach_drake.plan._smooth import (build_data, check_smooth_between,
                                         profile_values, smooth_slack,
                                         solve_smooth)
from kinteach_drake.plan.path import JointPath
from kinteach_drake.plan.trajectory import reconstruct_time
from kinteach_drake.robot import NUM_JOINTS

OBJECTIVES = ("time", "lp")
SOLVERS = ("clarabel", "osqp")
TOPP_PROFILES = ("smooth", "bang-bang")
PRESETS = ("paper", "fr3")
CONTACT_LIMIT_AT = ("all", "touchdowns")
# The paper's limits (§VI-C): q̇_max (Franka's suggested rectangular
# velocity limits, see models/fr3_parameters.json) and τ_max (the efforts).
PAPER_VELOCITY_LIMITS = (2.0, 1.0, 1.5, 1.25, 3.0, 1.5, 3.0)  # rad/s
PAPER_TORQUE_LIMITS = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)  # N·m


def _fr3_velocity():
    return robot.GetFr3Limits().velocity.copy()


def _fr3_effort():
    return robot.GetFr3Limits().effort.copy()


@dataclasses.dataclass(frozen=True)
class TOPPLimits:
    """The limits of the TOPP, each optional and per joint (defaults: the
    FR3 model's velocity and effort limits only; :meth:`preset` gives the
    paper's set and the FR3's complete set).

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
        position: (2, 7) lower and upper joint positions, rad, or None; the
            path must stay inside (TOPPError "position" otherwise).
        velocity_formula: a ``robot.Fr3VelocityFormula`` (the FR3's
            position-dependent velocity limit), or None; with it the speed
            limit of joint i at q is the smaller of ``velocity`` and the
            formula's.
        jerk: joint jerk limits q⃛_max, (7,) rad/s³, or None.
        torque_rate: joint torque-rate limits τ̇_max, (7,) N·m/s, or None.
        tcp_speed: a cap on the TCP's translational speed, m/s, > 0, or None.
        contact_limit_at: "all" (eq. 15 at every contact transition, the
            paper's reading) or "touchdowns".
    """

    velocity: np.ndarray = dataclasses.field(default_factory=_fr3_velocity)
    torque: np.ndarray | None = dataclasses.field(default_factory=_fr3_effort)
    acceleration: np.ndarray | None = None
    contact_speed: float | None = None
    contact_neighbors: int = 1
    sd_start: float = 0.0
    sd_end: float = 0.0
    position: np.ndarray | None = None
    velocity_formula: robot.Fr3VelocityFormula | None = None
    jerk: np.ndarray | None = None
    torque_rate: np.ndarray | None = None
    tcp_speed: float | None = None
    contact_limit_at: str = "all"

    @classmethod
    def preset(cls, name: str, **overrides) -> "TOPPLimits":
        """The limit set ``name`` with ``overrides`` (any field):

        - "paper": q̇_max = PAPER_VELOCITY_LIMITS, τ_max =
          PAPER_TORQUE_LIMITS (§VI-C);
        - "fr3": everything the model holds — the position limits, the
          velocity limits with the position-dependent formula, acceleration,
          jerk, torque and torque rate (``robot.GetFr3Limits``,
          ``robot.GetFr3VelocityFormula``).
        """
        if name not in PRESETS:
            raise ValueError(f"limits: expected a preset in {PRESETS}, got "
                             f"{name!r}")
        if name == "paper":
            values = dict(velocity=np.array(PAPER_VELOCITY_LIMITS),
                          torque=np.array(PAPER_TORQUE_LIMITS))
        else:
            fr3 = robot.GetFr3Limits()
            values = dict(
                velocity=fr3.velocity.copy(), torque=fr3.effort.copy(),
                acceleration=fr3.acceleration.copy(), jerk=fr3.jerk.copy(),
                torque_rate=fr3.torque_rate.copy(),
                position=np.stack([fr3.position_lower, fr3.position_upper]),
                velocity_formula=robot.GetFr3VelocityFormula())
        unknown = sorted(set(overrides) - {f.name for f in
                                            dataclasses.fields(cls)})
        if unknown:
            raise ValueError(f"{unknown[0]}: not a field of TOPPLimits")
        values.update(overrides)
        return cls(**values)

    def without(self, *names) -> "TOPPLimits":
        """The same limits with the fields ``names`` set to None."""
        return dataclasses.replace(self, **{name: None for name in names})

    def __post_init__(self):
        def set_(name, value):
            object.__setattr__(self, name, value)

        set_("velocity", _joint_vector(self.velocity, "velocity", "rad/s"))
        for name, unit in (("torque", "N·m"), ("acceleration", "rad/s²"),
                           ("jerk", "rad/s³"), ("torque_rate", "N·m/s")):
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
        if self.tcp_speed is not None:
            speed = _scalar(self.tcp_speed, "tcp_speed")
            if speed <= 0:
                raise ValueError(f"tcp_speed: must be > 0 m/s (or None for "
                                 f"no cap), got {speed}")
            set_("tcp_speed", speed)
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
        if self.position is not None:
            try:
                position = np.array(self.position, dtype=float)
            except (TypeError, ValueError):
                position = np.zeros(0)
            if position.shape != (2, NUM_JOINTS) or not np.all(
                    np.isfinite(position)) or np.any(position[0]
                                                     >= position[1]):
                raise ValueError(
                    "position: expected (lower, upper), 7 finite rad each, "
                    "lower < upper")
            set_("position", position)
        if self.velocity_formula is not None and not isinstance(
                self.velocity_formula, robot.Fr3VelocityFormula):
            raise ValueError(
                f"velocity_formula: expected a robot.Fr3VelocityFormula or "
                f"None, got {type(self.velocity_formula).__name__}")
        if self.contact_limit_at not in CONTACT_LIMIT_AT:
            raise ValueError(f"contact_limit_at: expected one of "
                             f"{CONTACT_LIMIT_AT}, got "
                             f"{self.contact_limit_at!r}")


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
        tolerance: bang-bang profile: each limit may be exceeded by this
            fraction of it at the check points (0.005: |value| ≤ 1.005 ·
            limit); > 0.
        margin: the program holds every limit with this margin: smooth
            profile: |value| ≤ (1 − margin) · limit at the grid points, and
            a check point is inserted where a value exceeds
            (1 − margin/2) · limit; bang-bang profile: the limits ×
            (1 − margin) with ``tolerance`` on top; in [0, 0.5).
        sub_points: check points inside every interval, equally spaced
            (s_k + i Δs_k/(sub_points + 1)); ≥ 1.
        max_rounds: re-solves with the violating check points inserted into
            the grid; ≥ 0 (0: check and report only).
        screen: True: the torque and the contact speed at a check point
            are computed exactly (dynamics, TCP Jacobian) only where a model
            with an error estimate cannot clear its interval (see the module
            docstring); False: at every check point (about sub_points × the
            dynamics of the grid). Smooth profile: True: the torque and
            torque-rate model at the check points only where its bound over
            the interval does not clear it; False: at every check point.
    """

    tolerance: float = 0.005
    sub_points: int = 7
    max_rounds: int = 10
    screen: bool = True
    margin: float = 0.01

    def __post_init__(self):
        tolerance = _scalar(self.tolerance, "tolerance")
        if tolerance <= 0:
            raise ValueError(f"tolerance: must be > 0 (a fraction of the "
                             f"limit, e.g. 0.005), got {tolerance}")
        object.__setattr__(self, "tolerance", tolerance)
        margin = _scalar(self.margin, "margin")
        if not 0 <= margin < 0.5:
            raise ValueError(f"margin: must be in [0, 0.5) (a fraction of "
                             f"the limit, e.g. 0.01), got {margin}")
        object.__setattr__(self, "margin", margin)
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
        profile: "smooth" or "bang-bang".
        sdd: smooth profile: s̈ at the grid points, (K+1,), 1/s² (s̈ is
            linear in s between them, continuous); None for bang-bang.
        iterations: smooth profile: SCP iterations, all rounds (the first
            grid until the relative improvement, made or predicted, is
            below the tolerance, one on each refined grid); 0 for
            bang-bang.
        scp_converged: the last relative improvement, or the one the
            multipliers predict for the next iteration, was below the
            tolerance (False: stopped at max_iterations).
        lower_bound_time: smooth profile: the traversal time of the
            bang-bang profile on the same grid without jerk and torque-rate
            limits (the warm start), s; None for bang-bang.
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
    profile: str = "bang-bang"
    sdd: np.ndarray | None = None
    iterations: int = 0
    scp_converged: bool = True
    lower_bound_time: float | None = None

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
# JointPath dynamics


def path_torque_coefficients(plant, q, dq, ddq, context=None):
    """τ(s) = m(s) s̈ + c(s) ṡ² + g(s) along a path, from Drake's dynamics.

    ``q``, ``dq`` = q′, ``ddq`` = q″: (N, 7) arrays (rad, rad, rad). Returns
    (m, c, g), each (N, 7) N·m: m = M(q) q′, c = M(q) q″ + C(q, q′) q′,
    g = −τ_g(q) (the torque that holds the arm against gravity). Uses
    CalcMassMatrix, CalcBiasTerm with the velocities set to q′ (C is
    quadratic in the velocity, so C(q, ṡq′)ṡq′ = ṡ² C(q, q′)q′), and
    CalcGravityGeneralizedForces. Joint damping is not included.
    """
    m, c, g, _, _ = path_dynamics(plant, q, dq, ddq, context)
    return m, c, g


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
    return contact_terms(plant, q, dq, normals, context)[0]


# ---------------------------------------------------------------------------
# Problem data


def make_grid(path: JointPath, grid="knots") -> np.ndarray:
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


def smooth_grid(path: JointPath, s) -> np.ndarray:
    """The grid of the smooth profile for a requested grid ``s``: the
    path's knots (q‴ must be constant between grid points: the jerk rows,
    the exact acceleration check) and the points of ``s`` farther than a
    quarter of their spacing from every knot (closer ones would make
    needlessly short intervals).

    A knot across which the spline's q‴ does not jump (the second and the
    second-to-last knot of scipy's default not-a-knot spline) is no
    breakpoint and is left out unless a contact is there: it would only
    add a short interval next to the rest end (the last knots of a
    recording that slows down are close together), whose tiny weight in
    the objective once let the profile nearly stop there."""
    s = np.asarray(s, dtype=float)
    knots = _breakpoints(path)
    if s.shape == path.s.shape and np.array_equal(s, path.s):
        return knots.copy()
    spacing = np.diff(s)
    local = np.minimum(np.concatenate([[np.inf], spacing]),
                       np.concatenate([spacing, [np.inf]]))
    right = np.clip(np.searchsorted(knots, s), 1, knots.size - 1)
    distance = np.minimum(np.abs(s - knots[right - 1]),
                          np.abs(knots[right] - s))
    return np.union1d(knots, s[distance >= 0.25 * local])


def _breakpoints(path):
    """The path's knots without those where q‴ is continuous (not-a-knot
    ends), but the first and last and every contact's knot."""
    third = path.spline.c[0]  # q‴/6 on each piece, (K, 7)
    n = third.shape[0]
    keep = np.ones(n + 1, dtype=bool)
    if n >= 3:
        same = np.all(third[1:] == third[:-1], axis=1) | np.all(
            np.abs(third[1:] - third[:-1]) <= 1e-9 * np.maximum(
                np.abs(third[1:]), np.abs(third[:-1])), axis=1)
        keep[1:-1] = ~same
    for contact in path.contacts:
        keep[contact.index] = True
    return path.s[keep]


# ---------------------------------------------------------------------------
# Entry point


def solve_topp(path: JointPath, *, limits: TOPPLimits | None = None,
               grid="knots", objective: str = "lp",
               solver: str = "clarabel", plant=None, context=None,
               refinement: Refinement | None = Refinement(),
               presolve: bool = True, pins: bool = True,
               profile: str = "smooth", scp_tolerance: float = 1e-3,
               max_iterations: int = 30) -> TOPPResult:
    """Time-optimal parameterization of ``path`` under ``limits`` (§V-C).

    Args:
        path: the joint-space path q(s), s ∈ [0, 1].
        limits: TOPPLimits (default: the FR3 velocity and torque limits).
        grid: "knots" (the path's knots), a number of uniform grid points, or
            an increasing array of s values from 0 to 1. Contacts map to their
            knot, or to the nearest point of another grid. The smooth
            profile adds the path's knots to any grid (:func:`smooth_grid`).
        objective: "lp" (maximise Σ w_k b_k: the same optimum, and 2–5
            times faster) or "time" (the paper's traversal time, an SOCP).
        solver: "clarabel" or "osqp" (OSQP: "lp" only).
        plant: a finalized FR3 MultibodyPlant with the wiping tool (default:
            the shared ``robot.SharedFr3Plant(with_tool=True)``).
        context: a context of ``plant`` to reuse (optional).
        refinement: how the limits are enforced between grid points
            (default: to 0.5 % at 7 points inside every interval, inserting
            grid points where needed; see the module docstring), or None
            for the grid points only.
        presolve: drop the torque and acceleration rows that provably
            cannot bind (exact; False keeps every row).
        pins: fix the grid points whose upper bound provably is the
            optimum (certified after the solve, else solved again without;
            False pins none).
        profile: "smooth" (default: s̈ continuous and linear in s between
            grid points, jerk and torque-rate limits by sequential convex
            programming, warm-started from the bang-bang profile; objective
            "lp" only) or "bang-bang" (the paper's: s̈ constant on each
            interval, no jerk or torque-rate limits).
        scp_tolerance: smooth profile: stop when an iteration improves the
            objective Σ w_k b_k by less than this fraction, or when its
            multipliers predict that the next one would (to first order:
            see :mod:`kinteach_drake.plan._smooth`); > 0.
        max_iterations: smooth profile: at most this many SCP iterations
            per grid; ≥ 1.

    Returns a TOPPResult (on the refined grid: the initial grid and the
    inserted points). Raises ValueError for a bad argument and TOPPError
    (naming the grid index and constraint) when the limits cannot be met.
    """
    if not isinstance(path, JointPath):
        raise ValueError(
            f"path: expected a kinteach_drake.plan.JointPath, got "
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
    for name, value in (("presolve", presolve), ("pins", pins)):
        if not isinstance(value, bool):
            raise ValueError(f"{name}: expected True or False, got "
                             f"{value!r}")
    if solver == "osqp" and objective != "lp":
        raise ValueError(
            "solver: OSQP cannot solve the SOCP time objective; use "
            "objective='lp' (same optimum) or solver='clarabel'")
    if profile not in TOPP_PROFILES:
        raise ValueError(f"profile: expected one of {TOPP_PROFILES}, got "
                         f"{profile!r}")
    if profile == "bang-bang" and (limits.jerk is not None
                                   or limits.torque_rate is not None):
        raise ValueError(
            "profile: the bang-bang profile's s̈ jumps, so it cannot hold "
            "jerk or torque-rate limits; use profile='smooth'")
    if profile == "smooth" and objective != "lp":
        raise ValueError(
            "objective: the smooth profile maximises Σ w_k ṡ²_k (objective "
            "'lp'); the SOCP time objective needs profile='bang-bang'")
    scp_tolerance = _scalar(scp_tolerance, "scp_tolerance")
    if scp_tolerance <= 0:
        raise ValueError(f"scp_tolerance: must be > 0, got {scp_tolerance}")
    if isinstance(max_iterations, bool) or not isinstance(
            max_iterations, (int, np.integer)) or max_iterations < 1:
        raise ValueError(f"max_iterations: must be an integer ≥ 1, got "
                         f"{max_iterations!r}")
    if plant is None:
        plant = robot.SharedFr3Plant(with_tool=True)
        if context is None:
            context = plant.CreateDefaultContext()
    else:
        if not isinstance(plant, MultibodyPlant) or not plant.is_finalized() \
                or plant.num_positions() != NUM_JOINTS \
                or plant.num_velocities() != NUM_JOINTS:
            raise ValueError(
                "plant: expected a finalized FR3 MultibodyPlant with 7 "
                "positions (see robot.MakeFr3Plant)")
        if limits.contact_speed is not None and path.contacts and \
                not plant.HasModelInstanceNamed(robot.TOOL_MODEL_NAME):
            raise ValueError(
                "plant: the contact limit needs the wiping tool's TCP frame; "
                "use robot.MakeFr3Plant(with_tool=True)")
        if context is None:
            context = plant.CreateDefaultContext()
    s = make_grid(path, grid)
    if profile == "smooth":
        s = smooth_grid(path, s)
    _check_position(path, s, limits)
    if profile == "bang-bang" and refinement is not None and \
            refinement.margin > 0:
        # the margin instead of a tolerance: the program and its check
        # hold the limits × (1 − margin)
        limits = _margined(limits, refinement.margin)

    start = time.perf_counter()
    evaluator = Evaluator(path, limits, plant, context,
                          contact_windows(path, s, limits))
    terms = evaluator.grid(s)
    dynamics_time = time.perf_counter() - start
    if profile == "smooth":
        return _solve_smooth(path, limits, solver, refinement, presolve, pins,
                             scp_tolerance, int(max_iterations), evaluator,
                             terms, dynamics_time)
    solution = solve_grid(terms, limits, objective, solver,
                          presolve=presolve, pins=pins)
    build_time, solve_time = solution.build_time, solution.solve_time
    solves = solution.solves
    check_time = 0.0
    report = None
    if refinement is not None:
        state = CheckState(screen=refinement.screen,
                           contact_screen=refinement.screen)
        inserted = []
        rounds = 0
        while True:
            tic = time.perf_counter()
            check = check_between(path, terms, solution.b, limits,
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
            solution = solve_grid(terms, limits, objective, solver,
                                  presolve=presolve, pins=pins)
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
    slack = constraint_slack(problem, limits, b, a)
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


def _check_position(path, s, limits):
    """TOPPError "position" where the path (its knots and the grid) leaves
    the position limits."""
    if limits.position is None:
        return
    for where, q in (("knot", path.q), ("grid point", path.position(s))):
        below = q < limits.position[0]
        above = q > limits.position[1]
        bad = below | above
        if bad.any():
            k, i = np.argwhere(bad)[0]
            side = "lower" if below[k, i] else "upper"
            limit = limits.position[0 if below[k, i] else 1, i]
            raise TOPPError(
                f"position: the path leaves the {side} position limit of "
                f"joint {i + 1} ({limit:.6g} rad) at {where} {k} (q = "
                f"{q[k, i]:.6g} rad); the TOPP cannot change the path: "
                f"record it inside the limits",
                index=int(k), constraint="position", joint=int(i) + 1)


def _solve_smooth(path, limits, solver, refinement, presolve, pins,
                  scp_tolerance, max_iterations, evaluator, terms,
                  dynamics_time) -> TOPPResult:
    """solve_topp with profile="smooth" (see the module docstring)."""
    base = limits.without("jerk", "torque_rate")
    tic = time.perf_counter()
    warm = solve_grid(terms, base, "lp", solver, presolve=presolve,
                      pins=pins)
    build_time = warm.build_time
    solve_time = warm.solve_time
    solves = warm.solves
    lower_bound = float(reconstruct_time(terms.s, warm.b)[-1])
    margin = refinement.margin if refinement is not None else 0.0
    pair = solver_and_options(solver)
    rest0, rest1 = limits.sd_start == 0.0, limits.sd_end == 0.0
    warm_b, warm_a, fresh = warm.b, None, None
    rounds, inserted, check_time, exact, iterations = 0, [], 0.0, 0, 0
    active_keys = None  # the rows near their limits on the previous grid
    check = None
    while True:
        tic = time.perf_counter()
        data = build_data(path, terms, limits, margin, terms.tcp_coeff)
        build_time += time.perf_counter() - tic
        # after a refinement round the warm start is the converged profile
        # of the previous grid: one iteration (an inner approximation, so
        # feasible) suffices
        smooth = solve_smooth(path, data, limits, pair, warm_b=warm_b,
                              margin=margin, tolerance=scp_tolerance,
                              max_iterations=max_iterations if rounds == 0
                              else 1, solver_name=solver,
                              active_keys=active_keys, warm_a=warm_a,
                              fresh=fresh)
        active_keys = smooth.active_keys
        build_time += smooth.build_time
        solve_time += smooth.solve_time
        solves += smooth.solves
        iterations += smooth.iterations
        if refinement is None:
            break
        tic = time.perf_counter()
        seconds = evaluator.seconds
        check = check_smooth_between(
            path, data, smooth.b, smooth.a, limits, refinement.sub_points,
            margin, evaluator, evaluator.windows, rest0, rest1,
            refinement.screen)
        exact += check.exact_points
        check_time += time.perf_counter() - tic
        if check.converged or rounds == refinement.max_rounds:
            break
        inserted.append(check.insert)
        tic = time.perf_counter()
        new_s = np.union1d(terms.s, check.insert)
        warm_b = profile_values(terms.s, smooth.b, smooth.a, new_s, rest0,
                                rest1)
        warm_a = np.interp(new_s, terms.s, smooth.a)  # s̈ is linear in s
        fresh = np.flatnonzero(~np.isin(new_s, terms.s))
        seconds = evaluator.seconds
        terms = evaluator.grid(new_s)
        dynamics_time += evaluator.seconds - seconds
        build_time += time.perf_counter() - tic - (evaluator.seconds
                                                   - seconds)
        rounds += 1
    s, b, sdd = terms.s, smooth.b, smooth.a
    a = np.diff(b) / (2.0 * np.diff(s))
    t = reconstruct_time(s, b, sdd=sdd)
    report = None
    if refinement is not None:
        report = RefinementReport(
            tolerance=refinement.tolerance,
            sub_points=refinement.sub_points, rounds=rounds,
            inserted_s=np.sort(np.concatenate(inserted)) if inserted
            else np.zeros(0), bound=check.bound, exact_points=exact,
            screened=refinement.screen, converged=check.converged)
    slack = smooth_slack(data, limits, b, sdd, rest0, rest1,
                         smooth.families, margin)
    with np.errstate(divide="ignore"):
        b_velocity = np.min((data.velocity / np.abs(terms.dq)) ** 2, axis=1)
    message = (f"smooth profile, {solver}: {t[-1]:.6g} s over {s.shape[0]} "
               f"grid points ({lower_bound:.6g} s without jerk and torque-"
               f"rate limits and continuity), {iterations} SCP "
               f"iteration(s), {solves} solve(s), {smooth.rows_kept} of "
               f"{smooth.rows_total} limit sides in the program")
    if report is not None:
        message += (
            f"; between grid points: {report.inserted} inserted in "
            f"{report.rounds} round(s), |value|/limit ≤ "
            f"{report.worst_ratio:.5f} (margin {margin:g})")
    return TOPPResult(
        status="optimal", message=message, solver=solver, objective="lp",
        s=s, b=b, a=a, t=t, traversal_time=float(t[-1]),
        b_upper=data.b_bound / (1 - margin) ** 2,
        b_velocity=b_velocity,
        contact_indices=terms.contact_idx, slack=slack,
        rows_total=smooth.rows_total, rows_kept=smooth.rows_kept,
        solves=solves, pinned=0, dynamics_time=dynamics_time,
        build_time=build_time, solve_time=solve_time, check_time=check_time,
        refinement=report, profile="smooth", sdd=sdd,
        iterations=iterations, scp_converged=smooth.converged,
        lower_bound_time=lower_bound)


def _margined(limits, margin):
    """The limits × (1 − margin) (speeds, accelerations, torques)."""
    f = 1.0 - margin
    scaled = {}
    for name in ("velocity", "torque", "acceleration", "contact_speed",
                 "tcp_speed"):
        value = getattr(limits, name)
        if value is not None:
            scaled[name] = f * value
    out = dataclasses.replace(limits, **scaled)
    if limits.velocity_formula is not None:
        formula = limits.velocity_formula
        out = dataclasses.replace(out, velocity_formula=dataclasses.replace(
            formula, velocity=f * formula.velocity))
    return out

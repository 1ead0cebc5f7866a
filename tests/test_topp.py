"""The TOPP (§V-C) against independent computations: Drake's inverse
dynamics on the 1 kHz reference, finite differences of the TCP position, a
closed-form traversal time and the analytic velocity-limited bound."""

import pathlib

import numpy as np
import pytest
from pydrake.multibody.tree import MultibodyForces
from scipy.integrate import quad

from kinteach_drake import plan, robot
from kinteach_drake.plan import _check, _program
from kinteach_drake.plan import (JointPath, PathContact, Refinement, TOPPError,
                                 TOPPLimits, resample, solve_topp)

LIMITS = robot.GetFr3Limits()
UP = np.array([0.0, 0.0, 1.0])
COMBINATIONS = [("lp", "clarabel"), ("time", "clarabel"), ("lp", "osqp")]


def random_knots(seed=1, n=60):
    """A seeded smooth joint motion around the ready pose, inside the
    position limits: sums of three sinusoids. (The seed gives a motion that
    never nearly stops: in arc length, a near-stop becomes a sharp corner
    whose dynamics a few hundred grid points cannot resolve.)"""
    rng = np.random.default_rng(seed)
    ready = robot.FR3_READY_Q
    margin = np.minimum(ready - LIMITS.position_lower,
                        LIMITS.position_upper - ready)
    u = np.linspace(0.0, 1.0, n)[:, None]
    q = np.tile(ready, (n, 1))
    for f in (0.25, 0.5, 0.75):
        amplitude = rng.uniform(-1, 1, 7) * np.minimum(0.5, 0.15 * margin)
        phase = rng.uniform(0, 2 * np.pi, 7)
        q = q + amplitude * (np.sin(2 * np.pi * f * u + phase)
                             - np.sin(phase))
    assert np.all(q > LIMITS.position_lower)
    assert np.all(q < LIMITS.position_upper)
    steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
    assert steps.min() > 0.5 * steps.max()
    return q


def contact_path():
    """The seeded path with a touch-down at knot 20 and a lift-off at 40."""
    return JointPath.from_knots(random_knots(), contacts=[
        PathContact(index=20, s=0.0, kind="touchdown", normal=UP),
        PathContact(index=40, s=0.0, kind="liftoff", normal=-UP)])


@pytest.fixture(scope="module")
def path():
    return contact_path()


@pytest.fixture(scope="module")
def plant():
    plant = robot.MakeFr3Plant(with_tool=True)
    return plant, plant.CreateDefaultContext()


def rigid_body_torque(plant, context, q, dq, ddq):
    """M q̈ + C q̇ − τ_g with other Drake calls than the TOPP uses: gravity
    from the force elements at zero velocity (so that the URDF's joint
    damping, which the TOPP leaves out, adds nothing), then
    CalcInverseDynamics at the actual velocity."""
    forces = MultibodyForces(plant)
    plant.SetPositions(context, q)
    plant.SetVelocities(context, np.zeros(7))
    plant.CalcForceElementsContribution(context, forces)
    plant.SetVelocities(context, dq)
    return plant.CalcInverseDynamics(context, ddq, forces)


def tcp_positions(plant, context, q):
    frame = robot.GetTcpFrame(plant)
    out = np.empty((q.shape[0], 3))
    for i, q_i in enumerate(q):
        plant.SetPositions(context, q_i)
        out[i] = frame.CalcPoseInWorld(context).translation()
    return out


def solve_bang_bang(path, **kwargs):
    """solve_topp with the paper's bang-bang profile (s̈ constant on each
    interval), whose program, presolve, pins, refinement and diagnosis these
    tests check; with no margin unless a Refinement is given (the tolerance
    alone, as the refinement was made)."""
    kwargs.setdefault("profile", "bang-bang")
    kwargs.setdefault("refinement", Refinement(margin=0.0))
    return solve_topp(path, **kwargs)


@pytest.mark.parametrize("objective, solver", COMBINATIONS)
def test_dense_reference_respects_every_limit(path, plant, objective, solver):
    limits = TOPPLimits(contact_speed=0.03, contact_neighbors=2)
    result = solve_bang_bang(path, limits=limits, grid=200, objective=objective,
                        solver=solver)
    traj = resample(path, result, rate_hz=1000.0)
    # velocity
    velocity_ratio = np.max(np.abs(traj.dq) / limits.velocity)
    # torque, from Drake's inverse dynamics on every 1 kHz sample
    p, context = plant
    tau = np.array([rigid_body_torque(p, context, *x)
                    for x in zip(traj.q, traj.dq, traj.ddq)])
    torque_ratio = np.max(np.abs(tau) / limits.torque)
    # approach speed along the normal at each contact, from finite
    # differences of the TCP position (central, dt = 1 ms)
    positions = tcp_positions(p, context, traj.q)
    v_tcp = (positions[2:] - positions[:-2]) / (2 * 1e-3)
    contact_ratio = 0.0
    for contact in path.contacts:
        # samples whose whole stencil lies between the constrained grid
        # points k − 2 … k + 2
        k = int(np.argmin(np.abs(result.s - contact.s)))
        window = (traj.s[:-2] >= result.s[k - 2]) & \
            (traj.s[2:] <= result.s[k + 2])
        assert np.count_nonzero(window) > 3
        speed = np.abs(v_tcp[window] @ contact.normal)
        contact_ratio = max(contact_ratio, speed.max() / limits.contact_speed)
    assert velocity_ratio <= 1.01
    assert torque_ratio <= 1.01
    assert contact_ratio <= 1.01
    # and the limits matter: each one is (nearly) reached somewhere
    assert min(velocity_ratio, torque_ratio, contact_ratio) > 0.98


def test_dense_reference_respects_acceleration_limits(path):
    limits = TOPPLimits(torque=None, acceleration=LIMITS.acceleration)
    result = solve_bang_bang(path, limits=limits, grid=300, objective="lp")
    traj = resample(path, result)
    ddq_fd = (traj.dq[2:] - traj.dq[:-2]) / (2 * 1e-3)
    ratio = np.max(np.abs(ddq_fd) / limits.acceleration)
    assert 0.98 < ratio <= 1.01
    assert np.max(np.abs(traj.dq) / limits.velocity) <= 1.01


@pytest.mark.parametrize("objective, solver", COMBINATIONS[1:])
def test_objectives_agree_at_solver_tolerance(path, objective, solver):
    """Torque binds at some points (pins certified): the LP and the exact
    time objective give the same profile."""
    reference = solve_bang_bang(path, grid=200, objective="lp")
    assert reference.slack["torque"].binding.size > 5
    other = solve_bang_bang(path, grid=200, objective=objective, solver=solver)
    assert other.traversal_time == pytest.approx(reference.traversal_time,
                                                 rel=1e-7)
    np.testing.assert_allclose(other.b, reference.b,
                               atol=1e-6 * reference.b.max())


def test_objectives_agree_where_torque_binds_along_the_path(path):
    """Velocity limits × 4: torque binds at most grid points. The objectives
    still agree closely; not to solver tolerance, since near a sign change
    of some m_i a row bounds b_k and b_{k+1} both from above, so the
    feasible set has no exact pointwise maximum there."""
    limits = TOPPLimits(velocity=4 * LIMITS.velocity)
    lp = solve_bang_bang(path, limits=limits, grid=350, objective="lp")
    time_ = solve_bang_bang(path, limits=limits, grid=350, objective="time")
    assert lp.slack["torque"].binding.size > 0.5 * lp.s.size
    assert time_.traversal_time <= lp.traversal_time * (1 + 1e-7)
    assert time_.traversal_time == pytest.approx(lp.traversal_time,
                                                 rel=1e-4)


def analytic_velocity_bound(path, velocity):
    """∫ max_i |q_i′(s)| / q̇_max,i ds, the time at the velocity limit."""
    def f(s):
        return np.max(np.abs(path.velocity(s)) / velocity)
    total = 0.0
    for a, b in zip(path.s[:-1], path.s[1:]):
        total += quad(f, a, b, limit=200, epsabs=1e-12)[0]
    return total


def test_velocity_only_time_approaches_analytic_bound(path):
    limits = TOPPLimits(torque=None)
    bound = analytic_velocity_bound(path, limits.velocity)
    errors = []
    for n in (50, 200, 800):
        result = solve_bang_bang(path.without_contacts(), limits=limits, grid=n)
        errors.append(abs(result.traversal_time - bound) / bound)
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 0.005


def test_constant_speed_on_a_straight_line():
    """q′ constant, the end speeds at the limit: b is constant and the time
    is max_i |Δq_i| / q̇_max,i, the closed form of t = s/√b."""
    delta = np.array([0.4, -0.3, 0.2, 0.5, -0.6, 0.3, 0.8])
    q = robot.FR3_READY_Q + np.linspace(0, 1, 11)[:, None] * delta
    path = JointPath.from_knots(q)
    speed = np.min(LIMITS.velocity / np.abs(delta))
    limits = TOPPLimits(torque=None, sd_start=speed, sd_end=speed)
    result = solve_bang_bang(path, limits=limits, grid=50)
    # to solver tolerance (Clarabel's 1e-8 gap leaves b ~1e-6 inside)
    np.testing.assert_allclose(result.b, speed ** 2, rtol=1e-5)
    expected = np.max(np.abs(delta) / LIMITS.velocity)
    assert result.traversal_time == pytest.approx(expected, rel=1e-6)
    np.testing.assert_allclose(result.t, result.s * expected, rtol=1e-6,
                               atol=1e-12)
    traj = resample(path, result)
    np.testing.assert_allclose(traj.dq[:-1], np.tile(delta * speed,
                                                     (len(traj.t) - 1, 1)),
                               rtol=1e-5)


def test_contacts_make_the_path_slower(path):
    limits = TOPPLimits(contact_speed=0.02, contact_neighbors=1)
    with_contacts = solve_bang_bang(path, limits=limits)
    without = solve_bang_bang(path.without_contacts(), limits=limits)
    assert with_contacts.slack["contact_speed"].binding.size > 0
    assert without.traversal_time < with_contacts.traversal_time * 0.99
    assert "contact_speed" not in without.slack


def test_contacts_map_to_nearest_grid_point(path):
    limits = TOPPLimits(contact_speed=0.05, contact_neighbors=1)
    result = solve_bang_bang(path, limits=limits, grid=101)
    expected = set()
    for contact in path.contacts:
        k = int(np.argmin(np.abs(result.s - contact.s)))
        expected |= {k - 1, k, k + 1}
    assert set(result.contact_indices.tolist()) == expected
    on_knots = solve_bang_bang(path, limits=limits)
    assert set(on_knots.contact_indices.tolist()) == {19, 20, 21, 39, 40, 41}


def test_torque_coefficients_match_inverse_dynamics(path, plant):
    p, context = plant
    s = np.linspace(0, 1, 9)
    q, dq, ddq = path.position(s), path.velocity(s), path.acceleration(s)
    m, c, g = plan.path_torque_coefficients(p, q, dq, ddq)
    rng = np.random.default_rng(1)
    for k in range(s.size):
        b, a = rng.uniform(0.1, 2.0), rng.uniform(-3.0, 3.0)
        tau = rigid_body_torque(p, context, q[k], dq[k] * np.sqrt(b),
                                ddq[k] * b + dq[k] * a)
        np.testing.assert_allclose(m[k] * a + c[k] * b + g[k], tau,
                                   atol=1e-9 * (1 + np.abs(tau).max()))


def test_contact_coefficient_matches_finite_difference(path, plant):
    p, context = plant
    s = np.array([0.2, 0.5, 0.8])
    h = 1e-6
    q = path.position(s)
    n = np.array([0.6, 0.0, 0.8])
    coeff = plan.contact_speed_coefficients(p, q, path.velocity(s),
                                            [n, None, n])
    dp = (tcp_positions(p, context, path.position(s + h))
          - tcp_positions(p, context, path.position(s - h))) / (2 * h)
    np.testing.assert_allclose(coeff[[0, 2]], dp[[0, 2]] @ n, atol=1e-7)
    assert coeff[1] == pytest.approx(np.linalg.norm(dp[1]), abs=1e-7)


def test_presolve_and_pins_leave_the_answer_unchanged(path):
    limits = TOPPLimits(contact_speed=0.03, contact_neighbors=2)
    fast = solve_bang_bang(path, limits=limits, grid=300)
    assert fast.pinned > 0 and fast.rows_kept < 0.2 * fast.rows_total
    plain = solve_bang_bang(path, limits=limits, grid=300, presolve=False,
                       pins=False)
    assert plain.pinned == 0 and plain.rows_kept == plain.rows_total
    np.testing.assert_allclose(fast.b, plain.b, atol=1e-7 * plain.b.max())
    assert fast.traversal_time == pytest.approx(plain.traversal_time,
                                                rel=1e-8)


def test_wrong_pins_are_rejected(path, monkeypatch):
    reference = solve_bang_bang(path, grid=200)

    def pin_everything(problem):
        pins = np.ones(problem.lo.shape, dtype=bool)
        pins[:2] = pins[-2:] = False
        return pins
    # Fault injection into the program's internals (no option injects
    # wrong pins).
    monkeypatch.setattr(_program, "_pin_candidates", pin_everything)
    result = solve_bang_bang(path, grid=200)
    assert result.solves == 2 and result.pinned == 0
    np.testing.assert_allclose(result.b, reference.b,
                               atol=1e-7 * reference.b.max())


def test_result_reports_status_times_and_slack(path):
    result = solve_bang_bang(path, limits=TOPPLimits(contact_speed=0.05), grid=150)
    assert result.status == "optimal"
    assert result.dynamics_time > 0 and result.build_time > 0 and \
        result.solve_time > 0
    assert result.check_time > 0
    assert result.total_time == pytest.approx(
        result.dynamics_time + result.build_time + result.solve_time
        + result.check_time)
    assert result.refinement.rounds == 0  # a smooth path: nothing inserted
    assert result.s.shape == result.b.shape == (150,)
    assert result.a.shape == (149,)
    np.testing.assert_allclose(result.a, np.diff(result.b)
                               / (2 * np.diff(result.s)))
    np.testing.assert_allclose(result.sd, np.sqrt(result.b))
    assert np.all(result.b <= result.b_upper * (1 + 1e-9))
    for slack in result.slack.values():
        assert slack.minimum > -1e-6
        assert slack.values[slack.index] == slack.minimum
    assert result.slack["velocity"].binding.size > 0


# --- between grid points: the check and the refinement

TAUGHT_PATH = pathlib.Path(__file__).parent / "data" / "wiping_path.npz"
# Experiment C's limits (the paper's q̇_max and τ_max)
TAUGHT_LIMITS = TOPPLimits(
    velocity=np.array([2.0, 1.0, 1.5, 1.25, 3.0, 1.5, 3.0]),
    torque=np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]),
    contact_speed=0.01, contact_neighbors=3)


@pytest.fixture(scope="module")
def taught_path():
    """The path of the simulated wiping demonstration of Experiment C: its
    350 knots and 6 contact transitions as ``extract_path(demo,
    n_points=350)`` made them (see the file's ``provenance``); near-stops
    at the contacts give it sharp corners."""
    data = np.load(TAUGHT_PATH)
    contacts = [PathContact(index=int(i), s=0.0, kind=str(kind),
                            normal=normal, time=float(time))
                for i, kind, normal, time in zip(
                    data["contact_index"], data["contact_kind"],
                    data["contact_normal"], data["contact_time"])]
    return JointPath.from_knots(data["q"], contacts=contacts)


def reference_ratios(plant, path, result, limits):
    """Largest |q̇|/q̇_max and |τ|/τ_max over the 1 kHz reference (τ from
    Drake's inverse dynamics), and the largest normal TCP speed / ζ̇_max
    from central differences of the TCP position, over the samples whose
    stencil lies in a contact's window (its knot and j knots on each
    side)."""
    p, context = plant
    traj = resample(path, result, rate_hz=1000.0)
    velocity = np.max(np.abs(traj.dq) / limits.velocity)
    tau = np.array([rigid_body_torque(p, context, *x)
                    for x in zip(traj.q, traj.dq, traj.ddq)])
    torque = np.max(np.abs(tau) / limits.torque)
    contact = 0.0
    if limits.contact_speed is not None and path.contacts:
        positions = tcp_positions(p, context, traj.q)
        v_tcp = (positions[2:] - positions[:-2]) / (2 * 1e-3)
        j = limits.contact_neighbors
        for c in path.contacts:
            lo = path.s[max(0, c.index - j)]
            hi = path.s[min(path.num_knots - 1, c.index + j)]
            window = (traj.s[:-2] >= lo) & (traj.s[2:] <= hi)
            assert np.count_nonzero(window) > 3
            speed = np.abs(v_tcp[window] @ c.normal) / limits.contact_speed
            contact = max(contact, speed.max())
    return velocity, torque, contact


def test_taught_path_reference_respects_every_limit(taught_path, plant):
    """The grid solution exceeds the torque limit 2.7× between grid points
    at the corners of the taught path; refined, the 1 kHz reference meets
    every limit within 1 %, and is not slower."""
    plain = solve_bang_bang(taught_path, limits=TAUGHT_LIMITS, refinement=None)
    assert plain.refinement is None and plain.check_time == 0.0
    before = reference_ratios(plant, taught_path, plain, TAUGHT_LIMITS)
    assert before[0] > 1.03 and before[1] > 2.0 and before[2] > 1.02
    result = solve_bang_bang(taught_path, limits=TAUGHT_LIMITS)
    report = result.refinement
    assert report.converged and report.screened
    assert report.rounds >= 1 and report.inserted > 0
    assert result.s.size == plain.s.size + report.inserted
    assert np.all(np.isin(report.inserted_s, result.s))
    assert np.all(np.isin(taught_path.s, result.s))  # the knots stay
    assert report.worst_ratio <= 1.0 + report.tolerance
    velocity, torque, contact = reference_ratios(plant, taught_path, result,
                                                 TAUGHT_LIMITS)
    assert velocity <= 1.01 and torque <= 1.01 and contact <= 1.01
    # the limits still bind, and the path takes (about) no longer
    assert min(velocity, torque, contact) > 0.98
    assert result.traversal_time < 1.01 * plain.traversal_time
    # the contact limit holds on the same s ranges, at every point in them
    for c in taught_path.contacts:
        lo, hi = taught_path.s[c.index - 3], taught_path.s[c.index + 3]
        inside = np.flatnonzero((result.s >= lo) & (result.s <= hi))
        assert set(inside.tolist()) <= set(result.contact_indices.tolist())


def check_point_ratios(plant, path, result, limits, sub_points=7):
    """|τ|/τ_max and |q̇|/q̇_max at the check points (sub_points equally
    spaced inside every interval) of a result, from Drake's inverse
    dynamics with the interval's s̈ and b linear in s."""
    p, context = plant
    lam = np.arange(1, sub_points + 1) / (sub_points + 1)
    s, b, a = result.s, result.b, result.a
    sigma = (s[:-1, None] + np.diff(s)[:, None] * lam).ravel()
    b_in = (b[:-1, None] + np.diff(b)[:, None] * lam).ravel()
    a_in = np.repeat(a, sub_points)
    q, dq, ddq = path.position(sigma), path.velocity(sigma), \
        path.acceleration(sigma)
    qd = dq * np.sqrt(b_in)[:, None]
    qdd = ddq * b_in[:, None] + dq * a_in[:, None]
    tau = np.array([rigid_body_torque(p, context, *x)
                    for x in zip(q, qd, qdd)])
    return (np.max(np.abs(tau) / limits.torque),
            np.max(np.abs(qd) / limits.velocity))


def test_report_bounds_the_limits_at_the_check_points(taught_path, plant):
    """The RefinementReport's bounds (from interval bounds, the torque
    model with its error estimate, and exact dynamics where needed) are
    upper bounds of the values at the check points."""
    result = solve_bang_bang(taught_path, limits=TAUGHT_LIMITS)
    torque, velocity = check_point_ratios(plant, taught_path, result,
                                          TAUGHT_LIMITS)
    bound = result.refinement.bound
    assert torque <= bound["torque"] + 1e-9
    assert velocity <= bound["velocity"] + 1e-9
    assert torque > 0.99 and velocity > 0.99


def test_refinement_does_nothing_on_a_smooth_path(path, plant):
    limits = TOPPLimits(contact_speed=0.03, contact_neighbors=2)
    plain = solve_bang_bang(path, limits=limits, grid=200, refinement=None)
    result = solve_bang_bang(path, limits=limits, grid=200)
    report = result.refinement
    assert report.converged and report.rounds == 0 and report.inserted == 0
    assert result.solves == plain.solves
    np.testing.assert_array_equal(result.s, plain.s)
    np.testing.assert_array_equal(result.b, plain.b)
    # the exact dynamics are needed at few check points: the bounds and the
    # screen clear the others
    assert report.screened and report.exact_points < 0.01 * 7 * 199
    torque, velocity = check_point_ratios(plant, path, result, limits)
    assert torque <= report.bound["torque"] + 1e-9
    assert velocity <= report.bound["velocity"] + 1e-9
    assert max(torque, velocity) < 1.001  # well inside the tolerance


def test_coarse_grid_is_refined(path, plant):
    """30 grid points on the smooth path: the grid solution exceeds the
    velocity and torque limits between grid points; refinement inserts
    points where they are exceeded, and the 1 kHz reference then meets
    them."""
    limits = TOPPLimits()
    unrefined = solve_bang_bang(path, limits=limits, grid=30,
                           refinement=Refinement(max_rounds=0, margin=0.0))
    report = unrefined.refinement
    assert not report.converged and report.rounds == 0
    assert report.bound["velocity"] > 1.02 and report.bound["torque"] > 1.005
    assert "NOT within" in unrefined.message
    velocity, torque, _ = reference_ratios(plant, path, unrefined, limits)
    assert velocity > 1.02 and torque > 1.005
    result = solve_bang_bang(path, limits=limits, grid=30)
    assert result.refinement.converged and result.refinement.inserted > 0
    velocity, torque, _ = reference_ratios(plant, path, result, limits)
    assert velocity <= 1.01 and torque <= 1.01


def test_screen_changes_the_cost_not_the_answer(taught_path):
    screened = solve_bang_bang(taught_path, limits=TAUGHT_LIMITS)
    exact = solve_bang_bang(taught_path, limits=TAUGHT_LIMITS,
                       refinement=Refinement(screen=False, margin=0.0))
    assert exact.refinement.converged and not exact.refinement.screened
    assert exact.refinement.exact_points > \
        5 * screened.refinement.exact_points
    assert exact.traversal_time == pytest.approx(screened.traversal_time,
                                                 rel=1e-3)


def test_a_failed_estimate_falls_back_to_exact_dynamics(taught_path, plant,
                                                        monkeypatch):
    """With (almost) no error allowed for the models, their tests fail and
    every check point is evaluated exactly; the answer stays right."""
    monkeypatch.setattr(_check, "ESTIMATE_FACTOR", 0.0)
    monkeypatch.setattr(_check, "ESTIMATE_FLOOR", 1e-12)
    result = solve_bang_bang(taught_path, limits=TAUGHT_LIMITS)
    report = result.refinement
    assert not report.screened and report.converged
    assert report.exact_points >= 7 * (result.s.size - 1)
    torque, _ = check_point_ratios(plant, taught_path, result,
                                   TAUGHT_LIMITS)
    assert torque <= report.bound["torque"] + 1e-9 <= 1.005 + 1e-9


@pytest.mark.parametrize("kwargs, match", [
    (dict(tolerance=0.0), "tolerance: must be > 0"),
    (dict(tolerance=np.nan), "tolerance: must be finite"),
    (dict(sub_points=0), "sub_points: must be an integer ≥ 1"),
    (dict(sub_points=2.5), "sub_points"),
    (dict(max_rounds=-1), "max_rounds: must be an integer ≥ 0"),
    (dict(screen="yes"), "screen: expected True or False"),
])
def test_refinement_rejects_bad_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Refinement(**kwargs)


# --- TOPPError: infeasible limits name the grid index and the constraint


def test_contact_speed_zero_names_the_contact(path):
    with pytest.raises(TOPPError, match="contact_speed.*grid index 20") as e:
        solve_bang_bang(path, limits=TOPPLimits(contact_speed=0.0,
                                           contact_neighbors=0))
    assert (e.value.index, e.value.constraint) == (20, "contact_speed")


def test_torque_below_gravity_names_first_index_and_joint(path, plant):
    p, context = plant
    gravity = np.array([rigid_body_torque(p, context, q, np.zeros(7),
                                          np.zeros(7)) for q in path.q])
    joint = int(np.argmax(np.min(np.abs(gravity), axis=0)))
    torque = LIMITS.effort.copy()
    torque[joint] = 0.5 * np.max(np.abs(gravity[:, joint]))
    first = int(np.flatnonzero(np.abs(gravity[:, joint]) > torque[joint])[0])
    with pytest.raises(TOPPError, match=f"joint {joint + 1}.*gravity.*"
                       f"grid index {first}") as e:
        solve_bang_bang(path, limits=TOPPLimits(torque=torque))
    assert (e.value.index, e.value.constraint, e.value.joint) == (
        first, "torque", joint + 1)


def test_start_speed_above_velocity_limit(path):
    with pytest.raises(TOPPError, match="sd_start.*grid index 0.*velocity") \
            as e:
        solve_bang_bang(path, limits=TOPPLimits(sd_start=10.0), grid=100)
    assert (e.value.index, e.value.constraint) == (0, "velocity")


# On a straight line q″ = 0, so |Δq_i s̈| ≤ q̈_max,i: |s̈| ≤ A =
# q̈_max,7/|Δq_7| (joint 7 binds first, joint 5 next), and b changes by at
# most 2 A Δs.
DELTA = np.array([0.4, -0.3, 0.2, 0.5, -0.6, 0.3, 0.8])
ACCELERATION = np.full(7, 2.0)
A_FIRST, A_SECOND = 2.0 / 0.8, 2.0 / 0.6


def straight_line(contacts=()):
    q = robot.FR3_READY_Q + np.linspace(0, 1, 11)[:, None] * DELTA
    return JointPath.from_knots(q, contacts=contacts)


def test_contact_speed_the_path_cannot_slow_down_to():
    """From ṡ² = b0 the path can slow to b0 − 2 A s at best: the contact at
    s = 0.5 (knot 5) cannot be met when b0 > b_c + A, and it can once joint
    7's limit is gone (b0 < b_c + 0.8 A + 0.2 A_second)."""
    path = straight_line([PathContact(index=5, s=0.0, kind="touchdown")])
    zeta = plan.contact_speed_coefficients(
        robot.MakeFr3Plant(), path.position([0.5]), path.velocity([0.5]),
        [None])[0]
    b_contact = (0.01 / zeta) ** 2
    b0 = b_contact + 0.5 * (A_FIRST + 0.8 * A_FIRST + 0.2 * A_SECOND)
    limits = TOPPLimits(torque=None, acceleration=ACCELERATION,
                        contact_speed=0.01, contact_neighbors=0,
                        sd_start=np.sqrt(b0))
    with pytest.raises(TOPPError, match="contact_speed.*grid index 5.*"
                       "acceleration limit of joint 7.*slow") as e:
        solve_bang_bang(path, limits=limits)
    assert (e.value.index, e.value.constraint) == (5, "contact_speed")


def test_end_speed_the_path_cannot_reach():
    """From rest, b ≤ 2 A s: ṡ_end² = 2.02 A is out of reach at s = 1."""
    b_end = 2 * A_FIRST * 1.01
    assert b_end < 2 * (0.9 * A_FIRST + 0.1 * A_SECOND)
    limits = TOPPLimits(torque=None, acceleration=ACCELERATION,
                        sd_end=np.sqrt(b_end))
    with pytest.raises(TOPPError, match="end_speed.*grid index 10.*"
                       "acceleration limit of joint 7") as e:
        solve_bang_bang(straight_line(), limits=limits)
    assert (e.value.index, e.value.constraint, e.value.joint) == (
        10, "end_speed", 7)
    # just inside the reachable speed it solves, in the closed-form time
    # of constant acceleration A from rest: T = √(2 / A)
    limits = TOPPLimits(torque=None, acceleration=ACCELERATION,
                        sd_end=np.sqrt(2 * A_FIRST))
    result = solve_bang_bang(straight_line(), limits=limits)
    assert result.traversal_time == pytest.approx(np.sqrt(2 / A_FIRST),
                                                  rel=1e-6)


# --- bad arguments


@pytest.mark.parametrize("kwargs, match", [
    (dict(velocity=np.ones(6)), "velocity: expected shape"),
    (dict(velocity=-np.ones(7)), "velocity: limits must be finite and > 0"),
    (dict(torque=np.full(7, np.nan)), "torque: limits must be finite"),
    (dict(acceleration="fast"), "acceleration: expected 7 numbers"),
    (dict(contact_speed=-0.1), "contact_speed: must be ≥ 0"),
    (dict(contact_speed=np.inf), "contact_speed: must be finite"),
    (dict(contact_neighbors=-1), "contact_neighbors"),
    (dict(contact_neighbors=1.5), "contact_neighbors"),
    (dict(sd_start=-1.0), "sd_start"),
    (dict(sd_end=True), "sd_end"),
])
def test_limits_reject_bad_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TOPPLimits(**kwargs)


@pytest.mark.parametrize("kwargs, match", [
    (dict(grid="uniform"), "grid"),
    (dict(grid=2), "grid: need at least 3"),
    (dict(grid=np.array([0.0, 0.6, 0.5, 1.0])), "grid: an array grid"),
    (dict(grid=np.array([0.1, 0.5, 1.0])), "grid: an array grid"),
    (dict(objective="fast"), "objective"),
    (dict(solver="gurobi"), "solver"),
    (dict(objective="time", solver="osqp"), "OSQP cannot solve"),
    (dict(limits=dict(velocity=np.ones(7))), "limits: expected a TOPPLimits"),
    (dict(plant="fr3"), "plant"),
    (dict(refinement=0.005), "refinement: expected a Refinement"),
])
def test_solve_rejects_bad_arguments(path, kwargs, match):
    with pytest.raises(ValueError, match=match):
        solve_bang_bang(path, **kwargs)


def test_solve_rejects_a_plant_without_the_tool_for_contacts(path):
    with pytest.raises(ValueError, match="wiping tool"):
        solve_bang_bang(path, limits=TOPPLimits(contact_speed=0.05),
                   plant=robot.MakeFr3Plant(with_tool=False))


def test_solve_rejects_non_path():
    with pytest.raises(ValueError, match="path: expected"):
        solve_bang_bang(np.zeros((10, 7)))

"""The smooth profile under the FR3's complete limit set, and the 1 kHz
command-stream check, against independent computations: finite
differences of the streamed positions, Drake's inverse dynamics
(CalcMassMatrix, CalcBiasTerm, gravity — other calls than the check's),
ODE integration of ṡ = √b(s), the FCI's velocity formula written out."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from kinteach_drake import execute, robot
from kinteach_drake.plan import (JointPath, TOPPError, TOPPLimits, resample,
                                 solve_topp)
from kinteach_drake.plan.trajectory import smooth_motion
from test_topp import contact_path

LIMITS = robot.GetFr3Limits()
UP = np.array([0.0, 0.0, 1.0])
H = 1e-3


@pytest.fixture(scope="module")
def path():
    """The seeded path of the TOPP tests, with its two contacts."""
    return contact_path()


@pytest.fixture(scope="module")
def fr3_solution(path):
    limits = TOPPLimits.preset("fr3", contact_speed=0.03,
                               contact_neighbors=2)
    result = solve_topp(path, limits=limits, grid=250)
    return limits, result, resample(path, result)


def drake_torque(plant, context, q, v, a):
    """M(q)a + C(q, v)v − τ_g(q) from the mass matrix, the bias term and
    the gravity force (not CalcInverseDynamics, which the check uses)."""
    plant.SetPositionsAndVelocities(context, np.concatenate([q, v]))
    return plant.CalcMassMatrix(context) @ a + plant.CalcBiasTerm(context) \
        - plant.CalcGravityGeneralizedForces(context)


def test_fr3_stream_meets_every_limit_by_its_own_differences(fr3_solution):
    limits, result, traj = fr3_solution
    assert result.profile == "smooth" and result.iterations >= 1
    # rest before and after, as the robot sees the stream
    q = np.vstack([traj.q[:1]] * 3 + [traj.q] + [traj.q[-1:]] * 3)
    v = np.diff(q, axis=0) / H
    a = np.diff(v, axis=0) / H
    j = np.diff(a, axis=0) / H
    assert np.max(np.abs(v) / limits.velocity) <= 1.0
    acc = np.max(np.abs(a) / limits.acceleration)
    jerk = np.max(np.abs(j) / limits.jerk)
    assert acc <= 1.0 and jerk <= 1.0
    # the acceleration limit binds (the profile is not just slow)
    assert acc > 0.95
    plant = robot.MakeFr3Plant(with_tool=True)
    context = plant.CreateDefaultContext()
    vc = (q[2:] - q[:-2]) / (2 * H)
    tau = np.array([drake_torque(plant, context, *x)
                    for x in zip(q[1:-1], vc, a)])
    assert np.max(np.abs(tau) / limits.torque) <= 1.0
    rate = np.max(np.abs(np.diff(tau, axis=0)) / H / limits.torque_rate)
    assert 0.9 < rate <= 1.0


def test_acceleration_is_continuous_and_starts_from_rest(fr3_solution):
    """q̈ of the reference changes per sample by at most jerk · 1 ms (no
    jump anywhere, also at the grid points), and starts and ends at 0."""
    limits, result, traj = fr3_solution
    step = np.max(np.abs(np.diff(traj.ddq, axis=0)), axis=0)
    assert np.all(step <= limits.jerk * H * 1.0001)
    np.testing.assert_allclose(traj.ddq[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(traj.ddq[-1], 0.0, atol=1e-12)
    np.testing.assert_allclose(traj.dq[0], 0.0, atol=1e-12)
    # the reference's q̈ column is the chain rule of the positions: their
    # central second difference is q̈ averaged with the hat kernel, within
    # max|q⃛| · h/3 of it
    fd = (traj.q[2:] - 2 * traj.q[1:-1] + traj.q[:-2]) / H ** 2
    assert np.all(np.abs(fd - traj.ddq[1:-1]) <= limits.jerk * H / 3)


def test_traversal_is_within_ten_percent_of_the_lower_bound(path,
                                                            fr3_solution):
    limits, result, _ = fr3_solution
    bound = solve_topp(path, limits=limits.without("jerk", "torque_rate"),
                       grid=250, profile="bang-bang")
    assert bound.traversal_time < result.traversal_time <= \
        1.10 * bound.traversal_time
    assert result.lower_bound_time <= result.traversal_time


def test_the_check_passes_the_fr3_stream_and_agrees_with_it(path,
                                                            fr3_solution):
    limits, result, traj = fr3_solution
    check = execute.check_trajectory(
        traj, limits, contacts=execute.contacts_of(path, result))
    assert check.passed, check.table()
    assert set(check.ratio) == {"position", "velocity", "acceleration",
                                "jerk", "torque", "torque_rate",
                                "contact_speed"}
    assert check.ratio["contact_speed"].shape == (2,)
    assert np.all(check.ratio["contact_speed"] > 0.9)


def test_time_reconstruction_matches_ode_integration(fr3_solution):
    """t(s) of the closed form against ṡ = √b(s) integrated with
    solve_ivp on the smooth profile (s̈ linear in s between grid points),
    from the end of the rest ramp."""
    _, result, traj = fr3_solution
    s, b, a = result.s, result.b, result.sdd

    def sdot(t, y):
        k = min(np.searchsorted(s, y[0], side="right") - 1, s.size - 2)
        ds = s[k + 1] - s[k]
        x = y[0] - s[k]
        slope = (a[k + 1] - a[k]) / ds
        return [np.sqrt(max(b[k] + 2 * a[k] * x + slope * x * x, 0.0))]

    # from s_1 (after the constant-s⃛ ramp) to s_{K−1}
    stop = lambda t, y: y[0] - s[-2]  # noqa: E731
    stop.terminal = True
    sol = solve_ivp(sdot, (result.t[1], result.t[1] + 10), [s[1]],
                    events=stop, rtol=1e-11, atol=1e-13, max_step=1e-3)
    assert sol.t_events[0][0] == pytest.approx(result.t[-2], rel=1e-7)
    # the ramp from rest: s = s_0 + J t³/6, J = (2/9) b_1^{3/2}/Δs²
    J = (2 / 9) * b[1] ** 1.5 / (s[1] - s[0]) ** 2
    assert result.t[1] == pytest.approx((6 * (s[1] - s[0]) / J) ** (1 / 3))
    inside = traj.t < result.t[1]
    np.testing.assert_allclose(traj.s[inside], J * traj.t[inside] ** 3 / 6,
                               atol=1e-15)


@pytest.mark.parametrize("slope", [4.0, -4.0, 1e-9, 0.0])
def test_smooth_motion_closed_form_matches_integration(slope):
    """σ̈ = a + a′σ from σ = 0, σ̇ = √b: the closed form (cosh, cos or the
    series near 0) against solve_ivp."""
    root, a = 0.7, -0.3
    T = 0.4
    sol = solve_ivp(lambda t, y: [y[1], a + slope * y[0]], (0, T),
                    [0.0, root], rtol=1e-12, atol=1e-14, dense_output=True)
    t = np.linspace(0.0, T, 9)
    sigma, speed, acc, jerk = smooth_motion(root, a, slope, t)
    y = sol.sol(t)
    np.testing.assert_allclose(sigma, y[0], atol=1e-11)
    np.testing.assert_allclose(speed, y[1], atol=1e-11)
    np.testing.assert_allclose(acc, a + slope * y[0], atol=1e-11)
    np.testing.assert_allclose(jerk, slope * y[1], atol=1e-11)


def test_velocity_formula_is_the_fci_one():
    """The position-dependent limit, written out from the FCI
    documentation's formula with the JSON's coefficients."""
    import json
    data = json.loads(robot.FR3_PARAMETERS.read_text())
    fci = data["joint_limit_variants"]["fci_2025_10"]
    qmax, qmin = np.array(fci["upper"]), np.array(fci["lower"])
    off, dec = np.array(fci["qdot_offset"]), np.array(fci["qddot_dec"])
    vmax = np.array([j["velocity"] for j in data["joints"]
                     if j["type"] == "revolute"])
    formula = robot.GetFr3VelocityFormula()
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(qmin, qmax)
        up = [min(vmax[i], max(0.0, -off[i] + np.sqrt(max(
            0.0, 2 * dec[i] * (qmax[i] - q[i]))))) for i in range(7)]
        down = [max(-vmax[i], min(0.0, off[i] - np.sqrt(max(
            0.0, 2 * dec[i] * (q[i] - qmin[i]))))) for i in range(7)]
        np.testing.assert_allclose(formula.upper(q), up)
        np.testing.assert_allclose(formula.lower(q), down)
    np.testing.assert_allclose(formula.upper(robot.FR3_READY_Q), vmax)


def test_position_dependent_velocity_binds_near_a_position_limit():
    """Joint 1 sweeps toward its upper limit: the planned speed stays
    below the formula's limit at every sample, which is well below the
    constant 2.62 rad/s there."""
    q = np.tile(robot.FR3_READY_Q, (30, 1))
    q[:, 0] = np.linspace(0.0, LIMITS.position_upper[0] - 0.02, 30)
    path = JointPath.from_knots(q)
    limits = TOPPLimits.preset("fr3")
    result = solve_topp(path, limits=limits, grid=200)
    traj = resample(path, result)
    formula = robot.GetFr3VelocityFormula()
    assert np.all(traj.dq[:, 0] <= formula.upper(traj.q)[:, 0] + 1e-12)
    check = execute.check_trajectory(traj, limits)
    assert check.passed, check.table()
    near = traj.q[:, 0] > LIMITS.position_upper[0] - 0.1
    assert np.max(traj.dq[near, 0]) < 0.5 * LIMITS.velocity[0]


def test_scp_objective_never_decreases(path):
    limits = TOPPLimits.preset("fr3")
    from kinteach_drake.plan import _smooth
    seen = []
    real = _smooth.solve_smooth

    def spy(*args, **kwargs):
        out = real(*args, **kwargs)
        seen.append(out)
        return out

    import kinteach_drake.plan.topp as topp
    original = topp.solve_smooth
    topp.solve_smooth = spy
    try:
        result = solve_topp(path.without_contacts(), limits=limits,
                            grid=150, max_iterations=5, scp_tolerance=1e-9)
    finally:
        topp.solve_smooth = original
    assert result.iterations == sum(s.iterations for s in seen)
    for solution in seen:
        assert np.all(np.diff(solution.objectives) >= -1e-9 * abs(
            solution.objectives[0]))


def test_scp_stopping_rule_predicts_the_next_iterations_gain(path):
    """The multipliers' first-order prediction of the next iteration's
    gain (the SCP's stopping rule) against the gain that iteration makes
    when it is run."""
    limits = TOPPLimits.preset("fr3", contact_speed=0.03,
                               contact_neighbors=2)
    from kinteach_drake.plan import _smooth
    seen = []
    real = _smooth.solve_smooth

    def spy(*args, **kwargs):
        out = real(*args, **kwargs)
        seen.append(out)
        return out

    import kinteach_drake.plan.topp as topp
    original = topp.solve_smooth
    topp.solve_smooth = spy
    try:
        solve_topp(path, limits=limits, grid=250, max_iterations=2,
                   scp_tolerance=1e-12)
    finally:
        topp.solve_smooth = original
    first = seen[0]
    assert first.iterations == 2
    made = (first.objectives[1] - first.objectives[0]) / first.objectives[0]
    assert made > 0
    assert first.gains[0] == pytest.approx(made, rel=0.1)


def test_check_between_grid_points_screen_bounds_every_check_point(path):
    """The torque and torque-rate bounds over whole intervals against the
    model at every check point (Refinement(screen=False)): the same
    profile, and every reported value an upper bound of the unscreened
    one."""
    limits = TOPPLimits.preset("fr3", contact_speed=0.03,
                               contact_neighbors=2)
    from kinteach_drake.plan import Refinement
    screened = solve_topp(path, limits=limits, grid=150)
    full = solve_topp(path, limits=limits, grid=150,
                      refinement=Refinement(screen=False))
    np.testing.assert_array_equal(screened.s, full.s)
    np.testing.assert_allclose(screened.b, full.b, rtol=1e-9, atol=1e-12)
    for name, value in full.refinement.bound.items():
        assert screened.refinement.bound[name] >= value - 1e-12, name
    # the torque (far from its limit) was bounded, not evaluated
    assert screened.refinement.bound["torque"] > full.refinement.bound[
        "torque"]
    assert not full.refinement.screened and screened.refinement.screened


def test_path_outside_the_position_limits_names_joint_and_knot():
    q = np.tile(robot.FR3_READY_Q, (10, 1))
    q[:, 3] = np.linspace(-2.0, LIMITS.position_upper[3] + 0.05, 10)
    with pytest.raises(TOPPError, match="position: .* joint 4") as error:
        solve_topp(JointPath.from_knots(q), limits=TOPPLimits.preset("fr3"))
    assert error.value.constraint == "position" and error.value.joint == 4


def test_contact_limit_at_touchdowns_leaves_liftoffs_free(path):
    limits = TOPPLimits.preset("paper", contact_speed=0.02,
                               contact_neighbors=1)
    every = solve_topp(path, limits=limits, grid=120)
    touch = solve_topp(path, limits=TOPPLimits.preset(
        "paper", contact_speed=0.02, contact_neighbors=1,
        contact_limit_at="touchdowns"), grid=120)
    k = [int(np.argmin(np.abs(every.s - c.s))) for c in path.contacts]
    assert set(touch.contact_indices.tolist()) == {k[0] - 1, k[0], k[0] + 1}
    assert len(every.contact_indices) == 6
    assert touch.traversal_time < every.traversal_time


def test_bang_bang_profile_refuses_jerk_limits(path):
    with pytest.raises(ValueError, match="profile: the bang-bang"):
        solve_topp(path, limits=TOPPLimits.preset("fr3"),
                   profile="bang-bang")


# --- the check on streams with a known answer


def test_check_of_a_constant_velocity_stream():
    """A ramp at 1 rad/s in joint 1 from rest: the velocity ratio is
    1/2.62; the start from rest is a step of 1 rad/s in one ms: the
    acceleration 1000 rad/s² and the jerk 1e6 rad/s³ are reported at the
    start."""
    n = 200
    q = np.tile(robot.FR3_READY_Q, (n, 1))
    q[:, 0] += 1.0 * H * np.arange(n)
    limits = TOPPLimits.preset("fr3")
    check = execute.check_command_stream(q, limits)
    assert check.ratio["velocity"][0] == pytest.approx(1.0 / 2.62)
    assert check.ratio["acceleration"][0] == pytest.approx(1000.0 / 10.0)
    assert check.ratio["jerk"][0] == pytest.approx(1e6 / 5000.0)
    assert not check.passed
    assert ("jerk", 1) in [v[:2] for v in check.violations()]
    assert ("velocity", 1) not in [v[:2] for v in check.violations()]
    assert check.time["acceleration"][0] in (-H, 0.0, (n - 1) * H, n * H)


def test_check_torque_is_drakes_inverse_dynamics():
    """A smooth stream: the check's torque equals M q̈ + C q̇ − τ_g from
    the mass matrix and bias term at central differences."""
    t = np.arange(0, 0.3, H)
    shape = (1 - np.cos(2 * np.pi * t / t[-1]))[:, None]
    q = robot.FR3_READY_Q + 0.1 * shape * np.linspace(1, -1, 7)
    limits = TOPPLimits.preset("paper")
    check = execute.check_command_stream(q, limits)
    plant = robot.MakeFr3Plant(with_tool=True)
    context = plant.CreateDefaultContext()
    x = np.vstack([q[:1]] * 3 + [q] + [q[-1:]] * 3)
    vc = (x[2:] - x[:-2]) / (2 * H)
    a = (x[2:] - 2 * x[1:-1] + x[:-2]) / H ** 2
    tau = np.array([drake_torque(plant, context, *y)
                    for y in zip(x[1:-1], vc, a)])
    np.testing.assert_allclose(check.ratio["torque"],
                               np.max(np.abs(tau), axis=0) / limits.torque,
                               rtol=1e-9)
    assert "jerk" not in check.ratio  # the paper's set has no jerk limit


def test_check_contact_speed_from_tcp_positions():
    """Joint 2 moves the TCP; the contact speed at a marked contact is the
    TCP's step along n per ms, against its limit."""
    n = 100
    q = np.tile(robot.FR3_READY_Q, (n, 1))
    q[:, 1] += 0.2 * H * np.arange(n)
    plant = robot.SharedFr3Plant(with_tool=True)
    context = plant.CreateDefaultContext()
    frame = robot.GetTcpFrame(plant)
    p = []
    for k in (49, 50):
        plant.SetPositions(context, q[k])
        p.append(frame.CalcPoseInWorld(context).translation())
    expected = abs((p[1] - p[0])[2]) / H
    limits = TOPPLimits.preset("paper", contact_speed=expected / 0.5)
    check = execute.check_command_stream(
        q, limits, contacts=[execute.StreamContact(50 * H, UP)])
    assert check.ratio["contact_speed"][0] == pytest.approx(0.5, rel=1e-3)

"""The 1-D damping analysis (kinteach_drake.damping) against independent
computations: ODE integration of eq. 6 with scipy's solve_ivp (which uses h
only, never H, δ's formula or the Appendix integral), quadrature of h, and
the paper's closed forms."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad, solve_ivp

from kinteach_drake.teach.damping import (PROFILES, ForceProfile, arrival_time,
                                          arrival_time_bound,
                                          closed_loop_damping,
                                          damping_coefficient, trajectory)

# The profiles as the paper defines them, written independently of the
# module (used by the reference integrations below).
REFERENCE_H = {
    "h1": lambda x: 1.0,
    "h2": lambda x: math.sqrt(x),
    "h3": lambda x: x,
    "h4": lambda x: x * x,
    "h5": lambda x: 3.0 * x ** 2 - 2.0 * x ** 3,
}


def quarter_sine(x):
    """A profile outside the paper's list, to exercise the generic path."""
    return math.sin(0.5 * math.pi * x)


CUSTOM = ForceProfile.from_function(quarter_sine, name="quarter-sine")
ALL_PROFILES = {**PROFILES, "quarter-sine": CUSTOM}
ALL_REFERENCE_H = {**REFERENCE_H, "quarter-sine": quarter_sine}


def random_phases(seed, count=20):
    """Parameter sets of the issue: η in [0.5, 20] kg, ξ0 − ξ1 in
    [0.01, 0.5] m, ξ̇0 in [−2, −0.01] m/s, ξ̇1 in (ξ̇0, 0); plus the paper's
    values and two extreme ratios ξ̇0/ξ̇1."""
    rng = np.random.default_rng(seed)
    phases = [(5.0, 0.2, 0.0, -0.5, -0.002),
              (0.5, 0.01, 0.0, -2.0, -0.001),
              (20.0, 0.3, -0.1, -1.0, -0.999)]
    while len(phases) < count + 3:
        eta = rng.uniform(0.5, 20.0)
        xi1 = rng.uniform(-0.5, 0.5)
        xi0 = xi1 + rng.uniform(0.01, 0.5)
        xi_dot0 = rng.uniform(-2.0, -0.01)
        xi_dot1 = rng.uniform(xi_dot0, 0.0)
        if xi_dot0 < xi_dot1 < 0.0:
            phases.append((eta, xi0, xi1, xi_dot0, xi_dot1))
    return phases


def integrate_eq6(h, eta, xi0, xi1, xi_dot0, delta, t_final):
    """η ξ̈ + δ h((ξ0 − ξ)/(ξ0 − ξ1)) ξ̇ = 0 until ξ = ξ1 (terminal event)."""
    length = xi0 - xi1

    def rhs(_, y):
        u = max((xi0 - y[0]) / length, 0.0)
        return [y[1], -delta * h(u) * y[1] / eta]

    def arrival(_, y):
        return y[0] - xi1
    arrival.terminal, arrival.direction = True, -1.0

    return solve_ivp(rhs, (0.0, t_final), [xi0, xi_dot0], method="DOP853",
                     rtol=1e-12, atol=[1e-14, 1e-14], events=arrival,
                     dense_output=True)


# ---------------------------------------------------------------------------
# Profiles

@pytest.mark.parametrize("name", sorted(PROFILES))
def test_profile_matches_definition_and_quadrature(name):
    profile, h = PROFILES[name], REFERENCE_H[name]
    x = np.linspace(0.0, 1.0, 101)
    np.testing.assert_allclose(profile.h(x), [h(v) for v in x],
                               rtol=1e-14, atol=1e-15)
    H_quad = [quad(h, 0.0, v, epsabs=1e-15, epsrel=1e-13)[0] for v in x]
    np.testing.assert_allclose(profile.H(x), H_quad, rtol=1e-12, atol=1e-15)
    assert profile.H1 == pytest.approx(quad(h, 0.0, 1.0)[0], rel=1e-12)
    assert profile.H(1.0) == pytest.approx(profile.H1, rel=1e-15)
    assert profile.name == name
    assert profile.smooth == (h(0.0) == 0.0)
    assert profile.h(1.0) == 1.0


def test_profile_scalar_and_array_evaluation():
    profile = PROFILES["h5"]
    assert type(profile.h(0.25)) is float
    assert type(profile.H(0.25)) is float
    x = np.array([[0.0, 0.25], [0.5, 1.0]])
    assert profile.h(x).shape == (2, 2)
    assert profile.H(x).shape == (2, 2)
    assert profile.h(x)[0, 1] == profile.h(0.25)


def test_profiles_are_frozen_values():
    with pytest.raises(AttributeError):
        PROFILES["h3"].name = "other"
    assert PROFILES["h3"] == PROFILES["h3"]
    assert PROFILES["h3"] != ForceProfile.from_function(lambda x: x,
                                                        name="h3")


@pytest.mark.parametrize("name", ["h2", "h3", "h4", "h5"])
def test_from_function_reproduces_builtin(name):
    # h given as a plain (non-vectorised) Python function.
    made = ForceProfile.from_function(REFERENCE_H[name], name="copy")
    builtin = PROFILES[name]
    x = np.random.default_rng(1).uniform(0.0, 1.0, 2000)
    x = np.concatenate(([0.0, 1e-9, 1e-6, 1.0 - 1e-9, 1.0], x))
    # The accuracy documented in from_function (√x: infinite slope at 0).
    documented = 2e-10 if name == "h2" else 1e-12
    assert np.max(np.abs(made.H(x) - builtin.H(x))) < documented
    np.testing.assert_allclose(made.h(x), builtin.h(x), rtol=1e-14,
                               atol=1e-15)
    assert made.H1 == pytest.approx(builtin.H1, rel=1e-13)
    assert made.smooth and made.name == "copy"


def test_from_function_vectorised_and_non_smooth():
    made = ForceProfile.from_function(lambda x: 0.5 + 0.5 * np.asarray(x),
                                      name="half")
    assert not made.smooth
    assert made.H1 == pytest.approx(0.75, rel=1e-13)
    assert made.H(0.5) == pytest.approx(0.25 + 0.0625, rel=1e-12)
    assert made.h(np.array([0.0, 1.0])).tolist() == [0.5, 1.0]


@pytest.mark.parametrize("h, message", [
    (lambda x: 1.0 - x, "monotonically increasing"),
    (lambda x: math.sin(3.0 * x) / math.sin(3.0), "within"),
    (lambda x: 2.0 * x - 1.0, "within"),
    (lambda x: 0.5 * x, r"h\(1\) = 1"),
    (lambda x: x if x < 0.5 else float("nan"), "finite"),
    (lambda x: math.log(x - 0.5), "evaluated"),
    (lambda x: complex(x, 1.0), "evaluated"),
])
def test_from_function_rejects_invalid_profiles(h, message):
    with pytest.raises(ValueError, match=rf"^h: .*{message}"):
        ForceProfile.from_function(h, name="bad")


def test_from_function_rejects_bad_arguments():
    with pytest.raises(ValueError, match="^h: must be callable"):
        ForceProfile.from_function(0.5)
    with pytest.raises(ValueError, match="^name:"):
        ForceProfile.from_function(lambda x: x, name="")
    with pytest.raises(ValueError, match="^grid_points:"):
        ForceProfile.from_function(lambda x: x, grid_points=3)


@pytest.mark.parametrize("x", [-0.1, 1.5, float("nan"), np.array([0.5, 2.0]),
                               np.array([np.nan])])
@pytest.mark.parametrize("method", ["h", "H"])
def test_profile_rejects_arguments_outside_unit_interval(x, method):
    with pytest.raises(ValueError, match=r"^x: must lie in \[0, 1\]"):
        getattr(PROFILES["h2"], method)(x)


# ---------------------------------------------------------------------------
# Open loop: eqs. 6, 7, 9, Remark 1 and the Appendix against solve_ivp

@pytest.mark.parametrize("name", sorted(ALL_PROFILES))
def test_phase_against_ode_integration(name):
    profile, h = ALL_PROFILES[name], ALL_REFERENCE_H[name]
    for eta, xi0, xi1, xi_dot0, xi_dot1 in random_phases(seed=len(name)):
        phase = (xi0, xi1, xi_dot0, xi_dot1)
        delta = damping_coefficient(eta, *phase, profile)
        bound = arrival_time_bound(*phase)
        solution = integrate_eq6(h, eta, xi0, xi1, xi_dot0, delta,
                                 t_final=2.0 * bound)
        assert solution.status == 1, "the mass never reached xi1"
        t_event = solution.t_events[0][0]
        xi_dot_event = solution.y_events[0][0][1]
        assert xi_dot_event == pytest.approx(xi_dot1, rel=1e-6)
        duration = arrival_time(*phase, profile)
        assert duration == pytest.approx(t_event, rel=1e-6)
        assert t_event <= bound and duration <= bound

        times = t_event * np.array([0.0, 0.05, 0.2, 0.4, 0.6, 0.8, 0.95])
        xi_ref, xi_dot_ref = solution.sol(times)
        xi, xi_dot = trajectory(times, eta, *phase, profile)
        np.testing.assert_allclose(xi, xi_ref, rtol=0.0,
                                   atol=1e-6 * (xi0 - xi1))
        np.testing.assert_allclose(xi_dot, xi_dot_ref, rtol=1e-6)
        end = trajectory(duration, eta, *phase, profile)
        assert end[0] == pytest.approx(xi1, abs=1e-9 * (xi0 - xi1))
        assert end[1] == pytest.approx(xi_dot1, rel=1e-9)


@pytest.mark.parametrize("name, h", [("h1", lambda x: 1.0),
                                     ("h3", lambda x: x)])
def test_remark1_closed_forms_for_general_xi1(name, h):
    # The closed forms (Remark 1, written here for ξ1 ≠ 0) against the
    # generic quadrature / eq. 7 path of the same profile.
    generic = ForceProfile.from_function(h, name=f"generic-{name}")
    phase = (0.45, 0.3, -0.8, -0.01)
    duration = arrival_time(*phase, PROFILES[name])
    assert duration == pytest.approx(arrival_time(*phase, generic), rel=1e-10)
    times = np.linspace(0.0, duration, 41)
    for closed, numeric in zip(trajectory(times, 2.0, *phase, PROFILES[name]),
                               trajectory(times, 2.0, *phase, generic)):
        np.testing.assert_allclose(closed, numeric, rtol=1e-9, atol=1e-12)


def test_trajectory_shapes_and_order():
    phase = (1.0, 0.2, 0.0, -0.5, -0.002)
    duration = arrival_time(*phase[1:], PROFILES["h5"])
    times = duration * np.array([[0.7, 0.1], [0.1, 0.0]])
    xi, xi_dot = trajectory(times, *phase, PROFILES["h5"])
    assert xi.shape == xi_dot.shape == (2, 2)
    assert xi[0, 1] == xi[1, 0] and xi[1, 1] == 0.2
    for profile in (PROFILES["h3"], PROFILES["h5"]):
        empty = trajectory(np.zeros((0, 2)), *phase, profile)
        assert empty[0].shape == empty[1].shape == (0, 2)
    single = trajectory(float(times[0, 0]), *phase, PROFILES["h5"])
    assert all(type(v) is float for v in single)
    assert single[0] == pytest.approx(xi[0, 0], rel=1e-9)


def test_eq9_and_delta_scales_with_mass():
    phase = (0.2, 0.0, -0.5, -0.002)
    for profile in PROFILES.values():
        assert damping_coefficient(10.0, *phase, profile) == pytest.approx(
            2.0 * damping_coefficient(5.0, *phase, profile), rel=1e-15)
    # Constant damping: η Δξ̇ = δ Δξ (momentum balance) gives δ directly.
    assert damping_coefficient(5.0, *phase, PROFILES["h1"]) == \
        pytest.approx(5.0 * 0.498 / 0.2, rel=1e-14)


# ---------------------------------------------------------------------------
# Closed loop: eq. 10/13

def simulate_closed_loop(profile, p_ths, v_ths, approach_speed, rho=2.0):
    """ϱ ζ̈ = −d*(ζ, ζ̇) ζ̇ from ζ = p_ths, ζ̇ = −approach_speed, through the
    surface down to ζ = −ε; returns the solution and the speeds at 1 mm and
    at ζ = 0."""
    def rhs(_, y):
        return [y[1], -closed_loop_damping(y[0], y[1], rho, p_ths, v_ths,
                                           profile) * y[1] / rho]

    def at_1mm(_, y):
        return y[0] - 1e-3

    def at_surface(_, y):
        return y[0]

    def penetrated(_, y):
        return y[0] + 1e-4
    for event in (at_1mm, at_surface, penetrated):
        event.direction = -1.0
    penetrated.terminal = True
    horizon = 10.0 * p_ths / -v_ths
    solution = solve_ivp(rhs, (0.0, horizon), [p_ths, -approach_speed],
                         method="DOP853", rtol=1e-10, atol=[1e-13, 1e-13],
                         events=[at_1mm, at_surface, penetrated],
                         dense_output=True)
    assert solution.status == 1, "the mass stalled before the surface"
    return (solution, -solution.y_events[0][0][1],
            -solution.y_events[1][0][1])


APPROACH_SPEEDS = [0.02, 0.05, 0.1, 0.3, 0.6, 1.0, 1.5]


@pytest.mark.parametrize("p_ths, v_ths", [(0.2, -0.002), (0.1, -0.005)])
@pytest.mark.parametrize("name", ["h2", "h3", "h4", "h5"])
def test_closed_loop_stops_at_touch_down_speed(name, p_ths, v_ths):
    for speed in APPROACH_SPEEDS:
        solution, speed_1mm, speed_surface = simulate_closed_loop(
            PROFILES[name], p_ths, v_ths, speed)
        # Sampled densely: the damping only brakes, so ζ̇ rises
        # monotonically and never reverses, and ζ decreases monotonically.
        zeta, zeta_dot = solution.sol(np.linspace(0.0, solution.t[-1], 5001))
        assert np.all(zeta_dot < 0.0) and np.all(np.diff(zeta) < 0.0)
        assert np.all(np.diff(zeta_dot) >= -1e-12 * speed)
        # ζ < 0 is reached only at the touch-down speed (the law never
        # lets the mass hit the surface fast).
        assert speed_surface <= 1.5 * -v_ths
        assert speed_surface >= -v_ths * (1.0 - 1e-9)
        if name != "h2":
            assert abs(speed_1mm - -v_ths) <= 0.5 * -v_ths, (speed, speed_1mm)


@pytest.mark.parametrize("name", ["h2", "h3", "h4", "h5"])
def test_closed_loop_speed_against_its_exact_solution(name):
    # Along the closed loop, w = ζ̇ − v_ths obeys dw/dζ = w·h(u)/(H(1)·ζ)
    # for ε ≤ ζ ≤ p_ths (eq. 10 divided by ζ̇), so
    # w(ζ) = w0·exp(−1/H(1) ∫_{ζ/p_ths}^1 h(1 − s)/s ds): a quadrature of h.
    p_ths, v_ths, speed = 0.2, -0.002, 0.8
    h, H1 = REFERENCE_H[name], quad(REFERENCE_H[name], 0.0, 1.0)[0]
    exponent = quad(lambda s: h(1.0 - s) / s, 1e-3 / p_ths, 1.0,
                    epsrel=1e-12)[0] / H1
    expected = -v_ths + (speed + v_ths) * math.exp(-exponent)
    _, speed_1mm, _ = simulate_closed_loop(PROFILES[name], p_ths, v_ths,
                                           speed)
    assert speed_1mm == pytest.approx(expected, rel=1e-7)


@pytest.mark.parametrize("name", ["h3", "h5"])
@pytest.mark.parametrize("speed", [0.1, 1.5])
def test_closed_loop_sampled_at_1khz(name, speed):
    # The controller holds d* for 1 ms; over a step ϱ ζ̈ = −d ζ̇ is solved
    # exactly. The braking must work the same way as in continuous time.
    p_ths, v_ths, rho, period = 0.2, -0.002, 2.0, 1e-3
    zeta, zeta_dot, speed_1mm = p_ths, -speed, None
    for _ in range(200_000):
        d = closed_loop_damping(zeta, zeta_dot, rho, p_ths, v_ths,
                                PROFILES[name])
        decay = math.exp(-d / rho * period)
        new_zeta = zeta + (zeta_dot * period if d == 0.0 else
                           zeta_dot * rho / d * (1.0 - decay))
        new_zeta_dot = zeta_dot * decay
        assert new_zeta_dot >= zeta_dot and new_zeta_dot < 0.0
        if speed_1mm is None and new_zeta <= 1e-3:
            speed_1mm = -new_zeta_dot
        zeta, zeta_dot = new_zeta, new_zeta_dot
        if zeta <= 0.0:
            break
    assert zeta <= 0.0, "the mass stalled before the surface"
    assert abs(speed_1mm - -v_ths) <= 0.5 * -v_ths
    assert -zeta_dot <= 1.5 * -v_ths


def test_closed_loop_equals_eq9_from_the_current_state():
    # eq. 10 is eq. 9 with the current state as the initial one (ξ1 = 0),
    # times h of the distance travelled since p_ths.
    for profile in PROFILES.values():
        for zeta, zeta_dot in [(0.15, -0.4), (0.01, -0.05), (0.2, -1.0)]:
            expected = damping_coefficient(3.0, zeta, 0.0, zeta_dot, -0.002,
                                           profile) * profile.h(
                (0.2 - zeta) / 0.2)
            assert closed_loop_damping(zeta, zeta_dot, 3.0, 0.2, -0.002,
                                       profile) == pytest.approx(
                expected, rel=1e-14)


def test_closed_loop_scalar_and_array_paths():
    profile = PROFILES["h5"]
    scalar = closed_loop_damping(0.05, -0.3, 3.0, 0.2, -0.002, profile)
    assert type(scalar) is float
    assert type(closed_loop_damping(np.float64(0.05), -0.3, 3.0, 0.2, -0.002,
                                    profile)) is float
    zeta = np.array([[0.05], [0.3]])
    zeta_dot = np.array([-0.3, 0.0, -0.001])
    out = closed_loop_damping(zeta, zeta_dot, 3.0, 0.2, -0.002, profile)
    assert out.shape == (2, 3)
    assert out[0, 0] == pytest.approx(scalar, rel=1e-15)
    assert np.all(out[:, 1:] == 0.0) and np.all(out[1] == 0.0)
    rho = np.array([1.0, 2.0])
    np.testing.assert_allclose(
        closed_loop_damping(0.05, -0.3, rho, 0.2, -0.002, profile),
        [scalar / 3.0, 2.0 * scalar / 3.0], rtol=1e-15)


def test_closed_loop_activation_boundary_and_safeguards():
    h3 = PROFILES["h3"]
    # Active exactly at ζ = p_ths (smooth profiles give 0 there, h1 not).
    assert closed_loop_damping(0.2, -0.5, 1.0, 0.2, -0.002, h3) == 0.0
    assert closed_loop_damping(0.2, -0.5, 1.0, 0.2, -0.002,
                               PROFILES["h1"]) == pytest.approx(0.498 / 0.2)
    assert closed_loop_damping(0.2 + 1e-12, -0.5, 1.0, 0.2, -0.002,
                               PROFILES["h1"]) == 0.0
    # Inactive at ζ̇ = v_ths.
    assert closed_loop_damping(0.1, -0.002, 1.0, 0.2, -0.002, h3) == 0.0
    # Safeguard: below ε (and in penetration) the value at ζ = ε is used.
    at_eps = closed_loop_damping(1e-4, -0.1, 1.0, 0.2, -0.002, h3)
    assert at_eps == pytest.approx(2.0 * 0.098 / 1e-4 * (1.0 - 1e-4 / 0.2))
    for zeta in (0.0, 1e-300, -1e-3, -10.0):
        assert closed_loop_damping(zeta, -0.1, 1.0, 0.2, -0.002, h3) == at_eps
        assert closed_loop_damping(np.array([zeta]), -0.1, 1.0, 0.2, -0.002,
                                   h3)[0] == at_eps
    # d_max clips.
    assert closed_loop_damping(0.0, -0.1, 1.0, 0.2, -0.002, h3,
                               d_max=50.0) == 50.0


finite = dict(allow_nan=False, allow_infinity=False)


@st.composite
def closed_loop_inputs(draw):
    p_ths = draw(st.floats(1e-3, 1.0))
    return dict(
        zeta=draw(st.one_of(st.floats(-1.0, 2.0, **finite),
                            st.floats(-1e-6, 1e-6, **finite))),
        zeta_dot=draw(st.floats(-5.0, 5.0, **finite)),
        rho=draw(st.floats(1e-2, 100.0)),
        p_ths=p_ths,
        v_ths=draw(st.floats(-1.0, -1e-6)),
        eps=draw(st.floats(1e-7, 0.5 * p_ths)),
        d_max=draw(st.one_of(st.none(), st.floats(1e-3, 1e4))),
        profile=draw(st.sampled_from(sorted(ALL_PROFILES))),
    )


@settings(max_examples=400, deadline=None)
@given(closed_loop_inputs())
def test_closed_loop_properties(args):
    profile = ALL_PROFILES[args.pop("profile")]
    eps, d_max = args.pop("eps"), args.pop("d_max")
    d = closed_loop_damping(profile=profile, eps=eps, d_max=d_max, **args)
    assert math.isfinite(d) and d >= 0.0
    if args["zeta_dot"] >= args["v_ths"] or args["zeta"] > args["p_ths"]:
        assert d == 0.0
    if d_max is not None:
        assert d <= d_max
    vector = closed_loop_damping(
        np.array([args["zeta"]]), np.array([args["zeta_dot"]]),
        np.array([args["rho"]]), args["p_ths"], args["v_ths"], profile,
        eps=eps, d_max=d_max)
    assert vector[0] == pytest.approx(d, rel=1e-12, abs=0.0)


# ---------------------------------------------------------------------------
# Bad input: every documented ValueError names its argument

H5 = PROFILES["h5"]
GOOD_PHASE = dict(xi0=0.2, xi1=0.0, xi_dot0=-0.5, xi_dot1=-0.002)
BAD_PHASES = [
    ("xi0", dict(xi0=0.0)), ("xi0", dict(xi0=-0.1)),
    ("xi0", dict(xi0=float("nan"))), ("xi1", dict(xi1=float("inf"))),
    ("xi0", dict(xi0=np.array([0.2, 0.3]))), ("xi1", dict(xi1="zero")),
    ("xi_dot0", dict(xi_dot0=0.0)), ("xi_dot0", dict(xi_dot0=0.5)),
    ("xi_dot1", dict(xi_dot1=0.0)), ("xi_dot1", dict(xi_dot1=-0.5)),
    ("xi_dot1", dict(xi_dot1=-0.7)), ("xi_dot0", dict(xi_dot0=True)),
]


def call_open_loop(function, overrides, eta=5.0, profile=H5):
    args = {**GOOD_PHASE, **overrides}
    phase = (args["xi0"], args["xi1"], args["xi_dot0"], args["xi_dot1"])
    if function is damping_coefficient:
        return damping_coefficient(eta, *phase, profile)
    if function is trajectory:
        return trajectory(0.1, eta, *phase, profile)
    return function(*phase, profile)


@pytest.mark.parametrize("function", [damping_coefficient, trajectory,
                                      arrival_time, arrival_time_bound])
@pytest.mark.parametrize("argument, overrides", BAD_PHASES)
def test_open_loop_rejects_bad_phase(function, argument, overrides):
    with pytest.raises(ValueError, match=rf"^{argument}: "):
        call_open_loop(function, overrides)


@pytest.mark.parametrize("function", [damping_coefficient, trajectory,
                                      arrival_time, arrival_time_bound])
def test_open_loop_rejects_bad_profile(function):
    with pytest.raises(ValueError, match="^profile: must be a ForceProfile"):
        call_open_loop(function, {}, profile="h5")


@pytest.mark.parametrize("function", [damping_coefficient, trajectory])
@pytest.mark.parametrize("eta", [0.0, -1.0, float("nan"), float("inf")])
def test_open_loop_rejects_bad_mass(function, eta):
    with pytest.raises(ValueError, match="^eta: "):
        call_open_loop(function, {}, eta=eta)


@pytest.mark.parametrize("t", [-1e-3, 1e3, float("nan"),
                               np.array([0.1, np.inf]), "soon"])
def test_trajectory_rejects_bad_times(t):
    with pytest.raises(ValueError, match="^t: "):
        trajectory(t, 5.0, 0.2, 0.0, -0.5, -0.002, H5)


GOOD_CLOSED = dict(zeta=0.1, zeta_dot=-0.3, rho=2.0, p_ths=0.2, v_ths=-0.002,
                   profile=H5)
BAD_CLOSED = [
    ("zeta", dict(zeta=float("nan"))), ("zeta", dict(zeta=np.array([np.inf]))),
    ("zeta", dict(zeta="near")),
    ("zeta_dot", dict(zeta_dot=float("-inf"))),
    ("rho", dict(rho=0.0)), ("rho", dict(rho=-1.0)),
    ("rho", dict(rho=np.array([1.0, -1.0]))), ("rho", dict(rho=float("nan"))),
    ("p_ths", dict(p_ths=0.0)), ("p_ths", dict(p_ths=float("inf"))),
    ("p_ths", dict(p_ths=np.array([0.1, 0.2]))),
    ("v_ths", dict(v_ths=0.0)), ("v_ths", dict(v_ths=0.01)),
    ("eps", dict(eps=0.0)), ("eps", dict(eps=0.2)), ("eps", dict(eps=-1e-4)),
    ("d_max", dict(d_max=0.0)), ("d_max", dict(d_max=float("inf"))),
    ("d_max", dict(d_max=-5.0)),
    ("profile", dict(profile="h5")), ("profile", dict(profile=None)),
    ("zeta, zeta_dot, rho", dict(zeta=np.zeros(3), zeta_dot=np.zeros(2))),
]


@pytest.mark.parametrize("argument, overrides", BAD_CLOSED)
@pytest.mark.parametrize("vectorised", [False, True])
def test_closed_loop_rejects_bad_input(argument, overrides, vectorised):
    args = {**GOOD_CLOSED, **overrides}
    if vectorised and "zeta" not in overrides:
        args["zeta"] = np.array([args["zeta"]])
    with pytest.raises(ValueError, match=rf"^{argument}: "):
        closed_loop_damping(**args)


def test_profile_constructor_checks():
    with pytest.raises(ValueError, match="^H1: "):
        ForceProfile(name="x", H1=0.0, smooth=True, _h_scalar=abs,
                     _h_array=abs, _H_scalar=abs, _H_array=abs)
    with pytest.raises(ValueError, match="^h_array: "):
        ForceProfile(name="x", H1=0.5, smooth=True, _h_scalar=abs,
                     _h_array=None, _H_scalar=abs, _H_array=abs)


def test_no_drake_import():
    import subprocess
    import sys
    code = ("import sys, kinteach_drake.teach.damping as damping; "
            "print(any(m.startswith('pydrake') for m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True,
                            text=True, check=True)
    assert result.stdout.strip() == "False", result.stdout

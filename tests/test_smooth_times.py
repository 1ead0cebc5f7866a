"""The smooth profile's time reconstruction on hard intervals, and the
smooth TOPP on short, low-rate paths (issue 16: the 20 Hz board log)."""

import numpy as np
import pytest
from scipy.integrate import quad

from kinteach_drake import execute, plan, robot
from kinteach_drake.plan import reconstruct_time, resample

import real_like


def _quad_time(b0, a0, a1, ds):
    slope = (a1 - a0) / ds
    return quad(lambda x: 1.0 / np.sqrt(b0 + 2 * a0 * x + slope * x * x),
                0.0, ds, limit=200)[0]


@pytest.mark.parametrize("b0, a0, a1, ds", [
    (6.15e-4, -2.249, -1e-9, 2.7342e-4),          # near a turning point
    (1.0, 3.0, -15.0, 0.05),                        # concave, speed peak
    (1e-3, -0.5, 20.0, 0.01),                       # convex, minimum inside
    (0.4, 0.0, 0.0, 0.1),                           # constant speed
])
def test_interval_duration_matches_the_integral(b0, a0, a1, ds):
    b1 = b0 + ds * (a0 + a1)
    s = np.array([0.0, ds])
    t = reconstruct_time(s, np.array([b0, b1]), sdd=np.array([a0, a1]))
    assert np.isfinite(t[-1])
    assert t[-1] == pytest.approx(_quad_time(b0, a0, a1, ds), rel=1e-6)


def test_interval_blocked_by_a_zero_speed_inside_is_an_error():
    # ṡ² = (σ − Δs/2)² · 4 b0/Δs²: zero in the middle of the interval
    ds, b0 = 0.01, 1e-2
    lam = 8 * b0 / ds ** 2
    a0 = -lam * ds / 2
    a1 = a0 + lam * ds
    with pytest.raises(ValueError, match="never traversed"):
        reconstruct_time(np.array([0.0, ds]), np.array([b0, b0]),
                         sdd=np.array([a0, a1]))


def test_board_log_20hz_path_regression():
    """The path ``kinteach optimize`` extracts from real_like.board_log(0)
    (its knots, saved): the smooth profile once nearly stopped one grid
    point before the end (b ≈ 6e-15) and inside (near a press), and the
    time reconstruction overflowed to NaN."""
    import pathlib
    data = np.load(pathlib.Path(__file__).parent / "data" /
                   "board20_path.npz")
    path = plan.JointPath.from_knots(data["q"], s=data["s"])
    limits = plan.TOPPLimits.preset("fr3")
    result = plan.solve_topp(path, limits=limits)
    assert np.all(np.isfinite(result.t))
    # at most the bang-bang time without jerk and torque-rate limits times
    # a modest factor (it was minutes before the fix)
    assert result.traversal_time < 1.5 * result.lower_bound_time
    _check(path, result, limits)


def _check(path, result, limits):
    traj = resample(path, result)
    assert np.all(np.isfinite(traj.q)) and np.all(np.isfinite(traj.ddq))
    check = execute.check_trajectory(
        traj, limits, plant=robot.SharedFr3Plant(with_tool=True))
    assert check.passed, check.table()
    return traj


def _random_low_rate_path(seed):
    """A short path from a 10–25 Hz recording of a slow, stopping motion:
    knots crowd at the ends where the motion slows."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(6, 30))
    x = np.linspace(0.0, 1.0, n)
    ease = x ** 3 * (10 - 15 * x + 6 * x ** 2)
    q0 = real_like.Q0 + rng.uniform(-0.3, 0.3, 7)
    q1 = q0 + rng.uniform(-0.6, 0.6, 7)
    q = q0 + ease[:, None] * (q1 - q0) + rng.normal(0, 2e-4, (n, 7))
    return plan.JointPath.from_knots(q)


@pytest.mark.parametrize("seed", range(8))
def test_smooth_topp_on_random_low_rate_paths(seed):
    path = _random_low_rate_path(seed)
    limits = plan.TOPPLimits.preset("fr3")
    result = plan.solve_topp(path, limits=limits)
    assert np.all(np.isfinite(result.b)) and np.all(np.isfinite(result.t))
    durations = np.diff(result.t)
    assert np.all(durations > 0)
    # no interval takes longer than crossing the whole path at its slowest
    # grid speed inside (the ends are the rest ramps)
    assert result.traversal_time < 60.0
    _check(path, result, limits)

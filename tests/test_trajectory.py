"""Time reconstruction and resampling (§V-D) against closed forms, an ODE
integration and finite differences."""

import types

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from kinteach_drake import robot
from kinteach_drake.plan import (CSV_COLUMNS, JointPath, Trajectory,
                                 load_trajectory_csv, reconstruct_time,
                                 resample, sample_path_parameter)


def smooth_path(seed=3, n=40):
    rng = np.random.default_rng(seed)
    u = np.linspace(0.0, 1.0, n)[:, None]
    f, phase = rng.uniform(0.3, 1.0, 7), rng.uniform(0, 2 * np.pi, 7)
    q = robot.FR3_READY_Q + 0.3 * (np.sin(2 * np.pi * f * u + phase)
                                   - np.sin(phase))
    return JointPath.from_knots(q)


def bump_profile(s):
    """A smooth made-up b(s) = ṡ², at rest at both ends, 1/s²."""
    b = 4.0 * np.sin(np.pi * s) ** 2 + 0.5 * np.sin(np.pi * s)
    return np.where((s == 0.0) | (s == 1.0), 0.0, b)


def test_constant_b_gives_t_equals_s_over_sqrt_b():
    s = np.sort(np.concatenate([[0.0, 1.0],
                                np.random.default_rng(0).uniform(0, 1, 50)]))
    b = np.full(s.shape, 2.25)
    np.testing.assert_allclose(reconstruct_time(s, b), s / 1.5, rtol=1e-13,
                               atol=1e-15)


def test_constant_acceleration_from_rest_matches_closed_form():
    # s̈ = a from rest: ṡ² = 2 a s and s = ½ a t², so t(s) = √(2 s / a)
    a = 3.0
    s = np.linspace(0.0, 1.0, 17) ** 2
    t = reconstruct_time(s, 2 * a * s)
    np.testing.assert_allclose(t, np.sqrt(2 * s / a), rtol=1e-12)


@pytest.mark.parametrize("b, match", [
    (np.array([0.0, 0.0, 1.0, 0.0]), "both ends of interval 0"),
    (np.array([0.0, 1.0, -0.1, 0.0]), "at index 2"),
    (np.array([0.0, 1.0, np.nan, 0.0]), "finite"),
    (np.array([0.0, 1.0, 1.0]), "shape"),
])
def test_reconstruct_time_rejects_bad_profiles(b, match):
    with pytest.raises(ValueError, match=match):
        reconstruct_time(np.array([0.0, 0.2, 0.7, 1.0]), b)


def test_reconstruct_time_rejects_non_increasing_grid():
    with pytest.raises(ValueError, match="strictly increasing"):
        reconstruct_time(np.array([0.0, 0.5, 0.5, 1.0]), np.ones(4))


def test_path_parameter_matches_ode_integration():
    """s(t), ṡ(t) against solve_ivp of s̈ = a_k on each interval."""
    s_grid = np.linspace(0.0, 1.0, 31)
    b = bump_profile(s_grid)
    a = np.diff(b) / (2 * np.diff(s_grid))
    t_grid = reconstruct_time(s_grid, b)

    def rhs(_, y):
        k = min(np.searchsorted(s_grid, y[0], side="right") - 1, a.size - 1)
        return [y[1], a[k]]

    times = np.linspace(0.0, t_grid[-1] * 0.999, 200)
    ode = solve_ivp(rhs, (0.0, times[-1]), [0.0, np.sqrt(b[0])], t_eval=times,
                    rtol=1e-10, atol=1e-12, max_step=t_grid[-1] / 2000)
    s, sd, sdd = sample_path_parameter(s_grid, b, times)
    np.testing.assert_allclose(s, ode.y[0], atol=2e-5)
    np.testing.assert_allclose(sd, ode.y[1], atol=2e-4 * np.sqrt(b.max()))
    # ṡ² at the grid points is b itself
    _, sd_grid, _ = sample_path_parameter(s_grid, b, t_grid[:-1])
    np.testing.assert_allclose(sd_grid ** 2, b[:-1], rtol=1e-10, atol=1e-12)


def test_resample_chain_rule_matches_finite_differences():
    path = smooth_path()
    s_grid = np.linspace(0.0, 1.0, 101)
    result = types.SimpleNamespace(s=s_grid, b=bump_profile(s_grid))
    traj = resample(path, result, rate_hz=1000.0)
    dt = 1e-3
    np.testing.assert_allclose(np.diff(traj.t), dt, rtol=1e-9)
    assert traj.t[-1] >= reconstruct_time(s_grid, result.b)[-1]
    assert traj.t[-1] - dt < reconstruct_time(s_grid, result.b)[-1]
    np.testing.assert_allclose(traj.q, path.position(traj.s), atol=1e-12)
    # central differences of the sampled q and q̇ (O(dt²), away from the
    # kinks of s̈ at grid points, which only shift q̈ by a bounded jump)
    dq_fd = (traj.q[2:] - traj.q[:-2]) / (2 * dt)
    np.testing.assert_allclose(traj.dq[1:-1], dq_fd,
                               atol=1e-3 * np.abs(traj.dq).max())
    ddq_fd = (traj.dq[2:] - traj.dq[:-2]) / (2 * dt)
    jump = np.abs(ddq_fd - traj.ddq[1:-1]).max(axis=1)
    typical = np.abs(traj.ddq).max()
    assert np.median(jump) < 1e-3 * typical
    # it starts and ends at rest on the path's ends
    np.testing.assert_allclose(traj.q[0], path.q[0], atol=1e-12)
    np.testing.assert_allclose(traj.q[-1], path.q[-1], atol=1e-12)
    np.testing.assert_allclose(traj.dq[[0, -1]], 0.0, atol=1e-12)


def test_piecewise_polynomial_interpolates_samples():
    path = smooth_path()
    s_grid = np.linspace(0.0, 1.0, 51)
    traj = resample(path, types.SimpleNamespace(s=s_grid,
                                                b=bump_profile(s_grid)))
    pp = traj.to_piecewise_polynomial()
    for i in (0, 7, len(traj.t) // 2, len(traj.t) - 1):
        np.testing.assert_allclose(pp.value(traj.t[i]).ravel(), traj.q[i],
                                   atol=1e-12)
        np.testing.assert_allclose(pp.EvalDerivative(traj.t[i], 1).ravel(),
                                   traj.dq[i], atol=1e-9)
    mid = 0.5 * (traj.t[10] + traj.t[11])
    np.testing.assert_allclose(pp.value(mid).ravel(),
                               path.position(np.interp(mid, traj.t, traj.s)),
                               atol=1e-6)


@pytest.mark.parametrize("rate", [0.0, -5.0, np.nan, True])
def test_resample_rejects_bad_rate(rate):
    s_grid = np.linspace(0.0, 1.0, 5)
    with pytest.raises(ValueError, match="rate_hz"):
        resample(smooth_path(), types.SimpleNamespace(
            s=s_grid, b=bump_profile(s_grid)), rate_hz=rate)


def test_csv_round_trip(tmp_path):
    s_grid = np.linspace(0.0, 1.0, 41)
    traj = resample(smooth_path(), types.SimpleNamespace(
        s=s_grid, b=bump_profile(s_grid)))
    target = tmp_path / "trajectory.csv"
    traj.save_csv(target)
    assert target.read_text().splitlines()[0] == ",".join(CSV_COLUMNS)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trajectory.csv"]
    back = load_trajectory_csv(target)
    for name in ("t", "q", "dq", "ddq"):
        np.testing.assert_allclose(getattr(back, name), getattr(traj, name),
                                   rtol=1e-11, atol=1e-12)
    assert back.s is None


def write_csv(path, header, rows):
    path.write_text(",".join(header) + "\n" + "\n".join(
        ",".join(str(v) for v in row) for row in rows) + "\n")
    return path


def good_rows(n=3):
    return [[0.001 * i] + [0.1] * 21 for i in range(n)]


def test_load_accepts_any_column_order(tmp_path):
    header = list(reversed(CSV_COLUMNS))
    rows = [list(reversed(r)) for r in good_rows()]
    traj = load_trajectory_csv(write_csv(tmp_path / "r.csv", header, rows))
    np.testing.assert_allclose(traj.t, [0.0, 0.001, 0.002])


def test_load_rejects_missing_column(tmp_path):
    header = [c for c in CSV_COLUMNS if c != "dq3"]
    rows = [r[:10] + r[11:] for r in good_rows()]
    with pytest.raises(ValueError, match="missing column 'dq3'"):
        load_trajectory_csv(write_csv(tmp_path / "m.csv", header, rows))


def test_load_rejects_nan_naming_line_and_column(tmp_path):
    rows = good_rows()
    rows[1][CSV_COLUMNS.index("q5")] = "nan"
    with pytest.raises(ValueError, match=r"line 3, column 'q5'"):
        load_trajectory_csv(write_csv(tmp_path / "n.csv", CSV_COLUMNS, rows))


def test_load_rejects_non_number(tmp_path):
    rows = good_rows()
    rows[2][CSV_COLUMNS.index("ddq7")] = "abc"
    with pytest.raises(ValueError, match=r"line 4, column 'ddq7'.*'abc'"):
        load_trajectory_csv(write_csv(tmp_path / "x.csv", CSV_COLUMNS, rows))


def test_load_rejects_non_increasing_time(tmp_path):
    rows = good_rows(4)
    rows[2][0] = rows[1][0]
    with pytest.raises(ValueError, match=r"line 4, column 't'.*increase"):
        load_trajectory_csv(write_csv(tmp_path / "t.csv", CSV_COLUMNS, rows))


def test_load_rejects_ragged_row_and_empty_file(tmp_path):
    rows = good_rows()
    rows[1] = rows[1][:-1]
    with pytest.raises(ValueError, match="line 3 has 21 fields"):
        load_trajectory_csv(write_csv(tmp_path / "r.csv", CSV_COLUMNS, rows))
    (tmp_path / "e.csv").write_text("")
    with pytest.raises(ValueError, match="empty file"):
        load_trajectory_csv(tmp_path / "e.csv")


def test_trajectory_duration():
    traj = Trajectory(t=np.array([0.0, 0.5]), q=np.zeros((2, 7)),
                      dq=np.zeros((2, 7)), ddq=np.zeros((2, 7)))
    assert traj.duration == 0.5

"""From a TOPP solution b(s) = ṡ² to a joint trajectory q_ref(t) (§V-D).

Between grid points the path acceleration s̈ = a_k is constant, so s(t) is
exactly quadratic in t on each interval: ṡ = √b_k + a_k (t − t_k) and
s = s_k + √b_k (t − t_k) + ½ a_k (t − t_k)². The reference follows from the
chain rule: q_ref = q(s), q̇_ref = q′ṡ, q̈_ref = q″ṡ² + q′s̈. The result is
what a real FR3 joint-position or joint-impedance controller streams: uniform
samples (1 kHz by default), as arrays, a Drake PiecewisePolynomial or CSV.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from kinteach_drake.fileio import atomic_output
from kinteach_drake.robot import NUM_JOINTS, is_real

CSV_COLUMNS = (["t"] + [f"q{i}" for i in range(1, 8)]
               + [f"dq{i}" for i in range(1, 8)]
               + [f"ddq{i}" for i in range(1, 8)])
# b this far below 0 is solver round-off; further is an error.
_B_ROUNDOFF = 1e-9
# s: a held reference sample takes effect this long before its time.
_SAMPLE_LEAD = 1e-9


def _grid_and_b(s, b):
    s = np.asarray(s, dtype=float)
    b = np.asarray(b, dtype=float)
    if s.ndim != 1 or s.shape[0] < 2:
        raise ValueError(f"s: expected a 1-D grid of ≥ 2 points, got shape "
                         f"{s.shape}")
    if b.shape != s.shape:
        raise ValueError(f"b: expected shape {s.shape} to match s, got "
                         f"{b.shape}")
    if not np.all(np.isfinite(s)) or np.any(np.diff(s) <= 0):
        raise ValueError("s: must be finite and strictly increasing")
    if not np.all(np.isfinite(b)):
        raise ValueError("b: must be finite (found NaN or inf)")
    if np.any(b < -_B_ROUNDOFF):
        k = int(np.flatnonzero(b < -_B_ROUNDOFF)[0])
        raise ValueError(f"b: ṡ² must be ≥ 0, got {b[k]:.6g} at index {k}")
    return s, np.maximum(b, 0.0)


def reconstruct_time(s, b, sdd=None) -> np.ndarray:
    """Time at each grid point (§V-D), t_0 = 0.

    ``s`` (K+1,) path grid, ``b`` (K+1,) ṡ² in 1/s². Without ``sdd``, s̈ is
    constant on each interval (the bang-bang profile) and
    t_{k+1} = t_k + 2 (s_{k+1} − s_k) / (√b_k + √b_{k+1}); one end of an
    interval may be at rest (b = 0); an interval with both ends at rest
    would take forever and raises ValueError.

    With ``sdd`` (K+1,) = s̈ at the grid points, 1/s² (the smooth profile):
    s̈ is linear in s on each interval, so σ = s − s_k obeys
    σ̈ = a_k + a′_k σ, solved in closed form (see :func:`smooth_motion`);
    from rest (b_0 = 0, or b_K = 0) the first (last) interval is the
    constant-s⃛ ramp, which takes 3Δs/√b_1.
    """
    s, b = _grid_and_b(s, b)
    if sdd is None:
        return _time_at_grid(s, b)
    return _smooth_grid_times(s, b, _sdd(sdd, s))


def _sdd(sdd, s):
    sdd = np.asarray(sdd, dtype=float)
    if sdd.shape != s.shape or not np.all(np.isfinite(sdd)):
        raise ValueError(f"sdd: expected {s.shape[0]} finite values (s̈ at "
                         f"the grid points, 1/s²), got shape {sdd.shape}")
    return sdd


def _series(x):
    """(C, S, E)(x): cosh √x, sinh √x/√x and (cosh √x − 1)/x, entire in x
    (cos and sin for x < 0), stable near 0."""
    x = np.asarray(x, dtype=float)
    small = np.abs(x) < 1e-3
    r = np.sqrt(np.abs(x))
    pos = x > 0
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        C = np.where(pos, np.cosh(r), np.cos(r))
        S = np.where(pos, np.sinh(r), np.sin(r)) / r
        E = (C - 1.0) / x
    C = np.where(small, 1 + x / 2 + x * x / 24 + x ** 3 / 720, C)
    S = np.where(small, 1 + x / 6 + x * x / 120 + x ** 3 / 5040, S)
    E = np.where(small, 0.5 + x / 24 + x * x / 720 + x ** 3 / 40320, E)
    return C, S, E


def smooth_motion(root_b, a, slope, dt):
    """σ, σ̇, σ̈, σ⃛ after ``dt`` (s) from σ = 0 with σ̇ = ``root_b`` (1/s),
    under σ̈ = a + slope · σ (s̈ linear in s: ``a`` 1/s², ``slope`` = a′
    1/s²): σ = √b t S(λt²) + a t² E(λt²), σ̇ = √b C + a t S with λ =
    slope (closed form, any sign)."""
    x = slope * dt * dt
    C, S, E = _series(x)
    sigma = root_b * dt * S + a * dt * dt * E
    speed = root_b * C + a * dt * S
    acc = a + slope * sigma
    return sigma, speed, acc, slope * speed


def _interval_time_bound(root0, root1, a, slope, ds):
    """An upper bound T̄ ≥ T of each interval's duration T = ∫ dσ/√B(σ),
    B(σ) = b_k + 2 a σ + a′ σ² (ṡ² on the interval), with T̄ ≤ 2T where
    that matters for the bracket (see _smooth_grid_times); inf where B
    reaches 0 inside the interval (it is never traversed)."""
    b0, b1 = root0 * root0, root1 * root1
    with np.errstate(divide="ignore", invalid="ignore"):
        # concave (a′ ≤ 0): B lies above the polygon through its ends and
        # its maximum, each piece traversed in 2 Δσ/(√B_i + √B_j); on each
        # piece that is at most twice the time at the piece's largest speed
        vertex = np.where(slope < 0, -a / slope, 0.0)
        m = np.clip(vertex, 0.0, ds)
        peak = np.maximum(b0 + 2 * a * m + slope * m * m, np.maximum(b0, b1))
        root_peak = np.sqrt(peak)
        concave = 2 * m / (root0 + root_peak) + 2 * (ds - m) / (
            root_peak + root1)
        concave = np.where(m > 0, concave, 2 * ds / (root0 + root1))
        # convex (a′ > 0): the smallest B on the interval, and the tangents
        # at the ends (below a convex B) where one end is at rest
        m = np.clip(np.where(slope > 0, -a / slope, 0.0), 0.0, ds)
        low = b0 + 2 * a * m + slope * m * m
        inside = (m > 0) & (m < ds)
        convex = np.where(low > 0, ds / np.sqrt(np.maximum(low, 0.0)),
                          np.inf)
        # tangent at s_k: b_k + 2 a σ (a > 0), at s_{k+1}: b_{k+1} − 2 a₁ (Δs −
        # σ) (a₁ = a + a′Δs < 0)
        a1 = a + slope * ds
        tan0 = np.where(a > 0, 2 * ds / (root0 + np.sqrt(b0 + 2 * a * ds)),
                        np.inf)
        tan1 = np.where(a1 < 0, 2 * ds / (root1 + np.sqrt(b1 - 2 * a1 * ds)),
                        np.inf)
        convex = np.where(inside, convex,
                          np.minimum(convex, np.minimum(tan0, tan1)))
    bound = np.where(slope > 0, convex, concave)
    return np.where(np.isnan(bound), np.inf, bound)


# √(a′) T above this: the interval takes e^{300} × its natural time scale
# (ṡ² has a double root at its end); cosh would overflow beyond ≈ 710.
_HYPERBOLIC_LIMIT = 300.0


def _smooth_grid_times(s, b, sdd):
    """Grid times of the smooth profile: on each interval, T with σ(T) =
    Δs (smooth_motion), by Newton's method kept inside a bracket [lo, hi]
    of T (bisection where a step leaves it). σ̇² = B(σ) along the motion,
    so σ increases until it passes Δs at T, and "σ(t) ≥ Δs or σ̇(t) ≤ 0"
    is false before T and true from T to at least 2T (for a′ ≤ 0, the
    next time σ̇ turns positive; for a′ > 0 σ̇ cannot turn again), which
    holds at the upper bound of _interval_time_bound. Raises ValueError
    for an interval that ṡ = 0 blocks (both ends at rest, or B = 0
    inside) or whose duration would be astronomically long."""
    K = s.shape[0] - 1
    ds = np.diff(s)
    root = np.sqrt(b)
    rest0, rest1 = b[0] == 0.0, b[-1] == 0.0
    durations = np.empty(K)
    ks = np.arange(1 if rest0 else 0, K - 1 if rest1 else K)
    for k, rest in ((0, rest0), (K - 1, rest1)):
        if rest:
            if root[1 if k == 0 else K - 1] <= 0.0:
                raise ValueError(f"b: ṡ = 0 at both ends of interval {k}; "
                                 f"the path is never traversed there")
            durations[k] = 3.0 * ds[k] / root[1 if k == 0 else K - 1]
    if ks.size:
        stopped = np.flatnonzero(root[ks] + root[ks + 1] <= 0.0)
        if stopped.size:
            k = int(ks[stopped[0]])
            raise ValueError(f"b: ṡ = 0 at both ends of interval {k}; the "
                             f"path is never traversed there")
        slope = (sdd[ks + 1] - sdd[ks]) / ds[ks]
        a, d = sdd[ks], ds[ks]
        hi = _interval_time_bound(root[ks], root[ks + 1], a, slope, d)
        blocked = ~np.isfinite(hi) | (np.sqrt(np.maximum(slope, 0.0)) * hi
                                      > _HYPERBOLIC_LIMIT)
        if blocked.any():
            j = int(np.flatnonzero(blocked)[0])
            k = int(ks[j])
            raise ValueError(
                f"b, sdd: ṡ² = b + 2 s̈ σ + s⃛/ṡ σ² reaches ≈ 0 inside "
                f"interval {k} (s = {s[k]:.6g} to {s[k + 1]:.6g}, b = "
                f"{b[k]:.3g} to {b[k + 1]:.3g}, s̈ = {sdd[k]:.3g} to "
                f"{sdd[k + 1]:.3g}); the path is never traversed there")
        lo = np.zeros_like(hi)
        T = np.minimum(2.0 * d / (root[ks] + root[ks + 1]), hi)
        T = np.where(T > 0, T, 0.5 * hi)
        for _ in range(200):
            sigma, speed, _, _ = smooth_motion(root[ks], a, slope, T)
            past = (sigma >= d) | (speed <= 0.0)
            lo = np.where(past, lo, T)
            hi = np.where(past, T, hi)
            with np.errstate(divide="ignore", invalid="ignore"):
                newton = T - (sigma - d) / speed
            ok = (speed > 0) & (newton > lo) & (newton < hi)
            T_new = np.where(ok, newton, 0.5 * (lo + hi))
            done = (np.abs(sigma - d) <= 4e-16 * d) | (
                hi - lo <= 4e-16 * hi)
            T = np.where(done, T, T_new)
            if done.all():
                break
        durations[ks] = T
    if not np.all(np.isfinite(durations)):
        k = int(np.flatnonzero(~np.isfinite(durations))[0])
        raise ValueError(f"b, sdd: the duration of interval {k} is not "
                         f"finite; the path is never traversed there")
    return np.concatenate([[0.0], np.cumsum(durations)])


def _smooth_sample_at(s, b, sdd, t_grid, times):
    """(s, ṡ, s̈, s⃛) at ``times`` for the smooth profile; past the end the
    end state (s̈ = s⃛ = 0)."""
    K = s.shape[0] - 1
    ds = np.diff(s)
    root = np.sqrt(b)
    times = np.asarray(times, dtype=float)
    k = np.clip(np.searchsorted(t_grid, times, side="right") - 1, 0, K - 1)
    dt = np.clip(times - t_grid[k], 0.0, np.diff(t_grid)[k])
    slope = (sdd[k + 1] - sdd[k]) / ds[k]
    sigma, sd, sdd_, sddd = smooth_motion(root[k], sdd[k], slope, dt)
    sv = s[k] + np.minimum(sigma, ds[k])
    if b[0] == 0.0:  # the constant-s⃛ ramp from rest: s = s_0 + J t³/6
        first = k == 0
        J = (2 / 9) * b[1] ** 1.5 / ds[0] ** 2
        tt = dt[first]
        sv[first] = s[0] + J * tt ** 3 / 6
        sd[first], sdd_[first], sddd[first] = J * tt * tt / 2, J * tt, J
    if b[-1] == 0.0:
        end = k == K - 1
        J = (2 / 9) * b[K - 1] ** 1.5 / ds[K - 1] ** 2
        tt = t_grid[-1] - t_grid[K - 1] - dt[end]
        sv[end] = s[-1] - J * tt ** 3 / 6
        sd[end], sdd_[end], sddd[end] = J * tt * tt / 2, -J * tt, J
    past = times >= t_grid[-1]
    sv = np.where(past, s[-1], sv)
    sd = np.where(past, root[-1], np.maximum(sd, 0.0))
    sdd_ = np.where(past, 0.0, sdd_)
    sddd = np.where(past, 0.0, sddd)
    return sv, sd, sdd_, sddd


def _time_at_grid(s, b) -> np.ndarray:
    """reconstruct_time for ``s``, ``b`` already checked by _grid_and_b."""
    root = np.sqrt(b)
    speed_sum = root[:-1] + root[1:]
    stopped = np.flatnonzero(speed_sum <= 0.0)
    if stopped.size:
        k = int(stopped[0])
        raise ValueError(
            f"b: ṡ = 0 at both ends of interval {k} (s = {s[k]:.6g} to "
            f"{s[k + 1]:.6g}); the path is never traversed there")
    return np.concatenate([[0.0], np.cumsum(2.0 * np.diff(s) / speed_sum)])


def sample_path_parameter(s, b, times):
    """s(t), ṡ(t), s̈(t) at ``times`` (s) for the profile b(s) on grid ``s``,
    exact for s̈ constant on each interval. Times past the end hold the end
    state (s = s_K, ṡ = √b_K, s̈ = 0). Returns three arrays shaped like
    ``times``."""
    s, b = _grid_and_b(s, b)
    return _sample_at(s, b, _time_at_grid(s, b), times)


def _sample_at(s, b, t_grid, times):
    """sample_path_parameter for ``s``, ``b`` already checked by _grid_and_b
    and their grid times ``t_grid`` (_time_at_grid)."""
    times = np.asarray(times, dtype=float)
    root = np.sqrt(b)
    a = np.diff(b) / (2.0 * np.diff(s))
    k = np.clip(np.searchsorted(t_grid, times, side="right") - 1, 0,
                s.shape[0] - 2)
    dt = np.clip(times - t_grid[k], 0.0, None)
    # Round-off must not carry s past the interval's end.
    sd = np.maximum(root[k] + a[k] * dt, 0.0)
    sv = np.minimum(s[k] + root[k] * dt + 0.5 * a[k] * dt * dt, s[k + 1])
    sdd = a[k].copy()
    past = times >= t_grid[-1]
    sv = np.where(past, s[-1], sv)
    sd = np.where(past, root[-1], sd)
    sdd = np.where(past, 0.0, sdd)
    return sv, sd, sdd


@dataclasses.dataclass(frozen=True, eq=False)
class Trajectory:
    """A joint reference sampled uniformly in time.

    Attributes:
        t: sample times, (N,), s, from 0.
        q, dq, ddq: joint positions (rad), velocities (rad/s) and
            accelerations (rad/s²), (N, 7).
        s, sd, sdd: path coordinate, ṡ (1/s) and s̈ (1/s²), (N,), or None
            for a trajectory read from CSV.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    s: np.ndarray | None = None
    sd: np.ndarray | None = None
    sdd: np.ndarray | None = None

    @property
    def duration(self) -> float:
        """t[-1] − t[0], s."""
        return float(self.t[-1] - self.t[0])

    def to_piecewise_polynomial(self) -> PiecewisePolynomial:
        """A C¹ cubic Hermite PiecewisePolynomial through (t, q, q̇)."""
        return PiecewisePolynomial.CubicHermite(self.t, self.q.T, self.dq.T)

    def to_zero_order_hold(self, start_time: float = 0.0
                           ) -> PiecewisePolynomial:
        """The reference (q, q̇, q̈: 21 values) as a real 1 kHz joint
        controller receives it: each sample held until the next, from
        ``start_time`` (s) on; after the last sample the end state is held
        with q̈ = 0. For Drake's ``TrajectorySource``.

        Each sample takes effect 1 ns before its time, so that a controller
        update at the sample's time reads it despite round-off in the
        simulation clock.
        """
        if not (is_real(start_time) and math.isfinite(start_time)):
            raise ValueError(f"start_time: must be a finite time (s), got "
                             f"{start_time!r}")
        values = np.hstack([self.q, self.dq, self.ddq])
        end = values[-1].copy()
        end[2 * NUM_JOINTS:] = 0.0
        start = float(start_time)
        breaks = np.concatenate([
            self.t + (start - _SAMPLE_LEAD),
            self.t[-1] + start + np.array([1.0, 2.0]) * _SAMPLE_LEAD])
        samples = np.vstack([values, end, end])
        return PiecewisePolynomial.ZeroOrderHold(breaks, samples.T)

    def save_csv(self, path) -> pathlib.Path:
        """Writes ``t, q1..q7, dq1..dq7, ddq1..ddq7`` (s, rad, rad/s, rad/s²)
        with a header row, atomically."""
        data = np.hstack([self.t[:, None], self.q, self.dq, self.ddq])
        with atomic_output(path) as tmp:
            np.savetxt(tmp, data, delimiter=",", fmt="%.12g",
                       header=",".join(CSV_COLUMNS), comments="")
        return pathlib.Path(path)


def resample(path, result, *, rate_hz: float = 1000.0) -> Trajectory:
    """The joint reference of ``path`` under the TOPP ``result`` (anything
    with grid ``s`` and ``b`` = ṡ², and for the smooth profile ``sdd`` = s̈
    at the grid points), sampled at ``rate_hz`` (Hz) from t = 0 (§V-D);
    each sample is q(s(t)) with s(t) exact (closed form), so the samples'
    own finite differences follow q̇, q̈ and q⃛ of the continuous motion. The last sample is the first one at or after the traversal time;
    samples past it hold the end state (q(1), q′(1)·ṡ_end, q̈ = 0)."""
    try:
        rate = float(rate_hz) if not isinstance(rate_hz, bool) else math.nan
    except (TypeError, ValueError):
        rate = math.nan
    if not math.isfinite(rate) or rate <= 0:
        raise ValueError(f"rate_hz: must be a finite rate > 0 Hz, got "
                         f"{rate_hz!r}")
    s_grid, b = _grid_and_b(result.s, result.b)
    if s_grid[0] != 0.0 or s_grid[-1] != 1.0:
        raise ValueError("result: its grid s must run from 0 to 1")
    smooth = getattr(result, "sdd", None)
    if smooth is not None:
        smooth = _sdd(smooth, s_grid)
        t_grid = _smooth_grid_times(s_grid, b, smooth)
    else:
        t_grid = _time_at_grid(s_grid, b)
    duration = t_grid[-1]
    # A last sample within 1 ns (at 1 kHz) of the end counts as the end.
    slack = 1e-6 / rate
    n = int(math.ceil((duration - slack) * rate)) + 1
    t = np.arange(n) / rate
    past = t >= duration - slack
    if smooth is not None:
        s, sd, sdd, _ = _smooth_sample_at(s_grid, b, smooth, t_grid,
                                          np.where(past, duration, t))
    else:
        s, sd, sdd = _sample_at(s_grid, b, t_grid,
                                np.where(past, duration, t))
    dqds = path.velocity(s)
    q = path.position(s)
    dq = dqds * sd[:, None]
    ddq = path.acceleration(s) * (sd * sd)[:, None] + dqds * sdd[:, None]
    return Trajectory(t=t, q=q, dq=dq, ddq=ddq, s=s, sd=sd, sdd=sdd)


def load_trajectory_csv(path) -> Trajectory:
    """Reads a trajectory CSV written by :meth:`Trajectory.save_csv` (or any
    CSV with the columns ``t, q1..q7, dq1..dq7, ddq1..ddq7`` in any order).

    Raises ValueError naming the file and the line/column for a missing
    column, a value that is not a finite number, or times that do not
    strictly increase.
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    try:
        lines = path.read_text().splitlines()
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text CSV file") from None
    if not lines:
        raise ValueError(f"{path}: empty file; expected a header row "
                         f"{','.join(CSV_COLUMNS[:3])},...")
    header = [name.strip() for name in lines[0].split(",")]
    missing = [name for name in CSV_COLUMNS if name not in header]
    if missing:
        raise ValueError(f"{path}: missing column {missing[0]!r} (expected "
                         f"t, q1..q7, dq1..dq7, ddq1..ddq7)")
    columns = [header.index(name) for name in CSV_COLUMNS]
    rows, line_numbers = [], []
    for line_no, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        fields = line.split(",")
        if len(fields) != len(header):
            raise ValueError(f"{path}: line {line_no} has {len(fields)} "
                             f"fields, the header has {len(header)}")
        row = []
        for name, col in zip(CSV_COLUMNS, columns):
            try:
                value = float(fields[col])
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise ValueError(f"{path}: line {line_no}, column {name!r}: "
                                 f"expected a finite number, got "
                                 f"{fields[col].strip()!r}")
            row.append(value)
        rows.append(row)
        line_numbers.append(line_no)
    if len(rows) < 2:
        raise ValueError(f"{path}: need at least 2 samples, got {len(rows)}")
    data = np.array(rows)
    t = data[:, 0]
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        line_no = line_numbers[int(bad[0]) + 1]
        raise ValueError(f"{path}: line {line_no}, column 't': time "
                         f"{float(t[bad[0] + 1])!r} does not increase "
                         f"(previous {float(t[bad[0]])!r})")
    return Trajectory(t=t, q=data[:, 1:8], dq=data[:, 8:15],
                      ddq=data[:, 15:22])

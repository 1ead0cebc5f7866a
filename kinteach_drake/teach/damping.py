"""One-dimensional damping analysis (paper §IV-A, eqs. 4–10, Remark 1,
Appendix).

A point mass η ξ̈ + d ξ̇ = 0 (eq. 6) starts at ξ(t0) = ξ0 > ξ1 with speed
ξ̇(t0) = ξ̇0 < 0 towards ξ1. The damping d(ξ) = δ·h(u) depends on the
normalised travelled distance u = (ξ0 − ξ)/(ξ0 − ξ1) ∈ [0, 1] through a force
profile h; δ (eq. 9) is chosen so that the mass arrives at ξ1 with the speed
ξ̇1, where ξ̇0 < ξ̇1 < 0 (Assumption 1). Replacing the initial state by the
current one gives the closed-loop damping factor of the controller (eq. 10/13).

Units: ξ in m, ξ̇ in m/s, η in kg, δ and d in N·s/m, t in s. Everything is
pure numpy/scipy; nothing here depends on Drake.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np
from scipy.integrate import quad, solve_ivp
from scipy.interpolate import CubicHermiteSpline

from kinteach_drake.errors import KinteachError

_INF = math.inf


# ---------------------------------------------------------------------------
# Force profiles h: [0, 1] -> [0, 1] and their antiderivatives H (H(0) = 0).

@dataclasses.dataclass(frozen=True)
class ForceProfile:
    """A force profile h: [0, 1] → [0, 1] (continuous, monotonically
    increasing, h(1) = 1) with its antiderivative H (H(0) = 0).

    ``h(x)`` and ``H(x)`` take a float (fast, returns a float) or an array
    (returns an array); x is the normalised travelled distance
    (ξ0 − ξ)/(ξ0 − ξ1) and must lie in [0, 1]. ``H1`` = H(1); ``smooth`` is
    True when h(0) = 0 (the damping then switches on continuously).

    Use the built-ins in :data:`PROFILES` or :meth:`from_function`; the
    constructor takes raw callables and is not meant to be called directly.
    """

    name: str
    H1: float
    smooth: bool
    # Raw callables without domain checks: *_scalar take and return floats
    # (the 1 kHz controller path), *_array take and return numpy arrays.
    _h_scalar: Callable = dataclasses.field(repr=False)
    _h_array: Callable = dataclasses.field(repr=False)
    _H_scalar: Callable = dataclasses.field(repr=False)
    _H_array: Callable = dataclasses.field(repr=False)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError("name: must be a non-empty string")
        if not (isinstance(self.H1, float) and 0.0 < self.H1 <= 1.0 + 1e-12):
            raise ValueError(
                f"H1: must be a float in (0, 1] (H(1) of a profile with "
                f"values in [0, 1] and h(1) = 1); got {self.H1!r}")
        for field in ("_h_scalar", "_h_array", "_H_scalar", "_H_array"):
            if not callable(getattr(self, field)):
                raise ValueError(f"{field[1:]}: must be callable")

    def h(self, x):
        """The profile h(x) (dimensionless) for x in [0, 1]."""
        if isinstance(x, (float, int)) and not isinstance(x, bool):
            if not 0.0 <= x <= 1.0:
                raise ValueError(_domain_message("x", x))
            return float(self._h_scalar(float(x)))
        return self._h_array(_unit_interval_array("x", x))

    def H(self, x):
        """The antiderivative H(x) = ∫₀ˣ h (dimensionless) for x in [0, 1]."""
        if isinstance(x, (float, int)) and not isinstance(x, bool):
            if not 0.0 <= x <= 1.0:
                raise ValueError(_domain_message("x", x))
            return float(self._H_scalar(float(x)))
        return self._H_array(_unit_interval_array("x", x))

    @classmethod
    def from_function(cls, h, *, name: str | None = None,
                      grid_points: int = 1025) -> "ForceProfile":
        """Makes a profile from a callable ``h`` (scalar or vectorised).

        h is checked on a grid of ``grid_points`` points in [0, 1], clustered
        towards both ends (x = (1 − cos πs)/2): it must be finite, within
        [0, 1], monotonically non-decreasing and have h(1) = 1 (each to
        1e-12; h(1) to 1e-9), otherwise ValueError. Continuity is assumed
        (a grid cannot check it).

        H is computed by adaptive quadrature (scipy.integrate.quad) of h over
        each grid interval, summed, and interpolated between the grid points
        by a cubic Hermite spline whose slopes are h itself, so H is C¹ and
        H' = h at the grid points. Accuracy: the node values carry the
        quadrature error (~1e-15); in between the error is O(Δ⁴·max|h'''|)
        with Δ ≤ 1.6e-3 at the default grid. Measured against the closed
        forms: ≤ 2e-13 for x, x² and 3x² − 2x³; 1.1e-10 for √x, whose
        infinite slope at 0 limits the first interval (tests/test_damping.py).
        """
        if not callable(h):
            raise ValueError(f"h: must be callable (a function of x in "
                             f"[0, 1]); got {type(h).__name__}")
        if name is None:
            name = getattr(h, "__name__", "custom")
            if name == "<lambda>":
                name = "custom"
        if not isinstance(name, str) or not name:
            raise ValueError("name: must be a non-empty string")
        if not (isinstance(grid_points, int) and grid_points >= 17):
            raise ValueError("grid_points: must be an integer >= 17")

        def h_scalar(x):
            return float(h(x))

        s = np.linspace(0.0, 1.0, grid_points)
        grid = 0.5 * (1.0 - np.cos(np.pi * s))
        grid[0], grid[-1] = 0.0, 1.0
        try:
            values = np.array([h_scalar(x) for x in grid])
        except (TypeError, ValueError, ArithmeticError) as error:
            raise ValueError(f"h: cannot be evaluated on [0, 1] as a real "
                             f"number ({error})") from None
        if not np.all(np.isfinite(values)):
            bad = grid[~np.isfinite(values)][0]
            raise ValueError(f"h: must be finite on [0, 1]; h({bad:.4g}) = "
                             f"{h_scalar(bad)}")
        tol = 1e-12
        if values.min() < -tol or values.max() > 1.0 + tol:
            k = int(np.argmax(np.maximum(-values, values - 1.0)))
            raise ValueError(f"h: values must lie within [0, 1]; "
                             f"h({grid[k]:.4g}) = {values[k]:.6g}")
        drops = np.diff(values)
        if drops.min() < -tol:
            k = int(np.argmin(drops))
            raise ValueError(
                f"h: must be monotonically increasing on [0, 1]; "
                f"h({grid[k]:.4g}) = {values[k]:.6g} > "
                f"h({grid[k + 1]:.4g}) = {values[k + 1]:.6g}")
        if abs(values[-1] - 1.0) > 1e-9:
            raise ValueError(f"h: must satisfy h(1) = 1 (full damping at the "
                             f"target); got h(1) = {values[-1]:.12g}")
        values = np.clip(values, 0.0, 1.0)

        pieces = [quad(h_scalar, a, b, epsabs=1e-15, epsrel=1e-13,
                       limit=200)[0] for a, b in zip(grid[:-1], grid[1:])]
        H_nodes = np.concatenate(([0.0], np.cumsum(pieces)))
        spline = CubicHermiteSpline(grid, H_nodes, values)

        try:
            probe = np.asarray(h(grid), dtype=float)
            vectorised = probe.shape == grid.shape and np.allclose(
                probe, values, rtol=0.0, atol=1e-12)
        except Exception:  # any failure means: not vectorised
            vectorised = False
        if vectorised:
            def h_array(x):
                return np.asarray(h(x), dtype=float)
        else:
            h_array = np.vectorize(h_scalar, otypes=[float])

        return cls(name=name, H1=float(H_nodes[-1]),
                   smooth=bool(values[0] <= tol),
                   _h_scalar=h_scalar, _h_array=h_array,
                   _H_scalar=lambda x: float(spline(x)), _H_array=spline)


def _domain_message(argument, value):
    return (f"{argument}: must lie in [0, 1] (the normalised distance "
            f"(ξ0 − ξ)/(ξ0 − ξ1)); got {value!r} — clip it first")


def _unit_interval_array(argument, x):
    try:
        x = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{argument}: must be a number or an array of "
                         f"numbers") from None
    if not np.all((x >= 0.0) & (x <= 1.0)):  # also rejects NaN
        bad = x[~((x >= 0.0) & (x <= 1.0))].flat[0]
        raise ValueError(_domain_message(argument, float(bad)))
    return x


# The built-ins are written with arithmetic operators only, so the same
# function serves floats (fast, no array) and numpy arrays.
def _h1(x):
    return x * 0.0 + 1.0


def _H1(x):
    return x * 1.0


def _h2(x):
    return x ** 0.5


def _H2(x):
    return (2.0 / 3.0) * x ** 1.5


def _h3(x):
    return x * 1.0


def _H3(x):
    return 0.5 * x * x


def _h4(x):
    return x * x


def _H4(x):
    return x * x * x / 3.0


def _h5(x):
    return x * x * (3.0 - 2.0 * x)


def _H5(x):
    return x * x * x * (1.0 - 0.5 * x)


def _builtin(name, h, H, H1, smooth):
    return ForceProfile(name=name, H1=H1, smooth=smooth, _h_scalar=h,
                        _h_array=h, _H_scalar=H, _H_array=H)


_PROFILE_H1 = _builtin("h1", _h1, _H1, 1.0, False)     # constant: Remark 1
_PROFILE_H3 = _builtin("h3", _h3, _H3, 0.5, True)      # linear: Remark 1

#: The paper's profiles: h1 = 1, h2 = √x, h3 = x, h4 = x², h5 = 3x² − 2x³
#: (smooth step, zero slope at both ends; the paper's choice for the user
#: study and the wiping task).
PROFILES: dict[str, ForceProfile] = {
    "h1": _PROFILE_H1,
    "h2": _builtin("h2", _h2, _H2, 2.0 / 3.0, True),
    "h3": _PROFILE_H3,
    "h4": _builtin("h4", _h4, _H4, 1.0 / 3.0, True),
    "h5": _builtin("h5", _h5, _H5, 0.5, True),
}


# ---------------------------------------------------------------------------
# Argument checks.

def _real(argument, value):
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{argument}: must be a real number; got a bool")
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{argument}: must be a real scalar; got "
                         f"{type(value).__name__}") from None
    if not math.isfinite(value):
        raise ValueError(f"{argument}: must be finite; got {value}")
    return value


def _check_profile(profile):
    if not isinstance(profile, ForceProfile):
        raise ValueError(
            f"profile: must be a ForceProfile (e.g. PROFILES['h5'] or "
            f"ForceProfile.from_function(h)); got {type(profile).__name__}")


def _check_mass(argument, eta):
    eta = _real(argument, eta)
    if eta <= 0.0:
        raise ValueError(f"{argument}: the mass must be positive (kg); "
                         f"got {eta}")
    return eta


def _check_phase(xi0, xi1, xi_dot0, xi_dot1):
    """Validates ξ0 > ξ1 and Assumption 1 (ξ̇0 < ξ̇1 < 0)."""
    xi0, xi1 = _real("xi0", xi0), _real("xi1", xi1)
    xi_dot0, xi_dot1 = _real("xi_dot0", xi_dot0), _real("xi_dot1", xi_dot1)
    if not xi0 > xi1:
        raise ValueError(f"xi0: the start must lie above the target, "
                         f"xi0 > xi1 (m); got xi0={xi0}, xi1={xi1}")
    if not xi_dot0 < 0.0:
        raise ValueError(f"xi_dot0: the initial speed must approach the "
                         f"target, xi_dot0 < 0 (m/s); got {xi_dot0}")
    if not xi_dot1 < 0.0:
        raise ValueError(f"xi_dot1: the arrival speed must be negative, "
                         f"xi_dot1 < 0 (Assumption 1; m/s); got {xi_dot1}")
    if not xi_dot0 < xi_dot1:
        raise ValueError(
            f"xi_dot1: damping can only slow the mass down, so "
            f"xi_dot0 < xi_dot1 < 0 (Assumption 1); got xi_dot0={xi_dot0}, "
            f"xi_dot1={xi_dot1}")
    return xi0, xi1, xi_dot0, xi_dot1


# ---------------------------------------------------------------------------
# Open-loop design of one approach phase.

def damping_coefficient(eta, xi0, xi1, xi_dot0, xi_dot1, profile) -> float:
    """δ (N·s/m) that brings the mass η (kg) from (ξ0, ξ̇0) to ξ1 with speed
    ξ̇1 under d(ξ) = δ·h((ξ0 − ξ)/(ξ0 − ξ1)): eq. 9."""
    eta = _check_mass("eta", eta)
    xi0, xi1, xi_dot0, xi_dot1 = _check_phase(xi0, xi1, xi_dot0, xi_dot1)
    _check_profile(profile)
    return eta / profile.H1 * (xi_dot1 - xi_dot0) / (xi0 - xi1)  # eq. 9


def arrival_time(xi0, xi1, xi_dot0, xi_dot1, profile) -> float:
    """t1 − t0 (s): time to travel from ξ0 to ξ1 with δ from eq. 9
    (independent of the mass).

    Closed form for h1 and h3 (Remark 1); otherwise adaptive quadrature of
    the Appendix integral (ξ0 − ξ1)/(−ξ̇0) ∫₀¹ du / (1 − r·H(u)/H(1)),
    r = (ξ̇1 − ξ̇0)/(−ξ̇0), to a relative accuracy of about 1e-12.
    """
    xi0, xi1, xi_dot0, xi_dot1 = _check_phase(xi0, xi1, xi_dot0, xi_dot1)
    _check_profile(profile)
    length, a, c = xi0 - xi1, -xi_dot0, xi_dot1 - xi_dot0
    r = c / a
    if profile == _PROFILE_H1:  # Remark 1: ξ̇ decays exponentially
        return length / c * math.log(xi_dot0 / xi_dot1)
    if profile == _PROFILE_H3:  # Remark 1: ξ follows a tanh
        return length / a * math.atanh(math.sqrt(r)) / math.sqrt(r)
    H, H1 = profile._H_scalar, profile.H1
    value, error = quad(lambda u: 1.0 / (1.0 - r * H(u) / H1), 0.0, 1.0,
                        epsabs=0.0, epsrel=1e-12, limit=500)  # Appendix
    if not error <= 1e-9 * value:
        raise KinteachError(
            f"arrival_time: quadrature of the Appendix integral did not "
            f"converge for profile {profile.name} (estimate {value}, error "
            f"{error})")
    return length / a * value


def arrival_time_bound(xi0, xi1, xi_dot0, xi_dot1, profile=None) -> float:
    """Upper bound (s) of the arrival time, (ξ0 − ξ1)/(−ξ̇1) (Appendix):
    the mass is never slower than ξ̇1. It holds for every profile;
    ``profile`` is accepted (and checked) for symmetry with arrival_time."""
    xi0, xi1, xi_dot0, xi_dot1 = _check_phase(xi0, xi1, xi_dot0, xi_dot1)
    if profile is not None:
        _check_profile(profile)
    return (xi0 - xi1) / -xi_dot1


def trajectory(t, eta, xi0, xi1, xi_dot0, xi_dot1, profile):
    """(ξ(t), ξ̇(t)) in m and m/s: the solution of eq. 6 with δ from eq. 9,
    for times ``t`` (s, scalar or array) since t0 within [0, t1 − t0].

    Closed form for h1 and h3 (Remark 1, written for a general ξ1);
    otherwise u(t) = (ξ0 − ξ(t))/(ξ0 − ξ1) is integrated from eq. 7,
    (ξ0 − ξ1)·u̇ = −ξ̇0 − (ξ̇1 − ξ̇0)·H(u)/H(1), with DOP853 (rtol 1e-12),
    and ξ̇ follows from eq. 7. Returns floats for a scalar t, else arrays of
    t's shape. The result does not depend on η (δ scales with it); η is
    validated all the same.
    """
    _check_mass("eta", eta)
    xi0, xi1, xi_dot0, xi_dot1 = _check_phase(xi0, xi1, xi_dot0, xi_dot1)
    _check_profile(profile)
    try:
        times = np.asarray(t, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("t: must be a number or an array of times (s)") \
            from None
    duration = arrival_time(xi0, xi1, xi_dot0, xi_dot1, profile)
    if not np.all(np.isfinite(times)):
        raise ValueError("t: times must be finite")
    if times.size and (times.min() < 0.0
                       or times.max() > duration * (1.0 + 1e-9)):
        raise ValueError(
            f"t: times since t0 must lie in [0, t1 - t0] = [0, "
            f"{duration:.6g}] s (the phase ends on arrival at xi1); got "
            f"[{times.min():.6g}, {times.max():.6g}]")
    times = np.minimum(times, duration)
    length, a, c = xi0 - xi1, -xi_dot0, xi_dot1 - xi_dot0
    if profile == _PROFILE_H1:  # Remark 1
        decay = np.exp(-c / length * times)
        xi_dot = xi_dot0 * decay
        xi = xi0 - a * length / c * -np.expm1(-c / length * times)
    elif profile == _PROFILE_H3:  # Remark 1, general ξ1
        omega = math.sqrt(a * c) / length
        tanh = np.tanh(omega * times)
        xi = xi0 - length * math.sqrt(a / c) * tanh
        xi_dot = xi_dot0 * (1.0 - tanh * tanh)
    else:
        u = _normalised_distance(times, length, a, c, profile)
        xi = xi0 - length * u
        xi_dot = xi_dot0 + c * profile._H_array(u) / profile.H1  # eq. 7
    if times.ndim == 0:
        return float(xi), float(xi_dot)
    return xi, xi_dot


def _normalised_distance(times, length, a, c, profile):
    """u(t) from eq. 7 written as a first-order ODE in u."""
    H, H1 = profile._H_scalar, profile.H1
    samples, inverse = np.unique(times.ravel(), return_inverse=True)
    u = np.zeros_like(samples)
    if samples.size and samples[-1] > 0.0:
        def rate(_, y):
            v = min(max(y[0], 0.0), 1.0)
            return [(a - c * H(v) / H1) / length]
        solution = solve_ivp(rate, (0.0, samples[-1]), [0.0], method="DOP853",
                             t_eval=samples, rtol=1e-12, atol=1e-15)
        if not solution.success:
            raise KinteachError(f"trajectory: integration of eq. 7 failed "
                                f"({solution.message})")
        u = solution.y[0]
    return np.clip(u[inverse], 0.0, 1.0).reshape(times.shape)


# ---------------------------------------------------------------------------
# Closed loop (eq. 10; eq. 13 in the controller's variables).

_SCALAR_TYPES = (float, int, np.float64)


def closed_loop_damping(zeta, zeta_dot, rho, p_ths, v_ths, profile, *,
                        eps=1e-4, d_max=None):
    """Impact-aware damping factor d* (N·s/m) of eq. 10/13.

    ζ (m) is the distance to the surface, ζ̇ (m/s) its rate (negative when
    approaching), ϱ (kg) the apparent mass along the surface normal, p_ths
    (m) the activation distance (ξ0), v_ths (m/s, < 0) the touch-down speed
    (ξ̇1); ξ1 = 0. Semantics:

    * active iff ζ ≤ p_ths and ζ̇ < v_ths; otherwise d* = 0;
    * safeguard ζ_s = max(ε, ζ), applied before the formula;
    * d* = ϱ/H(1) · (v_ths − ζ̇)/ζ_s · h((p_ths − ζ_s)/p_ths)   (eq. 10);
      since ε ≤ ζ_s ≤ p_ths, the argument of h lies in [0, 1 − ε/p_ths]:
      it is clipped to [0, 1] implicitly, so a penetration (ζ < 0) uses
      h(1 − ε/p_ths) and the damping stays finite;
    * d* ← clip(d*, 0, d_max) (d_max None: no upper clip).

    zeta, zeta_dot and rho may be floats (fast path: plain float arithmetic,
    returns a float; about 0.5 µs) or arrays that broadcast together (returns
    an array). p_ths, v_ths, eps (m, 0 < eps < p_ths) and d_max (N·s/m,
    > 0) are scalars.
    """
    # Fast path for the 1 kHz controller: float arithmetic, one combined
    # check; any failure falls through to the full validation below.
    if (zeta.__class__ in _SCALAR_TYPES and zeta_dot.__class__ in _SCALAR_TYPES
            and rho.__class__ in _SCALAR_TYPES):
        try:
            valid = (-_INF < zeta < _INF and -_INF < zeta_dot < _INF
                     and 0.0 < rho < _INF and 0.0 < p_ths < _INF
                     and -_INF < v_ths < 0.0 and 0.0 < eps < p_ths
                     and (d_max is None or 0.0 < d_max < _INF)
                     and isinstance(profile, ForceProfile))
        except (TypeError, ValueError):
            valid = False
        if valid:
            if zeta > p_ths or zeta_dot >= v_ths:
                return 0.0
            z = zeta if zeta > eps else eps  # safeguard
            d = (rho / profile.H1 * (v_ths - zeta_dot) / z
                 * profile._h_scalar((p_ths - z) / p_ths))  # eq. 10
            if d < 0.0:  # only a custom h marginally below 0 can do this
                d = 0.0
            elif d_max is not None and d > d_max:
                d = d_max
            return float(d)

    p_ths, v_ths, eps, d_max = _check_closed_loop_parameters(
        p_ths, v_ths, eps, d_max)
    _check_profile(profile)
    arrays = []
    for argument, value in (("zeta", zeta), ("zeta_dot", zeta_dot),
                            ("rho", rho)):
        try:
            value = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{argument}: must be a number or an array of "
                             f"numbers") from None
        if not np.all(np.isfinite(value)):
            raise ValueError(f"{argument}: must be finite")
        arrays.append(value)
    zeta, zeta_dot, rho = arrays
    if not np.all(rho > 0.0):
        raise ValueError("rho: the apparent mass must be positive (kg)")
    try:
        zeta, zeta_dot, rho = np.broadcast_arrays(zeta, zeta_dot, rho)
    except ValueError:
        raise ValueError(f"zeta, zeta_dot, rho: shapes {zeta.shape}, "
                         f"{zeta_dot.shape}, {rho.shape} do not "
                         f"broadcast") from None
    active = (zeta <= p_ths) & (zeta_dot < v_ths)
    z = np.maximum(zeta, eps)  # safeguard
    # Inactive entries (ζ > p_ths) would give a negative argument: clip.
    u = np.clip((p_ths - z) / p_ths, 0.0, 1.0)
    d = rho / profile.H1 * (v_ths - zeta_dot) / z * profile._h_array(u)
    d = np.where(active, np.maximum(d, 0.0), 0.0)  # eq. 10
    if d_max is not None:
        d = np.minimum(d, d_max)
    if d.ndim == 0:
        return float(d)
    return d


def _check_closed_loop_parameters(p_ths, v_ths, eps, d_max):
    p_ths = _real("p_ths", p_ths)
    if p_ths <= 0.0:
        raise ValueError(f"p_ths: the activation distance must be positive "
                         f"(m); got {p_ths}")
    v_ths = _real("v_ths", v_ths)
    if v_ths >= 0.0:
        raise ValueError(f"v_ths: the touch-down speed must be negative "
                         f"(approaching, m/s); got {v_ths}")
    eps = _real("eps", eps)
    if not 0.0 < eps < p_ths:
        raise ValueError(f"eps: the safeguard distance must satisfy "
                         f"0 < eps < p_ths (m); got eps={eps}, p_ths={p_ths}")
    if d_max is not None:
        d_max = _real("d_max", d_max)
        if d_max <= 0.0:
            raise ValueError(f"d_max: the damping cap must be positive "
                             f"(N·s/m), or None for no cap; got {d_max}")
    return p_ths, v_ths, eps, d_max

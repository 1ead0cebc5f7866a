"""The check of every limit between grid points, and what it inserts.

The public entry point is :func:`kinteach_drake.plan.topp.solve_topp`, which
runs the rounds of refinement; the docstring of :mod:`kinteach_drake.plan.topp`
describes the method, the screen and its error estimate ("the module
docstring" below refers to it).

On each interval of a solution b, s̈ = a_k is constant and b(s) = b_k +
2 a_k (s − s_k) exactly, q′ and q″ come from the spline. ``check_between``
bounds, over every interval, the joint velocity |q′ ṡ| ≤ q̇_max (eq. 14),
the joint acceleration |q′ a + q″ b| ≤ q̈_max, the joint torque
|m a + c b + g| ≤ τ_max (a model with an error estimate) and the contact
approach speed |nᵀ J_tra q′| ṡ ≤ ζ̇_max (eq. 15); where a bound does not
clear an interval it evaluates the limits at check points (the torque and
the contact speed exactly where the model cannot clear them) and returns
the check points to insert into the grid.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from kinteach_drake.plan._program import (NUM_JOINTS, contact_points,
                                          velocity_in_direction)

# The screen between grid points (see the docstring of
# kinteach_drake.plan.topp):
# its error estimate is this factor times the predicted interpolation error,
# plus this fraction of the limit; up to this many intervals it clears
# (closest to the limit, where twice the estimate would not) test the
# estimate exactly.
ESTIMATE_FACTOR = 4.0
ESTIMATE_FLOOR = 1e-3
VALIDATION_INTERVALS = 4


@dataclasses.dataclass
class CheckState:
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


def check_between(path, terms, b, limits, options, evaluator, state):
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
    velocity = limits.velocity if terms.velocity is None else np.minimum(
        terms.velocity[:-1], terms.velocity[1:])
    bounds = {"velocity": np.max(speed / velocity, axis=1)}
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
            return check_between(path, terms, b, limits, options,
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
                return check_between(path, terms, b, limits, options,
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
            return check_between(path, terms, b, limits, options,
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
    velocity = velocity_in_direction(limits, path.position(sigma), dq)
    out = {"velocity": np.max(np.abs(dq) * np.sqrt(b_in)[..., None]
                              / velocity, axis=2)}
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
    idx, _ = contact_points(evaluator.windows, flat)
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

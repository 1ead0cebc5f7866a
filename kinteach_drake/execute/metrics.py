"""Per-trial metrics of the method comparison (paper §VI-B, Table I):
touch-downs and the approach speed at them, the peak contact force around
each touch-down, the energy the operator spends against the robot, and
cycle times. Plain numpy on sampled signals (time stamps in s, world-frame
vectors as (N, 3) arrays); nothing here knows about Drake.
"""

from __future__ import annotations

import math

import numpy as np

from kinteach_drake.robot import unit_vector


def _times(t) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"t: expected at least 2 sample times (s) in a 1-D "
                         f"array, got shape {t.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError("t: sample times must be finite and strictly "
                         "increasing")
    return t


def _samples(value, t, name, width=None) -> np.ndarray:
    """``value`` as an (N,) or (N, width) float array matching ``t``."""
    value = np.asarray(value, dtype=float)
    ok = value.shape[:1] == t.shape and value.ndim in (1, 2)
    if width is not None:
        ok = ok and value.ndim == 2 and value.shape[1] == width
    if not ok:
        want = f"({t.size}, {width})" if width else f"({t.size},) or " \
            f"({t.size}, 3)"
        raise ValueError(f"{name}: expected shape {want} to match t, got "
                         f"{value.shape}")
    if not np.all(np.isfinite(value)):
        raise ValueError(f"{name}: must be finite (got NaN/inf)")
    return value


def _magnitude(force) -> np.ndarray:
    return np.abs(force) if force.ndim == 1 else np.linalg.norm(force, axis=1)


def detect_touchdowns(t, force, *, threshold: float = 0.1,
                      min_gap: float = 0.5) -> np.ndarray:
    """Indices of the touch-downs in a contact-force record.

    A sample is *in contact* when the force magnitude exceeds ``threshold``
    (N). A touch-down is the first contact sample after at least
    ``min_gap`` s without contact (or after the start of the record), so
    that the bounces of one impact count once.

    Args:
        t: sample times, s (N,).
        force: contact force, N: magnitudes (N,) or vectors (N, 3).
        threshold: contact threshold, N (≥ 0).
        min_gap: contact-free time that separates two touch-downs, s (≥ 0).
    Returns:
        the sample indices (int array, increasing).
    """
    t = _times(t)
    magnitude = _magnitude(_samples(force, t, "force"))
    if not (math.isfinite(threshold) and threshold >= 0):
        raise ValueError(f"threshold: must be a force ≥ 0 N, got "
                         f"{threshold!r}")
    if not (math.isfinite(min_gap) and min_gap >= 0):
        raise ValueError(f"min_gap: must be a time ≥ 0 s, got {min_gap!r}")
    contact = np.flatnonzero(magnitude > threshold)
    if contact.size == 0:
        return contact
    # A contact sample after at least one contact-free sample, with the
    # contact-free time since the previous contact sample ≥ min_gap.
    gaps = np.diff(t[contact]) - np.median(np.diff(t))
    onset = np.concatenate([[True], (np.diff(contact) > 1)
                            & (gaps >= min_gap - 1e-9)])
    return contact[onset]


def touchdown_speeds(v, normal, indices) -> np.ndarray:
    """Approach speeds |nᵀv| (m/s) at the samples ``indices`` (e.g. the
    touch-downs), for TCP velocities ``v`` (N, 3; m/s, world frame) and the
    surface normal ``normal`` (unit, world frame)."""
    v = np.asarray(v, dtype=float)
    if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
        raise ValueError(f"v: expected finite TCP velocities of shape (N, 3) "
                         f"m/s, got {v.shape}")
    n = unit_vector(normal, "normal")
    indices = np.asarray(indices, dtype=int)
    if indices.size and (indices.min() < 0 or indices.max() >= len(v)):
        raise ValueError(f"indices: must lie in [0, {len(v)}), got "
                         f"{indices.min()}..{indices.max()}")
    return np.abs(v[indices] @ n)


def peak_forces(t, force, touchdown_times, *,
                window: tuple[float, float] = (0.0, 0.5)) -> np.ndarray:
    """The peak force magnitude (N) in the window [t_k + window[0],
    t_k + window[1]] (s) around each touch-down time t_k.

    Args:
        t: sample times, s (N,).
        force: force, N: magnitudes (N,) or vectors (N, 3).
        touchdown_times: the touch-down times t_k, s.
        window: (before, after) offsets of the window from t_k, s
            (before ≤ after).
    Returns:
        one peak per touch-down (NaN where the window holds no sample).
    """
    t = _times(t)
    magnitude = _magnitude(_samples(force, t, "force"))
    before, after = (float(w) for w in window)
    if not (math.isfinite(before) and math.isfinite(after)
            and before <= after):
        raise ValueError(f"window: expected (before, after) offsets in s with "
                         f"before ≤ after, got {window!r}")
    peaks = []
    for t_k in np.atleast_1d(np.asarray(touchdown_times, dtype=float)):
        lo = np.searchsorted(t, t_k + before, "left")
        hi = np.searchsorted(t, t_k + after, "right")
        peaks.append(magnitude[lo:hi].max() if hi > lo else math.nan)
    return np.asarray(peaks, dtype=float)


def extracted_energy(t, v, force) -> float:
    """Energy the operator spends against the robot's motion, J:

        E = −∫ min(0, vᵀF_op) dt,

    the integral (trapezoidal rule) of the negative part of the power of
    the operator's force ``force`` (F_op, N) on the TCP moving at ``v``
    (m/s), both (N, 3) in the same frame, sampled at ``t`` (s). E ≥ 0; it is
    what the person does braking or holding back the arm."""
    t = _times(t)
    v = _samples(v, t, "v", width=3)
    force = _samples(force, t, "force", width=3)
    power = np.einsum("ij,ij->i", v, force)
    return float(-np.trapezoid(np.minimum(power, 0.0), t))


def cycle_times(starts, end: float) -> np.ndarray:
    """Durations (s) of consecutive cycles that start at ``starts`` (s,
    increasing) and of the last one, which ends at ``end`` (s)."""
    starts = np.asarray(starts, dtype=float)
    if starts.ndim != 1 or starts.size == 0 or not np.all(
            np.isfinite(starts)) or np.any(np.diff(starts) <= 0):
        raise ValueError(f"starts: expected increasing finite cycle start "
                         f"times (s), got {starts!r}")
    if not (math.isfinite(end) and end > starts[-1]):
        raise ValueError(f"end: must be after the last cycle start "
                         f"{starts[-1]:g} s, got {end!r}")
    return np.diff(np.append(starts, end))

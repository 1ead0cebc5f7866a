"""Dwell: stationary stretches in contact kept as holds (beyond the paper).

The paper's path keeps only geometry: the stationary samples of a
demonstration are removed (``extract_path``), so a 3.85 s button press
becomes the few milliseconds the TOPP needs to pass its knot. That is the
default. With ``kinteach optimize --keep-dwell SECONDS`` each stretch in
contact (between a touch-down and its lift-off) where the arm stood still
for longer than SECONDS becomes a hold of its taught duration:

1. :func:`find_dwells` finds the stretches: joint speed ‖q̇‖ below
   ``speed_threshold`` (rad/s; q low-passed at min(10 Hz, a quarter of the
   sampling rate) before it is differentiated);
2. :func:`split_at_dwells` cuts the path at the knot where each dwell
   happens, so that every piece starts and ends at rest (the TOPP's
   ṡ = 0 at both ends) — a hold is then a state the robot is really in;
3. each piece is parameterized and resampled as usual (``solve_topp``,
   ``resample``);
4. :func:`join_with_holds` joins the pieces' trajectories with a hold of
   each dwell's duration between them: q constant, q̇ = q̈ = 0 (so a hold
   needs only the gravity torque and cannot break a velocity or torque
   limit), on the same uniform sample clock; s is the whole path's
   coordinate.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from kinteach_drake.plan.path import JointPath, PathContact
from kinteach_drake.plan.trajectory import Trajectory
from kinteach_drake.record import low_pass
from kinteach_drake.robot import is_real

DWELL_SPEED = 0.02  # rad/s: below this joint speed the arm stands still
# A piece of the path needs this many knots for its cubic spline.
_MIN_PIECE_KNOTS = 4


@dataclasses.dataclass(frozen=True)
class Dwell:
    """A stationary stretch in contact.

    Attributes:
        start, stop: first and last sample index of the stretch.
        time: t[start], s.
        duration: t[stop] − t[start], s.
    """

    start: int
    stop: int
    time: float
    duration: float


def find_dwells(demo, min_duration: float, *,
                speed_threshold: float = DWELL_SPEED) -> tuple[Dwell, ...]:
    """The stretches of ``demo`` in contact (between each touch-down of
    ``demo.contacts`` and the next lift-off, or the end) where the joint
    speed stays below ``speed_threshold`` rad/s for longer than
    ``min_duration`` s."""
    for name, value in (("min_duration", min_duration),
                        ("speed_threshold", speed_threshold)):
        if not (is_real(value) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name}: must be a finite number > 0, got "
                             f"{value!r}")
    cutoff = min(10.0, 0.25 * demo.rate_hz)
    q = low_pass(demo.q, demo.rate_hz, cutoff, 2, padlen=min(
        demo.num_samples - 1, int(math.ceil(3 * demo.rate_hz / cutoff))))
    speed = np.linalg.norm(np.gradient(q, demo.t, axis=0), axis=1)
    still = speed < speed_threshold
    dwells = []
    contacts = list(demo.contacts)
    for i, c in enumerate(contacts):
        if c.kind != "touchdown":
            continue
        end = next((d.index for d in contacts[i + 1:]
                    if d.kind == "liftoff"), demo.num_samples - 1)
        k = c.index
        while k <= end:
            if not still[k]:
                k += 1
                continue
            j = k
            while j + 1 <= end and still[j + 1]:
                j += 1
            duration = float(demo.t[j] - demo.t[k])
            if duration > min_duration:
                dwells.append(Dwell(start=k, stop=j, time=float(demo.t[k]),
                                    duration=duration))
            k = j + 1
    return tuple(dwells)


def dwell_knots(path: JointPath, dwells) -> list[tuple[int, float]]:
    """[(knot, hold duration s)] of ``dwells`` on ``path`` (made by
    ``extract_path``, which gives each knot its sample): each dwell at the
    knot whose sample is nearest its start; holds within 3 knots of each
    other are added into one, and those within 3 knots of an end move to
    that end (a piece of the path needs 4 knots)."""
    if path.sample_index is None:
        raise ValueError("path: has no sample indices; make it with "
                         "extract_path from the demonstration")
    last = path.num_knots - 1
    placed = []
    for dwell in sorted(dwells, key=lambda d: d.start):
        knot = int(np.argmin(np.abs(path.sample_index - dwell.start)))
        if knot < _MIN_PIECE_KNOTS - 1:
            knot = 0
        elif knot > last - (_MIN_PIECE_KNOTS - 1):
            knot = last
        if placed and (knot - placed[-1][0] < _MIN_PIECE_KNOTS - 1):
            placed[-1] = (placed[-1][0], placed[-1][1] + dwell.duration)
        else:
            placed.append((knot, dwell.duration))
    return placed


def split_at_dwells(path: JointPath, holds) -> list[JointPath]:
    """``path`` cut at the knots of ``holds`` ([(knot, duration)], from
    :func:`dwell_knots`): the pieces between them (a hold at an end cuts
    nothing). A contact at a cut knot belongs to both pieces."""
    cuts = sorted({k for k, _ in holds if 0 < k < path.num_knots - 1})
    bounds = [0] + cuts + [path.num_knots - 1]
    pieces = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        contacts = [PathContact(index=c.index - a, s=0.0, kind=c.kind,
                                normal=c.normal, time=c.time)
                    for c in path.contacts if a <= c.index <= b]
        piece = JointPath.from_knots(path.q[a:b + 1], contacts=contacts)
        pieces.append(dataclasses.replace(
            piece, sample_index=None if path.sample_index is None
            else path.sample_index[a:b + 1]))
    return pieces


def join_with_holds(path: JointPath, holds, pieces, trajectories
                    ) -> Trajectory:
    """One trajectory: the ``trajectories`` of the ``pieces`` of ``path``
    (from :func:`split_at_dwells`, each resampled on the same uniform clock
    and at rest at both ends) with the ``holds`` ([(knot, duration s)])
    where they belong: before the first piece (knot 0), between pieces, or
    after the last. A hold is q constant, q̇ = q̈ = 0, lasting its duration
    rounded to whole samples: between two pieces the time from the first
    piece's last sample to the next one's first (both at rest at the same
    q), so it has one sample fewer. s, ṡ and s̈ are the whole path's."""
    if len(pieces) != len(trajectories) or not pieces:
        raise ValueError("trajectories: expected one per piece")
    step = float(trajectories[0].t[1] - trajectories[0].t[0])
    for traj in trajectories:
        steps = np.diff(traj.t)
        if not np.allclose(steps, step, rtol=1e-9, atol=1e-12):
            raise ValueError("trajectories: must share one uniform sample "
                             "clock")
        for k in (0, -1):
            if np.max(np.abs(traj.dq[k])) > 1e-9:
                raise ValueError("trajectories: each must be at rest at "
                                 "both ends (the TOPP's ṡ = 0 there)")
    hold_at = {}
    for knot, duration in holds:
        hold_at[knot] = hold_at.get(knot, 0.0) + duration
    starts = np.cumsum([0] + [p.num_knots - 1 for p in pieces])
    parts = []

    def add_hold(q, s_value, duration, between=False):
        n = int(round(duration / step)) - (1 if between else 0)
        if n > 0:
            parts.append((np.tile(q, (n, 1)), np.zeros((n, q.size)),
                          np.zeros((n, q.size)), np.full(n, s_value),
                          np.zeros(n), np.zeros(n)))

    for i, (piece, traj) in enumerate(zip(pieces, trajectories)):
        a, b = int(starts[i]), int(starts[i + 1])
        s0, s1 = float(path.s[a]), float(path.s[b])
        if traj.s is None:
            raise ValueError("trajectories: expected resampled trajectories "
                             "(with s)")
        if a in hold_at:
            add_hold(traj.q[0], s0, hold_at.pop(a), between=i > 0)
        scale = s1 - s0
        parts.append((traj.q, traj.dq, traj.ddq, s0 + scale * traj.s,
                      scale * traj.sd, scale * traj.sdd))
        if i == len(pieces) - 1 and b in hold_at:
            add_hold(traj.q[-1], s1, hold_at.pop(b))
    q, dq, ddq, s, sd, sdd = (np.concatenate(x) for x in zip(*parts))
    t = step * np.arange(q.shape[0])
    return Trajectory(t=t, q=q, dq=dq, ddq=ddq, s=s, sd=sd, sdd=sdd)

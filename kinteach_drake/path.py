"""Geometric path q(s), s ∈ [0, 1], through joint-space knots (paper §V-B).

:class:`Path` is the value the time-optimal parameterization consumes: a
``scipy.interpolate.CubicSpline`` through the knots, the knots themselves,
and the path coordinate of each contact transition.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.interpolate import CubicSpline

NUM_JOINTS = 7


@dataclasses.dataclass(frozen=True)
class PathContact:
    """A contact transition on the path.

    Attributes:
        index: knot index of the contact sample.
        s: path coordinate of the contact (= ``path.s[index]``).
        kind: ``"touchdown"`` or ``"liftoff"``.
        normal: unit surface normal in the base (world) frame, shape (3,),
            or None when unknown.
        time: time of the transition in the recording (s), or None.
    """

    index: int
    s: float
    kind: str
    normal: np.ndarray | None = None
    time: float | None = None


@dataclasses.dataclass(frozen=True, eq=False)
class Path:
    """A C² joint-space path q(s) with s ∈ [0, 1].

    Attributes:
        s: knot coordinates, shape (K+1,), s[0] = 0, s[-1] = 1, strictly
            increasing (normalised cumulative joint-space arc length when made
            by :meth:`from_knots`).
        q: knot positions, shape (K+1, 7), rad.
        contacts: the contact transitions on the path, ordered by s.
        length: joint-space arc length of the knot polygon, rad.
        spline: the cubic spline through (s, q).
    """

    s: np.ndarray
    q: np.ndarray
    contacts: tuple[PathContact, ...]
    length: float
    spline: CubicSpline

    @classmethod
    def from_knots(cls, q, *, s=None, contacts=()) -> "Path":
        """A path through the knots ``q`` (K+1, 7) rad.

        ``s`` defaults to the normalised cumulative joint-space arc length
        (so that ṡ has a geometric meaning: ‖q̇‖ = L·ṡ). ``contacts`` are
        PathContact items whose ``index`` refers to knots; their ``s`` is
        filled in from the knots.
        """
        q = np.array(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != NUM_JOINTS:
            raise ValueError(
                f"q: expected shape (K+1, {NUM_JOINTS}), got {q.shape}")
        if q.shape[0] < 4:
            raise ValueError(
                f"q: a cubic path needs at least 4 knots, got {q.shape[0]}")
        if not np.all(np.isfinite(q)):
            raise ValueError("q: knots must be finite (found NaN or inf)")
        steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
        length = float(np.sum(steps))
        if s is None:
            if length <= 1e-9 or np.any(steps <= 0.0):
                raise ValueError(
                    "q: consecutive knots must differ (the path has a zero-"
                    "length segment); remove stationary samples first")
            s = np.concatenate([[0.0], np.cumsum(steps)]) / length
            s[-1] = 1.0
        s = np.array(s, dtype=float)
        if s.shape != (q.shape[0],):
            raise ValueError(
                f"s: expected shape ({q.shape[0]},) to match q, got {s.shape}")
        if not np.all(np.isfinite(s)) or np.any(np.diff(s) <= 0) or \
                s[0] != 0.0 or s[-1] != 1.0:
            raise ValueError(
                "s: must be finite, strictly increasing, from 0 to 1")
        placed = []
        for contact in contacts:
            if not 0 <= contact.index < q.shape[0]:
                raise ValueError(
                    f"contacts: index {contact.index} is outside the "
                    f"{q.shape[0]} knots")
            if contact.kind not in ("touchdown", "liftoff"):
                raise ValueError(
                    f"contacts: kind must be 'touchdown' or 'liftoff', got "
                    f"{contact.kind!r}")
            normal = None
            if contact.normal is not None:
                normal = np.asarray(contact.normal, dtype=float).reshape(3)
                if not np.all(np.isfinite(normal)) or abs(
                        np.linalg.norm(normal) - 1.0) > 1e-6:
                    raise ValueError(
                        "contacts: normal must be a finite unit vector, got "
                        f"{normal}")
            placed.append(dataclasses.replace(
                contact, s=float(s[contact.index]), normal=normal))
        placed.sort(key=lambda c: c.s)
        return cls(s=s, q=q, contacts=tuple(placed), length=length,
                   spline=CubicSpline(s, q, axis=0))

    @property
    def num_knots(self) -> int:
        return self.s.shape[0]

    def position(self, s) -> np.ndarray:
        """q(s), rad; shape (..., 7)."""
        return self.spline(s)

    def velocity(self, s) -> np.ndarray:
        """q′(s) = dq/ds, rad; shape (..., 7)."""
        return self.spline(s, 1)

    def acceleration(self, s) -> np.ndarray:
        """q″(s) = d²q/ds², rad; shape (..., 7)."""
        return self.spline(s, 2)

    def without_contacts(self) -> "Path":
        """The same path with no contact transitions."""
        return dataclasses.replace(self, contacts=())

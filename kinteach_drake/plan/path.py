"""Geometric path q(s), s ∈ [0, 1], through joint-space knots (paper §V-B).

:class:`JointPath` is the value the time-optimal parameterization consumes: a
``scipy.interpolate.CubicSpline`` through the knots, the knots themselves,
and the path coordinate of each contact transition. :func:`extract_path`
makes one from a recorded demonstration.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.interpolate import CubicSpline

from kinteach_drake.record import low_pass
from kinteach_drake.robot import NUM_JOINTS, unit_vector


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
class JointPath:
    """A C² joint-space path q(s) with s ∈ [0, 1].

    Attributes:
        s: knot coordinates, shape (K+1,), s[0] = 0, s[-1] = 1, strictly
            increasing (normalised cumulative joint-space arc length when made
            by :meth:`from_knots`).
        q: knot positions, shape (K+1, 7), rad.
        contacts: the contact transitions on the path, ordered by s.
        length: joint-space arc length of the knot polygon, rad.
        spline: the cubic spline through (s, q).
        sample_index: for a path made by :func:`extract_path`, the index of
            each knot's sample in the demonstration (K+1,); else None.
    """

    s: np.ndarray
    q: np.ndarray
    contacts: tuple[PathContact, ...]
    length: float
    spline: CubicSpline
    sample_index: np.ndarray | None = None

    @classmethod
    def from_knots(cls, q, *, s=None, contacts=()) -> "JointPath":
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
                normal = unit_vector(contact.normal, "contacts: normal")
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

    def without_contacts(self) -> "JointPath":
        """The same path with no contact transitions."""
        return dataclasses.replace(self, contacts=())


def extract_path(demo, *, n_points: int = 350, eps: float = 1e-4,
                 filter_cutoff_hz: float | None = 10.0, filter_order: int = 2,
                 min_length: float = 1e-3) -> JointPath:
    """The geometric path of a demonstration (paper §V-B).

    1. Optional zero-phase low-pass of q (``scipy.signal.butter`` order
       ``filter_order`` + ``filtfilt``, cutoff ``filter_cutoff_hz`` Hz; None
       disables it).
    2. Removal of stationary samples: a sample is kept only when it is at
       least ``eps`` rad (joint-space norm) from the last kept one — so a
       stationary prefix, suffix or pause disappears while a slow motion
       survives. Contact samples (``demo.contacts``) are always kept (a
       contact within ``eps`` of the last kept sample replaces it, or shares
       its knot when that is a contact too).
    3. Downsampling to about ``n_points`` knots evenly spaced in arc length,
       keeping every contact sample (a neighbour closer than half a spacing
       to a contact is dropped).
    4. :meth:`JointPath.from_knots`: a cubic spline q(s), s the normalised
       cumulative joint-space arc length; each contact becomes a
       :class:`PathContact` (knot index, kind, normal, time).

    The knots are the filtered q at the chosen samples, and
    ``path.sample_index`` holds their sample indices in ``demo``. Raises
    ValueError for a path shorter than ``min_length`` rad or with fewer than
    4 knots after cleaning.
    """
    if isinstance(n_points, bool) or not isinstance(
            n_points, (int, np.integer)) or n_points < 4:
        raise ValueError(
            f"n_points: expected an integer ≥ 4, got {n_points!r}")
    for name, value in (("eps", eps), ("min_length", min_length)):
        if isinstance(value, bool) or not isinstance(
                value, (int, float, np.floating)) or not np.isfinite(value) \
                or value < 0:
            raise ValueError(
                f"{name}: expected a finite number ≥ 0 (rad), got {value!r}")
    q = np.array(demo.q, dtype=float)
    if filter_cutoff_hz is not None:
        if isinstance(filter_cutoff_hz, bool) or not isinstance(
                filter_cutoff_hz, (int, float, np.floating)) or \
                not 0 < filter_cutoff_hz < 0.5 * demo.rate_hz:
            raise ValueError(
                f"filter_cutoff_hz: expected a cutoff in (0, "
                f"{0.5 * demo.rate_hz:.4g}) Hz (half the sampling rate), or "
                f"None for no filter; got {filter_cutoff_hz!r}")
        if isinstance(filter_order, bool) or not isinstance(
                filter_order, (int, np.integer)) or not 1 <= filter_order <= 8:
            raise ValueError(
                f"filter_order: expected an integer 1..8, got "
                f"{filter_order!r}")
        q = low_pass(q, demo.rate_hz, filter_cutoff_hz, filter_order,
                     name="filter_cutoff_hz")

    contact_samples = sorted({c.index for c in demo.contacts})
    kept, knot_of = _remove_stationary(q, contact_samples, eps)
    total = float(np.sum(np.linalg.norm(np.diff(q[kept], axis=0), axis=1)))
    if total < max(min_length, 1e-12):
        raise ValueError(
            f"demo: the joint-space path is only {total:.3g} rad long "
            f"(min_length = {min_length} rad) after removing stationary "
            "samples; the arm barely moved — record a motion")
    kept = _downsample(q, kept, set(knot_of.values()), n_points)
    if len(kept) < 4:
        raise ValueError(
            f"demo: only {len(kept)} samples remain after removing those "
            f"closer than eps = {eps} rad to their predecessor; a cubic path "
            "needs 4 — lower eps or record a longer motion")
    position = {k: i for i, k in enumerate(kept)}
    contacts = [PathContact(index=position[knot_of[c.index]], s=0.0,
                            kind=c.kind, normal=c.normal, time=c.time)
                for c in demo.contacts]
    path = JointPath.from_knots(q[kept], contacts=contacts)
    return dataclasses.replace(path, sample_index=np.array(kept))


def _remove_stationary(q, contact_samples, eps):
    """Indices of the samples kept (each ≥ eps from the previous kept one,
    and distinct from it), and the kept sample standing for each contact
    sample."""
    contacts = set(contact_samples)
    kept = [0]
    knot_of = {0: 0} if 0 in contacts else {}
    for k in range(1, q.shape[0]):
        step = float(np.linalg.norm(q[k] - q[kept[-1]]))
        if step >= eps and step > 0.0:
            kept.append(k)
            if k in contacts:
                knot_of[k] = k
        elif k in contacts:
            last = kept[-1]
            # A kept sample is a contact knot exactly when it stands for
            # itself in knot_of.
            if knot_of.get(last) == last or (len(kept) > 1 and not np.any(
                    q[k] != q[kept[-2]])):
                knot_of[k] = last  # shares the knot of the previous contact
            else:
                kept[-1] = k
                knot_of[k] = k
    return kept, knot_of


def _downsample(q, kept, contact_knots, n_points):
    """About ``n_points`` of the ``kept`` samples, evenly spaced in arc
    length, always with the first, the last and every contact knot."""
    if len(kept) <= n_points:
        return list(kept)
    kept = np.array(kept)
    arc = np.concatenate(
        [[0.0], np.cumsum(np.linalg.norm(np.diff(q[kept], axis=0), axis=1))])
    spacing = arc[-1] / (n_points - 1)
    targets = np.linspace(0.0, arc[-1], n_points)
    right = np.clip(np.searchsorted(arc, targets), 1, len(arc) - 1)
    nearest = np.where(targets - arc[right - 1] <= arc[right] - targets,
                       right - 1, right)
    chosen = set(nearest.tolist()) | {0, len(kept) - 1}
    contact_positions = [int(i) for i in np.flatnonzero(
        np.isin(kept, list(contact_knots)))]
    if contact_positions:
        contact_arc = arc[contact_positions]
        chosen = {i for i in chosen if i in (0, len(kept) - 1) or
                  np.min(np.abs(contact_arc - arc[i])) >= 0.5 * spacing}
        chosen |= set(contact_positions)
    return [int(kept[i]) for i in sorted(chosen)]

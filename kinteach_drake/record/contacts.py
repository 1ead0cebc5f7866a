"""Contact transitions of a demonstration (paper §V-A): detection from peaks
in the rate of change of the wrench (or of the joint torques when no wrench
was recorded), and manual annotation for contacts too soft to detect.

Detection (:func:`detect_contacts`), with the thresholds of
:class:`ContactDetectionOptions`:

1. zero-phase low-pass of the force (``scipy.signal.butter`` + ``filtfilt``);
2. rate ‖ḟ‖ of the filtered force (``numpy.gradient``);
3. peaks of the rate above ``rate_threshold`` (``scipy.signal.find_peaks``),
   each extended to where its rate falls to 10 % of its prominence
   (``scipy.signal.peak_widths``); peaks closer than ``min_separation`` form
   one event (an impact and its bounces);
4. pairing by the force level: from free motion, an event after which the
   force differs from the free-motion level by more than ``force_threshold``
   is a touch-down; in contact, an event after which the force is back near
   the free-motion level is a lift-off. Events that change the force within
   a contact (or within free motion) are not transitions. When the force
   left or regained the free-motion level without a detectable event (a
   soft touch-down or a slow lift-off), a warning says where, so that it can
   be added with :func:`add_contact`, and the pairing goes on;
5. timing, on a wider-band (``timing_cutoff_hz``) zero-phase filtered
   force: the line through the force's passage from 10 % to 50 % of its
   change, extrapolated to the free-motion level — the start of the force
   rise (touch-down) and the end of its fall (lift-off), not the middle of
   a ramp; a step is timed ≈ 5 ms before (touch-down) or after (lift-off)
   its instant, the filter's smear.

Without a wrench (``source="torque"``), the same steps run on the external
joint-torque estimate τ − (M q̈ + C q̇ − τ_g) from Drake's inverse dynamics of
our FR3 model (N·m, with its own thresholds).

Only rates and changes of the force relative to the free-motion level enter,
so an offset in the sensor or a different sign convention of the wrench does
not change what is detected (with the default ``initial_state="free"``).

The surface normal is estimated as the direction of the mean contact force
(force minus the free-motion level) between touch-down and lift-off; only
its direction matters downstream (the TOPP uses (nᵀ J q′)²). Friction tilts
it by up to atan(μ) while the tool slides. Pass ``normal=`` to impose it.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import warnings

import numpy as np
from scipy import signal

from kinteach_drake.record.demonstration import KINDS, ContactTransition
from kinteach_drake.record.filters import low_pass
from kinteach_drake.robot import unit_vector

# A peak's transient spans the samples where the rate exceeds this fraction
# of the peak's prominence (scipy.signal.peak_widths(rel_height=0.9)).
_TRANSIENT_REL_HEIGHT = 0.9
# The band of a force change (fraction of it) whose line is extrapolated to
# time a transition.
_FIT_BAND = (0.1, 0.5)


@dataclasses.dataclass(frozen=True)
class ContactDetectionOptions:
    """Thresholds of :func:`detect_contacts` (defaults suit 1 kHz recordings
    of stiff point contact with F/T noise up to σ ≈ 0.5 N).

    Attributes:
        source: "wrench", "torque" or "auto" (the wrench when recorded,
            else the joint torques).
        initial_state: "free" (teaching starts in free motion, the usual
            case; the first level_window gives the free-motion level),
            "contact", or "auto" (the first event is a touch-down if
            the force magnitude rises across it — unreliable when the sensor
            has an offset comparable to the contact force).
        cutoff_hz: low-pass cutoff of the zero-phase Butterworth filter, Hz.
            20 Hz keeps a stiff contact's force rise (a few ms) as a peak of
            ≈ 44·Δf N/s while the rate of σ = 0.5 N white noise stays below
            ≈ 30 N/s.
        filter_order: Butterworth order (doubled by filtfilt).
        timing_cutoff_hz: cutoff of the (wider-band) filter used to time a
            detected transition, Hz; it smears a step by only a few ms.
        rate_threshold: minimum peak of ‖ḟ‖, N/s. A 2.3 N step or a 5 N rise
            over 50 ms reaches it; a 5 N rise over 0.5 s (10 N/s, a soft
            contact) does not.
        force_threshold: minimum change of the force level across an event
            for a touch-down, and the level a lift-off must return within, N.
        torque_rate_threshold: as rate_threshold for the torque source, N·m/s.
        torque_threshold: as force_threshold for the torque source, N·m.
        torque_model: for the torque source, what is subtracted from the
            measured torques so that only the external torque (−Jᵀ F, for a
            wrench F on the TCP) remains: "inverse_dynamics" (M q̈ + C q̇ −
            τ_g of the FR3 model with our tool), "gravity" (−τ_g only) or
            "none" (the torques already are external torques, e.g.
            libfranka's tau_ext_hat_filtered). Model errors — on a real arm
            above all joint friction, which jumps when a joint reverses —
            and, in kinesthetic teaching, the operator's hand force show up
            as external torque too, so prefer the wrench (a sensor at the
            tool) when it is recorded.
        min_separation: peaks closer than this are one event (an impact and
            its bounces), s; a contact shorter than this is not detected.
        level_window: length of the windows before and after an event over
            which the force level is averaged, s.
        liftoff_fraction: in contact, an event after which the force level
            drops, and stays for 4·level_window, below this fraction of the
            contact's median level (or below force_threshold) is a lift-off
            (tolerates a sensor offset that drifted; an impact's rebound,
            where the force dips and the press builds up again, is not).
    """

    source: str = "auto"
    initial_state: str = "free"
    cutoff_hz: float = 20.0
    filter_order: int = 2
    timing_cutoff_hz: float = 50.0
    rate_threshold: float = 100.0
    force_threshold: float = 2.0
    torque_rate_threshold: float = 20.0
    torque_threshold: float = 1.0
    torque_model: str = "inverse_dynamics"
    min_separation: float = 0.05
    level_window: float = 0.05
    liftoff_fraction: float = 0.25

    def __post_init__(self):
        if self.source not in ("auto", "wrench", "torque"):
            raise ValueError(
                f"source: must be 'auto', 'wrench' or 'torque', got "
                f"{self.source!r}")
        if self.initial_state not in ("free", "contact", "auto"):
            raise ValueError(
                f"initial_state: must be 'free', 'contact' or 'auto', got "
                f"{self.initial_state!r}")
        if isinstance(self.filter_order, bool) or not isinstance(
                self.filter_order, numbers.Integral) or \
                not 1 <= self.filter_order <= 8:
            raise ValueError(
                f"filter_order: expected an integer 1..8, got "
                f"{self.filter_order!r}")
        for name in ("cutoff_hz", "timing_cutoff_hz", "rate_threshold",
                     "force_threshold",
                     "torque_rate_threshold", "torque_threshold",
                     "min_separation", "level_window"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(
                    value, numbers.Real) or not math.isfinite(value) or \
                    value <= 0:
                raise ValueError(
                    f"{name}: expected a positive number, got {value!r}")
        for name in ("liftoff_fraction",):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(
                    value, numbers.Real) or not 0 < value < 1:
                raise ValueError(
                    f"{name}: expected a number in (0, 1), got {value!r}")
        if self.torque_model not in ("inverse_dynamics", "gravity", "none"):
            raise ValueError(
                "torque_model: must be 'inverse_dynamics', 'gravity' or "
                f"'none', got {self.torque_model!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class DetectionSignals:
    """The signals :func:`detect_contacts` works on (for plots and tuning).

    Attributes:
        t: sample times (N,), s.
        raw: the unfiltered force (N, 3), N, or external torque estimate
            (N, 7), N·m (measured minus the torque_model's torques).
        level: filtered force (N, 3) in N, or torque (N, 7) in N·m.
        rate: ‖d level / dt‖ (N,), N/s or N·m/s.
        source: "wrench" or "torque".
        rate_threshold: the peak threshold applied to ``rate``.
        level_threshold: the force (torque) threshold of the pairing.
        unit: "N" or "N·m".
    """

    t: np.ndarray
    raw: np.ndarray
    level: np.ndarray
    rate: np.ndarray
    source: str
    rate_threshold: float
    level_threshold: float
    unit: str


def _options(options, overrides) -> ContactDetectionOptions:
    if options is None:
        options = ContactDetectionOptions()
    if not isinstance(options, ContactDetectionOptions):
        raise ValueError(
            "options: expected a ContactDetectionOptions, got "
            f"{type(options).__name__}")
    names = {f.name for f in dataclasses.fields(ContactDetectionOptions)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ValueError(
            f"unknown detection option {unknown[0]!r}; the options are "
            f"{', '.join(sorted(names))}")
    return dataclasses.replace(options, **overrides)


def _model_torques(demo, model: str) -> np.ndarray:
    """The torques the FR3 model (with our tool) needs for the recorded
    motion (N, 7), N·m: M(q)q̈ + C(q, q̇)q̇ − τ_g(q) (Drake's
    CalcInverseDynamics with the force elements: gravity, joint damping)
    for "inverse_dynamics",
    −τ_g(q) for "gravity". q̇ is ``demo.dq`` (or the derivative of q), q̈
    its derivative."""
    from pydrake.multibody.tree import MultibodyForces

    from kinteach_drake.robot import SharedFr3Plant

    plant = SharedFr3Plant(with_tool=True)
    context = plant.CreateDefaultContext()
    q = demo.q
    out = np.empty_like(q)
    if model == "gravity":
        for k, qk in enumerate(q):
            plant.SetPositions(context, qk)
            out[k] = -plant.CalcGravityGeneralizedForces(context)
        return out
    v = demo.dq if demo.dq is not None else np.gradient(q, demo.t, axis=0)
    vdot = np.gradient(v, demo.t, axis=0)
    forces = MultibodyForces(plant)
    for k in range(q.shape[0]):
        plant.SetPositions(context, q[k])
        plant.SetVelocities(context, v[k])
        forces.SetZero()
        plant.CalcForceElementsContribution(context, forces)
        out[k] = plant.CalcInverseDynamics(context, vdot[k], forces)
    return out


def detection_signals(demo, options: ContactDetectionOptions | None = None,
                      **overrides) -> DetectionSignals:
    """The filtered force (or torque) and its rate for ``demo``."""
    options = _options(options, overrides)
    source = options.source
    if source == "auto":
        source = "wrench" if demo.wrench is not None else "torque"
    if source == "wrench":
        if demo.wrench is None:
            raise ValueError(
                "demo: has no wrench; detect from the joint torques "
                "(source='torque') or add contacts with add_contact")
        raw, unit = demo.wrench[:, :3], "N"
        rate_threshold, level_threshold = (options.rate_threshold,
                                           options.force_threshold)
    else:
        if demo.tau is None:
            raise ValueError(
                "demo: has neither a wrench nor joint torques to detect "
                "contacts from; add them by hand with add_contact")
        raw, unit = demo.tau, "N·m"
        if options.torque_model != "none":
            raw = raw - _model_torques(demo, options.torque_model)
        rate_threshold, level_threshold = (options.torque_rate_threshold,
                                           options.torque_threshold)
    level = low_pass(raw, demo.rate_hz, options.cutoff_hz,
                     options.filter_order, name="cutoff_hz")
    rate = np.linalg.norm(np.gradient(level, demo.t, axis=0), axis=1)
    return DetectionSignals(t=demo.t, raw=raw, level=level, rate=rate,
                            source=source,
                            rate_threshold=rate_threshold,
                            level_threshold=level_threshold, unit=unit)


def _transition_time(t, level, quiet, loud, peak, lo, hi, *, rising):
    """The time (s) where ``level`` leaves (rising=True) or reaches
    (rising=False) its mean over the ``quiet`` window, on the way to / from
    its mean over the ``loud`` window, near the rate peak at ``peak``.

    The level is projected on the direction of the change and normalised
    (0 quiet, 1 loud); a straight line fitted to its passage through
    ``_FIT_BAND`` (10 % to 50 %, the part nearest the contact-free level) is
    extrapolated to 0. For a ramp this is its start (end) whatever
    its slope or noise; a step comes out ≈ 5 ms outside its instant (the
    filter's smear). The result is clipped to [t[lo], t[hi]].
    """
    base = level[quiet].mean(axis=0)
    change = level[loud].mean(axis=0) - base
    p = (level - base) @ change / float(change @ change)
    times = t
    if not rising:  # a lift-off is a touch-down backwards in time
        p, times = p[::-1], -t[::-1]
        peak, lo, hi = len(t) - 1 - peak, len(t) - 1 - hi, len(t) - 1 - lo
    low, high = _FIT_BAND
    below = np.flatnonzero(p[lo:peak + 1] <= low)
    first = lo + int(below[-1]) if below.size else lo
    above = np.flatnonzero(p[first:] >= high)
    last = first + int(above[0]) if above.size else len(p) - 1
    if last - first >= 1:
        slope, intercept = np.polyfit(times[first:last + 1],
                                      p[first:last + 1], 1)
        onset = -intercept / slope if slope > 0 else times[first]
    else:
        onset = times[first]
    onset = float(np.clip(onset, times[lo], times[hi]))
    return onset if rising else -onset


def _events(rate: np.ndarray, threshold: float, separation: int):
    """[(start, peak, end)] sample indices of the transients of ``rate``."""
    peaks, _ = signal.find_peaks(rate, height=threshold,
                                 distance=max(1, separation))
    if peaks.size == 0:
        return []
    _, _, left, right = signal.peak_widths(rate, peaks,
                                           rel_height=_TRANSIENT_REL_HEIGHT)
    events = []
    for peak, lo, hi in zip(peaks, np.floor(left).astype(int),
                            np.ceil(right).astype(int)):
        if events and lo - events[-1][2] < separation:
            start, best, end = events[-1]
            events[-1] = (min(start, lo), best if rate[best] >= rate[peak]
                          else int(peak), max(end, hi))
        else:
            events.append((int(lo), int(peak), int(hi)))
    return events


def detect_contacts(demo, *, options: ContactDetectionOptions | None = None,
                    normal=None, signals: DetectionSignals | None = None,
                    **overrides) -> tuple[ContactTransition, ...]:
    """Touch-downs and lift-offs of ``demo`` (see the module docstring).

    ``options`` (a :class:`ContactDetectionOptions`) or keyword overrides of
    its fields set the thresholds. ``normal`` (3-vector, base frame) imposes
    the surface normal; otherwise it is estimated from the mean contact force
    (None for the torque source). ``signals``: the precomputed
    ``detection_signals(demo, options)`` (with the same options), to skip
    computing them again. Returns the transitions in time order; the
    annotated ``demo.contacts`` are neither used nor included.
    """
    options = _options(options, overrides)
    imposed = None if normal is None else unit_vector(normal, "normal",
                                                      normalize=True)
    if signals is None:
        sig = detection_signals(demo, options)
    elif not isinstance(signals, DetectionSignals) or \
            signals.level.shape[0] != demo.num_samples:
        raise ValueError(
            "signals: expected the DetectionSignals of this demonstration "
            "(detection_signals(demo, options)), got "
            f"{type(signals).__name__}")
    else:
        sig = signals
    rate_hz = demo.rate_hz
    separation = int(round(options.min_separation * rate_hz))
    window = max(1, int(round(options.level_window * rate_hz)))
    level, n = sig.level, demo.num_samples
    threshold = sig.level_threshold

    timing = low_pass(sig.raw, demo.rate_hz, options.timing_cutoff_hz,
                      options.filter_order, name="timing_cutoff_hz")
    found = []  # (index, kind, free-motion level, time)
    in_contact = {"free": False, "contact": True, "auto": None}[
        options.initial_state]
    # Free motion at the start: its level is that of the first window.
    free_level = level[:window].mean(axis=0) if in_contact is False else None
    contact_start = 0
    for start, peak, end in _events(sig.rate, sig.rate_threshold, separation):
        before = slice(max(0, start - window), start) if start > 0 \
            else slice(0, 1)
        after = slice(end + 1, end + 1 + window) if end + 1 < n \
            else slice(n - 1, n)
        mean_before = level[before].mean(axis=0)
        mean_after = level[after].mean(axis=0)
        jump = float(np.linalg.norm(mean_after - mean_before))
        if jump <= threshold:
            continue
        if in_contact is None:
            # "auto", first event: a rise in magnitude is a touch-down, a
            # fall means the recording started in contact.
            rising = np.linalg.norm(mean_after) > np.linalg.norm(mean_before)
            in_contact = not rising
            free_level = mean_before if rising else None
        touchdown = liftoff = False
        if not in_contact:
            touchdown = True
            if free_level is not None:
                level_before = float(np.linalg.norm(mean_before - free_level))
                level_after = float(np.linalg.norm(mean_after - free_level))
                if level_before > threshold and level_after < threshold:
                    # Back to the free-motion level from a contact whose
                    # touch-down was too slow to detect.
                    touchdown, liftoff = False, True
                    _warn_missed("touch-down", found, demo.t[start])
        else:
            base = free_level if free_level is not None else mean_after
            level_before = float(np.linalg.norm(mean_before - base))
            level_after = float(np.linalg.norm(mean_after - base))
            if free_level is not None and level_before <= threshold < \
                    level_after - level_before:
                # Already at the free-motion level: the last contact ended
                # with a lift-off too slow to detect; it is placed where the
                # force level last left the free-motion band, and this is a
                # touch-down.
                touchdown = True
                found.append(_inferred_liftoff(demo, level, free_level,
                                               threshold, contact_start,
                                               start))
            else:
                # The force must drop, and stay down: an impact's rebound
                # (the force dips, then the press builds up again) is not a
                # lift-off. With a known free-motion level the force must
                # come back within force_threshold of it; without one (the
                # recording started in contact) a drop below
                # liftoff_fraction of the contact's median level counts.
                held = slice(end + 1, min(n, end + 1 + 4 * window))
                level_held = float(np.linalg.norm(
                    level[held].mean(axis=0) - base)) if end + 1 < n \
                    else level_after
                low = max(level_after, level_held)
                if free_level is not None:
                    back = low < threshold
                else:
                    contact_level = float(np.median(np.linalg.norm(
                        level[contact_start:max(contact_start + 1, start)]
                        - base, axis=1)))
                    back = low < options.liftoff_fraction * contact_level
                liftoff = level_before - level_after > threshold and back
        if touchdown:
            index = demo.nearest_index(_transition_time(
                demo.t, timing, before, after, peak, start, peak,
                rising=True))
            found.append((index, "touchdown", mean_before,
                          float(demo.t[index])))
            in_contact, free_level = True, mean_before
            contact_start = end + 1
        elif liftoff:
            index = demo.nearest_index(_transition_time(
                demo.t, timing, after, before, peak, peak, min(end, n - 1),
                rising=False))
            found.append((index, "liftoff", mean_after,
                          float(demo.t[index])))
            in_contact, free_level = False, mean_after

    if in_contact and free_level is not None and found and \
            np.linalg.norm(level[-window:].mean(axis=0) - free_level) \
            < threshold:
        # The recording ends back at the free-motion level after a lift-off
        # too slow to detect.
        found.append(_inferred_liftoff(demo, level, free_level, threshold,
                                       contact_start, n))

    normals = [imposed] * len(found)
    if imposed is None and sig.source == "wrench":
        normals = _estimate_normals(demo, found)
    return tuple(ContactTransition(index=k, time=float(demo.t[k]), kind=kind,
                                   q=demo.q[k], normal=nrm)
                 for (k, kind, _, _), nrm in zip(found, normals))


def _inferred_liftoff(demo, level, free_level, threshold, start, stop):
    """A lift-off too slow for ``rate_threshold``: the last sample in
    [start, stop) whose force level is more than threshold/4 from the
    free-motion level, with a warning that it was inferred."""
    outside = np.flatnonzero(np.linalg.norm(
        level[start:stop] - free_level, axis=1) >= 0.25 * threshold)
    index = start + (int(outside[-1]) + 1 if outside.size else 0)
    index = min(index, demo.num_samples - 1)
    warnings.warn(
        f"detect_contacts: the lift-off at t = {demo.t[index]:.4f} s was too "
        "slow for rate_threshold; it is placed where the force returned to "
        "the free-motion level (check it, or set it with add_contact)",
        stacklevel=3)
    return (index, "liftoff", level[index], float(demo.t[index]))


def _warn_missed(kind, found, before_time):
    """Warns that a transition between the last found one and
    ``before_time`` (s) was not detected."""
    after = f"after t = {found[-1][3]:.4f} s " if found else ""
    warnings.warn(
        f"detect_contacts: a {kind} {after}before t = {before_time:.4f} s was "
        "not detected (the force changed too slowly for rate_threshold); "
        "add it with add_contact", stacklevel=3)


def _estimate_normals(demo, found):
    """Direction of the mean contact force over each contact phase: from a
    touch-down to its lift-off (or to the next transition / the end), or
    to an unpaired lift-off from the previous transition (or the start)."""
    force = demo.wrench[:, :3]
    normals = [None] * len(found)
    i = 0
    while i < len(found):
        k, kind, base = found[i][:3]
        if kind == "touchdown":
            paired = i + 1 < len(found) and found[i + 1][1] == "liftoff"
            stop = found[i + 1][0] if i + 1 < len(found) else \
                demo.num_samples - 1
            start, members = k, [i, i + 1] if paired else [i]
        else:
            start = found[i - 1][0] if i > 0 else 0
            stop, members = k, [i]
        mean = (force[start:stop + 1] - base).mean(axis=0)
        if np.linalg.norm(mean) > 1e-9:
            for m in members:
                normals[m] = unit_vector(mean, "normal", normalize=True)
        i = members[-1] + 1
    return normals


def add_contact(demo, time: float, kind: str, *, normal=None):
    """``demo`` with a ``kind`` transition added at the sample nearest to
    ``time`` (s) — the paper's remedy for a contact too soft to detect.
    ``normal`` (base frame) is optional."""
    if kind not in KINDS:
        raise ValueError(
            f"kind: must be 'touchdown' or 'liftoff', got {kind!r}")
    k = demo.nearest_index(time)
    contact = ContactTransition(index=k, time=float(demo.t[k]), kind=kind,
                                q=demo.q[k], normal=normal)
    return demo.with_contacts(demo.contacts + (contact,))


def remove_contact(demo, time_or_index, *, tolerance: float = 0.01):
    """``demo`` without one annotated contact.

    ``time_or_index``: an int is a position in ``demo.contacts`` (negative
    counts from the end); a float is a time (s), matching the contact
    nearest to it within ``tolerance`` (s); a ContactTransition matches
    itself.
    """
    contacts = list(demo.contacts)
    if not contacts:
        raise ValueError("demo: has no annotated contacts to remove")
    if isinstance(time_or_index, ContactTransition):
        matches = [i for i, c in enumerate(contacts) if c == time_or_index]
        if not matches:
            raise ValueError(
                f"time_or_index: {time_or_index!r} is not among the "
                "demonstration's contacts")
        position = matches[0]
    elif isinstance(time_or_index, numbers.Integral) and not isinstance(
            time_or_index, bool):
        position = int(time_or_index)
        if not -len(contacts) <= position < len(contacts):
            raise ValueError(
                f"time_or_index: contact {position} does not exist; the "
                f"demonstration has {len(contacts)} contacts (0.."
                f"{len(contacts) - 1})")
    elif isinstance(time_or_index, numbers.Real) and not isinstance(
            time_or_index, bool):
        times = np.array([c.time for c in contacts])
        position = int(np.argmin(np.abs(times - float(time_or_index))))
        if abs(times[position] - float(time_or_index)) > tolerance:
            raise ValueError(
                f"time_or_index: no contact within {tolerance} s of "
                f"{float(time_or_index)} s (contacts at "
                f"{', '.join(f'{x:.4g}' for x in times)} s)")
    else:
        raise ValueError(
            "time_or_index: expected a time (float, s), a position in "
            f"demo.contacts (int) or a ContactTransition, got "
            f"{time_or_index!r}")
    del contacts[position]
    return demo.with_contacts(contacts)

"""Contact transitions of a demonstration (paper §V-A): detection from peaks
in the rate of change of the wrench (or of the external joint torques when
no wrench was recorded), and manual annotation for contacts too soft to
detect.

Detection (:func:`detect_contacts`), with the settings of
:class:`ContactDetectionOptions`:

1. zero-phase low-pass of the force (``scipy.signal.butter`` + ``filtfilt``,
   padded by odd reflection over three time constants, so that the ends of
   the recording leave no filter transient);
2. rate ‖ḟ‖ of the filtered force (``numpy.gradient``);
3. peaks of the rate above the rate threshold (``scipy.signal.find_peaks``),
   each extended to where its rate falls to 10 % of its prominence
   (``scipy.signal.peak_widths``); peaks closer than ``min_separation`` form
   one event (an impact and its bounces);
4. pairing by the force level: from free motion, an event after which the
   force differs from the free-motion level by more than the level
   threshold is a touch-down; in contact, an event after which the force is
   back near the free-motion level is a lift-off. Events that change the
   force within a contact (or within free motion) are not transitions. When
   the force left or regained the free-motion level without a detectable
   event (a soft touch-down or a slow lift-off), a warning says where, so
   that it can be added with :func:`add_contact`, and the pairing goes on;
5. timing, on a wider-band (``timing_cutoff_hz``) zero-phase filtered
   force: the line through the force's passage from 10 % to 50 % of its
   change, extrapolated to the free-motion level — the start of the force
   rise (touch-down) and the end of its fall (lift-off), not the middle of
   a ramp; a step is timed ≈ 5 ms before (touch-down) or after (lift-off)
   its instant at 1 kHz, the filter's smear.

The result is a strict alternation in time (touchdown, liftoff, touchdown,
… at strictly increasing samples; it starts with a lift-off only when the
recording starts in contact).

**Defaults that follow the data.** Every setting left at ``None`` is set
from the sampling rate f_s (Nyquist f_N = f_s/2) and from the noise
measured in the recording (:meth:`ContactDetectionOptions.resolved`):

- ``cutoff_hz`` = min(20 Hz, 0.5·f_N); ``timing_cutoff_hz`` = min(50 Hz,
  0.8·f_N); ``velocity_cutoff_hz`` (the filter of q̇ before it is
  differentiated for the model-based estimate) = ``timing_cutoff_hz``, so
  that the timing of a transition sees the impact as sharply as the force;
- ``min_separation`` = max(0.05 s, 3 samples); ``level_window`` =
  max(0.05 s, 5 samples);
- rate threshold = max(floor, ``noise_factor`` × (median + 1.4826·MAD) of
  the rate), the floor being 5 N/s (wrench) or 1 N·m/s (joint torques) per
  Hz of ``cutoff_hz`` (100 N/s, 20 N·m/s at 1 kHz): a step's rate peak
  through the filter grows with the cutoff, so the smallest step that
  passes the floor is the same at every rate (2.3 N, 0.45 N·m); with
  noise the threshold follows the noise and the level test below decides;
- level threshold = max(2 N (wrench) or 5 N·m (joint torques), 5 σ_jump),
  σ_jump the standard deviation that the sensor noise gives the
  difference of two adjacent level windows, from the noise σ̂ = 1.4826·
  MAD(Δx)/√2 of each raw component (robust to steps and slow motion). The
  5 N·m of the joint torques is above the 3–4.5 N·m span that the FR3's
  own estimate shows over a whole free-motion recording (joint friction
  and model error), so that free motion is not taken for contact;
- joint torques only: a joint whose motion reverses or starts across an
  event changes its friction between its Coulomb levels, which no torque
  estimate tells from contact; its part of the change is left out of the
  touch-down test.

A number given explicitly is used as given (a cutoff at or above the
Nyquist frequency is an error naming it).

**Sources.** "auto" takes, in this order, a recorded wrench, the robot's
own external-torque estimate (``demo.tau_ext``: libfranka's
``tau_ext_hat_filtered``, franka_ros2's ``external_joint_torques``), or our
model-based estimate from the measured torques ``demo.tau``:
τ − (M q̈ + C q̇ − τ_g) from Drake's inverse dynamics of our FR3 model (N·m),
with q̇ low-passed at ``velocity_cutoff_hz`` before it is differentiated
(differentiating the measured q̇ unfiltered turns its noise into tens of
N·m).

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
# The rules of the defaults that follow the data (see the module docstring).
_CUTOFF_HZ, _CUTOFF_NYQUIST = 20.0, 0.5
_TIMING_CUTOFF_HZ, _TIMING_NYQUIST = 50.0, 0.8
_SEPARATION_S, _SEPARATION_SAMPLES = 0.05, 3
_WINDOW_S, _WINDOW_SAMPLES = 0.05, 5
_RATE_FLOOR_PER_HZ = {"wrench": 5.0, "external": 1.0, "torque": 1.0}
_LEVEL_SIGMAS = 5.0
_LEVEL_FLOOR = {"wrench": 2.0, "external": 5.0, "torque": 5.0}  # N, N·m
# rad/s: a joint slower than this stands (friction, see _contact_change).
_STANDING_SPEED = 0.01
# MAD → standard deviation of a normal distribution.
_MAD_TO_SIGMA = 1.4826
SOURCES = ("auto", "wrench", "external", "torque")


@dataclasses.dataclass(frozen=True)
class ContactDetectionOptions:
    """Settings of :func:`detect_contacts`. ``None`` means "follow the
    data": the value is set from the sampling rate and the measured noise
    (the rules are in the module docstring; :meth:`resolved` applies those
    that depend on the rate only, the thresholds are set per recording in
    :func:`detection_signals`).

    Attributes:
        source: "wrench", "external" (the robot's external-torque estimate
            ``demo.tau_ext``), "torque" (our estimate from the measured
            joint torques ``demo.tau``) or "auto" (the first of these that
            was recorded).
        initial_state: "free" (teaching starts in free motion, the usual
            case; the first level_window gives the free-motion level),
            "contact", or "auto" (the first event is a touch-down if
            the force magnitude rises across it — unreliable when the sensor
            has an offset comparable to the contact force).
        cutoff_hz: low-pass cutoff of the zero-phase Butterworth filter, Hz
            (None: min(20 Hz, half the Nyquist frequency)). At 1 kHz, 20 Hz
            keeps a stiff contact's force rise (a few ms) as a peak of
            ≈ 44·Δf N/s.
        filter_order: Butterworth order (doubled by filtfilt).
        timing_cutoff_hz: cutoff of the (wider-band) filter used to time a
            detected transition, Hz (None: min(50 Hz, 0.8 × Nyquist)).
        rate_threshold: minimum peak of ‖ḟ‖, N/s (None: from the cutoff and
            the noise of the rate). At 1 kHz, 100 N/s: a 2.3 N step or a
            5 N rise over 50 ms reaches it; a 5 N rise over 0.5 s (10 N/s,
            a soft contact) does not.
        force_threshold: minimum change of the force level across an event
            for a touch-down, and the level a lift-off must return within, N
            (None: 2 N, or 5 σ of the level noise when the sensor is
            noisier).
        torque_rate_threshold: as rate_threshold for the torque sources,
            N·m/s (None: from the cutoff and the noise).
        torque_threshold: as force_threshold for the torque sources, N·m
            (None: 5 N·m, or 5 σ of the level noise).
        torque_model: for the "torque" source, what is subtracted from the
            measured torques so that only the external torque (−Jᵀ F, for a
            wrench F on the TCP) remains: "inverse_dynamics" (M q̈ + C q̇ −
            τ_g of the FR3 model with our tool), "gravity" (−τ_g only) or
            "none" (the torques already are external torques). Model
            errors — on a real arm above all joint friction — and, in
            kinesthetic teaching, the operator's hand force show up as
            external torque too, so prefer the wrench (a sensor at the
            tool) when it is recorded.
        velocity_cutoff_hz: the low-pass of q̇ before it is differentiated
            for the "inverse_dynamics" model, Hz (None:
            ``timing_cutoff_hz``).
        min_separation: peaks closer than this are one event (an impact and
            its bounces), s (None: max(0.05 s, 3 samples)); a contact
            shorter than this is not detected.
        level_window: length of the windows before and after an event over
            which the force level is averaged, s (None: max(0.05 s, 5
            samples)).
        liftoff_fraction: in contact, an event after which the force level
            drops, and stays for 4·level_window, below this fraction of the
            contact's median level (or below the level threshold) is a
            lift-off (tolerates a sensor offset that drifted; an impact's
            rebound, where the force dips and the press builds up again, is
            not).
        noise_factor: the rate threshold is at least this many times the
            robust noise level of the rate (median + 1.4826·MAD).
    """

    source: str = "auto"
    initial_state: str = "free"
    cutoff_hz: float | None = None
    filter_order: int = 2
    timing_cutoff_hz: float | None = None
    rate_threshold: float | None = None
    force_threshold: float | None = None
    torque_rate_threshold: float | None = None
    torque_threshold: float | None = None
    torque_model: str = "inverse_dynamics"
    velocity_cutoff_hz: float | None = None
    min_separation: float | None = None
    level_window: float | None = None
    liftoff_fraction: float = 0.25
    noise_factor: float = 1.5

    def __post_init__(self):
        if self.source not in SOURCES:
            raise ValueError(
                f"source: must be one of {', '.join(map(repr, SOURCES))}, "
                f"got {self.source!r}")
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
                     "velocity_cutoff_hz", "min_separation", "level_window",
                     "noise_factor"):
            value = getattr(self, name)
            if value is None and name != "noise_factor":
                continue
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

    def resolved(self, rate_hz: float) -> "ContactDetectionOptions":
        """These options with every rate-dependent ``None`` (cutoffs,
        separation, level window) set for a recording sampled at ``rate_hz``
        Hz by the rules of the module docstring. The rate thresholds stay
        ``None`` when they follow the noise (set in
        :func:`detection_signals`)."""
        if not (isinstance(rate_hz, numbers.Real) and math.isfinite(rate_hz)
                and rate_hz > 0):
            raise ValueError(f"rate_hz: must be a sampling rate > 0 Hz, got "
                             f"{rate_hz!r}")
        nyquist = 0.5 * float(rate_hz)
        cutoff = self.cutoff_hz if self.cutoff_hz is not None else \
            min(_CUTOFF_HZ, _CUTOFF_NYQUIST * nyquist)
        timing = self.timing_cutoff_hz if self.timing_cutoff_hz is not None \
            else min(_TIMING_CUTOFF_HZ, _TIMING_NYQUIST * nyquist)
        return dataclasses.replace(
            self, cutoff_hz=cutoff, timing_cutoff_hz=timing,
            velocity_cutoff_hz=self.velocity_cutoff_hz
            if self.velocity_cutoff_hz is not None else timing,
            min_separation=self.min_separation
            if self.min_separation is not None else
            max(_SEPARATION_S, _SEPARATION_SAMPLES / rate_hz),
            level_window=self.level_window
            if self.level_window is not None else
            max(_WINDOW_S, _WINDOW_SAMPLES / rate_hz))


@dataclasses.dataclass(frozen=True, eq=False)
class DetectionSignals:
    """The signals :func:`detect_contacts` works on (for plots and tuning).

    Attributes:
        t: sample times (N,), s.
        raw: the unfiltered force (N, 3), N, or external torque (N, 7), N·m
            (the robot's estimate, or measured minus the torque_model's
            torques).
        level: filtered force (N, 3) in N, or torque (N, 7) in N·m.
        rate: ‖d level / dt‖ (N,), N/s or N·m/s.
        source: "wrench", "external" or "torque".
        rate_threshold: the peak threshold applied to ``rate``.
        level_threshold: the force (torque) threshold of the pairing.
        unit: "N" or "N·m".
        options: the options with every setting resolved (numbers, as
            used).
        noise: the robust noise σ̂ of each raw component (N or N·m).
        rate_noise: the robust noise level of the rate, median + 1.4826·MAD
            (N/s or N·m/s).
    """

    t: np.ndarray
    raw: np.ndarray
    level: np.ndarray
    rate: np.ndarray
    source: str
    rate_threshold: float
    level_threshold: float
    unit: str
    options: ContactDetectionOptions | None = None
    noise: np.ndarray | None = None
    rate_noise: float | None = None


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


def _edge_pad(rate_hz, cutoff_hz, n):
    """Samples of odd reflection padded at each end before filtfilt: three
    time constants of the filter, so that its start-up transient stays in
    the padding."""
    return int(min(n - 1, max(9, math.ceil(3.0 * rate_hz / cutoff_hz))))


def _filtered(raw, rate_hz, cutoff_hz, order, name, edges="pad"):
    return low_pass(raw, rate_hz, cutoff_hz, order, name=name,
                    padlen=_edge_pad(rate_hz, cutoff_hz, len(raw)),
                    edges=edges)


def _model_torques(demo, model: str, options=None) -> np.ndarray:
    """The torques the FR3 model (with our tool) needs for the recorded
    motion (N, 7), N·m: M(q)q̈ + C(q, q̇)q̇ − τ_g(q) (Drake's
    CalcInverseDynamics with the force elements: gravity, joint damping)
    for "inverse_dynamics", −τ_g(q) for "gravity". q̇ is ``demo.dq`` (or
    the derivative of q), low-passed at ``options.velocity_cutoff_hz``
    (resolved options) before q̈ is its derivative."""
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
    if options is not None:
        # Gustafsson's edges: odd reflection would pin the filtered q̇ to
        # the noisy first sample, and its derivative would start with a
        # spike of (noise / time constant) × M.
        v = _filtered(v, demo.rate_hz, options.velocity_cutoff_hz,
                      options.filter_order, "velocity_cutoff_hz",
                      edges="gust")
    vdot = np.gradient(v, demo.t, axis=0)
    forces = MultibodyForces(plant)
    for k in range(q.shape[0]):
        plant.SetPositions(context, q[k])
        plant.SetVelocities(context, v[k])
        forces.SetZero()
        plant.CalcForceElementsContribution(context, forces)
        out[k] = plant.CalcInverseDynamics(context, vdot[k], forces)
    return out


def robust_noise(raw) -> np.ndarray:
    """The white-noise standard deviation of each column of ``raw`` (N, m),
    estimated from its first differences: 1.4826·median|Δx − median Δx|/√2
    (a step or a slow motion moves few differences, so it barely enters)."""
    raw = np.asarray(raw, dtype=float)
    steps = np.diff(raw, axis=0)
    centred = steps - np.median(steps, axis=0)
    return _MAD_TO_SIGMA * np.median(np.abs(centred), axis=0) / math.sqrt(2)


def _jump_noise_gain(rate_hz, options, n):
    """Standard deviation of the difference of the level's means over two
    adjacent level windows, per unit of white noise on the raw signal
    (from the filter's impulse response: the functional is linear)."""
    window = max(1, int(round(options.level_window * rate_hz)))
    length = min(n, 4 * window + 2 * _edge_pad(rate_hz, options.cutoff_hz, n)
                 + 1)
    if length < 2 * window + 2:
        return 1.0
    # Response of the functional (mean after − mean before, windows either
    # side of the centre) to a unit impulse at each sample.
    centre = length // 2
    weights = np.zeros(length)
    weights[centre:centre + window] = 1.0 / window
    weights[centre - window:centre] = -1.0 / window
    # filtfilt is self-adjoint (a symmetric Toeplitz operator away from the
    # edges), so filtering the weights gives the functional's kernel.
    kernel = _filtered(weights, rate_hz, options.cutoff_hz,
                       options.filter_order, "cutoff_hz")
    return float(np.linalg.norm(kernel))


def detection_signals(demo, options: ContactDetectionOptions | None = None,
                      **overrides) -> DetectionSignals:
    """The filtered force (or external torque) and its rate for ``demo``,
    with the thresholds set (explicit ones as given, the others from the
    rate and the noise of this recording)."""
    options = _options(options, overrides).resolved(demo.rate_hz)
    source = options.source
    if source == "auto":
        source = "wrench" if demo.wrench is not None else \
            "external" if demo.tau_ext is not None else "torque"
    if source == "wrench":
        if demo.wrench is None:
            raise ValueError(
                "demo: has no wrench; detect from the external joint "
                "torques (source='external' or 'torque') or add contacts "
                "with add_contact")
        raw, unit = demo.wrench[:, :3], "N"
        rate_threshold, level_threshold = (options.rate_threshold,
                                           options.force_threshold)
    elif source == "external":
        if demo.tau_ext is None:
            raise ValueError(
                "demo: has no external joint torques (tau_ext, libfranka's "
                "tau_ext_hat_filtered); detect from the wrench or the "
                "measured torques (source='torque')")
        raw, unit = demo.tau_ext, "N·m"
        rate_threshold, level_threshold = (options.torque_rate_threshold,
                                           options.torque_threshold)
    else:
        if demo.tau is None:
            raise ValueError(
                "demo: has neither a wrench nor joint torques to detect "
                "contacts from; add them by hand with add_contact")
        raw, unit = demo.tau, "N·m"
        if options.torque_model != "none":
            raw = raw - _model_torques(demo, options.torque_model, options)
        rate_threshold, level_threshold = (options.torque_rate_threshold,
                                           options.torque_threshold)
    level = _filtered(raw, demo.rate_hz, options.cutoff_hz,
                      options.filter_order, "cutoff_hz")
    rate = np.linalg.norm(np.gradient(level, demo.t, axis=0), axis=1)
    median = float(np.median(rate))
    rate_noise = median + _MAD_TO_SIGMA * float(
        np.median(np.abs(rate - median)))
    noise = robust_noise(raw)
    if rate_threshold is None:
        floor = _RATE_FLOOR_PER_HZ[source] * options.cutoff_hz
        rate_threshold = max(floor, options.noise_factor * rate_noise)
    if level_threshold is None:
        jump = _LEVEL_SIGMAS * _jump_noise_gain(
            demo.rate_hz, options, demo.num_samples) * float(np.max(noise))
        level_threshold = max(_LEVEL_FLOOR[source], jump)
    resolved = dataclasses.replace(options, **(
        {"rate_threshold": rate_threshold, "force_threshold": level_threshold}
        if source == "wrench" else
        {"torque_rate_threshold": rate_threshold,
         "torque_threshold": level_threshold}), source=source)
    return DetectionSignals(t=demo.t, raw=raw, level=level, rate=rate,
                            source=source,
                            rate_threshold=float(rate_threshold),
                            level_threshold=float(level_threshold), unit=unit,
                            options=resolved, noise=noise,
                            rate_noise=rate_noise)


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
    options = sig.options if sig.options is not None else \
        options.resolved(rate_hz)
    separation = int(round(options.min_separation * rate_hz))
    window = max(1, int(round(options.level_window * rate_hz)))
    level, n = sig.level, demo.num_samples
    threshold = sig.level_threshold

    timing = _filtered(sig.raw, demo.rate_hz, options.timing_cutoff_hz,
                       options.filter_order, "timing_cutoff_hz")
    # Joint torques: the joint velocities, to tell joint friction from
    # contact (see _contact_change).
    velocity = None
    if sig.source != "wrench":
        velocity = demo.dq if demo.dq is not None else \
            np.gradient(demo.q, demo.t, axis=0)
        velocity = _filtered(velocity, rate_hz, options.cutoff_hz,
                             options.filter_order, "cutoff_hz", edges="gust")
    in_contact = {"free": False, "contact": True, "auto": None}[
        options.initial_state]
    found = _Alternation(n)  # (index, kind, free-motion level, time)
    found.started_in_contact = in_contact is True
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
        change = mean_after - mean_before
        if velocity is not None and in_contact is not True:
            change = _contact_change(change, velocity[before].mean(axis=0),
                                     velocity[after].mean(axis=0))
        jump = float(np.linalg.norm(change))
        if jump <= threshold:
            continue
        if in_contact is None:
            # "auto", first event: a rise in magnitude is a touch-down, a
            # fall means the recording started in contact.
            rising = np.linalg.norm(mean_after) > np.linalg.norm(mean_before)
            in_contact = not rising
            free_level = mean_before if rising else None
            found.started_in_contact = in_contact
        touchdown = liftoff = False
        if not in_contact:
            touchdown = True
            if free_level is not None:
                level_before = float(np.linalg.norm(mean_before - free_level))
                level_after = float(np.linalg.norm(mean_after - free_level))
                if level_before > threshold and level_after < threshold:
                    # Back to the free-motion level from a contact whose
                    # touch-down was too slow to detect: it is placed where
                    # the force level left the free-motion band, and this
                    # is the lift-off.
                    touchdown, liftoff = False, True
                    found.append(_inferred_touchdown(
                        demo, level, free_level, threshold,
                        found.last_index + 1, start))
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
            if found.append((index, "touchdown", mean_before,
                             float(demo.t[index]))):
                in_contact, free_level = True, mean_before
                contact_start = end + 1
        elif liftoff:
            index = demo.nearest_index(_transition_time(
                demo.t, timing, after, before, peak, peak, min(end, n - 1),
                rising=False))
            if found.append((index, "liftoff", mean_after,
                             float(demo.t[index]))):
                in_contact, free_level = False, mean_after

    if in_contact and free_level is not None and found and \
            np.linalg.norm(level[-window:].mean(axis=0) - free_level) \
            < threshold:
        # The recording ends back at the free-motion level after a lift-off
        # too slow to detect.
        found.append(_inferred_liftoff(demo, level, free_level, threshold,
                                       contact_start, n))

    found = found.items
    normals = [imposed] * len(found)
    if imposed is None and sig.source == "wrench":
        normals = _estimate_normals(demo, found)
    return tuple(ContactTransition(index=k, time=float(demo.t[k]), kind=kind,
                                   q=demo.q[k], normal=nrm)
                 for (k, kind, _, _), nrm in zip(found, normals))


def _contact_change(change, v_before, v_after):
    """The part of a joint-torque change (N·m, 7) that can be contact: a
    joint whose motion reverses or starts across the event (its velocity,
    rad/s, goes from one sign to the other, or from standing to moving)
    changes its friction from one Coulomb level to the other, which a
    torque sensor cannot tell from an external torque; its change is left
    out. (A joint that stops, as at a touch-down, keeps its change.)"""
    def direction(v):
        return np.where(np.abs(v) < _STANDING_SPEED, 0, np.sign(v))

    before, after = direction(v_before), direction(v_after)
    friction = (after != 0) & (after != before)
    return np.where(friction, 0.0, change)


class _Alternation:
    """The transitions found so far, kept a strict alternation in time:
    touchdown, liftoff, … (from a lift-off only when the recording started
    in contact) at strictly increasing sample indices. A transition timed
    at or before the previous one (two events whose timing windows
    overlap) is moved to the sample after it; one of the same kind as the
    previous one, or past the last sample, is not added."""

    def __init__(self, n: int):
        self.items: list = []
        self.n = n
        self.started_in_contact = False

    @property
    def last_index(self) -> int:
        return self.items[-1][0] if self.items else -1

    def __len__(self):
        return len(self.items)

    def __getitem__(self, i):
        return self.items[i]

    def append(self, item) -> bool:
        """Adds ``item`` = (index, kind, level, time); whether it was."""
        index, kind, level, time = item
        expected = ("liftoff" if self.started_in_contact else "touchdown") \
            if not self.items else \
            ("liftoff" if self.items[-1][1] == "touchdown" else "touchdown")
        if kind != expected:
            return False
        if index <= self.last_index:
            index = self.last_index + 1
            if index >= self.n:
                return False
            time = None
        self.items.append((index, kind, level, time))
        return True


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


def _inferred_touchdown(demo, level, free_level, threshold, start, stop):
    """A touch-down too slow for the rate threshold, before a detected
    lift-off at ``stop``: the first sample after the last one in
    [start, stop) whose force level is within threshold/4 of the
    free-motion level, with a warning that it was inferred."""
    start = max(0, min(start, stop - 1))
    inside = np.flatnonzero(np.linalg.norm(
        level[start:stop] - free_level, axis=1) < 0.25 * threshold)
    index = start + (int(inside[-1]) + 1 if inside.size else 0)
    index = min(index, max(start, stop - 1))
    warnings.warn(
        f"detect_contacts: a touch-down before t = {demo.t[stop]:.4f} s was "
        "not detected (the force changed too slowly for the rate "
        f"threshold); it is placed at t = {demo.t[index]:.4f} s, where the "
        "force left the free-motion level (check it, or set it with "
        "add_contact)", stacklevel=3)
    return (index, "touchdown", free_level, float(demo.t[index]))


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

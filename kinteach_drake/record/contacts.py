"""Contact transitions of a demonstration (paper §V-A): detection from the
level of the wrench (or of the external joint torques when no wrench was
recorded) against its free-motion level, timing on its rate peaks or by
least-squares ramps, and manual annotation for contacts too soft to
detect.

Signals (:func:`detection_signals`): the force (torque) x, its zero-phase
low-pass, the *level* L (``scipy.signal.butter`` + ``filtfilt``, padded by
odd reflection over three time constants so that the ends leave no
transient), and the rate ‖dL/dt‖ (``numpy.gradient``).

**The decision: a contact is where the level departs from the free
level** (:func:`detect_contacts`). With W the level window:

1. *departure*: the first window [t, t + W) whose mean level differs by
   more than the level threshold θ from the free level — the mean over a
   window W that ends a lag before t (so that a ramp up to a lag long is
   seen whole, while an offset that drifts with the posture is followed) —
   and keeps differing for at least W samples (joint torques: without the
   joints whose motion reverses or starts in between, whose friction
   changes between its Coulomb levels, which no torque estimate tells
   from contact). A departure whose level is one already seen in this
   stretch of free motion (a mean over a lag) or the last contact's free
   level, within θ/2, is not one: it is a force falling back after a
   press too weak to be detected;
2. *return*: the first window whose mean level is back within the exit
   level of the contact's free level — θ/2 (a hysteresis: a press near θ
   is not cut into pieces by its noise), or liftoff_fraction of the
   contact's median level if that is more (an offset that drifted while
   in contact) —, as is the mean over the next ``held`` samples (an
   impact's rebound, where the force dips and builds up again, is not a
   return), after a window beyond it (a departure seen early in a steep
   rise starts below a fraction of the median level). A new departure
   from near the free level before any return (a press after a return
   hidden by a drifted offset) ends the contact where the level last came
   within θ of the free level;
3. *rest* (beyond the paper; a noisy wrench recording whose level
   threshold follows the noise, :attr:`DetectionSignals.rest_sigmas`):
   in the free motion between the contacts found so far, every stretch
   where the arm stands — every joint within 0.02 rad, where the
   estimate's offset, which follows the posture, cannot move — is scanned
   for a press: the samples [i, j) (at least max(0.25 s, W) long, at least
   W from either end of the stretch) whose mean force differs most from
   the mean over the rest of the stretch, in σ of that difference (the
   largest component's σ̂ over √(samples) of each mean; a stretch of more
   than 120 samples is scanned in blocks of ⌈samples/120⌉, so that the
   shortest press is at least a block). A press is taken when that is at
   least 5.5 σ (on white noise, fewer than 1e-3 false presses per stretch
   of up to 120 samples: in 2000–3000 simulated stretches, 0 above 5.5 σ
   at 15–60 samples and 0.03–0.07 % at 120, against 0.1–1.5 % above
   5 σ) and it differs
   from the mean on each side of it by at least 3 σ of that difference (a
   step that stays until the arm moves, a load taken, is no press; the
   parts either side are still scanned); an interval inside it back
   within half the change of the free level at the same threshold (a
   release) splits it into two presses, and the scan is repeated either
   side of it. Both means cover many more samples than
   the level windows, so a press held at rest is found well below θ (at
   20 Hz in 1.3 N noise, a 3 N press held 0.8 s against θ ≈ 4 N). It is
   timed by the least-squares ramps (below) from the start of its part of
   the stretch (after any press before it) to its middle and from there
   to the part's end (the free level does not drift while the arm stands,
   so each fit takes its levels over the whole part). A weak press made
   while the arm moves is not found this way.

The result is a strict alternation in time (touchdown, liftoff, … at
strictly increasing samples; it starts with a lift-off only when the
recording starts in contact, whose lift-off is the first rate event
across which the level drops by more than θ and stays below
liftoff_fraction of the contact's median level).

**The timing** depends on the noise. On a clean recording (the noise
band 3·‖σ_L‖ — σ_L the noise of one sample of L in each component — is
within θ/4):

- a transition with a rate event (a peak of the rate above the rate
  threshold, extended to where the rate falls to 10 % of its prominence or
  to the rate's noise level; peaks closer than ``min_separation`` are one
  event) near it is timed on a wider-band (``timing_cutoff_hz``)
  zero-phase filtered force: the line through its passage from 10 % to
  50 % of its change, extrapolated to the free level — the start of the
  force rise (touch-down) and the end of its fall (lift-off); a step comes
  out ≈ 1.5–5 ms before (after) its instant at 1 kHz, the filter's smear;
- one without (a ramp slower than the rate threshold) is placed where the
  level leaves (regains) the band θ/4 around the free level, with a
  warning, so that it can be checked or set with :func:`add_contact`.

On a noisy recording (the noise band is wider than θ/4: the band and the
10 % point of a change near θ are inside the noise) every transition is
timed by the least-squares fit of a straight ramp between two levels to
the raw samples projected on the change (corners at samples, fitted again
with the levels taken over one ramp length on either side, since a press
varies while it is held and the free level drifts): its first sample
(touch-down) or its last (lift-off). A straight ramp, a step or a kink is
timed exactly (within the noise); a smooth onset is not — a minimum-jerk
ramp of duration T (a human's push) comes out 0.19·T late at a
touch-down and 0.19·T early at a lift-off, since nothing in noisy
samples tells where a smooth foot begins.

**Settings that follow the data.** Every setting left at ``None`` is set
from the sampling rate f_s (Nyquist f_N = f_s/2) and from the noise
measured in the recording (:meth:`ContactDetectionOptions.resolved`, and
:func:`detection_signals` for the thresholds):

- ``cutoff_hz`` = min(20 Hz, 0.5·f_N); ``timing_cutoff_hz`` = min(50 Hz,
  0.8·f_N); ``velocity_cutoff_hz`` (the filter of q̇ before it is
  differentiated for the model-based estimate) = ``timing_cutoff_hz``;
- ``min_separation`` = max(0.05 s, 3 samples); ``level_window`` W =
  max(0.05 s, 5 samples); the lag = max(0.5 s, 2 / ``cutoff_hz``, W); the
  held time = max(0.2 s, W);
- the noise σ̂ of each raw component = 1.4826·MAD(Δx)/√2 (robust to steps
  and slow motion), σ_L = σ̂·‖h‖ (h: the filter's impulse response);
- level threshold θ = max(2 N (wrench) or 5 N·m (joint torques),
  5 σ_jump), σ_jump the standard deviation that the noise σ̂ gives the
  difference of two level windows' means (through the filter). The
  5 N·m of the joint torques is above the 3–4.5 N·m span that the FR3's
  own estimate shows over a whole free-motion recording (joint friction
  and model error), so that free motion is not taken for contact;
- rate threshold (clean recordings) = max(floor, ``noise_factor`` ×
  (median + 1.4826·MAD) of the rate), the floor being 5 N/s (wrench) or
  1 N·m/s (joint torques) per Hz of ``cutoff_hz`` (100 N/s, 20 N·m/s at
  1 kHz): a step's rate peak through the filter grows with the cutoff, so
  the smallest step that passes the floor is the same at every rate
  (2.3 N, 0.45 N·m); the MAD term is the noise of the rate of the
  filtered signal, which grows with the cutoff as ``cutoff_hz``^1.5 for
  white noise;
- the band and the choice of timing: max(θ/4, 3·‖σ_L‖), ramps when
  3·‖σ_L‖ > θ/4.

A number given explicitly is used as given (a cutoff at or above the
Nyquist frequency is an error naming it).

**Sources.** "auto" takes, in this order, a recorded wrench, the robot's
own external-torque estimate (``demo.tau_ext``: libfranka's
``tau_ext_hat_filtered``, franka_ros2's ``external_joint_torques``), or our
model-based estimate from the measured torques ``demo.tau``:
τ − (M q̈ + C q̇ − τ_g) from ``robot.inverse_dynamics`` of our FR3 model
(N·m), with q̇ low-passed at ``velocity_cutoff_hz`` before it is
differentiated (differentiating the measured q̇ unfiltered turns its
noise into tens of N·m).

Only changes of the force relative to the free-motion level enter, so an
offset in the sensor or a different sign convention of the wrench does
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
# The free level of the departure test: the mean over a level window that
# ends this long before the tested sample (or this many periods of the
# cutoff, if longer).
_LAG_S, _LAG_CUTOFF_PERIODS = 0.5, 2.0
# The band around the free level where a slow transition is placed: this
# fraction of the level threshold, or this many times the RMS of the noise
# of ‖level − free level‖ if wider.
_BAND_FRACTION, _BAND_SIGMAS = 0.25, 3.0
# A contact ends when the level comes back within this fraction of the
# level threshold of the free level, held for this long (s; at least one
# level window): longer than an impact's rebound.
_EXIT_FRACTION, _HELD_S = 0.5, 0.2
# The rest test (noisy wrench recordings, see the module docstring): a
# stretch where every joint stays within this range of positions stands
# (rad; an offset that follows the posture by a few N/rad moves by less
# than 0.1 N over it), a press at rest is this many σ of the difference
# of its mean from the free level's, and a stretch is tested in at most
# this many blocks of samples (the scan's false alarms on white noise stay
# below 1e-3 per stretch up to that length).
_REST_RANGE, _REST_SIGMAS, _REST_BLOCKS = 0.02, 5.5, 120
# A press at rest lasts at least this long (s; or a level window), as does
# the free level on either side of it (a level window).
_REST_PRESS_S = 0.25
# ... and differs from the mean on each side of it by this many σ of that
# difference (a step, the same level on one side: noise alone takes a 3-D
# normal beyond 3 σ in 3 % of cases, and the step must pass the 5.5 σ
# too).
_REST_SIDE_SIGMAS = 3.0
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
        rate_threshold: minimum peak of ‖ḟ‖ of a rate event, N/s (None:
            from the cutoff and the noise of the rate). Rate events time
            the transitions of a clean recording. At 1 kHz, 100 N/s: a
            2.3 N step or a 5 N rise over 50 ms reaches it; a 5 N rise over
            0.5 s (10 N/s, a soft contact) does not, and is placed by the
            level instead (with a warning).
        force_threshold: the level threshold θ, N: a contact starts where
            the force level departs from the free-motion level by more than
            θ and ends where it is back within θ/2 (None: 2 N, or 5 σ of
            the noise of a level change when the sensor is noisier).
        torque_rate_threshold: as rate_threshold for the torque sources,
            N·m/s (None: from the cutoff and the noise).
        torque_threshold: as force_threshold for the torque sources, N·m
            (None: 5 N·m, or 5 σ of the noise of a level change).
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
        min_separation: rate peaks closer than this are one event (an
            impact and its bounces), s (None: max(0.05 s, 3 samples)); a
            departure lasting less than this or level_window is not a
            contact.
        level_window: the windows over which the level is averaged (a
            departure, a return, the levels either side of a rate event),
            s (None: max(0.05 s, 5 samples)).
        liftoff_fraction: a contact ends where the level is back within
            this fraction of its median level of the free-motion level, if
            that is more than half the level threshold (an offset that
            drifted while in contact); a recording that starts in contact
            ends its first contact with a rate event after which the level
            drops, and stays for the held time, below this fraction of the
            contact's median level.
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
        rate_threshold: the threshold of a rate event (peak of ``rate``).
        level_threshold: the threshold of a departure from the free level
            (θ; a contact ends within θ/2 of it).
        unit: "N" or "N·m".
        options: the options with every setting resolved (numbers, as
            used).
        noise: the robust noise σ̂ of each raw component (N or N·m).
        rate_noise: the robust noise level of the rate, median + 1.4826·MAD
            (N/s or N·m/s).
        level_noise: the noise σ̂·‖h‖ of each component of one sample of
            ``level`` (h: the filter's impulse response).
        band: the band around the free level where a slow transition is
            placed on a clean recording: max(θ/4, 3·‖level_noise‖).
        timing: how transitions are timed: "ramp" (least-squares ramps
            through the raw samples: the noise, 3·‖level_noise‖, is wider
            than θ/4) or "rate" (on the rate events, else the band).
        rest_sigmas: the rest test's threshold, in σ of the difference of
            a press's mean force from the free level's (None: no rest
            test — it runs on a noisy wrench recording whose level
            threshold follows the noise).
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
    level_noise: np.ndarray | None = None
    band: float | None = None
    timing: str | None = None
    rest_sigmas: float | None = None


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
    motion (N, 7), N·m: ``robot.inverse_dynamics`` — M(q)q̈ + C(q, q̇)q̇ −
    τ_g(q) with the model's joint damping — for "inverse_dynamics", −τ_g(q)
    (the same at rest) for "gravity". q̇ is ``demo.dq`` (or the derivative
    of q), low-passed at ``options.velocity_cutoff_hz`` (resolved options)
    before q̈ is its derivative."""
    from kinteach_drake.robot import inverse_dynamics

    q = demo.q
    if model == "gravity":
        rest = np.zeros_like(q)
        return inverse_dynamics(q, rest, rest)
    v = demo.dq if demo.dq is not None else np.gradient(q, demo.t, axis=0)
    if options is not None:
        # Gustafsson's edges: odd reflection would pin the filtered q̇ to
        # the noisy first sample, and its derivative would start with a
        # spike of (noise / time constant) × M.
        v = _filtered(v, demo.rate_hz, options.velocity_cutoff_hz,
                      options.filter_order, "velocity_cutoff_hz",
                      edges="gust")
    return inverse_dynamics(q, v, np.gradient(v, demo.t, axis=0))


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


def _level_noise_gain(rate_hz, options, n):
    """Standard deviation of one sample of the level per unit of white
    noise on the raw signal: the norm of the filter's response to a unit
    impulse (filtfilt is self-adjoint away from the edges)."""
    length = min(n, 4 * _edge_pad(rate_hz, options.cutoff_hz, n) + 1)
    if length < 3:
        return 1.0
    impulse = np.zeros(length)
    impulse[length // 2] = 1.0
    return float(np.linalg.norm(_filtered(impulse, rate_hz,
                                          options.cutoff_hz,
                                          options.filter_order,
                                          "cutoff_hz")))


def _lag_s(options):
    """How long before a tested sample its free level's window ends, s."""
    return max(_LAG_S, _LAG_CUTOFF_PERIODS / options.cutoff_hz)


def _band(level_threshold, level_noise):
    """(the band around the free level where a slow transition is placed,
    whether the noise sets it)."""
    quarter = _BAND_FRACTION * level_threshold
    if level_noise is None:
        return quarter, False
    noise = _BAND_SIGMAS * float(np.linalg.norm(level_noise))
    return max(quarter, noise), noise > quarter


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
    level_noise = noise * _level_noise_gain(demo.rate_hz, options,
                                            demo.num_samples)
    if rate_threshold is None:
        floor = _RATE_FLOOR_PER_HZ[source] * options.cutoff_hz
        rate_threshold = max(floor, options.noise_factor * rate_noise)
    follows_noise = False
    if level_threshold is None:
        jump = _LEVEL_SIGMAS * _jump_noise_gain(
            demo.rate_hz, options, demo.num_samples) * float(np.max(noise))
        level_threshold = max(_LEVEL_FLOOR[source], jump)
        follows_noise = jump > _LEVEL_FLOOR[source]
    resolved = dataclasses.replace(options, **(
        {"rate_threshold": rate_threshold, "force_threshold": level_threshold}
        if source == "wrench" else
        {"torque_rate_threshold": rate_threshold,
         "torque_threshold": level_threshold}), source=source)
    band, noisy = _band(float(level_threshold), level_noise)
    return DetectionSignals(t=demo.t, raw=raw, level=level, rate=rate,
                            source=source,
                            rate_threshold=float(rate_threshold),
                            level_threshold=float(level_threshold), unit=unit,
                            options=resolved, noise=noise,
                            rate_noise=rate_noise, level_noise=level_noise,
                            band=band, timing="ramp" if noisy else "rate",
                            rest_sigmas=_REST_SIGMAS if noisy and
                            follows_noise and source == "wrench" else None)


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


def _events(rate: np.ndarray, threshold: float, separation: int,
            noise_level: float = 0.0):
    """[(start, peak, end)] sample indices of the transients of ``rate``:
    each peak above ``threshold`` extends on either side to where its rate
    falls to 10 % of its prominence or to ``noise_level``, whichever is
    higher (so that the noise between a rise and a fall does not join
    them)."""
    peaks, properties = signal.find_peaks(rate, height=threshold,
                                          distance=max(1, separation),
                                          prominence=0)
    if peaks.size == 0:
        return []
    _, _, left, right = signal.peak_widths(
        rate, peaks, rel_height=_TRANSIENT_REL_HEIGHT,
        prominence_data=(properties["prominences"],
                         properties["left_bases"],
                         properties["right_bases"]))
    prominences = properties["prominences"]
    floor = rate[peaks] - _TRANSIENT_REL_HEIGHT * prominences
    noisy = np.flatnonzero(noise_level > floor)
    if noisy.size:
        # Extents at the noise level instead: the fraction of each peak's
        # prominence above it (scipy.signal.peak_widths, one per peak).
        for i in noisy:
            relative = (rate[peaks[i]] - noise_level) / prominences[i]
            _, _, lo, hi = signal.peak_widths(
                rate, peaks[i:i + 1], rel_height=max(0.0, relative),
                prominence_data=(prominences[i:i + 1],
                                 properties["left_bases"][i:i + 1],
                                 properties["right_bases"][i:i + 1]))
            left[i], right[i] = lo[0], hi[0]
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
    found = _Segmentation(demo, sig).run()
    normals = [imposed] * len(found)
    if imposed is None and sig.source == "wrench":
        normals = _estimate_normals(demo, found)
    return tuple(ContactTransition(index=k, time=float(demo.t[k]), kind=kind,
                                   q=demo.q[k], normal=nrm)
                 for (k, kind, _, _), nrm in zip(found, normals))


class _Segmentation:
    """The decision and the timing of :func:`detect_contacts` (the rules
    are in the module docstring): contacts are stretches where the level
    departs from the free level (:meth:`_contacts`), then each transition
    is timed (:meth:`_time_contact`)."""

    def __init__(self, demo, sig):
        self.demo, self.sig = demo, sig
        rate_hz = demo.rate_hz
        options = sig.options if sig.options is not None else \
            ContactDetectionOptions().resolved(rate_hz)
        self.options = options
        self.n = n = demo.num_samples
        self.level = sig.level
        self.threshold = sig.level_threshold
        self.exit_level = _EXIT_FRACTION * self.threshold
        self.separation = max(1, int(round(options.min_separation * rate_hz)))
        self.window = window = max(1, int(round(options.level_window
                                                * rate_hz)))
        self.lag = max(window, int(round(_lag_s(options) * rate_hz)))
        # The shortest press of the rest test, samples.
        self.rest_press = max(window, int(round(_REST_PRESS_S * rate_hz)))
        self.held = max(window, int(round(_HELD_S * rate_hz)))
        if sig.band is not None and sig.timing is not None:
            self.band, self.noise_limited = sig.band, sig.timing == "ramp"
        else:
            self.band, self.noise_limited = _band(sig.level_threshold,
                                                  sig.level_noise)
        self.sums = _cumulative(self.level)
        # Joint torques: the joint velocities, to tell joint friction from
        # contact (see _contact_change).
        self.velocity = self.velocity_sums = None
        if sig.source != "wrench":
            velocity = demo.dq if demo.dq is not None else \
                np.gradient(demo.q, demo.t, axis=0)
            self.velocity = _filtered(velocity, rate_hz, options.cutoff_hz,
                                      options.filter_order, "cutoff_hz",
                                      edges="gust")
            self.velocity_sums = _cumulative(self.velocity)
        # The rate events (clean recordings: they time sharp transitions).
        self.events = _events(sig.rate, sig.rate_threshold, self.separation,
                              sig.rate_noise or 0.0)
        self.peaks = np.array([e[1] for e in self.events], dtype=int)
        self.timing = None if self.noise_limited else _filtered(
            sig.raw, rate_hz, options.timing_cutoff_hz, options.filter_order,
            "timing_cutoff_hz")
        self.found = _Alternation(n)

    def run(self):
        """The transitions: [(index, kind, free level, time)]."""
        initial = self.options.initial_state
        k = 0
        if initial == "auto":
            initial = self._auto()
        if initial == "contact":
            self.found.started_in_contact = True
            k = self._liftoff_without_free_level()
            if k is None:
                return self.found.items
        self.free_from = None  # the last free motion's start (_contacts)
        contacts = self._contacts(k)
        if self.sig.rest_sigmas is not None:
            contacts = self._with_rest_presses(contacts)
        for i, contact in enumerate(contacts):
            following = contacts[i + 1] if i + 1 < len(contacts) else None
            if not self._time_contact(contact, following):
                break
        return self.found.items

    # -- means over windows ---------------------------------------------------

    def _mean(self, sums, start):
        """Means over the level windows [start, start + window) (start: an
        int or an array)."""
        return (sums[start + self.window] - sums[start]) / self.window

    def _means(self, sums, start, length):
        """Means over [s, s + length) for the samples ``start`` (array),
        shorter at the end of the recording."""
        stop = np.minimum(start + length, self.n)
        return (sums[stop] - sums[start]) / (stop - start)[:, None]

    # -- the decision ---------------------------------------------------------

    def _contacts(self, k):
        """The contacts from sample k in free motion: dicts of the
        departure ``t_d`` (the first sample of the first window past the
        threshold), the start ``ref`` of the free level's window, the free
        level ``free``, the return ``t_r`` (None: in contact to the end) and
        the first sample ``k`` of the free motion before it, with, on a
        clean recording, the rate event it starts on (``event``)."""
        contacts, known = [], ()
        while True:
            departure = self._departure(k, known)
            if departure is None:
                self.free_from = k
                break
            t_d, ref = departure
            free, event = self._mean(self.sums, ref), None
            if not self.noise_limited:
                event = self._anchor_touchdown(k, t_d)
                if event is not None:
                    free = self._change(event, True)[0]
            back = self._return(t_d, free)
            contacts.append(dict(k=k, t_d=t_d, ref=ref, free=free,
                                 event=event,
                                 t_r=None if back is None else back[0]))
            if back is None:
                break
            t_r, seen = back
            k = self._settled(t_r, free) if seen else t_r
            known = (free,)
        return contacts

    def _departure(self, k, known=()):
        """The first window [t, t + window), t ≥ k + window, whose mean
        level is more than the threshold from the free level — the mean
        over a level window that ends ``lag`` before t (not before k) —, as
        are the next windows' for at least a level window (joint torques:
        without the joints whose friction changed since); not when the
        level of that run farthest from its free level is one already seen
        in this stretch of free motion (a mean over a lag) or one of the
        ``known`` free levels (the last contact's), within the exit level:
        a force falling back to the free level after a press too weak to
        be detected is not a departure. (t, start of its reference window),
        or None."""
        n, window = self.n, self.window
        if k + 2 * window > n:
            return None
        t = np.arange(k + window, n - window + 1)
        ref = np.maximum(k, t - self.lag - window)
        now = self._means(self.sums, t, window)
        deviation = now - self._mean(self.sums, ref)
        if self.velocity is not None:
            deviation = _contact_change(
                deviation, self._mean(self.velocity_sums, ref),
                self._means(self.velocity_sums, t, window))
        above = np.linalg.norm(deviation, axis=1) > self.threshold
        edges = np.diff(np.concatenate([[0], above.astype(np.int8), [0]]))
        for run, end in zip(np.flatnonzero(edges == 1),
                            np.flatnonzero(edges == -1)):
            if end - run < max(self.separation, window):
                continue
            first = self._mean(self.sums, int(ref[run]))
            far = now[run + int(np.argmax(np.linalg.norm(
                now[run:end] - first, axis=1)))]
            starts = np.arange(k, int(ref[run]) - self.lag + 1, window)
            seen = np.concatenate([
                (self.sums[starts + self.lag] - self.sums[starts]) / self.lag,
                np.reshape(known, (-1, self.level.shape[1]))])
            if seen.size and np.min(np.linalg.norm(seen - far, axis=1)) < \
                    self.exit_level:
                continue
            return int(t[run]), int(ref[run])
        return None

    def _return(self, start, free):
        """The end of a contact that began at ``start`` from the free level
        ``free``: (first sample back in free motion, whether the return was
        seen), or None (in contact to the end).

        The return is the first window, after one beyond it, whose mean
        level is within the exit level of ``free`` — half the threshold,
        or liftoff_fraction of the contact's median level over its first
        lag if that is more (an offset that drifted while in contact) —,
        as is the mean over the
        ``held`` samples from it (an impact's rebound, where the force dips
        and builds up again, is not a return). When, before that, the level
        departs by more than the threshold from a level window a lag
        earlier that was within the threshold of ``free`` (a new press from
        near the free level), the contact ended where the level last came
        within the threshold of ``free`` (a return not seen)."""
        n, window = self.n, self.window
        if start + 1 >= n:
            return None
        s = np.arange(start + 1, n)
        means = self._means(self.sums, s, window)
        distance = np.linalg.norm(means - free, axis=1)
        exit_level = max(self.exit_level, self.options.liftoff_fraction *
                         float(np.median(distance[:self.lag + 1])))
        held = self._means(self.sums, s, self.held)
        back = np.flatnonzero((distance < exit_level) & (
            np.linalg.norm(held - free, axis=1) < exit_level))
        # Not before the level has once been beyond the exit level (a
        # departure seen early on a steep rise starts below a fraction of
        # the contact's median level).
        rose = np.flatnonzero(distance >= exit_level)
        back = back[back > (int(rose[0]) if rose.size else -1)]
        returned = start + 1 + int(back[0]) if back.size else None
        stop = n - window + 1 if returned is None else returned
        if stop > start + 1 + window + self.lag:
            near = distance < self.threshold
            t = np.arange(start + 1 + window + self.lag, stop)
            ref = t - self.lag - window
            reference = self._mean(self.sums, ref)
            now = means[t - start - 1]
            new = (np.linalg.norm(now - reference, axis=1) > self.threshold) \
                & near[ref - start - 1] & near[ref + window - start - 2] \
                & (np.linalg.norm(now - free, axis=1)
                   > np.linalg.norm(reference - free, axis=1))
            runs = _runs(new, self.separation, reach_end=False)
            if runs.size:
                end = int(ref[runs[0]]) + window - start - 2
                away = np.flatnonzero(~near[:end + 1])
                return start + 1 + (int(away[-1]) + 1 if away.size else 0), \
                    False
        return None if returned is None else (returned, True)

    def _settled(self, t_r, free):
        """Where free motion resumes after a return at ``t_r`` (which may be
        seen early in a fall, when the exit level is a fraction of a strong
        contact's level): the window within a lag from t_r whose level is
        nearest ``free`` — after the fall, before any next press."""
        n, window = self.n, self.window
        s = np.arange(t_r, max(t_r + 1, min(n - window + 1,
                                            t_r + self.lag + 1)))
        distance = np.linalg.norm(self._means(self.sums, s, window) - free,
                                  axis=1)
        return int(s[int(np.argmin(distance))])

    # -- presses at rest (noisy wrench recordings) ---------------------------

    def _with_rest_presses(self, contacts):
        """``contacts`` with the presses that the rest test finds in the
        free motion between them (see the module docstring), in time
        order."""
        window = self.window
        gaps = [(c["k"], c["ref"] + window) for c in contacts]
        if self.free_from is not None:
            gaps.append((self.free_from, self.n))
        shortest = self.rest_press + 2 * window
        found = []
        for start, stop in gaps:
            for a, b in _rest_stretches(self.demo.q, start, stop, shortest):
                found += self._rest_contacts(a, b)
        return sorted(contacts + found, key=lambda c: c["t_d"])

    def _rest_contacts(self, a, b):
        """The presses in the standing stretch [a, b) as contacts to time:
        each with the free level (the mean force over the stretch outside
        its presses) and the part of the stretch between its neighbours,
        where it is timed (``rest``)."""
        presses = self._rest_presses(a, b)
        if not presses:
            return []
        raw = self.sig.raw
        outside = np.ones(b - a, dtype=bool)
        for i, j in presses:
            outside[i - a:j - a] = False
        free = raw[a:b][outside].mean(axis=0)
        contacts = []
        for k, (i, j) in enumerate(presses):
            lo = presses[k - 1][1] if k else a
            hi = presses[k + 1][0] if k + 1 < len(presses) else b
            contacts.append(dict(t_d=i, t_r=j, ref=lo, free=free,
                                 rest=(lo, hi, raw[i:j].mean(axis=0))))
        return contacts

    def _rest_presses(self, a, b):
        """The presses [i, j) (samples, in time order) in the standing
        stretch [a, b): the interval of _rest_best when it is at least the
        rest threshold and it differs from the mean on each side of it by
        at least _REST_SIDE_SIGMAS σ of that difference (else a step, no
        press), split where it returns to the free level inside
        (_rest_split); then the parts either side of it are scanned
        again."""
        best = self._rest_best(a, b)
        if best is None or best["z"] < self.sig.rest_sigmas:
            return []
        i, j, change = best["i"], best["j"], best["press"] - best["free"]
        inside = []
        if best["sides"] >= _REST_SIDE_SIGMAS:
            inside = self._rest_split(i, j, best["free"], change)
        return self._rest_presses(a, i) + inside + self._rest_presses(j, b)

    def _rest_split(self, i, j, free, change):
        """The press [i, j) as the presses it holds: split where an
        interval inside it (_rest_best over [i, j)) is back within half
        the change of the free level at the rest threshold (a release
        between two presses at one posture), each part split again."""
        best = self._rest_best(i, j)
        if best is None or best["z"] < self.sig.rest_sigmas or \
                np.linalg.norm(best["press"] - free) > \
                0.5 * np.linalg.norm(change):
            return [(i, j)]
        return self._rest_split(i, best["i"], free, change) + \
            self._rest_split(best["j"], j, free, change)

    def _rest_best(self, a, b):
        """The interval [i, j) of [a, b) (at least the shortest press at
        rest, at least a level window from either end) whose mean force
        differs most from the mean over the rest of [a, b), in σ of that
        difference (σ: the largest component's noise σ̂ over √samples of
        each mean; more than _REST_BLOCKS samples are scanned in blocks of
        ⌈(b − a)/_REST_BLOCKS⌉): {"z", "i", "j", the mean forces "press"
        and "free" (N), and "sides": the smaller of the press's differences
        from the mean before it and after it, in σ of each}, or None when
        [a, b) is too short."""
        window = self.window
        block = max(1, -(-(b - a) // _REST_BLOCKS))
        m = (b - a) // block
        side, inner = -(-window // block), -(-self.rest_press // block)
        if m < inner + 2 * side:
            return None
        blocks = self.sig.raw[a:a + m * block].reshape(m, block, -1).mean(
            axis=1)
        sums = _cumulative(blocks)
        i, j = np.meshgrid(np.arange(side, m - inner - side + 1),
                           np.arange(side + inner, m - side + 1),
                           indexing="ij")
        keep = j - i >= inner
        i, j = i[keep], j[keep]
        inside, total = sums[j] - sums[i], sums[m]
        press = inside / (j - i)[:, None]
        free = (total - inside) / (m - j + i)[:, None]
        noise = float(np.max(self.sig.noise))

        def z_of(difference, blocks_1, blocks_2):
            """A difference of two means (N) over these many blocks, in σ
            of that difference."""
            sigma = noise * np.sqrt((1.0 / blocks_1 + 1.0 / blocks_2) / block)
            return np.linalg.norm(difference, axis=-1) / np.maximum(sigma,
                                                                    1e-300)

        z = z_of(press - free, j - i, m - j + i)
        k = int(np.argmax(z))
        i, j = int(i[k]), int(j[k])
        before, after = sums[i] / i, (total - sums[j]) / (m - j)
        sides = min(z_of(press[k] - before, j - i, i),
                    z_of(press[k] - after, j - i, m - j))
        return dict(z=float(z[k]), i=a + i * block, j=a + j * block,
                    press=press[k], free=free[k], sides=float(sides))

    # -- a recording that starts in contact: its rate events decide ----------

    def _auto(self):
        """"auto": the first event across which the level changes by more
        than the threshold is a touch-down if the force magnitude rises
        across it, else the recording started in contact."""
        for event in self.events:
            mean_before, mean_after, change = self._change(event, True)
            if np.linalg.norm(change) > self.threshold:
                rising = np.linalg.norm(mean_after) > \
                    np.linalg.norm(mean_before)
                return "free" if rising else "contact"
        return "free"

    def _liftoff_without_free_level(self):
        """Started in contact, no free level known: the first event after
        which the level drops by more than the threshold and stays below
        liftoff_fraction of the contact's median level (relative to the
        level after it), timed on the event; the next sample in free
        motion, or None (in contact throughout)."""
        level, n = self.level, self.n
        for event in self.events:
            start, _, end = event
            mean_before, base, _ = self._change(event, False)
            level_before = float(np.linalg.norm(mean_before - base))
            held = slice(end + 1, min(n, end + 1 + self.held))
            low = float(np.linalg.norm(level[held].mean(axis=0) - base)) \
                if end + 1 < n else 0.0
            contact_level = float(np.median(np.linalg.norm(
                level[0:max(1, start)] - base, axis=1)))
            if level_before > self.threshold and \
                    low < self.options.liftoff_fraction * contact_level:
                index = self._line_time(event, rising=False)
                if self.found.append((index, "liftoff", base,
                                      float(self.demo.t[index]))):
                    return max(end + 1, index)
        return None

    # -- the timing -----------------------------------------------------------

    def _time_contact(self, contact, following):
        """Times the touch-down and the lift-off of ``contact`` and adds
        them; False when nothing more can be added."""
        t_d, t_r, free = contact["t_d"], contact["t_r"], contact["free"]
        n, t = self.n, self.demo.t
        if "rest" in contact:
            return self._time_rest_press(contact)
        middle = (t_d + t_r) // 2 if t_r is not None else n - 1
        if self.noise_limited:
            # The ramp from the free level's window (after the last
            # transition) to a lag past the departure or the contact's
            # middle.
            start = max(contact["ref"], self.found.last_index + 1)
            stop = min(n, t_d + self.window + self.lag,
                       max(t_d + self.window + self.separation, middle))
            index = self._fitted(start, stop, free, rising=True)
        elif contact["event"] is not None:
            index = self._line_time(contact["event"], rising=True)
        else:
            start = max(contact["k"], self.found.last_index + 1)
            stop = min(n - 1, t_d + self.window)
            distance = np.linalg.norm(self.level[start:stop] - free, axis=1)
            inside = np.flatnonzero(distance < self.band)
            index = min(stop, start + (int(inside[-1]) + 1 if inside.size
                                       else 0))
            warnings.warn(
                f"detect_contacts: a touch-down before t = {t[t_d]:.4f} s "
                "was not detected (the force changed too slowly for the "
                f"rate threshold); it is placed at t = {t[index]:.4f} s, "
                "where the force left the free-motion level (check it, or "
                "set it with add_contact)", stacklevel=4)
        if not self.found.append((index, "touchdown", free,
                                  float(t[index]))):
            return False
        if t_r is None:
            return True
        # The lift-off: before the next contact's free level.
        limit = n if following is None else following["ref"] + self.window
        if self.noise_limited:
            # From a lag before the contact's last window at half its
            # median level or more (the return may be seen later than the
            # fall when the offset drifts right after it) to a lag past the
            # return.
            s = np.arange(t_d, t_r)
            distance = np.linalg.norm(
                self._means(self.sums, s, self.window) - free, axis=1)
            away = np.flatnonzero(distance >= max(
                self.exit_level, 0.5 * float(np.median(distance))))
            last = t_d + int(away[-1]) if away.size else t_d
            index = self._fitted(max(middle, last - self.lag),
                                 min(limit, t_r + self.lag), free,
                                 rising=False)
            return self.found.append((index, "liftoff", self.level[index],
                                      float(t[index])))
        event = self._anchor_liftoff(max(t_d, middle), t_r, free)
        if event is not None:
            index = self._line_time(event, rising=False)
            return self.found.append((index, "liftoff",
                                      self._change(event, False)[1],
                                      float(t[index])))
        stop = min(limit, t_r + self.held)
        distance = np.linalg.norm(self.level[t_d:stop] - free, axis=1)
        outside = np.flatnonzero(distance >= self.band)
        index = min(n - 1, t_d + (int(outside[-1]) + 1 if outside.size
                                  else 0))
        warnings.warn(
            f"detect_contacts: the lift-off at t = {t[index]:.4f} s was too "
            "slow for rate_threshold; it is placed where the force returned "
            "to the free-motion level (check it, or set it with "
            "add_contact)", stacklevel=4)
        return self.found.append((index, "liftoff", self.level[index],
                                  float(t[index])))

    def _time_rest_press(self, contact):
        """Times a press found at rest (_rest_contacts) and adds it: the
        least-squares ramps (_ramp_fit) through the raw samples projected
        on its change, from the start of its part of the standing stretch
        (after the press before it) to its middle (the touch-down: the
        ramp's first sample) and from there to the part's end (the
        lift-off: its last) — the free level does not drift while the arm
        stands, so each fit takes its levels over the whole part."""
        a, b, level = contact["rest"]
        free, t = contact["free"], self.demo.t
        y = _projected(self.sig.raw[a:b], free, level)
        middle = (contact["t_d"] + contact["t_r"]) // 2 - a
        down = a + _ramp_fit(t[a:a + middle], y[:middle], self.lag,
                             rising=True)[0]
        up = a + middle + _ramp_fit(t[a + middle:b], y[middle:], self.lag,
                                    rising=False)[1]
        return self.found.append((down, "touchdown", free, float(t[down]))) \
            and self.found.append((up, "liftoff", free, float(t[up])))

    def _fitted(self, start, stop, free, *, rising):
        """A transition in [start, stop) timed by the least-squares ramp
        through the raw samples projected on the change (_ramp_fit): the
        ramp's first sample (touch-down) or its last (lift-off). Fitted
        twice: the second time with the levels on either side taken next
        to the ramp (over its length, at least a level window), as a press
        varies while it is held and the free level drifts with the
        posture."""
        raw, n, t = self.sig.raw, self.n, self.demo.t
        start, stop = max(0, start), min(n, max(stop, start + 3))
        loud = self._mean(self.sums, max(0, min(n - self.window,
                                                stop - self.window))) \
            if rising else self._mean(self.sums, min(start,
                                                     n - self.window))
        y = _projected(raw[start:stop], free, loud)
        i, j = _ramp_fit(t[start:stop], y, self.lag, rising=rising)
        margin = max(self.window, j - i)
        lo, hi = max(0, i - margin), min(stop - start, j + margin + 1)
        if lo > 0 or hi < stop - start:
            i, j = _ramp_fit(t[start + lo:start + hi], y[lo:hi], self.lag,
                             rising=rising)
            i, j = i + lo, j + lo
        return start + (i if rising else j)

    # -- clean recordings: rate events and the band ---------------------------

    def _windows(self, event):
        """The level windows before and after a rate event."""
        start, _, end = event
        n, window = self.n, self.window
        before = slice(max(0, start - window), start) if start > 0 \
            else slice(0, 1)
        after = slice(end + 1, end + 1 + window) if end + 1 < n \
            else slice(n - 1, n)
        return before, after

    def _change(self, event, masked):
        """(mean before, mean after, change) of the level across an event,
        the change without the joints whose friction changes (masked)."""
        before, after = self._windows(event)
        mean_before = self.level[before].mean(axis=0)
        mean_after = self.level[after].mean(axis=0)
        change = mean_after - mean_before
        if masked and self.velocity is not None:
            change = _contact_change(change,
                                     self.velocity[before].mean(axis=0),
                                     self.velocity[after].mean(axis=0))
        return mean_before, mean_after, change

    def _anchors(self, lo, hi):
        """The rate events whose peaks lie in [lo, hi], largest first."""
        inside = np.flatnonzero((self.peaks >= lo) & (self.peaks <= hi))
        rate = self.sig.rate
        return sorted((self.events[i] for i in inside),
                      key=lambda e: -rate[e[1]])

    def _anchor_touchdown(self, k, t_d):
        """The largest rate event near a departure across which the level
        changes by more than the threshold (the touch-down's transient)."""
        lo = max(k, t_d - self.lag)
        hi = min(self.n - 1, t_d + self.window + self.separation)
        for event in self._anchors(lo, hi):
            if np.linalg.norm(self._change(event, True)[2]) > self.threshold:
                return event
        return None

    def _anchor_liftoff(self, start, t_r, free):
        """The largest rate event near a return across which the level
        drops toward the free level by more than the threshold."""
        lo = max(start, t_r - self.lag)
        hi = min(self.n - 1, t_r + self.window + self.separation)
        for event in self._anchors(lo, hi):
            mean_before, mean_after, _ = self._change(event, False)
            if np.linalg.norm(mean_before - free) - \
                    np.linalg.norm(mean_after - free) > self.threshold:
                return event
        return None

    def _line_time(self, event, rising):
        """The sample of a transition timed on a rate event: the line
        through its passage on the timing-filtered force (_transition_time).
        """
        start, peak, end = event
        before, after = self._windows(event)
        t = self.demo.t
        timing = self.timing if self.timing is not None else _filtered(
            self.sig.raw, self.demo.rate_hz, self.options.timing_cutoff_hz,
            self.options.filter_order, "timing_cutoff_hz")
        if rising:
            time = _transition_time(t, timing, before, after, peak, start,
                                    peak, rising=True)
        else:
            time = _transition_time(t, timing, after, before, peak, peak,
                                    min(end, self.n - 1), rising=False)
        return self.demo.nearest_index(time)


def _projected(raw, free, loud):
    """The samples ``raw`` (N, m) relative to the level ``free``,
    projected on the direction of the change from ``free`` to ``loud``."""
    change = loud - free
    return (raw - free) @ (change / max(float(np.linalg.norm(change)),
                                        1e-300))


def _rest_stretches(q, start, stop, shortest):
    """Stretches [a, b) of [start, stop), each at least ``shortest``
    samples, over which every joint position of ``q`` (N, 7), rad, stays
    within _REST_RANGE: each the longest from its first sample, the next
    one searched from its end (and, after a shorter run, from halfway
    along it)."""
    stretches, a = [], start
    while stop - a >= shortest:
        length = 4 * shortest
        while True:
            part = q[a:min(stop, a + length)]
            spread = np.max(np.maximum.accumulate(part, axis=0)
                            - np.minimum.accumulate(part, axis=0), axis=1)
            out = np.flatnonzero(spread > _REST_RANGE)
            if out.size or a + length >= stop:
                break
            length *= 2
        b = a + int(out[0]) if out.size else stop
        if b - a >= shortest:
            stretches.append((a, b))
            a = b
        else:
            a += max(1, (b - a) // 2)
    return stretches


def _cumulative(x):
    """Cumulative sums of the rows of ``x`` with a leading row of zeros:
    the sum over [a, b) is row b − row a."""
    return np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])


def _ramp_fit(t, y, longest, *, rising):
    """(i, j): the least-squares fit of y ≈ a + b·clip((t − t_i) /
    (t_j − t_i), 0, 1) — a level, a straight ramp from sample i to sample
    j, another level — over the sample pairs i < j ≤ i + ``longest``, b > 0
    (``rising``) or b < 0. Searched on a grid of at most ~150 samples, then
    at every sample near its best pair."""
    t = np.asarray(t, dtype=float) - float(t[0])
    y = np.asarray(y, dtype=float)
    m = t.size
    if m < 3:
        return 0, m - 1
    ct, ctt, cy, cty = (np.concatenate([[0.0], np.cumsum(v)])
                        for v in (t, t * t, y, t * y))
    total_y, total_yy = float(cy[-1]), float(y @ y)
    longest = max(1, min(int(longest), m - 1))

    def best(i, j):
        """The pair of least squared residual among (i, j) (arrays), or
        None."""
        inner, ti, span = j - i - 1, t[i], t[j] - t[i]
        s_t, s_tt = ct[j] - ct[i + 1], ctt[j] - ctt[i + 1]
        s_y, s_ty = cy[j] - cy[i + 1], cty[j] - cty[i + 1]
        tail, tail_y = m - j, total_y - cy[j]
        s_r = (s_t - inner * ti) / span + tail
        s_rr = (s_tt - 2 * ti * s_t + inner * ti ** 2) / span ** 2 + tail
        s_ry = (s_ty - ti * s_y) / span + tail_y
        det = m * s_rr - s_r ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            b = (m * s_ry - s_r * total_y) / det
            a = (total_y - b * s_r) / m
            sse = total_yy - a * total_y - b * s_ry
        ok = (det > 1e-12 * m * m) & ((b > 0) if rising else (b < 0))
        sse = np.where(ok, sse, np.inf)
        k = int(np.argmin(sse)) if sse.size else 0
        return (int(i[k]), int(j[k])) if sse.size and \
            np.isfinite(sse[k]) else None

    def pairs(i, j):
        i, j = np.meshgrid(i, j, indexing="ij")
        keep = (j > i) & (j - i <= longest)
        return i[keep], j[keep]

    step = max(1, -(-m // 150))
    found = best(*pairs(np.arange(0, m, step), np.arange(0, m, step)))
    if found is None:
        found = best(*pairs(np.arange(m), np.arange(m)))
        if found is None:
            return 0, m - 1
    if step > 1:
        i0, j0 = found
        found = best(*pairs(np.arange(max(0, i0 - step),
                                      min(m, i0 + step + 1)),
                            np.arange(max(0, j0 - step),
                                      min(m, j0 + step + 1)))) or found
    return found


def _runs(mask, length, *, reach_end=True):
    """Start offsets of the runs of True in ``mask`` at least ``length``
    long, and (``reach_end``) of a last one that reaches the end of
    ``mask``."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    keep = ends - starts >= length
    if reach_end:
        keep |= ends == mask.size
    return starts[keep]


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

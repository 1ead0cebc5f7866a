"""A simulated operator who guides the arm by hand (paper §VI-B).

The person is modelled as a hand that follows a *task script* and is
coupled to the TCP by the arm's mechanical impedance:

    F_op = sat_{F_max}( K_h·(h − x) + D_h·(ḣ − ẋ) + K_h·w(t) ),

with h the planned hand position (minimum-jerk segments), x, ẋ the TCP
position and velocity (the coupling is mechanical, so it acts without
delay), w(t) a small seeded tremor (three sinusoids per axis, 8–12 Hz) and
sat a limit on the force magnitude (a person pushes with tens of newtons).
What the person *decides* — that contact has happened, where the surface
is — is based on what they perceive: the TCP position and the contact force
through a pure reaction delay (a delay line of ``reaction_delay`` s).

The hand does not know where the damping region is: in the approach it
heads for a point a little *below* the surface at its own peak speed, as
the study's participants were told to move fast into contact, and keeps
pushing until it perceives the contact.

A task script is data: a list of :class:`Phase` items (``approach``,
``press``, ``wipe``, ``lift``, ``return``), repeated ``cycles`` times.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem

from kinteach_drake import robot
from kinteach_drake.robot import is_real, unit_vector
from kinteach_drake.teach.controller import TCP_STATE_SIZE

PHASE_KINDS = ("approach", "press", "wipe", "lift", "return")


def _point(value):
    """``value`` as a (3,) float array, or None unless it is 3 finite
    numbers."""
    try:
        point = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None
    if point.shape != (3,) or not np.all(np.isfinite(point)):
        return None
    return point


@dataclasses.dataclass(frozen=True)
class Phase:
    """One phase of a task script (world frame, SI units).

    Attributes:
        kind: ``approach`` (move fast to the surface point ``to`` and press
            into it until contact is perceived), ``press`` (hold the contact
            with ``force`` N along −n for ``duration`` s), ``wipe`` (slide
            along the surface to ``to`` at ``speed`` while pressing with
            ``force``), ``lift`` (move ``height`` m along n off the last
            surface point), ``return`` (move back to the script's start).
        to: target TCP position (m) on the surface (approach, wipe).
        speed: peak speed of the minimum-jerk hand motion, m/s.
        force: normal press force, N (press, wipe).
        duration: s (press).
        height: lift height, m (lift).
    """

    kind: str
    to: tuple[float, float, float] | None = None
    speed: float = 0.3
    force: float = 0.0
    duration: float = 0.5
    height: float = 0.15

    def __post_init__(self):
        if self.kind not in PHASE_KINDS:
            raise ValueError(
                f"kind: must be one of {PHASE_KINDS}, got {self.kind!r}")
        if self.kind in ("approach", "wipe"):
            if self.to is None:
                raise ValueError(f"to: a {self.kind} phase needs a target "
                                 "point (3 numbers, m)")
            if _point(self.to) is None:
                raise ValueError(f"to: expected 3 finite numbers (m), got "
                                 f"{self.to!r}")
        for name in ("speed", "duration", "height"):
            value = getattr(self, name)
            if not (is_real(value) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be > 0, got {value!r}")
        if not (is_real(self.force) and math.isfinite(self.force)
                and self.force >= 0):
            raise ValueError(f"force: must be ≥ 0 N, got {self.force!r}")


@dataclasses.dataclass(frozen=True)
class Participant:
    """The parameters of one simulated person (SI units).

    Ranges used by :meth:`sample` (uniform), chosen from the
    human-arm-impedance and reaching literature for a relaxed grasp:
    approach peak speed 0.4–1.0 m/s, wipe speed 0.08–0.2 m/s, hand
    stiffness 200–600 N/m, damping ratio 0.5–1.0 of the hand stiffness
    with a 2 kg effective arm mass (D_h = 2ζ√(2·K_h)), reaction delay
    0.10–0.25 s, force limit 30–60 N, press force 5–15 N, approach
    overshoot 2–4 cm below the surface, tremor amplitude 0.2–0.8 mm.
    """

    approach_speed: float = 0.7
    wipe_speed: float = 0.12
    stiffness: float = 400.0
    damping: float = 30.0
    reaction_delay: float = 0.15
    force_limit: float = 45.0
    press_force: float = 10.0
    overshoot: float = 0.03
    tremor: float = 0.0005
    seed: int = 0

    def __post_init__(self):
        for field in dataclasses.fields(self):
            if field.name == "seed":
                continue
            value = getattr(self, field.name)
            if not (is_real(value) and math.isfinite(value) and value >= 0):
                raise ValueError(
                    f"{field.name}: must be a finite value ≥ 0, got "
                    f"{value!r}")
        for name in ("approach_speed", "wipe_speed", "stiffness",
                     "force_limit"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name}: must be > 0")

    @classmethod
    def sample(cls, rng: np.random.Generator, seed: int = 0
               ) -> "Participant":
        """A participant drawn from the documented ranges."""
        stiffness = rng.uniform(200.0, 600.0)
        ratio = rng.uniform(0.5, 1.0)
        return cls(approach_speed=rng.uniform(0.4, 1.0),
                   wipe_speed=rng.uniform(0.08, 0.2),
                   stiffness=stiffness,
                   damping=2 * ratio * math.sqrt(2.0 * stiffness),
                   reaction_delay=rng.uniform(0.10, 0.25),
                   force_limit=rng.uniform(30.0, 60.0),
                   press_force=rng.uniform(5.0, 15.0),
                   overshoot=rng.uniform(0.02, 0.04),
                   tremor=rng.uniform(0.0002, 0.0008),
                   seed=seed)


def study_participants(n: int, seed: int = 0) -> list[Participant]:
    """``n`` reproducible participants for a study with ``seed``."""
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"n: must be a positive number of participants, "
                         f"got {n!r}")
    rng = np.random.default_rng(seed)
    return [Participant.sample(rng, seed=seed * 1000 + i) for i in range(n)]


def wiping_script(participant: Participant, start, touch, end, *,
                 lift_height: float = 0.15, press_time: float = 0.4
                 ) -> list[Phase]:
    """The wiping cycle of the study: a fast approach into contact at
    ``touch``, a short press, a wipe along the surface to ``end`` while
    pressing, a lift of ``lift_height`` and the return to ``start``
    (TCP positions, m)."""
    return [
        Phase("approach", to=tuple(touch), speed=participant.approach_speed),
        Phase("press", force=participant.press_force, duration=press_time),
        Phase("wipe", to=tuple(end), speed=participant.wipe_speed,
              force=participant.press_force),
        Phase("lift", height=lift_height,
              speed=0.5 * participant.approach_speed),
        Phase("return", speed=0.5 * participant.approach_speed),
    ]


class TcpForceSource(LeafSystem):
    """A scripted hand force on the TCP: ``force(t)`` (N, world frame, 3)
    applied at the TCP of the wiping tool, as the plant's
    ``ExternallyAppliedSpatialForce`` input wants it (port
    ``spatial_forces``). The simulated operator is
    :class:`SimulatedOperator`."""

    def __init__(self, plant, force):
        LeafSystem.__init__(self)
        if not callable(force):
            raise ValueError("force: must be a callable t -> (3,) N")
        self._force = force
        self._template = tcp_force_template(plant)
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc, prerequisites_of_calc={self.time_ticket()})

    def _calc(self, context, output):
        f = np.asarray(self._force(context.get_time()), dtype=float)
        output.set_value([tcp_force(self._template, f)])


_NO_MOMENT = np.zeros(3)  # N·m: the hand force acts at the TCP


def tcp_force_template(plant):
    """An ``ExternallyAppliedSpatialForce`` on the wiping tool at its TCP
    (zero force), for ``tcp_force``."""
    tool = plant.GetBodyByName(robot.TOOL_MODEL_NAME)
    tcp = robot.GetTcpFrame(plant)
    force = ExternallyAppliedSpatialForce()
    force.body_index = tool.index()
    force.p_BoBq_B = tcp.GetFixedPoseInBodyFrame().translation()
    return force


def tcp_force(template, f_W):
    """``template`` (from ``tcp_force_template``) set to the force f_W (N,
    world frame, no moment) and returned: it is updated in place, not
    copied, so give it to an output at once (``set_value`` copies it)."""
    template.F_Bq_W = SpatialForce(_NO_MOMENT, f_W)
    return template




def _minimum_jerk(tau):
    """(s, ds/dτ) of the minimum-jerk profile s = 10τ³ − 15τ⁴ + 6τ⁵."""
    if tau >= 1.0:
        return 1.0, 0.0
    if tau <= 0.0:
        return 0.0, 0.0
    t2 = tau * tau
    return t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2), \
        30.0 * t2 * (1.0 - 2.0 * tau + t2)


# Layout of the operator's discrete state (group 0).
_PHASE, _CYCLE, _T0, _DURATION = 0, 1, 2, 3
_H0 = slice(4, 7)
_TARGET = slice(7, 10)
_HAND = slice(10, 13)
_ANCHOR = slice(13, 16)  # last perceived surface point
_WRITE = 16
_STARTED = 17  # 0 until the first update has read the TCP
_DEPTH = 18  # how far (m) the hand presses below the surface point
_STATE_SIZE = 19
_DONE = -1.0


class SimulatedOperator(LeafSystem):
    """A person's hand force on the TCP (see the module docstring).

    Ports: inputs ``tcp_state`` (18: p_WT, v_WT, ω_WT, R_WT; the
    controller's TCP state) and ``contact_wrench`` (6, world frame, force
    first: the contact force on the tool, which the person feels);
    outputs ``spatial_forces`` (the force on the tool at the TCP, as the
    plant's applied-spatial-force input wants it), ``hand_force`` (3, N),
    ``hand_position`` (3, m) and ``phase`` (2: phase index in the script,
    −1 when the script is done; cycle index).

    Args:
        plant: the teaching plant (finalized), for the tool body and TCP.
        script: the task script (list of :class:`Phase`).
        participant: the person's parameters.
        normal: the surface normal n (unit, world) the phases press along.
        cycles: how many times the script is performed.
        start: where the hand starts and returns to (m); default: the TCP
            position at the first update.
        contact_threshold: the contact force (N) the person perceives as
            "contact".
        approach_timeout: extra time (s) after the planned approach before
            the person gives up waiting for contact and moves on.
        search_speed: how fast (m/s) the hand keeps moving along −n after
            the planned approach when no contact is felt yet.
        force_time_constant: time constant (s) of the person's press-force
            regulation on the perceived contact force.
        period: update period, s.
    """

    def __init__(self, plant, script, participant: Participant, *,
                 normal=(0.0, 0.0, 1.0), cycles: int = 1, start=None,
                 contact_threshold: float = 2.0,
                 approach_timeout: float = 3.0, search_speed: float = 0.05,
                 force_time_constant: float = 0.5, period: float = 0.001):
        LeafSystem.__init__(self)
        script = list(script)
        if not script or not all(isinstance(p, Phase) for p in script):
            raise ValueError("script: must be a non-empty list of Phase")
        if not isinstance(participant, Participant):
            raise ValueError("participant: must be a Participant")
        normal = unit_vector(normal, "normal")
        if not isinstance(cycles, int) or cycles < 1:
            raise ValueError(f"cycles: must be a positive integer, got "
                             f"{cycles!r}")
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period: must be > 0 s, got {period!r}")
        self.script, self.participant = script, participant
        self.cycles = cycles
        self._normal = normal
        if start is not None:
            point = _point(start)
            if point is None:
                raise ValueError(f"start: expected 3 finite numbers (m, the "
                                 f"TCP position), got {start!r}")
            start = point
        self._start = start
        for name, value in (("contact_threshold", contact_threshold),
                            ("approach_timeout", approach_timeout),
                            ("search_speed", search_speed),
                            ("force_time_constant", force_time_constant)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be > 0, got {value!r}")
        self.search_speed = float(search_speed)
        self.force_time_constant = float(force_time_constant)
        self._threshold = float(contact_threshold)
        self._timeout = float(approach_timeout)
        self._period = period
        self._delay_steps = max(1, int(round(participant.reaction_delay
                                             / period)))
        rng = np.random.default_rng(participant.seed)
        self._tremor_frequency = rng.uniform(8.0, 12.0, (3, 3)) * 2 * math.pi
        self._tremor_phase = rng.uniform(0, 2 * math.pi, (3, 3))
        self._tremor_amplitude = participant.tremor / math.sqrt(3.0)

        self._template = tcp_force_template(plant)
        self._tcp = self.DeclareVectorInputPort("tcp_state", TCP_STATE_SIZE)
        self._wrench = self.DeclareVectorInputPort("contact_wrench", 6)
        initial = np.zeros(_STATE_SIZE)
        self._state = self.DeclareDiscreteState(initial)
        # Perception delay line: TCP position and contact force, one row
        # per period.
        self._buffer = self.DeclareDiscreteState(
            np.zeros(6 * self._delay_steps))
        self._start_memory = self.DeclareDiscreteState(3)
        self._force = self.DeclareDiscreteState(3)
        ticket = {self.discrete_state_ticket(self._state)}
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_spatial_forces,
            prerequisites_of_calc={self.discrete_state_ticket(self._force)})
        self.DeclareStateOutputPort("hand_force", self._force)
        self.DeclareVectorOutputPort(
            "hand_position", 3, lambda c, out: out.SetFromVector(
                c.get_discrete_state(self._state).value()[_HAND]),
            prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "phase", 2, lambda c, out: out.SetFromVector(
                c.get_discrete_state(self._state).value()[:2]),
            prerequisites_of_calc=ticket)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    # -- events -------------------------------------------------------------

    def _initialize(self, context, discrete_state):
        """Starts the script from the TCP position at the first update.

        (Not at initialization: the controller's TCP state is itself set by
        an initialization event, so it is not available yet.)"""
        discrete_state.set_value(self._state, np.zeros(_STATE_SIZE))

    def _start_script(self, state, buffer, t, p):
        start = p if self._start is None else self._start
        buffer[:] = np.tile(np.concatenate([p, np.zeros(3)]),
                            self._delay_steps)
        state[_HAND] = p
        # Until a surface point is known, press and lift refer to where the
        # TCP starts (not to the world origin).
        state[_ANCHOR] = p
        state[_STARTED] = 1.0
        self._begin_phase(state, 0, 0, t, p, p, start)
        return start

    def _update(self, context, discrete_state):
        t = context.get_time()
        tcp = self._tcp.Eval(context)
        f_contact = self._wrench.Eval(context)[:3]
        state = context.get_discrete_state(self._state).value().copy()
        # Drake fills discrete_state with the current values before the
        # update: write only the delay-line entries that change.
        buffer = discrete_state.get_mutable_value(self._buffer)
        start = context.get_discrete_state(self._start_memory).value()
        if state[_STARTED] == 0.0:
            start = self._start_script(state, buffer, t, tcp[:3].copy())
            discrete_state.set_value(self._start_memory, start)
        # The delay line: read the oldest sample, then overwrite it.
        write = int(state[_WRITE])
        perceived = buffer[6 * write:6 * write + 6].copy()
        buffer[6 * write:6 * write + 3] = tcp[:3]
        buffer[6 * write + 3:6 * write + 6] = f_contact
        state[_WRITE] = (write + 1) % self._delay_steps

        x, xdot = tcp[:3], tcp[3:6]
        if state[_PHASE] == _DONE:
            hand, hand_dot = state[_HAND], np.zeros(3)
        else:
            hand, hand_dot, finished = self._plan(state, t, perceived)
            if finished:
                self._advance(state, t, hand, perceived, start)
        force = self.participant.stiffness * (hand - x + self._tremor(t)) \
            + self.participant.damping * (hand_dot - xdot)
        magnitude = math.sqrt(force @ force)
        if magnitude > self.participant.force_limit:
            force *= self.participant.force_limit / magnitude
        state[_HAND] = hand
        discrete_state.set_value(self._state, state)
        discrete_state.set_value(self._force, force)

    # -- the script -----------------------------------------------------------

    def _plan(self, state, t, perceived):
        """Hand position and velocity of the current phase at t, and
        whether the phase is complete (as the person perceives it).

        Two corrections act on what the person perceives (delayed): in an
        approach that has not met the surface when the planned motion ends,
        the hand keeps pushing along −n at ``search_speed``; while pressing
        or wiping, the press depth is adjusted so that the perceived normal
        contact force approaches the phase's force (integral action with
        time constant ``force_time_constant``)."""
        phase = self.script[int(state[_PHASE])]
        duration = state[_DURATION]
        elapsed = t - state[_T0]
        s, ds = _minimum_jerk(elapsed / duration)
        h0, target = state[_H0], state[_TARGET]
        hand = h0 + s * (target - h0)
        hand_dot = (ds / duration) * (target - h0)
        n = self._normal
        if phase.kind == "approach":
            felt = math.sqrt(perceived[3:] @ perceived[3:]) > self._threshold
            overtime = elapsed - duration
            if overtime > 0:  # still no contact: push on
                hand = hand - self.search_speed * overtime * n
                hand_dot = -self.search_speed * n
            finished = felt or overtime > self._timeout
            if felt:
                state[_ANCHOR] = perceived[:3]
            return hand, hand_dot, finished
        if phase.kind in ("press", "wipe") and phase.force > 0:
            pressed = float(perceived[3:] @ n)
            state[_DEPTH] = min(max(state[_DEPTH] + self._period * (
                phase.force - pressed) / (self.participant.stiffness
                                          * self.force_time_constant), 0.0),
                self.participant.force_limit / self.participant.stiffness)
            hand = hand - state[_DEPTH] * n
        return hand, hand_dot, elapsed >= duration

    def _advance(self, state, t, hand, perceived, start):
        index, cycle = int(state[_PHASE]) + 1, int(state[_CYCLE])
        if index == len(self.script):
            index, cycle = 0, cycle + 1
        if cycle >= self.cycles:
            state[_PHASE] = _DONE
            return
        self._begin_phase(state, index, cycle, t, hand, perceived[:3], start)

    def _begin_phase(self, state, index, cycle, t, hand, perceived_p, start):
        """Plans phase ``index`` from the hand position ``hand``."""
        phase = self.script[index]
        n = self._normal
        if phase.kind in ("press", "wipe"):
            # The press depth is planned on top of the surface path (see
            # _plan); it starts where a spring of the hand's stiffness
            # gives the phase's force, or where the hand already is.
            if self.script[index - 1].kind not in ("press", "wipe"):
                state[_DEPTH] = phase.force / self.participant.stiffness
            hand = hand + state[_DEPTH] * n
        else:
            state[_DEPTH] = 0.0
        if phase.kind == "approach":
            target = np.asarray(phase.to) - self.participant.overshoot * n
            state[_ANCHOR] = phase.to
        elif phase.kind == "press":
            target = state[_ANCHOR]
        elif phase.kind == "wipe":
            target = np.asarray(phase.to)
            state[_ANCHOR] = phase.to
        elif phase.kind == "lift":
            target = state[_ANCHOR] + phase.height * n
        else:  # return
            target = np.asarray(start)
        distance = float(np.linalg.norm(target - hand))
        if phase.kind == "press":
            duration = phase.duration
        else:
            # Minimum jerk peaks at 1.875·distance/duration.
            duration = max(1.875 * distance / phase.speed, 0.2)
        state[_PHASE], state[_CYCLE], state[_T0] = index, cycle, t
        state[_DURATION] = duration
        state[_H0], state[_TARGET] = hand, target

    def _tremor(self, t):
        return self._tremor_amplitude * np.sin(
            self._tremor_frequency * t + self._tremor_phase).sum(axis=1)

    # -- outputs ------------------------------------------------------------

    def _calc_spatial_forces(self, context, output):
        output.set_value([tcp_force(
            self._template, context.get_discrete_state(self._force).value())])

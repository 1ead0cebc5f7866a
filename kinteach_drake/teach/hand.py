"""The operator's hand (paper §VI-B): one system, :class:`HandImpedance`,
driven by a script, by sliders or by a person.

The hand is a point h (m, world frame) coupled to the TCP by the arm's
mechanical impedance, so the force it applies on the TCP is

    F = sat_{F_max}( K·(h − x + w) + D·(ḣ − ẋ) )   (N, world frame),

with x, ẋ the TCP position and velocity (the coupling is mechanical, so it
acts without delay), w a small offset (the person's tremor; zero for the
sliders) and sat a limit on the force magnitude (a person pushes with tens
of newtons). The law is written once, in :class:`HandImpedance`; a *driver*
(:class:`HandDriver`) supplies h, ḣ and w and owns whatever state and
events it needs:

* :class:`SimulatedPerson` — a simulated person following a *task script*:
  a list of :class:`Phase` items (``approach``, ``press``, ``wipe``,
  ``lift``, ``return``), repeated ``cycles`` times, with minimum-jerk hand
  motions and a seeded tremor w(t) (three sinusoids per axis, 8–12 Hz).
  What the person *decides* — that contact has happened, where the surface
  is — is based on what they perceive: the TCP position and the contact
  force through a pure reaction delay (a delay line of ``reaction_delay``
  s). The hand does not know where the damping region is: in the approach
  it heads for a point a little *below* the surface at its own peak speed,
  as the study's participants were told to move fast into contact, and
  keeps pushing until it perceives the contact.
* :class:`MeshcatSliders` — a hand moved with Meshcat's sliders (ḣ = 0,
  w = 0, so F = sat(K·(h − x) − D·ẋ)).
* :class:`ScriptedForce` — no hand at all: the force itself is scripted,
  ``force(t)``, and evaluated whenever the force is asked for (no sampling,
  no impedance).

The constructors :class:`SimulatedOperator`, :class:`MeshcatHand` and
:class:`TcpForceSource` build the system with each driver.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.common.containers import namedview
from pydrake.common.value import AbstractValue
from pydrake.geometry import Rgba, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem

from kinteach_drake import robot
from kinteach_drake.robot import is_real, unit_vector
from kinteach_drake.teach.controller import TCP_STATE_SIZE

PHASE_KINDS = ("approach", "press", "wipe", "lift", "return")
SLIDERS = (("hand x (m)", "KeyA", "KeyD"), ("hand y (m)", "KeyS", "KeyW"),
           ("hand z (m)", "KeyQ", "KeyE"))
HAND_PATH = "/hand"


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


_NO_MOMENT = np.zeros(3)  # N·m: the hand force acts at the TCP
_STILL = np.zeros(3)  # m/s or m: no hand velocity, no offset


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


# -- the one hand system ---------------------------------------------------

class HandDriver:
    """What moves the hand of a :class:`HandImpedance` (subclass it).

    A driver supplies, at every force update, the hand target h (m), its
    velocity ḣ (m/s) and an offset w (m) of the impedance law
    (``target``), and the hand position output h (m, ``position``). It
    declares its own state and events on the system in ``declare``
    (called once by the system's constructor), so one driver object serves
    one system.

    Attributes (class level):
        imposes_force: True for a driver that gives the force itself,
            ``force(t)`` (N), instead of a hand target; the system then has
            no impedance, no ``tcp_state`` input and no sampling.
        feels_contact: the system gets a ``contact_wrench`` input (6, world
            frame, force first), passed to ``target``.
        has_phase: the system gets a ``phase`` output (2), from ``phase``.
    """

    imposes_force = False
    feels_contact = False
    has_phase = False

    def declare(self, system: "HandImpedance") -> None:
        """Declares the driver's state and events on ``system``."""

    def target(self, system, context, discrete_state, tcp, contact):
        """(h (3, m), ḣ (3, m/s), w (3, m)) for the force update at the
        context's time, from the TCP state ``tcp`` (18) and the contact
        wrench ``contact`` (6, N and N·m; None unless ``feels_contact``).
        May write the driver's own state into ``discrete_state`` (which
        holds the current values)."""
        raise NotImplementedError

    def position(self, system, context):
        """The hand position h (3, m, world frame) the system outputs."""
        raise NotImplementedError

    def phase(self, system, context):
        """The ``phase`` output (2 values; only with ``has_phase``)."""
        raise NotImplementedError

    def force(self, t):
        """The imposed force (3, N, world frame) at time t (s; only with
        ``imposes_force``)."""
        raise NotImplementedError


class HandImpedance(LeafSystem):
    """The operator's hand on the TCP: F = sat_{F_max}(K·(h − x + w) +
    D·(ḣ − ẋ)) (N, world frame; see the module docstring), with h, ḣ, w
    from ``driver``, updated every ``period`` s from the TCP state.

    Ports: input ``tcp_state`` (18: p_WT, v_WT, ω_WT, R_WT; the
    controller's TCP state), and ``contact_wrench`` (6, world frame, force
    first: the contact force on the tool) when the driver feels contact;
    outputs ``spatial_forces`` (the force on the tool at the TCP, as the
    plant's applied-spatial-force input wants it), ``hand_force`` (3, N),
    ``hand_position`` (3, m) and ``phase`` (2) when the driver has phases.
    A driver that imposes the force (:class:`ScriptedForce`) has neither
    input nor ``hand_position``: its force is evaluated at the outputs'
    time, and K, D, F_max and ``period`` are unused.

    Args:
        plant: the teaching plant (finalized), for the tool body and TCP.
        driver: a :class:`HandDriver`.
        stiffness: K, N/m.
        damping: D, N·s/m.
        force_limit: F_max, the largest hand force, N.
        period: force update period, s.
    """

    def __init__(self, plant, driver: HandDriver, *,
                 stiffness: float = 300.0, damping: float = 25.0,
                 force_limit: float = 40.0, period: float = 0.001):
        LeafSystem.__init__(self)
        if not isinstance(driver, HandDriver):
            raise ValueError(f"driver: must be a HandDriver, got "
                             f"{type(driver).__name__}")
        for name, value in (("stiffness", stiffness), ("damping", damping),
                            ("force_limit", force_limit)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: must be ≥ 0, got {value!r}")
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period: must be > 0 s, got {period!r}")
        self.driver, self.period = driver, period
        self.stiffness, self.damping = stiffness, damping
        self.force_limit = force_limit
        self._template = tcp_force_template(plant)
        if driver.imposes_force:
            self._force = None
            driver.declare(self)
            ticket = self.time_ticket()
            self.DeclareVectorOutputPort(
                "hand_force", 3, lambda c, out: out.SetFromVector(
                    self._hand_force(c)), prerequisites_of_calc={ticket})
        else:
            self._tcp = self.DeclareVectorInputPort("tcp_state",
                                                    TCP_STATE_SIZE)
            self._wrench = (self.DeclareVectorInputPort("contact_wrench", 6)
                            if driver.feels_contact else None)
            driver.declare(self)
            self._force = self.DeclareDiscreteState(3)
            ticket = self.discrete_state_ticket(self._force)
            self.DeclareStateOutputPort("hand_force", self._force)
            self.DeclareVectorOutputPort(
                "hand_position", 3, lambda c, out: out.SetFromVector(
                    driver.position(self, c)),
                prerequisites_of_calc={self.all_state_ticket()})
            if driver.has_phase:
                self.DeclareVectorOutputPort(
                    "phase", 2, lambda c, out: out.SetFromVector(
                        driver.phase(self, c)),
                    prerequisites_of_calc={self.all_state_ticket()})
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            lambda c, out: out.set_value([tcp_force(
                self._template, self._hand_force(c))]),
            prerequisites_of_calc={ticket})

    def impedance_force(self, h, h_dot, w, x, x_dot):
        """The law: sat_{F_max}(K·(h − x + w) + D·(ḣ − ẋ)) (3, N) for the
        hand h (m), ḣ (m/s), offset w (m) and the TCP x (m), ẋ (m/s)."""
        force = self.stiffness * (h - x + w) + self.damping * (h_dot - x_dot)
        magnitude = math.sqrt(force @ force)
        if magnitude > self.force_limit:
            force *= self.force_limit / magnitude
        return force

    def _update(self, context, discrete_state):
        tcp = self._tcp.Eval(context)
        contact = None if self._wrench is None else self._wrench.Eval(context)
        h, h_dot, w = self.driver.target(self, context, discrete_state, tcp,
                                         contact)
        discrete_state.set_value(self._force, self.impedance_force(
            h, h_dot, w, tcp[:3], tcp[3:6]))

    def _hand_force(self, context):
        if self._force is None:
            return np.asarray(self.driver.force(context.get_time()),
                              dtype=float)
        return context.get_discrete_state(self._force).value()


# -- driven by a script ------------------------------------------------------

def ConnectHand(builder, plant, source, *, tcp_state, contact_wrench):
    """Adds the hand ``source`` (a :class:`HandImpedance`, or any system
    with a ``spatial_forces`` output) to ``builder`` as "operator" and
    wires it: ``spatial_forces`` into the plant's applied spatial forces;
    its ``tcp_state`` input, if it has one, from ``tcp_state()`` (a
    callable that returns the output port of the TCP state, 18 values,
    called only then); its ``contact_wrench`` input, if any, from the
    ``contact_wrench`` output port (6, world frame, force first). Returns
    the source's ``hand_force`` output port (3, N), or None."""
    builder.AddNamedSystem("operator", source)
    builder.Connect(source.GetOutputPort("spatial_forces"),
                    plant.get_applied_spatial_force_input_port())
    if source.HasInputPort("tcp_state"):
        builder.Connect(tcp_state(), source.GetInputPort("tcp_state"))
    if source.HasInputPort("contact_wrench"):
        builder.Connect(contact_wrench, source.GetInputPort("contact_wrench"))
    return (source.GetOutputPort("hand_force")
            if source.HasOutputPort("hand_force") else None)


class ScriptedForce(HandDriver):
    """A driver that imposes ``force(t)`` (N, world frame, 3; t in s) on
    the TCP, evaluated at the time the force is asked for."""

    imposes_force = True

    def __init__(self, force):
        if not callable(force):
            raise ValueError("force: must be a callable t -> (3,) N")
        self._force = force

    def force(self, t):
        """``force(t)`` (N) at time t (s)."""
        return self._force(t)


class TcpForceSource(HandImpedance):
    """A scripted hand force on the TCP: ``force(t)`` (N, world frame, 3;
    t in s) applied at the TCP of the wiping tool, exactly at the time the
    outputs ``spatial_forces`` and ``hand_force`` are evaluated (a
    :class:`HandImpedance` with a :class:`ScriptedForce`). The simulated
    operator is :class:`SimulatedOperator`."""

    def __init__(self, plant, force):
        HandImpedance.__init__(self, plant, ScriptedForce(force))


# -- driven by sliders -------------------------------------------------------

class MeshcatSliders(HandDriver):
    """A driver: the hand position h (m, world frame) set with Meshcat's
    sliders (or their keys, see ``SLIDERS``), read every ``poll_period``
    s and shown as a sphere at ``HAND_PATH``; ḣ = 0 and w = 0, so the
    hand force is F = sat(K·(h − x) − D·ẋ).

    Args:
        meshcat: the Meshcat whose sliders move the hand.
        start: the hand's start position (3 values, m, world frame).
        poll_period: slider polling period, s.
        workspace: the sliders' (low, high) range per axis, m.
    """

    def __init__(self, meshcat, start, *, poll_period: float = 0.02,
                 workspace=((0.1, 0.8), (-0.5, 0.5), (0.1, 0.8))):
        if not (math.isfinite(poll_period) and poll_period > 0):
            raise ValueError(f"poll_period: must be > 0 s, got "
                             f"{poll_period!r}")
        point = _point(start)
        if point is None:
            raise ValueError(f"start: expected 3 finite numbers (m, the hand "
                             f"position), got {start!r}")
        self.meshcat, self.start = meshcat, point
        self.poll_period, self.workspace = poll_period, workspace

    def declare(self, system):
        """Adds the sliders and the hand sphere; declares the hand state
        (3, m) and its polling event."""
        for (name, down, up), (low, high), value in zip(
                SLIDERS, self.workspace, self.start):
            self.meshcat.AddSlider(name, low, high, 0.005, float(value),
                                   decrement_keycode=down,
                                   increment_keycode=up)
        self.meshcat.SetObject(HAND_PATH, Sphere(0.02),
                               Rgba(0.9, 0.7, 0.2, 0.7))
        self.meshcat.SetTransform(HAND_PATH, RigidTransform(self.start))
        self._hand = system.DeclareDiscreteState(self.start)
        system.DeclarePeriodicDiscreteUpdateEvent(self.poll_period, 0.0,
                                                  self._poll)

    def _poll(self, context, discrete_state):
        hand = np.array([self.meshcat.GetSliderValue(name)
                         for name, _, _ in SLIDERS])
        discrete_state.set_value(self._hand, hand)
        self.meshcat.SetTransform(HAND_PATH, RigidTransform(hand))

    def target(self, system, context, discrete_state, tcp, contact):
        """(h, 0, 0): the last polled slider position (m), at rest."""
        return self.position(system, context), _STILL, _STILL

    def position(self, system, context):
        """The last polled slider position (3, m)."""
        return context.get_discrete_state(self._hand).value()


class MeshcatHand(HandImpedance):
    """The hand force of a person who moves a virtual hand with Meshcat's
    sliders: F = sat_{F_max}(K·(h − x) − D·ẋ), N, on the TCP (a
    :class:`HandImpedance` with :class:`MeshcatSliders`).

    The sliders are read every ``poll_period`` s (the hand position h, m,
    world frame); the force is updated every ``period`` s from the current
    TCP state. Ports: input ``tcp_state``; outputs ``spatial_forces``,
    ``hand_force`` (3, N) and ``hand_position`` (3, m).

    Args:
        plant: the teaching plant (finalized), for the tool body and TCP.
        meshcat: the Meshcat whose sliders move the hand.
        start: the hand's start position (3 values, m, world frame).
        stiffness: K, the hand's spring to the TCP, N/m.
        damping: D, on the TCP velocity, N·s/m.
        force_limit: F_max, the largest hand force, N.
        period: force update period, s.
        poll_period: slider polling period, s.
        workspace: the sliders' (low, high) range per axis, m.
    """

    def __init__(self, plant, meshcat, start, *, stiffness: float = 300.0,
                 damping: float = 25.0, force_limit: float = 40.0,
                 period: float = 0.001, poll_period: float = 0.02,
                 workspace=((0.1, 0.8), (-0.5, 0.5), (0.1, 0.8))):
        HandImpedance.__init__(
            self, plant, MeshcatSliders(meshcat, start,
                                        poll_period=poll_period,
                                        workspace=workspace),
            stiffness=stiffness, damping=damping, force_limit=force_limit,
            period=period)


# -- driven by a person ------------------------------------------------------

def _minimum_jerk(tau):
    """(s, ds/dτ) of the minimum-jerk profile s = 10τ³ − 15τ⁴ + 6τ⁵."""
    if tau >= 1.0:
        return 1.0, 0.0
    if tau <= 0.0:
        return 0.0, 0.0
    t2 = tau * tau
    return t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2), \
        30.0 * t2 * (1.0 - 2.0 * tau + t2)


def _xyz(name):
    return tuple(f"{name}_{axis}" for axis in "xyz")


_PersonSlots = namedview("PersonState", (
    "phase",  # index in the script; _DONE when the script is done
    "cycle", "t0", "duration",  # the current phase: cycle, start (s), s
    *_xyz("h0"), *_xyz("target"),  # its hand motion, m
    *_xyz("hand"),  # the hand position of the last update, m
    *_xyz("anchor"),  # the last perceived surface point, m
    "write",  # the delay line's next row
    "started",  # 0 until the first update has read the TCP
    "depth"))  # how far (m) the hand presses below the surface point


def _vector_slots(name):
    """A property for the slots ``name_x, name_y, name_z`` of a
    PersonState, as a (3,) view of its array."""
    first = _PersonSlots.get_fields().index(f"{name}_x")
    where = slice(first, first + 3)

    def set_slots(view, value):
        view[where] = value

    return property(lambda view: view[where], set_slots)


class _PersonState(_PersonSlots):
    """The person's discrete state (19 values), named; the (3,) parts are
    views of the array."""

    h0 = _vector_slots("h0")
    target = _vector_slots("target")
    hand = _vector_slots("hand")
    anchor = _vector_slots("anchor")


_DONE = -1.0


class SimulatedPerson(HandDriver):
    """A driver: a person following a task script (see the module
    docstring) — the hand target h (m), ḣ (m/s) of the current phase and
    the tremor w (m) — with the person's decisions taken on the TCP
    position and contact force perceived through the reaction delay.

    ``phase`` output: the phase index in the script (−1 when the script is
    done) and the cycle index.

    Args:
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
    """

    feels_contact = True
    has_phase = True

    def __init__(self, script, participant: Participant, *,
                 normal=(0.0, 0.0, 1.0), cycles: int = 1, start=None,
                 contact_threshold: float = 2.0,
                 approach_timeout: float = 3.0, search_speed: float = 0.05,
                 force_time_constant: float = 0.5):
        script = list(script)
        if not script or not all(isinstance(p, Phase) for p in script):
            raise ValueError("script: must be a non-empty list of Phase")
        if not isinstance(participant, Participant):
            raise ValueError("participant: must be a Participant")
        normal = unit_vector(normal, "normal")
        if not isinstance(cycles, int) or cycles < 1:
            raise ValueError(f"cycles: must be a positive integer, got "
                             f"{cycles!r}")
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
        rng = np.random.default_rng(participant.seed)
        self._tremor_frequency = rng.uniform(8.0, 12.0, (3, 3)) * 2 * math.pi
        self._tremor_phase = rng.uniform(0, 2 * math.pi, (3, 3))
        self._tremor_amplitude = participant.tremor / math.sqrt(3.0)

    def declare(self, system):
        """Declares the person's state (a PersonState of 19 values), the
        perception delay line (TCP position and contact force, one row per
        update period), the start position and the initialization event."""
        self._period = system.period
        self._delay_steps = max(1, int(round(
            self.participant.reaction_delay / system.period)))
        self._state = system.DeclareDiscreteState(
            np.zeros(len(_PersonState.get_fields())))
        self._buffer = system.DeclareDiscreteState(
            np.zeros(6 * self._delay_steps))
        self._start_memory = system.DeclareDiscreteState(3)
        system.DeclareInitializationDiscreteUpdateEvent(self._initialize)

    def position(self, system, context):
        """The hand position of the last update (3, m)."""
        return _PersonState(
            context.get_discrete_state(self._state).value()).hand

    def phase(self, system, context):
        """(phase index, −1 when done; cycle index)."""
        state = _PersonState(context.get_discrete_state(self._state).value())
        return np.array([state.phase, state.cycle])

    # -- events -------------------------------------------------------------

    def _initialize(self, context, discrete_state):
        """Starts the script from the TCP position at the first update.

        (Not at initialization: the controller's TCP state is itself set by
        an initialization event, so it is not available yet.)"""
        discrete_state.set_value(self._state,
                                 np.zeros(len(_PersonState.get_fields())))

    def _start_script(self, state, buffer, t, p):
        start = p if self._start is None else self._start
        buffer[:] = np.tile(np.concatenate([p, np.zeros(3)]),
                            self._delay_steps)
        state.hand = p
        # Until a surface point is known, press and lift refer to where the
        # TCP starts (not to the world origin).
        state.anchor = p
        state.started = 1.0
        self._begin_phase(state, 0, 0, t, p, p, start)
        return start

    def target(self, system, context, discrete_state, tcp, contact):
        """Runs the script to the context's time: (h, ḣ, tremor w)."""
        t = context.get_time()
        f_contact = contact[:3]
        values = context.get_discrete_state(self._state).value().copy()
        state = _PersonState(values)
        # Drake fills discrete_state with the current values before the
        # update: write only the delay-line entries that change.
        buffer = discrete_state.get_mutable_value(self._buffer)
        start = context.get_discrete_state(self._start_memory).value()
        if state.started == 0.0:
            start = self._start_script(state, buffer, t, tcp[:3].copy())
            discrete_state.set_value(self._start_memory, start)
        # The delay line: read the oldest sample, then overwrite it.
        write = int(state.write)
        perceived = buffer[6 * write:6 * write + 6].copy()
        buffer[6 * write:6 * write + 3] = tcp[:3]
        buffer[6 * write + 3:6 * write + 6] = f_contact
        state.write = (write + 1) % self._delay_steps

        if state.phase == _DONE:
            hand, hand_dot = state.hand, np.zeros(3)
        else:
            hand, hand_dot, finished = self._plan(state, t, perceived)
            if finished:
                self._advance(state, t, hand, perceived, start)
        state.hand = hand
        discrete_state.set_value(self._state, values)
        return hand, hand_dot, self._tremor(t)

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
        phase = self.script[int(state.phase)]
        duration = state.duration
        elapsed = t - state.t0
        s, ds = _minimum_jerk(elapsed / duration)
        h0, target = state.h0, state.target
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
                state.anchor = perceived[:3]
            return hand, hand_dot, finished
        if phase.kind in ("press", "wipe") and phase.force > 0:
            pressed = float(perceived[3:] @ n)
            state.depth = min(max(state.depth + self._period * (
                phase.force - pressed) / (self.participant.stiffness
                                          * self.force_time_constant), 0.0),
                self.participant.force_limit / self.participant.stiffness)
            hand = hand - state.depth * n
        return hand, hand_dot, elapsed >= duration

    def _advance(self, state, t, hand, perceived, start):
        index, cycle = int(state.phase) + 1, int(state.cycle)
        if index == len(self.script):
            index, cycle = 0, cycle + 1
        if cycle >= self.cycles:
            state.phase = _DONE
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
                state.depth = phase.force / self.participant.stiffness
            hand = hand + state.depth * n
        else:
            state.depth = 0.0
        if phase.kind == "approach":
            target = np.asarray(phase.to) - self.participant.overshoot * n
            state.anchor = phase.to
        elif phase.kind == "press":
            target = state.anchor
        elif phase.kind == "wipe":
            target = np.asarray(phase.to)
            state.anchor = phase.to
        elif phase.kind == "lift":
            target = state.anchor + phase.height * n
        else:  # return
            target = np.asarray(start)
        distance = float(np.linalg.norm(target - hand))
        if phase.kind == "press":
            duration = phase.duration
        else:
            # Minimum jerk peaks at 1.875·distance/duration.
            duration = max(1.875 * distance / phase.speed, 0.2)
        state.phase, state.cycle, state.t0 = index, cycle, t
        state.duration = duration
        state.h0, state.target = hand, target

    def _tremor(self, t):
        return self._tremor_amplitude * np.sin(
            self._tremor_frequency * t + self._tremor_phase).sum(axis=1)


class SimulatedOperator(HandImpedance):
    """A person's hand force on the TCP: a :class:`HandImpedance` with the
    participant's stiffness K_h (N/m), damping D_h (N·s/m) and force limit
    (N), driven by a :class:`SimulatedPerson` (see the module docstring).

    Ports: inputs ``tcp_state`` (18: p_WT, v_WT, ω_WT, R_WT; the
    controller's TCP state) and ``contact_wrench`` (6, world frame, force
    first: the contact force on the tool, which the person feels);
    outputs ``spatial_forces`` (the force on the tool at the TCP, as the
    plant's applied-spatial-force input wants it), ``hand_force`` (3, N),
    ``hand_position`` (3, m) and ``phase`` (2: phase index in the script,
    −1 when the script is done; cycle index).

    Args:
        plant: the teaching plant (finalized), for the tool body and TCP.
        script, participant, normal, cycles, start, contact_threshold,
        approach_timeout, search_speed, force_time_constant: the person,
            see :class:`SimulatedPerson`.
        period: update period, s.
    """

    def __init__(self, plant, script, participant: Participant, *,
                 normal=(0.0, 0.0, 1.0), cycles: int = 1, start=None,
                 contact_threshold: float = 2.0,
                 approach_timeout: float = 3.0, search_speed: float = 0.05,
                 force_time_constant: float = 0.5, period: float = 0.001):
        person = SimulatedPerson(
            script, participant, normal=normal, cycles=cycles, start=start,
            contact_threshold=contact_threshold,
            approach_timeout=approach_timeout, search_speed=search_speed,
            force_time_constant=force_time_constant)
        HandImpedance.__init__(
            self, plant, person, stiffness=participant.stiffness,
            damping=participant.damping,
            force_limit=participant.force_limit, period=period)
        self.script, self.participant = person.script, person.participant
        self.cycles = person.cycles

"""Interactive teaching in the browser: a person moves a virtual hand with
Meshcat's sliders (or the keyboard), the hand pulls the TCP through a
spring, and the impact-aware controller acts exactly as on the robot.

Keys (while the Meshcat page has focus): A/D move the hand along −x/+x,
S/W along −y/+y, Q/E down/up; each press moves 5 mm. The "Stop teaching"
button (or Ctrl-C in the terminal) ends the recording.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Rgba, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import LeafSystem

from kinteach_drake.teach.controller import TCP_STATE_SIZE, ImpactAwareParams
from kinteach_drake.teach.diagram import MakeTeachingDiagram
from kinteach_drake.teach.hand import tcp_force, tcp_force_template
from kinteach_drake.teach.surfaces import pipe_surface, table_surface

STOP_BUTTON = "Stop teaching"
SLIDERS = (("hand x (m)", "KeyA", "KeyD"), ("hand y (m)", "KeyS", "KeyW"),
           ("hand z (m)", "KeyQ", "KeyE"))
HAND_PATH = "/hand"


class TeachingSession(NamedTuple):
    """What an interactive teaching run leaves: the teaching diagram, the
    simulator's root context after the run, and the recording's meta."""

    teaching: object
    root_context: object
    meta: dict


class MeshcatHand(LeafSystem):
    """The hand force of a person who moves a virtual hand with Meshcat's
    sliders: F = sat_{F_max}(K·(h − x) − D·ẋ), N, on the TCP.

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
        LeafSystem.__init__(self)
        for name, value in (("stiffness", stiffness), ("damping", damping),
                            ("force_limit", force_limit)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: must be ≥ 0, got {value!r}")
        for name, value in (("period", period),
                            ("poll_period", poll_period)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be > 0 s, got {value!r}")
        try:
            point = np.asarray(start, dtype=float)
        except (TypeError, ValueError):
            point = None
        if point is None or point.shape != (3,) or \
                not np.all(np.isfinite(point)):
            raise ValueError(f"start: expected 3 finite numbers (m, the hand "
                             f"position), got {start!r}")
        start = point
        self._meshcat = meshcat
        self._k, self._d, self._limit = stiffness, damping, force_limit
        for (name, down, up), (low, high), value in zip(SLIDERS, workspace,
                                                        start):
            meshcat.AddSlider(name, low, high, 0.005, float(value),
                              decrement_keycode=down, increment_keycode=up)
        meshcat.SetObject(HAND_PATH, Sphere(0.02), Rgba(0.9, 0.7, 0.2, 0.7))
        meshcat.SetTransform(HAND_PATH, RigidTransform(start))
        self._template = tcp_force_template(plant)
        self._tcp = self.DeclareVectorInputPort("tcp_state", TCP_STATE_SIZE)
        self._hand = self.DeclareDiscreteState(start)
        self._force = self.DeclareDiscreteState(3)
        self.DeclareStateOutputPort("hand_force", self._force)
        self.DeclareStateOutputPort("hand_position", self._hand)
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_spatial_forces,
            prerequisites_of_calc={self.discrete_state_ticket(self._force)})
        self.DeclarePeriodicDiscreteUpdateEvent(poll_period, 0.0, self._poll)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _poll(self, context, discrete_state):
        hand = np.array([self._meshcat.GetSliderValue(name)
                         for name, _, _ in SLIDERS])
        discrete_state.set_value(self._hand, hand)
        self._meshcat.SetTransform(HAND_PATH, RigidTransform(hand))

    def _update(self, context, discrete_state):
        tcp = self._tcp.Eval(context)
        hand = context.get_discrete_state(self._hand).value()
        force = self._k * (hand - tcp[:3]) - self._d * tcp[3:6]
        magnitude = float(np.linalg.norm(force))
        if magnitude > self._limit:
            force *= self._limit / magnitude
        discrete_state.set_value(self._force, force)

    def _calc_spatial_forces(self, context, output):
        output.set_value([tcp_force(
            self._template, context.get_discrete_state(self._force).value())])


def TeachInteractively(meshcat, *, params: ImpactAwareParams | None = None,
                       environment: str = "pipe", start=(0.5, -0.2, 0.42),
                       realtime_rate: float = 1.0,
                       max_duration: float | None = None,
                       chunk: float = 0.05, on_chunk=None, log=print):
    """Runs the teaching simulation until the "Stop teaching" button is
    pressed, Ctrl-C, or ``max_duration`` s; returns the TeachingSession
    (``record.demonstration_from_teaching(*session)`` makes it a
    Demonstration).

    ``on_chunk(time, meshcat)`` is called between simulation chunks of
    ``chunk`` s (tests use it to move the sliders).
    """
    from kinteach_drake import robot

    if params is None:
        params = ImpactAwareParams(
            surfaces=(pipe_surface() if environment == "pipe"
                      else table_surface(),), p_ths=0.15,
            torque_rate_limit=1000.0)
    meshcat.AddButton(STOP_BUTTON)
    teaching = MakeTeachingDiagram(
        params=params, environment=environment, meshcat=meshcat,
        operator=lambda plant: MeshcatHand(plant, meshcat, start))
    q0 = robot.solve_tcp_pose(teaching.plant, start)
    simulator = Simulator(teaching.diagram)
    simulator.set_target_realtime_rate(realtime_rate)
    context = simulator.get_mutable_context()
    teaching.SetInitialState(context, q0)
    simulator.Initialize()
    log(f"teaching: move the hand with the sliders or keys (A/D, S/W, "
        f"Q/E) at {meshcat.web_url()}; press '{STOP_BUTTON}' to finish")
    try:
        while meshcat.GetButtonClicks(STOP_BUTTON) == 0 and (
                max_duration is None or context.get_time() < max_duration):
            simulator.AdvanceTo(context.get_time() + chunk)
            if on_chunk is not None:
                on_chunk(context.get_time(), meshcat)
    except KeyboardInterrupt:
        log("teaching: interrupted, saving what was recorded")
    finally:
        meshcat.DeleteButton(STOP_BUTTON)
        for name, _, _ in SLIDERS:
            meshcat.DeleteSlider(name)
    return TeachingSession(teaching, context, {
        "source": "kinteach teach (interactive, Meshcat)",
        "environment": environment, "p_ths": params.p_ths,
        "v_ths": params.v_ths, "method": params.method})

"""Interactive teaching in the browser: a person moves a virtual hand with
Meshcat's sliders (or the keyboard), the hand pulls the TCP through a
spring, and the impact-aware controller acts exactly as on the robot.

Keys (while the Meshcat page has focus): A/D move the hand along −x/+x,
S/W along −y/+y, Q/E down/up; each press moves 5 mm. The "Stop teaching"
button (or Ctrl-C in the terminal) ends the recording. The hand is
``teach.hand.MeshcatHand`` (the one hand system, driven by the sliders).
"""

from __future__ import annotations

from typing import NamedTuple

from pydrake.systems.analysis import Simulator

from kinteach_drake.teach.controller import ImpactAwareParams
from kinteach_drake.teach.diagram import MakeTeachingDiagram
from kinteach_drake.teach.hand import SLIDERS, MeshcatHand
from kinteach_drake.teach.surfaces import pipe_surface, table_surface

STOP_BUTTON = "Stop teaching"


class TeachingSession(NamedTuple):
    """What an interactive teaching run leaves: the teaching diagram, the
    simulator's root context after the run, and the recording's meta."""

    teaching: object
    root_context: object
    meta: dict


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

"""A short teaching simulation shared by the controller tests: the TCP
starts at a point with a given velocity and the law takes over."""

import numpy as np
from pydrake.systems.analysis import Simulator

from kinteach_drake import robot, teach


def simulate_approach(params, start, velocity, *, duration,
                      stop_at_touch=False, touch=1e-3, **diagram):
    """Logs (``TeachingDiagram.logs``) of a run of ``duration`` s from the
    TCP at ``start`` (m, world) moving at ``velocity`` (m/s, world); with
    ``stop_at_touch`` it ends, in 0.5 s steps, once ζ ≤ ``touch`` (m).
    ``diagram``: more arguments of MakeTeachingDiagram."""
    teaching = teach.MakeTeachingDiagram(params=params, **diagram)
    q0 = robot.solve_tcp_pose(teaching.plant, start)
    v = robot.joint_velocity_for_tcp_velocity(teaching.plant, q0,
                                              velocity)
    simulator = Simulator(teaching.diagram)
    context = simulator.get_mutable_context()
    teaching.SetInitialState(context, q0, v)
    simulator.Initialize()
    if not stop_at_touch:
        simulator.AdvanceTo(duration)
        return teaching.logs(context)
    sink = teaching.loggers["diagnostics"]
    while context.get_time() < duration:
        simulator.AdvanceTo(context.get_time() + 0.5)
        if np.any(sink.FindLog(context).data()[0] <= touch):
            break
    return teaching.logs(context)

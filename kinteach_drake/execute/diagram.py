"""Execution of a time-optimal reference (paper §V-D, §VI-C): the
execution diagram (the shared world, the PD+ controller, the reference as a
zero-order hold) and what to report about a run.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource

from kinteach_drake import robot
from kinteach_drake.execute.metrics import (detect_touchdowns, peak_forces,
                                            touchdown_speeds)
from kinteach_drake.execute.pdplus import DEFAULT_KP, JointPdPlusController
from kinteach_drake.robot import NUM_JOINTS, is_real, tcp_jacobian


@dataclasses.dataclass
class ExecutionDiagram:
    """Handles to an execution diagram; ``loggers``: ``state``, ``torque``,
    ``reference``, ``wrench`` (contact wrench on the tool)."""

    diagram: object
    plant: object
    scene_graph: object
    controller: JointPdPlusController
    loggers: dict
    meshcat: object | None = None
    visualizer: object | None = None

    def logs(self, root_context) -> dict:
        """{name: (t (N,), data (N, n))} of every logger."""
        return robot.read_logs(self.loggers, root_context)


def MakeExecutionDiagram(trajectory, *, environment: str | None = "pipe",
                         kp=DEFAULT_KP, kd=None, meshcat=None,
                         meshcat_period: float = 1 / 64,
                         start_time: float = 0.0, time_step: float = 0.001,
                         log_period: float = 0.001) -> ExecutionDiagram:
    """The execution world: the FR3 + tool (and ``environment``), the PD+
    controller tracking ``trajectory`` (a ``trajectory.Trajectory``)
    streamed from simulation time ``start_time`` (s), loggers and optional
    Meshcat (published every ``meshcat_period`` s)."""
    builder = DiagramBuilder()
    plant, scene_graph = robot.AddWorld(
        builder, environment, time_step=time_step, log_period=log_period)
    controller = builder.AddNamedSystem(
        "pd_plus", JointPdPlusController(plant, kp, kd))
    streamer = builder.AddNamedSystem("reference", TrajectorySource(
        trajectory.to_zero_order_hold(start_time)))
    builder.Connect(plant.get_state_output_port(),
                    controller.GetInputPort("fr3.state"))
    builder.Connect(streamer.get_output_port(),
                    controller.GetInputPort("reference"))
    builder.Connect(controller.GetOutputPort("fr3.actuation"),
                    plant.get_actuation_input_port())
    wrench = robot.AddToolContactWrench(builder, plant)
    loggers = {
        "state": LogVectorOutput(plant.get_state_output_port(), builder,
                                 log_period),
        "torque": LogVectorOutput(controller.GetOutputPort("fr3.actuation"),
                                  builder, log_period),
        "reference": LogVectorOutput(streamer.get_output_port(), builder,
                                     log_period),
        "wrench": LogVectorOutput(wrench.GetOutputPort("wrench"), builder,
                                  log_period),
    }
    visualizer = None
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

        # Keep what the scene already shows (a teaching replay in the same
        # Meshcat continues into the execution).
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(
                publish_period=meshcat_period,
                delete_on_initialization_event=False))
    diagram = builder.Build()
    diagram.set_name("execution")
    return ExecutionDiagram(diagram=diagram, plant=plant,
                            scene_graph=scene_graph, controller=controller,
                            loggers=loggers, meshcat=meshcat,
                            visualizer=visualizer)


def SimulateExecution(trajectory, *, environment: str | None = "pipe",
                      settle: float = 0.5, meshcat=None, record: bool = True,
                      start_time: float = 0.0, **kwargs) -> dict:
    """Runs the PD+ execution of ``trajectory`` from its first sample (the
    arm placed there), from simulation time ``start_time`` (s) until
    ``settle`` s after its end; returns the logs (times from
    ``start_time``) and the plant under "plant". With ``meshcat`` and
    ``record`` the run is recorded and published as an animation; with
    ``record=False`` it only adds to a recording that is already running."""
    from pydrake.systems.analysis import Simulator

    if not (is_real(settle) and math.isfinite(settle) and settle >= 0):
        raise ValueError(f"settle: must be a finite time ≥ 0 s, got "
                         f"{settle!r}")
    execution = MakeExecutionDiagram(trajectory, environment=environment,
                                     meshcat=meshcat, start_time=start_time,
                                     **kwargs)
    simulator = Simulator(execution.diagram)
    context = simulator.get_mutable_context()
    context.SetTime(start_time)
    plant_context = execution.plant.GetMyMutableContextFromRoot(context)
    execution.plant.SetPositions(plant_context, trajectory.q[0])
    execution.plant.SetVelocities(plant_context, trajectory.dq[0])
    recording = execution.visualizer is not None and record
    if recording:
        execution.visualizer.StartRecording()
    simulator.Initialize()
    simulator.AdvanceTo(start_time + float(trajectory.t[-1]) + settle)
    if recording:
        execution.visualizer.PublishRecording()
    logs = execution.logs(context)
    logs["plant"] = execution.plant
    return logs


def tracking_error(logs) -> dict:
    """Joint tracking error of an execution (rad): RMS over all joints and
    samples, and the largest absolute error."""
    _, state = logs["state"]
    _, reference = logs["reference"]
    n = min(len(state), len(reference))
    error = reference[:n, :NUM_JOINTS] - state[:n, :NUM_JOINTS]
    return {"rms_rad": float(np.sqrt(np.mean(error ** 2))),
            "max_rad": float(np.max(np.abs(error)))}


def tcp_velocities(plant, state, indices) -> np.ndarray:
    """TCP linear velocities v_WT (m/s, (len(indices), 3)) at the given
    samples of a logged state (N, 14)."""
    context = plant.CreateDefaultContext()
    out = np.zeros((len(indices), 3))
    for row, k in enumerate(indices):
        plant.SetPositions(context, state[k, :NUM_JOINTS])
        out[row] = tcp_jacobian(plant, context)[:3] @ state[k, NUM_JOINTS:]
    return out


def touchdowns(logs, plant, normal, *, threshold: float = 2.0,
               min_gap: float = 0.5, window=(0.0, 0.2)) -> list[dict]:
    """The touch-downs of a logged run (``detect_touchdowns`` on the
    tool's contact force, ``threshold`` N): for each, the time, the approach
    speed along ``normal`` (m/s, at the last sample before contact) and the
    peak contact force (N) in ``window`` (s) after it."""
    t, wrench = logs["wrench"]
    _, state = logs["state"]
    indices = detect_touchdowns(t, wrench[:, :3], threshold=threshold,
                                min_gap=min_gap)
    before = np.maximum(indices - 1, 0)
    speeds = touchdown_speeds(tcp_velocities(plant, state, before),
                              normal, np.arange(len(before)))
    peaks = peak_forces(t, wrench[:, :3], t[indices], window=window)
    return [{"time_s": float(t[k]), "approach_speed_mps": float(v),
             "peak_force_N": float(f)}
            for k, v, f in zip(indices, speeds, peaks)]

"""The simulated world that teaching and execution share: the plant with
the FR3, the wiping tool and a rigid environment (table or pipe) from
``models/``, its SceneGraph, the tool's contact wrench, and log reading.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (AddMultibodyPlantSceneGraph, ContactModel,
                                     ContactResults)
from pydrake.systems.framework import LeafSystem

from kinteach_drake.robot import model

# The pipe of the wiping task (models/pipe.sdf): axis along world y through
# PIPE_AXIS_POINT, radius PIPE_RADIUS. The tool tip radius is the tip sphere
# of models/wiping_tool.sdf.
PIPE_AXIS_POINT = np.array([0.5, 0.0, 0.20])  # m
PIPE_RADIUS = 0.05  # m
TOOL_TIP_RADIUS = 0.01  # m
TABLE_TOP_HEIGHT = 0.10  # m, models/table.sdf placed with its top here
TABLE_CENTER = np.array([0.5, 0.0, TABLE_TOP_HEIGHT])
ENVIRONMENTS = (None, "table", "pipe")


def AddEnvironment(plant, environment: str | None):
    """Welds the rigid ``environment`` (None, "table" or "pipe") from
    models/ into the plant; returns its model instance (or None)."""
    if environment not in ENVIRONMENTS:
        raise ValueError(
            f"environment: must be one of {ENVIRONMENTS}, got {environment!r}")
    if environment is None:
        return None
    parser = model.ConfigureParser(Parser(plant))
    (instance,) = parser.AddModels(
        url=f"package://{model.PACKAGE_NAME}/{environment}.sdf")
    X_WE = RigidTransform(PIPE_AXIS_POINT if environment == "pipe"
                          else TABLE_CENTER)
    plant.WeldFrames(plant.world_frame(),
                     plant.GetFrameByName(environment, instance), X_WE)
    return instance


def check_period(name: str, value: float) -> None:
    """ValueError naming ``name`` unless ``value`` is a finite time > 0 s."""
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name}: must be > 0 s, got {value}")


def AddWorld(builder, environment: str | None, *, time_step: float,
             log_period: float):
    """The plant (discrete, ``time_step`` s, point contact) with the FR3,
    the wiping tool and the rigid ``environment``, finalized, and its
    SceneGraph: the world that teaching and execution share. Checks first
    that ``time_step`` and the builder's ``log_period`` are times > 0 s."""
    check_period("time_step", time_step)
    check_period("log_period", log_period)
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    plant.set_contact_model(ContactModel.kPoint)
    model.AddFr3(plant)
    AddEnvironment(plant, environment)
    plant.Finalize()
    return plant, scene_graph


def AddToolContactWrench(builder, plant):
    """Adds a ``ToolContactWrench`` named "tool_contact_wrench", wired to
    the plant's contact results and body poses; returns it."""
    wrench = builder.AddNamedSystem("tool_contact_wrench",
                                    ToolContactWrench(plant))
    builder.Connect(plant.get_contact_results_output_port(),
                    wrench.GetInputPort("contact_results"))
    builder.Connect(plant.get_body_poses_output_port(),
                    wrench.GetInputPort("body_poses"))
    return wrench


def read_logs(loggers, root_context) -> dict:
    """{name: (t (N,), data (N, n))} of every ``VectorLogSink`` in
    ``loggers`` (copies)."""
    out = {}
    for name, sink in loggers.items():
        log = sink.FindLog(root_context)
        out[name] = (log.sample_times().copy(), log.data().T.copy())
    return out


class ToolContactWrench(LeafSystem):
    """The contact wrench the environment exerts on the wiping tool, world
    frame, force first: (f (N), m about the TCP (N·m)), summed over the
    tool body's point contacts (our plants use point contact only).

    Sampled every ``period`` s into discrete state (like a 1 kHz F/T
    reading), so that its consumers (loggers, the operator) share one
    evaluation per sample.
    """

    def __init__(self, plant, period: float = 0.001):
        LeafSystem.__init__(self)
        check_period("period", period)
        self._tool = plant.GetBodyByName(model.TOOL_MODEL_NAME).index()
        self._p_BT = model.GetTcpFrame(plant).GetFixedPoseInBodyFrame() \
            .translation()
        self._results = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults()))
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))
        self._wrench = self.DeclareDiscreteState(6)
        self.DeclareStateOutputPort("wrench", self._wrench)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _update(self, context, discrete_state):
        results = self._results.Eval(context)
        fx = fy = fz = mx = my = mz = 0.0
        count = results.num_point_pair_contacts()
        if count:
            X_WB = self._poses.Eval(context)[int(self._tool)]
            tx, ty, tz = X_WB.multiply(self._p_BT)
        for i in range(count):
            info = results.point_pair_contact_info(i)
            if info.bodyB_index() == self._tool:
                sign = 1.0
            elif info.bodyA_index() == self._tool:
                sign = -1.0
            else:
                continue
            f = info.contact_force()
            px, py, pz = info.contact_point()
            ax, ay, az = sign * f[0], sign * f[1], sign * f[2]
            rx, ry, rz = px - tx, py - ty, pz - tz
            fx, fy, fz = fx + ax, fy + ay, fz + az
            mx += ry * az - rz * ay
            my += rz * ax - rx * az
            mz += rx * ay - ry * ax
        discrete_state.set_value(self._wrench, [fx, fy, fz, mx, my, mz])

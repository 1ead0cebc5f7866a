"""Diagram builders: the simulated world for teaching (and, later,
execution) — MultibodyPlant with the FR3 and wiping tool, SceneGraph,
an optional rigid environment, the controller, the operator's hand force,
loggers and optional Meshcat.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (AddMultibodyPlantSceneGraph, ContactModel,
                                     ContactResults,
                                     ExternallyAppliedSpatialForce)
from pydrake.multibody.math import SpatialForce
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput
from pydrake.common.value import AbstractValue

from kinteach_drake import models
from kinteach_drake.controllers import (DIAGNOSTICS,
                                        ImpactAwareComplianceController,
                                        ImpactAwareParams)
from kinteach_drake.surfaces import Hyperplane, TangentPlaneAboveCylinder

# The pipe of the wiping task (models/pipe.sdf): axis along world y through
# PIPE_AXIS_POINT, radius PIPE_RADIUS. The tool tip radius is the tip sphere
# of models/wiping_tool.sdf.
PIPE_AXIS_POINT = np.array([0.5, 0.0, 0.20])  # m
PIPE_RADIUS = 0.05  # m
TOOL_TIP_RADIUS = 0.01  # m
TABLE_TOP_HEIGHT = 0.10  # m, models/table.sdf placed with its top here
TABLE_CENTER = np.array([0.5, 0.0, TABLE_TOP_HEIGHT])
ENVIRONMENTS = (None, "table", "pipe")


def PipeSurface() -> Hyperplane:
    """The damping surface of the pipe task: the plane tangent to the top
    of the pipe, raised by the tool-tip radius (ζ = 0 at touch-down)."""
    return TangentPlaneAboveCylinder(PIPE_AXIS_POINT, PIPE_RADIUS,
                                     tip_radius=TOOL_TIP_RADIUS)


def TableSurface() -> Hyperplane:
    """The damping surface of the table: its top raised by the tip radius."""
    return Hyperplane([0.0, 0.0, 1.0],
                      TABLE_CENTER + [0.0, 0.0, TOOL_TIP_RADIUS])


def AddEnvironment(plant, environment: str | None):
    """Welds the rigid ``environment`` (None, "table" or "pipe") from
    models/ into the plant; returns its model instance (or None)."""
    if environment not in ENVIRONMENTS:
        raise ValueError(
            f"environment: must be one of {ENVIRONMENTS}, got {environment!r}")
    if environment is None:
        return None
    parser = models.ConfigureParser(Parser(plant))
    (instance,) = parser.AddModels(
        url=f"package://{models.PACKAGE_NAME}/{environment}.sdf")
    X_WE = RigidTransform(PIPE_AXIS_POINT if environment == "pipe"
                          else TABLE_CENTER)
    plant.WeldFrames(plant.world_frame(),
                     plant.GetFrameByName(environment, instance), X_WE)
    return instance


def _check_period(name: str, value: float) -> None:
    """ValueError naming ``name`` unless ``value`` is a finite time > 0 s."""
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name}: must be > 0 s, got {value}")


def _AddWorld(builder, environment: str | None, *, time_step: float,
              log_period: float):
    """The plant (discrete, ``time_step`` s, point contact) with the FR3,
    the wiping tool and the rigid ``environment``, finalized, and its
    SceneGraph: the world that teaching and execution share. Checks first
    that ``time_step`` and the builder's ``log_period`` are times > 0 s."""
    _check_period("time_step", time_step)
    _check_period("log_period", log_period)
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    plant.set_contact_model(ContactModel.kPoint)
    models.AddFr3(plant)
    AddEnvironment(plant, environment)
    plant.Finalize()
    return plant, scene_graph


def _AddToolContactWrench(builder, plant):
    """Adds a ``ToolContactWrench`` named "tool_contact_wrench", wired to
    the plant's contact results and body poses; returns it."""
    wrench = builder.AddNamedSystem("tool_contact_wrench",
                                    ToolContactWrench(plant))
    builder.Connect(plant.get_contact_results_output_port(),
                    wrench.GetInputPort("contact_results"))
    builder.Connect(plant.get_body_poses_output_port(),
                    wrench.GetInputPort("body_poses"))
    return wrench


def _read_logs(loggers, root_context) -> dict:
    """{name: (t (N,), data (N, n))} of every ``VectorLogSink`` in
    ``loggers`` (copies)."""
    out = {}
    for name, sink in loggers.items():
        log = sink.FindLog(root_context)
        out[name] = (log.sample_times().copy(), log.data().T.copy())
    return out


class TcpForceSource(LeafSystem):
    """A scripted hand force on the TCP: ``force(t)`` (N, world frame, 3)
    applied at the TCP of the wiping tool, as the plant's
    ``ExternallyAppliedSpatialForce`` input wants it (port
    ``spatial_forces``). The full simulated operator lives in
    ``kinteach_drake.operator``."""

    def __init__(self, plant, force):
        LeafSystem.__init__(self)
        if not callable(force):
            raise ValueError("force: must be a callable t -> (3,) N")
        self._force = force
        self._template = _tcp_force_template(plant)
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc, prerequisites_of_calc={self.time_ticket()})

    def _calc(self, context, output):
        f = np.asarray(self._force(context.get_time()), dtype=float)
        output.set_value([_tcp_force(self._template, f)])


_NO_MOMENT = np.zeros(3)  # N·m: the hand force acts at the TCP


def _tcp_force_template(plant):
    """An ``ExternallyAppliedSpatialForce`` on the wiping tool at its TCP
    (zero force), for ``_tcp_force``."""
    tool = plant.GetBodyByName(models.TOOL_MODEL_NAME)
    tcp = models.GetTcpFrame(plant)
    force = ExternallyAppliedSpatialForce()
    force.body_index = tool.index()
    force.p_BoBq_B = tcp.GetFixedPoseInBodyFrame().translation()
    return force


def _tcp_force(template, f_W):
    """``template`` (from ``_tcp_force_template``) set to the force f_W (N,
    world frame, no moment) and returned: it is updated in place, not
    copied, so give it to an output at once (``set_value`` copies it)."""
    template.F_Bq_W = SpatialForce(_NO_MOMENT, f_W)
    return template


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
        _check_period("period", period)
        self._tool = plant.GetBodyByName(models.TOOL_MODEL_NAME).index()
        self._p_BT = models.GetTcpFrame(plant).GetFixedPoseInBodyFrame() \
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


def _AddTeachingVisuals(builder, scene_graph, controller, meshcat,
                        environment, period):
    """MeshcatVisualizer, the damping region and normal of each plane, and
    the damping-force arrow."""
    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

    from kinteach_drake import visualization

    visualizer = MeshcatVisualizer.AddToBuilder(
        builder, scene_graph, meshcat,
        MeshcatVisualizerParams(publish_period=period))
    params = controller.params
    center = PIPE_AXIS_POINT if environment == "pipe" else TABLE_CENTER
    for i, surface in enumerate(params.surfaces):
        if isinstance(surface, Hyperplane):
            visualization.DrawDampingRegion(
                meshcat, surface, params.p_ths, center=center,
                path=f"/damping_region/{i}")
    if params.surfaces and params.method != "free":
        arrow = builder.AddNamedSystem(
            "damping_force_arrow", visualization.DampingForceArrow(
                meshcat, params.surfaces[0].evaluate(
                    np.zeros(3), np.zeros(3))[2], period=period))
        builder.Connect(controller.GetOutputPort("diagnostics"),
                        arrow.GetInputPort("diagnostics"))
        builder.Connect(controller.GetOutputPort("tcp_state"),
                        arrow.GetInputPort("tcp_state"))
    return visualizer


class _TimeFunction(LeafSystem):
    """Output ``value`` = f(t), a vector of ``size``."""

    def __init__(self, function, size: int):
        LeafSystem.__init__(self)
        if not callable(function):
            raise ValueError("function: must be a callable t -> values")
        self._function = function
        self.DeclareVectorOutputPort(
            "value", size, lambda context, out: out.SetFromVector(
                np.asarray(function(context.get_time()), dtype=float)
                .reshape(size)), prerequisites_of_calc={self.time_ticket()})


class StateSensor(LeafSystem):
    """A joint-state measurement as the FR3's interface delivers it: q
    quantized to ``q_resolution`` (rad), q̇ with white Gaussian noise of
    ``v_noise`` (rad/s; one draw per ``period`` s, seeded, so the same
    sample always reads the same), and NaN on every channel during the
    ``faults`` intervals [(t_start, t_end), ...] (s) — for fault and noise
    tests. Input ``state`` (14), output ``measured`` (14), a direct
    feedthrough (so that initialization events see the measured state)."""

    def __init__(self, *, q_resolution: float = 0.0, v_noise: float = 0.0,
                 faults=(), seed: int = 0, period: float = 0.001):
        LeafSystem.__init__(self)
        for name, value in (("q_resolution", q_resolution),
                            ("v_noise", v_noise)):
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: must be ≥ 0, got {value!r}")
        _check_period("period", period)
        self._resolution, self._noise = q_resolution, v_noise
        self._faults = _fault_intervals(faults)
        self._seed, self._period = int(seed), period
        self._draw = None  # (sample index, its noise): the last draw
        self._input = self.DeclareVectorInputPort("state", 14)
        self.DeclareVectorOutputPort("measured", 14, self._measure)

    def _measure(self, context, output):
        x = self._input.Eval(context).copy()
        t = context.get_time()
        if any(a <= t < b for a, b in self._faults):
            x[:] = np.nan
        else:
            if self._resolution > 0:
                x[:7] = np.round(x[:7] / self._resolution) * self._resolution
            if self._noise > 0:
                x[7:] += self._velocity_noise(int(round(t / self._period)))
        output.SetFromVector(x)

    def _velocity_noise(self, sample: int) -> np.ndarray:
        """The q̇ noise (rad/s, 7) of ``sample``: seeded by (seed, sample),
        and kept for the evaluations of the same sample."""
        if self._draw is None or self._draw[0] != sample:
            rng = np.random.default_rng([self._seed, sample])
            self._draw = (sample, self._noise * rng.standard_normal(7))
        return self._draw[1]


def _fault_intervals(faults) -> list:
    """``faults`` as [(t_start, t_end), ...] floats (s); ValueError unless
    each is a pair with a finite t_start < t_end."""
    intervals = []
    for fault in faults:
        try:
            a, b = (float(value) for value in fault)
        except (TypeError, ValueError):
            a = b = None
        if a is None or not (np.isfinite(a) and a < b):
            raise ValueError(f"faults: expected (t_start, t_end) pairs with "
                             f"t_start < t_end (s), got {fault!r}")
        intervals.append((a, b))
    return intervals


@dataclasses.dataclass
class TeachingDiagram:
    """Handles to the parts of a teaching diagram.

    ``loggers`` maps a signal name to its ``VectorLogSink``: ``state``
    (q, v), ``torque`` (commanded, N·m), ``tcp_state`` (p_WT m, v_WT m/s,
    ω_WT rad/s, R_WT row-major), ``diagnostics`` (ζ, ζ̇, d*, f_IMP, ϱ, fault, saturated;
    see the controller), ``wrench`` (contact wrench on the tool, world
    frame, force first), ``hand_force`` (operator force, N, when an operator
    is present).
    """

    diagram: object
    plant: object
    scene_graph: object
    controller: ImpactAwareComplianceController
    operator: object | None
    loggers: dict
    meshcat: object | None = None
    visualizer: object | None = None

    def logs(self, root_context) -> dict:
        """{name: (t (N,), data (N, n))} of every logger; the diagnostics
        are also split into one entry per name (``zeta``, ``d_star``, ...,
        each (t, (N,)))."""
        out = _read_logs(self.loggers, root_context)
        t, values = out["diagnostics"]
        for i, name in enumerate(DIAGNOSTICS):
            out[name] = (t, values[:, i].copy())
        return out

    def demonstration(self, root_context, meta=None):
        """The logged run as a ``recording.Demonstration`` (state, torque
        and the tool's contact wrench) with ``meta``."""
        from kinteach_drake.recording import Demonstration

        return Demonstration.from_vector_logs(
            self.loggers["state"].FindLog(root_context),
            torque_log=self.loggers["torque"].FindLog(root_context),
            wrench_log=self.loggers["wrench"].FindLog(root_context),
            meta=meta)

    def SetInitialState(self, root_context, q, v=None):
        """Sets the arm's initial joint positions q (rad) and velocities v
        (rad/s, default zero)."""
        q = np.asarray(q, dtype=float)
        v = np.zeros(7) if v is None else np.asarray(v, dtype=float)
        if q.shape != (7,) or v.shape != (7,) or not np.all(
                np.isfinite(q)) or not np.all(np.isfinite(v)):
            raise ValueError("q, v: expected 7 finite values each")
        plant_context = self.plant.GetMyMutableContextFromRoot(root_context)
        self.plant.SetPositions(plant_context, q)
        self.plant.SetVelocities(plant_context, v)


def MakeTeachingDiagram(*, params: ImpactAwareParams = ImpactAwareParams(),
                        environment: str | None = None,
                        operator=None, hand_force=None, sensor=None,
                        surface_motion=None,
                        meshcat=None, meshcat_period: float = 1 / 64,
                        time_step: float = 0.001,
                        log_period: float = 0.001) -> TeachingDiagram:
    """Builds the teaching world.

    Args:
        params: the controller's parameters (surfaces, method, gains).
        environment: None, "table" or "pipe" (rigid, with contact geometry).
        operator: a factory ``plant -> LeafSystem`` for the hand-force
            source; the system must have an abstract output port
            ``spatial_forces`` (list of ExternallyAppliedSpatialForce) and may
            have an input port ``tcp_state`` (connected to the controller's
            TCP state, 18: p_WT, v_WT, ω_WT, R_WT) and ``contact_wrench``
            (the tool's contact wrench, 6) and a vector output ``hand_force`` (logged).
        hand_force: shorthand for a scripted force ``t -> (3,) N`` on the TCP
            (``TcpForceSource``); give at most one of operator, hand_force.
        sensor: an optional system between the plant's state and the
            controller (input ``state``, output ``measured``, 14 each; e.g.
            ``StateSensor`` for noise, quantization and faults).
        surface_motion: optional ``t -> offsets`` (m, one per surface): how
            far each surface has moved along its normal at time t (s),
            wired to the controller's ``surface_offset`` input.
        meshcat: a ``pydrake.geometry.Meshcat`` to visualise in, or None.
        meshcat_period: Meshcat publishing (and recording) period, s.
        time_step: plant step, s (discrete plant; 1 ms like the FR3 loop).
        log_period: logger sampling period, s.
    """
    if operator is not None and hand_force is not None:
        raise ValueError("operator, hand_force: give at most one of them")
    builder = DiagramBuilder()
    plant, scene_graph = _AddWorld(builder, environment, time_step=time_step,
                                   log_period=log_period)

    controller = builder.AddNamedSystem(
        "controller", ImpactAwareComplianceController(plant, params))
    if sensor is None:
        builder.Connect(plant.get_state_output_port(),
                        controller.GetInputPort("fr3.state"))
    else:
        builder.AddNamedSystem("sensor", sensor)
        builder.Connect(plant.get_state_output_port(),
                        sensor.GetInputPort("state"))
        builder.Connect(sensor.GetOutputPort("measured"),
                        controller.GetInputPort("fr3.state"))
    builder.Connect(controller.GetOutputPort("fr3.actuation"),
                    plant.get_actuation_input_port())
    if surface_motion is not None:
        if not params.surfaces:
            raise ValueError("surface_motion: the controller has no surfaces")
        motion = builder.AddNamedSystem("surface_motion", _TimeFunction(
            surface_motion, len(params.surfaces)))
        builder.Connect(motion.get_output_port(),
                        controller.GetInputPort("surface_offset"))

    loggers = {
        "state": LogVectorOutput(plant.get_state_output_port(), builder,
                                 log_period),
        "torque": LogVectorOutput(controller.GetOutputPort("fr3.actuation"),
                                  builder, log_period),
        "tcp_state": LogVectorOutput(controller.GetOutputPort("tcp_state"),
                                     builder, log_period),
    }
    loggers["diagnostics"] = LogVectorOutput(
        controller.GetOutputPort("diagnostics"), builder, log_period)

    wrench = _AddToolContactWrench(builder, plant)
    loggers["wrench"] = LogVectorOutput(wrench.GetOutputPort("wrench"),
                                        builder, log_period)

    source = None
    if hand_force is not None:
        source = TcpForceSource(plant, hand_force)
    elif operator is not None:
        source = operator(plant)
    if source is not None:
        builder.AddNamedSystem("operator", source)
        builder.Connect(source.GetOutputPort("spatial_forces"),
                        plant.get_applied_spatial_force_input_port())
        if source.HasInputPort("tcp_state"):
            builder.Connect(controller.GetOutputPort("tcp_state"),
                            source.GetInputPort("tcp_state"))
        if source.HasInputPort("contact_wrench"):
            builder.Connect(wrench.GetOutputPort("wrench"),
                            source.GetInputPort("contact_wrench"))
        if source.HasOutputPort("hand_force"):
            loggers["hand_force"] = LogVectorOutput(
                source.GetOutputPort("hand_force"), builder, log_period)

    visualizer = None
    if meshcat is not None:
        visualizer = _AddTeachingVisuals(builder, scene_graph, controller,
                                         meshcat, environment, meshcat_period)
    diagram = builder.Build()
    diagram.set_name("teaching")
    return TeachingDiagram(diagram=diagram, plant=plant,
                           scene_graph=scene_graph, controller=controller,
                           operator=source, loggers=loggers, meshcat=meshcat,
                           visualizer=visualizer)

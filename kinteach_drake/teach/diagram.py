"""The teaching diagram (paper §IV, §VI): the shared world (FR3, wiping
tool, optional rigid environment and scene objects, SceneGraph), the
impact-aware controller (wired to SceneGraph when it marks scene
geometries), the operator's hand, an optional state sensor, loggers and
optional Meshcat.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from kinteach_drake.robot import (FR3_MODEL_NAME, NUM_JOINTS,
                                  SharedFr3Plant, world)
from kinteach_drake.teach.controller import (DIAGNOSTICS,
                                             ImpactAwareComplianceController,
                                             ImpactAwareParams)
from kinteach_drake.teach.hand import ConnectHand, TcpForceSource
from kinteach_drake.teach.surfaces import Hyperplane


def _AddTeachingVisuals(builder, plant, scene_graph, controller, meshcat,
                        environment, period):
    """MeshcatVisualizer, the damping region and normal of each plane, the
    damping region of each marked scene geometry at rest, and the
    damping-force arrow."""
    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

    from kinteach_drake.teach import visualization

    visualizer = MeshcatVisualizer.AddToBuilder(
        builder, scene_graph, meshcat,
        MeshcatVisualizerParams(publish_period=period))
    params = controller.params
    center = (world.PIPE_AXIS_POINT if environment == "pipe"
              else world.TABLE_CENTER)
    for i, surface in enumerate(params.surfaces):
        if isinstance(surface, Hyperplane):
            visualization.DrawDampingRegion(
                meshcat, surface, params.p_ths, center=center,
                path=f"/damping_region/{i}")
        elif surface.from_scene:
            for j, geometry in enumerate(surface.geometries(plant,
                                                            scene_graph)):
                visualization.DrawSceneRegion(
                    meshcat, geometry, params.p_ths,
                    path=f"/damping_region/{i}/{j}")
    if params.surfaces and params.method != "free":
        # Drawn along the nearest surface's normal (from the diagnostics);
        # the first analytic surface's normal until one is known.
        first = next((s for s in params.surfaces if not s.from_scene), None)
        normal = (first.evaluate(np.zeros(3), np.zeros(3))[2]
                  if first is not None else np.array([0.0, 0.0, 1.0]))
        arrow = builder.AddNamedSystem(
            "damping_force_arrow", visualization.DampingForceArrow(
                meshcat, normal, period=period))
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
        world.check_period("period", period)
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
    (the FR3's q, v), ``torque`` (commanded, N·m), ``tcp_state`` (p_WT m,
    v_WT m/s, ω_WT rad/s, R_WT row-major), ``diagnostics`` (ζ, ζ̇, d*,
    f_IMP, ϱ, fault, saturated, and the nearest surface's normal n; see
    the controller), ``wrench`` (contact wrench on the tool, world frame,
    force first), ``hand_force`` (operator force, N, when an operator is
    present), ``plant_state`` (the whole plant's state, when scene objects
    move). ``scene`` holds the diagram's scene objects.
    """

    diagram: object
    plant: object
    scene_graph: object
    controller: ImpactAwareComplianceController
    operator: object | None
    loggers: dict
    meshcat: object | None = None
    visualizer: object | None = None
    scene: tuple = ()

    def logs(self, root_context) -> dict:
        """{name: (t (N,), data (N, n))} of every logger; the diagnostics
        are also split into one entry per name (``zeta``, ``d_star``, ...,
        each (t, (N,)))."""
        out = world.read_logs(self.loggers, root_context)
        t, values = out["diagnostics"]
        for i, name in enumerate(DIAGNOSTICS):
            out[name] = (t, values[:, i].copy())
        return out

    def SetInitialState(self, root_context, q, v=None):
        """Sets the arm's initial joint positions q (rad) and velocities v
        (rad/s, default zero)."""
        q = np.asarray(q, dtype=float)
        v = np.zeros(NUM_JOINTS) if v is None else np.asarray(v, dtype=float)
        if q.shape != (NUM_JOINTS,) or v.shape != (NUM_JOINTS,) or not np.all(
                np.isfinite(q)) or not np.all(np.isfinite(v)):
            raise ValueError(
                "q, v: expected 7 finite values each (rad, rad/s)")
        plant_context = self.plant.GetMyMutableContextFromRoot(root_context)
        if self.plant.num_positions() == NUM_JOINTS:
            self.plant.SetPositions(plant_context, q)
            self.plant.SetVelocities(plant_context, v)
        else:  # moving scene objects: the FR3's part, and their motion
            fr3 = self.plant.GetModelInstanceByName(FR3_MODEL_NAME)
            self.plant.SetPositions(plant_context, fr3, q)
            self.plant.SetVelocities(plant_context, fr3, v)
            world.SetSceneState(self.plant, plant_context, self.scene,
                                root_context.get_time())


def MakeTeachingDiagram(*, params: ImpactAwareParams = ImpactAwareParams(),
                        environment: str | None = None,
                        operator=None, hand_force=None, sensor=None,
                        surface_motion=None, scene=(),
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
            (the tool's contact wrench, 6) and a vector output
            ``hand_force`` (logged).
        hand_force: shorthand for a scripted force ``t -> (3,) N`` on the TCP
            (``TcpForceSource``); give at most one of operator, hand_force.
        sensor: an optional system between the plant's state and the
            controller (input ``state``, output ``measured``, 14 each; e.g.
            ``StateSensor`` for noise, quantization and faults).
        surface_motion: optional ``t -> offsets`` (m, one per surface): how
            far each analytic surface has moved along its normal at time t
            (s), wired to the controller's ``surface_offset`` input (a
            ``SceneSurface`` moves with its body instead).
        scene: scene objects (``robot.SceneObject``s, e.g. from
            ``robot.sphere_object``) added to the world; mark them for the
            controller with ``teach.SceneSurface(name)`` in ``params``.
            Moving ones follow their prescribed motion (and the plant then
            has more than the FR3's degrees of freedom).
        meshcat: a ``pydrake.geometry.Meshcat`` to visualise in, or None.
        meshcat_period: Meshcat publishing (and recording) period, s.
        time_step: plant step, s (discrete plant; 1 ms like the FR3 loop).
        log_period: logger sampling period, s.
    """
    if operator is not None and hand_force is not None:
        raise ValueError("operator, hand_force: give at most one of them")
    builder = DiagramBuilder()
    scene = world.check_scene(scene)
    plant, scene_graph = world.AddWorld(builder, environment,
                                        time_step=time_step,
                                        log_period=log_period, scene=scene)
    extra = plant.num_positions() != NUM_JOINTS  # moving scene objects
    # The FR3's own state; the controller's model is the FR3 alone (the
    # same model as the plant's arm) when the plant holds more.
    arm_state = (plant.get_state_output_port(
        plant.GetModelInstanceByName(FR3_MODEL_NAME)) if extra
        else plant.get_state_output_port())
    controller = builder.AddNamedSystem(
        "controller", ImpactAwareComplianceController(
            SharedFr3Plant() if extra else plant, params,
            scene_graph=scene_graph, scene_plant=plant))
    if controller.HasInputPort("scene_query"):
        builder.Connect(scene_graph.get_query_output_port(),
                        controller.GetInputPort("scene_query"))
    if controller.HasInputPort("scene_state"):
        builder.Connect(plant.get_state_output_port(),
                        controller.GetInputPort("scene_state"))
    if sensor is None:
        builder.Connect(arm_state, controller.GetInputPort("fr3.state"))
    else:
        builder.AddNamedSystem("sensor", sensor)
        builder.Connect(arm_state, sensor.GetInputPort("state"))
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
        "state": LogVectorOutput(arm_state, builder, log_period),
        "torque": LogVectorOutput(controller.GetOutputPort("fr3.actuation"),
                                  builder, log_period),
        "tcp_state": LogVectorOutput(controller.GetOutputPort("tcp_state"),
                                     builder, log_period),
    }
    loggers["diagnostics"] = LogVectorOutput(
        controller.GetOutputPort("diagnostics"), builder, log_period)
    if extra:
        loggers["plant_state"] = LogVectorOutput(
            plant.get_state_output_port(), builder, log_period)

    wrench = world.AddToolContactWrench(builder, plant)
    loggers["wrench"] = LogVectorOutput(wrench.GetOutputPort("wrench"),
                                        builder, log_period)

    source = None
    if hand_force is not None:
        source = TcpForceSource(plant, hand_force)
    elif operator is not None:
        source = operator(plant)
    if source is not None:
        hand_force = ConnectHand(
            builder, plant, source,
            tcp_state=lambda: controller.GetOutputPort("tcp_state"),
            contact_wrench=wrench.GetOutputPort("wrench"))
        if hand_force is not None:
            loggers["hand_force"] = LogVectorOutput(hand_force, builder,
                                                    log_period)

    visualizer = None
    if meshcat is not None:
        visualizer = _AddTeachingVisuals(builder, plant, scene_graph,
                                         controller, meshcat, environment,
                                         meshcat_period)
    diagram = builder.Build()
    diagram.set_name("teaching")
    return TeachingDiagram(diagram=diagram, plant=plant,
                           scene_graph=scene_graph, controller=controller,
                           operator=source, loggers=loggers, meshcat=meshcat,
                           visualizer=visualizer, scene=scene)

"""Execution of a time-optimal reference (paper §V-D, §VI-C): a joint-space
PD+ controller, the execution diagram, and what to report about a run.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from kinteach_drake import metrics, scenarios
from kinteach_drake.errors import is_real
from kinteach_drake.kinematics import tcp_jacobian
from kinteach_drake.models import NUM_JOINTS, Fr3Limits

# Franka's joint-impedance example stiffness, N·m/rad.
DEFAULT_KP = (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0)


def MatchedDamping(M, sqrt_kp, ratio: float = 1.0) -> np.ndarray:
    """K_d(q) = ζ(M^½ K_p^½ + K_p^½ M^½) (N·m·s/rad, 7×7 SPD): damping of
    the error dynamics M ë + K_d ė + K_p e = 0 matched to the mass matrix
    in the matrix sense (critical for ζ = 1 when K_p ∝ M), the
    factorization design of Albu-Schäffer et al. (2003) in joint space.

    A constant diagonal K_d cannot be right for every posture: where joints
    1 and 3 align (q2 ≈ 0) their difference is a mode of only ≈ 0.02 kg·m²,
    and the diagonal damping of the ready pose (≈ 35–48 N·m·s/rad) makes
    the 1 kHz loop oscillate at the Nyquist frequency (K_d·T/m > 2). Our
    model, like the URDF, has no reflected rotor inertia, which on the real
    FR3 masks this."""
    values, vectors = np.linalg.eigh(M)
    root = (vectors * np.sqrt(np.maximum(values, 0.0))) @ vectors.T
    half = root * sqrt_kp[None, :]
    return ratio * (half + half.T)


def _gains(values, name):
    gains = np.asarray(values, dtype=float)
    if gains.shape != (NUM_JOINTS,) or not np.all(np.isfinite(gains)) or \
            np.any(gains < 0):
        raise ValueError(f"{name}: expected 7 finite gains ≥ 0, got "
                         f"{values!r}")
    return gains


class JointPdPlusController(LeafSystem):
    """PD+ joint control (Paden & Panja 1988) at a fixed rate:

        τ = M(q)q̈_ref + C(q, q̇)q̇_ref + g(q) + K_p(q_ref − q) + K_d(q̇_ref − q̇),

    with K_p diagonal (default: Franka's joint-impedance example stiffness)
    and K_d either the given diagonal or, by default, ``MatchedDamping``
    (symmetric positive definite in every posture, so the PD+ argument
    holds).

    Ports: input ``fr3.state`` (q, v: 14), input ``reference`` (21: q_ref
    rad, q̇_ref rad/s, q̈_ref rad/s²), output ``fr3.actuation`` (7 N·m, held
    between updates; clipped to the effort limits). C(q, q̇)q̇_ref comes from
    two bias terms, ¼[b(q̇ + q̇_ref) − b(q̇ − q̇_ref)] (Christoffel C).
    """

    def __init__(self, plant: MultibodyPlant, kp=DEFAULT_KP, kd=None, *,
                 period: float = 0.001):
        LeafSystem.__init__(self)
        if not isinstance(plant, MultibodyPlant) or not plant.is_finalized():
            raise ValueError("plant: must be a finalized MultibodyPlant")
        kp = _gains(kp, "kp")
        kd = None if kd is None else _gains(kd, "kd")
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period: must be > 0 s, got {period!r}")
        self.kp, self.kd = kp, kd
        self._sqrt_kp = np.sqrt(kp)
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self._effort = Fr3Limits.from_plant(plant).effort
        self._state = self.DeclareVectorInputPort("fr3.state", 2 * NUM_JOINTS)
        self._reference = self.DeclareVectorInputPort("reference",
                                                      3 * NUM_JOINTS)
        self._tau = self.DeclareDiscreteState(NUM_JOINTS)
        self.DeclareStateOutputPort("fr3.actuation", self._tau)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _update(self, context, discrete_state):
        x = self._state.Eval(context)
        reference = self._reference.Eval(context)
        q, v = x[:NUM_JOINTS], x[NUM_JOINTS:]
        q_ref, v_ref, a_ref = (reference[:7], reference[7:14],
                               reference[14:])
        plant, ctx = self._plant, self._context
        plant.SetPositions(ctx, q)
        M = plant.CalcMassMatrix(ctx)
        g = -plant.CalcGravityGeneralizedForces(ctx)
        plant.SetVelocities(ctx, v + v_ref)
        b1 = plant.CalcBiasTerm(ctx)
        plant.SetVelocities(ctx, v - v_ref)
        b2 = plant.CalcBiasTerm(ctx)
        tau = M @ a_ref + 0.25 * (b1 - b2) + g + self.kp * (q_ref - q) \
            + (self.kd * (v_ref - v) if self.kd is not None else
               MatchedDamping(M, self._sqrt_kp) @ (v_ref - v))
        discrete_state.set_value(self._tau, np.minimum(
            np.maximum(tau, -self._effort), self._effort))


class ReferenceStreamer(LeafSystem):
    """Streams a sampled reference (t, q, q̇, q̈ at a fixed rate) as a
    zero-order hold, as a real 1 kHz joint controller receives it, from
    ``start_time`` (s) of the simulation on; after the last sample the end
    state is held. Output ``reference`` (21)."""

    def __init__(self, trajectory, start_time: float = 0.0):
        LeafSystem.__init__(self)
        if not (is_real(start_time) and math.isfinite(start_time)):
            raise ValueError(f"start_time: must be a finite time (s), got "
                             f"{start_time!r}")
        self._start = float(start_time)
        t = np.asarray(trajectory.t, dtype=float)
        if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or \
                np.any(np.diff(t) <= 0):
            raise ValueError("trajectory: t must be strictly increasing")
        self._t = t
        columns = []
        for name in ("q", "dq", "ddq"):
            values = np.asarray(getattr(trajectory, name), dtype=float)
            if values.shape != (t.size, NUM_JOINTS) or \
                    not np.all(np.isfinite(values)):
                raise ValueError(
                    f"trajectory: {name} must be {t.size}×{NUM_JOINTS} "
                    f"finite values (one row per sample of t), got shape "
                    f"{values.shape}")
            columns.append(values)
        self._values = np.hstack(columns)
        end = self._values[-1].copy()
        end[14:] = 0.0
        self._end = end
        self.DeclareVectorOutputPort("reference", 3 * NUM_JOINTS, self._calc,
                                     prerequisites_of_calc={
                                         self.time_ticket()})

    def _calc(self, context, output):
        time = context.get_time() - self._start
        if time > self._t[-1]:
            output.SetFromVector(self._end)
            return
        k = int(np.searchsorted(self._t, time + 1e-9, side="right")) - 1
        output.SetFromVector(self._values[max(k, 0)])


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
        return scenarios._read_logs(self.loggers, root_context)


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
    plant, scene_graph = scenarios._AddWorld(
        builder, environment, time_step=time_step, log_period=log_period)
    controller = builder.AddNamedSystem(
        "pd_plus", JointPdPlusController(plant, kp, kd))
    streamer = builder.AddNamedSystem(
        "reference", ReferenceStreamer(trajectory, start_time))
    builder.Connect(plant.get_state_output_port(),
                    controller.GetInputPort("fr3.state"))
    builder.Connect(streamer.get_output_port(),
                    controller.GetInputPort("reference"))
    builder.Connect(controller.GetOutputPort("fr3.actuation"),
                    plant.get_actuation_input_port())
    wrench = scenarios._AddToolContactWrench(builder, plant)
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
    """The touch-downs of a logged run (``metrics.detect_touchdowns`` on the
    tool's contact force, ``threshold`` N): for each, the time, the approach
    speed along ``normal`` (m/s, at the last sample before contact) and the
    peak contact force (N) in ``window`` (s) after it."""
    t, wrench = logs["wrench"]
    _, state = logs["state"]
    indices = metrics.detect_touchdowns(t, wrench[:, :3], threshold=threshold,
                                        min_gap=min_gap)
    before = np.maximum(indices - 1, 0)
    speeds = metrics.touchdown_speeds(tcp_velocities(plant, state, before),
                                      normal, np.arange(len(before)))
    peaks = metrics.peak_forces(t, wrench[:, :3], t[indices], window=window)
    return [{"time_s": float(t[k]), "approach_speed_mps": float(v),
             "peak_force_N": float(f)}
            for k, v, f in zip(indices, speeds, peaks)]

"""The teaching and execution loops, the same code for the simulated and
the real FR3 (anything that keeps ``hardware.contract``).

``teach_loop``: the impact-aware law (``teach.ImpactAwareComplianceController``)
in torque control. The robot compensates gravity itself (for the arm and
the configured load), so the command is the law's torque without its
gravity term, τ_cmd = τ_law(q, q̇) − g(q) (g of our model with the tool:
configure the tool as the robot's load), computed as the law on the model
in zero gravity (``TeachingLaw``). The torque-rate limit acts on
that command, the torque the robot checks, 1 ‰ under MAX_TORQUE_RATE.

``execute_loop``: a plan (``plan.Trajectory``, 1 kHz) after a jerk-limited
blend-in from the current pose to its first sample (``ruckig``), streamed
as joint positions (joint impedance) or as PD+ torques
(``execute.JointPdPlusController`` on the model in zero gravity: without
its gravity term).

Both log every cycle (the state as read, the command as written), pause
Python's garbage collector during the session, and end cleanly: on a stop
request (``should_stop``), on Ctrl-C (a SIGINT flag, so the loop ends at
a cycle boundary), or on a robot error, which is kept in the result with
the log up to it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import gc
import math
import signal
import threading
import time as wall

import numpy as np

from kinteach_drake import execute, robot
from kinteach_drake.errors import KinteachError
from kinteach_drake.execute.limits import REST_COMMANDS
from kinteach_drake.hardware.contract import (CYCLE, MAX_TORQUE_RATE,
                                              CollisionThresholds,
                                              JointPositions, RobotError,
                                              Torques)
from kinteach_drake.hardware.stepper import SystemStepper
from kinteach_drake.robot import NUM_JOINTS

# The torque-rate bound the loops keep on torque commands: 1 ‰ under the
# robot's, so that rounding cannot reach it (N·m/s).
COMMAND_TORQUE_RATE = 0.999 * MAX_TORQUE_RATE
# Collision thresholds of the loops by default: libfranka's example values
# raised for tasks in contact (a person's push while teaching, the press of
# a wipe while executing).
TEACH_THRESHOLD_SCALE = 3.0
EXECUTE_THRESHOLD_SCALE = 2.0


class _Log:
    """Per-cycle rows in arrays that double when full (no allocation per
    cycle but the rare doubling)."""

    def __init__(self, widths: dict, capacity: int = 4096):
        self._widths = widths
        self._data = {name: np.empty((capacity, width))
                      for name, width in widths.items()}
        self.n = 0

    def add(self, **rows):
        if self.n == len(next(iter(self._data.values()))):
            for name, array in self._data.items():
                self._data[name] = np.concatenate([array,
                                                   np.empty_like(array)])
        for name, row in rows.items():
            self._data[name][self.n] = row
        self.n += 1

    def __getitem__(self, name):
        array = self._data[name][:self.n]
        return array[:, 0] if self._widths[name] == 1 else array


def _state_log(capacity=4096, **extra):
    return _Log(dict(t=1, q=7, dq=7, tau_J=7, tau_ext=7, wrench=6, **extra),
                capacity)


def _log_state(log, state, **extra):
    log.add(t=state.time, q=state.q, dq=state.dq, tau_J=state.tau_J,
            tau_ext=state.tau_ext_hat_filtered, wrench=state.O_F_ext_hat_K,
            **extra)


def _demonstration(log, meta):
    from kinteach_drake.record import Demonstration

    if log.n < 4:
        return None
    t = log["t"] - log["t"][0]
    return Demonstration.from_arrays(
        t, log["q"], dq=log["dq"], tau=log["tau_J"], wrench=log["wrench"],
        tau_ext=log["tau_ext"], meta=meta)


@contextlib.contextmanager
def _session_guard():
    """Around a control session: Ctrl-C as a flag (``_sigint_flag``) and
    the garbage collector paused, as real-time Python loops do (a full
    collection can take tens of milliseconds; the loops' arrays are freed
    by reference counting, and reference cycles wait for the end)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        with _sigint_flag() as flag:
            yield flag
    finally:
        if enabled:
            gc.enable()


@contextlib.contextmanager
def _sigint_flag():
    """A dict whose "set" turns True on Ctrl-C (SIGINT) inside the block,
    instead of a KeyboardInterrupt in the middle of a cycle (main thread
    only; elsewhere the flag stays False)."""
    flag = {"set": False}
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum, frame):
        flag["set"] = True

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)


@functools.cache
def _gravity_free_fr3():
    """The FR3 with the tool, finalized, in zero gravity: a controller
    built on it computes its torque without the g(q) term (its M, C, J are
    the same), which is the torque a robot that compensates gravity itself
    wants. Shared read-only, like ``robot.SharedFr3Plant``."""
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    robot.AddFr3(plant, with_tool=True)
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))
    plant.Finalize()
    return plant


def _scene_model(scene):
    """(plant, scene_graph) holding the ``scene`` objects (welded
    ``robot.SceneObject``s), finalized: the geometry the law's
    SceneSurfaces read (its private query copies them once)."""
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    for item in scene:
        if not isinstance(item, robot.SceneObject) or item.axis is not None:
            raise ValueError("scene: expected robot.SceneObjects welded to "
                             f"the world, got {item!r}")
        robot.AddSceneObject(plant, item)
    plant.Finalize()
    return plant, scene_graph


class TeachingLaw:
    """The impact-aware law as a torque-control command (see the module
    docstring): ``command(q, dq)`` → τ_cmd = τ_law − g(q) (7, N·m), the rate
    limited to ``params.torque_rate_limit`` (N·m/s) if given and always to
    COMMAND_TORQUE_RATE. The law is initialized on its own context
    (``SystemStepper``: the held pose and posture) and then evaluated once
    per call on it (``CalcCommand``: the update's arithmetic without the
    framework's event dispatch), built on the FR3 model in zero gravity:
    eq. 3's g(q) is then zero and every other term unchanged (its M, C, J
    do not involve gravity; nor does the normal decoupling, which works
    on the command without its gravity compensation), so the law's output
    is the command itself, without a second model evaluation.
    ``start(q, dq)`` initializes it (the held pose and posture are those at
    the start). ``scene``: the ``robot.SceneObject``s (welded) whose
    geometry ``params``' SceneSurfaces mark (``load_surfaces``)."""

    def __init__(self, params, scene=()):
        from kinteach_drake.teach import (ImpactAwareComplianceController,
                                          ImpactAwareParams)

        if not isinstance(params, ImpactAwareParams):
            raise ValueError("params: must be a teach.ImpactAwareParams")
        params = params.validated()
        rate = COMMAND_TORQUE_RATE if params.torque_rate_limit is None \
            else min(params.torque_rate_limit, COMMAND_TORQUE_RATE)
        if not math.isclose(params.period, CYCLE):
            raise ValueError(f"params: period must be the robot's cycle "
                             f"{CYCLE} s, got {params.period}")
        self.params = params
        self._max_step = rate * CYCLE
        # The law's own rate limit would act on τ_law; the robot checks
        # τ_law − g, so the limit is applied here instead.
        scene_graph = scene_plant = None
        if scene:
            scene_plant, scene_graph = _scene_model(tuple(scene))
        self.controller = ImpactAwareComplianceController(
            _gravity_free_fr3(),
            dataclasses.replace(params, torque_rate_limit=None),
            scene_graph=scene_graph, scene_plant=scene_plant)
        self._stepper = SystemStepper(
            self.controller, {"fr3.state": np.zeros(2 * NUM_JOINTS)},
            "fr3.actuation")
        self._x = np.zeros(2 * NUM_JOINTS)
        self._previous = None
        self._diagnostics = None

    def start(self, q, dq) -> np.ndarray:
        """Initializes the law at (q, dq); returns its first command."""
        self._x[:NUM_JOINTS], self._x[NUM_JOINTS:] = q, dq
        self._stepper.set_input("fr3.state", self._x)
        tau = self._stepper.initialize()
        self._diagnostics = self.controller.GetOutputPort(
            "diagnostics").Eval(self._stepper.context).tolist()
        self._previous = np.zeros(NUM_JOINTS)
        return self._limit(tau)

    def command(self, q, dq) -> np.ndarray:
        """τ_cmd (7, N·m) at the measured (q rad, dq rad/s)."""
        x = self._x
        x[:NUM_JOINTS], x[NUM_JOINTS:] = q, dq
        tau, self._diagnostics = self.controller.CalcCommand(
            self._stepper.context, x)
        return self._limit(tau)

    def diagnostics(self) -> np.ndarray:
        """The law's diagnostics of the last command
        (``teach.DIAGNOSTICS``)."""
        return np.array(self._diagnostics)

    def _limit(self, tau):
        # minimum/maximum in place: np.clip costs ≈ 10 µs more per call.
        previous = self._previous
        np.minimum(np.maximum(tau, previous - self._max_step, out=tau),
                   previous + self._max_step, out=tau)
        self._previous = tau
        return tau


@dataclasses.dataclass
class LoopResult:
    """What a loop leaves.

    Attributes:
        recording: a ``record.Demonstration`` of every cycle (t from 0 at
            the first cycle, q, dq, tau = tau_J, wrench = O_F_ext_hat_K,
            tau_ext = tau_ext_hat_filtered), or None for fewer than 4
            cycles.
        error: the RobotError that stopped the robot, or None.
        ended: why the loop ended: "finished", "stopped" (a stop request or
            Ctrl-C) or "error".
        cycles: the number of cycles run.
        compute_s: (cycles,) the loop's own compute time per cycle (s,
            wall clock): the command, without the robot's read and write.
        compute_cpu_s: (cycles,) the same in this thread's CPU time (s):
            without the time the scheduler gave to other processes.
        extra: loop-specific results (the execution's tracking error and
            touch-downs).
    """

    recording: object
    error: RobotError | None
    ended: str
    cycles: int
    compute_s: np.ndarray
    compute_cpu_s: np.ndarray
    extra: dict = dataclasses.field(default_factory=dict)


def teach_loop(robot_, params, *, thresholds: CollisionThresholds | None
               = None, duration: float | None = None, should_stop=None,
               meta=None, scene=()) -> LoopResult:
    """Teaching with the impact-aware law ``params`` (a
    ``teach.ImpactAwareParams``) in torque control on ``robot_`` (a
    ``contract.Robot``) until ``duration`` s of robot time, a
    ``should_stop()`` that returns True (polled every 20 cycles: the
    Meshcat button), Ctrl-C, or a robot error. ``thresholds``: the
    collision thresholds (default libfranka's example values ×
    TEACH_THRESHOLD_SCALE). ``scene``: the objects ``params``'
    SceneSurfaces mark (``load_surfaces``). Returns the LoopResult (the
    recording's meta: ``meta`` plus the law's settings)."""
    if duration is not None and not (robot.is_real(duration) and math.isfinite(
            duration) and duration > 0):
        raise ValueError(f"duration: must be a time > 0 s, got {duration!r}")
    law = TeachingLaw(params, scene)
    if thresholds is None:
        thresholds = CollisionThresholds().scaled(TEACH_THRESHOLD_SCALE)
    robot_.set_collision_behavior(thresholds)
    from kinteach_drake.teach import DIAGNOSTICS

    log = _state_log(tau_d=NUM_JOINTS, diag=len(DIAGNOSTICS))
    compute = _Log({"s": 1, "cpu": 1})
    error, ended = None, "stopped"
    # The law is initialized (its held pose and posture) before the
    # session: the first cycle then costs what the others do.
    state = robot_.read_once()
    law.start(state.q, state.dq)
    control = robot_.start_torque_control()
    start = None
    with _session_guard() as interrupted:
        try:
            while True:
                state, _ = control.readOnce()
                began, began_cpu = wall.perf_counter(), wall.thread_time()
                if start is None:
                    start = state.time
                tau = law.command(state.q, state.dq)
                compute.add(s=wall.perf_counter() - began,
                            cpu=wall.thread_time() - began_cpu)
                finish = interrupted["set"] or (
                    duration is not None and state.time - start >= duration
                    - 0.5 * CYCLE) or (should_stop is not None and
                                       log.n % 20 == 0 and should_stop())
                control.writeOnce(Torques(tau, motion_finished=finish))
                _log_state(log, state, tau_d=tau, diag=law.diagnostics())
                if finish:
                    ended = "stopped" if interrupted["set"] or (
                        duration is None or state.time - start < duration
                        - 0.5 * CYCLE) else "finished"
                    break
        except RobotError as caught:
            error, ended = caught, "error"
            _stop_quietly(robot_)
    p = law.params
    result = _loop_result(
        log, compute, error, ended, thresholds, meta,
        source=f"kinteach robot teach ({robot_.name})", p_ths=p.p_ths,
        v_ths=p.v_ths, method=p.method,
        profile=p.profile.name if hasattr(p.profile, "name")
        else str(p.profile))
    result.extra["diagnostics"] = log["diag"].copy()
    result.extra["tau_d"] = log["tau_d"].copy()
    return result


def _loop_result(log, compute, error, ended, thresholds, meta, **settings
                 ) -> LoopResult:
    """The LoopResult of a session: the recording of ``log`` with the
    caller's ``meta``, the loop's ``settings``, the collision thresholds,
    how it ended and the robot's error line, and the compute times."""
    meta = dict(meta or {})
    meta.update(settings)
    meta.update({"collision_thresholds": dataclasses.asdict(thresholds),
                 "ended": ended})
    if error is not None:
        meta["error"] = error.line()
    return LoopResult(_demonstration(log, meta), error, ended, log.n,
                      compute["s"].copy(), compute["cpu"].copy())


def _stop_quietly(robot_):
    try:
        robot_.stop()
    except Exception:  # the robot is already stopped; nothing else to do
        pass


@dataclasses.dataclass(frozen=True)
class BlendIn:
    """Limits of the jerk-limited move (ruckig) from the current pose to a
    plan's first sample, as fractions of the FR3's limits
    (``robot.GetFr3Limits``): velocity, acceleration, jerk."""

    velocity_scale: float = 0.2
    acceleration_scale: float = 0.2
    jerk_scale: float = 0.02

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not (robot.is_real(value) and math.isfinite(value)
                    and 0 < value <= 1):
                raise ValueError(f"{field.name}: must be in (0, 1], got "
                                 f"{value!r}")


def blend_in(q_start, q_goal, dq_goal=None, ddq_goal=None, *,
             limits: BlendIn = BlendIn()):
    """The blend-in, sampled every CYCLE s: (q, dq, ddq), each (n, 7) (rad,
    rad/s, rad/s²), from rest at ``q_start`` to (``q_goal``, ``dq_goal``,
    ``ddq_goal``) (default at rest), a time-optimal jerk-limited motion
    (ruckig) under ``limits``, its duration a whole number of cycles. The
    first sample is ``q_start``; the goal is the sample after the last
    (the plan's first). Empty arrays when already there at rest."""
    try:
        from ruckig import (DurationDiscretization, InputParameter, Result,
                            Ruckig, Trajectory)
    except ImportError:
        raise KinteachError(
            "blend-in: needs the ruckig package (pip install "
            "'kinteach-drake[robot]')") from None

    q_start = np.asarray(q_start, dtype=float)
    q_goal = np.asarray(q_goal, dtype=float)
    zero = np.zeros(NUM_JOINTS)
    dq_goal = zero if dq_goal is None else np.asarray(dq_goal, float)
    ddq_goal = zero if ddq_goal is None else np.asarray(ddq_goal, float)
    for name, value in (("q_start", q_start), ("q_goal", q_goal),
                        ("dq_goal", dq_goal), ("ddq_goal", ddq_goal)):
        if value.shape != (NUM_JOINTS,) or not np.all(np.isfinite(value)):
            raise ValueError(f"{name}: expected 7 finite values")
    if np.array_equal(q_start, q_goal) and not dq_goal.any() and \
            not ddq_goal.any():
        return np.empty((0, NUM_JOINTS)), np.empty((0, NUM_JOINTS)), \
            np.empty((0, NUM_JOINTS))
    fr3 = robot.GetFr3Limits()
    generator = Ruckig(NUM_JOINTS, CYCLE)
    inp = InputParameter(NUM_JOINTS)
    inp.current_position = q_start.tolist()
    inp.current_velocity = zero.tolist()
    inp.current_acceleration = zero.tolist()
    inp.target_position = q_goal.tolist()
    inp.target_velocity = dq_goal.tolist()
    inp.target_acceleration = ddq_goal.tolist()
    inp.max_velocity = (limits.velocity_scale * fr3.velocity).tolist()
    inp.max_acceleration = (limits.acceleration_scale
                            * fr3.acceleration).tolist()
    inp.max_jerk = (limits.jerk_scale * fr3.jerk).tolist()
    inp.duration_discretization = DurationDiscretization.Discrete
    trajectory = Trajectory(NUM_JOINTS)
    try:
        result = generator.calculate(inp, trajectory)
    except RuntimeError as error:  # ruckig.RuckigError
        raise ValueError(f"blend-in: {str(error).strip()}") from None
    if result not in (Result.Working, Result.Finished):
        raise ValueError(f"blend-in: ruckig found no motion to the plan's "
                         f"first sample ({result})")
    n = int(round(trajectory.duration / CYCLE))
    samples = [trajectory.at_time(k * CYCLE) for k in range(n)]
    q, dq, ddq = (np.array([s[i] for s in samples]).reshape(n, NUM_JOINTS)
                  for i in range(3))
    return q, dq, ddq


def execute_loop(robot_, trajectory, *, mode: str = "position",
                 blend: BlendIn = BlendIn(), settle: float = 0.2,
                 thresholds: CollisionThresholds | None = None,
                 kp=execute.DEFAULT_KP, normal=(0.0, 0.0, 1.0),
                 meta=None) -> LoopResult:
    """Executes ``trajectory`` (a ``plan.Trajectory`` at 1 kHz) on
    ``robot_``: the blend-in from the current pose to rest at its first
    sample (``blend_in``; the start ``kinteach check`` assumes, held for
    REST_COMMANDS cycles), then the plan, then ``settle`` s holding its last
    sample; as joint positions (``mode="position"``, joint impedance) or
    as PD+ torques (``mode="torque"``, gains ``kp``, without gravity; the
    torque rate of the PD+ command is clipped to COMMAND_TORQUE_RATE, a
    safeguard of the controller: its feedback adds to the plan's own
    torque rate, which ``kinteach check`` bounds by the robot's limit).
    ``thresholds``: default libfranka's example values ×
    EXECUTE_THRESHOLD_SCALE. The commanded positions are not rate-limited:
    run only plans that pass ``kinteach check``.

    ``extra`` of the result: ``tracking`` (RMS and max of command − q over
    the plan and the settling, rad; None when stopped before the plan),
    ``rate_limited_cycles`` (torque mode), ``touchdowns``
    (``execute.touchdowns`` of the log along ``normal``, times from the
    plan's start), ``blend_s`` (the blend-in's duration)."""
    if mode not in ("position", "torque"):
        raise ValueError(f"mode: must be 'position' or 'torque', got "
                         f"{mode!r}")
    if not (robot.is_real(settle) and math.isfinite(settle) and settle >= 0):
        raise ValueError(f"settle: must be a time ≥ 0 s, got {settle!r}")
    if not all(hasattr(trajectory, name) for name in ("t", "q", "dq",
                                                       "ddq")):
        raise ValueError(f"trajectory: expected a plan.Trajectory (t, q, dq, "
                         f"ddq), got {type(trajectory).__name__}")
    t = np.asarray(trajectory.t, dtype=float)
    if t.size < 2 or np.max(np.abs(np.diff(t) - CYCLE)) > 1e-9:
        raise ValueError(f"trajectory: must be sampled every {CYCLE} s (the "
                         "robot's cycle), as kinteach optimize writes it")
    if thresholds is None:
        thresholds = CollisionThresholds().scaled(EXECUTE_THRESHOLD_SCALE)
    robot_.set_collision_behavior(thresholds)
    state = robot_.read_once()
    # A joint-position stream starts at the robot's last desired position
    # q_d, as libfranka's examples start theirs (a step from q_d to the
    # measured q would be a velocity jump); torques start from q.
    q_now = state.q_d if mode == "position" else state.q
    # To rest at the first sample, and REST_COMMANDS cycles there: the
    # start that kinteach check assumes (execute.check_command_stream).
    bq, bdq, bddq = blend_in(q_now, trajectory.q[0], limits=blend)
    rest = np.repeat(trajectory.q[:1], REST_COMMANDS, 0)
    bq, bdq, bddq = (np.vstack([bq, rest]), np.vstack([bdq, 0 * rest]),
                     np.vstack([bddq, 0 * rest]))
    hold = int(round(settle / CYCLE))
    last = trajectory.q[-1:]
    zeros = np.zeros((hold, NUM_JOINTS))
    q_ref = np.vstack([bq, trajectory.q, np.repeat(last, hold, 0)])
    dq_ref = np.vstack([bdq, trajectory.dq, zeros])
    ddq_ref = np.vstack([bddq, trajectory.ddq, zeros])
    n_blend, n = len(bq), len(q_ref)
    log = _state_log(capacity=n + 8, command=7)
    compute = _Log({"s": 1, "cpu": 1}, n + 8)
    plant = robot.SharedFr3Plant(with_tool=True)
    if mode == "torque":
        # PD+ on the model in zero gravity: its torque without g(q).
        pd = SystemStepper(
            execute.JointPdPlusController(_gravity_free_fr3(), kp=kp),
            {"fr3.state": np.zeros(2 * NUM_JOINTS),
             "reference": np.zeros(3 * NUM_JOINTS)}, "fr3.actuation")
        x = np.zeros(2 * NUM_JOINTS)
        reference = np.hstack([q_ref, dq_ref, ddq_ref])
        previous, max_step = np.zeros(NUM_JOINTS), COMMAND_TORQUE_RATE * CYCLE
        control = robot_.start_torque_control()
    else:
        control = robot_.start_joint_position_control()
    error, ended = None, "finished"
    limited = 0
    with _session_guard() as interrupted:
        try:
            k = -1
            while k < n - 1:
                state, period = control.readOnce()
                began, began_cpu = wall.perf_counter(), wall.thread_time()
                # The sample of the robot's time: a cycle the loop missed
                # (a read that reports more than one cycle) is skipped, as
                # libfranka's examples advance their time by the period.
                k = 0 if k < 0 else min(
                    n - 1, k + max(1, int(round(period / CYCLE))))
                finish = k == n - 1 or interrupted["set"]
                if mode == "torque":
                    x[:NUM_JOINTS], x[NUM_JOINTS:] = state.q, state.dq
                    tau = pd.step(**{"fr3.state": x,
                                     "reference": reference[k]})
                    step = np.clip(tau - previous, -max_step, max_step)
                    if np.any(step != tau - previous):
                        limited += 1
                    tau = previous + step
                    previous = tau
                    command = Torques(tau, motion_finished=finish)
                else:
                    command = JointPositions(q_ref[k], motion_finished=finish)
                compute.add(s=wall.perf_counter() - began,
                            cpu=wall.thread_time() - began_cpu)
                control.writeOnce(command)
                _log_state(log, state, command=q_ref[k])
                if interrupted["set"]:
                    ended = "stopped"
                    break
        except RobotError as caught:
            error, ended = caught, "error"
            _stop_quietly(robot_)
    result = _loop_result(
        log, compute, error, ended, thresholds, meta,
        source=f"kinteach robot execute ({robot_.name}, {mode})",
        blend_in_s=n_blend * CYCLE)
    result.extra.update(blend_s=n_blend * CYCLE,
                        commands=log["command"].copy(),
                        rate_limited_cycles=limited, tracking=None,
                        touchdowns=[])
    plan_part = slice(n_blend, log.n)
    if log.n > n_blend + 1:
        e = log["command"][plan_part] - log["q"][plan_part]
        result.extra["tracking"] = {
            "rms_rad": float(np.sqrt(np.mean(e ** 2))),
            "max_rad": float(np.max(np.abs(e)))}
        t_plan = log["t"][plan_part] - log["t"][n_blend]
        logs = {"wrench": (t_plan, log["wrench"][plan_part]),
                "state": (t_plan, np.hstack([log["q"][plan_part],
                                             log["dq"][plan_part]]))}
        result.extra["touchdowns"] = execute.touchdowns(logs, plant, normal)
    return result

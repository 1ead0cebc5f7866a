"""A simulated FR3 that keeps libfranka's contract (``hardware.contract``):
the Drake plant and world of ``robot.AddWorld`` stepped 1 ms per command,
with the robot's own behaviour around the command:

- **gravity**: a torque command excludes gravity; the robot adds g(q) of
  the plant (arm and tool: the "configured load") before applying it;
- **joint impedance** (position and velocity commands): the robot's
  internal joint controller, modelled as PD+ (``execute.JointPdPlusController``
  with the joint stiffness DEFAULT_JOINT_IMPEDANCE, matched damping,
  feed-forward from the commands' finite differences);
- **checks on every command**, stopping the motion with libfranka's error:
  the motion generator's position, velocity, acceleration and jerk
  (``execute.StreamChecker``: the same limits and arithmetic as ``kinteach
  check``, the FR3 preset) → ``joint_motion_generator_*``; the torque rate
  above MAX_TORQUE_RATE → ``controller_torque_discontinuity``; the measured
  joint positions and velocities → ``joint_position_limits_violation``,
  ``joint_velocity_violation``; the external wrench or joint torques above
  the collision thresholds → ``cartesian_reflex``, ``joint_reflex``;
- **no latency**: a command acts over the 1 ms that follow the state it
  was computed from. A real FCI loop adds about a cycle; with it, PD+ at
  Franka's example gains oscillates on our model's joint 7 (2e-4 kg·m²
  with the tool, no rotor inertia or friction), which the real joint
  tolerates;
- **lost commands**: a command that arrives late is replaced by the
  constant-acceleration extrapolation of the previous ones (the FCI's
  model; a torque command is held); more than TOLERATED_LOST_COMMANDS in a
  row → ``communication_constraints_violation``. Which commands are late is
  given (``late_commands``: cycle numbers of a session), so that a test is
  repeatable, or measured (``deadline``: the wall time from the read to
  the write).

After an error the arm is stopped where it is (the brakes) until
``automatic_error_recovery()``. The end effector EE of ``O_T_EE`` is the
wiping tool's TCP; the external wrench ``O_F_ext_hat_K`` is the contact
wrench on the tool plus the hand's or the push's force at the TCP (base
frame, force first), and ``tau_ext_hat_filtered`` = Jᵀ of it (J: the TCP
Jacobian). Both are exact here; a real FR3 estimates them.
"""

from __future__ import annotations

import collections
import math
import time as wall

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from kinteach_drake import execute, plan, robot
from kinteach_drake.errors import KinteachError
from kinteach_drake.execute.limits import UNITS
from kinteach_drake.hardware.contract import (
    CYCLE, MAX_TORQUE_RATE, MOTION_ERRORS, TOLERATED_LOST_COMMANDS,
    CollisionThresholds, JointPositions, JointVelocities, RobotError,
    RobotState, Torques)
from kinteach_drake.hardware.stepper import SystemStepper
from kinteach_drake.robot import NUM_JOINTS

# The joint stiffness of the simulated joint impedance, N·m/rad: Franka's
# joint-impedance example values (execute.DEFAULT_KP). The stiffness
# libfranka's examples set (3000, 3000, 3000, 2500, 2500, 2000, 2000) is
# not stable on our model at 1 kHz: the real joints add the rotor inertia
# the URDF lacks (joint 7 with the tool is ≈ 2e-4 kg·m² here), and their
# controller runs faster.
DEFAULT_JOINT_IMPEDANCE = execute.DEFAULT_KP
_SUCCESS_WINDOW = 100  # cycles over which control_command_success_rate runs


class _TcpState(LeafSystem):
    """The TCP state (18: p_WT m, v_WT m/s, ω_WT rad/s, R_WT row-major) of
    the plant's state, for a hand that follows the TCP (the teaching
    controller gives it in the teaching diagram)."""

    def __init__(self, plant):
        LeafSystem.__init__(self)
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self._tcp = robot.GetTcpFrame(plant)
        self._state = self.DeclareVectorInputPort("state", 2 * NUM_JOINTS)
        self.DeclareVectorOutputPort("tcp_state", 18, self._calc)

    def _calc(self, context, output):
        x = self._state.Eval(context)
        plant, ctx = self._plant, self._context
        plant.SetPositionsAndVelocities(ctx, x)
        X = self._tcp.CalcPoseInWorld(ctx)
        V = self._tcp.CalcSpatialVelocityInWorld(ctx)
        output.SetFromVector(np.concatenate([
            X.translation(), V.translational(), V.rotational(),
            X.rotation().matrix().ravel()]))


class _Session:
    """A running control session of the simulated FR3 (the object that
    ``start_*_control`` returns): ``readOnce()``, ``writeOnce(command)``."""

    def __init__(self, robot_, kind):
        self._robot, self.kind = robot_, kind

    def readOnce(self):
        return self._robot._read_in_session(self)

    def writeOnce(self, command):
        self._robot._write(self, command)


class SimulatedFr3:
    """The FR3 of ``hardware.contract``, simulated (see the module
    docstring).

    Args:
        environment: None, "table" or "pipe" (``robot.AddEnvironment``).
        q0: the initial joint positions (rad; at rest).
        push: an external force ``t -> (3,) N`` on the TCP (world frame, t
            the robot time in s), or None.
        operator: a hand factory ``plant -> LeafSystem`` as
            ``teach.MakeTeachingDiagram`` takes it (``spatial_forces``
            output; optional ``tcp_state`` and ``contact_wrench`` inputs
            and ``hand_force`` output), or None; at most one of push and
            operator.
        meshcat: a Meshcat to show the arm in, or None.
        late_commands: the cycles (0-based, counted in each session) whose
            command arrives late.
        deadline: if given (s), a command written more than ``deadline``
            of wall time after its state was read arrives late too (a loop
            too slow for the 1 kHz cycle; the real FR3's budget is about
            0.3 ms of the 1 ms for the loop's own computation).
        realtime_rate: > 0 paces the robot to that multiple of wall time
            (a person teaching through Meshcat); 0 runs as fast as it can.
        joint_impedance: the joint stiffness of position and velocity
            control, N·m/rad (7).
        scene: ``robot.SceneObject``s in the world besides the
            environment (e.g. the objects of a surfaces file).
    """

    name = "simulated FR3"

    def __init__(self, *, environment: str | None = None,
                 q0=robot.FR3_READY_Q, push=None, operator=None,
                 meshcat=None, late_commands=(), deadline: float | None = None,
                 realtime_rate: float = 0.0,
                 joint_impedance=DEFAULT_JOINT_IMPEDANCE, scene=()):
        if push is not None and operator is not None:
            raise ValueError("push, operator: give at most one of them")
        if push is not None and not callable(push):
            raise ValueError("push: must be a callable t -> (3,) N")
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (NUM_JOINTS,) or not np.all(np.isfinite(q0)):
            raise ValueError("q0: expected 7 finite joint positions (rad)")
        if not (robot.is_real(realtime_rate) and math.isfinite(realtime_rate)
                and realtime_rate >= 0):
            raise ValueError(f"realtime_rate: must be ≥ 0, got "
                             f"{realtime_rate!r}")
        if deadline is not None and not (robot.is_real(deadline) and
                                         math.isfinite(deadline) and
                                         deadline > 0):
            raise ValueError(f"deadline: must be a time > 0 s or None, got "
                             f"{deadline!r}")
        self._deadline = deadline
        self._read_wall = 0.0
        try:
            self._late = frozenset(int(k) for k in late_commands)
        except (TypeError, ValueError):
            raise ValueError("late_commands: expected cycle numbers "
                             "(integers ≥ 0)") from None
        builder = DiagramBuilder()
        plant, scene_graph = robot.AddWorld(builder, environment,
                                            time_step=CYCLE, log_period=CYCLE,
                                            scene=tuple(scene))
        self.plant, self.environment = plant, environment
        self.scene_graph = scene_graph
        builder.ExportInput(plant.get_actuation_input_port(), "actuation")
        wrench = robot.AddToolContactWrench(builder, plant)
        self._hand = None
        source = None
        if push is not None:
            from kinteach_drake.teach import TcpForceSource
            source = TcpForceSource(plant, push)
        elif operator is not None:
            source = operator(plant)
        if source is not None:
            from kinteach_drake.teach import ConnectHand

            def tcp_state():
                tcp = builder.AddNamedSystem("tcp_state", _TcpState(plant))
                builder.Connect(plant.get_state_output_port(),
                                tcp.GetInputPort("state"))
                return tcp.GetOutputPort("tcp_state")

            self._hand = ConnectHand(
                builder, plant, source, tcp_state=tcp_state,
                contact_wrench=wrench.GetOutputPort("wrench"))
        self.operator = source
        self.visualizer = None
        if meshcat is not None:
            from pydrake.geometry import (MeshcatVisualizer,
                                          MeshcatVisualizerParams)
            self.visualizer = MeshcatVisualizer.AddToBuilder(
                builder, scene_graph, meshcat,
                MeshcatVisualizerParams(publish_period=1 / 32))
        self.meshcat = meshcat
        self.diagram = builder.Build()
        self._simulator = Simulator(self.diagram)
        self._context = self._simulator.get_mutable_context()
        self._plant_context = plant.GetMyMutableContextFromRoot(
            self._context)
        plant.SetPositions(self._plant_context, q0)
        self._actuation = self.diagram.get_input_port(0).FixValue(
            self._context, np.zeros(NUM_JOINTS))
        self._wrench_port = wrench.GetOutputPort("wrench")
        self._wrench_context = wrench.GetMyContextFromRoot(self._context)
        self._hand_context = (None if self._hand is None else
                              source.GetMyContextFromRoot(self._context))
        self._tcp = robot.GetTcpFrame(plant)
        self._world = plant.world_frame()
        self._zero3 = np.zeros(3)
        self._limits = robot.Fr3Limits.from_plant(plant)
        self._stream_limits = plan.TOPPLimits.preset("fr3")
        self._impedance = SystemStepper(
            execute.JointPdPlusController(plant, kp=joint_impedance),
            {"fr3.state": np.zeros(2 * NUM_JOINTS),
             "reference": np.zeros(3 * NUM_JOINTS)}, "fr3.actuation")
        self.collision = CollisionThresholds()
        self._realtime_rate = float(realtime_rate)
        self._session = None
        self._error = None
        self._tau_d = np.zeros(NUM_JOINTS)  # last command without gravity
        self._tau_J = np.zeros(NUM_JOINTS)  # last applied torque
        self._ext = None
        self._simulator.Initialize()
        self._wall_start = None
        self._tau_J[:] = self._gravity()

    # -- the contract ---------------------------------------------------------

    def read_once(self) -> RobotState:
        """The current state (outside a session too)."""
        return self._state()

    def set_collision_behavior(self, thresholds: CollisionThresholds
                               ) -> None:
        """Sets the reflex thresholds (``CollisionThresholds``)."""
        if not isinstance(thresholds, CollisionThresholds):
            raise ValueError("thresholds: expected a CollisionThresholds")
        self.collision = thresholds

    def start_torque_control(self):
        """A torque session: ``Torques`` without gravity."""
        return self._start("torque")

    def start_joint_position_control(self):
        """A joint-position session (joint impedance)."""
        return self._start("position")

    def start_joint_velocity_control(self):
        """A joint-velocity session (joint impedance)."""
        return self._start("velocity")

    def automatic_error_recovery(self) -> None:
        """Clears the last error."""
        self._error = None

    def stop(self) -> None:
        """Ends the session and stops the arm where it is."""
        self._session = None
        self._brake()

    # -- what the tests look at ----------------------------------------------

    @property
    def time(self) -> float:
        """The robot time, s."""
        return float(self._context.get_time())

    @property
    def last_error(self) -> RobotError | None:
        """The error that stopped the robot (until recovery), or None."""
        return self._error

    # -- internals -------------------------------------------------------------

    def _start(self, kind):
        if self._error is not None:
            raise RobotError(self._error.name, self.time, self._error.joint,
                             "the robot is in reflex; call "
                             "automatic_error_recovery() first")
        if self._session is not None:
            raise KinteachError("a control session is already running")
        q = self.plant.GetPositions(self._plant_context)
        self._session = _Session(self, kind)
        self._cycle = 0
        self._lost_in_row = 0
        self._arrived = collections.deque([True] * _SUCCESS_WINDOW,
                                          maxlen=_SUCCESS_WINDOW)
        self._periods = 1
        # The last three effective commands (for the extrapolation) and
        # the motion generator's check, from rest at q.
        self._history = collections.deque([q.copy()] * 3, maxlen=3)
        self._checker = execute.StreamChecker(self._stream_limits, q,
                                              period=CYCLE)
        self._q_d = q.copy()
        self._tau_d = np.zeros(NUM_JOINTS)
        self._reference = np.concatenate([q, np.zeros(2 * NUM_JOINTS)])
        self._torque_history = collections.deque(
            [np.zeros(NUM_JOINTS)] * 3, maxlen=3)
        self._wall_start = (wall.perf_counter(), self.time)
        return self._session

    def _read_in_session(self, session):
        if session is not self._session:
            raise KinteachError("readOnce: the control session has ended")
        if self._realtime_rate > 0:
            start_wall, start_time = self._wall_start
            ahead = (self.time - start_time) / self._realtime_rate - (
                wall.perf_counter() - start_wall)
            if ahead > 0:
                wall.sleep(ahead)
        period, self._periods = self._periods * CYCLE, 0
        state = self._state()
        self._read_wall = wall.perf_counter()
        return state, period

    def _write(self, session, command):
        if session is not self._session:
            raise KinteachError("writeOnce: the control session has ended")
        expected = {"torque": Torques, "position": JointPositions,
                    "velocity": JointVelocities}[session.kind]
        if not isinstance(command, expected):
            raise ValueError(f"command: a {session.kind} session takes "
                             f"{expected.__name__}, got "
                             f"{type(command).__name__}")
        late = self._cycle in self._late or (
            self._deadline is not None
            and wall.perf_counter() - self._read_wall > self._deadline)
        self._cycle += 1
        self._arrived.append(not late)
        if late:
            self._lost_in_row += 1
            if self._lost_in_row > TOLERATED_LOST_COMMANDS:
                self._fail("communication_constraints_violation", None,
                           f"{self._lost_in_row} commands in a row arrived "
                           f"late (the FCI tolerates "
                           f"{TOLERATED_LOST_COMMANDS})")
        else:
            self._lost_in_row = 0
        if session.kind == "torque":
            tau = (self._extrapolated_torque() if late
                   else command.tau_J.copy())
            self._torque_history.append(tau)
            rate = np.abs(tau - self._tau_d) / CYCLE
            j = int(np.argmax(rate))
            if rate[j] > MAX_TORQUE_RATE:
                self._fail("controller_torque_discontinuity", j + 1,
                           f"commanded torque rate {rate[j]:.4g} N·m/s "
                           f"above {MAX_TORQUE_RATE:.4g}")
            self._tau_d = tau
        else:
            if late:
                q_d = self._extrapolated_position()
            elif session.kind == "position":
                q_d = command.q.copy()
            else:
                q_d = self._q_d + CYCLE * command.dq
            violation = self._checker.push(q_d)
            if violation is not None:
                self._fail(MOTION_ERRORS[violation.quantity],
                           violation.joint,
                           f"commanded {violation.quantity} "
                           f"{violation.value:.4g} of the limit "
                           f"{violation.limit:.4g} "
                           f"{UNITS[violation.quantity]}")
            self._reference_from(q_d)
        # The command acts over the cycle that follows its state (no
        # latency; see the module docstring).
        if session.kind == "torque":
            applied = self._tau_d + self._gravity()
        else:
            applied = self._joint_impedance(self._reference)
            self._tau_d = applied - self._gravity()
        self._apply(applied)
        self._measured_checks()
        if command.motion_finished and not late:
            self._session = None
            self._brake()

    def _extrapolated_position(self):
        """Constant acceleration through the last three commands."""
        q1, q2, q3 = self._history[2], self._history[1], self._history[0]
        return 3.0 * q1 - 3.0 * q2 + q3

    def _extrapolated_torque(self):
        return self._torque_history[-1].copy()

    def _reference_from(self, q_d):
        """The joint controller's reference (q_d, q̇_d, q̈_d) for the
        position command q_d: the commands' backward differences."""
        h = CYCLE
        q1, q2 = self._history[2], self._history[1]
        self._reference[:NUM_JOINTS] = q_d
        self._reference[NUM_JOINTS:2 * NUM_JOINTS] = (q_d - q1) / h
        self._reference[2 * NUM_JOINTS:] = (q_d - 2.0 * q1 + q2) / (h * h)
        self._history.append(q_d)
        self._q_d = q_d

    def _joint_impedance(self, reference):
        """The internal joint controller's torque (gravity included): PD+
        toward ``reference`` (q_d, q̇_d, q̈_d) from the current state."""
        x = self.plant.GetPositionsAndVelocities(self._plant_context)
        return self._impedance.step(**{"fr3.state": x,
                                       "reference": reference})

    def _gravity(self):
        """g(q) = −τ_g(q), N·m, at the current state (the plant's own
        context: nothing is allocated)."""
        return -self.plant.CalcGravityGeneralizedForces(self._plant_context)

    def _apply(self, tau):
        self._tau_J = np.clip(tau, -self._limits.effort, self._limits.effort)
        self._actuation.GetMutableData().get_mutable_value().SetFromVector(
            self._tau_J)
        self._simulator.AdvanceTo(self.time + CYCLE)
        self._periods += 1

    def _external(self):
        """(O_F_ext_hat_K (6), tau_ext_hat_filtered (7)) now (computed once
        per cycle)."""
        if self._ext is not None and self._ext[0] == self.time:
            return self._ext[1], self._ext[2]
        wrench = self._wrench_port.Eval(self._wrench_context).copy()
        if self._hand is not None:
            wrench[:3] += self._hand.Eval(self._hand_context)
        J = self.plant.CalcJacobianSpatialVelocity(
            self._plant_context, JacobianWrtVariable.kV, self._tcp,
            self._zero3, self._world, self._world)
        # Drake's J is (ω; v): the wrench (f; m) maps by Jᵀ (m; f).
        tau_ext = J[:3].T @ wrench[3:] + J[3:].T @ wrench[:3]
        self._ext = (self.time, wrench, tau_ext)
        return wrench, tau_ext

    def _measured_checks(self):
        q = self.plant.GetPositions(self._plant_context)
        v = self.plant.GetVelocities(self._plant_context)
        limits = self._limits
        outside = np.maximum(limits.position_lower - q,
                             q - limits.position_upper)
        j = int(np.argmax(outside))
        if outside[j] > 0:
            self._fail("joint_position_limits_violation", j + 1,
                       f"q = {q[j]:.4f} rad outside [{limits.position_lower[j]:.4f}, "
                       f"{limits.position_upper[j]:.4f}]")
        ratio = np.abs(v) / limits.velocity
        j = int(np.argmax(ratio))
        if ratio[j] > 1.0:
            self._fail("joint_velocity_violation", j + 1,
                       f"dq = {v[j]:.4g} rad/s above {limits.velocity[j]:.4g}")
        wrench, tau_ext = self._external()
        ratio = np.abs(wrench) / np.array(self.collision.upper_force)
        i = int(np.argmax(ratio))
        if ratio[i] > 1.0:
            axis = "xyz"[i % 3]
            what = "force along" if i < 3 else "torque about"
            unit = "N" if i < 3 else "N·m"
            self._fail("cartesian_reflex", None,
                       f"external {what} {axis} {wrench[i]:.1f} {unit} above "
                       f"the threshold {self.collision.upper_force[i]:.1f}")
        ratio = np.abs(tau_ext) / np.array(self.collision.upper_torque)
        j = int(np.argmax(ratio))
        if ratio[j] > 1.0:
            self._fail("joint_reflex", j + 1,
                       f"external torque {tau_ext[j]:.1f} N·m above the "
                       f"threshold {self.collision.upper_torque[j]:.1f}")

    def _fail(self, name, joint, detail):
        error = RobotError(name, self.time, joint, detail)
        self._error = error
        self._session = None
        self._brake()
        raise error

    def _brake(self):
        """The arm stops where it is (the brakes engage)."""
        self.plant.SetVelocities(self._plant_context, np.zeros(NUM_JOINTS))
        self._tau_d = np.zeros(NUM_JOINTS)

    def _state(self) -> RobotState:
        q = self.plant.GetPositions(self._plant_context)
        dq = self.plant.GetVelocities(self._plant_context)
        wrench, tau_ext = self._external()
        X = self._tcp.CalcPoseInWorld(self._plant_context).GetAsMatrix4()
        rate = (sum(self._arrived) / _SUCCESS_WINDOW
                if self._session is not None else 1.0)
        q_d = self._q_d.copy() if self._session is not None and \
            self._session.kind != "torque" else q.copy()
        return RobotState(
            q=q, dq=dq, q_d=q_d, tau_J=self._tau_J.copy(),
            tau_J_d=self._tau_d.copy(), tau_ext_hat_filtered=tau_ext,
            O_F_ext_hat_K=wrench, O_T_EE=X.ravel(order="F"),
            control_command_success_rate=rate, time=self.time)

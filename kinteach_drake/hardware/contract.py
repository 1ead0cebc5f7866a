"""The robot contract: libfranka's 1 kHz cycle, as both robots keep it
(``SimulatedFr3`` and ``Fr3Robot``).

A control session is started on the robot (``start_torque_control()``,
``start_joint_position_control()``, ``start_joint_velocity_control()``);
each cycle the loop calls ``readOnce()`` (the state and the time since the
last read) and then ``writeOnce(command)`` once. A command with
``motion_finished`` set ends the session. Names and units are libfranka's:

- state: ``q`` rad, ``dq`` rad/s, ``tau_J`` N·m (measured, gravity
  included), ``tau_J_d`` N·m (the last command, gravity excluded),
  ``tau_ext_hat_filtered`` N·m (external joint torques), ``O_F_ext_hat_K``
  (external wrench on the robot, base frame, force first: N, N·m),
  ``O_T_EE`` (4×4 pose of the end effector in the base frame, 16 floats,
  column-major), ``q_d`` rad (the last position command), ``time`` s,
  ``control_command_success_rate`` (fraction of the last 100 cycles whose
  command arrived in time);
- commands: ``Torques(tau_J)`` N·m **without gravity** (the robot
  compensates gravity itself, for the arm and the configured load),
  ``JointPositions(q)`` rad, ``JointVelocities(dq)`` rad/s.

A violated check stops the robot and raises ``RobotError`` with the name of
the ``pylibfranka.Errors`` flag libfranka would set (ERROR_NAMES).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Protocol

import numpy as np

from kinteach_drake.errors import KinteachError
from kinteach_drake.robot import NUM_JOINTS, is_real

# libfranka rate_limiting.h: the cycle, the commanded torque rate, and the
# number of lost commands in a row the FCI tolerates.
CYCLE = 1e-3  # s (kDeltaT)
MAX_TORQUE_RATE = 1000.0 - 1e-3  # N·m/s (kMaxTorqueRate)
TOLERATED_LOST_COMMANDS = 3  # kTolNumberPacketsLost

# The state fields the loops read, by libfranka's names (every one is an
# attribute of pylibfranka.RobotState; a test checks it).
STATE_FIELDS = ("q", "dq", "q_d", "tau_J", "tau_J_d", "tau_ext_hat_filtered",
                "O_F_ext_hat_K", "O_T_EE", "control_command_success_rate")

# The errors the simulated FR3 raises, by the names of pylibfranka.Errors'
# flags (a test checks each against the installed package).
ERROR_NAMES = (
    "joint_motion_generator_position_limits_violation",
    "joint_motion_generator_velocity_limits_violation",
    "joint_motion_generator_velocity_discontinuity",
    "joint_motion_generator_acceleration_discontinuity",
    "controller_torque_discontinuity",
    "joint_position_limits_violation",
    "joint_velocity_violation",
    "cartesian_reflex",
    "joint_reflex",
    "communication_constraints_violation",
)

# execute.StreamChecker's quantity → libfranka's motion-generator error
# (libfranka: a "velocity discontinuity" is an acceleration above the
# limit, an "acceleration discontinuity" a jerk above it).
MOTION_ERRORS = {
    "position": "joint_motion_generator_position_limits_violation",
    "velocity": "joint_motion_generator_velocity_limits_violation",
    "acceleration": "joint_motion_generator_velocity_discontinuity",
    "jerk": "joint_motion_generator_acceleration_discontinuity",
}


def _seven(value, name: str) -> np.ndarray:
    try:
        values = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {NUM_JOINTS} numbers, got "
                         f"{value!r}") from None
    if values.shape != (NUM_JOINTS,) or not np.isfinite(values).all():
        raise ValueError(f"{name}: expected {NUM_JOINTS} finite numbers, "
                         f"got {value!r}")
    return values


class _Command:
    """A command of 7 values with libfranka's ``motion_finished`` flag."""

    field = ""
    unit = ""

    def __init__(self, values, motion_finished: bool = False):
        setattr(self, self.field, _seven(
            values, f"{type(self).__name__}: {self.field} ({self.unit})"))
        self.motion_finished = bool(motion_finished)

    @property
    def values(self) -> np.ndarray:
        return getattr(self, self.field)

    def __repr__(self):
        return (f"{type(self).__name__}({self.values.tolist()}, "
                f"motion_finished={self.motion_finished})")


class Torques(_Command):
    """Joint torques ``tau_J`` (7, N·m), gravity excluded: the robot adds
    its own gravity compensation."""

    field, unit = "tau_J", "N·m"


class JointPositions(_Command):
    """Joint positions ``q`` (7, rad) for the robot's joint impedance."""

    field, unit = "q", "rad"


class JointVelocities(_Command):
    """Joint velocities ``dq`` (7, rad/s)."""

    field, unit = "dq", "rad/s"


@dataclasses.dataclass
class RobotState:
    """The robot's state in one cycle (libfranka's names and units; see the
    module docstring). Arrays are numpy; ``O_T_EE`` is column-major."""

    q: np.ndarray
    dq: np.ndarray
    q_d: np.ndarray
    tau_J: np.ndarray
    tau_J_d: np.ndarray
    tau_ext_hat_filtered: np.ndarray
    O_F_ext_hat_K: np.ndarray
    O_T_EE: np.ndarray
    control_command_success_rate: float
    time: float

    @property
    def X_OE(self) -> np.ndarray:
        """O_T_EE as a 4×4 matrix."""
        return np.asarray(self.O_T_EE).reshape(4, 4, order="F")


@dataclasses.dataclass(frozen=True)
class CollisionThresholds:
    """The arguments of libfranka's ``set_collision_behavior``: lower and
    upper thresholds of the external joint torques (7, N·m) and of the
    external wrench (6: N along x, y, z, N·m about them). Above an upper
    threshold the robot stops with ``joint_reflex`` / ``cartesian_reflex``;
    above a lower one it flags a contact. The defaults are those of
    libfranka's examples (``setDefaultBehavior``); ``scaled`` raises them
    for tasks in contact."""

    lower_torque: tuple = (20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0)
    upper_torque: tuple = (20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0)
    lower_force: tuple = (20.0, 20.0, 20.0, 25.0, 25.0, 25.0)
    upper_force: tuple = (20.0, 20.0, 20.0, 25.0, 25.0, 25.0)

    def __post_init__(self):
        for name, size in (("lower_torque", 7), ("upper_torque", 7),
                           ("lower_force", 6), ("upper_force", 6)):
            value = getattr(self, name)
            try:
                values = tuple(float(v) for v in value)
            except (TypeError, ValueError):
                values = ()
            if len(values) != size or not all(
                    math.isfinite(v) and v > 0 for v in values):
                raise ValueError(f"{name}: expected {size} finite "
                                 f"thresholds > 0, got {value!r}")
            object.__setattr__(self, name, values)
        for low, up in (("lower_torque", "upper_torque"),
                        ("lower_force", "upper_force")):
            if any(a > b for a, b in zip(getattr(self, low),
                                         getattr(self, up))):
                raise ValueError(f"{low}: must not exceed {up}")

    def scaled(self, factor: float) -> "CollisionThresholds":
        """Every threshold times ``factor`` (> 0)."""
        if not (is_real(factor) and math.isfinite(factor) and factor > 0):
            raise ValueError(f"factor: must be a finite number > 0, got "
                             f"{factor!r}")
        return CollisionThresholds(*(tuple(factor * v for v in getattr(
            self, f.name)) for f in dataclasses.fields(self)))


class RobotError(KinteachError):
    """The robot stopped: ``name`` is libfranka's error (a
    ``pylibfranka.Errors`` flag), ``time`` the robot time (s), ``joint``
    the joint concerned (1-based) or None, ``detail`` a short
    explanation."""

    def __init__(self, name: str, time: float | None, joint: int | None = None,
                 detail: str = ""):
        self.name, self.time, self.joint, self.detail = (name, time, joint,
                                                         detail)
        super().__init__(self.line())

    def line(self) -> str:
        """One line: name, time, joint, detail."""
        when = "?" if self.time is None else f"{self.time:.3f}"
        where = "" if self.joint is None else f", joint {self.joint}"
        more = f": {self.detail}" if self.detail else ""
        return f"robot error {self.name} at t = {when} s{where}{more}"


class ActiveControl(Protocol):
    """A running control session (libfranka's ``ActiveControlBase``)."""

    def readOnce(self) -> tuple[RobotState, float]:
        """The state and the time since the last read (s)."""

    def writeOnce(self, command) -> None:
        """The command of this cycle (Torques, JointPositions or
        JointVelocities, as the session was started); raises RobotError."""


class Robot(Protocol):
    """What the loops need of a robot (libfranka's ``Robot``)."""

    name: str

    def read_once(self) -> RobotState:
        """The current state, outside a control session."""

    def set_collision_behavior(self, thresholds: CollisionThresholds
                               ) -> None:
        """Sets the reflex thresholds."""

    def start_torque_control(self) -> ActiveControl:
        """Starts a torque session (commands without gravity)."""

    def start_joint_position_control(self) -> ActiveControl:
        """Starts a joint-position session in joint-impedance mode."""

    def start_joint_velocity_control(self) -> ActiveControl:
        """Starts a joint-velocity session in joint-impedance mode."""

    def automatic_error_recovery(self) -> None:
        """Clears a reflex or error so that control can start again."""

    def stop(self) -> None:
        """Stops any motion."""

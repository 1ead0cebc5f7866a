"""The contract (``hardware.contract``) on a real FR3 through Franka's
Python bindings, pylibfranka (the optional extra ``[robot]``:
``pip install kinteach-drake[robot]``; imported only here, when a real
robot is asked for).

It uses these calls only: ``Robot(ip)``, ``read_once()``,
``set_collision_behavior(...)``, ``start_torque_control()``,
``start_joint_position_control(ControllerMode.JointImpedance)``,
``start_joint_velocity_control(ControllerMode.JointImpedance)``, the
session's ``readOnce()`` / ``writeOnce(...)`` with ``Torques``,
``JointPositions``, ``JointVelocities`` (and their ``motion_finished``),
``automatic_error_recovery()`` and ``stop()``. The state fields it reads
are ``contract.STATE_FIELDS`` and ``time``; an error is read from
``last_motion_errors`` by the names ``contract.ERROR_NAMES`` (a test checks
every name against the installed package).

No rate limiter: libfranka's ``ActiveMotionGenerator::writeOnce`` (the path
of pylibfranka's ``writeOnce``) sends a command as it is; the rate limiter
is the ``limit_rate`` argument of the callback-based ``control()``, which
these loops do not use.
"""

from __future__ import annotations

import numpy as np

from kinteach_drake.errors import KinteachError
from kinteach_drake.hardware.contract import (ERROR_NAMES, STATE_FIELDS,
                                              CollisionThresholds,
                                              JointPositions, JointVelocities,
                                              RobotError, RobotState, Torques)

PYLIBFRANKA_MISSING = (
    "--robot: a real FR3 needs Franka's pylibfranka (pip install "
    "'kinteach-drake[robot]'); use --robot sim for the simulated FR3")


def import_pylibfranka():
    """The pylibfranka module, or KinteachError with how to install it."""
    try:
        import pylibfranka
    except ImportError:
        raise KinteachError(PYLIBFRANKA_MISSING) from None
    return pylibfranka


def _state(raw) -> RobotState:
    """Our RobotState of a pylibfranka.RobotState (the fields the loops
    read)."""
    values = {name: getattr(raw, name) for name in STATE_FIELDS}
    for name, value in values.items():
        if name != "control_command_success_rate":
            values[name] = np.array(value, dtype=float)
    return RobotState(**values, time=float(raw.time.to_sec()))


def _to_pylibfranka(lib, command):
    """The pylibfranka command of one of ours."""
    kinds = {Torques: lib.Torques, JointPositions: lib.JointPositions,
             JointVelocities: lib.JointVelocities}
    out = kinds[type(command)](command.values.tolist())
    out.motion_finished = command.motion_finished
    return out


def error_of(errors) -> str | None:
    """The first of ERROR_NAMES set in a pylibfranka.Errors, else the
    first set flag of any name (its ``str``), else None."""
    for name in ERROR_NAMES:
        if getattr(errors, name, False):
            return name
    text = str(errors).strip().strip("[]")
    if not text:
        return None
    return text.split(",")[0].strip().strip('"') or None


class _Session:
    def __init__(self, owner, active):
        self._owner, self._active = owner, active

    def readOnce(self):
        try:
            raw, period = self._active.readOnce()
        except Exception as error:
            raise self._owner._robot_error(error) from None
        return _state(raw), float(period.to_sec())

    def writeOnce(self, command):
        try:
            self._active.writeOnce(_to_pylibfranka(self._owner._lib,
                                                   command))
        except Exception as error:
            raise self._owner._robot_error(error) from None


class Fr3Robot:
    """A real FR3 at ``ip`` (the FCI must be enabled in Desk). Raises
    KinteachError with one line when pylibfranka is not installed or
    nothing answers there."""

    def __init__(self, ip: str):
        lib = import_pylibfranka()
        self._lib = lib
        self.name = f"FR3 at {ip}"
        try:
            self._robot = lib.Robot(ip)
        except Exception as error:
            first = str(error).strip().splitlines()[0] if str(error).strip() \
                else type(error).__name__
            raise KinteachError(
                f"--robot {ip}: no FR3 answers there ({first}); check the "
                "address, that the robot is on and FCI is active in Desk, "
                "or use --robot sim") from None

    def _call(self, name, *args):
        """``self._robot.name(*args)``; a pylibfranka exception becomes a
        one-line KinteachError naming the call."""
        try:
            return getattr(self._robot, name)(*args)
        except Exception as error:
            first = str(error).strip().splitlines()[0] if str(error).strip() \
                else type(error).__name__
            raise KinteachError(f"{self.name}: {name}() failed: {first}") \
                from None

    def read_once(self) -> RobotState:
        return _state(self._call("read_once"))

    def set_collision_behavior(self, thresholds: CollisionThresholds
                               ) -> None:
        self._call("set_collision_behavior",
                   list(thresholds.lower_torque),
                   list(thresholds.upper_torque),
                   list(thresholds.lower_force),
                   list(thresholds.upper_force))

    def start_torque_control(self):
        return _Session(self, self._call("start_torque_control"))

    def start_joint_position_control(self):
        return _Session(self, self._call(
            "start_joint_position_control",
            self._lib.ControllerMode.JointImpedance))

    def start_joint_velocity_control(self):
        return _Session(self, self._call(
            "start_joint_velocity_control",
            self._lib.ControllerMode.JointImpedance))

    def automatic_error_recovery(self) -> None:
        self._call("automatic_error_recovery")

    def stop(self) -> None:
        self._call("stop")

    def _robot_error(self, error) -> RobotError:
        """RobotError of a pylibfranka exception: the error flag of the
        last motion (read_once), the robot time, no joint (libfranka does
        not name one)."""
        name, when = None, None
        try:
            raw = self._robot.read_once()
            name = error_of(raw.last_motion_errors)
            when = float(raw.time.to_sec())
        except Exception:  # the connection itself failed
            pass
        first = str(error).strip().splitlines()[0] if str(error).strip() \
            else type(error).__name__
        return RobotError(name or type(error).__name__, when, None, first)

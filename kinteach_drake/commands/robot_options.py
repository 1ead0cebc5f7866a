"""Options and helpers that ``kinteach robot teach`` and ``kinteach robot
execute`` share: which robot (``--robot sim|IP``), the collision
thresholds, and the one-line report of a robot error."""

from __future__ import annotations

import math
import sys


def add_robot_arguments(parser, *, threshold_scale: float):
    parser.add_argument("--robot", required=True, metavar="sim|IP",
                        help="sim: the simulated FR3; else the FR3's address "
                             "(needs pylibfranka: pip install "
                             "'kinteach-drake[robot]')")
    parser.add_argument("--collision-scale", type=float,
                        default=threshold_scale, metavar="X",
                        help="collision thresholds: libfranka's example "
                             "values (20 N, 20–12 N·m) times X")
    parser.add_argument("--recover", action="store_true",
                        help="clear a reflex left from before "
                             "(automatic_error_recovery) before starting")


def collision_thresholds(args):
    from kinteach_drake.hardware import CollisionThresholds

    scale = args.collision_scale
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"--collision-scale: must be a finite number > 0, "
                         f"got {scale}")
    return CollisionThresholds().scaled(scale)


def check_robot_argument(value: str) -> str:
    value = value.strip()
    if not value or any(c.isspace() for c in value):
        raise ValueError(f"--robot: expected sim or the FR3's address, got "
                         f"{value!r}")
    return value


def real_robot(address: str):
    """The Fr3Robot at ``address`` (one-line KinteachError when pylibfranka
    is missing or nothing answers)."""
    from kinteach_drake.hardware import Fr3Robot

    return Fr3Robot(address)


def recover_if_asked(args, on_robot) -> None:
    """``--recover``: automatic_error_recovery() on ``on_robot``."""
    if args.recover:
        on_robot.automatic_error_recovery()
        print(f"{on_robot.name}: error recovery done", flush=True)


def report_robot_error(error) -> int:
    """Prints the robot error as one line on stderr; returns exit code 1."""
    print(f"kinteach: {error.line()}", file=sys.stderr)
    return 1

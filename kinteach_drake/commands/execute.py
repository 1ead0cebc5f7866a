"""``kinteach execute TRAJECTORY.csv``: simulate the PD+ execution of a
joint reference (t, q1..q7, dq1..dq7, ddq1..ddq7) on the FR3 model.

The simulated world is never a silent default: ``--environment auto`` (the
default) takes the world the plan says it was taught in — the
``environment`` of the ``summary.json`` that ``kinteach optimize`` wrote
beside the trajectory, from the recording's meta — and otherwise simulates
no environment (free motion); the command prints which world it simulates
and why."""

import json
import math
import pathlib



def configure_parser(parser):
    parser.add_argument("trajectory", help="trajectory CSV (kinteach optimize "
                                           "writes one)")
    parser.add_argument("--environment",
                        choices=("auto", "pipe", "table", "none"),
                        default="auto",
                        help="rigid environment in the simulation; auto: "
                             "the one the plan was taught in (its "
                             "summary.json), else none")
    parser.add_argument("--out", default=None,
                        help="folder for summary.json (optional)")
    parser.add_argument("--settle", type=float, default=0.5,
                        help="simulated time after the reference ends, s")
    parser.add_argument("--meshcat", action="store_true",
                        help="show the execution in Meshcat")


def plan_environment(trajectory_path):
    """(world, why) for ``--environment auto``: the ``environment`` that
    the ``summary.json`` beside ``trajectory_path`` records for it (written
    by ``kinteach optimize``), else (None, the reason)."""
    path = pathlib.Path(trajectory_path)
    summary = path.with_name("summary.json")
    if not summary.is_file():
        return None, f"no summary.json beside {path.name} says where it " \
                     "was taught"
    try:
        data = json.loads(summary.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None, f"{summary} is not readable JSON"
    files = data.get("files") if isinstance(data, dict) else None
    if not isinstance(files, dict) or files.get("trajectory") != path.name:
        return None, f"{summary} does not describe {path.name}"
    from kinteach_drake.robot.world import ENVIRONMENTS

    environment = data.get("environment")
    if environment is not None and environment in ENVIRONMENTS:
        return environment, f"taught there ({summary})"
    return None, f"{summary} records no world it was taught in"


def run(args):
    from kinteach_drake import execute
    from kinteach_drake.fileio import (check_output_dir, ensure_output_dir,
                                       write_json)
    from kinteach_drake.plan import load_trajectory_csv

    path = pathlib.Path(args.trajectory)
    if not (math.isfinite(args.settle) and args.settle >= 0):
        raise ValueError(f"--settle: must be a finite time ≥ 0 s, got "
                         f"{args.settle}")
    if args.out:
        check_output_dir(args.out, argument="--out")
    trajectory = load_trajectory_csv(path)
    meshcat = None
    if args.meshcat:
        from kinteach_drake.teach import StartMeshcatWithCamera
        meshcat = StartMeshcatWithCamera()
    if args.environment == "auto":
        environment, why = plan_environment(path)
        if environment is None:
            why += "; pass --environment pipe|table to simulate one"
    else:
        environment = None if args.environment == "none" else \
            args.environment
        why = "--environment"
    print(f"simulated world: {environment or 'none (free motion)'} ({why})")
    logs = execute.SimulateExecution(trajectory, environment=environment,
                                     settle=args.settle, meshcat=meshcat)
    tracking = execute.tracking_error(logs)
    touchdowns = execute.touchdowns(logs, logs["plant"], (0.0, 0.0, 1.0))
    print(f"executed {trajectory.duration:.3f} s: tracking RMS "
          f"{tracking['rms_rad'] * 1000:.2f} mrad, max "
          f"{tracking['max_rad'] * 1000:.2f} mrad")
    for k, event in enumerate(touchdowns, 1):
        print(f"  touch-down {k} at {event['time_s']:.3f} s: approach "
              f"{event['approach_speed_mps'] * 1000:.1f} mm/s, peak force "
              f"{event['peak_force_N']:.1f} N")
    if args.out:
        out = ensure_output_dir(args.out, argument="--out")
        write_json(out / "summary.json", {
            "trajectory": str(path), "environment": environment,
            "duration_s": trajectory.duration,
            "tracking_rms_rad": tracking["rms_rad"],
            "tracking_max_rad": tracking["max_rad"],
            "touchdowns": touchdowns})
        print(f"wrote {out / 'summary.json'}")
    return 0

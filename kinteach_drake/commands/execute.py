"""``kinteach execute TRAJECTORY.csv``: simulate the PD+ execution of a
joint reference (t, q1..q7, dq1..dq7, ddq1..ddq7) on the FR3 model."""

import math
import pathlib


def configure_parser(parser):
    parser.add_argument("trajectory", help="trajectory CSV (kinteach optimize "
                                           "writes one)")
    parser.add_argument("--environment", choices=("pipe", "table", "none"),
                        default="pipe", help="rigid environment in the "
                                             "simulation")
    parser.add_argument("--out", default=None,
                        help="folder for summary.json (optional)")
    parser.add_argument("--settle", type=float, default=0.5,
                        help="simulated time after the reference ends, s")
    parser.add_argument("--meshcat", action="store_true",
                        help="show the execution in Meshcat")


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
    environment = None if args.environment == "none" else args.environment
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
            "trajectory": str(path), "duration_s": trajectory.duration,
            "tracking_rms_rad": tracking["rms_rad"],
            "tracking_max_rad": tracking["max_rad"],
            "touchdowns": touchdowns})
        print(f"wrote {out / 'summary.json'}")
    return 0

"""``kinteach robot execute TRAJECTORY.csv --robot sim|IP``: runs a plan on
an FR3 or on the simulated FR3 (``hardware.execute_loop``):

1. runs ``kinteach check`` on it (the same options) and refuses a plan that
   fails it (exit 1);
2. blends in from the current pose with a jerk-limited move (ruckig) to the
   plan's first sample;
3. on a real robot asks for confirmation (``--yes`` skips it);
4. streams joint positions in joint-impedance mode (``--mode position``)
   or PD+ torques (``--mode torque``);
5. writes the execution as a recording (``--out DIR``: recording.npz and
   summary.json);
6. reports the tracking error and the touch-down speeds.

libfranka's rate limiter is off: a plan that passes the check runs exactly
as planned (the rate limiter would change a command that needs no change,
and clip one that does without saying so). On a robot error: one line with
libfranka's error name, the time and the joint, a clean stop, exit 1."""

import argparse
import pathlib

from kinteach_drake.commands.robot_options import (add_robot_arguments,
                                                   check_robot_argument,
                                                   collision_thresholds,
                                                   real_robot,
                                                   recover_if_asked,
                                                   report_robot_error)


def configure_parser(parser):
    from kinteach_drake.commands.check import add_limit_arguments
    from kinteach_drake.hardware.loops import EXECUTE_THRESHOLD_SCALE

    parser.add_argument("trajectory", help="trajectory CSV (kinteach "
                                           "optimize writes one)")
    add_robot_arguments(parser, threshold_scale=EXECUTE_THRESHOLD_SCALE)
    parser.add_argument("--mode", choices=("position", "torque"),
                        default="position",
                        help="position: joint positions to the robot's "
                             "joint impedance; torque: PD+ torques")
    parser.add_argument("--yes", action="store_true",
                        help="a real robot: run without asking")
    parser.add_argument("--out", default="out/robot-execute",
                        help="folder for recording.npz and summary.json")
    parser.add_argument("--settle", type=float, default=0.2,
                        help="time holding the last sample, s")
    parser.add_argument("--environment",
                        choices=("auto", "pipe", "table", "none"),
                        default="auto",
                        help="--robot sim: the rigid world simulated; auto: "
                             "the one the plan was taught in")
    add_limit_arguments(parser)
    parser.add_argument("--summary", default=None, metavar="FILE",
                        help="summary.json of kinteach optimize, for the "
                             "check's contacts (default: the one beside "
                             "the trajectory, if any)")


def run(args):
    from kinteach_drake import hardware
    from kinteach_drake.commands import check
    from kinteach_drake.commands.execute import plan_environment
    from kinteach_drake.fileio import (check_output_dir, ensure_output_dir,
                                       write_json)
    from kinteach_drake.plan import load_trajectory_csv

    address = check_robot_argument(args.robot)
    path = pathlib.Path(args.trajectory)
    if not (args.settle >= 0 and args.settle < float("inf")):
        raise ValueError(f"--settle: must be a finite time ≥ 0 s, got "
                         f"{args.settle}")
    check_output_dir(args.out, argument="--out")
    thresholds = collision_thresholds(args)
    trajectory = load_trajectory_csv(path)
    print("1. kinteach check:", flush=True)
    check_args = argparse.Namespace(**{
        name: getattr(args, name) for name in (
            "trajectory", "limits", "velocity_limits", "torque_limits",
            "tcp_speed", "contact_speed", "contact_limit_at", "summary")})
    if check.run(check_args) != 0:
        print("kinteach: error: the plan fails kinteach check; not "
              "executed", flush=True)
        return 1
    if address == "sim":
        if args.environment == "auto":
            environment, why = plan_environment(path)
        else:
            environment = None if args.environment == "none" else \
                args.environment
            why = "--environment"
        on_robot = hardware.SimulatedFr3(environment=environment)
        print(f"robot: the simulated FR3 (world: "
              f"{environment or 'none'}; {why})")
    else:
        on_robot = real_robot(address)
        if not args.yes:
            answer = input(f"run {path} ({trajectory.duration:.2f} s, "
                           f"{args.mode} mode) on the {on_robot.name}? "
                           "Keep the user stop in hand. Type yes: ")
            if answer.strip().lower() != "yes":
                print("not executed")
                return 1
    recover_if_asked(args, on_robot)
    print(f"2.–4. blend-in, then the plan in {args.mode} mode", flush=True)
    result = hardware.execute_loop(
        on_robot, trajectory, mode=args.mode, settle=args.settle,
        thresholds=thresholds, meta={"robot": on_robot.name,
                                     "trajectory": str(path)})
    out = ensure_output_dir(args.out, argument="--out")
    extra = result.extra
    if result.recording is not None:
        result.recording.save(out / "recording.npz")
    summary = {"trajectory": str(path), "robot": on_robot.name,
               "mode": args.mode, "ended": result.ended,
               "error": None if result.error is None else {
                   "name": result.error.name, "time_s": result.error.time,
                   "joint": result.error.joint,
                   "line": result.error.line()},
               "blend_in_s": extra["blend_s"], "cycles": result.cycles,
               "rate_limited_cycles": extra["rate_limited_cycles"],
               "tracking": extra["tracking"],
               "touchdowns": extra["touchdowns"]}
    write_json(out / "summary.json", summary)
    print(f"5. wrote {out / 'recording.npz'} and {out / 'summary.json'}")
    if extra["tracking"] is not None:
        print(f"6. blend-in {extra['blend_s']:.3f} s; tracking RMS "
              f"{extra['tracking']['rms_rad'] * 1000:.2f} mrad, max "
              f"{extra['tracking']['max_rad'] * 1000:.2f} mrad")
        for k, event in enumerate(extra["touchdowns"], 1):
            print(f"  touch-down {k} at {event['time_s']:.3f} s: approach "
                  f"{event['approach_speed_mps'] * 1000:.1f} mm/s, peak "
                  f"force {event['peak_force_N']:.1f} N")
    if result.error is not None:
        return report_robot_error(result.error)
    return 0

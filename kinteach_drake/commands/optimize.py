"""``kinteach optimize RECORDING --out DIR``: from a recording to the
time-optimal, contact-aware joint reference (paper §V-B to §V-D).

recording → contacts (annotated in the file, else detected) → path of
``--points`` knots → TOPP → 1 kHz reference. Writes ``DIR/trajectory.csv``
(``t, q1..q7, dq1..dq7, ddq1..ddq7``), ``DIR/summary.json`` and
``DIR/topp.png`` (ṡ²(s) with its bounds, and q_ref(t)).
"""

from __future__ import annotations

import math
import sys

import numpy as np

from kinteach_drake.commands.check import (add_limit_arguments,
                                           limits_from_args)


def configure_parser(parser):
    parser.add_argument("recording",
                        help="recording file: .npz (ours) or .csv (ours or "
                             "libfranka / franka_ros column names)")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="output folder (created if needed)")
    parser.add_argument("--time-unit", choices=("s", "ns"), default="s",
                        help="unit of a CSV's time column")
    parser.add_argument("--points", type=int, default=350, metavar="N",
                        help="knots of the path, which are the TOPP's grid")
    parser.add_argument("--contact-neighbors", type=int, default=1,
                        metavar="J",
                        help="the contact limit also holds at J knots on "
                             "each side of a contact")
    add_limit_arguments(parser)
    parser.add_argument("--objective", choices=("lp", "time"),
                        default="lp",
                        help="lp: maximise Σ ṡ² (the time-optimal profile, "
                             "fast); time: the traversal time itself, as an "
                             "SOCP (same optimum; bang-bang profile only, "
                             "so not with the fr3 limits' jerk)")
    parser.add_argument("--solver", choices=("clarabel", "osqp"),
                        default="clarabel",
                        help="convex solver (osqp: first order; it does "
                             "not converge on the smooth profile's LP)")
    parser.add_argument("--rate", type=float, default=1000.0, metavar="HZ",
                        help="sample rate of trajectory.csv, Hz")


def _contacts(demo):
    """The recording's annotated contacts, else the detected ones (from the
    wrench, or the joint torques), else none; and where they came from."""
    from kinteach_drake.record import detect_contacts

    if demo.contacts:
        return demo.contacts, "annotated"
    if demo.wrench is None and demo.tau is None:
        return (), "none (no wrench or joint torques recorded to detect them)"
    return detect_contacts(demo), "detected"


def _approach_speeds(plant, traj, path):
    """The normal TCP speed |nᵀ J q̇| (m/s) of the reference at each
    contact of the path."""
    from kinteach_drake import plan

    approach = []
    for contact in path.contacts:
        k = int(np.argmin(np.abs(traj.s - contact.s)))
        speed = plan.contact_speed_coefficients(
            plant, traj.q[k:k + 1], traj.dq[k:k + 1], [contact.normal])[0]
        approach.append(abs(float(speed)))
    return approach


def _plot(result, traj, path, filename):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from kinteach_drake.fileio import save_figure

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6))
    top.plot(result.s, result.b_velocity, color="0.6", lw=1,
             label="velocity bound")
    if np.any(result.b_upper < result.b_velocity):
        top.plot(result.s, result.b_upper, color="tab:orange", lw=1,
                 ls="--", label="velocity and contact bound")
    top.plot(result.s, result.b, color="k", lw=1.5, label="ṡ² (TOPP)")
    finite = result.b_velocity[np.isfinite(result.b_velocity)]
    top.set_ylim(0, 1.2 * max(result.b.max(), 1e-12) if finite.size == 0
                 else min(1.2 * finite.max(), 3 * max(result.b.max(), 1e-12)))
    colors = {"touchdown": "tab:green", "liftoff": "tab:red"}
    for contact in path.contacts:
        top.axvline(contact.s, color=colors[contact.kind], lw=1,
                    label=contact.kind)
    handles, labels = top.get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    top.legend(unique.values(), unique.keys(), fontsize=7, loc="upper right")
    top.set_xlabel("path coordinate s")
    top.set_ylabel("ṡ² (1/s²)")
    top.set_title(f"time-optimal parameterization: {result.traversal_time:.3f}"
                  f" s ({result.objective}, {result.solver})")
    for j in range(traj.q.shape[1]):
        bottom.plot(traj.t, traj.q[:, j], lw=1, label=f"q{j + 1}")
    bottom.set_xlabel("time (s)")
    bottom.set_ylabel("q_ref (rad)")
    bottom.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.tight_layout()
    save_figure(fig, filename)


def run(args):
    from kinteach_drake import execute, plan, robot
    from kinteach_drake.cli import reported_warnings
    from kinteach_drake.fileio import (check_output_dir, ensure_output_dir,
                                       write_json)
    from kinteach_drake.plan import extract_path, resample
    from kinteach_drake.record import load_demonstration

    if args.points < 4:
        raise ValueError(f"--points: need at least 4 knots, got "
                         f"{args.points}")
    if args.contact_neighbors < 0:
        raise ValueError(f"--contact-neighbors: must be ≥ 0, got "
                         f"{args.contact_neighbors}")
    limits = limits_from_args(args, contact_neighbors=args.contact_neighbors)
    profile = "smooth" if args.objective == "lp" else "bang-bang"
    if profile == "bang-bang" and (limits.jerk is not None
                                   or limits.torque_rate is not None):
        raise ValueError("--objective: time (the SOCP) needs the bang-bang "
                         "profile, which cannot hold the fr3 limits' jerk "
                         "and torque rate; use --objective lp or --limits "
                         "paper")
    if not (math.isfinite(args.rate) and args.rate > 0):
        raise ValueError(f"--rate: must be a finite rate > 0 Hz, got "
                         f"{args.rate}")
    check_output_dir(args.out, argument="--out")
    with reported_warnings():
        demo = load_demonstration(args.recording, time_unit=args.time_unit)
        contacts, source = _contacts(demo)
        path = extract_path(demo.with_contacts(contacts),
                            n_points=args.points)
    plant = robot.SharedFr3Plant(with_tool=True)
    result = plan.solve_topp(path, limits=limits, grid="knots",
                             objective=args.objective, solver=args.solver,
                             plant=plant, profile=profile)
    traj = resample(path, result, rate_hz=args.rate)
    approach = _approach_speeds(plant, traj, path)
    contacts = execute.contacts_of(path, result)
    check = execute.check_trajectory(traj, limits, plant=plant,
                                     contacts=contacts)
    if not check.passed:
        name, joint, ratio, time = check.violations()[0]
        who = "contact" if name == "contact_speed" else "joint"
        print(f"kinteach: error: the plan violates the {args.limits} "
              f"limits on its 1 kHz stream (kinteach check): {name} "
              f"{ratio:.4f} × the limit ({who} {joint}, t = {time:.3f} s); "
              f"nothing written", file=sys.stderr)
        print(check.table(), file=sys.stderr)
        return 1

    out = ensure_output_dir(args.out, argument="--out")
    files = {"trajectory": out / "trajectory.csv",
             "summary": out / "summary.json", "plot": out / "topp.png"}
    traj.save_csv(files["trajectory"])
    _plot(result, traj, path, files["plot"])
    summary = {
        "recording": str(args.recording),
        "teaching_duration_s": demo.duration,
        "executed_duration_s": traj.duration,
        "traversal_time_s": result.traversal_time,
        "speedup": demo.duration / result.traversal_time,
        "contacts_source": source,
        "contacts": [
            {"kind": c.kind, "time_s": c.time, "s": c.s, "knot": c.index,
             "normal": c.normal, "trajectory_time_s": mark.time,
             "approach_speed_reference_mps": speed,
             "contact_speed_limit_mps": limits.contact_speed}
            for c, speed, mark in zip(path.contacts, approach, contacts)],
        "path": {"knots": path.num_knots, "length_rad": path.length},
        "limits": {"preset": args.limits,
                   "velocity_rad_s": limits.velocity,
                   "velocity_position_dependent":
                       limits.velocity_formula is not None,
                   "torque_nm": limits.torque,
                   "acceleration_rad_s2": limits.acceleration,
                   "jerk_rad_s3": limits.jerk,
                   "torque_rate_nm_s": limits.torque_rate,
                   "tcp_speed_mps": limits.tcp_speed,
                   "contact_speed_mps": limits.contact_speed,
                   "contact_neighbors": limits.contact_neighbors,
                   "contact_limit_at": limits.contact_limit_at},
        "profile": result.profile,
        "scp_iterations": result.iterations,
        "lower_bound_time_s": result.lower_bound_time,
        "objective": result.objective,
        "solver": result.solver,
        "status": result.status,
        "message": result.message,
        "topp_dynamics_s": result.dynamics_time,
        "topp_build_s": result.build_time,
        "topp_solve_s": result.solve_time,
        "slack": {name: {"minimum": slack.minimum,
                         "binding_knots": int(slack.binding.size)}
                  for name, slack in result.slack.items()},
        "check": check.to_dict(),
        "max_joint_velocity_ratio": float(np.max(check.ratio["velocity"])),
        "max_torque_ratio": float(np.max(check.ratio["torque"]))
        if "torque" in check.ratio else None,
        "rate_hz": args.rate,
        "samples": int(traj.t.size),
        "files": {k: v.name for k, v in files.items()},
    }
    write_json(files["summary"], summary)
    print(f"teaching {demo.duration:.3f} s → executed "
          f"{result.traversal_time:.3f} s (speed-up "
          f"{summary['speedup']:.2f}); {len(path.contacts)} contacts "
          f"({source}); TOPP {1e3 * result.total_time:.1f} ms")
    for name in ("trajectory", "summary", "plot"):
        print(f"{name}: {files[name]}")
    return 0

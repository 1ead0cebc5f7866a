"""``kinteach optimize RECORDING --out DIR``: from a recording to the
time-optimal, contact-aware joint reference (paper §V-B to §V-D).

recording → contacts (``--contacts-from``, else annotated in the file, else
detected with the same settings and flags as ``kinteach inspect``) → path
of ``--points`` knots → TOPP → 1 kHz reference (with ``--keep-dwell``, the
stationary stretches in contact as holds). Writes ``DIR/trajectory.csv``
(``t, q1..q7, dq1..dq7, ddq1..ddq7``), ``DIR/summary.json`` and
``DIR/topp.png`` (ṡ²(s) with its bounds, and q_ref(t)).
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from kinteach_drake.commands.check import (add_limit_arguments,
                                           limits_from_args)
from kinteach_drake.commands.recording_options import (
    add_detection_arguments, add_recording_arguments)
from kinteach_drake.errors import as_option_error

# The path filter's rule: min(10 Hz, a quarter of the sampling rate).
_PATH_CUTOFF_HZ, _PATH_CUTOFF_NYQUIST = 10.0, 0.5


def configure_parser(parser):
    add_recording_arguments(parser)
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="output folder (created if needed)")
    parser.add_argument("--contacts-from", metavar="RECORDING",
                        default=None,
                        help="take the contacts annotated in this recording "
                             "(add_contact, saved with Demonstration.save) "
                             "instead of those of RECORDING or the detected "
                             "ones")
    parser.add_argument("--keep-dwell", type=float, metavar="SECONDS",
                        default=None,
                        help="beyond the paper: every stretch in contact "
                             "where the arm stood still for longer than "
                             "SECONDS becomes a hold of its taught duration "
                             "(default: off, the paper's path keeps only "
                             "geometry and drops it)")
    parser.add_argument("--path-cutoff-hz", type=float, metavar="HZ",
                        default=argparse.SUPPRESS,
                        help="zero-phase low-pass of q before the path is "
                             "extracted, Hz (default: min(10 Hz, half the "
                             "Nyquist frequency))")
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
    add_detection_arguments(parser)


def _contacts(demo, args, options):
    """The contacts of ``--contacts-from``, else the recording's annotated
    contacts, else the detected ones (exactly those ``kinteach inspect``
    prints with the same flags), else none; and where they came from."""
    from kinteach_drake.commands.recording_options import (detect,
                                                           load_recording)
    from kinteach_drake.record import ContactTransition

    if args.contacts_from is not None:
        other = load_recording(args, args.contacts_from,
                               argument="--contacts-from")
        if not other.contacts:
            raise ValueError(
                f"--contacts-from: {args.contacts_from} has no annotated "
                "contacts; add them with add_contact and save the recording")
        step = float(np.median(np.diff(demo.t)))
        mapped = []
        for c in other.contacts:
            try:
                k = demo.nearest_index(c.time)
            except ValueError:
                k = None
            if k is None or abs(demo.t[k] - c.time) > 0.5 * step:
                raise ValueError(
                    f"--contacts-from: the {c.kind} at t = {c.time:.4f} s is "
                    f"not at a sample of {args.recording} (t = "
                    f"{demo.t[0]:.4f} .. {demo.t[-1]:.4f} s); annotate the "
                    "same recording")
            mapped.append(ContactTransition(index=k, time=float(demo.t[k]),
                                            kind=c.kind, q=demo.q[k],
                                            normal=c.normal))
        return tuple(mapped), f"from {args.contacts_from}"
    if demo.contacts:
        return demo.contacts, "annotated"
    signals, detected = detect(demo, options)
    if signals is None:
        return (), "none (no wrench or joint torques recorded to detect them)"
    return detected, "detected"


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


def _stream_contacts(path, results, traj):
    """The path's contacts as marks of the 1 kHz stream (for the check):
    at the time the TOPP reaches each contact's s; with --keep-dwell (the
    path cut into pieces with holds between them) at the first sample of
    the joined stream that reaches it."""
    from kinteach_drake import execute

    if len(results) == 1 and traj.t.size and np.all(np.diff(traj.s) > 0):
        return execute.contacts_of(path, results[0])
    last = traj.t.size - 1
    return [execute.StreamContact(
                float(traj.t[min(int(np.searchsorted(traj.s, c.s)), last)]),
                c.normal, c.kind)
            for c in path.contacts]


def _plot(results, spans, traj, path, filename):
    """ṡ²(s) of each piece (one without --keep-dwell) on the whole path's
    s, with its bounds and the contacts; q_ref(t) below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from kinteach_drake.fileio import save_figure

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6))
    peak, bound_peak = 1e-12, 0.0
    for result, (s0, scale) in zip(results, spans):
        s_, factor = s0 + scale * result.s, scale ** 2
        top.plot(s_, factor * result.b_velocity, color="0.6", lw=1,
                 label="velocity bound")
        if np.any(result.b_upper < result.b_velocity):
            top.plot(s_, factor * result.b_upper, color="tab:orange", lw=1,
                     ls="--", label="velocity and contact bound")
        top.plot(s_, factor * result.b, color="k", lw=1.5,
                 label="ṡ² (TOPP)")
        peak = max(peak, factor * float(result.b.max()))
        finite = result.b_velocity[np.isfinite(result.b_velocity)]
        if finite.size:
            bound_peak = max(bound_peak, factor * float(finite.max()))
    top.set_ylim(0, 1.2 * peak if bound_peak == 0.0
                 else min(1.2 * bound_peak, 3 * peak))
    colors = {"touchdown": "tab:green", "liftoff": "tab:red"}
    for contact in path.contacts:
        top.axvline(contact.s, color=colors[contact.kind], lw=1,
                    label=contact.kind)
    handles, labels = top.get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    top.legend(unique.values(), unique.keys(), fontsize=7, loc="upper right")
    top.set_xlabel("path coordinate s")
    top.set_ylabel("ṡ² (1/s²)")
    traversal = sum(r.traversal_time for r in results)
    top.set_title(f"time-optimal parameterization: {traversal:.3f} s "
                  f"({results[0].objective}, {results[0].solver}"
                  f"{f', {len(results)} pieces' if len(results) > 1 else ''})")
    for j in range(traj.q.shape[1]):
        bottom.plot(traj.t, traj.q[:, j], lw=1, label=f"q{j + 1}")
    bottom.set_xlabel("time (s)")
    bottom.set_ylabel("q_ref (rad)")
    bottom.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.tight_layout()
    save_figure(fig, filename)


def _path_cutoff(args, demo):
    """The path filter's cutoff, Hz: --path-cutoff-hz, else min(10 Hz,
    half the Nyquist frequency)."""
    if hasattr(args, "path_cutoff_hz"):
        return args.path_cutoff_hz
    return min(_PATH_CUTOFF_HZ, _PATH_CUTOFF_NYQUIST * 0.5 * demo.rate_hz)


def _environment(demo):
    """The world the recording was taught in (its meta), if it names one
    of ours."""
    from kinteach_drake.robot.world import ENVIRONMENTS

    environment = demo.meta.get("environment")
    return environment if environment in ENVIRONMENTS else None


def run(args):
    from kinteach_drake import execute, plan, robot
    from kinteach_drake.cli import reported_warnings
    from kinteach_drake.commands.recording_options import (detection_options,
                                                           load_recording)
    from kinteach_drake.fileio import (check_output_dir, ensure_output_dir,
                                       write_json)
    from kinteach_drake.plan import (dwell_knots, extract_path, find_dwells,
                                     join_with_holds, resample,
                                     split_at_dwells)

    if args.points < 4:
        raise ValueError(f"--points: need at least 4 knots, got "
                         f"{args.points}")
    if args.contact_neighbors < 0:
        raise ValueError(f"--contact-neighbors: must be ≥ 0, got "
                         f"{args.contact_neighbors}")
    if args.keep_dwell is not None and not (
            math.isfinite(args.keep_dwell) and args.keep_dwell > 0):
        raise ValueError(f"--keep-dwell: must be a duration > 0 s, got "
                         f"{args.keep_dwell}")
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
    options = detection_options(args)
    check_output_dir(args.out, argument="--out")
    with reported_warnings():
        demo = load_recording(args)
        contacts, source = _contacts(demo, args, options)
        demo = demo.with_contacts(contacts)
        try:
            path = extract_path(demo, n_points=args.points,
                                filter_cutoff_hz=_path_cutoff(args, demo))
        except ValueError as error:
            raise as_option_error(
                error, {"filter_cutoff_hz": "--path-cutoff-hz"}) from None
    dwells = () if args.keep_dwell is None else find_dwells(demo,
                                                             args.keep_dwell)
    holds = dwell_knots(path, dwells)
    pieces = split_at_dwells(path, holds)
    plant = robot.SharedFr3Plant(with_tool=True)
    results, trajectories = [], []
    for piece in pieces:
        result = plan.solve_topp(piece, limits=limits, grid="knots",
                                 objective=args.objective,
                                 solver=args.solver, plant=plant,
                                 profile=profile)
        results.append(result)
        trajectories.append(resample(piece, result, rate_hz=args.rate))
    if len(pieces) == 1 and not holds:
        traj = trajectories[0]
    else:
        traj = join_with_holds(path, holds, pieces, trajectories)
    spans = [(float(path.s[a]), float(path.s[a + p.num_knots - 1]
                                      - path.s[a]))
             for p, a in zip(pieces, np.cumsum(
                 [0] + [p.num_knots - 1 for p in pieces[:-1]]))]
    approach = _approach_speeds(plant, traj, path)
    marks = _stream_contacts(path, results, traj)
    check = execute.check_trajectory(traj, limits, plant=plant,
                                     contacts=marks)
    if not check.passed:
        name, joint, ratio, time = check.violations()[0]
        who = "contact" if name == "contact_speed" else "joint"
        print(f"kinteach: error: the plan violates the {args.limits} "
              f"limits on its 1 kHz stream (kinteach check): {name} "
              f"{ratio:.4f} × the limit ({who} {joint}, t = {time:.3f} s); "
              f"nothing written", file=sys.stderr)
        print(check.table(), file=sys.stderr)
        return 1
    traversal = sum(r.traversal_time for r in results) + \
        sum(duration for _, duration in holds)
    result = results[0]

    out = ensure_output_dir(args.out, argument="--out")
    files = {"trajectory": out / "trajectory.csv",
             "summary": out / "summary.json", "plot": out / "topp.png"}
    traj.save_csv(files["trajectory"])
    _plot(results, spans, traj, path, files["plot"])
    summary = {
        "recording": str(args.recording),
        "environment": _environment(demo),
        "teaching_duration_s": demo.duration,
        "executed_duration_s": traj.duration,
        "traversal_time_s": traversal,
        "speedup": demo.duration / traversal,
        "contacts_source": source,
        "contacts": [
            {"kind": c.kind, "time_s": c.time, "s": c.s, "knot": c.index,
             "normal": c.normal, "trajectory_time_s": mark.time,
             "approach_speed_reference_mps": speed,
             "contact_speed_limit_mps": limits.contact_speed}
            for c, speed, mark in zip(path.contacts, approach, marks)],
        "dwell": {"keep_dwell_s": args.keep_dwell,
                  "holds": [{"knot": k, "duration_s": d} for k, d in holds],
                  "stationary_in_contact": [
                      {"time_s": d.time, "duration_s": d.duration}
                      for d in dwells]},
        "path": {"knots": path.num_knots, "length_rad": path.length,
                 "filter_cutoff_hz": _path_cutoff(args, demo),
                 "pieces": len(pieces)},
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
        "scp_iterations": sum(r.iterations for r in results),
        "lower_bound_time_s": None if any(
            r.lower_bound_time is None for r in results) else sum(
            r.lower_bound_time for r in results) + sum(
            duration for _, duration in holds),
        "objective": result.objective,
        "solver": result.solver,
        "status": result.status if len(results) == 1 else
        [r.status for r in results],
        "message": result.message if len(results) == 1 else
        [r.message for r in results],
        "topp_dynamics_s": sum(r.dynamics_time for r in results),
        "topp_build_s": sum(r.build_time for r in results),
        "topp_solve_s": sum(r.solve_time for r in results),
        "slack": {name: {"minimum": min(r.slack[name].minimum
                                        for r in results if name in r.slack),
                         "binding_knots": int(sum(r.slack[name].binding.size
                                                  for r in results
                                                  if name in r.slack))}
                  for name in dict.fromkeys(n for r in results
                                            for n in r.slack)},
        "check": check.to_dict(),
        "max_joint_velocity_ratio": float(np.max(check.ratio["velocity"])),
        "max_torque_ratio": float(np.max(check.ratio["torque"]))
        if "torque" in check.ratio else None,
        "rate_hz": args.rate,
        "samples": int(traj.t.size),
        "files": {k: v.name for k, v in files.items()},
    }
    write_json(files["summary"], summary)
    dwell_text = "" if args.keep_dwell is None else \
        f", {len(holds)} holds ({sum(d for _, d in holds):.3f} s)"
    print(f"teaching {demo.duration:.3f} s → executed "
          f"{traversal:.3f} s (speed-up "
          f"{summary['speedup']:.2f}); {len(path.contacts)} contacts "
          f"({source}){dwell_text}; TOPP "
          f"{1e3 * sum(r.total_time for r in results):.1f} ms")
    if args.keep_dwell is None:
        print("  dwell: dropped (the path keeps only geometry); "
              "--keep-dwell SECONDS keeps the stationary stretches in contact")
    for name in ("trajectory", "summary", "plot"):
        print(f"{name}: {files[name]}")
    return 0

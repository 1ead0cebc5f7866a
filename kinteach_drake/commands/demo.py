"""``kinteach demo --out DIR``: the whole framework end to end in
simulation — the simulated operator teaches the wiping task on the pipe
with the impact-aware controller, the recording is saved, contacts are
detected, the path extracted, the time-optimal contact-aware trajectory
computed and the execution simulated (Experiment C), with a Meshcat replay
of the teaching and the execution."""

import math
import sys
import time


def configure_parser(parser):
    parser.add_argument("--out", default="out/demo", help="output folder")
    parser.add_argument("--meshcat", action="store_true",
                        help="also show it live in Meshcat (prints the URL)")
    parser.add_argument("--replay-fps", type=float, default=20.0,
                        help="frames per second of the replay animation")


def table(summary) -> str:
    """The demo's result table (plain text)."""
    rows = [
        ("teaching duration", f"{summary['teaching_duration_s']:.2f} s"),
        ("executed duration", f"{summary['executed_duration_s']:.2f} s"),
        ("speed-up", f"{summary['speedup']:.2f}×"),
        ("TOPP build + solve",
         f"{1000 * (summary['topp_build_s'] + summary['topp_solve_s']):.1f}"
         f" ms (total with dynamics and the between-grid check: "
         f"{1000 * summary['topp_total_s']:.0f} ms, "
         f"{summary['topp_iterations']} SCP iterations, "
         f"{summary['topp_refinement']['rounds']} refinement rounds)"),
        ("lower bound (no jerk, torque rate, continuity)",
         f"{summary['lower_bound_time_s']:.2f} s"),
        ("contacts found",
         f"{summary['contacts_detected']} touch-downs "
         f"(true: {summary['contacts_true']})"),
    ]
    for k, event in enumerate(summary["touchdowns"], 1):
        executed = event["approach_speed_execution_mps"]
        rows.append((f"touch-down {k} speed",
                     f"teaching {1000 * event['approach_speed_teaching_mps']:.1f}"
                     f" mm/s, executing "
                     + (f"{1000 * executed:.1f} mm/s" if executed is not None
                        else "—")
                     + f" (limit {1000 * event['contact_speed_limit_mps']:.0f}"
                       " mm/s)"))
    rows.append(("tracking error",
                 f"RMS {1000 * summary['tracking_rms_rad']:.2f} mrad, max "
                 f"{1000 * summary['tracking_max_rad']:.2f} mrad"))
    check = summary["check"]
    ratios = ", ".join(f"{name.replace('_', ' ')} {check[name]['worst_ratio']:.3f}"
                       for name in ("position", "velocity", "acceleration",
                                    "jerk", "torque", "torque_rate",
                                    "contact_speed") if name in check)
    rows.append((f"limits on the 1 kHz stream ({summary['setup']['limit_set']})",
                 f"{ratios} of the limit ("
                 + ("every ratio ≤ 1" if check["passed"] else "VIOLATED")
                 + ", kinteach check)"))
    width = max(len(name) for name, _ in rows)
    return "\n".join(f"  {name:<{width}}  {value}" for name, value in rows)


def run(args):
    from pydrake.geometry import Meshcat

    from kinteach_drake import teach
    from kinteach_drake.experiments.wiping import run_wiping
    from kinteach_drake.fileio import ensure_output_dir, write_json

    if not (math.isfinite(args.replay_fps) and args.replay_fps > 0):
        raise ValueError(f"--replay-fps: must be > 0 and finite, got "
                         f"{args.replay_fps}")
    out = ensure_output_dir(args.out, argument="--out")
    started = time.perf_counter()
    meshcat = Meshcat()
    teach.SetDefaultCamera(meshcat)
    if args.meshcat:
        print(f"Meshcat: {meshcat.web_url()}", flush=True)

    def progress(message):
        print(f"[{time.perf_counter() - started:5.1f} s] {message}",
              file=sys.stderr, flush=True)

    summary = run_wiping(out, meshcat=meshcat,
                         meshcat_period=1.0 / args.replay_fps,
                         progress=progress)
    summary.pop("_objects")
    progress("writing the Meshcat replay ...")
    page = teach.WriteReplayHtml(meshcat, out / "replay.html")
    summary["replay_html_bytes"] = page.stat().st_size
    summary["demo_wall_time_s"] = time.perf_counter() - started
    write_json(out / "summary.json", summary)
    print("kinteach demo: teach → record → detect → path → optimize → "
          "execute (simulated FR3, pipe wiping)")
    print(table(summary))
    print(f"wrote {out}/summary.json, recording.npz, trajectory.csv, "
          f"fig6.png, replay.html ({summary['replay_html_bytes'] / 1e6:.1f}"
          f" MB) in {summary['demo_wall_time_s']:.0f} s")
    return 0

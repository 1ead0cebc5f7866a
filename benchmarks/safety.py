"""Benchmark of the safe-stop campaign (issue 9, items 1 and 2): seeded
trials over the FR3 workspace without operator force after entry, then the
same campaign with a constant push of 0–30 N toward the surface.

Bar: 100 % safe (touch-down at ζ = 1 mm no faster than 3·|v_ths|, or a stop
before the surface) for the state-dependent law wherever the braking stays
within the FR3's limits; the limited trials are counted separately. Writes
the "safety" section of benchmarks/RESULTS.md and copies the two figures to
docs/.

    .venv/bin/python benchmarks/safety.py [--n 300] [--n-push 100]
        [--jobs 2] [--seed 0] [--out out/safety]

With ``--scenes N`` it runs, instead, N scene trials (surfaces read from
SceneGraph: spheres, cylinders, box edges, corners, moving plates; the
default law) and writes the "safety-scenes" section and docs/safety_scenes.png.
"""

import argparse
import json
import pathlib
import shutil
import sys
import time

import numpy as np
from results import machine, update_section  # noqa: I100 (local module)

from kinteach_drake.experiments import safety

DOCS = pathlib.Path(__file__).resolve().parents[1] / "docs"
LABELS = {"state_dependent": "state-dependent, default law (ϱ_S, hold "
                             "reaction, normal decoupling)",
          "state_dependent_paper": "state-dependent, the paper's law (eq. 3 "
                                   "and 13, ϱ_S)",
          "free": "free motion", "constant": "constant d = 60 N·s/m"}


def _fmt(value, scale=1.0, digits=1):
    return "—" if value is None else f"{value * scale:.{digits}f}"


def _law_rows(summary):
    lines = ["| law | profile | trials | within limits | safe (within) | "
             "1-D analysis predicts > 3·|v_ths| | safe where 1-D predicts "
             "safe | effort-limited | rate-limited | joint-limited | "
             "safe (limited) | "
             "safe (all trials) | stopped short | timed out | "
             "median / max touch-down (mm/s) |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
             "---:|---:|---:|"]
    for law, label in LABELS.items():
        for profile, row in summary[law].items():
            pct = (lambda f: "—" if f is None else f"{100 * f:.1f} %")
            lines.append(
                f"| {label} | {profile} | {row['trials']} | "
                f"{row['within_limits']} | {pct(row['safe_fraction'])} | "
                f"{row.get('predicted_unsafe_by_1d_analysis', '—')} | "
                f"{pct(row.get('safe_fraction_where_1d_predicts_safe'))} | "
                f"{row['torque_limited']} | {row['rate_limited']} | "
                f"{row['joint_limited']} | "
                f"{pct(row['limited_safe_fraction'])} | "
                f"{pct(row['safe_fraction_all_trials'])} | "
                f"{row['stopped_short']} | {row['timed_out']} | "
                f"{_fmt(row['touchdown_speed_median'], 1e3)} / "
                f"{_fmt(row['touchdown_speed_max'], 1e3)} |")
    return lines


def _unsafe_within(rows, law):
    """Unsafe trials within the limits where the 1-D analysis predicts a
    safe touch-down: the ones the bar counts against the law."""
    bound = safety.SAFE_FACTOR * abs(safety.V_THS)
    return [r for r in rows if r["method"] == law and r["reachable"]
            and not safety.is_limited(r) and not r["safe"]
            and r["touchdown_speed_1d"] <= bound]


def _describe(row):
    trial = row["trial"]
    off = np.degrees(np.arccos(np.clip(
        -np.dot(trial["normal"], trial["direction"]), -1, 1)))
    tilt = np.degrees(np.arccos(np.clip(trial["normal"][2], -1, 1)))
    return (f"trial {trial['index']}: {trial['profile']}, p_ths "
            f"{trial['p_ths']:.2f} m, surface tilted {tilt:.0f}°, approach "
            f"{off:.0f}° off the normal at {row['approach_speed']:.2f} m/s "
            f"→ {1e3 * row['touchdown_speed']:.1f} mm/s (1-D analysis: "
            f"{1e3 * row['touchdown_speed_1d']:.1f} mm/s)")


def _push_rows(rows):
    edges = (0.0, 10.0, 20.0, 30.0001)
    lines = ["| law | push (N) | trials | touched | safe | median / max "
             "touch-down (mm/s) |", "|---|---|---:|---:|---:|---:|"]
    for law, label in LABELS.items():
        for lo, hi in zip(edges[:-1], edges[1:]):
            group = [r for r in rows if r["method"] == law and r["reachable"]
                     and lo <= r["trial"]["push"] < hi]
            touched = [r["touchdown_speed"] for r in group
                       if r["touchdown_speed"] is not None]
            safe = sum(r["safe"] for r in group)
            lines.append(
                f"| {label} | {lo:.0f}–{min(hi, 30):.0f} | {len(group)} | "
                f"{len(touched)} | {safe} | "
                f"{_fmt(np.median(touched) if touched else None, 1e3)} / "
                f"{_fmt(max(touched) if touched else None, 1e3)} |")
    return lines


def _resummarize(folder):
    """summary.json, touchdown.png (and push.png) of ``folder`` rewritten
    from its trials.json; returns the summary."""
    from kinteach_drake.fileio import write_json

    old = json.loads((folder / "summary.json").read_text())
    rows = json.loads((folder / "trials.json").read_text())
    summary = safety.summarize(rows)
    summary.update({key: old[key] for key in (
        "n", "seed", "push_max_N", "draws_for_reachability", "v_ths",
        "safe_factor", "wall_time_s")})
    write_json(folder / "summary.json", summary)
    safety.plot_touchdown(rows, folder / "touchdown.png")
    if summary["push_max_N"]:
        safety.plot_push(rows, folder / "push.png")
    return summary


def _progress(done, total, row):
    if done % 100 == 0 or done == total:
        print(f"[{done}/{total}] trial runs", file=sys.stderr, flush=True)


def scene_section(args, out):
    """The scene trials (``--scenes``): run, or with ``--report-only`` read
    back, and written to the "safety-scenes" section."""
    folder = out / "scenes"
    if args.report_only:
        summary = json.loads((folder / "summary.json").read_text())
    else:
        summary = safety.run_safety(folder, n=0, scenes=args.scenes,
                                    seed=args.seed, jobs=args.jobs,
                                    laws=("state_dependent",),
                                    progress=_progress)
    rows = [r for r in json.loads((folder / "trials.json").read_text())
            if r.get("scene")]
    DOCS.mkdir(exist_ok=True)
    shutil.copyfile(folder / "scenes.png", DOCS / "safety_scenes.png")
    pct = (lambda f: "—" if f is None else f"{100 * f:.1f} %")
    lines = [
        "## Safe-stop campaign on surfaces from the scene (issue 17, item 6)",
        "",
        f"Measured {machine()}; `benchmarks/safety.py --scenes "
        f"{summary['scenes']} --jobs {args.jobs} --seed {summary['seed']}` "
        f"(`kinteach experiment safety --n 0 --scenes {summary['scenes']}` "
        f"underneath), in {summary['wall_time_s'] / 60:.1f} min. Seeded "
        "scene trials, the kinds in turn (`experiments.surfaces.draw_case`): "
        "a sphere of radius 3–10 cm approached 0–2.5 cm off its centre "
        "line, the pipe's cylinder 0–60° from its top line, the top edge of "
        "a box, a 90° corner of two walls, a plate rising toward the tool "
        "at 0.05–0.2 m/s; straight down at 0.1–0.8 m/s with the tool "
        "pointing down, x, y and the orientation held as in Experiment A, "
        "the default law (h5, p_ths 0.15 m, 0.1 m for the plates, v_ths = "
        "−2 mm/s, torque-rate limit 1000 N·m/s). Measured on the true "
        "geometry (closed forms). Safe as for the planes: no touch-down "
        "faster than 3·|v_ths| = 6 mm/s at a true gap of 1 mm; the column "
        "*safe, stops within 5 mm* applies the surfaces experiment's "
        "stricter bar.",
        "",
        "| kind | trials | within limits | safe (within) | safe (all "
        "trials) | safe, stops within 5 mm | touched | stopped short | "
        "timed out | max touch-down (mm/s) | largest stop gap (mm) | "
        "effort- / rate- / joint-limited |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for kind, row in summary["scene"].items():
        if kind == "worst_case":
            continue
        lines.append(
            f"| {kind} | {row['trials']} | {row['within_limits']} | "
            f"{pct(row['safe_fraction'])} | "
            f"{pct(row['safe_fraction_all_trials'])} | "
            f"{pct(row['safe_within_5mm_fraction'])} | {row['touched']} | "
            f"{row['stopped_short']} | {row['timed_out']} | "
            f"{_fmt(row['touchdown_speed_max'], 1e3)} | "
            f"{_fmt(row['stop_gap_max'], 1e3)} | {row['torque_limited']} / "
            f"{row['rate_limited']} / {row['joint_limited']} |")
    far = sorted((r for r in rows if r["stopped_short"]
                  and r["stop_gap"] > 5e-3), key=lambda r: -r["stop_gap"])
    lines += ["", f"Stops farther than 5 mm: {len(far)}" +
              (":" if far else ".")]
    lines += [f"- {r['trial']['case']} at {r['approach_speed']:.2f} m/s: "
              f"{1e3 * r['stop_gap']:.1f} mm short" for r in far[:8]]
    lines += ["", "![scene trials](../docs/safety_scenes.png)"]
    update_section("safety-scenes", "\n".join(lines))
    print("\n".join(lines))
    print("wrote benchmarks/RESULTS.md")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/safety")
    parser.add_argument("--n", type=int, default=300)
    parser.add_argument("--n-push", type=int, default=100)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--report-only", action="store_true",
                        help="rewrite the section from the files of an "
                        "earlier run in --out (no simulation)")
    parser.add_argument("--scenes", type=int, default=0,
                        help="run this many scene trials instead (the "
                             "safety-scenes section)")
    args = parser.parse_args()
    out = pathlib.Path(args.out)
    if args.scenes:
        return scene_section(args, out)

    if args.report_only:
        # Summaries and figures again from the saved trials (the campaign's
        # own meta data kept), so that a change of the summary needs no new
        # simulation.
        summary, push = (_resummarize(out / name) for name in
                         ("no_push", "push"))
        args.n, args.n_push = summary["n"], push["n"]
        args.seed = summary["seed"]
        wall, wall_push = summary["wall_time_s"], push["wall_time_s"]
    else:
        started = time.perf_counter()
        summary = safety.run_safety(out / "no_push", n=args.n,
                                    seed=args.seed, jobs=args.jobs,
                                    progress=_progress)
        wall = time.perf_counter() - started
        started = time.perf_counter()
        push = safety.run_safety(out / "push", n=args.n_push,
                                 seed=args.seed + 1, jobs=args.jobs,
                                 push_max=30.0, progress=_progress)
        wall_push = time.perf_counter() - started
    rows = json.loads((out / "no_push" / "trials.json").read_text())
    push_rows = json.loads((out / "push" / "trials.json").read_text())
    DOCS.mkdir(exist_ok=True)
    shutil.copyfile(out / "no_push" / "touchdown.png",
                    DOCS / "safety_touchdown.png")
    shutil.copyfile(out / "push" / "push.png", DOCS / "safety_push.png")

    lines = [
        "## Safe-stop campaign (reliability, items 1–2)",
        "",
        f"Measured {machine()}; `benchmarks/safety.py --n {args.n} "
        f"--n-push {args.n_push} --jobs {args.jobs} --seed {args.seed}` "
        "(`kinteach experiment safety` underneath). Each trial starts the TCP "
        "at ζ = p_ths with the approach velocity and no operator force; "
        "every law runs on the same trials. Safe: |ζ̇| ≤ 3·|v_ths| = "
        f"{1e3 * safety.SAFE_FACTOR * abs(safety.V_THS):.0f} mm/s when ζ "
        "first reaches 1 mm, or a stop before. *Limited*: an effort limit "
        "saturated, the FR3's torque-rate limit (1000 N·m/s) held the "
        "command back, or a joint came within 1 mrad of its stop before the "
        "touch-down or the stop (braking along n with free translation "
        "throws the TCP sideways, Λ couples the directions, and the glide "
        "can run into a joint stop, which can throw the tool onto the "
        "surface). *Stopped short*: ζ̇ ≥ 0 for 20 ms before ζ = 1 mm (the "
        "glide carries the braked TCP away; it never rests). *Timed out*: "
        "still approaching at the end of the horizon (1.25× the 1-D "
        "arrival time + 1 s, 8–20 s), counted safe. The 1-D analysis column integrates ϱζ̈ = −d*(ζ, ζ̇)ζ̇ "
        "for the trial's normal speed and entry ϱ: where it already predicts "
        "more than 3·|v_ths| at ζ = 1 mm (short regions, h2/h3, fast), no "
        "controller that realises the law can be safe by this criterion.",
        "",
        f"No push: {args.n} trials × {len(safety.LAWS)} laws in "
        f"{wall / 60:.1f} min.",
        "",
        *_law_rows(summary),
        "",
    ]
    for law in safety.OURS:
        bad = _unsafe_within(rows, law)
        lines.append(
            f"{LABELS[law]}: **{len(bad)}** unsafe trial(s) within the "
            "limits where the 1-D analysis predicts a safe touch-down"
            + (":" if bad else "."))
        lines += [f"- {_describe(r)}" for r in
                  sorted(bad, key=lambda r: -r["touchdown_speed"])[:5]]
        worst = summary.get(f"worst_case_{law}")
        if worst:
            lines.append(f"- worst touch-down within the limits: "
                         f"{_describe(worst)}")
        lines.append("")
    lines += [
        "![touch-down speed versus approach speed]"
        "(../docs/safety_touchdown.png)",
        "",
        f"Operator who keeps pushing: {args.n_push} trials with a constant "
        "push of 0–30 N toward the surface after entry, in "
        f"{wall_push / 60:.1f} min. The guarantee does not hold by theory "
        "(the law brakes against the approach speed, not against a force).",
        "",
        *_push_rows(push_rows),
        "",
        "![touch-down speed versus push](../docs/safety_push.png)",
    ]
    update_section("safety", "\n".join(lines))
    print("\n".join(lines))
    print("wrote benchmarks/RESULTS.md")


if __name__ == "__main__":
    main()

"""Benchmark of the surfaces experiment (issue 17, item 5): approaches with
the default law to surfaces read from the scene — the pipe's flank 30°,
45° and 60° from its top line (with the scene law and with the paper's
tangent plane at the top), a sphere, a box edge, a 90° corner, a 60°
groove, plates rising at 0.1 and 0.2 m/s — at v0 = 0.1, 0.4, 0.8 m/s
(``kinteach experiment surfaces`` underneath).

Bar: every run with the scene law touches down at ≤ 3·|v_ths| (the
relative normal speed at a true gap of 1 mm) or stops within 5 mm.
Writes the "surfaces" section of benchmarks/RESULTS.md and copies the
figure to docs/surfaces.png.

    .venv/bin/python benchmarks/surfaces.py [--jobs 2] [--out out/surfaces]
"""

import argparse
import pathlib
import shutil

from results import machine, update_section  # noqa: I100 (local module)

from kinteach_drake.experiments import surfaces

DOCS = pathlib.Path(__file__).resolve().parents[1] / "docs"


def cell(run) -> str:
    """One run's outcome (mm/s at touch-down, or the stop / closest gap in
    mm), bold outside the bar."""
    if run["outcome"] == "touchdown":
        text = f"{1e3 * run['touchdown_speed']:.1f}"
    elif run["outcome"] == "stop":
        text = f"stops {1e3 * run['stop_gap']:.1f} mm short"
    else:
        text = f"{1e3 * run['gap_min']:.1f} mm off after {run['time']:.0f} s"
    return text if run["safe"] else f"**{text}**"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", default="out/surfaces")
    args = parser.parse_args(argv)
    summary = surfaces.run_surfaces(args.out, jobs=args.jobs)
    v0s = summary["setup"]["v0s"]
    by_case = {}
    for run in summary["runs"]:
        by_case.setdefault(run["case"], {})[run["v0"]] = run
    bar = summary["bar"]
    scene = [r for r in summary["runs"] if r["law"] == "scene"]
    touched = [r["touchdown_speed"] for r in scene
               if r["outcome"] == "touchdown"]
    lines = [
        "## Surfaces from the scene (issue 17, item 5)", "",
        f"Measured {machine()}; `benchmarks/surfaces.py --jobs {args.jobs}` "
        "(`kinteach experiment surfaces` underneath), "
        f"{len(summary['runs'])} runs in {summary['wall_time_s']:.0f} s. "
        "The TCP comes straight down with the tool pointing down, no "
        "operator force, x, y held with 1000 N/m and the orientation with "
        "50 N·m/rad (Experiment A's holds); the default law (h5, "
        "p_ths = 0.15 m, 0.1 m for the plates, v_ths = −2 mm/s, torque-rate "
        "limit 1000 N·m/s). Measured on the true geometry (closed forms): "
        "the relative normal speed at a true gap of 1 mm (mm/s), or where "
        "the approach stopped. Bold: outside the bar (≤ 3·|v_ths| = "
        "6 mm/s, or a stop within 5 mm).", "",
        "| case | " + " | ".join(f"v0 = {v:g} m/s" for v in v0s) + " |",
        "|---|" + "---|" * len(v0s),
        *[f"| {name} | " + " | ".join(
            cell(runs[v]) if v in runs else "—" for v in v0s) + " |"
          for name, runs in by_case.items()], "",
        f"Bar, the scene law: **{bar['scene_law_safe']} of "
        f"{bar['scene_law_runs']}** runs ({'met' if bar['met'] else 'NOT met'}"
        f"); touch-downs at {1e3 * min(touched):.1f}–"
        f"{1e3 * max(touched):.1f} mm/s; largest torque rate "
        f"{max(r['peak_torque_rate'] for r in scene):.0f} N·m/s; "
        f"{sum(r['saturated'] for r in scene)} runs met an effort limit; "
        f"{summary['failed']} runs failed.", "",
        "![surfaces](../docs/surfaces.png)",
    ]
    text = "\n".join(lines)
    print(text)
    shutil.copyfile(pathlib.Path(args.out) / "surfaces.png",
                    DOCS / "surfaces.png")
    update_section("surfaces", text)
    print("wrote benchmarks/RESULTS.md")
    return 0 if bar["met"] else 1


if __name__ == "__main__":
    raise SystemExit(main())

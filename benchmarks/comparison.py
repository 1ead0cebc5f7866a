"""Benchmark of the method comparison (issue 5, item 5): the full study
(11 participants × 4 methods × 4 cycles) with ``--jobs 2``, timed from the
call to the written files (process start-up included).

Bar: ≤ 10 minutes on the 2-core machine. Writes the "comparison" section of
benchmarks/RESULTS.md (wall time, simulated time, real-time factors and the
medians per method beside the paper's).

    .venv/bin/python benchmarks/comparison.py [--out out/comparison]
        [--jobs 2] [--participants 11] [--cycles 4] [--seed 0]
"""

import argparse
import sys
import time

from results import machine, update_section  # noqa: I100 (local module)

from kinteach_drake.experiments import comparison

BAR_S = 600.0


def _load_note() -> str:
    """The load average over the run (other processes on the machine make
    the wall time noisy)."""
    import os
    one, five, fifteen = os.getloadavg()
    return (f"Load average at the end: {one:.1f} (1 min), {five:.1f} "
            f"(5 min), {fifteen:.1f} (15 min); the study's own workers "
            "account for about 2 of it; anything above 2 is other "
            "processes competing for the cores.")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/comparison")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--participants", type=int, default=11)
    parser.add_argument("--cycles", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-write", action="store_true",
                        help="do not update RESULTS.md")
    args = parser.parse_args()

    def progress(done, total, row):
        print(f"[{done}/{total}] participant {row['participant']} "
              f"{row['method']}: {row['simulated_s']:.1f} s simulated in "
              f"{row['wall_time_s']:.1f} s", file=sys.stderr, flush=True)

    started = time.perf_counter()
    summary = comparison.run_comparison(
        args.out, participants=args.participants, cycles=args.cycles,
        seed=args.seed, jobs=args.jobs, progress=progress)
    wall = time.perf_counter() - started
    trials = summary["trials"]
    simulated = sum(row["simulated_s"] for row in trials)
    simulating = sum(row["wall_time_s"] for row in trials)
    cpu = sum(row["cpu_time_s"] for row in trials)
    completed = sum(row["completed"] for row in trials)
    full = (args.participants, args.cycles, args.jobs) == (11, 4, 2)
    verdict = ("meets" if wall <= BAR_S else "misses") + \
        f" the bar of {BAR_S / 60:.0f} min" if full else \
        "(not the full study: the bar does not apply)"
    lines = [
        "## Method comparison (Experiment B, Table I)",
        "",
        f"Measured {machine()}; `benchmarks/comparison.py`: "
        f"{args.participants} participants × 4 methods × {args.cycles} "
        f"cycles, `--jobs {args.jobs}`, seed {args.seed}.",
        "",
        f"Wall time **{wall:.0f} s ({wall / 60:.1f} min)**, {verdict}. "
        f"{len(trials)} trials ({completed} completed their script), "
        f"{simulated:.0f} s simulated; simulating took {simulating:.0f} "
        f"process-seconds (real-time factor {simulated / simulating:.2f} per "
        f"process, {simulated / wall:.2f} for the study); the rest "
        f"({wall - simulating / args.jobs:.0f} s of the wall time) is "
        "process start-up, diagram building, metrics and the files.",
        "",
        f"CPU time of the simulations: {cpu:.0f} s ({cpu / simulated:.3f} "
        f"CPU-s per simulated s, a real-time factor of "
        f"{simulated / cpu:.2f} per core), i.e. ≈ "
        f"{cpu / args.jobs + (wall - simulating / args.jobs):.0f} s of wall "
        f"time on {args.jobs} otherwise idle cores. "
        f"{_load_note()}",
        "",
        "| method | force (N), ours | force (N), paper | raw peak (N) | "
        "energy (J), ours | energy (J), paper | touch-down speed (m/s) | "
        "cycle time (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for method, m in summary["medians"].items():
        paper = summary["paper"][method]

        def f(name, digits):
            return "–" if m[name] is None else f"{m[name]:.{digits}f}"

        lines.append(
            f"| {method} | {f('force_N', 1)} | {paper['force_N']:g} | "
            f"{f('force_raw_N', 0)} | {f('energy_J', 2)} | "
            f"{paper['energy_J']:g} | {f('touchdown_speed_mps', 3)} | "
            f"{f('cycle_time_s', 1)} |")
    lines += [
        "",
        "Medians over all cycles; force = peak of the contact force "
        f"low-passed at {summary['setup']['sensor_cutoff_hz']:g} Hz within "
        f"{summary['setup']['force_window'][1]:g} s of each touch-down "
        "(see `kinteach_drake/experiments/comparison.py`).",
    ]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        update_section("comparison", text)
        print("wrote benchmarks/RESULTS.md")


if __name__ == "__main__":
    main()

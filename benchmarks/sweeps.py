"""Benchmark of the trial runner (issue 18): the same safe-stop campaign
trials in this process, on 2 local processes and on a 2-worker Dask
LocalCluster (127.0.0.1).

For each executor: the wall time (with the executor's start-up: spawning
the processes or starting the cluster, and without it), trial runs per
second, and where a trial run's time goes — building the teaching diagram
(once per law and worker, reused across its trials: a new context per
trial) against simulating, and the dispatch overhead (wall time × workers
not spent inside a trial, per trial run: sending, scheduling, waiting for
the slowest). The results of the three must be identical (checked).

Bar: the 2-worker speed-up over this process is ≥ 1.8× for the local and
for the Dask executor (wall time with start-up). It needs both cores free:
on a loaded machine the workers share the cores with other work.

Writes the "sweeps" section of benchmarks/RESULTS.md.

    .venv/bin/python benchmarks/sweeps.py [--n 200] [--jobs 2] [--seed 0]
        [--executors inline local dask] [--out out/bench_sweeps]
"""

import argparse
import os
import pathlib
import statistics
import sys
import time

from results import machine, update_section  # noqa: I100 (local module)

from kinteach_drake.experiments import runner, safety

BAR = 1.8
EXECUTORS = {"inline": ("local", 1), "local": ("local", None),
             "dask": ("dask", None)}
LABELS = {"inline": "in this process",
          "local": "local processes (`--jobs {jobs}`)",
          "dask": "Dask LocalCluster (`--executor dask --jobs {jobs}`)"}


def _progress(name):
    line = runner.ProgressLine(every=30.0)

    def report(done, total, outcome):
        line(done, total, f"{name}: {outcome.key}")
    return report


def measure(name, tasks, jobs, out):
    """Runs ``tasks`` on the executor ``name``; its timings and outcomes."""
    executor, workers = EXECUTORS[name]
    workers = workers or jobs
    journal = out / name / runner.JOURNAL_NAME
    journal.parent.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    with runner.Runner(executor, workers) as pool:
        up = time.perf_counter()
        outcomes = pool.run(tasks, journal=journal, experiment="benchmark",
                            campaign={"executor": name},
                            progress=_progress(name))
        ran = time.perf_counter()
    closed = time.perf_counter()
    inside = [o.meta["wall_s"] for o in outcomes]
    builds = [o.meta["build_s"] for o in outcomes if o.meta["build_s"] > 0]
    return {"name": name, "workers": workers, "outcomes": outcomes,
            "wall_s": closed - started, "startup_s": up - started,
            "run_s": ran - up, "trial_s": sum(inside),
            "build_s": sum(builds), "builds": builds,
            "dispatch_s": (workers * (ran - up) - sum(inside))
            / len(outcomes)}


def combined(rounds):
    """One executor's measurements summed over its rounds (the outcomes
    of the first)."""
    total = {key: sum(r[key] for r in rounds) for key in
             ("wall_s", "startup_s", "run_s", "trial_s", "build_s")}
    runs = sum(len(r["outcomes"]) for r in rounds)
    workers = rounds[0]["workers"]
    return {"name": rounds[0]["name"], "workers": workers,
            "outcomes": rounds[0]["outcomes"],
            "builds": [b for r in rounds for b in r["builds"]],
            "round_walls": [r["wall_s"] for r in rounds], "runs": runs,
            **total,
            "dispatch_s": (workers * total["run_s"] - total["trial_s"])
            / runs}


def _same(a, b) -> bool:
    return [(o.key, o.result, o.error) for o in a] == \
        [(o.key, o.result, o.error) for o in b]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=200,
                        help="campaign trials (each run with the 4 laws)")
    parser.add_argument("--jobs", type=int, default=2,
                        help="local processes / Dask workers")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rounds", type=int, default=2,
                        help="runs of every executor, in alternating "
                             "order (ABC, CBA, …)")
    parser.add_argument("--executors", nargs="+", default=list(EXECUTORS),
                        choices=list(EXECUTORS))
    parser.add_argument("--out", default="out/bench_sweeps")
    parser.add_argument("--no-write", action="store_true",
                        help="do not update RESULTS.md")
    args = parser.parse_args(argv)
    out = pathlib.Path(args.out)
    load_before = os.getloadavg()
    drawn = time.perf_counter()
    trials, draws = safety.draw_trials(args.n, args.seed)
    drawn = time.perf_counter() - drawn
    tasks = safety.campaign_tasks(trials, tuple(safety.LAWS), seed=args.seed)
    print(f"{len(trials)} trials ({draws} draws, {drawn:.1f} s) × "
          f"{len(safety.LAWS)} laws = {len(tasks)} trial runs",
          file=sys.stderr)
    rounds = {name: [] for name in args.executors}
    for k in range(args.rounds):
        # ABC, then CBA: a machine whose speed drifts during the run
        # affects every executor alike.
        order = args.executors if k % 2 == 0 else args.executors[::-1]
        for name in order:
            r = measure(name, tasks, args.jobs, out / f"round{k + 1}")
            rounds[name].append(r)
            print(f"round {k + 1}, {name}: {r['wall_s']:.1f} s "
                  f"({r['startup_s']:.1f} s start-up)", file=sys.stderr,
                  flush=True)
    results = {name: combined(rs) for name, rs in rounds.items()}
    load_after = os.getloadavg()
    first = next(iter(results.values()))
    identical = all(_same(first["outcomes"], r["outcomes"])
                    for rs in rounds.values() for r in rs)
    failed = sum(not o.ok for r in results.values() for o in r["outcomes"])

    runs = len(tasks)
    lines = [
        "## Sweeps: one runner, three executors (issue 18)", "",
        f"Measured {machine()}; `benchmarks/sweeps.py --n {args.n} --jobs "
        f"{args.jobs} --seed {args.seed} --rounds {args.rounds}`: "
        f"{len(trials)} safe-stop campaign trials × {len(safety.LAWS)} laws "
        f"= {runs} trial runs (each a simulation of up to 8–20 s), the same "
        "tasks on every executor, streamed to a `trials.jsonl`, each "
        f"executor run {args.rounds} times in alternating order (ABC, "
        "CBA, …: this VM's speed drifts by tens of per cent within "
        "minutes, and a drift then affects every executor alike); the "
        "times below are the sums over the rounds. Load average (1 min) "
        f"{load_before[0]:.1f} before, {load_after[0]:.1f} after (1 ≈ one "
        "busy core; this machine has "
        f"{os.cpu_count()}): with other work on the cores the workers "
        "share them, and the speed-up falls.", "",
        "| executor | workers | wall time (s) | of which cluster start-up "
        "(s) | "
        "trial runs / s | speed-up | diagram builds | build per trial run "
        "(ms) | simulation per trial run (ms) | dispatch per trial run "
        "(ms) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    base = results.get("inline")
    for name, r in results.items():
        speedup = base["wall_s"] / r["wall_s"] if base else None
        r_startup = r["startup_s"]
        lines.append(
            f"| {LABELS[name].format(jobs=args.jobs)} | {r['workers']} | "
            f"{r['wall_s']:.1f} | "
            f"{f'{r_startup:.1f}' if name == 'dask' else '—'} | "
            f"{r['runs'] / r['wall_s']:.2f} | "
            f"{'—' if speedup is None else f'{speedup:.2f}×'} | "
            f"{len(r['builds'])} | {1e3 * r['build_s'] / r['runs']:.1f} | "
            f"{1e3 * (r['trial_s'] - r['build_s']) / r['runs']:.0f} | "
            f"{1e3 * r['dispatch_s']:.1f} |")
    all_builds = [b for r in results.values() for b in r["builds"]]
    if all_builds:
        typical = statistics.median(all_builds)
        sim = statistics.mean((r["trial_s"] - r["build_s"]) / r["runs"]
                              for r in results.values())
        lines += [
            "",
            f"A teaching diagram takes {1e3 * typical:.0f} ms to build "
            f"(median of the {len(all_builds)} builds above; a worker's first "
            "includes importing Drake) against "
            f"{1e3 * sim:.0f} ms of simulation per trial run: building one "
            f"per trial would add {100 * typical / sim:.0f} %; built once "
            "per law and worker and reused (a new context per trial), it "
            "adds the 'build per trial run' column. Dispatch: the workers' "
            "time not spent inside a trial (sending, scheduling, and "
            "waiting at the end for the last trials; for the local "
            "processes also spawning them and importing Drake, which they "
            "do with their first trials), per trial run.",
        ]
    lines += ["", f"Results identical on every executor (key, result, "
              f"error of every trial run, in order): "
              f"**{'yes' if identical else 'NO'}**"
              + (f"; {failed} failed trial runs" if failed else "") + ".",
              "", "| bar | measured | result |", "|---|---|---|"]
    for name in ("local", "dask"):
        if base and name in results:
            speedup = base["wall_s"] / results[name]["wall_s"]
            per_round = ", ".join(
                f"{a / b:.2f}×" for a, b in zip(
                    base["round_walls"], results[name]["round_walls"]))
            lines.append(
                f"| {args.jobs}-worker speed-up over this process, "
                f"{name} executor, round by round | {per_round} | — |")
            lines.append(
                f"| {args.jobs}-worker speed-up over this process ≥ {BAR}×, "
                f"{name} executor | {speedup:.2f}× | "
                f"{'PASS' if speedup >= BAR else 'FAIL'} |")
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        update_section("sweeps", text)
        print("wrote benchmarks/RESULTS.md", file=sys.stderr)
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())

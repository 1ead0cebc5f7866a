"""The teaching loop's compute time on the simulated FR3 (issue 19, item 6):
the impact-aware law inside ``hardware.teach_loop`` — one law update, g(q),
the torque-rate limit: what a cycle computes between ``readOnce()`` and
``writeOnce()`` — excluding the simulation step, which a real FR3 does
itself. Bars: ≤ 150 µs median, ≤ 300 µs at p99 (the FR3's 1 ms cycle then
leaves room for communication). Writes the "robot_loop" section of
benchmarks/RESULTS.md.

The run: the teaching defaults of ``kinteach robot teach`` (h5, p_ths 0.15
m, the table's plane) while a scripted hand throws the TCP at the table,
holds it there and lifts it, over and over (the law's damping, normal
decoupling and contact all in play).

    .venv/bin/python benchmarks/robot_loop.py [--duration 20] [--repeats 3]
"""

import argparse
import os
import time

import numpy as np
from results import machine, update_section  # noqa: I100 (local module)

from kinteach_drake import hardware, robot, teach

PERIOD = 3.5  # s, one throw–hold–lift cycle of the scripted hand


def hand(t):
    """The scripted hand (N, world): a 15 N throw down for 0.25 s, a 1 N
    hold until 2.5 s, a 15 N lift for 0.3 s, then nothing."""
    phase = t % PERIOD
    if phase < 0.25:
        return np.array([0.0, 0.0, -15.0])
    if phase < 2.5:
        return np.array([0.0, 0.0, -1.0])
    if phase < 2.8:
        return np.array([0.0, 0.0, 15.0])
    return np.zeros(3)


def run_once(duration):
    plant = robot.SharedFr3Plant(with_tool=True)
    q0 = robot.solve_tcp_pose(plant, (0.5, 0.0, 0.30))
    sim = hardware.SimulatedFr3(environment="table", q0=q0, push=hand)
    params = teach.ImpactAwareParams(
        surfaces=(teach.table_surface(),), p_ths=0.15,
        torque_rate_limit=hardware.COMMAND_TORQUE_RATE)
    started = time.perf_counter()
    cpu = time.process_time()
    result = hardware.teach_loop(sim, params, duration=duration)
    wall = time.perf_counter() - started
    cpu = time.process_time() - cpu
    if result.error is not None:
        raise SystemExit(f"the run stopped: {result.error.line()}")
    compute = result.compute_s * 1e6
    diag = result.extra["diagnostics"]
    active = float(np.mean(diag[:, 2] > 0))  # d* > 0: the damping acts
    return {"cycles": result.cycles, "median_us": float(np.median(compute)),
            "p99_us": float(np.percentile(compute, 99)),
            "p999_us": float(np.percentile(compute, 99.9)),
            "max_us": float(compute.max()), "wall_s": wall,
            "cpu_s": cpu, "damping_active": active}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0,
                        help="robot time per run, s")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args(argv)
    runs = []
    for k in range(args.repeats):
        runs.append(run_once(args.duration))
        print(f"run {k + 1}: " + ", ".join(
            f"{name} {value:.4g}" for name, value in runs[-1].items()),
            flush=True)
    load = os.getloadavg()
    best = min(runs, key=lambda r: r["median_us"])
    worst = max(runs, key=lambda r: r["p99_us"])
    passed = max(r["median_us"] for r in runs) <= 150 and \
        max(r["p99_us"] for r in runs) <= 300
    lines = [
        "## The teaching loop on the simulated FR3 (issue 19)", "",
        f"Measured {machine()}; `benchmarks/robot_loop.py --duration "
        f"{args.duration:g} --repeats {args.repeats}`. Load average at the "
        f"end: {load[0]:.1f} (1 min), {load[1]:.1f} (5 min) — other jobs "
        "share the 2 cores, so the tails vary between runs.", "",
        "The law's compute time per cycle inside `hardware.teach_loop` "
        "(one update of the impact-aware law on its own context, g(q) from "
        "a context made once, the torque-rate limit), wall clock, the "
        "simulation step excluded. The run: `kinteach robot teach`'s "
        "defaults (h5, p_ths 0.15 m, the table's plane) with a scripted "
        "hand that throws the TCP at the table, holds it there and lifts "
        f"it every {PERIOD:g} s.", "",
        "| run | cycles | median µs | p99 µs | p99.9 µs | max µs | "
        "damping active | wall s (with the simulation) |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for k, r in enumerate(runs, 1):
        lines.append(
            f"| {k} | {r['cycles']} | {r['median_us']:.1f} | "
            f"{r['p99_us']:.1f} | {r['p999_us']:.1f} | {r['max_us']:.0f} | "
            f"{100 * r['damping_active']:.0f} % | {r['wall_s']:.1f} |")
    lines += ["", f"Bars: median ≤ 150 µs and p99 ≤ 300 µs in every run: "
              f"**{'met' if passed else 'NOT met'}** (best median "
              f"{best['median_us']:.1f} µs, worst p99 {worst['p99_us']:.1f} "
              "µs). The maximum is a single cycle (garbage collection or "
              "the scheduler); on a real FR3, run the loop on a "
              "PREEMPT_RT kernel, as libfranka asks."]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        update_section("robot_loop", text)


if __name__ == "__main__":
    main()

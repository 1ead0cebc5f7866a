"""The teaching loop's compute time on the simulated FR3 (issue 19, item 6):
the impact-aware law inside ``hardware.teach_loop`` — one evaluation of
the law (``CalcCommand``, on the model in zero gravity: the command
without g(q)) and the torque-rate
limit: what a cycle computes between ``readOnce()`` and
``writeOnce()`` — excluding the simulation step, which a real FR3 does
itself. Bars: ≤ 150 µs median, ≤ 300 µs at p99 (the FR3's 1 ms cycle then
leaves room for communication). Writes the "robot_loop" section of
benchmarks/RESULTS.md.

The run: the demo's teaching (Experiment C: the simulated person of
``experiments.wiping`` wipes the pipe in three strokes, approaching fast,
pressing, wiping, lifting) through ``teach_loop`` on the simulated FR3
with the pipe, the law's damping, normal decoupling and contact all in
play.

    .venv/bin/python benchmarks/robot_loop.py [--duration 20] [--repeats 3]
"""

import argparse
import os
import sys
import time

import numpy as np
from results import machine, update_section  # noqa: I100 (local module)

from kinteach_drake import hardware, robot, teach

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


MEDIAN_BAR_US, P99_BAR_US = 150.0, 300.0  # issue 19, item 6


def meets_bars(rows, prefix):
    """Whether every run of ``rows`` meets both bars, in wall-clock time
    (``prefix`` "") or the thread's CPU time ("cpu_")."""
    return all(r[prefix + "median_us"] <= MEDIAN_BAR_US
               and r[prefix + "p99_us"] <= P99_BAR_US for r in rows)


def run_once(duration):
    from kinteach_drake.experiments import wiping

    setup = wiping.WipingSetup()
    participant = wiping.experiment_participant()
    script = wiping.three_strokes_script(participant, setup)
    plant = robot.SharedFr3Plant(with_tool=True)
    q0 = robot.solve_tcp_pose(plant, wiping.START)
    sim = hardware.SimulatedFr3(
        environment="pipe", q0=q0,
        operator=lambda p: teach.SimulatedOperator(
            p, script, participant, normal=wiping.NORMAL,
            start=wiping.START))
    params = teach.ImpactAwareParams(
        surfaces=(teach.pipe_surface(),), p_ths=setup.p_ths,
        v_ths=setup.v_ths, profile=setup.profile,
        torque_rate_limit=hardware.COMMAND_TORQUE_RATE)
    started = time.perf_counter()
    result = hardware.teach_loop(sim, params, duration=duration)
    wall = time.perf_counter() - started
    if result.error is not None:
        raise SystemExit(f"the run stopped: {result.error.line()}")
    diag = result.extra["diagnostics"]
    row = summarize(result, wall)
    row["damping_active"] = float(np.mean(diag[:, 2] > 0))  # d* > 0
    row["in_contact"] = float(np.mean(
        np.abs(result.recording.wrench[:, 2]) > 2.0))
    replay = hardware.teach_loop(ReplayRobot(result.recording), params,
                                 duration=duration - 0.002)
    replay_row = summarize(replay, 0.0)
    replay_row.update(damping_active=row["damping_active"],
                      in_contact=row["in_contact"])
    return row, replay_row


class ReplayRobot:
    """A robot that plays back the states of a recorded run and takes any
    command: the teaching loop computes exactly what it computed on the
    simulated FR3, without the simulation in the process (as on a real
    FR3, whose loop process only waits for the network in between)."""

    name = "replay"

    def __init__(self, demo):
        self._demo = demo

    def set_collision_behavior(self, thresholds):
        pass

    def stop(self):
        pass

    def _state(self, k):
        demo = self._demo
        return hardware.RobotState(
            q=demo.q[k], dq=demo.dq[k], q_d=demo.q[k], tau_J=demo.tau[k],
            tau_J_d=np.zeros(7), tau_ext_hat_filtered=demo.tau_ext[k],
            O_F_ext_hat_K=demo.wrench[k], O_T_EE=np.eye(4).ravel(),
            control_command_success_rate=1.0, time=float(demo.t[k]))

    def read_once(self):
        return self._state(0)

    def start_torque_control(self):
        robot_, cycles = self, iter(range(self._demo.num_samples))

        class Session:
            def readOnce(self):
                return robot_._state(next(cycles)), 0.001

            def writeOnce(self, command):
                pass

        return Session()


def summarize(result, wall):
    compute = result.compute_s * 1e6
    cpu = result.compute_cpu_s * 1e6
    return {"cycles": result.cycles, "median_us": float(np.median(compute)),
            "p99_us": float(np.percentile(compute, 99)),
            "p999_us": float(np.percentile(compute, 99.9)),
            "max_us": float(compute.max()),
            "cpu_median_us": float(np.median(cpu)),
            "cpu_p99_us": float(np.percentile(cpu, 99)), "wall_s": wall}


def law_alone_us(n=3000):
    """The law's update alone (benchmarks/controller.py's method and
    states, the teaching default), µs median: the load's yardstick."""
    import controller as controller_benchmark

    plant = robot.MakeFr3Plant()
    states = controller_benchmark.varied_states(
        plant, n, np.random.default_rng(0))
    law = teach.ImpactAwareComplianceController(plant, teach.ImpactAwareParams(
        surfaces=(teach.Hyperplane([0, 0, 1], [0, 0, 0.1]),), p_ths=0.2))
    return controller_benchmark.median_update_us(law, states, repeats=1)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=17.0,
                        help="robot time per run, s")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args(argv)
    calibration = law_alone_us()
    runs, replays = [], []
    for k in range(args.repeats):
        row, replay = run_once(args.duration)
        runs.append(row)
        replays.append(replay)
        for what, r in (("simulated FR3", row), ("replay", replay)):
            print(f"run {k + 1}, {what}: " + ", ".join(
                f"{name} {value:.4g}" for name, value in r.items()),
                flush=True)
    calibration_after = law_alone_us()
    load = os.getloadavg()
    worst_median = max(runs, key=lambda r: r["median_us"])
    worst = max(runs, key=lambda r: r["p99_us"])
    passed = meets_bars(runs, "")
    cpu_passed = meets_bars(runs, "cpu_")
    lines = [
        "## The teaching loop on the simulated FR3 (issue 19)", "",
        f"Measured {machine()}; `benchmarks/robot_loop.py --duration "
        f"{args.duration:g} --repeats {args.repeats}`. Load average at the "
        f"end: {load[0]:.1f} (1 min), {load[1]:.1f} (5 min).", "",
        "The law's compute time per cycle inside `hardware.teach_loop` "
        "(one evaluation of the impact-aware law on its own context, "
        "`CalcCommand`: the update's arithmetic without the framework's "
        "event dispatch, on the model in zero gravity so that its output "
        "is the command without g(q); and the torque-rate limit), wall "
        "clock and the thread's CPU time, the simulation step excluded. "
        "The run: the demo's teaching (Experiment C's simulated person "
        "wipes the pipe in three strokes; h5, p_ths 0.15 m) through "
        "`teach_loop` on the simulated FR3 with the pipe. The law alone, "
        "by `benchmarks/controller.py`'s method (the machine's yardstick): "
        f"{calibration:.1f} µs median before the runs, "
        f"{calibration_after:.1f} µs after (the same configuration's "
        "row in section *Controller*): this VM's speed drifts by tens "
        "of per cent between runs minutes apart.", "",
        "| run | robot | cycles | median µs | p99 µs | p99.9 µs | max µs | "
        "CPU median µs | CPU p99 µs | damping active | in contact |",
        "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    rows = []
    for k, (r, p) in enumerate(zip(runs, replays), 1):
        rows += [(k, "simulated FR3", r), (k, "replay of its states", p)]
    for k, what, r in rows:
        lines.append(
            f"| {k} | {what} | {r['cycles']} | {r['median_us']:.1f} | "
            f"{r['p99_us']:.1f} | {r['p999_us']:.1f} | {r['max_us']:.0f} | "
            f"{r['cpu_median_us']:.1f} | {r['cpu_p99_us']:.1f} | "
            f"{100 * r['damping_active']:.0f} % | "
            f"{100 * r['in_contact']:.0f} % |")
    lines += [
        "", f"Bars (median ≤ {MEDIAN_BAR_US:g} µs, p99 ≤ {P99_BAR_US:g} µs "
        "in every run), wall clock: "
        f"**{'met' if passed else 'NOT met'}** (worst median "
        f"{worst_median['median_us']:.1f} µs, worst p99 "
        f"{worst['p99_us']:.1f} µs); "
        f"in the thread's CPU time: **{'met' if cpu_passed else 'NOT met'}** "
        f"(worst median {max(r['cpu_median_us'] for r in runs):.1f} µs, "
        f"worst p99 {max(r['cpu_p99_us'] for r in runs):.1f} µs). The "
        "wall-clock tail is the scheduler giving the core to the other jobs "
        "in the middle of a cycle (the CPU time does not count it); a real "
        "FR3's loop runs on a PREEMPT_RT kernel with a core and a real-time "
        "priority of its own, as libfranka asks. The loops pause Python's "
        "garbage collector during a session. *Replay*: the same loop "
        "and law on the recorded states of the same run, no simulation in "
        "the process (as on a real FR3, whose loop process only waits for "
        "the network between cycles): the simulation step, though not "
        "timed, evicts the law's data and code from the caches.",
        "", "Replay, the same bars: wall **"
        + ("met" if meets_bars(replays, "") else "NOT met")
        + "**, CPU time **"
        + ("met" if meets_bars(replays, "cpu_") else "NOT met") + "**."]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        update_section("robot_loop", text)


if __name__ == "__main__":
    main()

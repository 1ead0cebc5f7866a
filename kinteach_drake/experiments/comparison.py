"""Experiment B (paper §VI-B, Table I, quantitative rows): the four teaching
modes compared with simulated participants wiping a pipe.

Each simulated participant (``teach.study_participants(n, seed)``)
performs ``cycles`` wiping cycles (``teach.wiping_script``: a fast
approach into contact with the pipe, a short press, a wipe along the pipe
while pressing, a lift, the move back) with each of the four methods, with
the same participant parameters for every method. A *trial* is one
participant × one method: all its cycles in one simulation, which ends when
the operator's ``phase`` output reports −1 (script done; polled every
``poll_period`` s of simulated time) or after ``max_cycle_time`` s per
cycle.

Set-up (``Setup``; world frame, SI units):

- the pipe of ``robot.world`` (models/pipe.sdf): axis along world y through
  (0.5, 0, 0.2) m, radius 0.05 m; the TCP (centre of the 1 cm tool tip)
  touches down at z = 0.26 m. Point contact, ≈ 9e4 N/m (tip and pipe in
  series);
- the damping surface ``teach.pipe_surface()``: the plane tangent to
  the top of the pipe, raised by the tip radius (ζ = 0 at touch-down);
- start (0.5, −0.2, 0.42) m, touch-down point (0.5, −0.2, 0.26) m, wipe end
  (0.5, 0.2, 0.26) m, lift 0.15 m, press 0.4 s (a 0.4 m wipe along the top
  line of the 0.6 m pipe);
- the controller (eq. 3), translation free, orientation held by the
  default rotational stiffness (10 N·m/rad), torque rate limited to
  1000 N·m/s for every method (as on the real FR3); p_ths = 0.15 m,
  v_ths = −0.002 m/s; methods: gravity compensation (``"free"``), the
  potential field with the controller's default parameters
  (η = 1e-3 N·m², capped at 30 N), constant damping d = 60 N·s/m,
  state-dependent damping with h5.

Metrics (``kinteach_drake.execute.metrics``), one value per cycle:

- touch-down: the first contact sample (contact force > 0.1 N) of the
  cycle; contacts separated by less than 0.5 s without contact are one
  touch-down (bounces); ``touchdowns`` counts the touch-downs of a cycle
  (more than one: the tool was thrown off the pipe and came back);
- touch-down speed |nᵀv| of the TCP at the sample before that one, m/s
  (the contact force logged at a sample is the one that acted during the
  plant step that led to it, so the velocity of the first contact sample
  is already braked by one step of contact);
- force during the contact transition: the peak contact-force magnitude
  from the touch-down to 0.5 s after it (the impact, its bounces and the
  person's reaction, at most 0.25 s late), N. Two values: ``raw`` (the
  simulated contact force, 1 kHz) and ``sensor`` (the force vector through
  a causal 2nd-order Butterworth low-pass at 20 Hz, a force-sensor
  bandwidth, then its magnitude). ``force_N`` is the sensor value: the
  simulated point contact is far stiffer than the real tool, pipe and FR3
  joints, so the raw peak of the first millisecond of an impact is a
  property of the contact model, which the paper's force reading (through
  the robot's structure and its sensors) does not see in full;
- extracted energy E = −∫ min(0, vᵀF_op) dt over the cycle, J;
- cycle time, s (at the poll resolution).

The medians of ``summary.json`` pool the cycles of all participants of a
method.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import pathlib
import time

import numpy as np

from kinteach_drake.experiments import runner
from kinteach_drake.fileio import (atomic_output, ensure_output_dir,
                                   save_figure, write_json)

# Table I of the paper: method -> law of ImpactAwareParams.
MODES = {
    "gravity_compensation": "free",
    "potential_field": "potential_field",
    "constant_damping": "constant",
    "state_dependent": "state_dependent",
}
LABELS = {"gravity_compensation": "GC", "potential_field": "PF",
          "constant_damping": "CD", "state_dependent": "SD"}
# Table I (lower part), medians over the study's participants.
PAPER = {
    "gravity_compensation": {"force_N": 34.0, "energy_J": 2.7},
    "potential_field": {"force_N": 9.7, "energy_J": 10.7},
    "constant_damping": {"force_N": 30.3, "energy_J": 2.1},
    "state_dependent": {"force_N": 19.6, "energy_J": 1.9},
}
METRICS = ("force_N", "force_raw_N", "energy_J", "touchdown_speed_mps",
           "cycle_time_s")


@dataclasses.dataclass(frozen=True)
class Setup:
    """The study's fixed set-up (world frame, SI units); see the module
    docstring."""

    start: tuple = (0.5, -0.2, 0.42)  # m, TCP
    touch: tuple = (0.5, -0.2, 0.26)  # m, touch-down point on the pipe
    end: tuple = (0.5, 0.2, 0.26)  # m, wipe end
    normal: tuple = (0.0, 0.0, 1.0)  # surface normal at the top line
    lift_height: float = 0.15  # m
    press_time: float = 0.4  # s
    p_ths: float = 0.15  # m
    v_ths: float = -0.002  # m/s
    profile: str = "h5"
    constant_damping: float = 60.0  # N·s/m
    torque_rate_limit: float = 1000.0  # N·m/s
    contact_threshold: float = 0.1  # N, contact when |f| exceeds it
    min_gap: float = 0.5  # s without contact between two touch-downs
    force_window: tuple = (0.0, 0.5)  # s around each touch-down
    sensor_cutoff_hz: float = 20.0  # Hz, the sensor-like force's bandwidth
    poll_period: float = 0.02  # s, how often the script's phase is read
    max_cycle_time: float = 30.0  # s, timeout per cycle

    def params(self, method: str):
        """The controller parameters for ``method`` (a key of MODES)."""
        from kinteach_drake import teach
        from kinteach_drake.teach import ImpactAwareParams

        if method not in MODES:
            raise ValueError(f"method: unknown method {method!r}; choose "
                             f"from {list(MODES)}")
        return ImpactAwareParams(
            method=MODES[method], profile=self.profile,
            surfaces=(teach.pipe_surface(),), p_ths=self.p_ths,
            v_ths=self.v_ths, constant_damping=self.constant_damping,
            torque_rate_limit=self.torque_rate_limit)

    def script(self, participant):
        from kinteach_drake.teach import wiping_script

        return wiping_script(participant, self.start, self.touch, self.end,
                             lift_height=self.lift_height,
                             press_time=self.press_time)


def simulate_trial(setup: Setup, participant, method: str,
                   cycles: int, *, meshcat=None) -> dict:
    """Simulates one trial (``cycles`` cycles of one participant with one
    method); returns the logs (``TeachingDiagram.logs``), the cycle start
    times (s), the end time (s), whether the script completed, and the
    wall-clock and CPU time the simulation took (s)."""
    from pydrake.systems.analysis import Simulator

    from kinteach_drake import robot, teach
    from kinteach_drake.teach import SimulatedOperator

    script = setup.script(participant)
    teaching = teach.MakeTeachingDiagram(
        params=setup.params(method), environment="pipe", meshcat=meshcat,
        operator=lambda plant: SimulatedOperator(
            plant, script, participant, normal=setup.normal, cycles=cycles,
            start=setup.start))
    q0 = robot.solve_tcp_pose(teaching.plant, setup.start)
    simulator = Simulator(teaching.diagram)
    context = simulator.get_mutable_context()
    teaching.SetInitialState(context, q0)
    simulator.Initialize()
    phase = teaching.operator.GetOutputPort("phase")
    operator_context = teaching.operator.GetMyContextFromRoot(context)
    timeout = cycles * setup.max_cycle_time
    starts, completed = [0.0], False
    wall, cpu = time.perf_counter(), time.process_time()
    while context.get_time() < timeout - 1e-9:
        simulator.AdvanceTo(min(timeout, context.get_time()
                                + setup.poll_period))
        index, cycle = phase.Eval(operator_context)
        if index == -1:
            completed = True
            break
        if cycle >= len(starts):
            starts.append(round(context.get_time(), 9))
    wall = time.perf_counter() - wall
    cpu = time.process_time() - cpu
    return {"logs": teaching.logs(context), "starts": starts,
            "end": round(context.get_time(), 9), "completed": completed,
            "wall_time_s": wall, "cpu_time_s": cpu}


def trial_metrics(setup: Setup, logs: dict, starts, end: float) -> list:
    """The per-cycle metrics (list of dicts, see the module docstring) of a
    trial from its logs and cycle start times (s)."""
    from kinteach_drake import execute, record

    t, wrench = logs["wrench"]
    force = wrench[:, :3]
    _, tcp = logs["tcp_state"]
    t_hand, hand = logs["hand_force"]
    if not np.array_equal(t, t_hand):
        raise ValueError("logs: the wrench and hand-force logs must share "
                         "their sample times")
    v = tcp[:, 3:6]
    onsets = execute.detect_touchdowns(t, force,
                                       threshold=setup.contact_threshold,
                                       min_gap=setup.min_gap)
    sensor = record.low_pass(force, 1.0 / np.diff(t).mean(),
                             setup.sensor_cutoff_hz, causal=True)
    durations = execute.cycle_times(starts, end)
    bounds = list(starts) + [end]
    cycles = []
    for k, duration in enumerate(durations):
        lo, hi = bounds[k], bounds[k + 1]
        inside = onsets[(t[onsets] >= lo) & (t[onsets] < hi)]
        row = {"start_s": lo, "cycle_time_s": float(duration),
               "touchdowns": int(inside.size), "touchdown_s": None,
               "touchdown_speed_mps": None, "force_N": None,
               "force_raw_N": None}
        if inside.size:
            i = int(inside[0])
            row["touchdown_s"] = float(t[i])
            # The force logged at a sample acted during the step that led
            # to it: the velocity of the sample before is the approach
            # speed the contact then brakes.
            row["touchdown_speed_mps"] = float(execute.touchdown_speeds(
                v, setup.normal, [max(i - 1, 0)])[0])
            row["force_N"] = float(execute.peak_forces(
                t, sensor, [t[i]], window=setup.force_window)[0])
            row["force_raw_N"] = float(execute.peak_forces(
                t, force, [t[i]], window=setup.force_window)[0])
        span = (t >= lo) & (t <= hi)
        row["energy_J"] = execute.extracted_energy(t[span], v[span],
                                                   hand[span])
        cycles.append(row)
    return cycles


def _median(values):
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def study_trial(setup: Setup, index: int, participant, method: str,
                cycles: int, meshcat=None) -> dict:
    """One trial of the study (participant ``index`` with ``method``): its
    row of ``summary.json`` (medians over its cycles, and the cycles).
    Its diagram is its own: the simulated person, a system of the diagram,
    holds the participant's parameters."""
    result = simulate_trial(setup, participant, method, cycles,
                            meshcat=meshcat)
    per_cycle = trial_metrics(setup, result["logs"], result["starts"],
                              result["end"])
    row = {"participant": index, "method": method,
           "law": MODES[method], "completed": result["completed"],
           "simulated_s": result["end"],
           "wall_time_s": result["wall_time_s"],
           "cpu_time_s": result["cpu_time_s"],
           **{name: _median([c[name] for c in per_cycle])
              for name in METRICS},
           "cycles": per_cycle}
    return row


def _planned_duration(setup: Setup, participant, cycles: int) -> float:
    """A rough duration (s) of a trial from the script's distances and
    speeds (minimum-jerk timing), used only to schedule long trials
    first."""
    a, b, c = (np.asarray(p, float) for p in (setup.start, setup.touch,
                                              setup.end))
    lift = c + setup.lift_height * np.asarray(setup.normal)
    slow = 0.5 * participant.approach_speed
    one = (1.875 * (np.linalg.norm(b - a) + participant.overshoot)
           / participant.approach_speed + setup.press_time
           + 1.875 * np.linalg.norm(c - b) / participant.wipe_speed
           + 1.875 * setup.lift_height / slow
           + 1.875 * np.linalg.norm(a - lift) / slow)
    return cycles * one


def run_comparison(out_dir, *, participants: int = 11, cycles: int = 4,
                   seed: int = 0, jobs: int = 1, methods=tuple(MODES),
                   setup: Setup = Setup(), progress=None,
                   meshcat=None, executor: str = "local",
                   scheduler: str | None = None,
                   resume: bool = False) -> dict:
    """Runs the comparison and writes ``summary.json``, ``table1.md`` and
    ``comparison.png`` to ``out_dir``; every finished trial is streamed to
    ``trials.jsonl`` (``resume``: continue from it). Returns the summary.

    ``executor``, ``jobs``, ``scheduler``: where the trials run
    (``runner.Runner``); the results do not depend on it.
    ``progress(done, total, row)`` is called after each trial; with
    ``meshcat`` (jobs = 1 only) the trials are shown live."""
    from kinteach_drake.teach import study_participants

    for name, value, low in (("participants", participants, 1),
                             ("cycles", cycles, 1), ("seed", seed, 0),
                             ("jobs", jobs, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or \
                value < low:
            raise ValueError(f"{name}: must be an integer ≥ {low}, got "
                             f"{value!r}")
    methods = tuple(methods)
    if not methods or len(set(methods)) != len(methods) or any(
            m not in MODES for m in methods):
        raise ValueError(f"methods: must be distinct names from "
                         f"{list(MODES)}, got {list(methods)!r}")
    people = study_participants(participants, seed)
    pairs = [(i, m) for i in range(len(people)) for m in methods]
    # Longest first, so that the last trials of a parallel run are short.
    order = sorted(range(len(pairs)), key=lambda j: -_planned_duration(
        setup, people[pairs[j][0]], cycles))
    function = (study_trial if meshcat is None
                else functools.partial(study_trial, meshcat=meshcat))
    tasks = [runner.Task(
        key=f"participant {pairs[j][0]}/{pairs[j][1]}", function=function,
        args=(setup, pairs[j][0], people[pairs[j][0]], pairs[j][1], cycles),
        params={"seed": seed, "participant": pairs[j][0],
                "method": pairs[j][1]}) for j in order]
    started = time.perf_counter()
    outcomes = runner.run_experiment(
        out_dir, lambda: tasks, experiment="comparison",
        campaign={"setup": dataclasses.asdict(setup),
                  "participants": participants, "cycles": cycles,
                  "seed": seed, "methods": list(methods)},
        executor=executor, jobs=jobs, scheduler=scheduler, resume=resume,
        progress=progress, in_process=meshcat is not None)
    out_dir = ensure_output_dir(out_dir)
    by_key = {o.key: o for o in outcomes}
    ordered = [by_key[f"participant {i}/{m}"] for i, m in pairs]
    trials = [o.result for o in ordered if o.ok]
    failed = runner.failure_rows(ordered)
    medians, quartiles, missed = {}, {}, {}
    for method in methods:
        pooled = [c for row in trials if row["method"] == method
                  for c in row["cycles"]]
        medians[method], quartiles[method] = {}, {}
        for name in METRICS:
            values = [c[name] for c in pooled if c[name] is not None]
            medians[method][name] = (float(np.median(values)) if values
                                     else None)
            quartiles[method][name] = (
                np.percentile(values, [25, 75]).tolist() if values else None)
        missed[method] = sum(c["touchdown_s"] is None for c in pooled)
    field = setup.params("potential_field")
    summary = {
        "setup": {**dataclasses.asdict(setup),
                  "methods": {m: MODES[m] for m in methods},
                  "potential_gain": field.potential_gain,
                  "potential_force_max": field.potential_force_max,
                  "rotational_stiffness": field.rotational_stiffness,
                  "participants": participants, "cycles": cycles,
                  "seed": seed,
                  "force_N": "peak of the sensor-like (low-passed) contact "
                             "force; force_raw_N: of the raw simulated "
                             "contact force",
                  "medians": "over all cycles of all participants"},
        "participants": [dataclasses.asdict(p) for p in people],
        "trials": trials,
        "medians": medians,
        "quartiles": quartiles,
        "missed_touchdowns": missed,
        "paper": {m: PAPER[m] for m in methods},
        "failed": len(failed), "failed_trials": failed,
        "jobs": jobs,
        "wall_time_s": time.perf_counter() - started,
    }
    write_json(out_dir / "summary.json", summary)
    write_table1(summary, out_dir / "table1.md")
    plot_comparison(summary, out_dir / "comparison.png")
    return summary


def _fmt(value, digits=1):
    return "–" if value is None else f"{value:.{digits}f}"


def table1_markdown(summary: dict) -> str:
    """The lower part of Table I, ours beside the paper's (Markdown)."""
    setup = summary["setup"]
    lines = [
        "| method | force (N), ours | force (N), paper | raw peak force "
        "(N), ours | energy (J), ours | energy (J), paper | touch-down "
        "speed (m/s), ours | cycle time (s), ours |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for method, median in summary["medians"].items():
        paper = summary["paper"][method]
        q = summary["quartiles"][method]

        def cell(name, digits=1):
            if median[name] is None:
                return "–"
            lo, hi = q[name]
            return (f"{median[name]:.{digits}f} "
                    f"[{lo:.{digits}f}–{hi:.{digits}f}]")

        lines.append(
            f"| {method.replace('_', ' ')} ({LABELS[method]}) | "
            f"{cell('force_N')} | {_fmt(paper['force_N'])} | "
            f"{cell('force_raw_N', 0)} | {cell('energy_J', 2)} | "
            f"{_fmt(paper['energy_J'])} | "
            f"{cell('touchdown_speed_mps', 3)} | "
            f"{cell('cycle_time_s')} |")
    missed = sum(summary["missed_touchdowns"].values())
    notes = [
        "",
        f"Ours: medians [interquartile range] over all cycles "
        f"({setup['participants']} simulated participants × "
        f"{setup['cycles']} cycles per method, seed {setup['seed']}); the "
        "paper's: medians of its 11-person study on a real FR3.",
        f"Force: peak contact-force magnitude from each touch-down to "
        f"{setup['force_window'][1]:g} s after it, of the force low-passed "
        f"at {setup['sensor_cutoff_hz']:g} Hz (causal 2nd-order "
        "Butterworth, a force-sensor bandwidth); the raw peak is that of "
        "the simulated point contact (≈ 9e4 N/m). Energy: "
        "E = −∫ min(0, vᵀF_op) dt per cycle.",
    ]
    if missed:
        notes.append(f"{missed} cycle(s) had no touch-down (excluded from "
                     "the force and speed medians).")
    return "\n".join(lines + notes) + "\n"


def write_table1(summary: dict, path):
    """Writes :func:`table1_markdown` to ``path``, atomically."""
    with atomic_output(path) as tmp:
        tmp.write_text(table1_markdown(summary))


def plot_comparison(summary: dict, path):
    """Box plots per method (pooled cycles): sensor-like and raw peak force,
    energy per cycle, touch-down speed; the paper's medians as markers."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = list(summary["medians"])
    panels = [("force_N", "force, sensor-like (N)", True),
              ("force_raw_N", "force, raw peak (N)", False),
              ("energy_J", "extracted energy per cycle (J)", True),
              ("touchdown_speed_mps", "touch-down speed (m/s)", False)]
    fig, axes = plt.subplots(1, len(panels), figsize=(15, 4.2))
    for ax, (name, title, with_paper) in zip(axes, panels):
        data = [[c[name] for row in summary["trials"]
                 if row["method"] == m for c in row["cycles"]
                 if c[name] is not None] for m in methods]
        positions = np.arange(1, len(methods) + 1)
        ax.boxplot([d if d else [np.nan] for d in data],
                   positions=positions)
        ax.set_xticks(positions, [LABELS[m] for m in methods])
        if with_paper:
            ax.plot(positions, [summary["paper"][m][name] for m in methods],
                    "r*", ms=10, label="paper (median)")
            ax.legend(fontsize=8)
        if name == "touchdown_speed_mps":
            ax.set_yscale("log")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Method comparison: {summary['setup']['participants']} "
                 f"simulated participants × {summary['setup']['cycles']} "
                 "cycles")
    fig.tight_layout()
    save_figure(fig, path)


def configure_parser(parser: argparse.ArgumentParser):
    parser.add_argument("--out", default="out/comparison",
                        help="output folder")
    parser.add_argument("--participants", type=int, default=11,
                        help="number of simulated participants")
    parser.add_argument("--cycles", type=int, default=4,
                        help="wiping cycles per participant and method")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the participants' parameters")
    runner.add_arguments(parser)
    parser.add_argument("--meshcat", action="store_true",
                        help="show the trials live in Meshcat (one process)")


def describe_row(row) -> str:
    """One line about a finished trial (a row, or a failed trial's
    record)."""
    if "error" in row:
        return f"{row['key']} failed: {row['error']}"
    cycles = row["cycles"]
    touched = sum(c["touchdown_s"] is not None for c in cycles)
    speed, force = row["touchdown_speed_mps"], row["force_N"]
    what = (f"touch-down {speed * 1000:.0f} mm/s, {force:.1f} N"
            if speed is not None else "no touch-down")
    return (f"participant {row['participant']} {row['method']}: "
            f"{touched}/{len(cycles)} touch-downs, {what}, "
            f"{row['energy_J']:.2f} J/cycle ({row['simulated_s']:.0f} s "
            f"simulated in {row['wall_time_s']:.0f} s)")


def run(args) -> int:
    for name in ("participants", "cycles", "jobs"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name}: must be ≥ 1, got "
                             f"{getattr(args, name)}")
    if args.seed < 0:
        raise ValueError(f"--seed: must be ≥ 0, got {args.seed}")
    runner.check_args(args)
    progress = runner.progress_printer(describe_row)
    meshcat = runner.meshcat_if_asked(args)
    with runner.flag_errors():
        summary = run_comparison(args.out, participants=args.participants,
                                 cycles=args.cycles, seed=args.seed,
                                 progress=progress, meshcat=meshcat,
                                 **runner.run_options(args, meshcat))
    if summary["failed"]:
        print(f"{summary['failed']} trial(s) failed (listed in "
              "summary.json)")
    where = runner.Runner(args.executor, 1 if meshcat else args.jobs,
                          args.scheduler).describe()
    print(f"wrote {pathlib.Path(args.out) / 'summary.json'}, table1.md and "
          f"comparison.png ({len(summary['trials'])} trials of "
          f"{args.participants} participants × {len(MODES)} methods × "
          f"{args.cycles} cycles, {summary['wall_time_s']:.0f} s {where})")
    for method, median in summary["medians"].items():
        print(f"  {method}: force {_fmt(median['force_N'])} N, energy "
              f"{_fmt(median['energy_J'], 2)} J, touch-down "
              f"{_fmt(median['touchdown_speed_mps'], 3)} m/s")
    return 0

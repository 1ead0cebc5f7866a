"""A sweep of the safe-stop law's parameters over the safe-stop campaign's
workspace trials: ``kinteach experiment sweep``.

The grid is the product of five axes: the profile h, p_ths (m), v_ths
(m/s, < 0), the effective-inertia model (``constrained``: ϱ_S, or
``paper``: eq. 11) and the default law's two additions beyond the paper
(the hold's reaction and the normal decoupling: on, or off for eq. 3 and
eq. 13 as published). Every cell runs the state-dependent law on the same
``n`` seeded trials of the campaign (``safety.draw_trials``: surface,
start, approach direction and speed, push), with the cell's profile and
p_ths in place of the trial's own (the start stays at ζ = p_ths). Per
cell: the safe fraction (touch-down at ζ = 1 mm no faster than
3·|v_ths|, or a stop before) among the trials within the FR3's limits and
over all trials, and the worst touch-down speed of each. Writes
``summary.json`` (the cells), ``cells.csv``, ``sweep.png`` (heat maps)
and streams every trial to ``trials.jsonl``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import itertools
import json
import math
import pathlib
import time

import numpy as np

from kinteach_drake.experiments import runner, safety
from kinteach_drake.fileio import (atomic_output, ensure_output_dir,
                                   save_figure, write_json)

AXES = ("profile", "p_ths", "v_ths", "inertia", "additions")
DEFAULT_GRID = {
    "profile": safety.TRIAL_PROFILES,
    "p_ths": safety.P_THS,
    "v_ths": (safety.V_THS,),
    "inertia": ("constrained",),
    "additions": (True,),
}


@dataclasses.dataclass(frozen=True)
class Cell:
    """One point of the grid: profile, p_ths (m), v_ths (m/s), inertia
    model and whether the default law's additions are on."""

    profile: str
    p_ths: float
    v_ths: float
    inertia: str
    additions: bool

    def law(self) -> safety.SafeStopLaw:
        """The cell's state-dependent law."""
        return safety.SafeStopLaw("state_dependent", additions=self.additions,
                                  inertia=self.inertia, v_ths=self.v_ths)

    def trial(self, trial: safety.Trial) -> safety.Trial:
        """``trial`` with the cell's profile and p_ths."""
        return dataclasses.replace(trial, profile=self.profile,
                                   p_ths=self.p_ths)


def _axis(name, values, option):
    from kinteach_drake.teach import INERTIA_MODELS, PROFILES

    if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
        values = [values]
    values = list(values)
    if not values:
        raise ValueError(f"{option}: give at least one value")
    checked = []
    for value in values:
        if name == "profile":
            ok = isinstance(value, str) and value in PROFILES
            hint = f"a profile name ({', '.join(sorted(PROFILES))})"
        elif name == "inertia":
            ok = isinstance(value, str) and value in INERTIA_MODELS
            hint = f"one of {', '.join(INERTIA_MODELS)}"
        elif name == "additions":
            ok = isinstance(value, bool)
            hint = "true or false (on or off)"
        else:
            ok = (isinstance(value, (int, float))
                  and not isinstance(value, bool) and math.isfinite(value)
                  and (value > 0 if name == "p_ths" else value < 0))
            hint = ("a distance > 0 m" if name == "p_ths"
                    else "a negative speed (m/s), e.g. -0.002")
            value = float(value) if ok else value
        if not ok:
            raise ValueError(f"{option}: each value must be {hint}, got "
                             f"{value!r}")
        checked.append(value)
    if len(set(checked)) != len(checked):
        raise ValueError(f"{option}: values must be distinct, got "
                         f"{values!r}")
    return tuple(checked)


def check_grid(grid: dict | None = None, *, names: dict | None = None
               ) -> dict:
    """The full grid {axis: values} from ``grid`` (axes left out take
    DEFAULT_GRID's); ValueError naming the axis (``names``: axis → name in
    the message, e.g. a flag) for an unknown axis or a bad value."""
    names = names or {}
    grid = dict(grid or {})
    unknown = sorted(set(grid) - set(AXES))
    if unknown:
        raise ValueError(f"grid: unknown axis {unknown[0]!r}; the axes are "
                         f"{', '.join(AXES)}")
    return {axis: _axis(axis, grid.get(axis, DEFAULT_GRID[axis]),
                        names.get(axis, axis)) for axis in AXES}


def load_grid(path) -> dict:
    """The grid of a JSON file: an object {axis: [values]} (axes as in
    AXES; missing ones take the defaults). ValueError naming the file for
    one that cannot be read or is not such an object."""
    path = pathlib.Path(path)
    try:
        data = json.loads(path.read_text())
    except OSError as error:
        raise ValueError(f"{path}: cannot read the grid ({error.strerror})"
                         ) from None
    except ValueError as error:
        raise ValueError(f"{path}: not JSON ({error})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: the grid must be a JSON object "
                         "{axis: [values]}")
    try:
        return check_grid(data, names={a: f"{path}: {a}" for a in AXES})
    except ValueError as error:
        if str(error).startswith("grid:"):
            raise ValueError(f"{path}:{str(error)[5:]}") from None
        raise


def grid_cells(grid: dict) -> list:
    """The cells of a checked grid, in the order of the axes (profile
    slowest)."""
    return [Cell(*values) for values in itertools.product(
        *(grid[axis] for axis in AXES))]


def sweep_trial(trial: safety.Trial, cell: Cell) -> dict:
    """One trial of one cell: the campaign's metrics (``safety.run_trial``
    with the cell's law, profile and p_ths)."""
    return safety.run_trial(cell.trial(trial), cell.law())


def run_sweep(out_dir, *, grid: dict | None = None, n: int = 50,
              seed: int = 0, push_max: float = 0.0, jobs: int = 1,
              executor: str = "local", scheduler: str | None = None,
              resume: bool = False, progress=None) -> dict:
    """Runs every cell of ``grid`` ({axis: values}, see ``check_grid``) on
    the campaign's ``n`` trials of ``seed`` and writes ``summary.json``,
    ``cells.csv`` and ``sweep.png`` to ``out_dir``; every trial is streamed
    to ``trials.jsonl`` (``resume``: continue from it). ``executor``,
    ``jobs``, ``scheduler``: where the trials run (``runner.Runner``).
    ``progress(done, total, row)`` after each trial. Returns the
    summary."""
    safety.check_arguments(n, jobs, push_max)
    grid = check_grid(grid)
    cells = grid_cells(grid)
    made = {}

    def make_tasks():
        trials, made["draws"] = safety.draw_trials(n, seed,
                                                   push_max=push_max)
        made["started"] = time.perf_counter()
        return [runner.Task(
            key=f"{c}/{trial.index}", function=sweep_trial,
            args=(trial, cell),
            params={"seed": seed, "cell": dataclasses.asdict(cell),
                    "trial": dataclasses.asdict(cell.trial(trial))})
            for c, cell in enumerate(cells) for trial in trials]

    outcomes = runner.run_experiment(
        out_dir, make_tasks, experiment="sweep",
        campaign={"grid": {a: list(v) for a, v in grid.items()}, "n": n,
                  "seed": seed, "push_max": push_max},
        executor=executor, jobs=jobs, scheduler=scheduler, resume=resume,
        progress=progress)
    out_dir = ensure_output_dir(out_dir)
    per_cell = [outcomes[c * n:(c + 1) * n] for c in range(len(cells))]
    failed = runner.failure_rows(outcomes)
    summary = {
        "grid": {a: list(v) for a, v in grid.items()},
        "n": n, "seed": seed, "push_max_N": push_max,
        "draws_for_reachability": made["draws"],
        "safe_factor": safety.SAFE_FACTOR,
        "cells": [summarize_cell(cell, group)
                  for cell, group in zip(cells, per_cell)],
        "failed": len(failed), "failed_trials": failed,
        "wall_time_s": time.perf_counter() - made["started"],
    }
    write_json(out_dir / "summary.json", summary)
    write_cells_csv(summary["cells"], out_dir / "cells.csv")
    plot_sweep(summary, out_dir / "sweep.png")
    return summary


def summarize_cell(cell: Cell, outcomes) -> dict:
    """A cell's numbers from its trials' outcomes: trials run (reachable),
    failed, within the limits, the safe fraction within the limits and
    over all trials, and the worst touch-down speed (m/s) within the
    limits and over all trials (None when nothing touched down)."""
    rows = [o.result for o in outcomes if o.ok and o.result["reachable"]]
    within = [r for r in rows if not safety.is_limited(r)]

    def fraction(group):
        return sum(r["safe"] for r in group) / len(group) if group else None

    def worst(group):
        speeds = [r["touchdown_speed"] for r in group
                  if r["touchdown_speed"] is not None]
        return max(speeds) if speeds else None

    return {**dataclasses.asdict(cell), "trials": len(rows),
            "failed": sum(not o.ok for o in outcomes),
            "within_limits": len(within),
            "safe_fraction": fraction(within),
            "safe_fraction_all_trials": fraction(rows),
            "worst_touchdown_speed": worst(within),
            "worst_touchdown_speed_all_trials": worst(rows)}


CELL_COLUMNS = (*AXES, "trials", "failed", "within_limits", "safe_fraction",
               "safe_fraction_all_trials", "worst_touchdown_speed",
               "worst_touchdown_speed_all_trials")


def write_cells_csv(cells, path):
    """The cells' numbers as CSV (SI units; empty where undefined),
    atomically."""
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(CELL_COLUMNS)
    for cell in cells:
        writer.writerow(["" if cell[c] is None else cell[c]
                         for c in CELL_COLUMNS])
    with atomic_output(path) as tmp:
        tmp.write_text(text.getvalue())


def plot_sweep(summary: dict, path):
    """Heat maps, one column per (v_ths, inertia, additions): profile ×
    p_ths coloured by the safe fraction within the limits (top) and over
    all trials (bottom), each cell marked with its worst touch-down
    (mm/s)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid, cells = summary["grid"], summary["cells"]
    groups = list(itertools.product(grid["v_ths"], grid["inertia"],
                                    grid["additions"]))
    profiles, p_ths = grid["profile"], grid["p_ths"]
    width = max(3.2, 1.3 + 0.8 * len(p_ths))
    height = max(2.4, 1.2 + 0.5 * len(profiles))
    fig, axes = plt.subplots(2, len(groups), squeeze=False,
                             figsize=(width * len(groups) + 1.2, 2 * height),
                             layout="constrained")
    index = {(c["profile"], c["p_ths"], c["v_ths"], c["inertia"],
              c["additions"]): c for c in cells}
    image = None
    for column, (v_ths, inertia, additions) in enumerate(groups):
        for row, (what, worst) in enumerate((
                ("safe_fraction", "worst_touchdown_speed"),
                ("safe_fraction_all_trials",
                 "worst_touchdown_speed_all_trials"))):
            ax = axes[row][column]
            values = np.full((len(profiles), len(p_ths)), np.nan)
            for i, profile in enumerate(profiles):
                for j, p in enumerate(p_ths):
                    cell = index[(profile, p, v_ths, inertia, additions)]
                    if cell[what] is not None:
                        values[i, j] = cell[what]
                    speed = cell[worst]
                    label = ("—" if cell[what] is None
                             else f"{100 * cell[what]:.0f} %")
                    if speed is not None:
                        label += f"\n{1e3 * speed:.1f}"
                    ax.text(j, i, label, ha="center", va="center",
                            fontsize=7)
            image = ax.imshow(values, vmin=0.0, vmax=1.0, cmap="RdYlGn",
                              aspect="auto")
            ax.set_xticks(range(len(p_ths)), [f"{p:g}" for p in p_ths])
            ax.set_yticks(range(len(profiles)), profiles)
            if row == 1:
                ax.set_xlabel("p_ths (m)")
            else:
                ax.set_title(f"v_ths {v_ths * 1e3:g} mm/s, {inertia} ϱ,\n"
                             f"additions {'on' if additions else 'off'}",
                             fontsize=9)
            if column == 0:
                ax.set_ylabel(("within the limits" if row == 0
                               else "all trials") + "\nprofile")
    fig.colorbar(image, ax=axes, shrink=0.8,
                 label="safe fraction (worst touch-down, mm/s, below it)")
    fig.suptitle(f"Safe-stop sweep: {summary['n']} trials per cell, seed "
                 f"{summary['seed']}")
    save_figure(fig, path)


def configure_parser(parser: argparse.ArgumentParser):
    parser.add_argument("--out", default="out/sweep", help="output folder")
    given = argparse.SUPPRESS  # absent from args unless given
    parser.add_argument("--grid", metavar="FILE.json", default=given,
                        help="the grid as a JSON object {axis: [values]} "
                             f"(axes {', '.join(AXES)}); the flags below "
                             "replace the axes they give")
    parser.add_argument("--profile", nargs="+", default=given, metavar="H",
                        help="profiles (default h2 h3 h4 h5)")
    parser.add_argument("--p-ths", nargs="+", type=float, default=given,
                        metavar="M", help="region thresholds, m (default "
                        f"{' '.join(f'{p:g}' for p in safety.P_THS)})")
    parser.add_argument("--v-ths", nargs="+", type=float, default=given,
                        metavar="M_S", help="speed thresholds, m/s < 0 "
                        f"(default {safety.V_THS:g})")
    parser.add_argument("--inertia", nargs="+", default=given,
                        choices=("constrained", "paper"),
                        help="effective-inertia models (default "
                             "constrained)")
    parser.add_argument("--additions", nargs="+", default=given,
                        choices=("on", "off"),
                        help="the default law's additions (hold reaction, "
                             "normal decoupling; default on)")
    parser.add_argument("--n", type=int, default=50,
                        help="trials per cell (the campaign's first n)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the campaign's trials")
    parser.add_argument("--push", type=float, default=0.0,
                        help="largest constant operator push toward the "
                             "surface, N (0: none)")
    runner.add_arguments(parser)


def _percent(fraction):
    return "—" if fraction is None else f"{100 * fraction:.1f} %"


FLAGS = {"profile": "--profile", "p_ths": "--p-ths", "v_ths": "--v-ths",
         "inertia": "--inertia", "additions": "--additions"}


def run(args) -> int:
    safety.check_arguments(args.n, args.jobs, args.push,
                           names=("--n", "--jobs", "--push"))
    grid = load_grid(args.grid) if getattr(args, "grid", None) else {}
    for axis, flag in FLAGS.items():
        values = getattr(args, axis, None)  # absent unless given
        if values is not None:
            if axis == "additions":
                values = [v == "on" for v in values]
            grid[axis] = check_grid({axis: values},
                                    names={axis: flag})[axis]
    grid = check_grid(grid)
    runner.check_args(args)
    line = runner.ProgressLine(every=5.0)

    def progress(done, total, row):
        line(done, total, safety.describe_row(row) if "error" in row else
             ("start out of reach" if not row["reachable"] else
              f"touch-down {1e3 * row['touchdown_speed']:.1f} mm/s"
              if row["touchdown_speed"] is not None else "stopped short"))

    with runner.flag_errors():
        summary = run_sweep(args.out, grid=grid, n=args.n, seed=args.seed,
                            push_max=args.push, progress=progress,
                            **runner.run_options(args))
    for cell in summary["cells"]:
        worst = cell["worst_touchdown_speed"]
        print(f"  {cell['profile']} p_ths {cell['p_ths']:g} v_ths "
              f"{cell['v_ths']:g} {cell['inertia']} additions "
              f"{'on' if cell['additions'] else 'off'}: safe "
              f"{_percent(cell['safe_fraction'])} of "
              f"{cell['within_limits']} within the limits (all trials "
              f"{_percent(cell['safe_fraction_all_trials'])}), worst "
              f"{'—' if worst is None else f'{1e3 * worst:.1f} mm/s'}")
    if summary["failed"]:
        print(f"{summary['failed']} trial(s) failed (listed in "
              "summary.json)")
    print(f"wrote {pathlib.Path(args.out)}/summary.json, cells.csv, "
          f"sweep.png, trials.jsonl ({len(summary['cells'])} cells × "
          f"{args.n} trials, {summary['wall_time_s']:.0f} s)")
    return 0

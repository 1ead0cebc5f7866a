"""Experiment A (paper §VI-A, Fig. 4): free motion toward a virtual plane.

The TCP moves straight down; at a height of 0.35 m the law (eq. 3) takes
over with no external force. The tool orientation and the lateral (x, y)
position are held by the virtual stiffness of eq. 3, z is free. The plane
n = (0, 0, 1), p = (0, 0, 0.1) m is virtual (no physical object), v_ths =
−0.002 m/s, p_ths = 0.2 m. A run ends 2 s after the TCP first comes within
1 mm of the plane, or after 20 s.

Set-up choices (not in the paper): the TCP starts at (0.45, 0, 0.35) m with
the tool pointing straight down, moving at v0 straight down (joint
velocities from the Jacobian pseudo-inverse); x, y are held with 1000 N/m,
the orientation with 50 N·m/rad, both critically damped in the matrix
sense; no torque-rate limit, so that the commanded torque rate of each law
shows.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import pathlib
import time

import numpy as np

from kinteach_drake.experiments import runner
from kinteach_drake.fileio import ensure_output_dir, save_figure, write_json

V0S = (0.1, 0.3, 0.5, 0.8)  # m/s
TOUCH_DISTANCE = 1e-3  # m: "touch-down" when ζ first reaches this
AFTER_TOUCH = 2.0  # s simulated after the touch-down
MAX_TIME = 20.0  # s


@dataclasses.dataclass(frozen=True)
class Setup:
    """The experiment's fixed set-up (SI units)."""

    plane_normal: tuple = (0.0, 0.0, 1.0)
    plane_point: tuple = (0.0, 0.0, 0.1)  # m
    start: tuple = (0.45, 0.0, 0.35)  # m, TCP at the switch
    p_ths: float = 0.2  # m
    v_ths: float = -0.002  # m/s
    lateral_stiffness: float = 1000.0  # N/m, x and y held
    rotational_stiffness: float = 50.0  # N·m/rad, orientation held
    max_time: float = MAX_TIME  # s
    after_touch: float = AFTER_TOUCH  # s


@dataclasses.dataclass(frozen=True)
class Method:
    """One compared law: ``method`` as in ImpactAwareParams, with its
    profile (state-dependent), constant d (N·s/m) or inertia model."""

    method: str
    profile: str | None = None
    d: float | None = None
    inertia: str | None = None

    @property
    def label(self) -> str:
        if self.method == "free":
            return "free motion"
        if self.method == "constant":
            return f"constant d={self.d:g}"
        return f"{self.profile} ({self.inertia})"


EXPERIMENT_A_METHODS = (
    Method("free"),
    Method("constant", d=10.0),
    Method("constant", d=60.0),
    *(Method("state_dependent", profile=h, inertia=inertia)
      for inertia in ("constrained", "paper")
      for h in ("h2", "h3", "h4", "h5")),
)


def method_params(setup: Setup, method: Method):
    from kinteach_drake.teach import Hyperplane, ImpactAwareParams

    k = setup.lateral_stiffness
    return ImpactAwareParams(
        method=method.method,
        profile=method.profile or "h5",
        surfaces=(Hyperplane(setup.plane_normal, setup.plane_point),),
        p_ths=setup.p_ths, v_ths=setup.v_ths,
        constant_damping=method.d or 0.0,
        inertia=method.inertia,
        translational_stiffness=(k, k, 0.0),
        rotational_stiffness=setup.rotational_stiffness,
        # The paper's law (eq. 3, eq. 13), whose two inertia models this
        # experiment compares.
        normal_decoupling=False, hold_reaction=False)


def simulate_run(setup: Setup, method: Method, v0: float, *,
                 meshcat=None) -> dict:
    """Simulates one run in a new context of this worker's diagram for the
    law (``runner.cached``: one per set-up and method, whatever v0), or of
    a new diagram shown live in ``meshcat``; returns its metrics and the
    time series."""
    from pydrake.systems.analysis import Simulator

    from kinteach_drake import robot, teach

    def build():
        return teach.MakeTeachingDiagram(
            params=method_params(setup, method), meshcat=meshcat)

    teaching = (build() if meshcat is not None
                else runner.cached(("free_motion", setup, method), build))
    plant = teaching.plant
    q0 = robot.solve_tcp_pose(plant, setup.start)
    v_joint = robot.joint_velocity_for_tcp_velocity(plant, q0,
                                                    [0.0, 0.0, -v0])
    simulator = Simulator(teaching.diagram)
    context = simulator.get_mutable_context()
    teaching.SetInitialState(context, q0, v_joint)
    simulator.Initialize()
    sink = teaching.loggers["diagnostics"]
    wall = time.perf_counter()
    end, touched = setup.max_time, False
    while context.get_time() < end - 1e-9:
        simulator.AdvanceTo(min(end, context.get_time() + 0.25))
        if not touched:
            zeta = sink.FindLog(context).data()[0]
            hit = np.flatnonzero(zeta <= TOUCH_DISTANCE)
            if hit.size:
                touched = True
                t_hit = sink.FindLog(context).sample_times()[hit[0]]
                end = min(setup.max_time, t_hit + setup.after_touch)
    wall = time.perf_counter() - wall
    logs = teaching.logs(context)
    return {"metrics": run_metrics(logs), "wall_time_s": wall,
            "simulated_s": context.get_time(), "series": {
                "t": logs["zeta"][0], "zeta": logs["zeta"][1],
                "f_imp": logs["f_imp"][1]}}


def run_metrics(logs) -> dict:
    """The summary numbers of one run from the teaching diagram's logs."""
    t, zeta = logs["zeta"]
    _, zeta_dot = logs["zeta_dot"]
    _, f_imp = logs["f_imp"]
    t_tau, tau = logs["torque"]
    hit = np.flatnonzero(zeta <= TOUCH_DISTANCE)
    touched = hit.size > 0
    tau_rate = np.abs(np.diff(tau, axis=0)) / np.diff(t_tau)[:, None]
    return {
        "touchdown_speed": float(abs(zeta_dot[hit[0]])) if touched else None,
        "touchdown_time": float(t[hit[0]]) if touched else None,
        "stop_gap": None if touched else float(np.min(zeta)),
        "zeta_min": float(np.min(zeta)),
        "f_imp_max": float(np.max(f_imp)),
        "f_imp_max_jump": float(np.max(np.abs(np.diff(f_imp)))),
        "tau_rate_max": float(np.max(tau_rate)),
    }


def experiment_run(setup: Setup, method: Method, v0: float,
                   keep_series: bool, meshcat=None) -> dict:
    """One run of the experiment: {"row": its summary row, "series": its
    time series every 10 ms (t, ζ, f_IMP) when ``keep_series``, else
    None}."""
    result = simulate_run(setup, method, v0, meshcat=meshcat)
    row = {"method": method.method, "profile": method.profile,
           "d": method.d, "inertia": method.inertia, "v0": v0,
           **result["metrics"], "wall_time_s": result["wall_time_s"],
           "simulated_s": result["simulated_s"]}
    series = ({k: v[::10] for k, v in result["series"].items()}
              if keep_series else None)
    return {"row": row, "series": series}


def check_arguments(v0s, jobs, names=("v0", "jobs"), *,
                    max_speed: float | None = None) -> tuple:
    """The approach speeds (m/s) as a tuple of floats; ValueError (naming
    the argument) for a speed that is not > 0 (or above ``max_speed``,
    m/s, if given) or a bad number of processes."""
    try:
        v0s = tuple(float(v) for v in v0s)
    except (TypeError, ValueError):
        raise ValueError(f"{names[0]}: approach speeds must be numbers in "
                         f"m/s, got {v0s!r}") from None
    top = math.inf if max_speed is None else max_speed
    if not v0s or any(not (np.isfinite(v) and 0 < v <= top) for v in v0s):
        allowed = ("> 0 m/s" if max_speed is None
                   else f"in (0, {max_speed:g}] m/s")
        raise ValueError(f"{names[0]}: approach speeds must be {allowed}, "
                         f"got {v0s}")
    if not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"{names[1]}: must be a positive integer, got "
                         f"{jobs!r}")
    return v0s


def run_free_motion(out_dir, *, v0s=V0S, methods=EXPERIMENT_A_METHODS,
                    setup: Setup = Setup(), jobs: int = 1,
                    progress=None, meshcat=None, executor: str = "local",
                    scheduler: str | None = None,
                    resume: bool = False) -> dict:
    """Runs Experiment A and writes ``summary.json`` and ``fig4.png`` (at
    v0 = 0.5 m/s when it is among ``v0s``, else the fastest) to
    ``out_dir``; every finished run is streamed to ``trials.jsonl``
    (``resume``: continue from it). ``executor``, ``jobs``, ``scheduler``:
    where the runs go (``runner.Runner``); the results do not depend on
    it. ``progress(done, total, row)`` after each run. Returns the
    summary."""
    v0s = check_arguments(v0s, jobs)
    figure_v0 = 0.5 if 0.5 in v0s else max(v0s)
    methods = tuple(methods)
    function = (experiment_run if meshcat is None
                else functools.partial(experiment_run, meshcat=meshcat))
    # Run method by method (a worker's diagram serves all v0 of a law);
    # the summary lists them v0 by v0.
    tasks = [runner.Task(key=f"{m.label} v0={v0:g}", function=function,
                         args=(setup, m, v0, v0 == figure_v0),
                         params={"method": dataclasses.asdict(m), "v0": v0})
             for m in methods for v0 in v0s]
    if len({t.key for t in tasks}) != len(tasks):
        raise ValueError("methods, v0: each (method, v0) must appear once")
    started = time.perf_counter()
    outcomes = runner.run_experiment(
        out_dir, lambda: tasks, experiment="free_motion",
        campaign={"setup": dataclasses.asdict(setup), "v0s": list(v0s),
                  "methods": [dataclasses.asdict(m) for m in methods]},
        executor=executor, jobs=jobs, scheduler=scheduler, resume=resume,
        progress=(lambda done, total, result: progress(
            done, total, result.get("row", result))) if progress else None,
        in_process=meshcat is not None)
    out_dir = ensure_output_dir(out_dir)
    by_key = {o.key: o for o in outcomes}
    pairs = [(m, v0) for v0 in v0s for m in methods]
    ordered = [by_key[f"{m.label} v0={v0:g}"] for m, v0 in pairs]
    rows = [o.result["row"] for o in ordered if o.ok]
    curves = {m.label: o.result["series"] for (m, _), o in zip(pairs, ordered)
              if o.ok and o.result["series"] is not None}
    failed = runner.failure_rows(ordered)
    summary = {"setup": {**dataclasses.asdict(setup), "v0s": list(v0s),
                         "touch_distance": TOUCH_DISTANCE},
               "runs": rows, "failed": len(failed), "failed_runs": failed,
               "wall_time_s": time.perf_counter() - started}
    write_json(out_dir / "summary.json", summary)
    if curves:
        plot_fig4(curves, setup, figure_v0, out_dir / "fig4.png")
    return summary


def plot_fig4(curves: dict, setup: Setup, v0: float, path):
    """Fig. 4: (a) ζ(t) with the plane, (b) f_IMP(t), one curve per law."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_zeta, ax_force) = plt.subplots(2, 1, figsize=(8, 7),
                                            sharex=True)
    colors = {"free motion": "k", "constant d=10": "tab:orange",
              "constant d=60": "tab:brown", "h2": "tab:blue",
              "h3": "tab:green", "h4": "tab:red", "h5": "tab:purple"}
    for label, series in curves.items():
        style = "--" if "paper" in label else "-"
        color = colors.get(label.split(" (")[0], None)
        ax_zeta.plot(series["t"], series["zeta"], style, label=label, lw=1.2,
                     color=color)
        ax_force.plot(series["t"], series["f_imp"], style, label=label,
                      lw=1.2, color=color)
    ax_zeta.axhline(0.0, color="0.4", lw=2.5, alpha=0.5, label="plane")
    ax_zeta.axhline(setup.p_ths, color="gray", lw=0.8, ls=":",
                    label="p_ths")
    ax_zeta.set_ylabel("ζ (m)")
    ax_zeta.set_ylim(-0.05, 0.27)
    ax_zeta.set_title(f"(a) distance to the plane, v0 = {v0:g} m/s")
    ax_zeta.legend(fontsize=7, ncol=3)
    ax_force.set_ylabel("f_IMP (N)")
    ax_force.set_xlabel("t (s)")
    ax_force.set_title("(b) impact-aware damping force")
    ax_force.set_xlim(0, min(6.0, max(s["t"][-1] for s in curves.values())))
    fig.tight_layout()
    save_figure(fig, path)


def configure_parser(parser: argparse.ArgumentParser):
    parser.add_argument("--out", default="out/free_motion",
                        help="output folder")
    parser.add_argument("--v0", type=float, nargs="+", default=list(V0S),
                        help="approach speeds at the switch, m/s")
    runner.add_arguments(parser)
    parser.add_argument("--meshcat", action="store_true",
                        help="show the runs live in Meshcat (one process)")


def describe_row(row) -> str:
    """One line about a finished run (a row, or a failed run's record)."""
    if "error" in row:
        return f"{row['key']} failed: {row['error']}"
    label = row["profile"] or (f"d={row['d']:g}" if row["d"] else "")
    speed = row["touchdown_speed"]
    what = (f"touch-down {speed * 1000:.1f} mm/s" if speed is not None
            else f"stopped {row['stop_gap'] * 100:.1f} cm short")
    return (f"{row['method']} {label} {row['inertia'] or ''} "
            f"v0={row['v0']:g}: {what}")


def run(args) -> int:
    check_arguments(args.v0, args.jobs, names=("--v0", "--jobs"))
    runner.check_args(args)
    progress = runner.progress_printer(describe_row)
    meshcat = runner.meshcat_if_asked(args)
    with runner.flag_errors():
        summary = run_free_motion(args.out, v0s=args.v0, progress=progress,
                                  meshcat=meshcat,
                                  **runner.run_options(args, meshcat))
    if summary["failed"]:
        print(f"{summary['failed']} run(s) failed (listed in summary.json)")
    print(f"wrote {pathlib.Path(args.out) / 'summary.json'} and fig4.png "
          f"({len(summary['runs'])} runs, {summary['wall_time_s']:.0f} s)")
    return 0

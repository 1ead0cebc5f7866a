"""Experiment C (paper §VI-C, Fig. 6): teach a wiping task on the pipe with
contact transitions, then execute it time-optimally.

1. Teaching: the simulated operator wipes the top of the pipe in three
   strokes (touch down, press, wipe 10 cm along the pipe, lift), guided by
   the impact-aware controller (h5, v_ths = −0.002 m/s, p_ths = 0.15 m,
   orientation held, torque-rate limit 1000 N·m/s) braking toward the
   pipe's real geometry, its cylinder read from SceneGraph
   (``teach.pipe_scene_surface``; the paper used the plane tangent to the
   pipe's top, ``teach.pipe_surface``), recorded at 1 kHz.
2. Contacts: detected from the derivative of the TCP contact force
   (``record.detect_contacts``, normal +z), then each given the normal of
   the surface the controller logged at its time
   (``record.with_surface_normals``): the pipe's gradient at the touched
   point.
3. Path: 350 knots (``plan.extract_path``).
4. TOPP: the ``fr3`` limit set by default (everything the FR3 model
   holds: position, position-dependent velocity, acceleration, jerk,
   torque, torque rate; the smooth profile), or the paper's q̇_max = (2, 1,
   1.5, 1.25, 3, 1.5, 3) rad/s and τ_max = (87, 87, 87, 87, 12, 12, 12) N·m
   (``limits="paper"``); the contact-approach limit ζ̇_max (default
   0.01 m/s = 5·|v_ths|) at each contact transition (or at touch-downs
   only) and its j = 3 neighbours on each side. The 1 kHz stream is checked
   as the robot checks it (``execute.check_trajectory``).
5. Execution: 1 kHz reference, PD+ on the simulated FR3 with the pipe.

The operator of this experiment is a fixed, documented participant (not a
random one): approach 0.5 m/s, wipe 0.07 m/s, hand stiffness 400 N/m,
damping 30 N·s/m, reaction delay 0.15 s, force limit 40 N, press 8 N,
overshoot 3 cm, tremor 0.3 mm.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import numpy as np

from kinteach_drake.errors import as_option_error
from kinteach_drake.fileio import ensure_output_dir, save_figure, write_json

NORMAL = (0.0, 0.0, 1.0)
START = (0.5, -0.25, 0.40)  # m, TCP
STROKES = (((0.5, -0.20, 0.26), (0.5, -0.10, 0.26)),
           ((0.5, -0.05, 0.26), (0.5, 0.05, 0.26)),
           ((0.5, 0.10, 0.26), (0.5, 0.20, 0.26)))  # (touch, end), m


@dataclasses.dataclass(frozen=True)
class WipingSetup:
    """Parameters of Experiment C (SI units)."""

    p_ths: float = 0.15
    v_ths: float = -0.002
    profile: str = "h5"
    contact_speed: float = 0.01  # m/s, ζ̇_max
    contact_neighbors: int = 3
    n_points: int = 350
    objective: str = "lp"
    lift_height: float = 0.08  # m
    press_time: float = 0.3  # s
    limit_set: str = "fr3"  # plan.PRESETS
    contact_limit_at: str = "all"  # plan.CONTACT_LIMIT_AT

    def limits(self):
        """The TOPP limits of the experiment: the preset ``limit_set`` and
        this setup's contact-approach limit (ζ̇_max, j, where)."""
        from kinteach_drake import plan

        return plan.TOPPLimits.preset(
            self.limit_set, contact_speed=self.contact_speed,
            contact_neighbors=self.contact_neighbors,
            contact_limit_at=self.contact_limit_at)

    @property
    def topp_profile(self) -> str:
        """The TOPP profile: smooth, or the bang-bang one for the SOCP
        time objective."""
        return "smooth" if self.objective == "lp" else "bang-bang"


def check_setup(setup: WipingSetup) -> None:
    """Raises ValueError, naming the field, for a setup that would only fail
    after the teaching (which takes tens of seconds and writes
    recording.npz)."""
    from kinteach_drake import plan
    from kinteach_drake.teach import ImpactAwareParams

    if not isinstance(setup, WipingSetup):
        raise ValueError(f"setup: expected a WipingSetup, got "
                         f"{type(setup).__name__}")
    n = setup.n_points
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 4:
        raise ValueError(f"n_points: expected an integer ≥ 4, got {n!r}")
    if setup.objective not in plan.OBJECTIVES:
        raise ValueError(f"objective: expected one of {plan.OBJECTIVES}, got "
                         f"{setup.objective!r}")
    limits = setup.limits()
    if setup.topp_profile == "bang-bang" and limits.jerk is not None:
        raise ValueError("objective: 'time' needs the bang-bang profile, "
                         "which cannot hold the fr3 limits' jerk; use "
                         "objective 'lp' or limit_set 'paper'")
    ImpactAwareParams(p_ths=setup.p_ths, v_ths=setup.v_ths,
                      profile=setup.profile).validated()
    three_strokes_script(experiment_participant(), setup)  # lift, press time


def experiment_participant():
    from kinteach_drake.teach import Participant

    return Participant(approach_speed=0.5, wipe_speed=0.07, stiffness=400.0,
                       damping=30.0, reaction_delay=0.15, force_limit=40.0,
                       press_force=8.0, overshoot=0.03, tremor=0.0003, seed=7)


def three_strokes_script(participant, setup: WipingSetup):
    """Three strokes along the top of the pipe, then back to the start."""
    from kinteach_drake.teach import Phase

    phases = []
    for touch, end in STROKES:
        phases += [
            Phase("approach", to=touch, speed=participant.approach_speed),
            Phase("press", force=participant.press_force,
                  duration=setup.press_time),
            Phase("wipe", to=end, speed=participant.wipe_speed,
                  force=participant.press_force),
            Phase("lift", height=setup.lift_height,
                  speed=0.5 * participant.approach_speed)]
    phases.append(Phase("return", speed=0.5 * participant.approach_speed))
    return phases


def teach_wiping(setup: WipingSetup, *, meshcat=None,
                 meshcat_period=1 / 64, max_time: float = 40.0):
    """Simulates the teaching; returns (Demonstration, teaching logs,
    plant). With ``meshcat``, a Meshcat recording is started and left
    running (the execution continues it; publish it afterwards)."""
    from pydrake.systems.analysis import Simulator

    from kinteach_drake import record, robot, teach
    from kinteach_drake.teach import ImpactAwareParams, SimulatedOperator

    participant = experiment_participant()
    script = three_strokes_script(participant, setup)
    params = ImpactAwareParams(
        surfaces=(teach.pipe_scene_surface(),), p_ths=setup.p_ths,
        v_ths=setup.v_ths, profile=setup.profile, torque_rate_limit=1000.0)
    teaching = teach.MakeTeachingDiagram(
        params=params, environment="pipe", meshcat=meshcat,
        meshcat_period=meshcat_period,
        operator=lambda plant: SimulatedOperator(plant, script, participant,
                                                 normal=NORMAL, start=START))
    simulator = Simulator(teaching.diagram)
    context = simulator.get_mutable_context()
    teaching.SetInitialState(context, robot.solve_tcp_pose(
        teaching.plant, START))
    phase = teaching.operator.GetOutputPort("phase")
    operator_context = teaching.operator.GetMyContextFromRoot(context)
    if teaching.visualizer is not None:
        teaching.visualizer.StartRecording()
    simulator.Initialize()
    while context.get_time() < max_time:
        simulator.AdvanceTo(context.get_time() + 0.5)
        if phase.Eval(operator_context)[0] < 0:  # the script is done
            simulator.AdvanceTo(context.get_time() + 0.5)  # at rest
            break
    demo = record.demonstration_from_teaching(teaching, context, meta={
        "source": "kinteach experiment wiping (simulated operator)",
        "surface": "pipe (SceneGraph)",
        "p_ths": setup.p_ths, "v_ths": setup.v_ths,
        "profile": setup.profile})
    logs = teaching.logs(context)
    logs["surface_normal"] = record.surface_normals_from_teaching(teaching,
                                                                  context)
    return demo, logs, teaching.plant


def detect_wiping_contacts(demo, teaching_logs) -> tuple:
    """The demonstration's contact transitions (``record.detect_contacts``,
    normal +z), each with the normal of the surface the controller logged
    at its time (``record.with_surface_normals``)."""
    from kinteach_drake.record import detect_contacts, with_surface_normals

    return with_surface_normals(detect_contacts(demo, normal=NORMAL),
                                *teaching_logs["surface_normal"])


def run_wiping(out_dir, *, setup: WipingSetup = WipingSetup(),
               meshcat=None, meshcat_period: float = 1 / 64,
               progress=print) -> dict:
    """Runs Experiment C; writes summary.json, recording.npz,
    trajectory.csv and fig6.png to ``out_dir``; returns the summary (and
    keeps the intermediate objects under the key "_objects"). With
    ``meshcat``, the teaching and then the execution are recorded (times
    in sequence) and published as one animation."""
    from kinteach_drake import execute
    from kinteach_drake.plan import extract_path

    check_setup(setup)
    out_dir = ensure_output_dir(out_dir)
    started = time.perf_counter()
    progress("teaching the wiping task (simulated operator) ...")
    demo, teaching_logs, plant = teach_wiping(
        setup, meshcat=meshcat, meshcat_period=meshcat_period)
    t_wrench, wrench = teaching_logs["wrench"]
    true_touch = execute.detect_touchdowns(t_wrench, wrench[:, :3],
                                           threshold=0.5)
    progress(f"  recorded {demo.duration:.1f} s at {demo.rate_hz:.0f} Hz; "
             "detecting contacts ...")
    found = detect_wiping_contacts(demo, teaching_logs)
    demo = demo.with_contacts(found)
    demo.save(out_dir / "recording.npz")
    touchdowns_found = [c for c in found if c.kind == "touchdown"]

    path = extract_path(demo, n_points=setup.n_points)
    progress(f"  {len(found)} transitions; path of {path.num_knots} knots; "
             "time-optimal parameterization ...")
    moving = path.sample_index
    teaching_duration = float(demo.t[moving[-1]] - demo.t[moving[0]])
    plan_ = plan_and_check(path, setup, teaching_duration)
    result, trajectory = plan_["_result"], plan_["_trajectory"]
    trajectory.save_csv(out_dir / "trajectory.csv")
    progress(f"  {result.traversal_time:.2f} s (TOPP "
             f"{1000 * result.total_time:.0f} ms, {result.iterations} SCP "
             f"iterations; check {'passed' if plan_['check']['passed'] else 'FAILED'}"
             f"); executing with PD+ ...")
    logs = execute.SimulateExecution(
        trajectory, environment="pipe", meshcat=meshcat, record=False,
        meshcat_period=meshcat_period, start_time=demo.t[-1] + 0.5)
    if meshcat is not None:
        meshcat.PublishRecording()
    executed = execute.touchdowns(logs, logs["plant"], NORMAL)
    taught = execute.touchdowns(teaching_logs, plant, NORMAL)
    tracking = execute.tracking_error(logs)

    limits = setup.limits()
    summary = {
        "setup": {**dataclasses.asdict(setup),
                  "velocity_limits": limits.velocity,
                  "torque_limits": limits.torque,
                  "acceleration_limits": limits.acceleration,
                  "jerk_limits": limits.jerk,
                  "torque_rate_limits": limits.torque_rate,
                  "velocity_position_dependent":
                      limits.velocity_formula is not None,
                  "participant": dataclasses.asdict(experiment_participant())},
        "recording_duration_s": demo.duration,
        **{k: v for k, v in plan_.items() if not k.startswith("_")},
        "contacts_true": int(len(true_touch)),
        "contacts_detected": int(len(touchdowns_found)),
        "transitions_detected": [{"time_s": c.time, "kind": c.kind,
                                  "normal": c.normal} for c in found],
        # What `kinteach check trajectory.csv` reads beside the file.
        "contacts": [{"kind": mark.kind, "s": c.s, "knot": c.index,
                      "normal": c.normal, "trajectory_time_s": mark.time}
                     for c, mark in zip(path.contacts,
                                        execute.contacts_of(path, result))],
        "limits": {"preset": setup.limit_set,
                   "contact_speed_mps": setup.contact_speed,
                   "contact_limit_at": setup.contact_limit_at},
        "touchdowns": [
            {"approach_speed_teaching_mps": a["approach_speed_mps"],
             "peak_force_teaching_N": a["peak_force_N"],
             "approach_speed_execution_mps": (
                 b["approach_speed_mps"] if b is not None else None),
             "peak_force_execution_N": (b["peak_force_N"] if b is not None
                                        else None),
             "contact_speed_limit_mps": setup.contact_speed}
            for a, b in zip(taught, match_touchdowns(
                executed, path, result, demo.t[-1] + 0.5))],
        "touchdowns_in_execution": len(executed),
        "max_touchdown_speed_execution_mps": max(
            (e["approach_speed_mps"] for e in executed), default=None),
        "tracking_rms_rad": tracking["rms_rad"],
        "tracking_max_rad": tracking["max_rad"],
        "wall_time_s": time.perf_counter() - started,
    }
    write_json(out_dir / "summary.json", summary)
    plot_fig6(demo, trajectory, out_dir / "fig6.png", limits)
    summary["_objects"] = {"demo": demo, "path": path, "result": result,
                           "trajectory": trajectory, "execution_logs": logs,
                           "teaching_logs": teaching_logs}
    return summary


def plan_and_check(path, setup: WipingSetup, teaching_duration: float,
                   plant=None) -> dict:
    """The TOPP of ``path`` under the setup's limits, its 1 kHz stream and
    the stream's check (``execute.check_trajectory``, contacts at the
    times the plan reaches them): the summary entries, and under "_result"
    and "_trajectory" the TOPPResult and the Trajectory."""
    from kinteach_drake import execute, plan
    from kinteach_drake.plan import resample

    limits = setup.limits()
    result = plan.solve_topp(path, limits=limits, objective=setup.objective,
                             profile=setup.topp_profile, plant=plant)
    trajectory = resample(path, result)
    check = execute.check_trajectory(
        trajectory, limits, plant=plant,
        contacts=execute.contacts_of(path, result))
    report = check.to_dict()
    return {
        "teaching_duration_s": teaching_duration,
        "executed_duration_s": float(result.traversal_time),
        "speedup": teaching_duration / float(result.traversal_time),
        "lower_bound_time_s": result.lower_bound_time,
        "topp_profile": result.profile,
        "topp_iterations": result.iterations,
        "topp_build_s": float(result.build_time),
        "topp_solve_s": float(result.solve_time),
        "topp_dynamics_s": float(result.dynamics_time),
        "topp_check_s": float(result.check_time),
        "topp_total_s": float(result.total_time),
        "topp_refinement": {
            "rounds": result.refinement.rounds,
            "inserted_points": int(len(result.refinement.inserted_s)),
            "grid_points": int(len(result.s))},
        "check": report,
        "max_joint_velocity_ratio": report["velocity"]["worst_ratio"],
        "max_torque_ratio": report["torque"]["worst_ratio"],
        "_result": result, "_trajectory": trajectory}


def match_touchdowns(executed, path, result, start_time, window=0.5):
    """For each touch-down of the path, the executed touch-down (of
    ``executed``, times in simulation time, the stream started at
    ``start_time``) nearest to the time the plan reaches it, within
    ``window`` s; None where there is none. (A touch-down in execution can
    be followed by short re-contacts while the tool presses.)"""
    from kinteach_drake import execute

    out = []
    for mark in execute.contacts_of(path, result):
        if mark.kind != "touchdown":
            continue
        near = [e for e in executed
                if abs(e["time_s"] - start_time - mark.time) <= window]
        out.append(min(near, key=lambda e: abs(
            e["time_s"] - start_time - mark.time)) if near else None)
    return out


VARIANTS = (("paper", "all"), ("paper", "touchdowns"), ("fr3", "all"),
            ("fr3", "touchdowns"))


def run_variants(out_dir, *, setup: WipingSetup = WipingSetup(),
                 progress=print) -> dict:
    """Experiment C's table: one teaching, then the plan, its check and its
    PD+ execution for each limit set (paper, fr3) and each reading of
    eq. 15 (at all contact transitions, at touch-downs). Writes
    ``variants.json``; returns {"paper/all": {...}, ...}."""
    from kinteach_drake import execute
    from kinteach_drake.plan import extract_path

    check_setup(setup)
    out_dir = ensure_output_dir(out_dir)
    progress("teaching the wiping task (simulated operator) ...")
    demo, teaching_logs, _ = teach_wiping(setup)
    demo = demo.with_contacts(detect_wiping_contacts(demo, teaching_logs))
    path = extract_path(demo, n_points=setup.n_points)
    moving = path.sample_index
    teaching = float(demo.t[moving[-1]] - demo.t[moving[0]])
    out = {}
    for limit_set, where in VARIANTS:
        variant = dataclasses.replace(setup, limit_set=limit_set,
                                      contact_limit_at=where)
        progress(f"  {limit_set} limits, contact limit at {where} ...")
        entry = plan_and_check(path, variant, teaching)
        logs = execute.SimulateExecution(entry.pop("_trajectory"),
                                         environment="pipe")
        executed = execute.touchdowns(logs, logs["plant"], NORMAL)
        entry["touchdown_speeds_execution_mps"] = [
            None if e is None else e["approach_speed_mps"] for e in
            match_touchdowns(executed, path, entry.pop("_result"), 0.0)]
        entry["max_touchdown_speed_execution_mps"] = max(
            (e["approach_speed_mps"] for e in executed), default=None)
        entry["touchdowns_in_execution"] = len(executed)
        entry["tracking_max_rad"] = execute.tracking_error(logs)["max_rad"]
        out[f"{limit_set}/{where}"] = entry
    write_json(out_dir / "variants.json", out)
    return out


def plot_fig6(demo, trajectory, path, limits=None):
    """Fig. 6: (a) recorded q, (b) force derivative with the detected
    contact lines, (c) the time-optimised q_ref, (d) its q̈ and (e) the
    joint torques it asks for (``execute.stream_torques``: Drake's inverse
    dynamics of the 1 kHz positions), with the limits of ``limits``
    (dashed, ± the limit of each joint)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from kinteach_drake import execute
    from kinteach_drake.record import detection_signals

    signals = detection_signals(demo)
    fig, (a, b, c, d, e) = plt.subplots(5, 1, figsize=(8, 13))
    a.plot(demo.t, demo.q, lw=1)
    a.set_ylabel("q (rad)")
    a.set_title("(a) recorded joint positions (teaching)")
    b.plot(signals.t, signals.rate, color="k", lw=0.8)
    b.set_ylabel(f"‖dF/dt‖ ({signals.unit}/s)")
    b.set_yscale("symlog", linthresh=10)
    b.set_title("(b) contact-force derivative, detected transitions")
    for contact in demo.contacts:
        color = "tab:green" if contact.kind == "touchdown" else "tab:red"
        for ax in (a, b):
            ax.axvline(contact.time, color=color, lw=1, ls="--")
    a.set_xlim(demo.t[0], demo.t[-1])
    b.set_xlim(demo.t[0], demo.t[-1])
    c.plot(trajectory.t, trajectory.q, lw=1)
    c.set_ylabel("q_ref (rad)")
    c.set_xlabel("t (s)")
    c.set_title(f"(c) time-optimal reference ({trajectory.duration:.2f} s)")
    c.set_xlim(demo.t[0], demo.t[-1])
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    d.plot(trajectory.t, trajectory.ddq, lw=0.8)
    t_tau, tau = execute.stream_torques(trajectory.q, period=float(
        trajectory.t[1] - trajectory.t[0]), t0=float(trajectory.t[0]))
    e.plot(t_tau, tau, lw=0.8)
    for ax, values in ((d, None if limits is None else limits.acceleration),
                       (e, None if limits is None else limits.torque)):
        if values is not None:
            for j, limit in enumerate(values):
                for sign in (1, -1):
                    ax.axhline(sign * limit, color=colors[j % len(colors)],
                               lw=0.6, ls="--")
        ax.set_xlim(demo.t[0], demo.t[-1])
    d.set_ylabel("q̈_ref (rad/s²)")
    d.set_title("(d) reference acceleration" + (
        "" if limits is None or limits.acceleration is None
        else ", dashed: ± the limit"))
    e.set_ylabel("τ (N·m)")
    e.set_xlabel("t (s)")
    e.set_title("(e) joint torques of the 1 kHz reference (inverse "
                "dynamics), dashed: ± the limit of each joint")
    fig.tight_layout()
    save_figure(fig, path)


def configure_parser(parser: argparse.ArgumentParser):
    defaults = WipingSetup()
    parser.add_argument("--out", default="out/wiping", help="output folder")
    parser.add_argument("--contact-speed", type=float,
                        default=defaults.contact_speed,
                        help="ζ̇_max, approach speed allowed at touch-down, "
                             "m/s (≥ 0)")
    parser.add_argument("--contact-neighbors", type=int,
                        default=defaults.contact_neighbors,
                        help="j, knots on each side of a contact that the "
                             "contact-speed limit also holds at")
    parser.add_argument("--points", type=int, default=defaults.n_points,
                        help="path knots")
    parser.add_argument("--limits", choices=("fr3", "paper"),
                        default=defaults.limit_set,
                        help="TOPP limit set (fr3: everything the FR3 "
                             "model holds; paper: q̇_max, τ_max of §VI-C)")
    parser.add_argument("--contact-limit-at", choices=("all", "touchdowns"),
                        default=defaults.contact_limit_at,
                        help="where eq. 15 binds")
    parser.add_argument("--variants", action="store_true",
                        help="plan, check and execute every limit set and "
                             "contact-limit option on one teaching "
                             "(variants.json)")
    parser.add_argument("--meshcat", action="store_true",
                        help="show the teaching in Meshcat")


_OPTION_OF = {"n_points": "--points", "contact_speed": "--contact-speed",
              "limit_set": "--limits", "objective": "--objective",
              "contact_neighbors": "--contact-neighbors"}


def run(args) -> int:
    if not (args.contact_speed >= 0):
        raise ValueError("--contact-speed: must be ≥ 0 m/s")
    setup = WipingSetup(contact_speed=args.contact_speed,
                        contact_neighbors=args.contact_neighbors,
                        n_points=args.points, limit_set=args.limits,
                        contact_limit_at=args.contact_limit_at)
    try:
        check_setup(setup)
    except ValueError as error:
        raise as_option_error(error, _OPTION_OF) from None
    out = ensure_output_dir(args.out, argument="--out")
    if args.variants:
        table = run_variants(out, setup=setup, progress=lambda m: print(
            m, file=sys.stderr, flush=True))
        for name, entry in table.items():
            print(f"{name}: teaching {entry['teaching_duration_s']:.2f} s → "
                  f"{entry['executed_duration_s']:.2f} s (speed-up "
                  f"{entry['speedup']:.2f}); worst ratio "
                  f"{entry['check']['worst_ratio']:.4f}")
        return 0
    meshcat = None
    if args.meshcat:
        from kinteach_drake.teach import StartMeshcatWithCamera
        meshcat = StartMeshcatWithCamera()
    summary = run_wiping(out, setup=setup, meshcat=meshcat,
                         progress=lambda m: print(m, file=sys.stderr,
                                                  flush=True))
    print(f"teaching {summary['teaching_duration_s']:.2f} s → executed "
          f"{summary['executed_duration_s']:.2f} s (speed-up "
          f"{summary['speedup']:.2f}); contacts {summary['contacts_detected']}"
          f"/{summary['contacts_true']}; wrote {out}")
    return 0

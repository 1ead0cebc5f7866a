"""Experiment C (paper §VI-C, Fig. 6): teach a wiping task on the pipe with
contact transitions, then execute it time-optimally.

1. Teaching: the simulated operator wipes the top of the pipe in three
   strokes (touch down, press, wipe 10 cm along the pipe, lift), guided by
   the impact-aware controller (h5, v_ths = −0.002 m/s, p_ths = 0.15 m,
   orientation held, torque-rate limit 1000 N·m/s), recorded at 1 kHz.
2. Contacts: detected from the derivative of the TCP contact force
   (``record.detect_contacts``), surface normal +z.
3. Path: 350 knots (``plan.extract_path``).
4. TOPP: q̇_max = (2, 1, 1.5, 1.25, 3, 1.5, 3) rad/s and τ_max = (87, 87,
   87, 87, 12, 12, 12) N·m as in the paper (Franka's suggested rectangular
   velocity limits, the FR3 efforts), the contact-approach limit ζ̇_max
   (default 0.01 m/s = 5·|v_ths|: the approach speed allowed at touch-down)
   at each touch-down knot and its j = 3 neighbours on each side.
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

PAPER_VELOCITY_LIMITS = (2.0, 1.0, 1.5, 1.25, 3.0, 1.5, 3.0)  # rad/s
PAPER_TORQUE_LIMITS = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)  # N·m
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

    def limits(self):
        """The TOPP limits of the experiment: the paper's q̇_max and τ_max
        and this setup's contact-approach limit (ζ̇_max, j)."""
        from kinteach_drake import plan

        return plan.TOPPLimits(velocity=np.array(PAPER_VELOCITY_LIMITS),
                               torque=np.array(PAPER_TORQUE_LIMITS),
                               contact_speed=self.contact_speed,
                               contact_neighbors=self.contact_neighbors)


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
    setup.limits()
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
        surfaces=(teach.pipe_surface(),), p_ths=setup.p_ths,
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
        "p_ths": setup.p_ths, "v_ths": setup.v_ths,
        "profile": setup.profile})
    return demo, teaching.logs(context), teaching.plant


def run_wiping(out_dir, *, setup: WipingSetup = WipingSetup(),
               meshcat=None, meshcat_period: float = 1 / 64,
               progress=print) -> dict:
    """Runs Experiment C; writes summary.json, recording.npz,
    trajectory.csv and fig6.png to ``out_dir``; returns the summary (and
    keeps the intermediate objects under the key "_objects"). With
    ``meshcat``, the teaching and then the execution are recorded (times
    in sequence) and published as one animation."""
    from kinteach_drake import execute, plan
    from kinteach_drake.plan import extract_path, resample
    from kinteach_drake.record import detect_contacts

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
    found = detect_contacts(demo, normal=NORMAL)
    demo = demo.with_contacts(found)
    demo.save(out_dir / "recording.npz")
    touchdowns_found = [c for c in found if c.kind == "touchdown"]

    path = extract_path(demo, n_points=setup.n_points)
    limits = setup.limits()
    progress(f"  {len(found)} transitions; path of {path.num_knots} knots; "
             "time-optimal parameterization ...")
    result = plan.solve_topp(path, limits=limits, objective=setup.objective)
    trajectory = resample(path, result)
    trajectory.save_csv(out_dir / "trajectory.csv")
    progress(f"  {result.traversal_time:.2f} s (TOPP "
             f"{1000 * (result.build_time + result.solve_time):.1f} ms); "
             "executing with PD+ ...")
    logs = execute.SimulateExecution(
        trajectory, environment="pipe", meshcat=meshcat, record=False,
        meshcat_period=meshcat_period, start_time=demo.t[-1] + 0.5)
    if meshcat is not None:
        meshcat.PublishRecording()
    executed = execute.touchdowns(logs, logs["plant"], NORMAL)
    taught = execute.touchdowns(teaching_logs, plant, NORMAL)
    tracking = execute.tracking_error(logs)
    ratios = execute.reference_limit_ratios(logs["plant"], trajectory,
                                            limits)

    moving = path.sample_index
    teaching_duration = float(demo.t[moving[-1]] - demo.t[moving[0]])
    summary = {
        "setup": {**dataclasses.asdict(setup),
                  "velocity_limits": PAPER_VELOCITY_LIMITS,
                  "torque_limits": PAPER_TORQUE_LIMITS,
                  "participant": dataclasses.asdict(experiment_participant())},
        "recording_duration_s": demo.duration,
        "teaching_duration_s": teaching_duration,
        "executed_duration_s": float(result.traversal_time),
        "speedup": teaching_duration / float(result.traversal_time),
        "topp_build_s": float(result.build_time),
        "topp_solve_s": float(result.solve_time),
        "topp_dynamics_s": float(result.dynamics_time),
        "topp_check_s": float(result.check_time),
        "topp_total_s": float(result.total_time),
        "topp_refinement": {
            "rounds": result.refinement.rounds,
            "inserted_points": int(len(result.refinement.inserted_s)),
            "grid_points": int(len(result.s))},
        "contacts_true": int(len(true_touch)),
        "contacts_detected": int(len(touchdowns_found)),
        "transitions_detected": [{"time_s": c.time, "kind": c.kind}
                                 for c in found],
        "touchdowns": [
            {"approach_speed_teaching_mps": a["approach_speed_mps"],
             "peak_force_teaching_N": a["peak_force_N"],
             "approach_speed_execution_mps": (
                 b["approach_speed_mps"] if b is not None else None),
             "peak_force_execution_N": (b["peak_force_N"] if b is not None
                                        else None),
             "contact_speed_limit_mps": setup.contact_speed}
            for a, b in zip(taught, executed + [None] * (
                len(taught) - len(executed)))],
        "touchdowns_in_execution": len(executed),
        **ratios,
        "tracking_rms_rad": tracking["rms_rad"],
        "tracking_max_rad": tracking["max_rad"],
        "wall_time_s": time.perf_counter() - started,
    }
    write_json(out_dir / "summary.json", summary)
    plot_fig6(demo, trajectory, out_dir / "fig6.png")
    summary["_objects"] = {"demo": demo, "path": path, "result": result,
                           "trajectory": trajectory, "execution_logs": logs,
                           "teaching_logs": teaching_logs}
    return summary


def plot_fig6(demo, trajectory, path):
    """Fig. 6: (a) recorded q, (b) force derivative with the detected
    contact lines, (c) the time-optimised q_ref."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from kinteach_drake.record import detection_signals

    signals = detection_signals(demo)
    fig, (a, b, c) = plt.subplots(3, 1, figsize=(8, 8.5))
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
    parser.add_argument("--meshcat", action="store_true",
                        help="show the teaching in Meshcat")


_OPTION_OF = {"n_points": "--points", "contact_speed": "--contact-speed",
              "contact_neighbors": "--contact-neighbors"}


def run(args) -> int:
    if not (args.contact_speed >= 0):
        raise ValueError("--contact-speed: must be ≥ 0 m/s")
    setup = WipingSetup(contact_speed=args.contact_speed,
                        contact_neighbors=args.contact_neighbors,
                        n_points=args.points)
    try:
        check_setup(setup)
    except ValueError as error:
        raise as_option_error(error, _OPTION_OF) from None
    out = ensure_output_dir(args.out, argument="--out")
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

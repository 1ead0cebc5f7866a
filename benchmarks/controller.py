"""Benchmark of the impact-aware compliance controller (issue: controller).

Measures, in one process:
  * the median cost of one controller update (the 1 kHz discrete update,
    ``EvalUniquePeriodicDiscreteUpdate``) over ≥ 10,000 varied states near
    a surface, with the damping active, for the teaching default (the
    default law: orientation held, ϱ_S, hold reaction, normal decoupling),
    the same with Experiment A's x, y holds, and the paper's law (as
    Experiment A runs it, and with eq. 11's ϱ);
  * what the Drake calls inside one update cost by themselves (mass matrix,
    Jacobian, pose, gravity, two or three bias terms and bias
    accelerations);
  * the median update cost inside a running simulation (the controller's
    caches compete with the plant's there), and the real-time factor of an
    Experiment A run (v0 = 0.5 m/s, h5, 6 s simulated), with the paper's
    law and with the default law;
  * the scene law (``teach.SceneSurface``): five marked geometries (a 90°
    corner's two walls within p_ths of the TCP, a sphere, a box and a
    cylinder far away), over ≥ 3000 varied states in the corner, with the
    private query (copies of the marked geometries) and the shared one
    (the teaching scene's SceneGraph query port) — the query path alone,
    a standalone update, an update in the teaching diagram with SceneGraph's
    pose update already done (as in a simulation, where the plant's contact
    step has done it) and paying for it — inside a simulation of the corner
    approach, and Experiment A with the plane marked as a scene geometry.

Bars: hyperplane law ≤ 100 µs per update; scene law ≤ 120 µs with five
marked geometries, two within p_ths; real-time factor of Experiment A ≥ 3
(also with the scene law). They are judged together, first, in
``--bar-rounds`` short rounds (the teaching default on one plane and the
scene law timed in alternating blocks, then Experiment A with the scene
law, both laws: about 10 s a round), since this machine's speed drifts by
2× within minutes and the parts below run minutes apart; every round is
reported, the bars are met in a round where all three hold. Writes the
"controller" section of benchmarks/RESULTS.md.

    .venv/bin/python benchmarks/controller.py [--updates 12000]
        [--bar-rounds 5]
"""

import argparse
import dataclasses
import math
import os
import time

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from results import machine, update_section  # noqa: I100 (local module)

from kinteach_drake import robot, teach
from kinteach_drake.experiments import surfaces as surface_cases
from kinteach_drake.experiments.free_motion import Method, Setup, method_params
from kinteach_drake.robot import world
from kinteach_drake.teach import diagram  # its controller class is swapped
from kinteach_drake.teach import (Hyperplane, ImpactAwareComplianceController,
                                  ImpactAwareParams, SceneSurface)


def varied_states(plant, n, rng):
    """States around TCP positions 0–0.2 m above z = 0.1, moving down."""
    states = []
    q_seed = robot.solve_tcp_pose(plant, [0.45, 0.0, 0.25])
    context = plant.CreateDefaultContext()
    while len(states) < n:
        q = q_seed + 0.08 * rng.standard_normal(7)
        plant.SetPositions(context, q)
        J = robot.tcp_jacobian(plant, context)
        v = np.linalg.pinv(J) @ np.concatenate(
            [[0.05 * rng.standard_normal(), 0.05 * rng.standard_normal(),
              -rng.uniform(0.01, 1.0)], 0.1 * rng.standard_normal(3)])
        v += 0.05 * rng.standard_normal(7)  # some null-space motion
        states.append(np.concatenate([q, v]))
    return np.array(states)


def median_update_us(controller, states, repeats=3):
    context = controller.CreateDefaultContext()
    port = controller.get_input_port(0)
    best = np.inf
    for _ in range(repeats):
        times = np.empty(len(states))
        for i, x in enumerate(states):
            port.FixValue(context, x)
            start = time.perf_counter()
            controller.EvalUniquePeriodicDiscreteUpdate(context)
            times[i] = time.perf_counter() - start
        best = min(best, float(np.median(times)) * 1e6)
    return best


def median_drake_calls_us(plant, states, bias_points=2):
    """The Drake calls one update makes, without any of our arithmetic, on
    the controller's own (weld-merged) model: M, J, pose, g and the bias
    term and bias acceleration at ``bias_points`` velocities (2 for the
    paper's law, 3 while the normal decoupling acts)."""
    plant, tcp = robot.MakeWeldMergedPlant(plant, robot.GetTcpFrame(plant))
    context = plant.CreateDefaultContext()
    W, z3 = plant.world_frame(), np.zeros(3)
    times = np.empty(len(states))
    for i, x in enumerate(states):
        q, v = x[:7], x[7:]
        start = time.perf_counter()
        plant.SetPositions(context, q)
        plant.CalcMassMatrix(context)
        plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV,
                                          tcp, z3, W, W)
        X = tcp.CalcPoseInWorld(context)
        X.translation(), X.rotation().matrix()
        plant.CalcGravityGeneralizedForces(context)
        for w in (v, -v, 0.5 * v)[:bias_points]:
            plant.SetVelocities(context, w)
            plant.CalcBiasTerm(context)
            plant.CalcBiasSpatialAcceleration(
                context, JacobianWrtVariable.kV, tcp, z3, W, W).get_coeffs()
        times[i] = time.perf_counter() - start
    return float(np.median(times)) * 1e6


def timed_teaching(params, **kwargs):
    """(TeachingDiagram, list of update times): MakeTeachingDiagram with a
    controller that times its updates."""
    times = []

    class Timed(ImpactAwareComplianceController):
        def _update(self, context, discrete_state):
            start = time.perf_counter()
            super()._update(context, discrete_state)
            times.append(time.perf_counter() - start)

    original = diagram.ImpactAwareComplianceController
    diagram.ImpactAwareComplianceController = Timed
    try:
        teaching = teach.MakeTeachingDiagram(params=params, **kwargs)
    finally:
        diagram.ImpactAwareComplianceController = original
    return teaching, times


def simulation(v0=0.5, duration=6.0, default_law=False, scene_law=False):
    """(median in-simulation update µs, real-time factor, controller share
    of the wall time) of one Experiment A run (the paper's law, as the
    experiment runs it, or with ``default_law`` the teaching default's
    additions; with ``scene_law`` the plane is a marked box of the scene,
    its top the tip radius below the plane)."""
    setup = Setup()
    params = method_params(setup, Method("state_dependent", profile="h5",
                                         inertia="constrained"))
    if default_law:
        params = dataclasses.replace(params, normal_decoupling=True,
                                     hold_reaction=True)
    scene = ()
    if scene_law:
        top = setup.plane_point[2] - robot.TOOL_TIP_RADIUS
        scene = (world.box_object("floor", [0.45, 0.0, top - 0.01],
                                  [0.6, 0.6, 0.02]),)
        params = dataclasses.replace(params,
                                     surfaces=(SceneSurface("floor"),))
    teaching, times = timed_teaching(params, scene=scene)
    q0 = robot.solve_tcp_pose(teaching.plant, setup.start)
    v = robot.joint_velocity_for_tcp_velocity(teaching.plant, q0,
                                              [0.0, 0.0, -v0])
    simulator = Simulator(teaching.diagram)
    context = simulator.get_mutable_context()
    teaching.SetInitialState(context, q0, v)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - start
    return float(np.median(times)) * 1e6, duration / wall, \
        float(np.sum(times)) / wall


CORNER_APEX = (0.45, 0.0, 0.1)


def marked_scene():
    """Five marked geometries: a 90° corner's two walls (a V along y, apex
    CORNER_APEX), a sphere, a box and a cylinder 0.5 m away."""
    return (world.wedge_object("corner", CORNER_APEX, [0, 1, 0], [0, 0, 1],
                               math.pi / 2, length=0.12, height=0.4),
            world.sphere_object("ball", [0.45, 0.5, 0.1], 0.05),
            world.box_object("crate", [0.0, 0.5, 0.1], [0.1, 0.1, 0.1]),
            world.cylinder_object("post", [0.45, -0.5, 0.1], [0, 0, 1],
                                  0.04, 0.2))


MARKED = ("corner", "ball", "crate", "post")


def corner_states(plant, n, rng):
    """States with the TCP inside the corner, 3–14 cm above its apex (both
    walls within p_ths = 0.15 m, the others beyond), moving down."""
    states = []
    q_seed = robot.solve_tcp_pose(plant, [CORNER_APEX[0], 0.0, 0.2])
    context = plant.CreateDefaultContext()
    while len(states) < n:
        q = q_seed + 0.05 * rng.standard_normal(7)
        plant.SetPositions(context, q)
        p = robot.GetTcpFrame(plant).CalcPoseInWorld(context).translation()
        height = p[2] - CORNER_APEX[2]
        if not (0.03 < height < 0.14
                and abs(p[0] - CORNER_APEX[0]) < 0.6 * height):
            continue
        J = robot.tcp_jacobian(plant, context)
        v = np.linalg.pinv(J) @ np.concatenate(
            [[0.05 * rng.standard_normal(), 0.05 * rng.standard_normal(),
              -rng.uniform(0.01, 1.0)], 0.1 * rng.standard_normal(3)])
        states.append(np.concatenate([q, v]))
    return np.array(states)


def scene_params(mode="private"):
    return ImpactAwareParams(
        surfaces=tuple(SceneSurface(name) for name in MARKED), p_ths=0.15,
        scene_query=mode)


def alternating_diagram_medians(variants, states, rounds=6):
    """{name: median update µs} of the controllers of teaching diagrams,
    ``variants`` {name: (teaching, pose_update_before)}, over ``states``
    set in the plant, timed in alternating blocks (so that a changing
    machine load affects them alike). With ``pose_update_before``
    SceneGraph's pose update is done before the timed update (as the
    plant's contact step does in a simulation), else the update pays for
    it (when it needs it)."""
    setup = {}
    for name, (teaching, warm) in variants.items():
        root = teaching.diagram.CreateDefaultContext()
        setup[name] = (teaching, warm, root,
                       teaching.plant.GetMyMutableContextFromRoot(root),
                       teaching.controller.GetMyContextFromRoot(root),
                       teaching.scene_graph.GetMyContextFromRoot(root))
    times = {name: [] for name in variants}
    origin = np.zeros(3)
    for block in np.array_split(np.arange(len(states)), rounds):
        for name, (teaching, warm, _, plant_context, controller_context,
                   scene_context) in setup.items():
            port = teaching.scene_graph.get_query_output_port()
            for x in states[block]:
                teaching.plant.SetPositionsAndVelocities(plant_context, x)
                if warm:
                    port.Eval(scene_context).ComputeSignedDistanceToPoint(
                        origin, 0.0)
                start = time.perf_counter()
                teaching.controller.EvalUniquePeriodicDiscreteUpdate(
                    controller_context)
                times[name].append(time.perf_counter() - start)
    return {name: float(np.median(t)) * 1e6 for name, t in times.items()}


def median_query_us(teaching, states, mode):
    """Median cost (µs) of the scene query alone (SceneQuery.evaluate at
    the TCP) per state, pose update done before (shared)."""
    plant, scene_graph = teaching.plant, teaching.scene_graph
    scene = teaching.controller.scene_query  # the law's own
    root = teaching.diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(root)
    scene_context = scene_graph.GetMyContextFromRoot(root)
    tcp = robot.GetTcpFrame(plant)
    times, counts = np.empty(len(states)), []
    for i, x in enumerate(states):
        plant.SetPositionsAndVelocities(plant_context, x)
        p = tcp.CalcPoseInWorld(plant_context).translation()
        v = tcp.CalcSpatialVelocityInWorld(plant_context).translational()
        query = scene_graph.get_query_output_port().Eval(scene_context)
        query.ComputeSignedDistanceToPoint(p, 0.0)  # the pose update
        start = time.perf_counter()
        found = scene.evaluate(p, v, query if mode == "shared" else None)
        times[i] = time.perf_counter() - start
        counts.append(len(found))
    return float(np.median(times)) * 1e6, np.bincount(counts).tolist()


def corner_simulation(mode, v0=0.5, duration=4.0):
    """(median in-simulation update µs, real-time factor) of an approach
    straight down into the benchmark's corner (five marked geometries)
    with the parameters of the standalone measurement (the teaching
    default law)."""
    teaching, times = timed_teaching(scene_params(mode),
                                     scene=marked_scene())
    case = surface_cases.wedge_case(90.0, apex=CORNER_APEX)
    q0, v = surface_cases.initial_state(case, v0)
    simulator = Simulator(teaching.diagram)
    context = simulator.get_mutable_context()
    teaching.SetInitialState(context, q0, v)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - start
    return float(np.median(times)) * 1e6, duration / wall


def alternating_medians(controllers, states, rounds=6):
    """{name: median update µs} of standalone controllers timed in
    alternating blocks of states (so that a changing machine load affects
    them alike); ``states`` one array for all, or {name: array}."""
    contexts = {name: c.CreateDefaultContext()
                for name, c in controllers.items()}
    times = {name: [] for name in controllers}
    own = states if isinstance(states, dict) else {
        name: states for name in controllers}
    blocks = {name: np.array_split(np.arange(len(own[name])), rounds)
              for name in controllers}
    for r in range(rounds):
        for name, controller in controllers.items():
            context, port = contexts[name], controller.get_input_port(0)
            for x in own[name][blocks[name][r]]:
                port.FixValue(context, x)
                start = time.perf_counter()
                controller.EvalUniquePeriodicDiscreteUpdate(context)
                times[name].append(time.perf_counter() - start)
    return {name: float(np.median(t)) * 1e6 for name, t in times.items()}


HYPERPLANE_BAR_US, SCENE_BAR_US, RTF_BAR = 100.0, 120.0, 3.0
# The plane of the hyperplane configurations and the teaching default on it.
PLANE = Hyperplane([0.0, 0.0, 1.0], [0.0, 0.0, 0.1])
TEACHING_DEFAULT = ImpactAwareParams(surfaces=(PLANE,), p_ths=0.2)


def bar_rounds(plant, plane_states, rounds, n=3000):
    """The three bars measured together, ``rounds`` times: per round
    {"hyperplane", "scene"} (median update µs of the teaching default on
    one plane, over ``plane_states``, and of the scene law over corner
    states, in 6 alternating blocks), {"rtf paper", "rtf default"} (the
    real-time factors of Experiment A with the plane a marked box) and
    "met" (all three bars in this round)."""
    corner = corner_states(plant, n, np.random.default_rng(1))
    teaching = teach.MakeTeachingDiagram(params=scene_params("private"),
                                         scene=marked_scene())
    controllers = {
        "hyperplane": ImpactAwareComplianceController(
            plant, TEACHING_DEFAULT),
        "scene": ImpactAwareComplianceController(
            teaching.plant, scene_params(),
            scene_graph=teaching.scene_graph)}
    out = []
    for _ in range(rounds):
        row = alternating_medians(controllers, {
            "hyperplane": plane_states[:n], "scene": corner})
        row["rtf paper"] = simulation(scene_law=True)[1]
        row["rtf default"] = simulation(default_law=True, scene_law=True)[1]
        row["met"] = bool(row["hyperplane"] <= HYPERPLANE_BAR_US
                          and row["scene"] <= SCENE_BAR_US
                          and min(row["rtf paper"], row["rtf default"])
                          >= RTF_BAR)
        print(f"bar round: {row}", flush=True)
        out.append(row)
    return out


def scene_benchmarks(n):
    """The scene law's measurements (a dict) and their table rows."""
    rng = np.random.default_rng(1)
    arm = robot.MakeFr3Plant()
    states = corner_states(arm, n, rng)
    teachings = {mode: teach.MakeTeachingDiagram(
        params=scene_params(mode), scene=marked_scene())
        for mode in teach.SCENE_QUERIES}
    private = teachings["private"]
    walls = (Hyperplane([-math.sqrt(0.5), 0.0, math.sqrt(0.5)],
                        CORNER_APEX),
             Hyperplane([math.sqrt(0.5), 0.0, math.sqrt(0.5)],
                        CORNER_APEX))
    standalone = alternating_medians({
        "scene": ImpactAwareComplianceController(
            private.plant, scene_params(),
            scene_graph=private.scene_graph),
        "two planes": ImpactAwareComplianceController(
            arm, ImpactAwareParams(surfaces=walls, p_ths=0.15)),
        "one plane": ImpactAwareComplianceController(
            arm, TEACHING_DEFAULT),
    }, states)
    plane_teaching = teach.MakeTeachingDiagram(
        params=ImpactAwareParams(surfaces=walls, p_ths=0.15),
        scene=marked_scene())
    variants = {("the two walls as Hyperplanes", warm): (plane_teaching,
                                                          warm)
                for warm in (True, False)}
    variants.update({(f"scene law, {mode} query", warm): (teaching, warm)
                     for mode, teaching in teachings.items()
                     for warm in (True, False)})
    out = {"standalone": standalone, "query": {},
           "diagram": alternating_diagram_medians(variants, states),
           "simulation": {}}
    for mode, teaching in teachings.items():
        out["query"][mode] = median_query_us(teaching, states, mode)
        out["simulation"][mode] = corner_simulation(mode)
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=12000)
    parser.add_argument("--bar-rounds", type=int, default=5)
    args = parser.parse_args()
    if args.updates < 3000 or args.bar_rounds < 1:
        parser.error("--updates: at least 3000; --bar-rounds: at least 1")
    rng = np.random.default_rng(0)
    plant = robot.MakeFr3Plant()
    states = varied_states(plant, args.updates, rng)
    bars = bar_rounds(plant, states, args.bar_rounds)
    paper_law = dict(normal_decoupling=False, hold_reaction=False)
    exp_a = dict(translational_stiffness=(1000.0, 1000.0, 0.0),
                 rotational_stiffness=50.0)
    configurations = {
        "teaching default: orientation held, ϱ_S, hold reaction, normal "
        "decoupling":
            TEACHING_DEFAULT,
        "the same with x, y held too (Experiment A's holds)":
            ImpactAwareParams(surfaces=(PLANE,), p_ths=0.2, **exp_a),
        "the paper's law (eq. 3, 13), orientation held, ϱ_S":
            ImpactAwareParams(surfaces=(PLANE,), p_ths=0.2, **paper_law),
        "the paper's law as Experiment A runs it (x, y, orientation held, "
        "ϱ_S)":
            ImpactAwareParams(surfaces=(PLANE,), p_ths=0.2, **exp_a,
                              **paper_law),
        "the paper's law with eq. 11's ϱ, orientation held":
            ImpactAwareParams(surfaces=(PLANE,), p_ths=0.2, inertia="paper",
                              **paper_law),
    }
    # Timed in alternating blocks of states (12 rounds): a change of the
    # machine's speed during the run affects every configuration alike.
    medians = alternating_medians(
        {name: ImpactAwareComplianceController(plant, params)
         for name, params in configurations.items()}, states, rounds=12)
    rows = list(medians.items())
    for name, us in rows:
        print(f"{name}: {us:.1f} µs per update", flush=True)
    drake_us = median_drake_calls_us(plant, states)
    drake3_us = median_drake_calls_us(plant, states, bias_points=3)
    print(f"Drake calls alone: {drake_us:.1f} µs (3 bias points: "
          f"{drake3_us:.1f} µs)", flush=True)
    in_sim_us, rtf, share = simulation()
    in_sim_default_us, rtf_default, share_default = simulation(
        default_law=True)
    scene_us, scene_rtf, _ = simulation(scene_law=True)
    scene_default_us, scene_rtf_default, _ = simulation(default_law=True,
                                                        scene_law=True)
    scene = scene_benchmarks(max(3000, args.updates // 4))
    load = os.getloadavg()
    print(f"scene law: {scene}", flush=True)
    print(f"Experiment A with the scene law: {scene_us:.1f} µs, real-time "
          f"factor {scene_rtf:.2f}; default law {scene_default_us:.1f} µs, "
          f"{scene_rtf_default:.2f}")
    print(f"in simulation: {in_sim_us:.1f} µs per update, real-time factor "
          f"{rtf:.2f} (controller {100 * share:.0f} % of the wall time); "
          f"default law {in_sim_default_us:.1f} µs, {rtf_default:.2f}")
    lines = [
        "## Controller (impact-aware compliance law, 1 kHz update)",
        "",
        f"Measured {machine()}; `benchmarks/controller.py`, "
        f"{len(states)} varied states near the plane (damping active, and "
        "with it the normal decoupling of the default law), median of one "
        "update (`EvalUniquePeriodicDiscreteUpdate`; the configurations "
        "timed in 12 alternating blocks of the states, so that a change of "
        "the machine's speed during the run affects them alike). "
        f"Load average at the end: {load[0]:.1f} (1 min), {load[1]:.1f} "
        f"(5 min) on {os.cpu_count()} cores: above 1, other processes "
        "shared the cores and the times are longer than on a quiet "
        "machine. Bars: ≤ 100 µs per update, real-time factor ≥ 3.",
        "",
        "| configuration | median update (µs) |",
        "|---|---|",
        *[f"| {name} | {us:.1f} |" for name, us in rows],
        f"| Drake calls alone (M, J, pose, g, 2 × bias term + bias "
        f"acceleration; the paper's law) | {drake_us:.1f} |",
        f"| Drake calls alone with the decoupling's third bias evaluation "
        f"| {drake3_us:.1f} |",
        f"| inside a running Experiment A simulation (the paper's law) | "
        f"{in_sim_us:.1f} |",
        f"| inside the same simulation with the default law | "
        f"{in_sim_default_us:.1f} |",
        "",
        f"Experiment A simulation (v0 = 0.5 m/s, h5, 6 s simulated, 1 ms "
        f"plant step, 5 loggers): real-time factor **{rtf:.2f}** with the "
        f"paper's law as the experiment runs it (the controller takes "
        f"{100 * share:.0f} % of the wall time), **{rtf_default:.2f}** with "
        f"the default law ({100 * share_default:.0f} %).",
        "",
        "What dominates: the Drake calls (mass matrix, Jacobian, pose, "
        "gravity and the bias-term evaluations that give C(q, q̇)·u and "
        "J̇·u by polarisation, plus C(q, q̇)q̇ and J̇q̇ for the decoupling) "
        f"take {drake_us:.0f} µs ({drake3_us:.0f} µs with the third) in a "
        "tight loop of their own and more inside an update, where they "
        "compete for the caches with our code. They run on the "
        "controller's own copy of the plant with the three welded bodies "
        "(base, flange, tool) merged into their neighbours "
        "(`robot.MakeWeldMergedPlant`: the same dynamics, fewer bodies for "
        "the recursive algorithms). The rest is pybind glue (input and "
        "discrete-state reads and writes) and numpy on 6×7 matrices "
        "(≈ 0.5–1.5 µs per call), kept low with LAPACK `dposv` solves "
        "instead of inverses, one solve for Λ and Λẋ, one product for ϱ_S "
        "and the hold's reaction, closed-form square roots of the 2×2/3×3 "
        "inertia blocks in plain floats, and state output ports (copied in "
        "C++) for logging.",
    ]
    met = [i + 1 for i, row in enumerate(bars) if row["met"]]
    lines += [
        "",
        "### The bars together (issues 4 and 17)",
        "",
        f"{len(bars)} rounds at the start of the run, each: the teaching "
        "default on one plane (3000 of the states above) and the scene "
        "law (3000 states in the corner below), timed in 6 alternating "
        "blocks, then Experiment A with the plane a marked box of the "
        "scene (the paper's law as the experiment runs it, and the default "
        "law). Bars: ≤ 100 µs, ≤ 120 µs, real-time factor ≥ 3. A round "
        "takes about 10 s; the tables further down run minutes later.",
        "",
        "| round | hyperplane law (µs) | scene law (µs) | Experiment A, "
        "scene law, the paper's / the default law (real-time factor) | "
        "all three met |",
        "|---:|---:|---:|---|---|",
        *[f"| {i + 1} | {row['hyperplane']:.1f} | {row['scene']:.1f} | "
          f"{row['rtf paper']:.2f} / {row['rtf default']:.2f} | "
          f"{'yes' if row['met'] else 'no'} |"
          for i, row in enumerate(bars)],
        "",
        (f"All three bars met together in round(s) "
         f"{', '.join(map(str, met))} of {len(bars)}." if met else
         f"All three bars met together in none of the {len(bars)} "
         "rounds."),
    ]
    stand = scene["standalone"]
    counts = scene["query"]["private"][1]
    lines += [
        "",
        "### Surfaces from the scene (issue 17)",
        "",
        f"Five marked geometries (`teach.SceneSurface`: a 90° corner's two "
        f"walls, a sphere, a box and a cylinder 0.5 m away), "
        f"{sum(counts)} varied states with the TCP in the corner "
        f"({counts[2] if len(counts) > 2 else 0} of them with both walls "
        "within p_ths = 0.15 m and the other three beyond), the teaching "
        "default law (orientation held, translation free, ϱ_S, hold "
        "reaction, normal decoupling); the two walls are braked together "
        "through the 2×2 constrained inertia. Load average at the end: "
        f"{load[0]:.1f} (1 min), {load[1]:.1f} (5 min) on "
        f"{os.cpu_count()} cores. Bar: ≤ 120 µs per update.",
        "",
        "| configuration | median update (µs) |",
        "|---|---|",
        f"| scene law, private query, standalone update | "
        f"**{stand['scene']:.1f}** |",
        f"| the same two walls as `Hyperplane`s (stacked, no query) | "
        f"{stand['two planes']:.1f} |",
        f"| one `Hyperplane` (the teaching default above), timed alongside "
        f"| {stand['one plane']:.1f} |",
        *[f"| scene query alone (`SceneQuery.evaluate`), {mode} | "
          f"{scene['query'][mode][0]:.1f} |" for mode in scene["query"]],
        *[f"| update in the teaching diagram, {label}, "
          + ("pose update done before (as in a simulation)" if warm
             else "pose update not done before") + f" | {us:.1f} |"
          for (label, warm), us in scene["diagram"].items()],
        *[f"| inside a simulation of the approach into the corner, {mode} "
          f"query (real-time factor {rtf_:.2f}) | {us:.1f} |"
          for mode, (us, rtf_) in scene["simulation"].items()],
        f"| inside Experiment A with the plane as a marked box, the "
        f"paper's law | {scene_us:.1f} |",
        f"| the same with the default law | {scene_default_us:.1f} |",
        "",
        f"Experiment A with the scene law (the plane a marked box of the "
        f"scene): real-time factor **{scene_rtf:.2f}** with the paper's law "
        f"as the experiment runs it, **{scene_rtf_default:.2f}** with the "
        "default law (bar ≥ 3).",
        "",
        "The private query (the default) asks a SceneGraph of the law's own "
        "that holds copies of the marked geometries only (those on moving "
        "bodies in their body frame, queried at the TCP point moved into "
        "it), so it needs no pose update of the teaching scene and returns "
        "marked geometries only; the shared query asks the teaching "
        "scene's SceneGraph through its query port, which also returns the "
        "arm's own geometries near the TCP (the tool, links 6 and 7), "
        "each a pybind object to read and skip; outside a simulation it "
        "also pays SceneGraph's pose update of every geometry. The "
        "hyperplanes and the private query never ask for that pose "
        "update: doing it just before their timed update only evicts the "
        "caches, hence their slower rows with the pose update done before. "
        "The scene law's extra cost over the same walls as hyperplanes is "
        "the query (with its results read in Python) and the k×k "
        "inertia of normals that change every update (no cached basis); "
        "inside an update the query also costs more than alone, competing "
        "for the caches with the Drake calls.",
    ]
    update_section("controller", "\n".join(lines))
    print("wrote benchmarks/RESULTS.md")


if __name__ == "__main__":
    main()

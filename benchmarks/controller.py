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
    law and with the default law.

Bars: ≤ 100 µs per update, real-time factor ≥ 3. Writes the "controller"
section of benchmarks/RESULTS.md.

    .venv/bin/python benchmarks/controller.py [--updates 12000]
"""

import argparse
import dataclasses
import time

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from results import machine, update_section  # noqa: I100 (local module)

from kinteach_drake import robot, teach
from kinteach_drake.teach import diagram  # its controller class is swapped
from kinteach_drake.experiments.free_motion import Method, Setup, method_params
from kinteach_drake.teach import (Hyperplane, ImpactAwareComplianceController,
                                  ImpactAwareParams)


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


def simulation(v0=0.5, duration=6.0, default_law=False):
    """(median in-simulation update µs, real-time factor, controller share
    of the wall time) of one Experiment A run (the paper's law, as the
    experiment runs it, or with ``default_law`` the teaching default's
    additions)."""
    times = []

    class Timed(ImpactAwareComplianceController):
        def _update(self, context, discrete_state):
            start = time.perf_counter()
            super()._update(context, discrete_state)
            times.append(time.perf_counter() - start)

    setup = Setup()
    original = diagram.ImpactAwareComplianceController
    diagram.ImpactAwareComplianceController = Timed
    try:
        params = method_params(setup, Method("state_dependent", profile="h5",
                                             inertia="constrained"))
        if default_law:
            params = dataclasses.replace(params, normal_decoupling=True,
                                         hold_reaction=True)
        teaching = teach.MakeTeachingDiagram(params=params)
    finally:
        diagram.ImpactAwareComplianceController = original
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


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=12000)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    plant = robot.MakeFr3Plant()
    states = varied_states(plant, args.updates, rng)
    plane = Hyperplane([0.0, 0.0, 1.0], [0.0, 0.0, 0.1])
    paper_law = dict(normal_decoupling=False, hold_reaction=False)
    exp_a = dict(translational_stiffness=(1000.0, 1000.0, 0.0),
                 rotational_stiffness=50.0)
    configurations = {
        "teaching default: orientation held, ϱ_S, hold reaction, normal "
        "decoupling":
            ImpactAwareParams(surfaces=(plane,), p_ths=0.2),
        "the same with x, y held too (Experiment A's holds)":
            ImpactAwareParams(surfaces=(plane,), p_ths=0.2, **exp_a),
        "the paper's law (eq. 3, 13), orientation held, ϱ_S":
            ImpactAwareParams(surfaces=(plane,), p_ths=0.2, **paper_law),
        "the paper's law as Experiment A runs it (x, y, orientation held, "
        "ϱ_S)":
            ImpactAwareParams(surfaces=(plane,), p_ths=0.2, **exp_a,
                              **paper_law),
        "the paper's law with eq. 11's ϱ, orientation held":
            ImpactAwareParams(surfaces=(plane,), p_ths=0.2, inertia="paper",
                              **paper_law),
    }
    rows = []
    for name, params in configurations.items():
        controller = ImpactAwareComplianceController(plant, params)
        rows.append((name, median_update_us(controller, states)))
        print(f"{name}: {rows[-1][1]:.1f} µs per update", flush=True)
    drake_us = median_drake_calls_us(plant, states)
    drake3_us = median_drake_calls_us(plant, states, bias_points=3)
    print(f"Drake calls alone: {drake_us:.1f} µs (3 bias points: "
          f"{drake3_us:.1f} µs)", flush=True)
    in_sim_us, rtf, share = simulation()
    in_sim_default_us, rtf_default, share_default = simulation(
        default_law=True)
    print(f"in simulation: {in_sim_us:.1f} µs per update, real-time factor "
          f"{rtf:.2f} (controller {100 * share:.0f} % of the wall time); "
          f"default law {in_sim_default_us:.1f} µs, {rtf_default:.2f}")
    lines = [
        "## Controller (impact-aware compliance law, 1 kHz update)",
        "",
        f"Measured {machine()}; `benchmarks/controller.py`, "
        f"{len(states)} varied states near the plane (damping active, and "
        "with it the normal decoupling of the default law), median of one "
        "update (`EvalUniquePeriodicDiscreteUpdate`, best of 3 passes). "
        "Bars: ≤ 100 µs per update, real-time factor ≥ 3.",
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
    update_section("controller", "\n".join(lines))
    print("wrote benchmarks/RESULTS.md")


if __name__ == "__main__":
    main()

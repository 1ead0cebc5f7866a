"""Long run (reliability issue, item 4): continuous teaching with the
simulated operator, wiping cycle after wiping cycle, for 10 simulated
minutes; checks that nothing drifts, grows or leaks.

Set-up: the study's (``experiments.comparison.Setup``: the pipe, start
(0.5, −0.2, 0.42) m, touch-down (0.5, −0.2, 0.26) m, wipe end
(0.5, 0.2, 0.26) m, world frame), the default ``Participant`` (mid-range
parameters, tremor 0.5 mm) repeating ``teach.wiping_script`` for the whole run,
and the teaching configuration of the controller (``Setup.params(
"state_dependent")``: h5, p_ths 0.15 m, v_ths −0.002 m/s, torque rate
1000 N·m/s; everything else at its default, in particular the null-space
posture stiffness and damping of ``ImpactAwareParams``, 20 N·m/rad and
8.94 N·m·s/rad). ``--null-space-stiffness K`` adds runs with a null-space
stiffness K (a diagnosis; 0 shows the self-motion drift without it).

How it runs: ``Simulator.AdvanceTo`` in chunks (``chunk_s``, 10 s). A
simulator monitor (called after every step) watches the operator's
``phase`` output and samples the plant at the first step of each cycle (the
start of its approach): q, q̇, the TCP pose from the plant's kinematics and
the energy ½q̇ᵀM(q)q̇ + V(q) (``CalcKineticEnergy`` +
``CalcPotentialEnergy``). The diagram's ``LogVectorOutput`` sinks keep every
sample, so they are *drained* after each chunk: their samples join a carry
buffer that holds only the cycle in progress, each completed cycle is
reduced to its numbers (touch-down speed and contact force with the
comparison's own ``trial_metrics``, peak |τ|, saturated samples, peak TCP
speed) and dropped, and the sinks are cleared
(``sink.FindMutableLog(context).Clear()``). The logs held at any time are
at most one chunk plus one cycle. The process's resident memory (VmRSS of
/proc/self/status) is sampled after each chunk.

Pass criteria, from the physics of the set-up (bounds fixed before the run,
not fitted to it). Cycle 0 starts at rest at the inverse-kinematics posture
with the hand on the TCP, every later cycle at the end of the return move,
so the statistics over cycle starts use cycles k ≥ 1:

1. TCP drift: the range (max − min) of each coordinate of p_WT at the cycle
   starts ≤ δ_p = 2·√3·a (a: the participant's tremor amplitude; the
   tremor w(t) is three sinusoids of amplitude a/√3 per axis, so 2·√3·a is
   its peak-to-peak range on one axis). The hand heads for the same start
   point in every cycle; its tremor is the only cycle-to-cycle variation
   the operator brings in, so a larger spread is drift of the arm.
   (1.73 mm for a = 0.5 mm.)
2. Posture (null-space) drift: the range of each joint at the cycle starts
   ≤ δ_q = √3·δ_p / σ_min(J_v(q₁)): the largest joint change that the
   minimum-norm solution needs to move the TCP anywhere within the box of
   criterion 1 (J_v: translational TCP Jacobian at the posture of cycle 1).
   A larger change of posture at a repeated TCP position is self-motion of
   the 7-DoF arm. The self-motion coordinate s = nᵀ(q − q₁) (n: unit null
   vector of the 6×7 TCP Jacobian at q₁) is reported beside it.
3. Energy: the least-squares trend of E = ½q̇ᵀMq̇ + V at the cycle starts,
   as a change over the run (slope × span), ≤ m·g·δ_p (m: the moving
   mass, links 1–8 and the tool): the energy the controller may add over
   the run is at most that of lifting the whole arm by the TCP tolerance.
   Growth only (energy injection, instability); the two-sided change is
   reported.
4. Peak |τ| per cycle: trend growth over the run ≤ torque_rate_limit·T
   (the largest change of the command in one control period, 1 N·m).
5. Touch-down speed per cycle: trend growth over the run ≤ |v_ths| (the
   contact speed the law aims for; 2 mm/s).
6. Every completed cycle touches the pipe (the task of a cycle).
7. Memory: after the warm-up (the first ``warmup_chunks`` chunks: Drake's
   caches, first allocations, the carry buffer reaching its size), the
   peak RSS of the second half of the chunks exceeds that of the first
   half by ≤ 10 MiB (peaks against peaks: the carry buffer makes RSS rise
   and fall between chunks by a few MiB). For scale: undrained, the
   loggers grow by ≈ 0.5 MB per simulated second (61 doubles per
   millisecond; computed from the sinks and reported), ≈ 290 MB in
   10 minutes; a leak of 10 MiB per 4.5 minutes is ≈ 7 % of that rate.

The wall time and the real-time factor (simulated s per wall s, and per
CPU s) are reported; the machine is shared, so the load average is
reported with them.

    .venv/bin/python benchmarks/long_run.py [--duration 600] [--chunk 10]
        [--warmup-chunks 3] [--null-space-stiffness 20]
        [--json out/long_run.json] [--no-write]
"""

from __future__ import annotations

import dataclasses
import math
import os
import time

import numpy as np

from kinteach_drake.experiments.comparison import Setup

RSS_BOUND_MIB = 10.0
LOG_PERIOD = 0.001  # s, the teaching loggers' period (_check_samples)
# The cycle starts from cycle 1 on are statistics of the repeated motion
# (cycle 0 starts at rest, see the module docstring).
FIRST_REPEATED_CYCLE = 1
CRITERIA = ("tcp_drift", "posture_drift", "energy_growth",
            "peak_torque_growth", "touchdown_speed_growth", "touchdowns",
            "memory_growth")


def rss_mib() -> float:
    """This process's resident memory (VmRSS of /proc/self/status), MiB."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise OSError("/proc/self/status has no VmRSS line")


def linear_change(t, y) -> float:
    """The change over the span of ``t`` of the least-squares line through
    (t, y): slope·(t_last − t_first); NaN for fewer than 2 points."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    if t.size < 2:
        return math.nan
    return float(np.polyfit(t, y, 1)[0] * (t[-1] - t[0]))


def _drain(loggers, context, carry):
    """Appends the sinks' samples to ``carry`` ({name: (t, (N, n))}), clears
    the sinks and returns the new carry."""
    out = {}
    for name, sink in loggers.items():
        log = sink.FindMutableLog(context)
        t, data = log.sample_times().copy(), log.data().T.copy()
        log.Clear()
        if name in carry:
            t = np.concatenate([carry[name][0], t])
            data = np.concatenate([carry[name][1], data])
        out[name] = (t, data)
    return out


def _check_samples(logs, period):
    """The concatenated logs must be one gap-free record (a gap or a repeat
    at a chunk boundary would corrupt the per-cycle numbers)."""
    for name, (t, _) in logs.items():
        if t.size > 1 and np.max(np.abs(np.diff(t) - period)) > 1e-9:
            raise RuntimeError(f"log {name!r}: samples are not evenly "
                               f"spaced by {period} s across chunks")


def _cycle_metrics(setup, logs, lo, hi, effort, saturated):
    """The numbers of one completed cycle [lo, hi) s from the logs."""
    from kinteach_drake.experiments import comparison

    t = logs["torque"][0]
    inside = (t >= lo) & (t < hi)
    part = {name: (times[inside], data[inside])
            for name, (times, data) in logs.items()}
    row = comparison.trial_metrics(setup, part, [lo], hi)[0]
    tau = part["torque"][1]
    peak = np.abs(tau).max(axis=0)
    row["peak_torque_Nm"] = float(peak.max())
    row["peak_torque_joint"] = int(np.argmax(peak)) + 1
    row["peak_torque_fraction"] = float(np.max(peak / effort))
    row["saturated_samples"] = int(np.count_nonzero(
        part["diagnostics"][1][:, saturated]))
    row["peak_tcp_speed_mps"] = float(np.max(np.linalg.norm(
        part["tcp_state"][1][:, 3:6], axis=1)))
    return row


def simulate_long_run(duration_s: float = 600.0, *, chunk_s: float = 10.0,
                      participant=None, setup: Setup = Setup(),
                      null_space_stiffness: float | None = None,
                      progress=None) -> dict:
    """Simulates ``duration_s`` s of continuous wiping cycles (see the module
    docstring) and returns a dict:

    ``starts`` (one dict per cycle start: t s, cycle, q rad, v rad/s,
    p_WT m, R_WT, kinetic_J, potential_J), ``cycles`` (one dict per
    completed cycle: the keys of ``comparison.trial_metrics`` plus
    peak_torque_Nm, peak_torque_joint, peak_torque_fraction,
    saturated_samples, peak_tcp_speed_mps), ``chunks`` (t s, wall s, rss_mib,
    logged samples held), ``bounds`` (the criteria's bounds), and the run's
    totals. ``progress(chunk_row)`` is called after each chunk.

    null_space_stiffness: N·m/rad; None keeps the teaching configuration's.
    """
    from pydrake.multibody.tree import BodyIndex
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import EventStatus
    from scipy.linalg import null_space

    from kinteach_drake import robot, teach
    from kinteach_drake.teach import (DIAGNOSTICS, Participant,
                                      SimulatedOperator)

    for name, value in (("duration_s", duration_s), ("chunk_s", chunk_s)):
        if not (isinstance(value, (int, float)) and math.isfinite(value)
                and value > 0):
            raise ValueError(f"{name}: must be a time > 0 s, got {value!r}")
    if null_space_stiffness is not None and not (
            math.isfinite(null_space_stiffness)
            and null_space_stiffness >= 0):
        raise ValueError(f"null_space_stiffness: must be ≥ 0 N·m/rad or "
                         f"None, got {null_space_stiffness!r}")
    participant = Participant() if participant is None else participant
    if not isinstance(participant, Participant):
        raise ValueError("participant: must be a teach.Participant")
    params = setup.params("state_dependent")
    if null_space_stiffness is not None:
        params = dataclasses.replace(
            params, null_space_stiffness=float(null_space_stiffness))
    script = setup.script(participant)
    # More cycles than fit in the run: the script never ends by itself.
    cycles = int(duration_s) + 2
    teaching = teach.MakeTeachingDiagram(
        params=params, environment="pipe", log_period=LOG_PERIOD,
        operator=lambda plant: SimulatedOperator(
            plant, script, participant, normal=setup.normal, cycles=cycles,
            start=setup.start))
    plant = teaching.plant
    tcp = robot.GetTcpFrame(plant)
    effort = robot.Fr3Limits.from_plant(plant).effort
    saturated = DIAGNOSTICS.index("saturated")
    log_rate = sum(8 * (sink.get_input_port().size() + 1)
                   for sink in teaching.loggers.values()) / LOG_PERIOD

    simulator = Simulator(teaching.diagram)
    context = simulator.get_mutable_context()
    teaching.SetInitialState(context, robot.solve_tcp_pose(
        plant, setup.start))
    plant_context = plant.GetMyContextFromRoot(context)
    phase = teaching.operator.GetOutputPort("phase")
    operator_context = teaching.operator.GetMyContextFromRoot(context)
    starts = []

    def monitor(root_context):
        cycle = int(phase.Eval(operator_context)[1])
        if not starts or cycle != starts[-1]["cycle"]:
            X_WT = tcp.CalcPoseInWorld(plant_context)
            starts.append({
                "t": root_context.get_time(), "cycle": cycle,
                "q": plant.GetPositions(plant_context).copy(),
                "v": plant.GetVelocities(plant_context).copy(),
                "p_WT": X_WT.translation().copy(),
                "R_WT": X_WT.rotation().matrix().copy(),
                "kinetic_J": plant.CalcKineticEnergy(plant_context),
                "potential_J": plant.CalcPotentialEnergy(plant_context)})
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    rss_before = rss_mib()
    load_start = os.getloadavg()
    wall0, cpu0 = time.perf_counter(), time.process_time()
    simulator.Initialize()
    carry, rows, chunks, done = {}, [], [], 0
    while context.get_time() < duration_s - 1e-9:
        simulator.AdvanceTo(min(duration_s, context.get_time() + chunk_s))
        logs = _drain(teaching.loggers, context, carry)
        _check_samples(logs, LOG_PERIOD)
        held = int(logs["torque"][0].size)
        last = logs["torque"][0][-1] if held else -math.inf
        # Cycle k is complete once the next cycle has started inside the
        # logged record.
        while done + 1 < len(starts) and starts[done + 1]["t"] <= last:
            rows.append(_cycle_metrics(setup, logs, starts[done]["t"],
                                       starts[done + 1]["t"], effort,
                                       saturated))
            done += 1
        keep_from = starts[done]["t"]
        carry = {name: (t[t >= keep_from], data[t >= keep_from])
                 for name, (t, data) in logs.items()}
        chunk = {"t": context.get_time(),
                 "wall_s": time.perf_counter() - wall0,
                 "rss_mib": rss_mib(), "held_samples": held,
                 "cycles_started": len(starts)}
        chunks.append(chunk)
        if progress:
            progress(chunk)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0

    # The bounds of the criteria (module docstring), from the set-up.
    reference = starts[min(FIRST_REPEATED_CYCLE, len(starts) - 1)]["q"]
    scratch = plant.CreateDefaultContext()
    plant.SetPositions(scratch, reference)
    J = robot.tcp_jacobian(plant, scratch)
    sigma_min = float(np.linalg.svd(J[:3], compute_uv=False)[-1])
    delta_p = 2.0 * math.sqrt(3.0) * participant.tremor
    # The moving mass: the arm's links and the tool (not the base or the
    # pipe, welded to the world).
    welded = {body.index() for body in
              plant.GetBodiesWeldedTo(plant.world_body())}
    mass = float(sum(plant.get_body(BodyIndex(i)).get_mass(scratch)
                     for i in range(plant.num_bodies())
                     if BodyIndex(i) not in welded))
    g = float(np.linalg.norm(plant.gravity_field().gravity_vector()))
    bounds = {
        "tcp_range_m": delta_p,
        "joint_range_rad": math.sqrt(3.0) * delta_p / sigma_min,
        "energy_growth_J": mass * g * delta_p,
        "peak_torque_growth_Nm": params.torque_rate_limit * params.period,
        "touchdown_speed_growth_mps": abs(params.v_ths),
        "rss_growth_mib": RSS_BOUND_MIB,
        "log_rate_bytes_per_s": log_rate,
        "sigma_min_Jv_m": sigma_min, "mass_kg": mass,
        "tremor_m": participant.tremor,
    }
    return {
        "duration_s": float(context.get_time()), "chunk_s": float(chunk_s),
        "wall_s": wall, "cpu_s": cpu, "rss_before_mib": rss_before,
        "load_start": load_start, "load_end": os.getloadavg(),
        "participant": dataclasses.asdict(participant),
        "null_space_stiffness": params.null_space_stiffness,
        "null_vector": null_space(J)[:, 0].tolist(),
        "starts": starts, "cycles": rows, "chunks": chunks,
        "bounds": bounds}


def evaluate(run: dict, *, warmup_chunks: int = 3) -> list:
    """The criteria of the module docstring on a run of
    :func:`simulate_long_run`; one dict per criterion (name, value, bound,
    unit, passed, detail), in the order of ``CRITERIA``."""
    if not isinstance(warmup_chunks, int) or warmup_chunks < 0:
        raise ValueError(f"warmup_chunks: must be an integer ≥ 0, got "
                         f"{warmup_chunks!r}")
    bounds = run["bounds"]
    starts = run["starts"][FIRST_REPEATED_CYCLE:]
    t = np.array([s["t"] for s in starts])
    p = np.array([s["p_WT"] for s in starts]).reshape(-1, 3)
    q = np.array([s["q"] for s in starts]).reshape(-1, 7)
    energy = np.array([s["kinetic_J"] + s["potential_J"] for s in starts])
    cycles = run["cycles"]
    repeated = cycles[FIRST_REPEATED_CYCLE:]
    tc = np.array([c["start_s"] for c in repeated])
    enough = len(starts) >= 2
    out = []

    def add(name, value, bound, unit, detail, passed=None):
        if passed is None:
            passed = bool(np.isfinite(value) and value <= bound)
        out.append({"name": name, "value": float(value),
                    "bound": float(bound), "unit": unit,
                    "passed": bool(passed), "detail": detail})

    tcp_range = np.ptp(p, axis=0) if enough else np.full(3, math.nan)
    add("tcp_drift", np.max(tcp_range), bounds["tcp_range_m"], "m",
        "range of p_WT (x, y, z) at the cycle starts: "
        + ", ".join(f"{1e3 * r:.3f}" for r in tcp_range) + " mm")
    joint_range = np.ptp(q, axis=0) if enough else np.full(7, math.nan)
    null = np.asarray(run.get("null_vector", np.zeros(7)))
    s = (q - q[0]) @ null if enough else np.array([math.nan])
    add("posture_drift", np.max(joint_range), bounds["joint_range_rad"],
        "rad", "range per joint at the cycle starts: "
        + ", ".join(f"{r:.4f}" for r in joint_range)
        + f" rad; self-motion coordinate range {np.ptp(s):.4f} rad")
    change = linear_change(t, energy)
    add("energy_growth", change, bounds["energy_growth_J"], "J",
        f"trend of E at the cycle starts over the run {change:+.4f} J "
        f"(E from {energy[0]:.3f} to {energy[-1]:.3f} J; kinetic "
        f"{starts[0]['kinetic_J']:.4f} → {starts[-1]['kinetic_J']:.4f} J)"
        if enough else "fewer than 2 repeated cycle starts")
    for name, key, bound, unit in (
            ("peak_torque_growth", "peak_torque_Nm",
             bounds["peak_torque_growth_Nm"], "N·m"),
            ("touchdown_speed_growth", "touchdown_speed_mps",
             bounds["touchdown_speed_growth_mps"], "m/s")):
        values = np.array([math.nan if c[key] is None else c[key]
                           for c in repeated])
        ok = np.isfinite(values)
        change = linear_change(tc[ok], values[ok])
        detail = (f"trend over the run {change:+.4g} {unit}; per cycle "
                  f"{np.nanmin(values):.4g}–{np.nanmax(values):.4g} {unit}"
                  if ok.sum() >= 2 else "fewer than 2 repeated cycles")
        add(name, change, bound, unit, detail)
    missing = sum(c["touchdowns"] == 0 for c in cycles)
    add("touchdowns", missing, 0, "cycles",
        f"{missing} of {len(cycles)} completed cycles without a touch-down; "
        f"{sum(c['touchdowns'] > 1 for c in cycles)} with more than one",
        passed=bool(cycles) and missing == 0)
    rss = np.array([c["rss_mib"] for c in run["chunks"]])
    t_rss = np.array([c["t"] for c in run["chunks"]])
    after = rss[warmup_chunks:]
    half = after.size // 2
    if half >= 1:
        # Peaks against peaks: the carry buffer (up to a chunk plus a
        # cycle of samples) makes RSS rise and fall between chunks.
        growth = after[half:].max() - after[:half].max()
        detail = (f"max RSS {after[:half].max():.1f} MiB in the first half "
                  f"after the warm-up ({warmup_chunks} chunks), "
                  f"{after[half:].max():.1f} MiB in the second; "
                  f"{run['rss_before_mib']:.1f} MiB before the run, "
                  f"{rss[0]:.1f} after the first chunk, {rss[-1]:.1f} at "
                  f"the end; trend after the warm-up "
                  f"{linear_change(t_rss[warmup_chunks:], after):+.1f} MiB")
    else:
        growth, detail = math.nan, "fewer than 2 chunks after the warm-up"
    add("memory_growth", growth, bounds["rss_growth_mib"], "MiB", detail)
    return out


def format_value(value, unit) -> str:
    """``value`` in ``unit`` for the report (mm for m, n/a for NaN)."""
    if not np.isfinite(value):
        return "n/a"
    if unit == "cycles":
        return f"{int(value)}"
    scale = {"m": (1e3, "mm"), "m/s": (1e3, "mm/s")}
    factor, shown = scale.get(unit, (1.0, unit))
    return f"{factor * value:.3f} {shown}"


def _cycle_table(run, every):
    null = np.asarray(run["null_vector"])
    first = min(FIRST_REPEATED_CYCLE, len(run["starts"]) - 1)
    q1 = run["starts"][first]["q"]
    lines = ["| cycle | start (s) | p_WT − start (mm) | self-motion s (rad) "
             "| q₁, q₂, q₄ (rad) | E (J) | kinetic (J) | peak abs τ (N·m, "
             "joint) | touch-down (mm/s) | force (N) |",
             "|---:|---:|---|---:|---|---:|---:|---|---:|---:|"]
    origin = np.asarray(Setup().start)
    count = len(run["cycles"])
    for k, c in enumerate(run["cycles"]):
        if k % every and k != count - 1:
            continue
        s = run["starts"][k]  # cycle k's row and its start sample
        dp = 1e3 * (s["p_WT"] - origin)
        speed = c["touchdown_speed_mps"]
        force = c["force_N"]
        lines.append(
            f"| {k} | {s['t']:.1f} | {dp[0]:+.2f}, {dp[1]:+.2f}, "
            f"{dp[2]:+.2f} | {float((s['q'] - q1) @ null):+.4f} | "
            f"{s['q'][0]:+.3f}, {s['q'][1]:+.3f}, {s['q'][3]:+.3f} | "
            f"{s['kinetic_J'] + s['potential_J']:.3f} | "
            f"{s['kinetic_J']:.4f} | {c['peak_torque_Nm']:.1f} "
            f"(j{c['peak_torque_joint']}) | "
            f"{'–' if speed is None else f'{1e3 * speed:.1f}'} | "
            f"{'–' if force is None else f'{force:.1f}'} |")
    return lines


def run_markdown(run, checks, title) -> list:
    """The Markdown lines for one run: totals, criteria, selected cycles."""
    simulated, wall, cpu = run["duration_s"], run["wall_s"], run["cpu_s"]
    passed = sum(c["passed"] for c in checks)
    b = run["bounds"]
    lines = [
        f"### {title}", "",
        f"{simulated:.0f} s simulated, {len(run['starts'])} cycle starts, "
        f"{len(run['cycles'])} completed cycles; wall {wall:.0f} s "
        f"(real-time factor {simulated / wall:.2f}; CPU {cpu:.0f} s, "
        f"{simulated / cpu:.2f} per CPU-s). Load average "
        f"{run['load_start'][0]:.1f} at the start, {run['load_end'][0]:.1f} "
        f"at the end (1 min). Criteria passed: **{passed}/{len(checks)}**.",
        "", "| criterion | measured | bound | result | detail |",
        "|---|---:|---:|---|---|"]
    for c in checks:
        lines.append(f"| {c['name']} | "
                     f"{format_value(c['value'], c['unit'])} | "
                     f"{format_value(c['bound'], c['unit'])} | "
                     f"{'PASS' if c['passed'] else '**FAIL**'} | "
                     f"{c['detail']} |")
    repeated = run["starts"][FIRST_REPEATED_CYCLE:]
    late = repeated[len(repeated) // 2:]
    if len(late) >= 2:
        p = np.array([s["p_WT"] for s in late])
        q = np.array([s["q"] for s in late])
        energy = [s["kinetic_J"] + s["potential_J"] for s in late]
        lines += ["", (
            f"Second half of the cycle starts only (cycles "
            f"{late[0]['cycle']}–{late[-1]['cycle']}, not a criterion): TCP "
            "range " + ", ".join(f"{1e3 * r:.3f}" for r in np.ptp(p, axis=0))
            + f" mm, largest joint range {np.ptp(q, axis=0).max():.5f} rad, "
            f"E range {np.ptp(energy):.4f} J.")]
    lines += [
        "",
        f"Bounds from the set-up: δ_p = 2√3·{1e3 * b['tremor_m']:.1f} mm "
        f"(tremor); σ_min(J_v) = {b['sigma_min_Jv_m']:.3f} m at the posture "
        f"of cycle 1, δ_q = √3·δ_p/σ_min; m = {b['mass_kg']:.2f} kg. "
        f"Undrained, the loggers would grow by "
        f"{b['log_rate_bytes_per_s'] / 1e6:.3f} MB per simulated s "
        f"({b['log_rate_bytes_per_s'] * simulated / 1e6:.0f} MB over this "
        "run).",
        "",
        "Selected cycles (p_WT and the posture at the start of the approach; "
        "the rest over the cycle):", ""]
    lines += _cycle_table(run, max(1, len(run["cycles"]) // 12))
    return lines

"""Safe-stop campaign: does the TCP reach the surface no faster than v_ths
across the FR3's workspace? (reliability issue, beyond the paper's one
vertical approach).

Each seeded trial draws
  * a surface orientation: a floor (n = +z), a plane tilted 30–60° about a
    random horizontal axis, or a vertical wall facing the robot (azimuth
    ±45°);
  * a TCP start position in the workspace box x ∈ [0.35, 0.6], y ∈
    [−0.25, 0.25], z ∈ [0.25, 0.55] m, with the tool pointing along −n, and
    the surface placed so that the start is at ζ = p_ths (the TCP enters
    the damping region there);
  * an approach direction up to 60° off −n and a speed of 0.05–1.5 m/s
    (scaled down when a joint would exceed its velocity limit);
  * a smooth profile h2–h5 and p_ths ∈ {0.05, 0.10, 0.15, 0.20, 0.25} m;
  * for the "pushing" campaign, a constant operator force of 0–30 N
    toward the surface (along −n) applied from the start.
With ``scenes`` > 0 the campaign also draws that many *scene trials*
(surfaces read from SceneGraph, ``teach.SceneSurface``; issue 17), from a
stream of its own (seed, 1), so the plane trials stay the same: the kinds
SCENE_KINDS in turn, each a seeded ``experiments.surfaces.draw_case``
(a sphere with its centre line off the approach, the pipe's cylinder at
0–60° from its top line, a box edge, a 90° corner of two walls, a plate
rising toward the tool at 0.05–0.2 m/s), approached straight down at
0.1–0.8 m/s (SCENE_SPEEDS) from 0.2 m (0.15 m for the plates) before the
touch-down point, with the default law only (h5, p_ths 0.15 m, 0.1 m for
the plates; x, y and the orientation held as in Experiment A). They are
measured on the true geometry (``experiments.surfaces.simulate_case``)
and are *safe* as the plane trials are (a touch-down at no more than
3·|v_ths|, or none); the summary also gives the fraction that meets the
surfaces experiment's stricter bar (or a stop within 5 mm). Limited
trials are counted as for the planes.
There is no operator force otherwise. The teaching default law
(state-dependent damping with the constrained inertia, orientation held,
translation free, with the hold's reaction and the normal decoupling;
v_ths = −0.002 m/s, torque-rate limit 1000 N·m/s), the same law exactly as
in the paper (eq. 3 and eq. 13, ``normal_decoupling=False,
hold_reaction=False``), and the baselines free motion and constant damping
(d = 60 N·s/m) run on the same trials. A trial runs until ζ first reaches
1 mm, until it *stops short* (ζ̇ ≥ 0 for 20 ms: the approach has ended;
with free translation the braked TCP glides on sideways and never rests),
or for 1.25× the 1-D analysis' arrival time + 1 s (8–20 s); one still
approaching then is counted as *timed out*. A trial is *safe* when the TCP
reaches ζ = 1 mm at no more than 3·|v_ths|, or stops short. A trial whose
commanded torque hit an effort limit, or whose arm came within 1 mrad of a
joint limit before the touch-down or the stop, or whose command the FR3's
torque-rate limit (1000 N·m/s) held back, is *limited* (the braking it
needed was beyond the FR3's torque limits, or a joint stop cut the motion)
and is counted separately, never dropped. For the state-dependent laws
each trial also carries the 1-D analysis' prediction of its touch-down
speed (eq. 10 integrated from the entry): at ζ = 1 mm the law has not
finished braking, and for h2 (and h3) with a short region and a fast
approach the prediction itself exceeds 3·|v_ths|.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import time

import numpy as np

from kinteach_drake.experiments import runner
from kinteach_drake.fileio import ensure_output_dir, save_figure, write_json

TRIAL_PROFILES = ("h2", "h3", "h4", "h5")
P_THS = (0.05, 0.10, 0.15, 0.20, 0.25)
V_THS = -0.002
TOUCH = 1e-3  # m
SAFE_FACTOR = 3.0
MIN_TRIAL_TIME, MAX_TRIAL_TIME = 8.0, 20.0  # s simulated per trial (see above)


@dataclasses.dataclass(frozen=True)
class SafeStopLaw:
    """A law the campaign runs: the controller ``method`` (as in
    ImpactAwareParams), its constant d (N·s/m, ``"constant"``), whether it
    has the default law's two additions beyond the paper (the hold's
    reaction and the normal decoupling), the effective-inertia model
    (None: the controller's default, the constrained ϱ_S since the
    orientation is held; or one of INERTIA_MODELS) and v_ths (m/s, < 0;
    the safe bound is SAFE_FACTOR·|v_ths|)."""

    method: str = "state_dependent"
    constant_damping: float = 0.0
    additions: bool = True
    inertia: str | None = None
    v_ths: float = V_THS

    def structure(self) -> tuple:
        """What a teaching diagram is built for (the rest, and every
        trial's surface, profile and p_ths, are set per context)."""
        return (self.method, self.additions, self.inertia)


LAWS = {
    "state_dependent": SafeStopLaw("state_dependent", additions=True),
    "state_dependent_paper": SafeStopLaw("state_dependent", additions=False),
    "free": SafeStopLaw("free", additions=False),
    "constant": SafeStopLaw("constant", constant_damping=60.0,
                            additions=False),
}
OURS = ("state_dependent", "state_dependent_paper")
JOINT_LIMIT_MARGIN = 1e-3  # rad: closer than this counts as at the limit
SCENE_KINDS = ("sphere", "cylinder", "box_edge", "corner", "moving_plate")
SCENE_SPEEDS = (0.1, 0.8)  # m/s, the scene trials' approach speeds
SCENE_TRIALS = 100  # the command line's default number of scene trials
TORQUE_RATE_LIMIT = 1000.0  # N·m/s, the FR3's (the controller applies it)


@dataclasses.dataclass(frozen=True)
class Trial:
    """One seeded trial (SI units, world frame)."""

    index: int
    surface_kind: str
    normal: tuple
    start: tuple
    direction: tuple
    speed: float
    profile: str
    p_ths: float
    push: float = 0.0


def _unit(v):
    return v / np.linalg.norm(v)


def draw_trial(rng: np.random.Generator, index: int, *, push_max: float = 0.0
               ) -> Trial:
    """A random trial (before the reachability check)."""
    kind = rng.choice(["floor", "tilted", "wall"])
    if kind == "floor":
        n = np.array([0.0, 0.0, 1.0])
    elif kind == "tilted":
        axis_angle = rng.uniform(0, 2 * math.pi)
        axis = np.array([math.cos(axis_angle), math.sin(axis_angle), 0.0])
        tilt = math.radians(rng.uniform(30, 60))
        # Rodrigues: rotate +z about the horizontal axis by the tilt.
        z = np.array([0.0, 0.0, 1.0])
        n = z * math.cos(tilt) + np.cross(axis, z) * math.sin(tilt)
    else:
        azimuth = math.radians(rng.uniform(-45, 45))
        n = -np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
    start = np.array([rng.uniform(0.35, 0.6), rng.uniform(-0.25, 0.25),
                      rng.uniform(0.25, 0.55)])
    off = math.radians(rng.uniform(0, 60))
    tangent = _unit(np.cross(n, rng.standard_normal(3)))
    direction = -math.cos(off) * n + math.sin(off) * tangent
    return Trial(index=index, surface_kind=str(kind),
                 normal=tuple(_unit(n)), start=tuple(start),
                 direction=tuple(_unit(direction)),
                 speed=float(rng.uniform(0.05, 1.5)),
                 profile=str(rng.choice(TRIAL_PROFILES)),
                 p_ths=float(rng.choice(P_THS)),
                 push=float(rng.uniform(0.0, push_max)) if push_max else 0.0)


def _law(law) -> SafeStopLaw:
    if isinstance(law, SafeStopLaw):
        return law
    if law not in LAWS:
        raise ValueError(f"law: must be a SafeStopLaw or one of "
                         f"{', '.join(LAWS)}, got {law!r}")
    return LAWS[law]


def trial_params(trial: Trial, law):
    """The controller's ImpactAwareParams for ``trial`` with ``law`` (a
    SafeStopLaw or a key of LAWS): the trial's plane, placed so that its
    start is at ζ = p_ths, its profile and p_ths."""
    from kinteach_drake.teach import Hyperplane, ImpactAwareParams

    law = _law(law)
    n = np.array(trial.normal)
    plane = Hyperplane(n, np.array(trial.start) - trial.p_ths * n)
    return ImpactAwareParams(method=law.method, profile=trial.profile,
                             surfaces=(plane,), p_ths=trial.p_ths,
                             v_ths=law.v_ths,
                             constant_damping=law.constant_damping,
                             torque_rate_limit=TORQUE_RATE_LIMIT,
                             inertia=law.inertia,
                             normal_decoupling=law.additions,
                             hold_reaction=law.additions)


def initial_state(plant, trial: Trial, *, seeds: int = 6):
    """(q, v, speed) at the start of ``trial``, or None when the pose is out
    of reach. Of the IK solutions found from ``seeds`` starting postures
    (the ready pose and seeded perturbations of it), the one that needs the
    smallest joint speeds for the approach velocity is used — the posture a
    person guiding the arm would have it in, away from singularities. The
    speed is scaled down when a joint would exceed its velocity limit."""
    from pydrake.math import RotationMatrix

    from kinteach_drake import robot
    from kinteach_drake.robot import FR3_READY_Q, Fr3Limits

    R = RotationMatrix.MakeFromOneVector(-np.array(trial.normal), 2)
    rng = np.random.default_rng(trial.index)
    velocity_limit = Fr3Limits.from_plant(plant).velocity
    best = None
    for k in range(seeds):
        guess = FR3_READY_Q + (0 if k == 0 else 0.4) * rng.standard_normal(7)
        try:
            q = robot.solve_tcp_pose(plant, trial.start, R,
                                     q_guess=guess, max_iterations=100)
        except ValueError:
            continue
        v = robot.joint_velocity_for_tcp_velocity(
            plant, q, trial.speed * np.array(trial.direction))
        ratio = float(np.max(np.abs(v) / velocity_limit))
        if best is None or ratio < best[2]:
            best = (q, v, ratio)
    if best is None:
        return None
    q, v, ratio = best
    scale = min(1.0, 0.95 / ratio) if ratio > 0 else 1.0
    return q, v * scale, trial.speed * scale


def teaching_diagram(trial: Trial, law, *, meshcat=None):
    """The teaching diagram for ``law``: this worker's (built once per law
    structure, ``runner.cached``, and shared by its trials, whose surface,
    profile and p_ths are set per context), or with ``meshcat`` a new one
    that shows ``trial``."""
    from kinteach_drake import teach

    law = _law(law)
    if meshcat is not None:
        return teach.MakeTeachingDiagram(params=trial_params(trial, law),
                                         meshcat=meshcat)
    return runner.cached(("safety", law.structure()), lambda: teach
                         .MakeTeachingDiagram(params=trial_params(trial, law)))


def run_trial(trial: Trial, law, *, meshcat=None) -> dict:
    """Simulates one trial with one law (a SafeStopLaw or a key of LAWS) in
    a new context of the worker's diagram for the law; returns its
    metrics."""
    from pydrake.systems.analysis import Simulator

    from kinteach_drake.robot import GetFr3Limits
    from kinteach_drake.teach import tcp_force, tcp_force_template

    law = _law(law)
    teaching = teaching_diagram(trial, law, meshcat=meshcat)
    start = initial_state(teaching.plant, trial)
    if start is None:
        return {"reachable": False}
    q, v, speed = start
    # The horizon: ϱ hardly enters the 1-D kinematics (d*/ϱ is free of it
    # below d_max), so a typical 3 kg serves.
    _, arrival_1d = predict_touchdown(trial, speed, rho=3.0,
                                      v_ths=law.v_ths)
    horizon = float(np.clip(1.25 * arrival_1d + 1.0, MIN_TRIAL_TIME,
                            MAX_TRIAL_TIME))
    simulator = Simulator(teaching.diagram)
    context = simulator.get_mutable_context()
    controller = teaching.controller
    controller.SetParams(controller.GetMyMutableContextFromRoot(context),
                         trial_params(trial, law))
    if trial.push:
        # The operator's constant push on the TCP, along −n.
        plant = teaching.plant
        plant.get_applied_spatial_force_input_port().FixValue(
            plant.GetMyMutableContextFromRoot(context),
            [tcp_force(tcp_force_template(plant),
                       np.array(trial.normal) * -trial.push)])
    teaching.SetInitialState(context, q, v)
    simulator.Initialize()
    sink = teaching.loggers["diagnostics"]
    touched_at = stopped_at = None
    at_rest = False
    while context.get_time() < horizon - 1e-9:
        simulator.AdvanceTo(min(horizon, context.get_time() + 0.25))
        log = sink.FindLog(context)
        zeta, zeta_dot = log.data()[0], log.data()[1]
        hit = np.flatnonzero(zeta <= TOUCH)
        stop = _first_stop(zeta_dot)
        if hit.size and (stop is None or hit[0] <= stop):
            touched_at = int(hit[0])
            break
        if stop is not None:
            stopped_at = stop  # the approach ended short of the surface
            break
        if context.get_time() > 1.0 and np.all(
                np.abs(zeta_dot[-200:]) < 1e-4):
            at_rest = True
            break  # at rest short of the surface
    logs = teaching.logs(context)
    zeta, zeta_dot = logs["zeta"][1], logs["zeta_dot"][1]
    t_tau, tau = logs["torque"]
    limits = GetFr3Limits()
    effort = limits.effort
    touchdown = (float(abs(zeta_dot[touched_at])) if touched_at is not None
                 else None)
    end = (touched_at if touched_at is not None else stopped_at
           if stopped_at is not None else len(zeta) - 1) + 1
    q_log = logs["state"][1][:end, :7]
    margin = float(np.min(np.minimum(q_log - limits.position_lower,
                                     limits.position_upper - q_log)))
    tau = tau[:end]
    return {
        "reachable": True,
        "approach_speed": speed,
        "touchdown_speed": touchdown,
        "zeta_min": float(np.min(zeta[:end])),
        "stopped_short": stopped_at is not None or at_rest,
        "peak_torque_ratio": float(np.max(np.abs(tau) / effort)),
        "peak_torque_rate": float(np.max(np.abs(np.diff(tau, axis=0)))
                                  / float(np.min(np.diff(t_tau)))),
        "saturated": bool(np.any(logs["saturated"][1][:end] > 0)),
        "joint_limit_margin": margin,
        "joint_limited": margin < JOINT_LIMIT_MARGIN,
        "safe": (touchdown is None
                 or touchdown <= SAFE_FACTOR * abs(law.v_ths)),
        "horizon": horizon,
        "timed_out": (touched_at is None and stopped_at is None
                      and not at_rest),
        "duration": float(logs["zeta"][0][end - 1]),
        # The prediction with the inertia the law saw at the entry.
        "touchdown_speed_1d": (predict_touchdown(
            trial, speed, float(logs["rho"][1][0]), v_ths=law.v_ths)[0]
            if law.method == "state_dependent" else None),
        "arrival_time_1d": arrival_1d,
    }


STOP_SAMPLES = 20  # 20 ms of ζ̇ ≥ 0: the approach has ended


def _first_stop(zeta_dot):
    """Index of the first sample from which ζ̇ ≥ 0 for STOP_SAMPLES samples
    (the TCP stopped approaching and turned away), or None."""
    away = np.asarray(zeta_dot) >= 0.0
    if away.size < STOP_SAMPLES:
        return None
    run = np.convolve(away, np.ones(STOP_SAMPLES, dtype=int), "valid")
    full = np.flatnonzero(run == STOP_SAMPLES)
    return int(full[0]) if full.size else None


def predict_touchdown(trial: Trial, approach_speed: float, rho: float, *,
                      v_ths: float = V_THS) -> tuple[float, float]:
    """The 1-D analysis' touch-down (speed m/s at ζ = 1 mm, time s from the
    entry) for the trial's profile, p_ths and normal approach speed, with
    the inertia ρ (kg) and v_ths (m/s): ρ ζ̈ = −d*(ζ, ζ̇) ζ̇ integrated with
    solve_ivp (d_max of the controller's defaults). (0, inf) when it never
    gets there."""
    from scipy.integrate import solve_ivp

    from kinteach_drake.teach import ImpactAwareParams, damping

    profile = damping.PROFILES[trial.profile]
    d_max = ImpactAwareParams().d_max
    speed_n = approach_speed * float(-np.dot(trial.normal, trial.direction))

    def rhs(t, y):
        d = damping.closed_loop_damping(y[0], y[1], rho, trial.p_ths, v_ths,
                                        profile, d_max=d_max)
        return [y[1], -d * y[1] / rho]

    def touch(t, y):
        return y[0] - TOUCH
    touch.terminal = True
    solution = solve_ivp(rhs, [0.0, 100.0], [trial.p_ths, -speed_n],
                         events=touch, rtol=1e-8, atol=1e-11,
                         max_step=1e-3)
    if not solution.t_events[0].size:
        return 0.0, math.inf
    return (float(abs(solution.y_events[0][0][1])),
            float(solution.t_events[0][0]))


def draw_trials(n: int, seed: int = 0, *, push_max: float = 0.0
                ) -> tuple[list, int]:
    """The campaign's ``n`` trials (seed ``seed``): drawn in order with
    :func:`draw_trial`, those whose start is out of reach skipped; and the
    number of draws that took. The generation, in one process: the seeded
    parameters, separate from the execution (``campaign_tasks``)."""
    from kinteach_drake import robot

    rng = np.random.default_rng(seed)
    plant = robot.MakeFr3Plant()
    trials = []
    draws = 0
    while len(trials) < n:  # keep only reachable starts
        draws += 1
        trial = draw_trial(rng, len(trials), push_max=push_max)
        if initial_state(plant, trial) is not None:
            trials.append(trial)
    return trials, draws


def campaign_trial(trial: Trial, law: str, meshcat=None) -> dict:
    """One row of the campaign: the trial, the law's label (a key of LAWS)
    and the metrics of :func:`run_trial`."""
    return {"trial": dataclasses.asdict(trial), "method": law,
            **run_trial(trial, law, meshcat=meshcat)}


def campaign_tasks(trials, laws=tuple(LAWS), *, seed: int = 0,
                   meshcat=None) -> list:
    """The runner's tasks: every trial with every law (trial-major, the
    order of trials.json), each recorded with the campaign's seed and the
    trial's parameters."""
    function = (campaign_trial if meshcat is None
                else functools.partial(campaign_trial, meshcat=meshcat))
    return [runner.Task(key=f"{trial.index}/{law}", function=function,
                        args=(trial, law),
                        params={"seed": seed, "law": law,
                                "trial": dataclasses.asdict(trial)})
            for trial in trials for law in laws]


def draw_scene_trials(n: int, seed: int = 0) -> list:
    """The campaign's ``n`` scene trials (seed ``seed``, their own stream):
    dicts {"index", "kind", "recipe", "speed"}, the kinds SCENE_KINDS in
    turn; ``recipe`` rebuilds the case (``experiments.surfaces.rebuild``)
    in any process."""
    from kinteach_drake.experiments import surfaces

    rng = np.random.default_rng([seed, 1])
    trials = []
    for index in range(n):
        kind = SCENE_KINDS[index % len(SCENE_KINDS)]
        case = surfaces.draw_case(kind, rng)
        trials.append({"index": index, "kind": kind, "case": case.name,
                       "recipe": case.recipe,
                       "speed": float(rng.uniform(*SCENE_SPEEDS))})
    return trials


def scene_trial(trial: dict, meshcat=None) -> dict:
    """One scene trial with the default law: the row of
    :func:`campaign_trial`'s form from ``experiments.surfaces``'
    simulate_case on the trial's case (its metrics under "scene")."""
    from kinteach_drake.experiments import surfaces

    case = surfaces.rebuild(trial["recipe"])
    metrics = surfaces.simulate_case(case, trial["speed"],
                                     meshcat=meshcat)["metrics"]
    return {
        "trial": trial, "method": "state_dependent", "scene": True,
        "reachable": True, "approach_speed": trial["speed"],
        "touchdown_speed": metrics["touchdown_speed"],
        "zeta_min": metrics["gap_min"],
        "stopped_short": metrics["outcome"] == "stop",
        "timed_out": metrics["outcome"] == "timed out",
        "stop_gap": metrics["stop_gap"],
        "peak_torque_ratio": metrics["peak_torque_ratio"],
        "peak_torque_rate": metrics["peak_torque_rate"],
        "saturated": metrics["saturated"],
        "joint_limit_margin": metrics["joint_limit_margin"],
        "joint_limited": metrics["joint_limit_margin"] < JOINT_LIMIT_MARGIN,
        # The campaign's bar, as for the planes; and the surfaces
        # experiment's stricter one (a stop within 5 mm).
        "safe": (metrics["touchdown_speed"] is None
                 or metrics["touchdown_speed"]
                 <= SAFE_FACTOR * abs(V_THS)),
        "safe_within_5mm": metrics["safe"], "duration": metrics["time"],
        "surface_speed_at_end": metrics["surface_speed_at_end"],
    }


def scene_tasks(trials, *, seed: int = 0, meshcat=None) -> list:
    """The runner's tasks of the scene trials (after the plane trials')."""
    function = (scene_trial if meshcat is None
                else functools.partial(scene_trial, meshcat=meshcat))
    return [runner.Task(key=f"scene{trial['index']}/state_dependent",
                        function=function, args=(trial,),
                        params={"seed": seed, "law": "state_dependent",
                                "trial": trial})
            for trial in trials]


def summarize_scenes(rows) -> dict:
    """The scene trials' safe fractions, per kind and over all of them
    ("all"): within the FR3's limits (the bar), and over every trial,
    with the limited ones counted; the worst touch-down."""
    out = {}
    for name in ("all", *SCENE_KINDS):
        group = [r for r in rows
                 if name == "all" or r["trial"]["kind"] == name]
        limited = [r for r in group if is_limited(r)]
        within = [r for r in group if not is_limited(r)]
        touched = [r["touchdown_speed"] for r in within
                   if r["touchdown_speed"] is not None]
        gaps = [r["stop_gap"] for r in within if r["stopped_short"]]
        out[name] = {
            "trials": len(group),
            "within_limits": len(within),
            "safe_fraction": _fraction(within),
            "safe_fraction_all_trials": _fraction(group),
            "touched": len(touched),
            "stopped_short": sum(r["stopped_short"] for r in group),
            "timed_out": sum(r["timed_out"] for r in group),
            "touchdown_speed_max": max(touched) if touched else None,
            "stop_gap_max": max(gaps) if gaps else None,
            "safe_within_5mm_fraction": (
                sum(r["safe_within_5mm"] for r in within) / len(within)
                if within else None),
            "torque_limited": sum(r["saturated"] for r in group),
            "rate_limited": sum(_rate_limited(r) for r in group),
            "joint_limited": sum(r["joint_limited"] for r in group),
            "limited_safe_fraction": _fraction(limited),
        }
    touched = [r for r in rows if not is_limited(r)
               and r["touchdown_speed"] is not None]
    if touched:
        out["worst_case"] = max(touched, key=lambda r: r["touchdown_speed"])
    return out


def check_arguments(n, jobs, push_max, names=("n", "jobs", "push_max"),
                    scenes=0):
    """ValueError (naming the argument) for a bad campaign size, number of
    processes, push (N) or number of scene trials (``names[3]``)."""
    if not isinstance(scenes, int) or scenes < 0:
        raise ValueError(f"{(names + ('scenes',))[3]}: must be a number of "
                         f"scene trials ≥ 0, got {scenes!r}")
    if not isinstance(n, int) or n < (0 if scenes else 1):
        raise ValueError(f"{names[0]}: must be a positive number of trials "
                         f"(0 only with scene trials), got {n!r}")
    if not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"{names[1]}: must be a positive integer, got "
                         f"{jobs!r}")
    if not (isinstance(push_max, (int, float)) and math.isfinite(push_max)
            and push_max >= 0):
        raise ValueError(f"{names[2]}: must be ≥ 0 N, got {push_max!r}")


def _check_laws(laws) -> tuple:
    laws = tuple(laws)
    if not laws or len(set(laws)) != len(laws) or any(
            law not in LAWS for law in laws):
        raise ValueError(f"laws: must be distinct names from {list(LAWS)}, "
                         f"got {list(laws)!r}")
    return laws


def run_safety(out_dir, *, n: int = 1000, seed: int = 0, jobs: int = 1,
               push_max: float = 0.0, progress=None, meshcat=None,
               executor: str = "local", scheduler: str | None = None,
               resume: bool = False, laws=tuple(LAWS),
               scenes: int = 0) -> dict:
    """Runs the campaign and writes ``summary.json``, ``trials.json`` and
    ``touchdown.png`` (and, with ``push_max`` > 0, ``push.png``); every
    finished trial is streamed to ``trials.jsonl`` (``resume``: continue
    from it).

    ``executor``, ``jobs``, ``scheduler``: where the trials run
    (``runner.Runner``); the results do not depend on it. ``laws``: the
    labels of LAWS to run. ``scenes``: the number of scene trials (the
    module docstring; run with the default law, ``summary["scene"]``,
    ``scenes.png``). ``progress(done, total, row)`` after each trial."""
    check_arguments(n, jobs, push_max, scenes=scenes)
    laws = _check_laws(laws)
    made = {}

    def make_tasks():
        made["trials"], made["draws"] = draw_trials(n, seed,
                                                    push_max=push_max)
        made["started"] = time.perf_counter()
        made["scene_trials"] = draw_scene_trials(scenes, seed)
        return (campaign_tasks(made["trials"], laws, seed=seed,
                               meshcat=meshcat)
                + scene_tasks(made["scene_trials"], seed=seed,
                              meshcat=meshcat))

    outcomes = runner.run_experiment(
        out_dir, make_tasks, experiment="safety",
        campaign={"n": n, "seed": seed, "push_max": push_max,
                  "laws": list(laws), "scenes": scenes},
        executor=executor, jobs=jobs, scheduler=scheduler, resume=resume,
        progress=progress, in_process=meshcat is not None)
    out_dir = ensure_output_dir(out_dir)
    rows = [o.result for o in outcomes if o.ok
            and not o.result.get("scene")]
    scene_rows = [o.result for o in outcomes if o.ok
                  and o.result.get("scene")]
    summary = summarize(rows)
    if scenes:
        summary["scene"] = summarize_scenes(scene_rows)
    failed = runner.failure_rows(outcomes)
    summary.update({"n": n, "scenes": scenes, "seed": seed,
                    "push_max_N": push_max,
                    "draws_for_reachability": made["draws"],
                    "v_ths": V_THS, "safe_factor": SAFE_FACTOR,
                    "failed": len(failed), "failed_trials": failed,
                    "wall_time_s": time.perf_counter() - made["started"]})
    write_json(out_dir / "summary.json", summary)
    write_json(out_dir / "trials.json", rows + scene_rows)
    plot_touchdown(rows, out_dir / "touchdown.png")
    if scenes:
        plot_scenes(scene_rows, out_dir / "scenes.png")
    if push_max:
        plot_push(rows, out_dir / "push.png")
    return summary


def summarize(rows) -> dict:
    """Safe fractions per law (and per profile for the state-dependent
    laws); trials that hit an effort, torque-rate or joint limit before the
    touch-down or the stop ("limited": the braking they needed was beyond
    the FR3, or a joint stop cut the motion) are counted separately; and
    the worst case."""
    out = {}
    for law in LAWS:
        mine = [r for r in rows if r["method"] == law and r["reachable"]]
        groups = {p: [r for r in mine if r["trial"]["profile"] == p]
                  for p in TRIAL_PROFILES} if law in OURS else {"all": mine}
        out[law] = {}
        for name, group in groups.items():
            limited = [r for r in group if is_limited(r)]
            within = [r for r in group if not is_limited(r)]
            touched = [r["touchdown_speed"] for r in within
                       if r["touchdown_speed"] is not None]
            gaps = [r["zeta_min"] for r in within
                    if r["touchdown_speed"] is None]
            out[law][name] = {
                "trials": len(group),
                "within_limits": len(within),
                "safe_fraction": _fraction(within),
                "touched": len(touched),
                "stopped_short": sum(r["stopped_short"] for r in group),
                "timed_out": sum(r["timed_out"] for r in group),
                "touchdown_speed_median": (float(np.median(touched))
                                           if touched else None),
                "touchdown_speed_max": max(touched) if touched else None,
                "stop_gap_median": (float(np.median(gaps)) if gaps
                                    else None),
                "safe_fraction_all_trials": _fraction(group),
                "torque_limited": sum(r["saturated"] for r in group),
                "rate_limited": sum(_rate_limited(r) for r in group),
                "joint_limited": sum(r["joint_limited"] for r in group),
                "limited_safe_fraction": _fraction(limited),
            }
            if law in OURS:
                theory_safe = [r for r in within if r["touchdown_speed_1d"]
                               <= SAFE_FACTOR * abs(V_THS)]
                out[law][name].update({
                    "predicted_unsafe_by_1d_analysis":
                        len(within) - len(theory_safe),
                    "safe_fraction_where_1d_predicts_safe":
                        _fraction(theory_safe)})
    for law in OURS:
        mine = [r for r in rows if r["method"] == law and r["reachable"]
                and not is_limited(r) and r["touchdown_speed"] is not None]
        if mine:
            out[f"worst_case_{law}"] = max(
                mine, key=lambda r: r["touchdown_speed"])
    return out


def _rate_limited(row):
    """Whether the FR3's torque-rate limit held the command back (a 1 ms
    step of the logged torque at the limit) before the touch-down or the
    stop."""
    return row["peak_torque_rate"] >= (1.0 - 1e-6) * TORQUE_RATE_LIMIT


def is_limited(row) -> bool:
    """Whether a trial row hit an effort, torque-rate or joint limit before
    the touch-down or the stop (its braking was beyond the FR3)."""
    return row["saturated"] or row["joint_limited"] or _rate_limited(row)


def _fraction(group):
    return (sum(r["safe"] for r in group) / len(group)) if group else None


def plot_touchdown(rows, path):
    """Touch-down speed versus approach speed, per law (log scale)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    styles = {"free": ("tab:red", "free motion"),
              "constant": ("tab:orange", "constant d = 60"),
              "state_dependent_paper": (
                  "tab:blue", "state-dependent, the paper's law (h2–h5)"),
              "state_dependent": (
                  "tab:green", "state-dependent, default law (h2–h5)")}
    for method, (color, label) in styles.items():
        mine = [r for r in rows if r["method"] == method and r["reachable"]]
        touched = [r for r in mine if r["touchdown_speed"] is not None]
        ax.scatter([r["approach_speed"] for r in touched],
                   [r["touchdown_speed"] for r in touched], s=8, c=color,
                   label=f"{label} ({len(touched)}/{len(mine)} touched)",
                   alpha=0.6)
        limited = [r for r in touched if is_limited(r)]
        ax.scatter([r["approach_speed"] for r in limited],
                   [r["touchdown_speed"] for r in limited], s=30,
                   facecolors="none", edgecolors="k", lw=0.6)
    ax.axhline(SAFE_FACTOR * abs(V_THS), color="k", ls="--", lw=1,
               label="3·|v_ths| (safe)")
    ax.set_yscale("log")
    ax.set_xlabel("approach speed at region entry (m/s)")
    ax.set_ylabel("touch-down speed |ζ̇| at ζ = 1 mm (m/s)")
    ax.set_title("Safe-stop campaign (circled: effort-, rate- or "
                 "joint-limited)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def plot_scenes(rows, path):
    """The scene trials: touch-down speed (or the stop gap) versus the
    approach speed, per kind."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_speed, ax_gap) = plt.subplots(1, 2, figsize=(11, 4.5))
    for kind, marker in zip(SCENE_KINDS, "osD^v"):
        mine = [r for r in rows if r["trial"]["kind"] == kind]
        touched = [r for r in mine if r["touchdown_speed"] is not None]
        stopped = [r for r in mine if r["touchdown_speed"] is None]
        ax_speed.scatter([r["approach_speed"] for r in touched],
                         [1e3 * r["touchdown_speed"] for r in touched],
                         s=14, marker=marker,
                         label=f"{kind} ({len(touched)}/{len(mine)})")
        ax_gap.scatter([r["approach_speed"] for r in stopped],
                       [1e3 * r["zeta_min"] for r in stopped], s=14,
                       marker=marker, label=kind)
    ax_speed.axhline(1e3 * SAFE_FACTOR * abs(V_THS), color="k", ls="--",
                     lw=1, label="3·|v_ths| (safe)")
    ax_speed.set_xlabel("approach speed (m/s)")
    ax_speed.set_ylabel("touch-down speed at ζ = 1 mm (mm/s)")
    ax_speed.set_title("scene trials: touch-downs (touched/trials)")
    ax_speed.legend(fontsize=7)
    ax_gap.axhline(5.0, color="k", ls="--", lw=1, label="5 mm (safe)")
    ax_gap.set_xlabel("approach speed (m/s)")
    ax_gap.set_ylabel("closest gap (mm)")
    ax_gap.set_title("scene trials that stopped short")
    ax_gap.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)


def plot_push(rows, path):
    """Touch-down speed versus the operator's constant push."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for method, color in (("state_dependent_paper", "tab:blue"),
                          ("state_dependent", "tab:green"),
                          ("constant", "tab:orange"), ("free", "tab:red")):
        touched = [r for r in rows if r["method"] == method
                   and r["reachable"] and r["touchdown_speed"] is not None]
        ax.scatter([r["trial"]["push"] for r in touched],
                   [r["touchdown_speed"] for r in touched], s=8, c=color,
                   label=method, alpha=0.6)
    ax.axhline(SAFE_FACTOR * abs(V_THS), color="k", ls="--", lw=1,
               label="3·|v_ths|")
    ax.set_yscale("log")
    ax.set_xlabel("constant operator push toward the surface (N)")
    ax.set_ylabel("touch-down speed (m/s)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def configure_parser(parser: argparse.ArgumentParser):
    parser.add_argument("--out", default="out/safety", help="output folder")
    parser.add_argument("--n", type=int, default=1000,
                        help="number of trials (each run with the "
                             "state-dependent law and both baselines)")
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    runner.add_arguments(parser)
    parser.add_argument("--meshcat", action="store_true",
                        help="show the trials live in Meshcat (one process)")
    parser.add_argument("--scenes", type=int, default=SCENE_TRIALS,
                        help="scene trials besides the planes (spheres, "
                             "cylinders, box edges, corners, moving "
                             "plates; the default law only)")
    parser.add_argument("--push", type=float, default=0.0,
                        help="largest constant operator push toward the "
                             "surface, N (0: no operator force)")


def describe_row(row) -> str:
    """One line about a finished trial (a row, or a failed trial's
    record), for the progress line."""
    if "error" in row:
        return f"trial {row['key']} failed: {row['error']}"
    head = (f"scene trial {row['trial']['index']} ({row['trial']['kind']})"
            if row.get("scene") else
            f"trial {row['trial']['index']} {row['method']}")
    if not row["reachable"]:
        return f"{head}: start out of reach"
    if row["touchdown_speed"] is not None:
        return f"{head}: touch-down {1e3 * row['touchdown_speed']:.1f} mm/s"
    return f"{head}: stopped {1e3 * row['zeta_min']:.1f} mm short"


def run(args) -> int:
    check_arguments(args.n, args.jobs, args.push,
                    names=("--n", "--jobs", "--push", "--scenes"),
                    scenes=args.scenes)
    runner.check_args(args)
    progress = runner.progress_printer(describe_row, every=5.0)
    meshcat = runner.meshcat_if_asked(args)
    with runner.flag_errors():
        summary = run_safety(args.out, n=args.n, seed=args.seed,
                             push_max=args.push, scenes=args.scenes,
                             progress=progress,
                             meshcat=meshcat,
                             **runner.run_options(args, meshcat))
    for law in OURS:
        for profile, row in summary[law].items():
            print(f"{law} {profile}: safe {row['safe_fraction']} of "
                  f"{row['within_limits']} trials within the limits; "
                  f"{row['torque_limited']} effort-, {row['rate_limited']} "
                  f"rate-, {row['joint_limited']} joint-limited")
    for law in ("free", "constant"):
        print(f"{law}: safe {summary[law]['all']['safe_fraction']}")
    if args.scenes:
        row = summary["scene"]["all"]
        print(f"scene trials (default law): safe {row['safe_fraction']} of "
              f"{row['within_limits']} within the limits; "
              f"{row['trials'] - row['within_limits']} limited")
    if summary["failed"]:
        print(f"{summary['failed']} trial run(s) failed (listed in "
              "summary.json)")
    print(f"wrote {args.out}/summary.json, trials.json, trials.jsonl, "
          f"touchdown.png{', scenes.png' if args.scenes else ''}")
    return 0

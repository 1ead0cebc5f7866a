"""Surfaces from the scene (beyond the paper: its future work): approaches
with the default law to curved surfaces, to two surfaces at once and to a
moving one, their geometry read from SceneGraph (``teach.SceneSurface``).

As in Experiment A, the TCP starts above its touch-down point with the tool
pointing straight down, moving straight down at v0 (``START_DISTANCE``
from the touch-down point), with no operator force, and the law takes
over; x, y are held with 1000 N/m and the orientation with 50 N·m/rad
(``HOLDS``), z is free. The law is the default one (state-dependent
damping, h5, constrained inertia, hold reaction, normal decoupling;
p_ths = 0.15 m, v_ths = −2 mm/s, the FR3's torque-rate limit 1000 N·m/s).
Cases (world frame, m; the FR3 base at the origin):

* ``pipe_flank`` at 30°, 45° and 60° from the pipe's top line (the wiping
  task's pipe, radius 0.05 m, axis along y at (0.5, 0, 0.2)), on the side
  facing the robot: the normal at the touch-down point is that far off the
  approach. With the scene law (the pipe's cylinder marked) and with the
  paper's tangent plane at the top (``teach.pipe_surface``), which is
  wrong off the top line;
* ``sphere``: radius 0.06 m at (0.5, 0, 0.12), 3 cm off its centre line
  (the normal turns by 25° on the way);
* ``box_edge``: the top edge of a 0.1 × 0.3 × 0.1 m box, 5 mm outside it
  (the nearest point is the edge; the normal turns to 30° off);
* ``corner``: a 90° corner of two walls (a V along y, apex at
  (0.5, 0, 0.1)) along their bisector: the tip touches both at once;
* ``groove``: the same with 60° between the walls;
* ``moving_plate``: a plate rising toward the tool at 0.1 and 0.2 m/s (a
  prismatic joint, prescribed s(t): constant speed over PLATE_TRAVEL, then
  a smooth stop). The TCP has to retreat with the plate while the law
  brakes the relative approach; to keep that within the arm's reach these
  cases use p_ths = PLATE_P_THS, and the slower approaches reach the plate
  after it has stopped (each run records the plate's speed at its end).

Touch-down and stop are measured on the *true* geometry, by the closed
forms below (not by the controller's own ζ, which for the tangent plane is
the plane's): a run ends when the true gap ζ first reaches 1 mm (the
touch-down; its speed is the relative normal speed |nᵀ(v_TCP − v_S)|
there), when the TCP stops approaching after entering the region (ζ̇ ≥ 0
for 20 ms on every surface within p_ths, or slower than 0.1 mm/s for
200 ms: the stop, with its gap), or after the horizon (timed out, with the
smallest gap). Bar: with the scene law every run touches down at
≤ 3·|v_ths| or stops within 5 mm.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import pathlib
import time

import numpy as np

from kinteach_drake.experiments import free_motion, runner
from kinteach_drake.fileio import ensure_output_dir, save_figure, write_json

APPROACH_SPEEDS = (0.1, 0.4, 0.8)  # m/s
MAX_APPROACH_SPEED = 1.5  # m/s, the fastest approach a case takes
SCENE_P_THS = 0.15  # m
PLATE_P_THS = 0.1  # m, the moving-plate cases (see the module docstring)
SCENE_V_THS = -0.002  # m/s
TOUCH_GAP = 1e-3  # m
SAFE_SPEED_FACTOR = 3.0
STOP_GAP = 5e-3  # m
STOP_RUN = 20  # 20 ms of ζ̇ ≥ 0 at 1 kHz: the approach has ended
REST_SPEED, REST_SAMPLES = 1e-4, 200  # or 200 ms slower than 0.1 mm/s
START_DISTANCE = 0.2  # m from the touch-down point (0.15 for the plates)
PLATE_TRAVEL = 0.35  # m
PLATE_SPEEDS = (0.1, 0.2)  # m/s toward the tool
CASE_MAX_TIME = 25.0  # s simulated (static cases)
DOWN = (0.0, 0.0, -1.0)
# Experiment A's holds: the lateral world axes x, y (N/m) and the
# orientation (N·m/rad), so that every approach (straight down) is 1-D.
HOLDS = dict(translational_stiffness=(1000.0, 1000.0, 0.0),
             rotational_stiffness=50.0)
CASE_KINDS = ("pipe_flank", "sphere", "box_edge", "corner", "groove",
         "moving_plate")
CASE_LAWS = ("scene", "tangent_plane")


# -- closed forms of the signed distance (the measurement's truth) --------


def sphere_distance(p, center, radius):
    """(φ (N,), ∇φ (N, 3)): signed distance (m) of the points ``p`` (N, 3)
    to a sphere and its unit gradient (world frame)."""
    r = np.atleast_2d(p) - np.asarray(center, dtype=float)
    norm = np.linalg.norm(r, axis=1)
    return norm - radius, r / np.maximum(norm, 1e-300)[:, None]


def box_distance(p, R_WB, center, half):
    """(φ, ∇φ) of the points ``p`` (N, 3) to a box with half edge lengths
    ``half`` (3), centred at ``center`` with axes R_WB (3×3): outside, the
    distance to the nearest point of the box; inside, minus the distance to
    the nearest face."""
    R = np.asarray(R_WB, dtype=float)
    q = (np.atleast_2d(p) - np.asarray(center, dtype=float)) @ R
    half = np.asarray(half, dtype=float)
    excess = np.abs(q) - half
    outside = np.maximum(excess, 0.0)
    d_out = np.linalg.norm(outside, axis=1)
    grad = np.sign(q) * outside / np.maximum(d_out, 1e-300)[:, None]
    inside = d_out == 0.0
    if np.any(inside):
        face = np.argmax(excess[inside], axis=1)
        g = np.zeros((int(np.sum(inside)), 3))
        g[np.arange(face.size), face] = np.sign(q[inside, face])
        grad[inside] = g
    d = np.where(inside, np.max(excess, axis=1), d_out)
    return d, grad @ R.T


def cylinder_distance(p, center, axis, radius, length):
    """(φ, ∇φ) of the points ``p`` (N, 3) to a solid cylinder of ``radius``
    and ``length`` (m) centred at ``center`` along the unit ``axis``."""
    axis = np.asarray(axis, dtype=float)
    r = np.atleast_2d(p) - np.asarray(center, dtype=float)
    h = r @ axis
    radial = r - h[:, None] * axis
    rho = np.linalg.norm(radial, axis=1)
    e_r = radial / np.maximum(rho, 1e-300)[:, None]
    a, b = rho - radius, np.abs(h) - 0.5 * length
    e_h = np.sign(h)[:, None] * axis
    outside_a, outside_b = np.maximum(a, 0.0), np.maximum(b, 0.0)
    d_out = np.hypot(outside_a, outside_b)
    grad = (outside_a[:, None] * e_r + outside_b[:, None] * e_h) / \
        np.maximum(d_out, 1e-300)[:, None]
    inside = d_out == 0.0
    grad[inside] = np.where((a >= b)[inside, None], e_r[inside],
                            e_h[inside])
    return np.where(inside, np.maximum(a, b), d_out), grad


def half_space_distance(p, normal, point):
    """(φ, ∇φ) of the points ``p`` (N, 3) to the half space below the plane
    through ``point`` with unit ``normal`` (pointing out of it)."""
    n = np.asarray(normal, dtype=float)
    d = (np.atleast_2d(p) - np.asarray(point, dtype=float)) @ n
    return d, np.tile(n, (d.size, 1))


# -- the cases --------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Case:
    """One approach (SI units, world frame).

    ``scene`` holds the ``robot.SceneObject``s (besides ``environment``),
    ``marked`` the model instances the scene law marks; ``target`` is the
    TCP position at touch-down (at t = 0 for the plate), ``direction`` the
    unit approach direction, ``start_distance`` how far before the target
    the run starts, ``tool_axis`` the tool's direction there (its z axis).
    ``recipe`` (factory name, arguments) rebuilds the case in a worker
    process (Drake's shapes and trajectories do not pickle).
    ``truth`` lists the closed forms of the real geometry:
    ("sphere", center, radius), ("box", R_WB rows, center, half),
    ("cylinder", center, axis, radius, length), each optionally followed by
    the name of the moving object whose joint position shifts it along its
    axis.
    """

    name: str
    kind: str
    law: str
    environment: str | None
    scene: tuple
    marked: tuple
    target: tuple
    direction: tuple
    start_distance: float
    truth: tuple
    p_ths: float = SCENE_P_THS
    surface_speed: float = 0.0
    max_time: float = CASE_MAX_TIME
    tool_axis: tuple = (0.0, 0.0, -1.0)
    recipe: tuple = ()


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def pipe_flank_case(angle_deg: float, law: str = "scene") -> Case:
    """The pipe approached straight down onto its flank ``angle_deg`` from
    the top line, on the side facing the robot (−x): the surface normal at
    the touch-down point is ``angle_deg`` off the approach."""
    from kinteach_drake.robot import PIPE_AXIS_POINT, PIPE_RADIUS, \
        TOOL_TIP_RADIUS

    if law not in CASE_LAWS:
        raise ValueError(f"law: must be one of {CASE_LAWS}, got {law!r}")
    theta = math.radians(angle_deg)
    n = np.array([-math.sin(theta), 0.0, math.cos(theta)])
    target = PIPE_AXIS_POINT + (PIPE_RADIUS + TOOL_TIP_RADIUS) * n
    label = "scene law" if law == "scene" else "tangent plane at the top"
    return Case(f"pipe flank {angle_deg:g}°, {label}", "pipe_flank", law,
                "pipe", (), ("pipe",), tuple(target), DOWN, START_DISTANCE,
                (("cylinder", tuple(PIPE_AXIS_POINT), (0.0, 1.0, 0.0),
                  PIPE_RADIUS, 0.6),),
                recipe=("pipe_flank_case", (float(angle_deg), law)))


def sphere_case(center=(0.5, 0.0, 0.12), radius=0.06, offset=0.03) -> Case:
    """A sphere approached straight down along a line ``offset`` (m, −x)
    off its centre."""
    from kinteach_drake.robot import TOOL_TIP_RADIUS, sphere_object

    c = np.asarray(center, dtype=float)
    reach = radius + TOOL_TIP_RADIUS
    target = c + [-offset, 0.0, math.sqrt(reach ** 2 - offset ** 2)]
    return Case("sphere", "sphere", "scene", None,
                (sphere_object("ball", c, radius),), ("ball",),
                tuple(target), DOWN, START_DISTANCE,
                (("sphere", tuple(c), radius),),
                recipe=("sphere_case", (tuple(map(float, c)), float(radius),
                                        float(offset))))


def box_edge_case(center=(0.55, 0.0, 0.1), size=(0.1, 0.3, 0.1),
                  offset: float = 0.005) -> Case:
    """The top edge of a box facing the robot, approached straight down
    ``offset`` (m) outside it: the nearest point is the edge, and the
    normal turns from vertical to 30° off it on the way."""
    from kinteach_drake.robot import TOOL_TIP_RADIUS, box_object

    c, half = np.asarray(center, dtype=float), 0.5 * np.asarray(size)
    edge = c + [-half[0], 0.0, half[2]]
    target = edge + [-offset, 0.0,
                     math.sqrt(TOOL_TIP_RADIUS ** 2 - offset ** 2)]
    return Case("box edge", "box_edge", "scene", None,
                (box_object("crate", c, size),), ("crate",), tuple(target),
                DOWN, START_DISTANCE,
                (("box", tuple(map(tuple, np.eye(3))), tuple(c),
                  tuple(half)),),
                recipe=("box_edge_case", (tuple(map(float, c)),
                                          tuple(map(float, size)),
                                          float(offset))))


def _wedge_truth(obj):
    """The wedge's walls as closed-form boxes (from its geometries)."""
    out = []
    for shape, X_BG in obj.geometries:
        X_WG = obj.X_WB.multiply(X_BG)
        out.append(("box", tuple(map(tuple, X_WG.rotation().matrix())),
                    tuple(X_WG.translation()),
                    (0.5 * shape.width(), 0.5 * shape.depth(),
                     0.5 * shape.height())))
    return tuple(out)


def wedge_case(angle_deg: float, apex=(0.5, 0.0, 0.1)) -> Case:
    """Two walls meeting along a line along y through ``apex`` at
    ``angle_deg`` from each other, opening upward (0.12 m deep, 0.4 m
    long): a corner (90°) or a groove (60°), approached straight down
    along their bisector; the tip touches both walls at once."""
    from kinteach_drake.robot import TOOL_TIP_RADIUS, wedge_object

    half = math.radians(angle_deg) / 2
    obj = wedge_object("wedge", apex, [0.0, 1.0, 0.0], [0.0, 0.0, 1.0],
                       2 * half, length=0.12, height=0.4)
    # Touching both faces: TOOL_TIP_RADIUS from each, on the bisector.
    target = np.asarray(apex) + [0.0, 0.0, TOOL_TIP_RADIUS / math.sin(half)]
    kind = "corner" if angle_deg == 90.0 else "groove"
    return Case(f"{kind} {angle_deg:g}°", kind, "scene", None, (obj,),
                ("wedge",), tuple(target), DOWN, START_DISTANCE,
                _wedge_truth(obj),
                recipe=("wedge_case", (float(angle_deg),
                                       tuple(map(float, apex)))))


def plate_motion(speed: float, travel: float = PLATE_TRAVEL):
    """s(t) (m) of the moving plate: ``speed`` (m/s) from t = 0 over
    ``travel`` (m), then a smooth (cubic) stop within 0.3 s; a pydrake
    PiecewisePolynomial."""
    from pydrake.trajectories import PiecewisePolynomial

    t1 = travel / speed
    stop = 0.3
    # Cubic Hermite pieces: constant speed, then speed → 0 over ``stop``.
    times = [0.0, t1, t1 + stop, t1 + stop + 1.0]
    s_end = travel + 0.5 * speed * stop
    samples = np.array([[0.0, travel, s_end, s_end]])
    rates = np.array([[speed, speed, 0.0, 0.0]])
    return PiecewisePolynomial.CubicHermite(times, samples, rates)


def moving_plate_case(speed: float, center=(0.45, 0.0, 0.05)) -> Case:
    """A 0.3 × 0.3 m plate whose top face (at ``center`` at t = 0) moves up
    toward the tool at ``speed`` (m/s), approached straight down."""
    from kinteach_drake.robot import TOOL_TIP_RADIUS, moving_plate_object

    c = np.asarray(center, dtype=float)
    obj = moving_plate_object("plate", c, [0.0, 0.0, 1.0], (0.3, 0.3),
                              plate_motion(speed), thickness=0.02)
    return Case(f"plate moving at {speed:g} m/s", "moving_plate", "scene",
                None, (obj,), ("plate",),
                tuple(c + [0.0, 0.0, TOOL_TIP_RADIUS]), DOWN,
                PLATE_P_THS + 0.05, (("box", tuple(map(tuple, np.eye(3))),
                       tuple(c - [0.0, 0.0, 0.01]), (0.15, 0.15, 0.01),
                       "plate"),),
                p_ths=PLATE_P_THS, surface_speed=speed, max_time=10.0,
                recipe=("moving_plate_case", (float(speed),
                                              tuple(map(float, c)))))


def experiment_cases() -> tuple[Case, ...]:
    """The cases of ``kinteach experiment surfaces``, in order."""
    cases = [pipe_flank_case(a, law) for a in (30.0, 45.0, 60.0)
             for law in CASE_LAWS]
    cases += [sphere_case(), box_edge_case(), wedge_case(90.0),
              wedge_case(60.0)]
    cases += [moving_plate_case(v) for v in PLATE_SPEEDS]
    return tuple(cases)


def draw_case(kind: str, rng: np.random.Generator) -> Case:
    """A seeded variant of a scene case for campaigns: ``kind`` one of
    "sphere", "cylinder", "box_edge", "corner", "groove", "moving_plate";
    sizes, positions, angles and plate speed drawn from ``rng`` within the
    FR3's reach (tool pointing down). The approach is the case's; a
    campaign adds its own off-normal angle and speed."""
    if kind == "sphere":
        return sphere_case(center=(rng.uniform(0.42, 0.55),
                                   rng.uniform(-0.15, 0.15),
                                   rng.uniform(0.08, 0.16)),
                           radius=rng.uniform(0.03, 0.1),
                           offset=rng.uniform(0.0, 0.025))
    if kind == "cylinder":
        return pipe_flank_case(rng.uniform(0.0, 60.0))
    if kind == "box_edge":
        return box_edge_case(center=(rng.uniform(0.5, 0.6),
                                     rng.uniform(-0.15, 0.15),
                                     rng.uniform(0.05, 0.12)),
                             size=(rng.uniform(0.06, 0.2), 0.3,
                                   rng.uniform(0.06, 0.12)))
    if kind in ("corner", "groove"):
        return wedge_case(90.0 if kind == "corner" else
                          rng.uniform(45.0, 120.0),
                          apex=(rng.uniform(0.42, 0.55),
                                rng.uniform(-0.15, 0.15),
                                rng.uniform(0.06, 0.12)))
    if kind == "moving_plate":
        return moving_plate_case(rng.uniform(0.05, 0.2),
                                 center=(rng.uniform(0.4, 0.5),
                                         rng.uniform(-0.1, 0.1),
                                         rng.uniform(0.03, 0.08)))
    raise ValueError(
        "kind: must be one of sphere, cylinder, box_edge, corner, groove, "
        f"moving_plate; got {kind!r}")


def case_params(case: Case, **overrides):
    """The law's ImpactAwareParams for ``case``: the teaching default, with
    the marked scene geometries (scene law) or the pipe's tangent plane."""
    from kinteach_drake.teach import (ImpactAwareParams, SceneSurface,
                                      pipe_surface)

    surfaces = (tuple(SceneSurface(name) for name in case.marked)
                if case.law == "scene" else (pipe_surface(),))
    from kinteach_drake.robot import FR3_TORQUE_RATE_LIMIT

    values = dict(surfaces=surfaces, p_ths=case.p_ths, v_ths=SCENE_V_THS,
                  profile="h5", torque_rate_limit=FR3_TORQUE_RATE_LIMIT,
                  **HOLDS)
    values.update(overrides)
    return ImpactAwareParams(**values)


def true_gaps(case: Case, p, v, scene_q=None, scene_v=None):
    """(ζ (N, m), ζ̇ (N, m), n (N, m, 3)) on the real geometry for TCP
    positions ``p`` and velocities ``v`` (N, 3, world), one column per
    closed form of ``case.truth``: the distance minus the tip radius, the
    relative normal speed nᵀ(v − v_S) and the gradient n.
    ``scene_q``/``scene_v`` (N,) are the moving object's joint position and
    rate (m, m/s)."""
    from kinteach_drake.robot import TOOL_TIP_RADIUS

    p, v = np.atleast_2d(p), np.atleast_2d(v)
    zetas, rates, normals = [], [], []
    for entry in case.truth:
        kind, args, moving = entry[0], entry[1:], None
        if isinstance(args[-1], str):
            args, moving = args[:-1], args[-1]
        shift = np.zeros((len(p), 3))
        velocity = np.zeros((len(p), 3))
        if moving is not None:
            axis = next(o.axis for o in case.scene if o.name == moving)
            shift = np.outer(scene_q, axis)
            velocity = np.outer(scene_v, axis)
        q = p - shift
        if kind == "sphere":
            d, g = sphere_distance(q, *args)
        elif kind == "box":
            d, g = box_distance(q, *args)
        else:
            d, g = cylinder_distance(q, *args)
        zetas.append(d - TOOL_TIP_RADIUS)
        rates.append(np.sum(g * (v - velocity), axis=1))
        normals.append(g)
    return (np.column_stack(zetas), np.column_stack(rates),
            np.stack(normals, axis=1))


def outcome_of(zetas, rates, p_ths):
    """("touchdown", index, speed) when a surface's gap first reaches TOUCH_GAP
    (speed = its −ζ̇ there); ("stop", index, gap) when, before that and
    after the entry into the region, no surface within p_ths is approached
    (ζ̇ ≥ 0 for STOP_RUN samples) or the TCP is at rest; else
    ("timed out", None, smallest gap). ``zetas``, ``rates``: (N, m)."""
    gap = np.min(zetas, axis=1)
    hit = np.flatnonzero(gap <= TOUCH_GAP)
    # From the entry into the region on: ζ̇ ≥ 0 on every surface within it.
    # Or at rest: |ζ̇| < REST_SPEED on each for REST_SAMPLES samples (as the
    # safety campaign: a creep this slow has ended the approach).
    inside = np.flatnonzero(gap <= p_ths)
    stop = None
    if inside.size:
        entry = int(inside[0])
        near = zetas[entry:] <= p_ths
        approaching = np.any((rates[entry:] < 0.0) & near, axis=1)
        moving = np.any((np.abs(rates[entry:]) >= REST_SPEED) & near,
                        axis=1)
        found = [k for k in (first_stop(np.where(approaching, -1.0, 1.0)),
                             first_stop(np.where(moving, -1.0, 1.0),
                                        REST_SAMPLES)) if k is not None]
        stop = entry + min(found) if found else None
    if hit.size and (stop is None or hit[0] <= stop):
        k = int(hit[0])
        j = int(np.argmin(zetas[k]))
        return "touchdown", k, float(-rates[k, j])
    if stop is not None:
        return "stop", stop, float(gap[stop])
    return "timed out", None, float(np.min(gap))


def first_stop(zeta_dot, samples: int = STOP_RUN):
    """Index of the first sample from which ζ̇ ≥ 0 for ``samples`` samples
    (the TCP stopped approaching), or None."""
    away = np.asarray(zeta_dot) >= 0.0
    if away.size < samples:
        return None
    run = np.convolve(away, np.ones(samples, dtype=int), "valid")
    full = np.flatnonzero(run == samples)
    return int(full[0]) if full.size else None


def _scene_series(case: Case, teaching, logs):
    """The moving object's joint position and rate over the log (or
    None)."""
    moving = [o for o in case.scene if o.axis is not None]
    if not moving:
        return None, None
    joint = teaching.plant.GetJointByName(f"{moving[0].name}_slide")
    x = logs["plant_state"][1]
    nq = teaching.plant.num_positions()
    return x[:, joint.position_start()], x[:, nq + joint.velocity_start()]


def tool_rotation(axis):
    """R_WT of the tool pointing along the unit ``axis``: the straight-down
    orientation (x along world x) turned by the smallest rotation that
    takes −z to ``axis``."""
    from pydrake.math import RotationMatrix

    down = np.array([0.0, 0.0, -1.0])
    axis = _unit(axis)
    k = np.cross(down, axis)
    s, c = np.linalg.norm(k), float(down @ axis)
    R_default = np.diag([1.0, -1.0, -1.0])
    if s < 1e-12:
        # Straight down, or straight up (turned by π about world x).
        return RotationMatrix(R_default if c > 0 else np.eye(3))
    K = np.cross(np.eye(3), k / s)
    R = np.eye(3) + s * K + (1 - c) * K @ K  # Rodrigues
    return RotationMatrix(R @ R_default)


def initial_state(case: Case, v0: float):
    """(q (rad), q̇ (rad/s)): the TCP ``case.start_distance`` before the
    target with the tool along ``case.tool_axis``, moving at ``v0`` (m/s)
    along the approach direction."""
    from kinteach_drake import robot

    arm = robot.SharedFr3Plant()
    direction = np.asarray(case.direction)
    start = np.asarray(case.target) - case.start_distance * direction
    q0 = robot.solve_tcp_pose(arm, start, tool_rotation(case.tool_axis))
    return q0, robot.joint_velocity_for_tcp_velocity(arm, q0,
                                                     v0 * direction)


def simulate_case(case: Case, v0: float, *, meshcat=None, **overrides
                  ) -> dict:
    """One run of ``case`` from approach speed ``v0`` (m/s); returns its
    metrics (on the true geometry) and thinned time series. ``overrides``
    change the law's parameters (``case_params``)."""
    from pydrake.systems.analysis import Simulator

    from kinteach_drake import teach
    from kinteach_drake.robot import GetFr3Limits

    teaching = teach.MakeTeachingDiagram(
        params=case_params(case, **overrides), environment=case.environment,
        scene=case.scene, meshcat=meshcat)
    q0, v_joint = initial_state(case, v0)
    simulator = Simulator(teaching.diagram)
    context = simulator.get_mutable_context()
    teaching.SetInitialState(context, q0, v_joint)
    simulator.Initialize()
    if meshcat is not None:
        teaching.visualizer.StartRecording()
    wall = time.perf_counter()
    outcome, index = "timed out", None
    while context.get_time() < case.max_time - 1e-9:
        simulator.AdvanceTo(min(case.max_time, context.get_time() + 0.25))
        logs = teaching.logs(context)
        outcome, index, value = outcome_of(
            *_truth_of(case, teaching, logs)[:2], case.p_ths)
        if index is not None:
            break
    wall = time.perf_counter() - wall
    if meshcat is not None:
        teaching.visualizer.PublishRecording()
    logs = teaching.logs(context)
    zetas, rates, _, t, v_surface = _truth_of(case, teaching, logs)
    outcome, index, value = outcome_of(zetas, rates, case.p_ths)
    zeta = np.min(zetas, axis=1)
    nearest = np.argmin(zetas, axis=1)
    zeta_dot = rates[np.arange(len(zeta)), nearest]
    end = (index if index is not None else len(zeta) - 1) + 1
    tau_t, tau = logs["torque"]
    limits = GetFr3Limits()
    q_log = logs["state"][1][:end, :7]
    margin = float(np.min(np.minimum(q_log - limits.position_lower,
                                     limits.position_upper - q_log)))
    metrics = {
        "case": case.name, "kind": case.kind, "law": case.law, "v0": v0,
        "p_ths": case.p_ths, "outcome": outcome,
        "touchdown_speed": value if outcome == "touchdown" else None,
        "stop_gap": value if outcome == "stop" else None,
        "gap_min": float(np.min(zeta[:end])),
        "time": float(t[end - 1]),
        "surface_speed_at_end": (float(v_surface[end - 1])
                                 if v_surface is not None else 0.0),
        "controller_zeta_at_end": float(logs["zeta"][1][end - 1]),
        "peak_torque_rate": float(np.max(np.abs(np.diff(tau[:end], axis=0)))
                                  / float(np.min(np.diff(tau_t)))),
        "peak_torque_ratio": float(np.max(np.abs(tau[:end]) / limits.effort)),
        "saturated": bool(np.any(logs["saturated"][1][:end] > 0)),
        "joint_limit_margin": margin,
        "wall_time_s": wall, "simulated_s": float(context.get_time()),
    }
    metrics["safe"] = (
        (outcome == "touchdown"
         and metrics["touchdown_speed"]
         <= SAFE_SPEED_FACTOR * abs(SCENE_V_THS))
        or (outcome == "stop" and metrics["stop_gap"] <= STOP_GAP))
    step = 10
    series = {"t": t[:end:step], "zeta": zeta[:end:step],
              "zeta_dot": zeta_dot[:end:step],
              "f_imp": logs["f_imp"][1][:end:step]}
    return {"metrics": metrics, "series": series}


def _truth_of(case, teaching, logs):
    """(ζ (N, m), ζ̇ (N, m), n (N, m, 3), t, surface speed along its axis
    or None) on the true geometry over the logs."""
    t, tcp = logs["tcp_state"]
    scene_q, scene_v = _scene_series(case, teaching, logs)
    zetas, rates, normals = true_gaps(case, tcp[:, :3], tcp[:, 3:6],
                                      scene_q, scene_v)
    return zetas, rates, normals, t, scene_v


def rebuild(recipe) -> Case:
    """The case made by ``recipe`` (``Case.recipe``)."""
    name, args = recipe
    if name not in _FACTORIES:
        raise ValueError(f"recipe: unknown case factory {name!r}")
    return globals()[name](*args)


_FACTORIES = ("pipe_flank_case", "sphere_case", "box_edge_case",
              "wedge_case", "moving_plate_case")


def surface_trial(case, v0: float, meshcat=None) -> dict:
    """One run (the runner's task): ``case`` a Case or its recipe (in
    another process), at approach speed ``v0`` (m/s); returns
    {"metrics", "series"} of :func:`simulate_case`. Each run builds its
    own diagram: the geometry is the case's."""
    if not isinstance(case, Case):
        case = rebuild(case)
    return simulate_case(case, v0, meshcat=meshcat)


def check_arguments(v0s, jobs, names=("v0", "jobs")) -> tuple:
    """The approach speeds (m/s) as a tuple; ValueError naming the argument
    for speeds outside (0, MAX_APPROACH_SPEED] m/s or a bad number of
    processes (``free_motion.check_arguments``)."""
    return free_motion.check_arguments(v0s, jobs, names,
                                       max_speed=MAX_APPROACH_SPEED)


def surface_tasks(cases, v0s, *, meshcat=None) -> list:
    """The runner's tasks: every case at every approach speed (case-major).
    A case travels as its recipe (Drake's shapes do not pickle); one
    without a recipe runs in this process only."""
    function = (surface_trial if meshcat is None
                else functools.partial(surface_trial, meshcat=meshcat))
    return [runner.Task(key=f"{i}/{case.name}/{v0:g}", function=function,
                        args=(case.recipe or case, v0),
                        params={"case": case.name, "recipe": case.recipe,
                                "v0": v0})
            for i, case in enumerate(cases) for v0 in v0s]


def run_surfaces(out_dir, *, v0s=APPROACH_SPEEDS, cases=None, jobs: int = 1,
                 progress=None, meshcat=None, executor: str = "local",
                 scheduler: str | None = None, resume: bool = False) -> dict:
    """Runs every case at every approach speed and writes ``summary.json``
    and ``surfaces.png`` to ``out_dir`` (every finished run is streamed to
    ``trials.jsonl``; ``resume``: continue from it); returns the summary.
    ``executor``, ``jobs``, ``scheduler``: where the runs go
    (``runner.Runner``); the results do not depend on it.
    ``progress(done, total, row)`` after each run (``row``: its metrics,
    or a failed run's record)."""
    v0s = check_arguments(v0s, jobs)
    cases = experiment_cases() if cases is None else tuple(cases)
    remote = executor != "local" or jobs > 1
    if remote and not all(case.recipe for case in cases):
        raise ValueError("jobs: cases without a recipe run in one process; "
                         "use jobs=1 and the local executor")
    started = time.perf_counter()

    def report(done, total, row):
        progress(done, total, row.get("metrics", row))

    outcomes = runner.run_experiment(
        out_dir, lambda: surface_tasks(cases, v0s, meshcat=meshcat),
        experiment="surfaces",
        campaign={"v0s": list(v0s), "cases": [c.name for c in cases]},
        executor=executor, jobs=jobs, scheduler=scheduler, resume=resume,
        progress=report if progress else None,
        in_process=meshcat is not None)
    out_dir = ensure_output_dir(out_dir)
    from kinteach_drake.robot import FR3_TORQUE_RATE_LIMIT

    work = [(case, v0) for case in cases for v0 in v0s]
    done = [(job, o.result) for job, o in zip(work, outcomes) if o.ok]
    runs = [result["metrics"] for _, result in done]
    scene_runs = [r for r in runs if r["law"] == "scene"]
    failed = runner.failure_rows(outcomes)
    summary = {
        "setup": {"p_ths": SCENE_P_THS, "plate_p_ths": PLATE_P_THS,
                  "v_ths": SCENE_V_THS, "profile": "h5",
                  "touch_distance": TOUCH_GAP,
                  "safe_touchdown_speed": SAFE_SPEED_FACTOR * abs(SCENE_V_THS),
                  "stop_gap": STOP_GAP, "v0s": list(v0s),
                  "torque_rate_limit": FR3_TORQUE_RATE_LIMIT,
                  "plate_travel": PLATE_TRAVEL},
        "runs": runs,
        "bar": {"scene_law_runs": len(scene_runs),
                "scene_law_safe": sum(r["safe"] for r in scene_runs),
                "met": not failed and all(r["safe"] for r in scene_runs)},
        "failed": len(failed), "failures": failed,
        "wall_time_s": time.perf_counter() - started,
    }
    write_json(out_dir / "summary.json", summary)
    figure_v0 = min(v0s, key=lambda v: abs(v - 0.4))
    curves = {case.name: {k: np.asarray(v) for k, v in
                          result["series"].items()}
              for (case, v0), result in done if v0 == figure_v0}
    plot_surfaces(runs, curves, figure_v0, out_dir / "surfaces.png")
    return summary


def plot_surfaces(runs, curves, v0, path):
    """(a) the true gap over time of every case at ``v0``; (b) the
    touch-down speed of every run that touched down, (c) the gap of every
    run that stopped short or timed out, against the bar."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_gap, ax_speed, ax_stop) = plt.subplots(
        1, 3, figsize=(15, 5.5), gridspec_kw={"width_ratios": [1.3, 1, 1]})
    for name, series in curves.items():
        style = "--" if "tangent" in name else "-"
        ax_gap.plot(series["t"], np.maximum(1000 * series["zeta"], 0.3),
                    style, lw=1.1, label=name)
    ax_gap.axhline(1000 * TOUCH_GAP, color="0.4", lw=0.8, ls=":")
    ax_gap.set_yscale("log")
    ax_gap.set_xlabel("t (s)")
    ax_gap.set_ylabel("true gap ζ (mm)")
    ax_gap.set_title(f"(a) approaches at v0 = {v0:g} m/s")
    ax_gap.legend(fontsize=6.5)
    names = list(dict.fromkeys(r["case"] for r in runs))
    markers = {v: m for v, m in zip(sorted({r["v0"] for r in runs}),
                                    "o^sDv")}
    for run in runs:
        y = names.index(run["case"])
        color = "tab:green" if run["safe"] else "tab:red"
        marker = markers[run["v0"]]
        if run["outcome"] == "touchdown":
            ax_speed.plot(1000 * run["touchdown_speed"], y, marker,
                          color=color)
        else:
            gap = run["stop_gap"] if run["outcome"] == "stop" \
                else run["gap_min"]
            ax_stop.plot(1000 * gap, y, marker, color=color,
                         mfc="none" if run["outcome"] != "stop" else color)
    for ax in (ax_speed, ax_stop):
        ax.set_yticks(np.arange(len(names)), names if ax is ax_speed
                      else [""] * len(names), fontsize=7)
        ax.set_ylim(len(names) - 0.5, -0.5)
        ax.grid(axis="y", lw=0.3)
    ax_speed.axvline(1000 * SAFE_SPEED_FACTOR * abs(SCENE_V_THS), color="k",
                     ls="--", lw=0.8)
    ax_speed.set_xlim(0, 8)
    ax_speed.set_xlabel("touch-down speed at ζ = 1 mm (mm/s)")
    ax_speed.set_title("(b) touch-downs")
    ax_stop.axvline(1000 * STOP_GAP, color="k", ls="--", lw=0.8)
    ax_stop.set_xlabel("stop gap (filled), closest gap when timed out "
                       "(open), mm")
    ax_stop.set_title("(c) stops; green: safe, red: not")
    for v, m in markers.items():
        ax_speed.plot([], [], m, color="0.4", label=f"v0 = {v:g} m/s")
    ax_speed.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)


def configure_parser(parser: argparse.ArgumentParser):
    parser.add_argument("--out", default="out/surfaces", help="output folder")
    parser.add_argument("--v0", type=float, nargs="+",
                        default=list(APPROACH_SPEEDS),
                        help="approach speeds, m/s")
    runner.add_arguments(parser)
    parser.add_argument("--meshcat", action="store_true",
                        help="show the runs live in Meshcat (one process)")


def describe_row(row) -> str:
    """One line about a finished run (its metrics, or a failed run's
    record), for the progress line."""
    if "error" in row:
        return f"run {row['key']} failed: {row['error']}"
    what = (f"touch-down {1000 * row['touchdown_speed']:.1f} mm/s"
            if row["outcome"] == "touchdown" else
            f"stopped {1000 * row['stop_gap']:.1f} mm short"
            if row["outcome"] == "stop" else
            f"timed out, closest {1000 * row['gap_min']:.1f} mm")
    return (f"{row['case']} v0={row['v0']:g}: {what}"
            f"{'' if row['safe'] else ' (NOT SAFE)'}")


def run(args) -> int:
    check_arguments(args.v0, args.jobs, names=("--v0", "--jobs"))
    runner.check_args(args)
    progress = runner.progress_printer(describe_row)
    meshcat = runner.meshcat_if_asked(args)
    with runner.flag_errors():
        summary = run_surfaces(args.out, v0s=args.v0, progress=progress,
                               meshcat=meshcat,
                               **runner.run_options(args, meshcat))
    bar = summary["bar"]
    print(f"wrote {pathlib.Path(args.out) / 'summary.json'} and surfaces.png "
          f"({len(summary['runs'])} runs, {summary['wall_time_s']:.0f} s); "
          f"scene law safe in {bar['scene_law_safe']} of "
          f"{bar['scene_law_runs']} runs"
          + (f"; {summary['failed']} run(s) failed (listed in summary.json)"
             if summary["failed"] else ""))
    return 0

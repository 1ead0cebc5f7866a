"""Several surfaces at once and surfaces from the scene, against
independent computations: the k×k constrained inertia against a
joint-space KKT solve, the stacked law's normal accelerations against
Drake's forward dynamics (each normal's 1-D system), the scene law with
one surface against the hyperplane law, and short closed-loop runs against
the 1-D analysis."""

import math

import numpy as np
import pytest
import scipy.linalg
from pydrake.geometry import HalfSpace
from pydrake.math import RigidTransform
from pydrake.multibody.tree import JacobianWrtVariable
from scipy.integrate import solve_ivp

from kinteach_drake import robot, teach
from kinteach_drake.experiments import surfaces as cases
from kinteach_drake.robot import world
from kinteach_drake.teach import (DIAGNOSTICS, Hyperplane,
                                  ImpactAwareComplianceController,
                                  ImpactAwareParams, SceneSurface, damping)
from kinteach_drake.teach.controller import constrained_inertia

PLANT = robot.MakeFr3Plant()
Q_START = robot.solve_tcp_pose(PLANT, [0.45, 0.0, 0.3])


def kinematics(q):
    context = PLANT.CreateDefaultContext()
    PLANT.SetPositions(context, q)
    M = PLANT.CalcMassMatrix(context)
    J = robot.tcp_jacobian(PLANT, context)  # paper order (v; ω)
    p = robot.GetTcpFrame(PLANT).CalcPoseInWorld(context).translation()
    return context, M, J, p


def mobility_by_kkt(M, J, N, held_rows):
    """Normal accelerations per unit force along each normal (k×k), on the
    joint-space dynamics with the rows ``held_rows`` (m×7, of the task
    Jacobian) constrained to zero acceleration (no bias)."""
    m = held_rows.shape[0]
    kkt = np.block([[M, -held_rows.T], [held_rows, np.zeros((m, m))]])
    G = np.empty((N.shape[1], N.shape[1]))
    for j in range(N.shape[1]):
        rhs = np.concatenate([J[:3].T @ N[:, j], np.zeros(m)])
        qdd = np.linalg.solve(kkt, rhs)[:7]
        G[:, j] = N.T @ (J[:3] @ qdd)
    return G


def unit_columns(*vectors):
    return np.column_stack([np.asarray(v, float) / np.linalg.norm(v)
                            for v in vectors])


@pytest.mark.parametrize("normals,hold_rotation,held_axes", [
    (((0, 0, 1), (1, 0, 1)), True, ()),
    (((0, 0, 1), (0.5, -1, 0.2), (1, 0.3, 0)), True, ()),
    (((0, 0.6, 0.8), (0, -0.6, 0.8)), True, (0,)),  # x held, ⊥ both
    (((1, 0, 0), (0, 1, 1)), False, ()),
])
def test_constrained_inertia_against_joint_space_kkt(normals, hold_rotation,
                                                     held_axes):
    rng = np.random.default_rng(len(normals))
    q = Q_START + 0.1 * rng.standard_normal(7)
    _, M, J, _ = kinematics(q)
    N = unit_columns(*normals)
    Lambda_inv = J @ np.linalg.solve(M, J.T)
    S = [np.eye(6)[:, i] for i in held_axes] + (
        [np.eye(6)[:, 3 + i] for i in range(3)] if hold_rotation else [])
    S = np.column_stack(S) if S else None
    held_rows = np.vstack([J[i] for i in held_axes]
                          + ([J[3:]] if hold_rotation else [])
                          ) if S is not None else np.zeros((0, 7))
    expected = np.linalg.inv(mobility_by_kkt(M, J, N, held_rows))
    np.testing.assert_allclose(constrained_inertia(Lambda_inv, N, S),
                               expected, rtol=1e-9)
    # k = 1: ϱ_S of effective_inertia.
    np.testing.assert_allclose(
        constrained_inertia(Lambda_inv, N[:, :1], S)[0, 0],
        teach.effective_inertia(Lambda_inv, N[:, 0], S), rtol=1e-10)


OBLIQUE = ((0.3, 0.1, 1.0), (1.0, -0.2, 0.4))  # not ⊥ x or y


@pytest.mark.parametrize("stiffness,rotation,normals", [
    ((0.0, 0.0, 0.0), 10.0, OBLIQUE),       # the teaching default
    ((1000.0, 1000.0, 0.0), 50.0, OBLIQUE),  # Experiment A's holds (k > 1
    # free axis: projected)
    ((1000.0, 1000.0, 0.0), 50.0, ((0.0, 0.0, 1.0),)),  # ⊥ held axes
    # one normal, z reaching it by 0.5, 0.3 and 0.14: held as is,
    # blended, projected
    ((1000.0, 1000.0, 0.0), 50.0, ((-0.866, 0.0, 0.5),)),
    ((1000.0, 1000.0, 0.0), 50.0, ((0.954, 0.0, 0.3),)),
    ((1000.0, 1000.0, 0.0), 50.0, ((0.99, 0.0, 0.141),)),
    ((0.0, 800.0, 0.0), 50.0, ((0.3, 0.0, 1.0), (1.0, 0.0, 0.4))),  # ⊥ y
    ((0.0, 800.0, 0.0), 0.0, OBLIQUE),       # y held, rotation free
    ((0.0, 0.0, 0.0), 0.0, OBLIQUE),         # nothing held: eq. 11's
])
def test_stack_inertia_and_reaction_against_kkt(stiffness, rotation,
                                                normals):
    """The controller's fast G = NᵀΦN and the wrenches R (Drake's order)
    against the KKT solve with the held world axes held as they are
    (weight w) and projected off span N (1 − w), w the smooth step of
    HOLD_AS_IS in the smallest singular value of N's rows on the free
    axes: G = w·G_as_is + (1 − w)·G_projected, R's normal accelerations
    are G; in each pure model R accelerates no held direction and has no
    force along the free directions besides N."""
    from kinteach_drake.teach.controller import HOLD_AS_IS
    rng = np.random.default_rng(7)
    q = Q_START + 0.1 * rng.standard_normal(7)
    _, M, J, _ = kinematics(q)
    N = unit_columns(*normals)
    controller = ImpactAwareComplianceController(PLANT, ImpactAwareParams(
        translational_stiffness=stiffness, rotational_stiffness=rotation,
        inertia="constrained"))
    Lambda_inv = J @ np.linalg.solve(M, J.T)
    perm = [3, 4, 5, 0, 1, 2]  # paper → Drake order
    L_inv_drake = Lambda_inv[np.ix_(perm, perm)]
    G, LU, Z = controller._stack_inertia(
        L_inv_drake, np.linalg.inv(L_inv_drake), N.T.tolist())
    R = None if LU is None else LU @ np.array(Z).T
    G = np.array(G)
    held = [i for i in range(3) if stiffness[i] > 0]
    free = [i for i in range(3) if i not in held]
    T = np.eye(3)[:, held]
    w = 0.0
    if held and len(free) >= N.shape[1] and np.any(np.abs(N[held]) > 0):
        sigma = np.linalg.svd(N[free], compute_uv=False)[-1]
        lo, hi = HOLD_AS_IS
        y = np.clip((sigma - lo) / (hi - lo), 0, 1)
        w = y * y * (3 - 2 * y)
    # S': the held axes projected off span N (a basis of their span).
    T_proj = scipy.linalg.orth(T - N @ np.linalg.solve(N.T @ N, N.T @ T)) \
        if held else T
    models = []
    for weight, T_m in ((w, T), (1.0 - w, T_proj)):
        rows = [T_m[:, i] @ J[:3] for i in range(T_m.shape[1])]
        if rotation > 0:
            rows += list(J[3:])
        models.append((weight, T_m, np.array(rows).reshape(-1, 7)))
    expected = sum(weight * mobility_by_kkt(M, J, N, rows)
                   for weight, _, rows in models if weight > 0)
    np.testing.assert_allclose(G, expected, rtol=1e-9)
    if not models[1][2].shape[0]:  # nothing held: the pure forces (0, n_i)
        np.testing.assert_allclose(R, np.vstack([np.zeros_like(N), N]),
                                   atol=1e-12)
        return
    assert R is not None
    J_drake = np.vstack([J[3:], J[:3]])
    for j in range(N.shape[1]):
        qdd = np.linalg.solve(M, J_drake.T @ R[:, j])
        a = J @ qdd  # paper order
        np.testing.assert_allclose(N.T @ a[:3], G[:, j], rtol=1e-9,
                                   atol=1e-12)
        for weight, T_m, held_rows in models:
            if weight != 1.0:
                continue
            np.testing.assert_allclose(held_rows @ qdd, 0.0, atol=1e-9)
            # No force along the free directions Q ⊥ span(N, S').
            basis = np.column_stack([N, T_m]) if held else N
            u, sigma, _ = np.linalg.svd(basis)
            Q = u[:, int(np.sum(sigma > 1e-9)):]
            np.testing.assert_allclose(Q.T @ R[3:, j], 0.0, atol=1e-9)


def evaluate(controller, x):
    """(τ, diagnostics) of one update at state x, holding the TCP pose and
    posture of x."""
    context = controller.CreateDefaultContext()
    controller.get_input_port(0).FixValue(context, x)
    plant_context = PLANT.CreateDefaultContext()
    PLANT.SetPositions(plant_context, x[:7])
    controller.SetHeldPose(context, robot.GetTcpFrame(PLANT).CalcPoseInWorld(
        plant_context), x[:7])
    values = controller.EvalUniquePeriodicDiscreteUpdate(context)
    return (values.get_vector(0).value().copy(),
            dict(zip(DIAGNOSTICS, values.get_vector(1).value())))


def tcp_acceleration(q, v, tau):
    """ẍ_v (m/s², world) of the TCP under ``tau`` on a continuous plant."""
    context = PLANT.CreateDefaultContext()
    PLANT.SetPositions(context, q)
    PLANT.SetVelocities(context, v)
    PLANT.get_actuation_input_port().FixValue(context, tau)
    qdd = PLANT.EvalTimeDerivatives(context).get_vector().CopyToVector()[7:]
    J = robot.tcp_jacobian(PLANT, context)
    W = PLANT.world_frame()
    bias = PLANT.CalcBiasSpatialAcceleration(
        context, JacobianWrtVariable.kV, robot.GetTcpFrame(PLANT),
        np.zeros(3), W, W).translational()
    return J[:3] @ qdd + bias


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("holds", ["teaching", "experiment_a"])
def test_stacked_law_makes_each_normal_its_1d_system(seed, holds):
    """Two planes deep within p_ths, both approached faster than |v_ths|:
    on Drake's forward dynamics each normal accelerates as its own 1-D
    system, ζ̈_i = −(d*_i/ϱ_i) ζ̇_i plus what else pushes it away
    (max(ζ̈u_i, 0), the decoupling cancels the rest), the other normal's
    braking cancelled; the paper's per-surface sum does not do that."""
    rng = np.random.default_rng(seed)
    q = Q_START + 0.05 * rng.standard_normal(7)
    _, _, J, p = kinematics(q)
    n1, n2 = unit_columns((0.0, 0.0, 1.0), (-1.0, 0.2, 0.6)).T
    velocity = -0.35 * n1 - 0.3 * n2 + 0.05 * rng.standard_normal(3)
    v = np.linalg.pinv(J[:3]) @ velocity
    planes = (Hyperplane(n1, p - 0.05 * n1), Hyperplane(n2, p - 0.07 * n2))
    extra = (dict(translational_stiffness=(1000.0, 1000.0, 0.0),
                  rotational_stiffness=50.0) if holds == "experiment_a"
             else {})
    params = ImpactAwareParams(surfaces=planes, p_ths=0.2, **extra)
    controller = ImpactAwareComplianceController(PLANT, params)
    x = np.concatenate([q, v])
    tau, diag = evaluate(controller, x)
    assert diag["saturated"] == 0.0
    unforced, _ = evaluate(ImpactAwareComplianceController(
        PLANT, ImpactAwareParams(p_ths=0.2, **extra)), x)
    a = tcp_acceleration(q, v, tau)
    a_u = tcp_acceleration(q, v, unforced)
    for plane in planes:
        zeta, zeta_dot, n = plane.evaluate(p, J[:3] @ v)
        assert zeta < 0.18 and zeta_dot < -0.002  # fully blended in
        rate = damping.closed_loop_damping(
            zeta, zeta_dot, 1.0, 0.2, -0.002, damping.PROFILES["h5"])
        expected = max(n @ a_u, 0.0) - rate * zeta_dot
        assert n @ a == pytest.approx(expected, rel=1e-6, abs=1e-8)
    # Summing the two single-surface forces instead couples them.
    summed = ImpactAwareComplianceController(PLANT, params)
    summed._stacking = False
    a_sum = tcp_acceleration(q, v, evaluate(summed, x)[0])
    errors = []
    for plane in planes:
        zeta, zeta_dot, n = plane.evaluate(p, J[:3] @ v)
        rate = damping.closed_loop_damping(
            zeta, zeta_dot, 1.0, 0.2, -0.002, damping.PROFILES["h5"])
        errors.append(abs(n @ a_sum - (max(n @ a_u, 0.0) - rate * zeta_dot)))
    assert max(errors) > 1e-3


def test_entering_surface_blends_in_continuously():
    """The second surface's hold weight rises from 0 at ζ = p_ths: just
    inside the region the stacked law equals the single-surface law."""
    q = Q_START
    _, _, J, p = kinematics(q)
    n1, n2 = unit_columns((0.0, 0.0, 1.0), (-1.0, 0.0, 0.3)).T
    v = np.linalg.pinv(J[:3]) @ (-0.3 * n1 - 0.2 * n2)
    x = np.concatenate([q, v])
    near = Hyperplane(n1, p - 0.05 * n1)
    torques = {}
    for label, gap in (("inside", 0.2 - 1e-9), ("outside", 0.2 + 1e-9)):
        params = ImpactAwareParams(
            surfaces=(near, Hyperplane(n2, p - gap * n2)), p_ths=0.2)
        torques[label] = evaluate(
            ImpactAwareComplianceController(PLANT, params), x)[0]
    np.testing.assert_allclose(torques["inside"], torques["outside"],
                               rtol=0, atol=1e-6)


def floor_scene(height=0.1):
    """A half space below z = ``height`` as a scene object."""
    return world.SceneObject("floor", ((HalfSpace(), RigidTransform()),),
                             RigidTransform([0.0, 0.0, height]))


@pytest.mark.parametrize("mode", ["private", "shared"])
@pytest.mark.parametrize("paper_law", [False, True])
def test_scene_law_with_one_surface_is_the_hyperplane_law(mode, paper_law):
    """A marked half space (read from SceneGraph) gives the torque of the
    Hyperplane raised by the tip radius, in a teaching diagram."""
    additions = dict(normal_decoupling=False, hold_reaction=False) \
        if paper_law else {}
    plane = Hyperplane([0, 0, 1], [0, 0, 0.1 + robot.TOOL_TIP_RADIUS])
    rng = np.random.default_rng(4)
    states = []
    for _ in range(5):
        q = Q_START + 0.05 * rng.standard_normal(7)
        _, _, J, _ = kinematics(q)
        states.append((q, np.linalg.pinv(J[:3]) @ [0.05, 0.0, -0.4]))
    results = {}
    for label, surfaces in (("plane", (plane,)),
                            ("scene", (SceneSurface("floor"),))):
        teaching = teach.MakeTeachingDiagram(
            params=ImpactAwareParams(surfaces=surfaces, p_ths=0.3,
                                     scene_query=mode, **additions),
            scene=(floor_scene(),))
        context = teaching.diagram.CreateDefaultContext()
        controller_context = teaching.controller.GetMyContextFromRoot(context)
        out = []
        for q, v in states:
            teaching.SetInitialState(context, q, v)
            values = teaching.controller.EvalUniquePeriodicDiscreteUpdate(
                controller_context)
            out.append((values.get_vector(0).value().copy(),
                        values.get_vector(1).value().copy()))
        results[label] = out
    for (tau_p, diag_p), (tau_s, diag_s) in zip(results["plane"],
                                                results["scene"]):
        assert diag_p[DIAGNOSTICS.index("d_star")] > 0
        np.testing.assert_allclose(diag_s, diag_p, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(tau_s, tau_p, rtol=0,
                                   atol=1e-9 * np.linalg.norm(tau_p))


def predicted_touchdown(p_ths, speed):
    """The 1-D analysis' speed (m/s) at ζ = 1 mm from ζ = p_ths at
    ``speed`` (h5, v_ths = −2 mm/s)."""
    profile = damping.PROFILES["h5"]

    def rhs(t, y):
        rate = damping.closed_loop_damping(y[0], y[1], 1.0, p_ths, -0.002,
                                           profile)
        return [y[1], -rate * y[1]]

    def touch(t, y):
        return y[0] - 1e-3
    touch.terminal = True
    solution = solve_ivp(rhs, [0, 50], [p_ths, -speed], events=touch,
                         rtol=1e-9, atol=1e-12, max_step=1e-3)
    return abs(solution.y_events[0][0][1])


def run_case(case, v0, **overrides):
    return cases.simulate_case(case, v0, **overrides)["metrics"]


def test_corner_approach_touches_down_as_the_1d_analysis_predicts():
    """A 90° corner approached along its bisector (Experiment A's holds, a
    short region to keep the run short): both walls brake together, the
    tip touches down at about the 1-D prediction for the normal speed
    v0·cos 45°, within 3·|v_ths|."""
    case = cases.wedge_case(90.0)
    case = type(case)(**{**case.__dict__, "p_ths": 0.06, "max_time": 4.0,
                         "start_distance": 0.09})
    metrics = run_case(case, 0.4)
    assert metrics["outcome"] == "touchdown", metrics
    # The 1-D analysis from where the TCP enters, at v0 along the bisector.
    expected = predicted_touchdown(0.06, 0.4 * math.cos(math.pi / 4))
    assert metrics["touchdown_speed"] == pytest.approx(expected, rel=0.15)
    assert metrics["touchdown_speed"] <= 3 * 0.002


def test_flank_approach_with_holds_not_orthogonal_to_the_normal():
    """The pipe's flank 60° off its top, approached straight down at
    0.8 m/s with Experiment A's x, y holds (60° from the normal at the
    touch-down point): the law holds x, y as they are (the free z reaches
    the normal by cos 60°), so the braking does not push the TCP into the
    x hold; it stops within 5 mm (holding them projected off the normal,
    it stopped 16.1 mm short)."""
    metrics = run_case(cases.pipe_flank_case(60.0), 0.8)
    assert metrics["safe"], metrics
    assert metrics["gap_min"] <= 5e-3


def test_moving_plate_relative_touch_down():
    """A plate rising at 0.2 m/s toward the tool: the law brakes the
    relative approach; it touches down (or stops within 5 mm) at ≤
    3·|v_ths| relative speed while the plate still moves."""
    case = cases.moving_plate_case(0.2)
    metrics = run_case(case, 0.8)
    assert metrics["safe"], metrics
    assert metrics["surface_speed_at_end"] == pytest.approx(0.2, rel=0.05)
    assert metrics["gap_min"] <= 5e-3


def test_moving_plate_slow_approach_is_carried_to_the_plate():
    """The plate rising at 0.2 m/s, the tool coming down at only 0.1 m/s:
    once braked, the TCP has to rise with the plate. What else
    accelerates it away from the plate (the model's damping, the arm
    turning fast) is cancelled too for a moving surface, so the relative
    approach follows the 1-D analysis: touch-down at ≤ 3·|v_ths|, or a
    stop within 5 mm (a static-surface decoupling, which cancels only
    what pushes toward the surface, stopped this run 8.9 mm short)."""
    case = cases.moving_plate_case(0.2)
    metrics = run_case(case, 0.1)
    assert metrics["safe"], metrics
    assert metrics["gap_min"] <= 5e-3


def test_moving_plate_ignored_is_hit():
    """The same plate, but the law told it is a plane at rest where the
    plate starts (the static law): the plate catches the tool fast."""
    case = cases.moving_plate_case(0.2)
    plane = Hyperplane([0, 0, 1], np.asarray(case.target))
    metrics = run_case(case, 0.4, surfaces=(plane,))
    assert metrics["outcome"] == "touchdown"
    assert metrics["touchdown_speed"] > 0.05


@pytest.mark.parametrize("k", [2, 3])
def test_small_solve_equals_numpy(k):
    from kinteach_drake.teach import controller
    rng = np.random.default_rng(k)
    for _ in range(20):
        M = rng.standard_normal((k, k)) + 2.0 * np.eye(k)
        a = rng.standard_normal(k)
        np.testing.assert_allclose(controller._solve_small(M.tolist(),
                                                           a.tolist()),
                                   np.linalg.solve(M, a), rtol=1e-10,
                                   atol=1e-12)


@pytest.mark.parametrize("kind", ["sphere", "cylinder", "box_edge", "corner",
                                  "groove", "moving_plate"])
def test_drawn_cases_touch_at_their_target(kind):
    """Seeded scene cases for campaigns: the target is a touch-down point
    of the closed-form geometry (gap 0 there, positive on the way in), and
    the scene builds a teaching world whose law marks it."""
    rng = np.random.default_rng(3)
    case = cases.draw_case(kind, rng)
    target = np.asarray(case.target)
    zetas, _, _ = cases.true_gaps(
        case, np.array([target, target - 0.05 * np.asarray(case.direction)]),
        np.zeros((2, 3)), np.zeros(2), np.zeros(2))
    assert np.min(zetas[0]) == pytest.approx(0.0, abs=1e-9)
    assert np.min(zetas[1]) > 0.0
    teaching = teach.MakeTeachingDiagram(
        params=cases.case_params(case), environment=case.environment,
        scene=case.scene)
    assert teaching.controller.scene_query is not None
    with pytest.raises(ValueError, match="^kind"):
        cases.draw_case("torus", rng)


def test_surfaces_experiment_runs_through_the_runner(tmp_path):
    """``run_surfaces`` goes through the one runner: the same runs, in the
    same order, in this process and on two local processes; every run
    streamed to trials.jsonl; the summary and the figure written."""
    chosen = (cases.sphere_case(),
              cases.sphere_case(center=(0.48, 0.05, 0.1), radius=0.05,
                                offset=0.0))

    def runs(out, jobs):
        summary = cases.run_surfaces(out, v0s=(0.4,), cases=chosen,
                                     jobs=jobs)
        return summary, [{k: v for k, v in r.items() if k != "wall_time_s"}
                         for r in summary["runs"]]

    inline, inline_runs = runs(tmp_path / "inline", 1)
    _, pooled_runs = runs(tmp_path / "pooled", 2)
    assert inline_runs == pooled_runs
    assert [r["case"] for r in inline_runs] == [c.name for c in chosen]
    assert inline["bar"]["scene_law_runs"] == 2 and inline["failed"] == 0
    lines = (tmp_path / "inline" / "trials.jsonl").read_text().splitlines()
    assert len(lines) == 1 + len(chosen)  # the header and one per run
    assert (tmp_path / "inline" / "surfaces.png").stat().st_size > 0


def test_set_params_keeps_the_scene_query_and_changes_the_rest():
    """Per-context parameters (issue 18) with scene surfaces: p_ths, v_ths
    and the profile change per context (p_ths up to the query's
    threshold); the marked geometries, read by the controller's own
    SceneQuery, cannot."""
    params = teach.ImpactAwareParams(surfaces=(teach.pipe_scene_surface(),),
                                     p_ths=0.15, profile="h5")
    teaching = teach.MakeTeachingDiagram(params=params, environment="pipe")
    controller = teaching.controller
    context = controller.CreateDefaultContext()
    controller.SetParams(context, teach.ImpactAwareParams(
        surfaces=params.surfaces, p_ths=0.1, v_ths=-0.003, profile="h3"))
    with pytest.raises(ValueError, match="^p_ths: 0.2 m exceeds"):
        controller.SetParams(context, teach.ImpactAwareParams(
            surfaces=params.surfaces, p_ths=0.2))
    with pytest.raises(ValueError, match="^surfaces: .*cannot change"):
        controller.SetParams(context, teach.ImpactAwareParams(
            surfaces=(teach.SceneSurface("table"),), p_ths=0.1))
    with pytest.raises(ValueError, match="^surfaces: .*cannot change"):
        controller.SetParams(context, teach.ImpactAwareParams(
            surfaces=(teach.pipe_surface(),), p_ths=0.1))


def test_per_context_p_ths_reaches_the_scene_law():
    """The same diagram, two contexts: with a smaller p_ths set per context
    the scene law's region starts closer (no force between the two)."""
    params = teach.ImpactAwareParams(surfaces=(teach.pipe_scene_surface(),),
                                     p_ths=0.15, profile="h5")
    teaching = teach.MakeTeachingDiagram(params=params, environment="pipe")
    controller = teaching.controller
    arm = robot.SharedFr3Plant()
    # The TCP 0.12 m above the pipe's top, moving down at 0.3 m/s.
    top = np.asarray(robot.PIPE_AXIS_POINT) + [0, 0, robot.PIPE_RADIUS]
    p = top + [0, 0, robot.TOOL_TIP_RADIUS + 0.12]
    q = robot.solve_tcp_pose(arm, p)
    v = robot.joint_velocity_for_tcp_velocity(arm, q, [0, 0, -0.3])
    forces = []
    for p_ths in (0.15, 0.1):
        root = teaching.diagram.CreateDefaultContext()
        controller.SetParams(controller.GetMyMutableContextFromRoot(root),
                             teach.ImpactAwareParams(
                                 surfaces=params.surfaces, p_ths=p_ths,
                                 profile="h5"))
        teaching.SetInitialState(root, q, v)
        teaching.diagram.ExecuteInitializationEvents(root)
        diag = controller.GetOutputPort("diagnostics").Eval(
            controller.GetMyContextFromRoot(root))
        forces.append(diag[DIAGNOSTICS.index("f_imp")])
        assert diag[DIAGNOSTICS.index("zeta")] == pytest.approx(0.12,
                                                                abs=2e-3)
    assert forces[0] > 0.1 and forces[1] == 0.0  # N

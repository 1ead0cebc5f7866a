"""The impact-aware compliance controller against independent computations:
Drake's inverse dynamics, a brute-force eq. 3 (Christoffel symbols from
finite differences of M, J̇ from finite differences of J, gravity from the
gradient of the potential energy), a joint-space KKT solve for ϱ_S, and
closed-loop simulations of the full arm."""

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces
from simulation import simulate_approach

from kinteach_drake import robot
from kinteach_drake.teach import (DIAGNOSTICS, Hyperplane,
                                  ImpactAwareComplianceController,
                                  ImpactAwareParams, damping,
                                  effective_inertia)
from kinteach_drake.teach.controller import HOLD_AS_IS

PLANE = Hyperplane([0.0, 0.0, 1.0], [0.0, 0.0, 0.1])


@pytest.fixture(scope="module")
def plant():
    return robot.MakeFr3Plant()


@pytest.fixture(scope="module")
def q_start(plant):
    return robot.solve_tcp_pose(plant, [0.45, 0.0, 0.3])


def evaluate(controller, x, X_hold=None, q_posture=None):
    """(τ, diagnostics dict, tcp state) of one update at state x."""
    context = controller.CreateDefaultContext()
    controller.get_input_port(0).FixValue(context, x)
    if X_hold is not None:
        controller.SetHeldPose(context, X_hold, q_posture)
    values = controller.EvalUniquePeriodicDiscreteUpdate(context)
    diag = values.get_vector(1).value()
    return (values.get_vector(0).value().copy(),
            dict(zip(DIAGNOSTICS, diag)), values.get_vector(2).value().copy())


# -- independent pieces ---------------------------------------------------


def brute_force_terms(plant, q, v, h=1e-6):
    """M, J (v; ω), J̇·v-able J̇, C(q, v) and g(q) by finite differences."""
    context = plant.CreateDefaultContext()
    tcp, W = robot.GetTcpFrame(plant), plant.world_frame()

    def mass(qq):
        plant.SetPositions(context, qq)
        return plant.CalcMassMatrix(context)

    def jac(qq):
        plant.SetPositions(context, qq)
        J = plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kV, tcp, np.zeros(3), W, W)
        return np.vstack([J[3:], J[:3]])

    def potential(qq):
        plant.SetPositions(context, qq)
        return plant.CalcPotentialEnergy(context)

    n = 7
    dM = np.zeros((n, n, n))  # dM[k] = ∂M/∂q_k
    grad_V = np.zeros(n)
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        dM[k] = (mass(q + e) - mass(q - e)) / (2 * h)
        grad_V[k] = (potential(q + e) - potential(q - e)) / (2 * h)
    # Christoffel symbols of the first kind: C_ij = Σ_k c_ijk v_k.
    C = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            C[i, j] = sum(0.5 * (dM[k][i, j] + dM[j][i, k] - dM[i][j, k])
                          * v[k] for k in range(n))
    J_dot = (jac(q + h * v) - jac(q - h * v)) / (2 * h)
    plant.SetPositions(context, q)
    X_WT = tcp.CalcPoseInWorld(context)
    return mass(q), jac(q), J_dot, C, grad_V, X_WT


def rotation_vector(R):
    angle_axis = RotationMatrix(R).ToAngleAxis()
    return angle_axis.axis() * angle_axis.angle()


def reference_torque(plant, params, q, v, X_hold, q_posture):
    """Eq. 3 written out with explicit inverses and scipy's sqrtm."""
    M, J, J_dot, C, grad_V, X_WT = brute_force_terms(plant, q, v)
    M_inv = np.linalg.inv(M)
    Lambda_inv = J @ M_inv @ J.T
    Lambda = np.linalg.inv(Lambda_inv)
    Gamma = Lambda @ (J @ M_inv @ C - J_dot) @ M_inv @ J.T @ Lambda  # eq. 2
    xdot = J @ v
    K = np.zeros((6, 6))
    D = np.zeros((6, 6))
    k_t = np.array(params.translational_stiffness)
    held = [i for i in range(3) if k_t[i] > 0]
    if held:
        A = Lambda_inv[np.ix_(held, held)]
        root = np.linalg.inv(scipy.linalg.sqrtm(A).real)  # Λ_b^½
        k_half = np.diag(np.sqrt(k_t[held]))
        D[np.ix_(held, held)] = params.damping_ratio * (
            root @ k_half + k_half @ root)
        K[np.ix_(held, held)] = np.diag(k_t[held])
    if params.rotational_stiffness > 0:
        root = np.linalg.inv(scipy.linalg.sqrtm(Lambda_inv[3:, 3:]).real)
        D[3:, 3:] = 2 * params.damping_ratio * math.sqrt(
            params.rotational_stiffness) * root
        K[3:, 3:] = params.rotational_stiffness * np.eye(3)
    x_err = np.concatenate([
        X_WT.translation() - X_hold.translation(),
        rotation_vector(X_WT.rotation().matrix()
                        @ X_hold.rotation().matrix().T)])
    D_imp = np.zeros((6, 6))
    zeta = zeta_dot = d_star = rho = None
    for surface in params.surfaces:
        zeta, zeta_dot, n = surface.evaluate(X_WT.translation(), xdot[:3])
        S = [np.eye(6)[:, i] for i in held] + (
            [np.eye(6)[:, 3 + i] for i in range(3)]
            if params.rotational_stiffness > 0 else [])
        S = np.array(S).T if S else None
        n6 = np.concatenate([n, np.zeros(3)])
        # The held directions as they are, weight w (the free world axes
        # reach n: HOLD_AS_IS), and with (n, 0) projected out, 1 − w.
        w = 0.0
        free = [i for i in range(3) if i not in held]
        if S is not None and held and free:
            lo, hi = HOLD_AS_IS
            y = np.clip((np.linalg.norm(n[free]) - lo) / (hi - lo), 0, 1)
            w = y * y * (3 - 2 * y)
        models = []
        for weight, S_m in ((w, S), (1.0 - w, None if S is None else
                                     scipy.linalg.orth(
                                         S - np.outer(n6, n6 @ S)))):
            if weight == 0.0:
                continue
            direction = n6
            if params.hold_reaction and S_m is not None:
                # The constraint force of rigid constraints Sᵀẍ = 0 on a
                # force f·n6: F = f·(n6 + Sλ), Sᵀ Λ⁻¹ F = 0.
                lam = -np.linalg.solve(S_m.T @ Lambda_inv @ S_m,
                                       S_m.T @ Lambda_inv @ n6)
                direction = n6 + S_m @ lam
            models.append((weight, effective_inertia(Lambda_inv, n, S_m),
                           direction))
        # Blended: the normal compliances 1/ϱ and the wrenches weighted.
        rho = 1.0 / sum(weight / r for weight, r, _ in models)
        direction = sum(weight * d for weight, _, d in models)
        d_star = damping.closed_loop_damping(
            zeta, zeta_dot, rho, params.p_ths, params.v_ths,
            damping.PROFILES[params.profile], eps=params.eps,
            d_max=params.d_max)
        D_imp += d_star * np.outer(direction, n6)  # eq. 13 (+ reaction)
    N_T = np.eye(7) - J.T @ Lambda @ J @ M_inv
    tau_null = N_T @ (-params.null_space_damping * v
                      - params.null_space_stiffness * (q - q_posture))
    g = grad_V  # gravity compensation g(q) = ∂V/∂q
    tau = g + tau_null + J.T @ Lambda @ (J @ M_inv @ C - J_dot) @ v \
        + J.T @ (-(Gamma + D + D_imp) @ xdot - K @ x_err)
    return tau, dict(zeta=zeta, zeta_dot=zeta_dot, d_star=d_star, rho=rho,
                     tau_without_gravity=tau - g)


# -- tests ----------------------------------------------------------------


def test_at_rest_with_no_stiffness_the_torque_is_gravity_compensation(
        plant, q_start):
    params = ImpactAwareParams(rotational_stiffness=0.0,
                               null_space_stiffness=0.0)
    controller = ImpactAwareComplianceController(plant, params)
    tau, diag, _ = evaluate(controller, np.concatenate([q_start,
                                                        np.zeros(7)]))
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q_start)
    forces = MultibodyForces(plant)
    plant.CalcForceElementsContribution(context, forces)
    tau_id = plant.CalcInverseDynamics(context, np.zeros(7), forces)
    np.testing.assert_allclose(tau, tau_id, atol=1e-9)
    assert diag["zeta"] == math.inf and diag["fault"] == 0.0


@pytest.mark.parametrize("hold_reaction", [False, True])
@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("stiffness", [(0.0, 0.0, 0.0), (800.0, 600.0, 0.0),
                                       (0.0, 300.0, 0.0)])
@pytest.mark.parametrize("normal", [(0.0, 0.6, 0.8), (0.0, 0.954, 0.3)])
@pytest.mark.parametrize("rotation", [12.0, 0.0])
def test_law_equals_brute_force_equation_3(plant, q_start, seed, stiffness,
                                           hold_reaction, normal, rotation):
    """Eq. 3 as in the paper (hold_reaction False) and with the hold's
    reaction, whose brute-force form is the constraint force of rigid
    constraints on the held directions (normal decoupling off: it is tested
    against forward dynamics below). With x, y held the free z reaches the
    first normal by 0.8 (held as they are) and the second by 0.3 (the two
    models blended, HOLD_AS_IS)."""
    normal = np.array(normal) / np.linalg.norm(normal)
    rng = np.random.default_rng(seed)
    q = q_start + 0.15 * rng.standard_normal(7)
    v = 0.4 * rng.standard_normal(7)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    p = robot.GetTcpFrame(plant).CalcPoseInWorld(context).translation()
    # A plane just below the TCP, so the damping term is active whenever
    # the TCP moves toward it.
    plane = Hyperplane(normal, p - 0.05 * normal)
    params = ImpactAwareParams(
        surfaces=(plane,), p_ths=0.1, profile="h5",
        translational_stiffness=stiffness, rotational_stiffness=rotation,
        null_space_damping=0.7, null_space_stiffness=3.0,
        normal_decoupling=False, hold_reaction=hold_reaction)
    X_hold = RigidTransform(RotationMatrix.MakeXRotation(0.1) @ RotationMatrix(
        np.diag([1.0, -1.0, -1.0])), p + [0.01, -0.02, 0.005])
    q_posture = q_start
    if plane.evaluate(p, np.zeros(3))[0] > 0:
        # Make the approach real: move the TCP toward the plane.
        J = robot.tcp_jacobian(plant, context)
        v = v - np.linalg.pinv(J[:3]) @ (
            (0.3 + plane.normal @ (J[:3] @ v)) * plane.normal)
    controller = ImpactAwareComplianceController(plant, params)
    tau, diag, _ = evaluate(controller, np.concatenate([q, v]), X_hold,
                            q_posture)
    tau_ref, ref = reference_torque(plant, params, q, v, X_hold, q_posture)
    assert ref["d_star"] > 0, "the test state should activate the damping"
    np.testing.assert_allclose(diag["rho"], ref["rho"], rtol=1e-9)
    np.testing.assert_allclose(diag["d_star"], ref["d_star"], rtol=1e-8)
    # Compare the part beyond gravity at a tolerance relative to its own
    # size (finite differences with h = 1e-6 are good to ~1e-8).
    g = tau_ref - ref["tau_without_gravity"]
    np.testing.assert_allclose(tau - g, ref["tau_without_gravity"],
                               rtol=0, atol=1e-6 * np.linalg.norm(tau - g))


@pytest.mark.parametrize("seed", range(3))
def test_coriolis_compensation_equals_brute_force(plant, q_start, seed):
    """With K = D = 0 and no surface, τ − g = JᵀΛ(JM⁻¹C − J̇)q̇ − JᵀΓẋ at
    fast joint speeds, compared at 1e-6 of its own size."""
    rng = np.random.default_rng(100 + seed)
    q = q_start + 0.3 * rng.standard_normal(7)
    v = 2.0 * rng.standard_normal(7)
    params = ImpactAwareParams(rotational_stiffness=0.0,
                               null_space_damping=0.0,
                               null_space_stiffness=0.0)
    controller = ImpactAwareComplianceController(plant, params)
    tau, _, _ = evaluate(controller, np.concatenate([q, v]))
    tau_ref, ref = reference_torque(plant, params, q, v, RigidTransform(), q)
    coriolis = ref["tau_without_gravity"]
    assert np.linalg.norm(coriolis) > 0.05  # the term is really exercised
    np.testing.assert_allclose(tau - (tau_ref - coriolis), coriolis, rtol=0,
                               atol=1e-6 * np.linalg.norm(coriolis))


def constrained_inertia_by_kkt(plant, q, n, held_trans, hold_rotation):
    """f/a_n for a unit force along n on the joint-space dynamics, with the
    held task directions constrained (their accelerations zero)."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    M = plant.CalcMassMatrix(context)
    J = robot.tcp_jacobian(plant, context)
    rows = [J[i] for i in held_trans] + ([J[3 + i] for i in range(3)]
                                         if hold_rotation else [])
    A = np.array(rows).reshape(len(rows), 7)
    m = A.shape[0]
    # [M  −Aᵀ][q̈]   [Jᵀ(n, 0)]
    # [A   0 ][λ] = [   0    ]
    kkt = np.block([[M, -A.T], [A, np.zeros((m, m))]])
    rhs = np.concatenate([J[:3].T @ n, np.zeros(m)])
    qdd = np.linalg.solve(kkt, rhs)[:7]
    return 1.0 / (n @ (J[:3] @ qdd))


@pytest.mark.parametrize("held_trans,hold_rotation,normal", [
    ((), False, (0.0, 0.0, 1.0)),
    ((), True, (0.0, 0.0, 1.0)),
    ((0, 1), True, (0.0, 0.0, 1.0)),
    ((0,), True, (0.0, 0.6, 0.8)),
])
def test_effective_inertia_against_constrained_dynamics(
        plant, q_start, held_trans, hold_rotation, normal):
    normal = np.array(normal)
    stiffness = tuple(500.0 if i in held_trans else 0.0 for i in range(3))
    params = ImpactAwareParams(
        surfaces=(Hyperplane(normal, [0.0, 0.0, -1.0]),),
        translational_stiffness=stiffness,
        rotational_stiffness=10.0 if hold_rotation else 0.0)
    controller = ImpactAwareComplianceController(plant, params)
    _, diag, _ = evaluate(controller, np.concatenate([q_start, np.zeros(7)]))
    rho_kkt = constrained_inertia_by_kkt(plant, q_start, normal, held_trans,
                                         hold_rotation)
    if held_trans and normal @ np.eye(3)[held_trans[0]] != 0:
        pytest.skip("held axis not orthogonal to n")
    np.testing.assert_allclose(diag["rho"], rho_kkt, rtol=1e-9)
    expected_model = "constrained" if (held_trans or hold_rotation) \
        else "paper"
    assert controller.inertia_model == expected_model


def test_constrained_inertia_with_all_other_directions_held_is_lambda_nn(
        plant, q_start):
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q_start)
    M = plant.CalcMassMatrix(context)
    J = robot.tcp_jacobian(plant, context)
    Lambda_inv = J @ np.linalg.solve(M, J.T)
    n = np.array([0.0, 0.0, 1.0])
    S = np.eye(6)[:, [0, 1, 3, 4, 5]]
    np.testing.assert_allclose(effective_inertia(Lambda_inv, n, S),
                               np.linalg.inv(Lambda_inv)[2, 2], rtol=1e-10)
    # And eq. 11 (all free) is smaller: the constrained damper is stronger.
    assert effective_inertia(Lambda_inv, n) < effective_inertia(
        Lambda_inv, n, S)


STATE = st.tuples(
    st.lists(st.floats(-0.3, 0.3), min_size=7, max_size=7),
    st.lists(st.floats(-1.5, 1.5), min_size=7, max_size=7),
    st.floats(-0.05, 0.3))


@settings(max_examples=40, deadline=None)
@given(STATE)
def test_damping_force_dissipates_and_vanishes_when_inactive(state):
    dq, v, offset = state
    plant = _PLANT
    q = _Q_START + np.array(dq)
    v = np.array(v)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    p = robot.GetTcpFrame(plant).CalcPoseInWorld(context).translation()
    plane = Hyperplane([0.0, 0.0, 1.0], p - [0.0, 0.0, offset])
    for decoupled in (False, True):
        controller = ImpactAwareComplianceController(plant, ImpactAwareParams(
            surfaces=(plane,), p_ths=0.2, normal_decoupling=decoupled))
        _, diag, _ = evaluate(controller, np.concatenate([q, v]))
        # F_IMP = −d*·n nᵀẋ: power ẋᵀF_IMP = −d*ζ̇² ≤ 0, d* ≥ 0 (D_IMP ⪰
        # 0); the decoupling only adds force along +n while approaching.
        assert diag["d_star"] >= 0
        assert diag["f_imp"] * diag["zeta_dot"] <= 0
        if decoupled:
            assert diag["f_imp"] >= -diag["d_star"] * diag["zeta_dot"]
        else:
            np.testing.assert_allclose(diag["f_imp"],
                                       -diag["d_star"] * diag["zeta_dot"])
        if diag["zeta"] > 0.2 or diag["zeta_dot"] >= 0.0:
            assert diag["d_star"] == 0 and diag["f_imp"] == 0
        elif diag["zeta_dot"] >= -0.002:
            assert diag["d_star"] == 0


_PLANT = robot.MakeFr3Plant()
_Q_START = robot.solve_tcp_pose(_PLANT, [0.45, 0.0, 0.3])


def test_bad_parameters_are_refused(plant):
    cases = [
        (dict(method="magic"), "method"),
        (dict(profile="h9"), "profile"),
        (dict(p_ths=0.0), "p_ths"),
        (dict(p_ths=float("nan")), "p_ths"),
        (dict(v_ths=0.0), "v_ths"),
        (dict(v_ths=0.01), "v_ths"),
        (dict(d_max=-1.0), "d_max"),
        (dict(translational_stiffness=(1.0, -1.0, 0.0)),
         "translational_stiffness"),
        (dict(translational_stiffness=(1.0, 0.0)), "translational_stiffness"),
        (dict(inertia="exact"), "inertia"),
        (dict(surfaces=("floor",)), "surfaces"),
        (dict(period=0.0), "period"),
        (dict(torque_rate_limit=-5.0), "torque_rate_limit"),
    ]
    for kwargs, name in cases:
        with pytest.raises(ValueError, match=f"^{name}"):
            ImpactAwareComplianceController(plant, ImpactAwareParams(**kwargs))
    with pytest.raises(ValueError, match="plant"):
        ImpactAwareComplianceController("fr3", ImpactAwareParams())


@pytest.mark.parametrize("start,v0,profile", [
    ((0.45, 0.0, 0.35), 0.8, "h5"),
    ((0.40, -0.15, 0.32), 0.5, "h3"),
    ((0.55, 0.20, 0.30), 0.3, "h4"),
])
def test_closed_loop_touch_down_at_about_v_ths(start, v0, profile):
    """Full arm, state-dependent damping with the constrained inertia: the
    TCP reaches the plane at ≤ 3·|v_ths|, as the 1-D analysis predicts."""
    params = ImpactAwareParams(
        surfaces=(PLANE,), p_ths=0.2, v_ths=-0.002, profile=profile,
        translational_stiffness=(1000.0, 1000.0, 0.0),
        rotational_stiffness=50.0)
    logs = simulate_approach(params, start, -v0 * PLANE.normal,
                             duration=12.0, stop_at_touch=True)
    zeta, zeta_dot = logs["zeta"][1], logs["zeta_dot"][1]
    hit = np.flatnonzero(zeta <= 1e-3)
    assert hit.size, f"did not reach the plane (ζ_min = {zeta.min():.4f})"
    speed = abs(zeta_dot[hit[0]])
    assert speed <= 3 * 0.002
    # The 1-D closed loop (damping module) from the entry speed predicts
    # the touch-down at |v_ths| within a few per cent; the arm agrees
    # within the same 3·|v_ths| band, and braking is monotone.
    entered = np.flatnonzero(zeta <= 0.2)[0]
    assert np.all(np.diff(zeta_dot[entered:hit[0]]) > -1e-3)


# -- normal decoupling (beyond the paper) ----------------------------------


def test_unforced_acceleration_equals_forward_dynamics(plant, q_start):
    """What the decoupling cancels: the TCP acceleration the law's torque
    without the surface term gives, against Drake's forward dynamics of a
    continuous plant (joint damping included)."""
    rng = np.random.default_rng(7)
    q = q_start + 0.1 * rng.standard_normal(7)
    v = 0.5 * rng.standard_normal(7)
    params = ImpactAwareParams(translational_stiffness=(300.0, 0.0, 0.0),
                               rotational_stiffness=10.0,
                               null_space_stiffness=2.0)
    controller = ImpactAwareComplianceController(plant, params)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    X_hold = robot.GetTcpFrame(plant).CalcPoseInWorld(context)
    X_hold = RigidTransform(X_hold.rotation().multiply(
        RotationMatrix.MakeZRotation(0.05)), X_hold.translation() + 0.01)
    tau, _, _ = evaluate(controller, np.concatenate([q, v]), X_hold, q_start)
    assert np.all(np.abs(tau) < controller._effort)  # not clipped
    # The decoupled law, on a plane it approaches, computes the same
    # unforced acceleration; capture it.
    captured = {}
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    p = robot.GetTcpFrame(plant).CalcPoseInWorld(context).translation()
    J = robot.tcp_jacobian(plant, context)
    normal = -J[:3] @ v / np.linalg.norm(J[:3] @ v)  # moving toward it
    probe = ImpactAwareComplianceController(plant, dataclasses.replace(
        params, normal_decoupling=True,
        surfaces=(Hyperplane(normal, p - 0.05 * normal),), p_ths=0.1))
    original = probe._unforced_acceleration

    def capture(*args):
        captured["a"] = original(*args)
        return captured["a"]

    probe._unforced_acceleration = capture
    evaluate(probe, np.concatenate([q, v]), X_hold, q_start)
    assert "a" in captured
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    plant.SetVelocities(context, v)
    plant.get_actuation_input_port().FixValue(context, tau)
    qdd = plant.EvalTimeDerivatives(context).get_vector().CopyToVector()[7:]
    J = robot.tcp_jacobian(plant, context)
    W = plant.world_frame()
    bias = plant.CalcBiasSpatialAcceleration(
        context, JacobianWrtVariable.kV, robot.GetTcpFrame(plant),
        np.zeros(3), W, W).translational()
    np.testing.assert_allclose(captured["a"], J[:3] @ qdd + bias,
                               rtol=1e-8, atol=1e-9)


def test_decoupled_law_is_unilateral_and_inactive_away(plant, q_start):
    rng = np.random.default_rng(3)
    context = plant.CreateDefaultContext()
    for trial in range(30):
        q = q_start + 0.1 * rng.standard_normal(7)
        v = 0.6 * rng.standard_normal(7)
        plant.SetPositions(context, q)
        p = robot.GetTcpFrame(plant).CalcPoseInWorld(context).translation()
        offset = rng.uniform(-0.02, 0.3)
        plane = Hyperplane([0.0, 0.0, 1.0], p - [0.0, 0.0, offset])
        controller = ImpactAwareComplianceController(plant, ImpactAwareParams(
            surfaces=(plane,), p_ths=0.2, normal_decoupling=True))
        _, diag, _ = evaluate(controller, np.concatenate([q, v]))
        assert diag["f_imp"] >= 0.0  # only ever pushes away from it
        if diag["zeta"] > 0.2 or diag["zeta_dot"] >= 0.0:
            assert diag["f_imp"] == 0.0
        assert controller.inertia_model == "constrained"


def test_decoupled_law_follows_the_1d_analysis_with_sideways_motion():
    """An approach 50° off the normal with translation free: the paper's
    law touches down at several |v_ths| (the sideways motion pushes along
    −n), the decoupled one near |v_ths| as the 1-D analysis predicts."""
    normal = np.array([0.0, 0.0, 1.0])
    direction = np.array([np.sin(np.radians(50)), 0.0,
                          -np.cos(np.radians(50))])
    results = {}
    for decoupled in (False, True):
        params = ImpactAwareParams(
            surfaces=(Hyperplane(normal, [0.0, 0.0, 0.2]),), p_ths=0.15,
            profile="h5", normal_decoupling=decoupled,
            hold_reaction=decoupled, torque_rate_limit=1000.0)
        logs = simulate_approach(params, [0.40, 0.0, 0.35], 0.6 * direction,
                                 duration=6.0, stop_at_touch=True)
        zeta, zeta_dot = logs["zeta"][1], logs["zeta_dot"][1]
        hit = np.flatnonzero(zeta <= 1e-3)
        results[decoupled] = abs(zeta_dot[hit[0]]) if hit.size else 0.0
    assert results[True] <= 1.5 * 0.002
    assert results[False] > results[True]


def approaching_state(plant, q_start, seed, tcp_velocity):
    """(q, v, p_WT, context at q): a posture near ``q_start`` (rad) whose
    joint velocity gives the TCP ``tcp_velocity`` (m/s, by J⁺)."""
    rng = np.random.default_rng(seed)
    q = q_start + 0.1 * rng.standard_normal(7)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    p = robot.GetTcpFrame(plant).CalcPoseInWorld(context).translation()
    J = robot.tcp_jacobian(plant, context)
    v = np.linalg.pinv(J[:3]) @ np.asarray(tcp_velocity)
    return q, v, p, context


def test_baselines_apply_their_force_as_published(plant, q_start):
    """The hold's reaction and the decoupling belong to the state-dependent
    law: constant damping and the potential field are the same with and
    without them."""
    q, v, p, _ = approaching_state(plant, q_start, 11, [0.1, 0.0, -0.5])
    plane = Hyperplane([0.0, 0.0, 1.0], p - [0.0, 0.0, 0.05])
    for method in ("constant", "potential_field"):
        torques = []
        for additions in (False, True):
            controller = ImpactAwareComplianceController(
                plant, ImpactAwareParams(
                    method=method, surfaces=(plane,), p_ths=0.1,
                    normal_decoupling=additions, hold_reaction=additions))
            tau, diag, _ = evaluate(controller, np.concatenate([q, v]))
            assert diag["f_imp"] > 0
            torques.append(tau)
        np.testing.assert_array_equal(torques[0], torques[1])


def test_hold_reaction_is_nothing_when_nothing_is_held(plant, q_start):
    """With no held direction the constrained inertia is eq. 11 and the
    rigid-hold reaction vanishes: the wrench is the paper's pure force."""
    q, v, p, context = approaching_state(plant, q_start, 5,
                                         [0.05, -0.1, -0.4])
    plane = Hyperplane([0.0, 0.6, 0.8], p - 0.04 * np.array([0.0, 0.6, 0.8]))
    results = []
    for reaction in (False, True):
        controller = ImpactAwareComplianceController(plant, ImpactAwareParams(
            surfaces=(plane,), p_ths=0.1, rotational_stiffness=0.0,
            inertia="constrained", normal_decoupling=False,
            hold_reaction=reaction))
        tau, diag, _ = evaluate(controller, np.concatenate([q, v]))
        assert diag["d_star"] > 0
        results.append((tau, diag["rho"]))
    np.testing.assert_allclose(results[1][0], results[0][0], rtol=1e-9,
                               atol=1e-9)
    J = robot.tcp_jacobian(plant, context)
    Lambda_inv = J @ np.linalg.solve(plant.CalcMassMatrix(context), J.T)
    np.testing.assert_allclose(results[1][1], effective_inertia(
        Lambda_inv, plane.normal), rtol=1e-9)


def _simulate_in(teaching, context, duration=0.15):
    """Logs of ``teaching`` simulated in ``context`` for ``duration`` s from
    the TCP at (0.45, 0, 0.3) m moving down at 0.3 m/s."""
    from pydrake.systems.analysis import Simulator

    q0 = robot.solve_tcp_pose(teaching.plant, [0.45, 0.0, 0.3])
    v0 = robot.joint_velocity_for_tcp_velocity(teaching.plant, q0,
                                               [0.05, 0.0, -0.3])
    simulator = Simulator(teaching.diagram, context)
    teaching.SetInitialState(context, q0, v0)
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    return teaching.logs(context)


def test_per_context_parameters_equal_a_controller_built_with_them():
    """One diagram, a new context per simulation (what a sweep's worker
    does): the surface, profile, p_ths and v_ths set with SetParams give
    the simulation, bit for bit, of a diagram built with them; a later
    context with the constructor's parameters repeats the first run."""
    from kinteach_drake import teach

    first = ImpactAwareParams(surfaces=(PLANE,), p_ths=0.25,
                              torque_rate_limit=1000.0)
    tilted = np.array([0.0, 0.6, 0.8])
    other = dataclasses.replace(
        first, profile="h3", p_ths=0.22, v_ths=-0.004,
        surfaces=(Hyperplane(tilted, [0.45, 0.0, 0.3] - 0.2 * tilted),))
    shared = teach.MakeTeachingDiagram(params=first)
    before = _simulate_in(shared, shared.diagram.CreateDefaultContext())
    context = shared.diagram.CreateDefaultContext()
    shared.controller.SetParams(
        shared.controller.GetMyMutableContextFromRoot(context), other)
    reused = _simulate_in(shared, context)
    fresh = teach.MakeTeachingDiagram(params=other)
    built = _simulate_in(fresh, fresh.diagram.CreateDefaultContext())
    again = _simulate_in(shared, shared.diagram.CreateDefaultContext())
    assert np.max(reused["d_star"][1]) > 0  # the damping acted
    for name in ("state", "torque", "diagnostics"):
        np.testing.assert_array_equal(reused[name][1], built[name][1])
        np.testing.assert_array_equal(again[name][1], before[name][1])
    assert not np.array_equal(reused["torque"][1], before["torque"][1])


def test_set_params_refuses_what_needs_another_controller(plant):
    controller = ImpactAwareComplianceController(
        plant, ImpactAwareParams(surfaces=(PLANE,)))
    context = controller.CreateDefaultContext()
    cases = [
        (dict(method="constant"), "method"),
        (dict(normal_decoupling=False, hold_reaction=False),
         "normal_decoupling"),
        (dict(torque_rate_limit=1000.0), "torque_rate_limit"),
        (dict(surfaces=(PLANE, PLANE)), "surfaces"),
        (dict(p_ths=-0.1), "p_ths"),
    ]
    for change, name in cases:
        params = ImpactAwareParams(**{"surfaces": (PLANE,), **change})
        with pytest.raises(ValueError, match=f"^{name}"):
            controller.SetParams(context, params)
    with pytest.raises(ValueError, match="^params"):
        controller.SetParams(context, {"p_ths": 0.1})


def test_calc_command_is_the_update_without_changing_the_context(
        plant, q_start):
    """CalcCommand gives the update's torque and diagnostics, bit for bit
    (damping active, effort clipping included), for a valid and a
    non-finite state, and leaves the context's state as it was."""
    controller = ImpactAwareComplianceController(
        plant, ImpactAwareParams(surfaces=(PLANE,), p_ths=0.25))
    context = controller.CreateDefaultContext()
    port = controller.get_input_port(0)
    J = robot.tcp_jacobian(plant, plant.CreateDefaultContext())
    down = np.linalg.pinv(J[:3]) @ np.array([0.0, 0.0, -0.5])
    rng = np.random.default_rng(3)
    states = [np.r_[q_start + 0.02 * rng.standard_normal(7), down],
              np.r_[q_start, 50.0 * np.ones(7)],  # the effort limits clip
              np.r_[q_start, np.full(7, np.nan)]]  # the fault's command
    flags = []
    for x in states:
        port.FixValue(context, x)
        before = context.get_discrete_state().get_vector(3).value().copy()
        update = controller.EvalUniquePeriodicDiscreteUpdate(context)
        tau, diag = controller.CalcCommand(context, x)
        np.testing.assert_array_equal(tau, update.get_vector(0).value())
        np.testing.assert_array_equal(diag, update.get_vector(1).value())
        np.testing.assert_array_equal(
            context.get_discrete_state().get_vector(3).value(), before)
        flags.append(dict(zip(DIAGNOSTICS, diag)))
    assert flags[0]["d_star"] > 0  # the damping acts
    assert flags[1]["saturated"] == 1.0
    assert flags[2]["fault"] == 1.0

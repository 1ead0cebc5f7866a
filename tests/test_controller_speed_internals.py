"""The controller's fast private helpers and update plumbing against
independent computations: scipy's sqrtm, Drake's RotationMatrix axis-angle,
the Schur-complement ϱ_S of ``effective_inertia``, Drake's own TCP pose and
velocity, Drake's inverse dynamics (fault fallback), and the clip and rate
limit semantics."""

import math

import numpy as np
import pytest
import scipy.linalg
from pydrake.math import RotationMatrix
from pydrake.multibody.tree import MultibodyForces

from kinteach_drake import robot
from kinteach_drake.teach import controller  # its internals are tested here
from kinteach_drake.teach import (DIAGNOSTICS, TCP_STATE_SIZE, Hyperplane,
                                  ImpactAwareComplianceController,
                                  ImpactAwareParams, effective_inertia)


@pytest.fixture(scope="module")
def plant():
    return robot.MakeFr3Plant()


@pytest.fixture(scope="module")
def q_start(plant):
    return robot.solve_tcp_pose(plant, [0.45, 0.0, 0.3])


def random_spd(rng, m, condition):
    """A random SPD m×m matrix with the given condition number."""
    Q, _ = np.linalg.qr(rng.standard_normal((m, m)))
    eigenvalues = np.geomspace(1.0, condition, m) * rng.uniform(1e-4, 10.0)
    return (Q * eigenvalues) @ Q.T


@pytest.mark.parametrize("m", [1, 2, 3])
@pytest.mark.parametrize("condition", [1.0, 3.0, 1e4])
def test_inverse_sqrt_times_equals_scipy_sqrtm(m, condition):
    rng = np.random.default_rng(10 * m + int(math.log10(condition) * 3))
    for _ in range(20):
        A = random_spd(rng, m, condition)
        A = 0.5 * (A + A.T)
        y = rng.standard_normal(m)
        expected = np.linalg.solve(scipy.linalg.sqrtm(A).real, y)
        got = controller._inverse_sqrt_times(A.tolist(), y.tolist())
        np.testing.assert_allclose(got, expected, rtol=0,
                                   atol=1e-9 * np.linalg.norm(expected))


def test_inverse_sqrt_times_with_repeated_eigenvalues():
    rng = np.random.default_rng(3)
    Q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    for eigenvalues in ([2.0, 2.0, 2.0], [2.0, 2.0, 0.5], [0.3, 4.0, 4.0]):
        A = (Q * eigenvalues) @ Q.T
        A = 0.5 * (A + A.T)
        y = rng.standard_normal(3)
        expected = Q @ ((Q.T @ y) / np.sqrt(eigenvalues))
        got = controller._inverse_sqrt_times(A.tolist(), y.tolist())
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)


def test_rotation_error_equals_drake_axis_angle():
    rng = np.random.default_rng(4)
    for _ in range(50):
        R = RotationMatrix(scipy.linalg.expm(np.cross(
            np.eye(3), rng.standard_normal(3))))
        R_d = RotationMatrix(scipy.linalg.expm(np.cross(
            np.eye(3), rng.standard_normal(3))))
        angle_axis = R.multiply(R_d.inverse()).ToAngleAxis()
        expected = angle_axis.axis() * angle_axis.angle()
        X = np.hstack([R.matrix(), rng.standard_normal((3, 1))]).tolist()
        got = controller._rotation_error(X, R_d.matrix().ravel().tolist())
        np.testing.assert_allclose(got, expected, atol=1e-9)


@pytest.mark.parametrize("held,normal,q", [
    ([1, 3, 4, 5], (0.0, 0.0, 1.0), 1),   # y and rotation held
    ([3, 4, 5], (0.0, 0.6, 0.8), 2),      # rotation held
    ([0], (0.0, 0.0, 1.0), 4),            # x held: the general solve
])
def test_schur_inertia_equals_effective_inertia(held, normal, q):
    rng = np.random.default_rng(len(held))
    Lambda_inv = random_spd(rng, 6, 50.0)
    Lambda = np.linalg.inv(Lambda_inv)
    n = np.array(normal)
    S_axes = np.eye(6)[:, held]
    Q = controller._free_basis(S_axes, n)
    assert Q.shape[1] == q
    P = np.column_stack([np.concatenate([n, np.zeros(3)]), Q])
    G = (P.T @ Lambda @ P).ravel(order="F").tolist()
    # Held directions with (n, 0) projected out, orthonormal (paper order).
    n6 = np.concatenate([n, np.zeros(3)])
    S = scipy.linalg.orth(S_axes - np.outer(n6, n6 @ S_axes))
    np.testing.assert_allclose(controller._schur_inertia(G),
                               effective_inertia(Lambda_inv, n, S),
                               rtol=1e-10)


def test_tcp_state_is_drakes_pose_and_velocity(plant, q_start):
    rng = np.random.default_rng(5)
    q = q_start + 0.1 * rng.standard_normal(7)
    v = rng.standard_normal(7)
    controller = ImpactAwareComplianceController(plant, ImpactAwareParams())
    context = controller.CreateDefaultContext()
    controller.get_input_port(0).FixValue(context, np.concatenate([q, v]))
    tcp_state = controller.EvalUniquePeriodicDiscreteUpdate(
        context).get_vector(2).value()
    assert tcp_state.shape == (TCP_STATE_SIZE,)
    plant_context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(plant_context, np.concatenate([q, v]))
    tcp = robot.GetTcpFrame(plant)
    X_WT = tcp.CalcPoseInWorld(plant_context)
    V_WT = tcp.CalcSpatialVelocityInWorld(plant_context)
    np.testing.assert_allclose(tcp_state[:3], X_WT.translation(), atol=1e-12)
    np.testing.assert_allclose(tcp_state[3:6], V_WT.translational(),
                               atol=1e-12)
    np.testing.assert_allclose(tcp_state[6:9], V_WT.rotational(), atol=1e-12)
    np.testing.assert_allclose(tcp_state[9:],
                               X_WT.rotation().matrix().ravel(), atol=1e-12)


def gravity_torque(plant, q):
    """g(q) from Drake's inverse dynamics at rest (the torque that holds
    the arm still)."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    forces = MultibodyForces(plant)
    plant.CalcForceElementsContribution(context, forces)
    return plant.CalcInverseDynamics(context, np.zeros(7), forces)


def test_fault_falls_back_to_gravity_of_last_valid_q_and_recovers(
        plant, q_start):
    params = ImpactAwareParams(null_space_damping=0.7)
    controller = ImpactAwareComplianceController(plant, params)
    context = controller.CreateDefaultContext()
    port = controller.get_input_port(0)
    v = np.linspace(-0.2, 0.2, 7)
    port.FixValue(context, np.concatenate([q_start, v]))
    context.SetDiscreteState(
        controller.EvalUniquePeriodicDiscreteUpdate(context))

    bad = np.concatenate([q_start + 0.3, v])
    bad[2], bad[9] = math.nan, math.inf
    port.FixValue(context, bad)
    values = controller.EvalUniquePeriodicDiscreteUpdate(context)
    v_finite = np.where(np.isfinite(bad[7:]), bad[7:], 0.0)
    np.testing.assert_allclose(
        values.get_vector(0).value(),
        gravity_torque(plant, q_start) - 0.7 * v_finite, atol=1e-9)
    diag = dict(zip(DIAGNOSTICS, values.get_vector(1).value()))
    assert diag["fault"] == 1.0 and math.isnan(diag["zeta"])
    assert np.all(np.isnan(values.get_vector(2).value()))

    context.SetDiscreteState(values)
    port.FixValue(context, np.concatenate([q_start, v]))
    diag = dict(zip(DIAGNOSTICS, controller.EvalUniquePeriodicDiscreteUpdate(
        context).get_vector(1).value()))
    assert diag["fault"] == 0.0


def test_clip_and_rate_limit(plant, q_start):
    """A fast approach to a near plane saturates the joints: the command is
    the effort limit there, within it elsewhere; with a rate limit each
    joint moves at most rate·T from the previous command."""
    effort = robot.Fr3Limits.from_plant(plant).effort
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q_start)
    p = robot.GetTcpFrame(plant).CalcPoseInWorld(context).translation()
    plane = Hyperplane([0.0, 0.0, 1.0], p - [0.0, 0.0, 0.01])
    J = robot.tcp_jacobian(plant, context)
    v = np.linalg.pinv(J) @ np.array([0.0, 0.0, -1.5, 0.0, 0.0, 0.0])
    x = np.concatenate([q_start, v])

    controller = ImpactAwareComplianceController(
        plant, ImpactAwareParams(surfaces=(plane,), p_ths=0.2))
    ctx = controller.CreateDefaultContext()
    controller.get_input_port(0).FixValue(ctx, x)
    values = controller.EvalUniquePeriodicDiscreteUpdate(ctx)
    tau = values.get_vector(0).value()
    diag = dict(zip(DIAGNOSTICS, values.get_vector(1).value()))
    assert diag["saturated"] == 1.0 and diag["d_star"] > 0
    assert np.all(np.abs(tau) <= effort)
    assert np.any(np.abs(tau) == effort)

    rate, period = 1000.0, 0.001
    limited = ImpactAwareComplianceController(plant, ImpactAwareParams(
        surfaces=(plane,), p_ths=0.2, torque_rate_limit=rate, period=period))
    ctx = limited.CreateDefaultContext()
    limited.get_input_port(0).FixValue(ctx, x)
    tau_prev = np.full(7, 0.5)
    ctx.SetDiscreteState(0, tau_prev)
    tau = limited.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).value()
    step = np.abs(tau - tau_prev)
    assert np.all(step <= rate * period + 1e-12)
    assert np.any(np.isclose(step, rate * period))


@pytest.mark.parametrize("q_free", [0, 1, 2, 3])
def test_schur_and_coefficients_equal_a_linear_solve(q_free):
    """The closed forms against numpy for q = 0–3 free directions."""
    rng = np.random.default_rng(q_free)
    m = 1 + q_free
    A = rng.standard_normal((m, m))
    G = A @ A.T + m * np.eye(m)
    rho, c = controller._schur_and_coefficients(G.ravel("F").tolist())
    c_ref = np.linalg.solve(G[1:, 1:], G[1:, 0]) if q_free else np.zeros(0)
    np.testing.assert_allclose(c, c_ref, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(rho, G[0, 0] - G[0, 1:] @ c_ref, rtol=1e-12)
    np.testing.assert_allclose(
        rho, controller._schur_inertia(G.ravel("F").tolist()), rtol=1e-12)

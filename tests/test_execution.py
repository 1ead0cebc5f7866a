"""PD+ execution: the control law against Drake's inverse dynamics, and
tracking of a feasible reference in simulation."""

import numpy as np
import pytest
from pydrake.multibody.tree import MultibodyForces
from scipy.interpolate import CubicSpline

from kinteach_drake import execute, robot
from kinteach_drake.plan import Trajectory


@pytest.fixture(scope="module")
def plant():
    return robot.MakeFr3Plant()


def pd_plus_torque(controller, x, reference):
    context = controller.CreateDefaultContext()
    controller.GetInputPort("fr3.state").FixValue(context, x)
    controller.GetInputPort("reference").FixValue(context, reference)
    return controller.EvalUniquePeriodicDiscreteUpdate(context) \
        .get_vector(0).value().copy()


@pytest.mark.parametrize("seed", range(3))
def test_on_the_reference_pd_plus_is_inverse_dynamics(plant, seed):
    rng = np.random.default_rng(seed)
    q = robot.FR3_READY_Q + 0.3 * rng.standard_normal(7)
    v = 1.0 * rng.standard_normal(7)
    a = 2.0 * rng.standard_normal(7)
    controller = execute.JointPdPlusController(plant)
    tau = pd_plus_torque(controller, np.concatenate([q, v]),
                         np.concatenate([q, v, a]))
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    plant.SetVelocities(context, v)
    forces = MultibodyForces(plant)  # none: M(q)a + C(q, v)v by Newton–Euler
    tau_id = plant.CalcInverseDynamics(context, a, forces) \
        - plant.CalcGravityGeneralizedForces(context)
    np.testing.assert_allclose(tau, np.clip(tau_id, -controller._effort,
                                            controller._effort), atol=1e-8)


def test_feedback_terms(plant):
    controller = execute.JointPdPlusController(plant, kp=np.full(7, 10.0),
                                               kd=np.full(7, 2.0))
    q = robot.FR3_READY_Q
    base = pd_plus_torque(controller, np.concatenate([q, np.zeros(7)]),
                          np.concatenate([q, np.zeros(14)]))
    shifted = pd_plus_torque(
        controller, np.concatenate([q, np.zeros(7)]),
        np.concatenate([q + 0.01, np.full(7, 0.1), np.zeros(7)]))
    # Kp·0.01 + Kd·0.1 plus C(q, 0)·q̇_ref = 0 at rest.
    np.testing.assert_allclose(shifted - base, 0.1 + 0.2, atol=1e-9)


def test_tracks_a_smooth_reference_within_a_millirad(plant):
    t = np.arange(3001) / 1000.0
    amplitude = np.array([0.3, 0.2, 0.3, 0.3, 0.4, 0.3, 0.5])
    omega = 2 * np.pi * np.array([0.3, 0.4, 0.35, 0.5, 0.6, 0.45, 0.7])
    envelope = np.sin(np.pi * t / t[-1]) ** 2  # starts and ends at rest
    q = robot.FR3_READY_Q + amplitude * np.sin(omega * t[:, None]) \
        * envelope[:, None]
    spline = CubicSpline(t, q, axis=0)
    reference = Trajectory(t=t, q=q, dq=spline(t, 1), ddq=spline(t, 2))
    logs = execute.SimulateExecution(reference, environment=None,
                                     settle=0.2)
    error = execute.tracking_error(logs)
    # The model's joint damping (0.1 / 0.03 N·m·s/rad) is not fed forward:
    # it leaves a lag of about D·q̇/Kp, largest on joint 7 (≈ 2 mrad).
    velocity = np.abs(reference.dq).max(axis=0)
    lag_bound = np.max(np.array([0.1] * 4 + [0.03] * 3) * velocity
                       / np.array(execute.DEFAULT_KP))
    assert error["max_rad"] < 2 * lag_bound + 1e-3
    assert error["rms_rad"] < 1e-3


def test_bad_gains_are_refused(plant):
    with pytest.raises(ValueError, match="kp"):
        execute.JointPdPlusController(plant, kp=np.full(6, 1.0))
    with pytest.raises(ValueError, match="kd"):
        execute.JointPdPlusController(plant, kd=np.full(7, -1.0))

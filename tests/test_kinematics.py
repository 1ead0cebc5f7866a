"""Kinematic helpers: bad input is refused with a ValueError naming the
argument (it would otherwise reach Drake, which exits the process)."""

import numpy as np
import pytest

from kinteach_drake import robot


@pytest.fixture(scope="module")
def plant():
    return robot.MakeFr3Plant(with_tool=True)


def test_ik_then_velocity_gives_the_requested_tcp_velocity(plant):
    q = robot.solve_tcp_pose(plant, [0.45, 0.0, 0.35])
    v = robot.joint_velocity_for_tcp_velocity(plant, q, [0.0, 0.0, -0.5])
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    np.testing.assert_allclose(
        robot.tcp_jacobian(plant, context) @ v,
        [0.0, 0.0, -0.5, 0.0, 0.0, 0.0], atol=1e-9)


@pytest.mark.parametrize("call, name", [
    (lambda p: robot.solve_tcp_pose(p, [0.4, 0.0]), "p_WT"),
    (lambda p: robot.solve_tcp_pose(p, [0.4, 0.0, np.nan]), "p_WT"),
    (lambda p: robot.solve_tcp_pose(p, [0.4, 0.0, 0.3],
                                    q_guess=np.zeros(6)), "q_guess"),
    (lambda p: robot.solve_tcp_pose(p, [0.4, 0.0, 0.3], R_WT="down"),
     "R_WT"),
    (lambda p: robot.solve_tcp_pose(p, [0.4, 0.0, 0.3], tol=0.0),
     "tol"),
    (lambda p: robot.solve_tcp_pose(p, [0.4, 0.0, 0.3],
                                    max_iterations=0), "max_iterations"),
    (lambda p: robot.joint_velocity_for_tcp_velocity(
        p, np.zeros(6), [0.0, 0.0, 1.0]), "q"),
    (lambda p: robot.joint_velocity_for_tcp_velocity(
        p, robot.FR3_READY_Q, [0.0, np.inf, 1.0]), "v_WT"),
    (lambda p: robot.joint_velocity_for_tcp_velocity(
        p, robot.FR3_READY_Q, [0.0, 0.0, 1.0], w_WT=[1.0]), "w_WT"),
])
def test_bad_input_is_refused(plant, call, name):
    with pytest.raises(ValueError, match=f"^{name}:"):
        call(plant)

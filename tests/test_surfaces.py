"""Surfaces: the distance, rate and normal the controller sees."""

import numpy as np
import pytest

from kinteach_drake import robot, teach
from kinteach_drake.teach import Hyperplane, tangent_plane_above_cylinder


def test_hyperplane_distance_rate_and_normal():
    n = np.array([0.0, 0.6, 0.8])
    plane = Hyperplane(n, [0.1, 0.2, 0.3])
    p = np.array([0.1, 0.2, 0.3]) + 0.05 * n + np.array([0.0, 0.8, -0.6])
    zeta, zeta_dot, normal = plane.evaluate(p, np.array([1.0, -2.0, 0.5]))
    assert zeta == pytest.approx(0.05, abs=1e-15)
    assert zeta_dot == pytest.approx(-1.2 + 0.4)
    np.testing.assert_array_equal(normal, n)


@pytest.mark.parametrize("normal,match", [
    ([0.0, 0.0, 0.0], "non-zero"),
    ([0.0, 0.0, 2.0], "unit length"),
    ([0.0, np.nan, 1.0], "finite"),
    ([0.0, 1.0], "3 numbers"),
    ("up", "3 numbers"),
])
def test_bad_normals_are_refused(normal, match):
    with pytest.raises(ValueError, match=f"normal: .*{match}"):
        Hyperplane(normal, [0.0, 0.0, 0.0])


def test_bad_point_is_refused():
    with pytest.raises(ValueError, match="point"):
        Hyperplane([0.0, 0.0, 1.0], [0.0, np.inf, 0.0])


def test_tangent_plane_above_the_pipe_is_zero_at_touch_down():
    plane = teach.pipe_surface()
    top = robot.PIPE_AXIS_POINT + [0.0, 0.0, robot.PIPE_RADIUS]
    tip_centre_at_contact = top + [0.0, 0.0, robot.TOOL_TIP_RADIUS]
    zeta, _, n = plane.evaluate(tip_centre_at_contact, np.zeros(3))
    assert zeta == pytest.approx(0.0, abs=1e-15)
    np.testing.assert_array_equal(n, [0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="radius"):
        tangent_plane_above_cylinder([0, 0, 0], -1.0)


def test_moved_plane_keeps_its_normal():
    plane = Hyperplane([0.0, 0.0, 1.0], [0.0, 0.0, 0.1]).moved([0, 0, 0.2])
    assert plane.evaluate(np.array([0.0, 0.0, 0.25]), np.zeros(3))[0] == \
        pytest.approx(0.05)

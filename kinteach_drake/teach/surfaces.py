"""Surfaces the impact-aware damping keeps the TCP from hitting fast.

The controller needs three numbers at the TCP: the signed distance ζ to the
surface (m, positive on the free side), its rate ζ̇ (m/s) and the unit normal
n (world frame, pointing into free space). Every surface kind implements
:meth:`Surface.evaluate`; the hyperplane is the first (paper §IV-B).
"""

from __future__ import annotations

import abc
import math

import numpy as np

from kinteach_drake.robot import is_real, unit_vector, world


def _finite_vector3(value, name: str) -> np.ndarray:
    try:
        vector = np.array(value, dtype=float).reshape(3)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name}: expected 3 numbers, got {value!r}") from None
    if not np.all(np.isfinite(vector)):
        raise ValueError(f"{name}: must be finite, got {vector}")
    return vector


class Surface(abc.ABC):
    """A surface in the world frame, seen from the TCP."""

    @abc.abstractmethod
    def evaluate(self, p_WT: np.ndarray, v_WT: np.ndarray
                 ) -> tuple[float, float, np.ndarray]:
        """Returns (ζ, ζ̇, n) for the TCP at ``p_WT`` (m) moving at ``v_WT``
        (m/s), both in the world frame: ζ the signed distance (m), ζ̇ = nᵀv
        (m/s) and n the unit normal (3,) pointing into free space."""


class Hyperplane(Surface):
    """The plane through ``point`` with unit ``normal`` (world frame, m).

    ζ = nᵀ(x − p), ζ̇ = nᵀẋ. The normal must be unit length: a non-unit
    normal is rejected rather than rescaled, since it would silently scale
    ζ and ζ̇ (and so the damping).
    """

    def __init__(self, normal, point):
        normal = unit_vector(normal, "normal")
        self.normal = normal
        self.point = _finite_vector3(point, "point")
        self._offset = float(normal @ self.point)
        self._n = tuple(float(c) for c in normal)

    def evaluate(self, p_WT, v_WT):
        nx, ny, nz = self._n
        zeta = nx * p_WT[0] + ny * p_WT[1] + nz * p_WT[2] - self._offset
        zeta_dot = nx * v_WT[0] + ny * v_WT[1] + nz * v_WT[2]
        return float(zeta), float(zeta_dot), self.normal

    def moved(self, point) -> "Hyperplane":
        """The same plane shifted to pass through ``point``."""
        return Hyperplane(self.normal, point)

    def __repr__(self):
        return f"Hyperplane(normal={self.normal.tolist()}, " \
               f"point={self.point.tolist()})"


def tangent_plane_above_cylinder(axis_point, radius: float, *,
                                 tip_radius: float = 0.0,
                                 up=(0.0, 0.0, 1.0)) -> Hyperplane:
    """The hyperplane tangent to the top of a horizontal cylinder (a pipe).

    ``axis_point`` is a point on the cylinder's axis (m), ``radius`` its
    radius (m). With ``tip_radius`` the plane is raised by the radius of the
    tool's spherical tip, so that ζ, measured at the tip centre (the TCP), is
    zero exactly when the tip touches the pipe (paper §VI-B uses the tangent
    plane at the top of the pipe).
    """
    if not (is_real(radius) and math.isfinite(radius) and radius > 0):
        raise ValueError(f"radius: must be a positive length, got {radius}")
    if not (is_real(tip_radius) and math.isfinite(tip_radius)
            and tip_radius >= 0):
        raise ValueError(
            f"tip_radius: must be a length ≥ 0, got {tip_radius}")
    up = _finite_vector3(up, "up")
    if not np.linalg.norm(up) > 0.0:
        raise ValueError("up: must be a non-zero 3-vector (the upward "
                         "direction, world frame)")
    up = up / np.linalg.norm(up)
    top = _finite_vector3(axis_point, "axis_point") + (radius + tip_radius) * up
    return Hyperplane(up, top)


def pipe_surface() -> Hyperplane:
    """The damping surface of the pipe task: the plane tangent to the top
    of the pipe, raised by the tool-tip radius (ζ = 0 at touch-down)."""
    return tangent_plane_above_cylinder(
        world.PIPE_AXIS_POINT, world.PIPE_RADIUS,
        tip_radius=world.TOOL_TIP_RADIUS)


def table_surface() -> Hyperplane:
    """The damping surface of the table: its top raised by the tip radius."""
    return Hyperplane([0.0, 0.0, 1.0],
                      world.TABLE_CENTER + [0.0, 0.0, world.TOOL_TIP_RADIUS])

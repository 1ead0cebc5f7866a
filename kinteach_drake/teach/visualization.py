"""Meshcat decorations: the damping region over a surface, its normal, and
the impact-aware damping force as an arrow while it acts."""

from __future__ import annotations

import math

import numpy as np
from pydrake.geometry import (Box, Capsule, Cylinder, Ellipsoid,
                              MeshcatCone, Rgba, Sphere)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from kinteach_drake.teach.controller import (DIAGNOSTICS, TCP_STATE_SIZE,
                                             Diagnostics)
from kinteach_drake.teach.surfaces import Hyperplane

REGION_COLOR = Rgba(0.2, 0.6, 1.0, 0.18)
NORMAL_COLOR = Rgba(0.1, 0.3, 0.9, 1.0)
FORCE_COLOR = Rgba(0.95, 0.35, 0.1, 1.0)


def _frame_along(normal, origin) -> RigidTransform:
    """A pose whose z axis is ``normal``, at ``origin``."""
    return RigidTransform(RotationMatrix.MakeFromOneVector(normal, 2),
                          np.asarray(origin, dtype=float))


def _set_arrow(meshcat, path, length, radius, color):
    """An arrow along +z of ``path`` from 0 to ``length`` (m)."""
    head = min(0.3 * length, 4 * radius)
    meshcat.SetObject(f"{path}/shaft", Cylinder(radius, length - head), color)
    meshcat.SetTransform(f"{path}/shaft",
                         RigidTransform([0, 0, 0.5 * (length - head)]))
    meshcat.SetObject(f"{path}/head", MeshcatCone(head, 2.5 * radius,
                                                  2.5 * radius), color)
    # MeshcatCone points along −z from its tip: flip it onto the shaft.
    meshcat.SetTransform(f"{path}/head", RigidTransform(
        RotationMatrix.MakeXRotation(math.pi), [0, 0, length]))


def DrawDampingRegion(meshcat, surface, p_ths: float, *, center=None,
                      extent: float = 0.6, path: str = "/damping_region"):
    """A translucent slab of thickness ``p_ths`` (m) over a hyperplane, and
    its normal as an arrow. ``center`` (m, default: the plane's point)
    places the ``extent``-wide square slab."""
    if not isinstance(surface, Hyperplane):
        raise ValueError("surface: only Hyperplane regions can be drawn")
    n = surface.normal
    center = surface.point if center is None else np.asarray(center, float)
    # Project the centre onto the plane.
    center = center - (n @ (center - surface.point)) * n
    X = _frame_along(n, center)
    meshcat.SetObject(f"{path}/slab", Box(extent, extent, p_ths),
                      REGION_COLOR)
    meshcat.SetTransform(f"{path}/slab",
                         X.multiply(RigidTransform([0, 0, 0.5 * p_ths])))
    _set_arrow(meshcat, f"{path}/normal", 0.12, 0.004, NORMAL_COLOR)
    meshcat.SetTransform(f"{path}/normal",
                         X.multiply(RigidTransform([0.45 * extent, 0, 0])))


def DrawSceneRegion(meshcat, geometry, p_ths: float, *,
                    path: str = "/damping_region/scene") -> bool:
    """The damping region of a marked scene geometry (a
    ``teach.SceneGeometry`` of a body welded to the world): where the TCP
    is within p_ths (m) of the surface, the shape grown by p_ths plus the
    tool tip's radius, drawn translucent at its pose. Returns False (and
    draws nothing) for a geometry on a moving body or a half space, whose
    regions are not drawn."""
    if geometry.moving or geometry.shape == "HalfSpace":
        return False
    grow = p_ths + geometry.tip_radius
    shape = geometry.shape_object
    if geometry.shape == "Sphere":
        region = Sphere(shape.radius() + grow)
    elif geometry.shape == "Cylinder":
        region = Cylinder(shape.radius() + grow, shape.length() + 2 * grow)
    elif geometry.shape == "Capsule":
        region = Capsule(shape.radius() + grow, shape.length())
    elif geometry.shape == "Box":
        region = Box(shape.width() + 2 * grow, shape.depth() + 2 * grow,
                     shape.height() + 2 * grow)
    elif geometry.shape == "Ellipsoid":  # a close outer envelope
        region = Ellipsoid(shape.a() + grow, shape.b() + grow,
                           shape.c() + grow)
    else:
        return False
    meshcat.SetObject(path, region, REGION_COLOR)
    meshcat.SetTransform(path, geometry.X_WB.multiply(geometry.X_BG))
    return True


class DampingForceArrow(LeafSystem):
    """Draws f_IMP as an arrow at the TCP along the surface normal while the
    damping acts (hidden otherwise); 1 N ↦ ``scale`` m. The normal is the
    nearest surface's from the diagnostics (``normal`` until one is known).
    Reads the controller's ``diagnostics`` and ``tcp_state``; publishes at
    ``period`` s, into the Meshcat recording when one is running."""

    def __init__(self, meshcat, normal, *, scale: float = 0.01,
                 period: float = 1 / 30, path: str = "/damping_force"):
        LeafSystem.__init__(self)
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period: must be > 0 s, got {period!r}")
        self._meshcat, self._path = meshcat, path
        self._normal = np.asarray(normal, dtype=float)
        self._scale = scale
        self._R = RotationMatrix.MakeFromOneVector(self._normal, 2)
        self._diagnostics = self.DeclareVectorInputPort("diagnostics",
                                                        len(DIAGNOSTICS))
        self._tcp = self.DeclareVectorInputPort("tcp_state", TCP_STATE_SIZE)
        _set_arrow(meshcat, f"{path}/arrow", 1.0, 0.03, FORCE_COLOR)
        meshcat.SetProperty(path, "visible", False)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)

    def _publish(self, context):
        diag = Diagnostics(self._diagnostics.Eval(context))
        tcp = self._tcp.Eval(context)
        force = float(diag.f_imp)
        t = context.get_time()
        visible = math.isfinite(force) and force > 1e-3
        self._meshcat.SetProperty(self._path, "visible", visible, t)
        if visible:
            length = max(force * self._scale, 1e-3)
            n = np.array([diag.n_x, diag.n_y, diag.n_z])
            R = self._R if not np.all(np.isfinite(n)) else \
                RotationMatrix.MakeFromOneVector(n, 2)
            # Scale the unit arrow along its axis; thinner with length.
            X = RigidTransform(R, tcp[:3])
            self._meshcat.SetTransform(self._path, X, t)
            self._meshcat.SetProperty(f"{self._path}/arrow", "scale",
                                      [0.2, 0.2, length], t)

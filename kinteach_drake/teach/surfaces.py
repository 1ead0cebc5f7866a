"""Surfaces the impact-aware damping keeps the TCP from hitting fast.

The controller needs three numbers at the TCP: the signed distance ζ to the
surface (m, positive on the free side), its rate ζ̇ (m/s) and the unit normal
n (world frame, pointing into free space). Analytic surfaces implement
:meth:`Surface.evaluate`; the hyperplane is the paper's (§IV-B). A
:class:`SceneSurface` marks geometries of the simulated scene instead: their
ζ, n and ζ̇ = nᵀ(v_TCP − v_S) come from SceneGraph's point queries
(:class:`SceneQuery`), for curved, several and moving surfaces.
"""

from __future__ import annotations

import abc
import dataclasses
import math

import numpy as np

from kinteach_drake.robot import is_real, unit_vector, world

# The shapes a SceneSurface may mark: those whose signed distance to a point
# Drake computes exactly (to ~1e-14 m; the ellipsoid iteratively, ~3e-5 m)
# with a gradient that is continuous outside the shape. Meshes are refused:
# their point query is only defined for closed, well-formed OBJ or VTK
# meshes, and a non-convex one has a discontinuous gradient outside.
SCENE_SHAPES = ("Sphere", "Box", "Cylinder", "Capsule", "Ellipsoid",
                "HalfSpace")
SCENE_QUERIES = ("private", "shared")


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

    #: True for surfaces whose ζ, ζ̇ and n come from the scene (SceneGraph)
    #: rather than from :meth:`evaluate`.
    from_scene = False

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


class SceneSurface(Surface):
    """Marks every collision geometry of the model instance named
    ``model_instance`` in the teaching plant as a damping surface.

    Geometries are marked by model instance (the name an SDF's ``<model>``
    or ``robot.world.AddSceneObject`` gives): all proximity geometries of
    all its bodies, each one surface (so a corner built of two walls is two
    surfaces). For the TCP point T at every update the controller gets, per
    marked geometry G within the query threshold p_ths + ``tip_radius``:
    ζ = φ_G(p_WT) − tip_radius (m), φ_G Drake's signed distance, so that
    ζ = 0 when the tool's spherical tip touches; n = ∇φ_G (unit, world,
    pointing into free space, also when T is inside G); and
    ζ̇ = nᵀ(v_WT − v_WS) (m/s), v_WS the velocity of G's point nearest to
    T (zero for a geometry welded to the world). Shapes: ``SCENE_SHAPES``.

    Its ζ, ζ̇ and n come from SceneGraph (see :class:`SceneQuery`), so
    :meth:`evaluate` is not available; give the surface to
    ``ImpactAwareComplianceController`` with the plant's ``scene_graph``
    (``MakeTeachingDiagram`` does).
    """

    from_scene = True

    def __init__(self, model_instance: str, *,
                 tip_radius: float = world.TOOL_TIP_RADIUS):
        if not isinstance(model_instance, str) or not model_instance:
            raise ValueError(
                "model_instance: expected the name of a model instance of "
                f"the plant (e.g. 'pipe'), got {model_instance!r}")
        if not (is_real(tip_radius) and math.isfinite(tip_radius)
                and tip_radius >= 0):
            raise ValueError(
                f"tip_radius: must be a length ≥ 0 (m), got {tip_radius!r}")
        self.model_instance = model_instance
        self.tip_radius = float(tip_radius)

    def evaluate(self, p_WT, v_WT):
        raise ValueError(
            f"SceneSurface({self.model_instance!r}): its distance comes from "
            "SceneGraph; give it to ImpactAwareComplianceController with "
            "scene_graph= (MakeTeachingDiagram does)")

    def geometries(self, plant, scene_graph) -> tuple["SceneGeometry", ...]:
        """The marked geometries in ``plant`` (registered with
        ``scene_graph``). ValueError for a name that matches no model
        instance, a model without collision geometry or a shape outside
        ``SCENE_SHAPES``."""
        name = self.model_instance
        if not plant.HasModelInstanceNamed(name):
            known = _instance_names(plant)
            raise ValueError(
                f"surfaces: SceneSurface({name!r}) matches no model instance "
                f"of the plant; its model instances are {known}")
        instance = plant.GetModelInstanceByName(name)
        inspector = scene_graph.model_inspector()
        context = plant.CreateDefaultContext()
        found = []
        for index in plant.GetBodyIndices(instance):
            body = plant.get_body(index)
            moving = not plant.IsAnchored(body)
            X_WB = plant.EvalBodyPoseInWorld(context, body)
            for geometry_id in plant.GetCollisionGeometriesForBody(body):
                shape_object = inspector.GetShape(geometry_id)
                shape = type(shape_object).__name__
                geometry_name = inspector.GetName(geometry_id)
                if shape not in SCENE_SHAPES:
                    raise ValueError(
                        f"surfaces: SceneSurface({name!r}): geometry "
                        f"{geometry_name!r} is a {shape}, which the scene "
                        f"law does not support; mark only {SCENE_SHAPES} "
                        "(approximate a mesh by primitives)")
                found.append(SceneGeometry(
                    geometry_id=geometry_id, name=geometry_name, shape=shape,
                    shape_object=shape_object.Clone(), body=body,
                    moving=moving,
                    X_BG=inspector.GetPoseInFrame(geometry_id),
                    X_WB=X_WB, tip_radius=self.tip_radius))
        if not found:
            raise ValueError(
                f"surfaces: SceneSurface({name!r}): the model instance has "
                "no collision geometry to mark")
        return tuple(found)

    def __repr__(self):
        return (f"SceneSurface({self.model_instance!r}, "
                f"tip_radius={self.tip_radius!r})")


def _instance_names(plant):
    from pydrake.multibody.tree import ModelInstanceIndex
    return sorted(plant.GetModelInstanceName(ModelInstanceIndex(i))
                  for i in range(plant.num_model_instances()))


@dataclasses.dataclass(frozen=True)
class SceneGeometry:
    """One geometry a :class:`SceneSurface` marks: its SceneGraph id and
    scoped name, Drake's shape type and a copy of the shape, the plant body
    it belongs to, whether that body moves (is not welded to the world),
    its pose X_BG in the body frame, the body's default pose X_WB (its
    pose, for a welded body), and the tool-tip radius subtracted from its
    distance (m)."""

    geometry_id: object
    name: str
    shape: str
    shape_object: object
    body: object
    moving: bool
    X_BG: object
    X_WB: object
    tip_radius: float


class SceneQuery:
    """ζ, ζ̇ and n (see :class:`SceneSurface`) of the marked geometries
    within ``threshold`` − tip radius of the TCP, by SceneGraph's
    ``QueryObject.ComputeSignedDistanceToPoint(p_WT, threshold)``, where
    ``threshold`` is p_ths + tip radius (m): geometries farther away cost
    nothing.

    ``mode`` chooses the QueryObject (``SCENE_QUERIES``):

    * ``"private"`` (default): copies of the marked geometries in
      SceneGraphs of its own, made once: those welded to the world anchored
      at their world pose, those of each moving body anchored at their pose
      in the body frame B, queried at p_BT = X_WB⁻¹p_WT (a signed distance
      does not change under a rigid motion) and turned back into the world
      frame. No pose update of the teaching scene is needed, and the query
      returns marked geometries only.
    * ``"shared"``: the teaching diagram's SceneGraph, through its query
      output port (an abstract input of the controller): the query also
      returns the arm's own geometries near the TCP, which are skipped.

    Moving bodies' poses X_WB and spatial velocities V_WB come from the
    plant's state (``scene_state``, the plant's full state) in a context of
    the plant kept for this, in both modes.
    """

    def __init__(self, plant, scene_graph, surfaces, threshold_margin: float,
                 *, mode: str = "private"):
        if mode not in SCENE_QUERIES:
            raise ValueError(
                f"scene_query: must be one of {SCENE_QUERIES}, got {mode!r}")
        self.mode = mode
        self.margin = float(threshold_margin)
        self.geometries = tuple(g for s in surfaces
                                for g in s.geometries(plant, scene_graph))
        radii = {g.tip_radius for g in self.geometries}
        if len(radii) != 1:
            raise ValueError(
                "surfaces: every SceneSurface must use the same tip_radius "
                f"(the tool's), got {sorted(radii)}")
        self.tip_radius = radii.pop()
        self.threshold = self.margin + self.tip_radius
        moving_bodies = []
        for g in self.geometries:
            if g.moving and all(b.index() != g.body.index()
                                for b in moving_bodies):
                moving_bodies.append(g.body)
        self.moves = bool(moving_bodies)
        self._plant = plant
        self._context = plant.CreateDefaultContext() if self.moves else None
        self.num_states = plant.num_multibody_states()
        self._groups = []  # (body or None, query object, scene refs)
        self._by_id = {}  # shared mode: GeometryId -> body or None
        if mode == "private":
            static = [g for g in self.geometries if not g.moving]
            if static:
                self._groups.append((None, *_private_scene(
                    static, lambda g: g.X_WB.multiply(g.X_BG))))
            for body in moving_bodies:
                mine = [g for g in self.geometries
                        if g.moving and g.body.index() == body.index()]
                self._groups.append((body, *_private_scene(
                    mine, lambda g: g.X_BG)))
        else:
            for g in self.geometries:
                self._by_id[g.geometry_id] = g.body if g.moving else None

    def evaluate(self, p_WT, v_WT, query=None, state=None) -> list:
        """[(ζ m, ζ̇ m/s, (n_x, n_y, n_z), moving), ...] of the marked
        geometries within the threshold, for the TCP at ``p_WT`` (m) moving
        at ``v_WT`` (m/s), world frame; ``moving``: the geometry is on a
        body that moves (ζ̇ is then the relative approach speed).
        ``query`` is the teaching scene's QueryObject (shared mode),
        ``state`` the plant's state (when a marked body moves)."""
        tip, threshold = self.tip_radius, self.threshold
        vx, vy, vz = v_WT.tolist()
        if self.mode == "private" and not self.moves:  # the common case
            out = []
            for result in self._groups[0][1].ComputeSignedDistanceToPoint(
                    p_WT, threshold):
                nx, ny, nz = result.grad_W.tolist()
                out.append((result.distance - tip,
                            nx * vx + ny * vy + nz * vz, (nx, ny, nz),
                            False))
            return out
        out = []
        px, py, pz = p_WT.tolist()
        motion = {}
        if self.moves:
            self._plant.SetPositionsAndVelocities(self._context, state)
        if self.mode == "shared":
            by_id = self._by_id
            for result in query.ComputeSignedDistanceToPoint(p_WT, threshold):
                key = result.id_G
                if key not in by_id:
                    continue  # the arm's own geometry
                d = result.distance
                nx, ny, nz = result.grad_W.tolist()
                body = by_id[key]
                sx = sy = sz = 0.0
                if body is not None:
                    sx, sy, sz = self._point_velocity(
                        motion, body, px - d * nx, py - d * ny, pz - d * nz)
                out.append((d - tip, nx * (vx - sx) + ny * (vy - sy)
                            + nz * (vz - sz), (nx, ny, nz),
                            body is not None))
            return out
        for body, query_object, _ in self._groups:
            if body is None:
                for result in query_object.ComputeSignedDistanceToPoint(
                        p_WT, threshold):
                    nx, ny, nz = result.grad_W.tolist()
                    out.append((result.distance - tip,
                                nx * vx + ny * vy + nz * vz, (nx, ny, nz),
                                False))
                continue
            R, p_WB, w, v_WB = self._motion(motion, body)
            # p_BT = R_WBᵀ(p_WT − p_WB)
            dx, dy, dz = px - p_WB[0], py - p_WB[1], pz - p_WB[2]
            p_B = np.array([R[0][0] * dx + R[1][0] * dy + R[2][0] * dz,
                            R[0][1] * dx + R[1][1] * dy + R[2][1] * dz,
                            R[0][2] * dx + R[1][2] * dy + R[2][2] * dz])
            for result in query_object.ComputeSignedDistanceToPoint(
                    p_B, threshold):
                d = result.distance
                gx, gy, gz = result.grad_W.tolist()  # in B: its "world"
                nx = R[0][0] * gx + R[0][1] * gy + R[0][2] * gz
                ny = R[1][0] * gx + R[1][1] * gy + R[1][2] * gz
                nz = R[2][0] * gx + R[2][1] * gy + R[2][2] * gz
                # Velocity of the nearest point N = T − d·n, fixed in B.
                rx, ry, rz = dx - d * nx, dy - d * ny, dz - d * nz
                sx = v_WB[0] + w[1] * rz - w[2] * ry
                sy = v_WB[1] + w[2] * rx - w[0] * rz
                sz = v_WB[2] + w[0] * ry - w[1] * rx
                out.append((d - tip, nx * (vx - sx) + ny * (vy - sy)
                            + nz * (vz - sz), (nx, ny, nz), True))
        return out

    def _motion(self, cache, body):
        """(R_WB rows, p_WB, ω_WB, v_WBo) of a moving body, from the plant
        state set for this update (once per body and update)."""
        found = cache.get(body.index())
        if found is None:
            X = self._plant.EvalBodyPoseInWorld(self._context, body)
            V = self._plant.EvalBodySpatialVelocityInWorld(self._context,
                                                           body)
            found = cache[body.index()] = (
                X.rotation().matrix().tolist(), X.translation().tolist(),
                V.rotational().tolist(), V.translational().tolist())
        return found

    def _point_velocity(self, cache, body, x, y, z):
        """The world velocity (m/s) of the point (x, y, z) of a moving
        body."""
        _, p, w, v = self._motion(cache, body)
        rx, ry, rz = x - p[0], y - p[1], z - p[2]
        return (v[0] + w[1] * rz - w[2] * ry, v[1] + w[2] * rx - w[0] * rz,
                v[2] + w[0] * ry - w[1] * rx)


def _private_scene(geometries, pose):
    """(a live QueryObject, the SceneGraph and context it reads) of a
    SceneGraph of its own holding copies of ``geometries``, each anchored at
    ``pose(geometry)``."""
    from pydrake.geometry import (GeometryInstance, ProximityProperties,
                                  SceneGraph)

    scene_graph = SceneGraph()
    source = scene_graph.RegisterSource("kinteach_scene_surfaces")
    for g in geometries:
        instance = GeometryInstance(pose(g), g.shape_object, g.name)
        instance.set_proximity_properties(ProximityProperties())
        scene_graph.RegisterAnchoredGeometry(source, instance)
    context = scene_graph.CreateDefaultContext()
    query = scene_graph.get_query_output_port().Eval(context)
    return query, (scene_graph, context)


def pipe_scene_surface() -> SceneSurface:
    """The pipe of the wiping task (models/pipe.sdf, a cylinder) as a scene
    surface: its real geometry, not the plane tangent to its top."""
    return SceneSurface("pipe")

"""Surfaces: the distance, rate and normal the controller sees — of a
hyperplane, and of geometries read from the scene (Drake's point query
against the closed forms, for fixed, moving and rotating bodies)."""

import numpy as np
import pytest
from pydrake.geometry import Box, HalfSpace, Mesh, ProximityProperties
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.framework import DiagramBuilder

from kinteach_drake import robot, teach
from kinteach_drake.experiments import surfaces as cases
from kinteach_drake.robot import world
from kinteach_drake.teach import (Hyperplane, SceneQuery, SceneSurface,
                                  tangent_plane_above_cylinder)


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


# -- surfaces read from the scene (SceneSurface, SceneQuery) ----------------

TIP = robot.TOOL_TIP_RADIUS


def scene_world(*objects, environment=None):
    """(plant, scene_graph, diagram, root context) of a teaching world."""
    builder = DiagramBuilder()
    plant, scene_graph = world.AddWorld(builder, environment,
                                        time_step=0.001, log_period=0.001,
                                        scene=objects)
    diagram = builder.Build()
    return plant, scene_graph, diagram, diagram.CreateDefaultContext()


def query_points(plant, scene_graph, context, names, points, velocities,
                 mode):
    """[(ζ, ζ̇, n)] of the single marked geometry at each point."""
    scene = SceneQuery(plant, scene_graph, [SceneSurface(n) for n in names],
                       1.0, mode=mode)
    query = scene_graph.get_query_output_port().Eval(
        scene_graph.GetMyContextFromRoot(context))
    state = plant.GetPositionsAndVelocities(
        plant.GetMyContextFromRoot(context))
    out = []
    for p, v in zip(points, velocities):
        results = scene.evaluate(np.asarray(p), np.asarray(v), query, state)
        assert len(results) == 1
        out.append(results[0])
    return out


def random_points(rng, center, spread, n=40):
    return np.asarray(center) + spread * rng.uniform(-1.0, 1.0, (n, 3))


R_TILT = RollPitchYaw(0.3, -0.2, 0.7).ToRotationMatrix()


@pytest.mark.parametrize("mode", ["private", "shared"])
@pytest.mark.parametrize("kind", ["sphere", "box", "cylinder", "half_space"])
def test_scene_distance_and_normal_equal_closed_forms(kind, mode):
    """Drake's point query, through SceneQuery, against the closed forms,
    at points outside and inside each shape (tilted, off the origin)."""
    center = np.array([0.5, -0.1, 0.2])
    if kind == "sphere":
        obj = world.sphere_object("thing", center, 0.07)
        closed = lambda p: cases.sphere_distance(p, center, 0.07)  # noqa
    elif kind == "box":
        obj = world.box_object("thing", center, (0.12, 0.08, 0.05), R_TILT)
        closed = lambda p: cases.box_distance(  # noqa: E731
            p, R_TILT.matrix(), center, (0.06, 0.04, 0.025))
    elif kind == "cylinder":
        axis = R_TILT.matrix()[:, 2]
        obj = world.cylinder_object("thing", center, axis, 0.05, 0.2)
        closed = lambda p: cases.cylinder_distance(  # noqa: E731
            p, center, axis, 0.05, 0.2)
    else:
        normal = R_TILT.matrix()[:, 2]
        obj = world.SceneObject("thing", ((HalfSpace(), RigidTransform()),),
                                RigidTransform(R_TILT, center))
        closed = lambda p: cases.half_space_distance(  # noqa: E731
            p, normal, center)
    plant, scene_graph, _, context = scene_world(obj)
    rng = np.random.default_rng(len(kind))
    spread = {"sphere": 0.15, "box": 0.07, "cylinder": 0.1}.get(kind, 0.15)
    points = random_points(rng, center, spread)
    velocities = rng.standard_normal((len(points), 3))
    got = query_points(plant, scene_graph, context, ["thing"], points,
                       velocities, mode)
    phi, grad = closed(points)
    assert np.any(phi < 0) and np.any(phi > 0)  # inside and outside
    zeta = np.array([g[0] for g in got])
    n = np.array([g[2] for g in got])
    np.testing.assert_allclose(zeta, phi - TIP, atol=1e-12)
    # The gradient is undefined where two features are equally near; away
    # from such points it is the closed form's.
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(n, grad, atol=1e-9)
    np.testing.assert_allclose([g[1] for g in got],
                               np.sum(grad * velocities, axis=1), atol=1e-9)
    assert not any(g[3] for g in got)  # a fixed geometry


def plate_motion_constant(speed):
    from pydrake.trajectories import PiecewisePolynomial
    return PiecewisePolynomial.FirstOrderHold([0.0, 10.0],
                                              [[0.0, 10.0 * speed]])


@pytest.mark.parametrize("mode", ["private", "shared"])
def test_moving_plate_rate_is_relative(mode):
    """ζ̇ = nᵀ(v_TCP − v_S): the plate's own velocity counts."""
    normal = np.array([0.0, 0.6, 0.8])
    center = np.array([0.45, 0.0, 0.1])
    plate = world.moving_plate_object("plate", center, normal, (0.3, 0.2),
                                      plate_motion_constant(0.2))
    plant, scene_graph, _, context = scene_world(plate)
    plant_context = plant.GetMyMutableContextFromRoot(context)
    joint = plant.GetJointByName("plate_slide")
    joint.set_translation(plant_context, 0.03)
    joint.set_translation_rate(plant_context, 0.2)
    rng = np.random.default_rng(1)
    points = center + 0.03 * normal + random_points(rng, [0, 0, 0], 0.05)
    points += 0.05 * normal
    velocities = rng.standard_normal((len(points), 3))
    got = query_points(plant, scene_graph, context, ["plate"], points,
                       velocities, mode)
    R = RotationMatrix.MakeFromOneVector(normal, 2).matrix()
    phi, grad = cases.box_distance(points - 0.03 * normal, R,
                                   center - 0.01 * normal,
                                   (0.15, 0.1, 0.01))
    np.testing.assert_allclose([g[0] for g in got], phi - TIP, atol=1e-12)
    np.testing.assert_allclose([g[1] for g in got], np.sum(
        grad * (velocities - 0.2 * normal), axis=1), atol=1e-9)
    assert all(g[3] for g in got)  # on a body that moves


def test_rotating_body_rate_against_finite_differences():
    """A box on a revolute joint, turning: ζ̇ from SceneQuery equals the
    time derivative of the closed-form distance (central differences)."""
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.multibody.tree import RevoluteJoint, SpatialInertia

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    instance = plant.AddModelInstance("spinner")
    body = plant.AddRigidBody("spinner", instance,
                              SpatialInertia.SolidBoxWithMass(1.0, 0.1, 0.1,
                                                              0.1))
    plant.AddJoint(RevoluteJoint("spin", plant.world_frame(),
                                 body.body_frame(), [0.0, 0.0, 1.0]))
    X_BG = RigidTransform(RollPitchYaw(0.2, 0.1, 0.0), [0.2, 0.05, 0.0])
    plant.RegisterCollisionGeometry(body, X_BG, Box(0.1, 0.06, 0.04), "box",
                                    ProximityProperties())
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    scene = SceneQuery(plant, scene_graph, [SceneSurface("spinner")], 1.0)
    p = np.array([0.25, 0.2, 0.05])
    v = np.array([0.1, -0.3, 0.2])
    angle, rate = 0.4, 1.3

    def closed(a, point):
        X_WG = RigidTransform(RollPitchYaw(0, 0, a).ToRotationMatrix(),
                              [0, 0, 0]).multiply(X_BG)
        d, g = cases.box_distance(point, X_WG.rotation().matrix(),
                                  X_WG.translation(), (0.05, 0.03, 0.02))
        return d[0] - TIP, g[0]

    plant.SetPositions(plant_context, [angle])
    plant.SetVelocities(plant_context, [rate])
    (zeta, zeta_dot, n, moving), = scene.evaluate(
        p, v, None, plant.GetPositionsAndVelocities(plant_context))
    h = 1e-6
    expected = (closed(angle + rate * h, p + v * h)[0]
                - closed(angle - rate * h, p - v * h)[0]) / (2 * h)
    assert zeta == pytest.approx(closed(angle, p)[0], abs=1e-12)
    np.testing.assert_allclose(n, closed(angle, p)[1], atol=1e-9)
    assert zeta_dot == pytest.approx(expected, abs=1e-7)
    assert moving


def test_far_geometries_are_not_returned():
    """Only geometries within the threshold p_ths + tip radius come back."""
    plant, scene_graph, _, context = scene_world(
        world.sphere_object("near", [0.5, 0.0, 0.1], 0.05),
        world.sphere_object("far", [0.5, 0.6, 0.1], 0.05))
    scene = SceneQuery(plant, scene_graph,
                       [SceneSurface("near"), SceneSurface("far")], 0.15)
    results = scene.evaluate(np.array([0.5, 0.0, 0.25]), np.zeros(3))
    assert len(results) == 1
    assert results[0][0] == pytest.approx(0.1 - TIP)
    assert scene.evaluate(np.array([0.5, 0.3, 0.5]), np.zeros(3)) == []


def test_the_pipe_is_a_scene_geometry():
    plant, scene_graph, _, _ = scene_world(environment="pipe")
    (geometry,) = teach.pipe_scene_surface().geometries(plant, scene_graph)
    assert geometry.shape == "Cylinder" and not geometry.moving


def test_unknown_model_and_unsupported_shape_are_refused(tmp_path):
    plant, scene_graph, _, _ = scene_world(environment="pipe")
    with pytest.raises(ValueError, match="SceneSurface\\('pip'\\) matches no"
                       " model instance.*'pipe'"):
        SceneSurface("pip").geometries(plant, scene_graph)
    mesh = tmp_path / "tetra.obj"
    mesh.write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\n"
                    "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    obj = world.SceneObject("bracket", ((Mesh(str(mesh)), RigidTransform()),),
                            RigidTransform([0.5, 0.0, 0.1]))
    plant, scene_graph, _, _ = scene_world(obj)
    with pytest.raises(ValueError, match="'bracket::bracket_0' is a Mesh"):
        SceneSurface("bracket").geometries(plant, scene_graph)
    with pytest.raises(ValueError, match="^model_instance"):
        SceneSurface("")
    with pytest.raises(ValueError, match="^tip_radius"):
        SceneSurface("pipe", tip_radius=-0.01)
    with pytest.raises(ValueError, match="scene_graph"):
        SceneSurface("pipe").evaluate(np.zeros(3), np.zeros(3))


def test_scene_regions_are_drawn_around_the_marked_geometries():
    """With Meshcat, each marked geometry at rest gets its damping region:
    the pipe's cylinder grown by p_ths plus the tip radius; a geometry on a
    moving body gets none (it would have to follow the body)."""
    from pydrake.geometry import Meshcat

    from kinteach_drake.teach import DrawSceneRegion

    meshcat = Meshcat()
    params = teach.ImpactAwareParams(surfaces=(teach.pipe_scene_surface(),),
                                     p_ths=0.15)
    teaching = teach.MakeTeachingDiagram(params=params, environment="pipe",
                                         meshcat=meshcat)
    assert meshcat.HasPath("/damping_region/0/0")
    (pipe,) = teach.pipe_scene_surface().geometries(teaching.plant,
                                                    teaching.scene_graph)
    assert pipe.shape == "Cylinder"
    plate = robot.moving_plate_object(
        "plate", (0.45, 0.0, 0.05), (0.0, 0.0, 1.0), (0.2, 0.2),
        cases.plate_motion(0.1))
    moving = teach.MakeTeachingDiagram(
        params=teach.ImpactAwareParams(surfaces=(teach.SceneSurface("plate"),),
                                       p_ths=0.1), scene=(plate,))
    (geometry,) = teach.SceneSurface("plate").geometries(moving.plant,
                                                         moving.scene_graph)
    assert not DrawSceneRegion(meshcat, geometry, 0.1, path="/plate")
    assert not meshcat.HasPath("/plate")

"""The simulated world that teaching and execution share: the plant with
the FR3, the wiping tool and a rigid environment (table or pipe) from
``models/``, optional scene objects (spheres, boxes, corners, grooves,
plates moving on a prismatic joint along a prescribed trajectory), its
SceneGraph, the tool's contact wrench, and log reading.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (AddContactMaterial, Box, Cylinder, HalfSpace,
                              ProximityProperties, Shape, Sphere)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (AddMultibodyPlantSceneGraph, ContactModel,
                                     ContactResults, CoulombFriction)
from pydrake.multibody.tree import (FixedOffsetFrame, PrismaticJoint,
                                    SpatialInertia)
from pydrake.systems.framework import BasicVector, LeafSystem

from kinteach_drake.robot import model

# The pipe of the wiping task (models/pipe.sdf): axis along world y through
# PIPE_AXIS_POINT, radius PIPE_RADIUS. The tool tip radius is the tip sphere
# of models/wiping_tool.sdf.
PIPE_AXIS_POINT = np.array([0.5, 0.0, 0.20])  # m
PIPE_RADIUS = 0.05  # m
TOOL_TIP_RADIUS = 0.01  # m
TABLE_TOP_HEIGHT = 0.10  # m, models/table.sdf placed with its top here
TABLE_CENTER = np.array([0.5, 0.0, TABLE_TOP_HEIGHT])
ENVIRONMENTS = (None, "table", "pipe")
# Contact material of the scene objects, as models/pipe.sdf and table.sdf:
# point-contact stiffness (N/m), Hunt–Crossley dissipation (s/m), friction.
SCENE_CONTACT = (1.0e6, 2.0, 0.3)
# Tracking of a moving scene object's prescribed motion: a PD on its
# prismatic joint with natural frequency SCENE_TRACKING_OMEGA (rad/s),
# critically damped, plus the feedforward m(s̈_ref − gᵀaxis).
SCENE_TRACKING_OMEGA = 100.0


def AddEnvironment(plant, environment: str | None):
    """Welds the rigid ``environment`` (None, "table" or "pipe") from
    models/ into the plant; returns its model instance (or None)."""
    if environment not in ENVIRONMENTS:
        raise ValueError(
            f"environment: must be one of {ENVIRONMENTS}, got {environment!r}")
    if environment is None:
        return None
    parser = model.ConfigureParser(Parser(plant))
    (instance,) = parser.AddModels(
        url=f"package://{model.PACKAGE_NAME}/{environment}.sdf")
    X_WE = RigidTransform(PIPE_AXIS_POINT if environment == "pipe"
                          else TABLE_CENTER)
    plant.WeldFrames(plant.world_frame(),
                     plant.GetFrameByName(environment, instance), X_WE)
    return instance


def check_period(name: str, value: float) -> None:
    """ValueError naming ``name`` unless ``value`` is a finite time > 0 s."""
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name}: must be > 0 s, got {value}")


def AddWorld(builder, environment: str | None, *, time_step: float,
             log_period: float, scene=()):
    """The plant (discrete, ``time_step`` s, point contact) with the FR3,
    the wiping tool, the rigid ``environment`` and the ``scene`` objects
    (``SceneObject``s), finalized, and its SceneGraph: the world that
    teaching and execution share. A moving scene object's prescribed motion
    is tracked by a ``PrescribedMotion`` system (named "scene_motion")
    driving the plant's applied generalized force. Checks first that
    ``time_step`` and the builder's ``log_period`` are times > 0 s."""
    check_period("time_step", time_step)
    check_period("log_period", log_period)
    scene = check_scene(scene)
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    plant.set_contact_model(ContactModel.kPoint)
    model.AddFr3(plant)
    AddEnvironment(plant, environment)
    for item in scene:
        AddSceneObject(plant, item)
    plant.Finalize()
    moving = [item for item in scene if item.axis is not None]
    if moving:
        motion = builder.AddNamedSystem("scene_motion",
                                        PrescribedMotion(plant, moving))
        builder.Connect(plant.get_state_output_port(),
                        motion.GetInputPort("plant_state"))
        builder.Connect(motion.GetOutputPort("generalized_force"),
                        plant.get_applied_generalized_force_input_port())
    return plant, scene_graph


@dataclasses.dataclass(frozen=True)
class SceneObject:
    """A rigid object of the teaching scene: a model instance ``name`` with
    one body carrying ``geometries``, ((Shape, X_BG), ...) in the body frame
    B (collision, with the contact material SCENE_CONTACT, and visual).

    Without ``axis`` the body is welded to the world at ``X_WB``. With a
    unit ``axis`` (world frame) it slides on a prismatic joint along it,
    with its pose X_WB at joint position 0, driven by ``motion``: a
    one-row pydrake ``Trajectory`` s(t) (m along the axis, twice
    differentiable, e.g. a cubic ``PiecewisePolynomial``), tracked by
    ``PrescribedMotion``; ``mass`` (kg) is its mass then.
    """

    name: str
    geometries: tuple
    X_WB: RigidTransform = dataclasses.field(default_factory=RigidTransform)
    axis: tuple | None = None
    motion: object | None = None
    mass: float = 5.0
    color: tuple = (0.55, 0.6, 0.65, 1.0)


def check_scene(scene) -> tuple:
    """``scene`` as a tuple of valid ``SceneObject``s with distinct names;
    ValueError naming the argument otherwise."""
    if isinstance(scene, SceneObject):
        scene = (scene,)
    try:
        scene = tuple(scene)
    except TypeError:
        raise ValueError("scene: expected SceneObjects, got "
                         f"{type(scene).__name__}") from None
    names = set()
    for item in scene:
        if not isinstance(item, SceneObject):
            raise ValueError("scene: expected SceneObjects (robot.world), "
                             f"got {type(item).__name__}")
        if not isinstance(item.name, str) or not item.name or \
                item.name in names or item.name in ENVIRONMENTS:
            raise ValueError(
                f"scene: object names must be distinct, non-empty and not "
                f"'table' or 'pipe'; got {item.name!r}")
        names.add(item.name)
        if not item.geometries or not all(
                isinstance(g, tuple) and len(g) == 2
                and isinstance(g[0], Shape)
                and isinstance(g[1], RigidTransform)
                for g in item.geometries):
            raise ValueError(
                f"scene: {item.name!r}: geometries must be (Shape, "
                "RigidTransform X_BG) pairs, at least one")
        if not isinstance(item.X_WB, RigidTransform):
            raise ValueError(f"scene: {item.name!r}: X_WB must be a "
                             "RigidTransform")
        if item.axis is not None:
            axis = np.asarray(item.axis, dtype=float)
            if axis.shape != (3,) or not np.all(np.isfinite(axis)) or \
                    abs(np.linalg.norm(axis) - 1.0) > 1e-9:
                raise ValueError(f"scene: {item.name!r}: axis must be a unit "
                                 f"3-vector, got {item.axis!r}")
            if item.motion is None or not hasattr(item.motion, "value") or \
                    item.motion.rows() != 1:
                raise ValueError(
                    f"scene: {item.name!r}: a moving object needs motion, a "
                    "one-row pydrake Trajectory s(t) (m)")
            if not (np.isfinite(item.mass) and item.mass > 0):
                raise ValueError(f"scene: {item.name!r}: mass must be > 0 kg")
        elif item.motion is not None:
            raise ValueError(f"scene: {item.name!r}: motion needs an axis")
    return scene


def AddSceneObject(plant, item: SceneObject):
    """Adds ``item`` to ``plant`` (before Finalize); returns its model
    instance. A moving object's joint is named "<name>_slide"."""
    instance = plant.AddModelInstance(item.name)
    # The welded body's inertia does not matter; a moving one is a solid
    # 10 cm cube of its mass (the tracking PD uses only the mass).
    body = plant.AddRigidBody(item.name, instance,
                              SpatialInertia.SolidBoxWithMass(
                                  item.mass, 0.1, 0.1, 0.1))
    if item.axis is None:
        plant.WeldFrames(plant.world_frame(), body.body_frame(), item.X_WB)
    else:
        frame = plant.AddFrame(FixedOffsetFrame(
            f"{item.name}_rail", plant.world_frame(), item.X_WB))
        axis_F = item.X_WB.rotation().inverse().multiply(
            np.asarray(item.axis, dtype=float))
        plant.AddJoint(PrismaticJoint(f"{item.name}_slide", frame,
                                      body.body_frame(), axis_F))
    properties = ProximityProperties()
    stiffness, dissipation, mu = SCENE_CONTACT
    AddContactMaterial(dissipation=dissipation, point_stiffness=stiffness,
                       friction=CoulombFriction(mu, mu),
                       properties=properties)
    for k, (shape, X_BG) in enumerate(item.geometries):
        plant.RegisterCollisionGeometry(body, X_BG, shape,
                                        f"{item.name}_{k}", properties)
        if not isinstance(shape, HalfSpace):  # infinite: nothing to draw
            plant.RegisterVisualGeometry(body, X_BG, shape,
                                         f"{item.name}_{k}",
                                         np.asarray(item.color, dtype=float))
    return instance


def SetSceneState(plant, plant_context, scene, t: float = 0.0) -> None:
    """Sets each moving scene object's joint to its prescribed position and
    rate at time ``t`` (s)."""
    for item in check_scene(scene):
        if item.axis is None:
            continue
        joint = plant.GetJointByName(f"{item.name}_slide")
        joint.set_translation(plant_context,
                              float(item.motion.value(t)[0, 0]))
        joint.set_translation_rate(plant_context, float(
            item.motion.EvalDerivative(t, 1)[0, 0]))


class PrescribedMotion(LeafSystem):
    """Drives the prismatic joint of each moving ``SceneObject`` along its
    prescribed s(t): generalized force m(s̈_ref − gᵀaxis) + k_p(s_ref − s) +
    k_d(ṡ_ref − ṡ) on that joint (N), zero on every other velocity, with
    k_p = mω², k_d = 2mω, ω = SCENE_TRACKING_OMEGA. Input ``plant_state``,
    output ``generalized_force`` (the plant's velocity count)."""

    def __init__(self, plant, moving):
        LeafSystem.__init__(self)
        g = plant.gravity_field().gravity_vector()
        self._joints = []
        for item in moving:
            joint = plant.GetJointByName(f"{item.name}_slide")
            m = float(item.mass)
            self._joints.append((
                joint.position_start(),
                plant.num_positions() + joint.velocity_start(),
                joint.velocity_start(), item.motion, m,
                m * float(np.dot(g, item.axis)),
                m * SCENE_TRACKING_OMEGA ** 2, 2 * m * SCENE_TRACKING_OMEGA))
        self._nv = plant.num_velocities()
        self._state = self.DeclareVectorInputPort(
            "plant_state", plant.num_multibody_states())
        self.DeclareVectorOutputPort("generalized_force", self._nv,
                                     self._calc)

    def _calc(self, context, output: BasicVector):
        x = self._state.Eval(context)
        t = context.get_time()
        force = np.zeros(self._nv)
        for i_q, i_v, v_index, motion, m, m_g, k_p, k_d in self._joints:
            s_ref = motion.value(t)[0, 0]
            v_ref = motion.EvalDerivative(t, 1)[0, 0]
            a_ref = motion.EvalDerivative(t, 2)[0, 0]
            force[v_index] = (m * a_ref - m_g + k_p * (s_ref - x[i_q])
                              + k_d * (v_ref - x[i_v]))
        output.SetFromVector(force)


def _frame_from_z(z, origin) -> RigidTransform:
    """A pose at ``origin`` whose z axis is the unit vector ``z``."""
    return RigidTransform(RotationMatrix.MakeFromOneVector(
        np.asarray(z, dtype=float), 2), np.asarray(origin, dtype=float))


def _unit3(value, name):
    v = np.asarray(value, dtype=float).reshape(3)
    norm = np.linalg.norm(v)
    if not (np.all(np.isfinite(v)) and norm > 0):
        raise ValueError(f"{name}: expected a non-zero 3-vector")
    return v / norm


def _length(value, name):
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name}: must be a length > 0 (m), got {value!r}")
    return float(value)


def sphere_object(name: str, center, radius: float) -> SceneObject:
    """A sphere of ``radius`` (m) centred at ``center`` (m, world)."""
    return SceneObject(name, ((Sphere(_length(radius, "radius")),
                               RigidTransform()),),
                       RigidTransform(np.asarray(center, dtype=float)))


def box_object(name: str, center, size, R_WB=None) -> SceneObject:
    """A box of ``size`` (3 edge lengths, m) centred at ``center`` (m),
    oriented by ``R_WB`` (a RotationMatrix, default the world's axes)."""
    size = [_length(s, "size") for s in size]
    return SceneObject(name, ((Box(*size), RigidTransform()),),
                       RigidTransform(R_WB or RotationMatrix(),
                                      np.asarray(center, dtype=float)))


def cylinder_object(name: str, center, axis, radius: float,
                   length: float) -> SceneObject:
    """A cylinder of ``radius`` and ``length`` (m) centred at ``center``
    with its axis along ``axis`` (world)."""
    return SceneObject(name, ((Cylinder(_length(radius, "radius"),
                                        _length(length, "length")),
                               RigidTransform()),),
                       _frame_from_z(_unit3(axis, "axis"), center))


def wedge_object(name: str, edge_point, edge_axis, opening, angle: float, *,
                length: float = 0.12, height: float = 0.1,
                thickness: float = 0.02) -> SceneObject:
    """Two flat walls whose inner faces meet along a line, at ``angle``
    (rad) from each other: a corner (π/2) or a groove (e.g. π/3).

    The line passes through ``edge_point`` (m) along ``edge_axis``;
    ``opening`` (⊥ the line) points from it into the free space between
    the walls, along their bisector. Each wall is a box ``length`` (m, from
    the line), ``height`` (m, along it, centred at ``edge_point``) and
    ``thickness`` (m) behind its face. The inner faces' normals (into the
    free space) are n± = sin(angle/2)·b ∓ cos(angle/2)·c, b = ``opening``,
    c = ``edge_axis`` × b."""
    a = _unit3(edge_axis, "edge_axis")
    b = _unit3(opening, "opening")
    if abs(float(a @ b)) > 1e-9:
        raise ValueError("opening: must be perpendicular to edge_axis")
    if not (np.isfinite(angle) and 0 < angle < math.pi):
        raise ValueError(f"angle: must be in (0, π) rad, got {angle!r}")
    length = _length(length, "length")
    height = _length(height, "height")
    thickness = _length(thickness, "thickness")
    c = np.cross(a, b)
    half = 0.5 * angle
    geometries = []
    for sign in (1.0, -1.0):
        u = math.cos(half) * b + sign * math.sin(half) * c  # along the face
        n = math.sin(half) * b - sign * math.cos(half) * c  # its normal
        y = sign * a  # x = u, y, z = n right-handed
        R = RotationMatrix(np.column_stack([u, y, n]))
        center = 0.5 * length * u - 0.5 * thickness * n
        geometries.append((Box(length, height, thickness),
                           RigidTransform(R, center)))
    return SceneObject(name, tuple(geometries),
                       RigidTransform(np.asarray(edge_point, dtype=float)))


def moving_plate_object(name: str, center, normal, size, motion, *,
                      thickness: float = 0.02,
                      mass: float = 5.0) -> SceneObject:
    """A plate of ``size`` (2 edge lengths, m) and ``thickness`` whose top
    face, centred at ``center`` (m) at s = 0, faces ``normal`` (unit,
    world); it moves along its normal by s(t) = ``motion`` (a one-row
    pydrake Trajectory, m; positive toward the free side)."""
    n = _unit3(normal, "normal")
    a, b = (_length(s, "size") for s in size)
    thickness = _length(thickness, "thickness")
    X_WB = _frame_from_z(n, center)
    return SceneObject(name, ((Box(a, b, thickness),
                               RigidTransform([0.0, 0.0, -0.5 * thickness])),
                              ), X_WB, axis=tuple(n), motion=motion,
                       mass=mass)


def AddToolContactWrench(builder, plant):
    """Adds a ``ToolContactWrench`` named "tool_contact_wrench", wired to
    the plant's contact results and body poses; returns it."""
    wrench = builder.AddNamedSystem("tool_contact_wrench",
                                    ToolContactWrench(plant))
    builder.Connect(plant.get_contact_results_output_port(),
                    wrench.GetInputPort("contact_results"))
    builder.Connect(plant.get_body_poses_output_port(),
                    wrench.GetInputPort("body_poses"))
    return wrench


def read_logs(loggers, root_context) -> dict:
    """{name: (t (N,), data (N, n))} of every ``VectorLogSink`` in
    ``loggers`` (copies)."""
    out = {}
    for name, sink in loggers.items():
        log = sink.FindLog(root_context)
        out[name] = (log.sample_times().copy(), log.data().T.copy())
    return out


class ToolContactWrench(LeafSystem):
    """The contact wrench the environment exerts on the wiping tool, world
    frame, force first: (f (N), m about the TCP (N·m)), summed over the
    tool body's point contacts (our plants use point contact only).

    Sampled every ``period`` s into discrete state (like a 1 kHz F/T
    reading), so that its consumers (loggers, the operator) share one
    evaluation per sample.
    """

    def __init__(self, plant, period: float = 0.001):
        LeafSystem.__init__(self)
        check_period("period", period)
        self._tool = plant.GetBodyByName(model.TOOL_MODEL_NAME).index()
        self._p_BT = model.GetTcpFrame(plant).GetFixedPoseInBodyFrame() \
            .translation()
        self._results = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults()))
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))
        self._wrench = self.DeclareDiscreteState(6)
        self.DeclareStateOutputPort("wrench", self._wrench)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _update(self, context, discrete_state):
        results = self._results.Eval(context)
        fx = fy = fz = mx = my = mz = 0.0
        count = results.num_point_pair_contacts()
        if count:
            X_WB = self._poses.Eval(context)[int(self._tool)]
            tx, ty, tz = X_WB.multiply(self._p_BT)
        for i in range(count):
            info = results.point_pair_contact_info(i)
            if info.bodyB_index() == self._tool:
                sign = 1.0
            elif info.bodyA_index() == self._tool:
                sign = -1.0
            else:
                continue
            f = info.contact_force()
            px, py, pz = info.contact_point()
            ax, ay, az = sign * f[0], sign * f[1], sign * f[2]
            rx, ry, rz = px - tx, py - ty, pz - tz
            fx, fy, fz = fx + ax, fy + ay, fz + az
            mx += ry * az - rz * ay
            my += rz * ax - rx * az
            mz += rx * ay - ry * ax
        discrete_state.set_value(self._wrench, [fx, fy, fz, mx, my, mz])

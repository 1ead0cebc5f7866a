"""The FR3 arm and its tools as Drake models, and the limits read from them.

Every model lives in the repository's ``models/`` folder, reachable as
``package://kinteach_drake/...`` once :func:`ConfigureParser` has added the
package map; nothing is downloaded.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import pathlib

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JointActuatorIndex, ModelInstanceIndex

MODELS_DIR = pathlib.Path(__file__).resolve().parents[2] / "models"
PACKAGE_NAME = "kinteach_drake"
FR3_URL = f"package://{PACKAGE_NAME}/fr3.urdf"
FR3_PARAMETERS = MODELS_DIR / "fr3_parameters.json"
WIPING_TOOL_URL = f"package://{PACKAGE_NAME}/wiping_tool.sdf"

FR3_MODEL_NAME = "fr3"
TOOL_MODEL_NAME = "wiping_tool"
FLANGE_FRAME = "fr3_link8"
TCP_FRAME = "tcp"
NUM_JOINTS = 7

# Franka's "ready" pose (franka_description SRDF group_state "ready"), rad.
FR3_READY_Q = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2,
                        np.pi / 4])

# Published FCI joint limits that URDF cannot hold (Franka docs,
# control-parameters-joint-fr3.csv); equal for all seven joints.
FR3_ACCELERATION_LIMIT = 10.0  # rad/s²
FR3_JERK_LIMIT = 5000.0  # rad/s³
FR3_TORQUE_RATE_LIMIT = 1000.0  # N·m/s


def ConfigureParser(parser: Parser) -> Parser:
    """Adds the ``kinteach_drake`` package (our ``models/``) to ``parser``."""
    package_map = parser.package_map()
    if not package_map.Contains(PACKAGE_NAME):
        package_map.AddPackageXml(str(MODELS_DIR / "package.xml"))
    return parser


def AddFr3(plant: MultibodyPlant, *, with_tool: bool = True,
           base_pose: RigidTransform | None = None,
           **unknown) -> ModelInstanceIndex:
    """Adds the FR3 arm (and, by default, the wiping tool) to ``plant``.

    The base ``fr3_link0`` is welded to the world at ``base_pose`` (X_WB,
    identity by default). With ``with_tool`` the rigid wiping tool is welded to
    the flange ``fr3_link8``; its frame ``tcp`` is the tool-centre point at
    the centre of the spherical tip (0.1034 m beyond the flange).

    Returns the FR3's model instance. Call before ``plant.Finalize()``.
    Raises ValueError for an unknown keyword, a non-RigidTransform base pose,
    a finalized plant, or a plant that already holds an FR3.
    """
    if unknown:
        name = sorted(unknown)[0]
        raise ValueError(
            f"AddFr3: unknown option {name!r}; the options are with_tool and "
            "base_pose")
    if not isinstance(plant, MultibodyPlant):
        raise ValueError(
            f"AddFr3: plant must be a pydrake MultibodyPlant, got "
            f"{type(plant).__name__}")
    if plant.is_finalized():
        raise ValueError(
            "AddFr3: plant is already finalized; add the FR3 before calling "
            "plant.Finalize()")
    if plant.HasModelInstanceNamed(FR3_MODEL_NAME):
        raise ValueError(
            "AddFr3: plant already holds a model named 'fr3'; add one FR3 per "
            "plant")
    if base_pose is None:
        base_pose = RigidTransform()
    if not isinstance(base_pose, RigidTransform):
        raise ValueError(
            f"AddFr3: base_pose must be a pydrake RigidTransform (X_WB), got "
            f"{type(base_pose).__name__}")
    if not isinstance(with_tool, bool):
        raise ValueError(
            f"AddFr3: with_tool must be True or False, got {with_tool!r}")

    parser = ConfigureParser(Parser(plant))
    (fr3,) = parser.AddModels(url=FR3_URL)
    plant.WeldFrames(plant.world_frame(),
                     plant.GetFrameByName("fr3_link0", fr3), base_pose)
    if with_tool:
        (tool,) = parser.AddModels(url=WIPING_TOOL_URL)
        plant.WeldFrames(plant.GetFrameByName(FLANGE_FRAME, fr3),
                         plant.GetFrameByName(TOOL_MODEL_NAME, tool))
    return fr3


def GetTcpFrame(plant: MultibodyPlant):
    """The wiping tool's TCP frame (centre of the spherical tip)."""
    return plant.GetFrameByName(
        TCP_FRAME, plant.GetModelInstanceByName(TOOL_MODEL_NAME))


def GetFlangeFrame(plant: MultibodyPlant):
    """The FR3 flange frame ``fr3_link8``."""
    return plant.GetFrameByName(
        FLANGE_FRAME, plant.GetModelInstanceByName(FR3_MODEL_NAME))


@dataclasses.dataclass(frozen=True)
class Fr3Limits:
    """FR3 joint limits, read from a finalized plant (never retyped).

    Attributes (arrays of 7, joint order 1..7):
        position_lower, position_upper: rad (franka_description 1.0.1).
        velocity: rad/s, symmetric.
        effort: N·m, symmetric (actuator effort limits).
        acceleration: rad/s² (FCI, documented constant).
        jerk: rad/s³ (FCI, documented constant).
        torque_rate: N·m/s (FCI, documented constant).
    """

    position_lower: np.ndarray
    position_upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    torque_rate: np.ndarray

    @classmethod
    def from_plant(cls, plant: MultibodyPlant,
                   model_instance: ModelInstanceIndex | None = None
                   ) -> "Fr3Limits":
        """Reads the limits of the FR3 in ``plant`` (must be finalized)."""
        if not plant.is_finalized():
            raise ValueError(
                "Fr3Limits.from_plant: plant must be finalized first "
                "(plant.Finalize())")
        if model_instance is None:
            if not plant.HasModelInstanceNamed(FR3_MODEL_NAME):
                raise ValueError(
                    "Fr3Limits.from_plant: plant holds no model named 'fr3'; "
                    "add one with AddFr3")
            model_instance = plant.GetModelInstanceByName(FR3_MODEL_NAME)
        joints = [plant.get_joint(j)
                  for j in plant.GetJointIndices(model_instance)]
        joints = [j for j in joints if j.num_velocities() == 1]
        actuators = [plant.get_joint_actuator(JointActuatorIndex(i))
                     for i in range(plant.num_actuators())]
        effort_by_joint = {a.joint().index(): a.effort_limit()
                           for a in actuators}
        if len(joints) != NUM_JOINTS or any(
                j.index() not in effort_by_joint for j in joints):
            raise ValueError(
                "Fr3Limits.from_plant: expected 7 actuated FR3 joints; does "
                "the URDF still have its <transmission> elements?")
        ones = np.ones(NUM_JOINTS)
        return cls(
            position_lower=np.array(
                [j.position_lower_limits()[0] for j in joints]),
            position_upper=np.array(
                [j.position_upper_limits()[0] for j in joints]),
            velocity=np.array([j.velocity_upper_limits()[0] for j in joints]),
            effort=np.array([effort_by_joint[j.index()] for j in joints]),
            acceleration=FR3_ACCELERATION_LIMIT * ones,
            jerk=FR3_JERK_LIMIT * ones,
            torque_rate=FR3_TORQUE_RATE_LIMIT * ones,
        )


@dataclasses.dataclass(frozen=True)
class Fr3VelocityFormula:
    """The FR3's position-dependent joint velocity limits (Franka's FCI
    documentation, ``position_based_velocity_formula`` in
    ``models/fr3_parameters.json``): near a position limit the joint must be
    able to stop before it, so

        q̇_max,i(q) = min(q̇_max,i, max(0, −o_i + √max(0, 2 d_i (q_max,i − q_i))))
        q̇_min,i(q) = max(−q̇_max,i, min(0, o_i − √max(0, 2 d_i (q_i − q_min,i))))

    Attributes (arrays of 7): ``q_min``, ``q_max`` (rad, the FCI ranges the
    formula is written for), ``velocity`` q̇_max (rad/s), ``offset`` o
    (rad/s, ``qdot_offset``), ``deceleration`` d (rad/s², ``qddot_dec``).
    """

    q_min: np.ndarray
    q_max: np.ndarray
    velocity: np.ndarray
    offset: np.ndarray
    deceleration: np.ndarray

    def upper(self, q) -> np.ndarray:
        """q̇_max(q), rad/s, shaped like ``q`` (..., 7) rad; ≥ 0."""
        q = np.asarray(q, dtype=float)
        room = np.sqrt(np.maximum(0.0, 2.0 * self.deceleration
                                  * (self.q_max - q)))
        return np.minimum(self.velocity, np.maximum(0.0, room - self.offset))

    def lower(self, q) -> np.ndarray:
        """q̇_min(q), rad/s, shaped like ``q`` (..., 7) rad; ≤ 0."""
        q = np.asarray(q, dtype=float)
        room = np.sqrt(np.maximum(0.0, 2.0 * self.deceleration
                                  * (q - self.q_min)))
        return np.maximum(-self.velocity, np.minimum(0.0, self.offset - room))


@functools.cache
def GetFr3VelocityFormula() -> Fr3VelocityFormula:
    """The FR3's position-dependent velocity limits, read once from
    ``models/fr3_parameters.json`` (the FCI 2025-10 ranges, ``qdot_offset``
    and ``qddot_dec``; q̇_max from the joints' velocity limits)."""
    data = json.loads(FR3_PARAMETERS.read_text())
    variant = data["joint_limit_variants"]["fci_2025_10"]
    return Fr3VelocityFormula(
        q_min=np.array(variant["lower"], dtype=float),
        q_max=np.array(variant["upper"], dtype=float),
        velocity=np.array([j["velocity"] for j in data["joints"]
                           if j["type"] == "revolute"], dtype=float),
        offset=np.array(variant["qdot_offset"], dtype=float),
        deceleration=np.array(variant["qddot_dec"], dtype=float))


def MakeFr3Plant(*, with_tool: bool = True, time_step: float = 0.0
                 ) -> MultibodyPlant:
    """A finalized, stand-alone FR3 plant (no SceneGraph) for computations:
    kinematics, dynamics, limits. ``time_step`` 0 gives a continuous plant."""
    plant = MultibodyPlant(time_step)
    AddFr3(plant, with_tool=with_tool)
    plant.Finalize()
    return plant


def SharedFr3Plant(with_tool: bool = True) -> MultibodyPlant:
    """A finalized FR3 plant (``MakeFr3Plant(with_tool=with_tool)``, built
    once per process and ``with_tool`` value), shared read-only within the
    process: callers must not modify it and must create their own Context
    (``plant.CreateDefaultContext()``)."""
    if not isinstance(with_tool, bool):
        raise ValueError(
            f"SharedFr3Plant: with_tool must be True or False, got "
            f"{with_tool!r}")
    return _shared_fr3_plant(with_tool)


@functools.cache
def _shared_fr3_plant(with_tool: bool) -> MultibodyPlant:
    # Called with a positional bool only, so that SharedFr3Plant(),
    # SharedFr3Plant(True) and SharedFr3Plant(with_tool=True) share one entry.
    return MakeFr3Plant(with_tool=with_tool)


_FR3_LIMITS: Fr3Limits | None = None


def GetFr3Limits() -> Fr3Limits:
    """The FR3 limits of our model (read once from the shared plant, then
    cached). The tool adds no joints or actuators, so they are the arm's."""
    global _FR3_LIMITS
    if _FR3_LIMITS is None:
        _FR3_LIMITS = Fr3Limits.from_plant(SharedFr3Plant(with_tool=True))
    return _FR3_LIMITS


def MakeWeldMergedPlant(plant: MultibodyPlant, frame):
    """A dynamics-only copy of a finalized tree ``plant`` in which every body
    welded to another is merged into it: (merged plant, ``frame`` on it).

    A weld joint costs the recursive algorithms (mass matrix, bias terms,
    gravity) a body each although it moves nothing; the FR3 with the tool
    has three (``fr3_link0`` to the world, ``fr3_link8`` and the tool to
    link 7). The copy has one body per moving joint, carrying the composite
    spatial inertia of everything welded to it, the same revolute joints
    (axes, frames, viscous damping), the same gravity, and ``frame`` (a
    frame of ``plant``) as a fixed offset frame on the merged body. Its
    kinematics and dynamics equal the original's (tests compare M, C·v, g,
    J, J̇·v and the pose); it has no geometry, actuators or limits, so it is
    for computation only (the 1 kHz controller). Only revolute joints and
    welds are supported."""
    from pydrake.multibody.tree import (Frame, RevoluteJoint, SpatialInertia,
                                        UnitInertia, WeldJoint)

    if not isinstance(plant, MultibodyPlant) or not plant.is_finalized():
        raise ValueError("plant: must be a finalized MultibodyPlant")
    if not isinstance(frame, Frame) or int(frame.index()) >= plant.num_frames() \
            or plant.get_frame(frame.index()).name() != frame.name() \
            or plant.get_frame(frame.index()).body().index() \
            != frame.body().index():
        raise ValueError("frame: must be a frame of plant (e.g. "
                         "robot.GetTcpFrame(plant))")
    context = plant.CreateDefaultContext()
    world = plant.world_body()
    joints = [plant.get_joint(i) for i in plant.GetJointIndices()]
    inboard = {}
    for joint in joints:
        if not isinstance(joint, (RevoluteJoint, WeldJoint)):
            raise ValueError(
                f"plant: joint {joint.name()!r} is a {joint.type_name()}; "
                "only revolute and weld joints can be merged")
        inboard[joint.child_body().index()] = joint

    def anchor(body):
        """(the moving body or the world that ``body`` is welded to, X_AB)."""
        X_AB = RigidTransform()
        while body.index() != world.index():
            joint = inboard[body.index()]
            if not isinstance(joint, WeldJoint):
                break
            X_PB = (joint.frame_on_parent().GetFixedPoseInBodyFrame()
                    @ joint.X_FM()
                    @ joint.frame_on_child().GetFixedPoseInBodyFrame()
                    .inverse())
            X_AB = X_PB @ X_AB
            body = joint.parent_body()
        return body, X_AB

    merged = MultibodyPlant(0.0)
    composite = {}  # moving body index -> 6×6 spatial inertia about Ao in A
    for body in (plant.get_body(b) for b in _body_indices(plant)):
        if body.index() == world.index():
            continue
        A, X_AB = anchor(body)
        if A.index() == world.index():
            continue  # welded to the world: it never moves
        M_BBo_A = body.CalcSpatialInertiaInBodyFrame(context).ReExpress(
            X_AB.rotation())
        M_BAo_A = M_BBo_A.Shift(-X_AB.translation())
        composite[A.index()] = composite.get(A.index(), 0.0) + \
            M_BAo_A.CopyToFullMatrix6()
    new_body = {}
    for index, matrix in composite.items():
        mass = matrix[3, 3]
        cross = matrix[:3, 3:] / mass  # [p_AoAcm]×
        p = np.array([cross[2, 1], cross[0, 2], cross[1, 0]])
        I = matrix[:3, :3] / mass
        unit = UnitInertia(I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2],
                           I[1, 2])
        new_body[index] = merged.AddRigidBody(
            plant.get_body(index).name(), SpatialInertia(mass, p, unit))
    for joint in joints:
        if isinstance(joint, WeldJoint):
            continue
        P, X_AP = anchor(joint.parent_body())
        parent = (merged.world_body() if P.index() == world.index()
                  else new_body[P.index()])
        C, X_AC = anchor(joint.child_body())
        frame_on_parent = merged.AddFrame(_fixed_frame(
            f"{joint.name()}_parent", parent,
            X_AP @ joint.frame_on_parent().GetFixedPoseInBodyFrame()))
        frame_on_child = merged.AddFrame(_fixed_frame(
            f"{joint.name()}_child", new_body[C.index()],
            X_AC @ joint.frame_on_child().GetFixedPoseInBodyFrame()))
        merged.AddJoint(RevoluteJoint(
            joint.name(), frame_on_parent, frame_on_child,
            joint.revolute_axis(), joint.default_damping()))
    B, X_AB = anchor(frame.body())
    if B.index() == world.index():
        raise ValueError(f"frame: {frame.name()!r} does not move with the "
                         "arm")
    X_AF = X_AB @ frame.GetFixedPoseInBodyFrame()
    if frame.index() == B.body_frame().index():
        merged_frame = new_body[B.index()].body_frame()
    else:
        name = frame.name()
        if merged.HasFrameNamed(name):
            name += "_frame"
        merged_frame = merged.AddFrame(_fixed_frame(
            name, new_body[B.index()], X_AF))
    merged.mutable_gravity_field().set_gravity_vector(
        plant.gravity_field().gravity_vector())
    merged.Finalize()
    for joint in joints:
        if not isinstance(joint, WeldJoint) and merged.GetJointByName(
                joint.name()).velocity_start() != joint.velocity_start():
            raise ValueError(
                "plant: the merged tree orders the joints differently; "
                "only serial chains are supported")
    return merged, merged_frame


def _body_indices(plant):
    from pydrake.multibody.tree import BodyIndex
    return [BodyIndex(i) for i in range(plant.num_bodies())]


def _fixed_frame(name, body, X_BF):
    from pydrake.multibody.tree import FixedOffsetFrame
    return FixedOffsetFrame(name, body.body_frame(), X_BF)

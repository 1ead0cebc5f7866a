"""The FR3 and its world: the Drake model with its limits, kinematics and
inverse dynamics, the simulated world that teaching and execution share,
and the argument checks every stage uses.
"""

from kinteach_drake._exports import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "validation": (
        "UNIT_NORM_TOLERANCE", "is_real", "unit_vector"),
    "model": (
        "FLANGE_FRAME", "FR3_ACCELERATION_LIMIT", "FR3_JERK_LIMIT",
        "FR3_MODEL_NAME", "FR3_PARAMETERS", "FR3_READY_Q", "FR3_TORQUE_RATE_LIMIT", "FR3_URL",
        "MODELS_DIR", "NUM_JOINTS", "PACKAGE_NAME", "TCP_FRAME",
        "TOOL_MODEL_NAME", "WIPING_TOOL_URL", "AddFr3", "ConfigureParser",
        "Fr3Limits", "Fr3VelocityFormula", "GetFlangeFrame", "GetFr3Limits",
        "GetFr3VelocityFormula", "GetTcpFrame",
        "MakeFr3Plant", "MakeWeldMergedPlant", "SharedFr3Plant"),
    "kinematics": (
        "joint_velocity_for_tcp_velocity", "solve_tcp_pose", "tcp_jacobian"),
    "dynamics": (
        "inverse_dynamics", "joint_damping"),
    "world": (
        "ENVIRONMENTS", "PIPE_AXIS_POINT", "PIPE_RADIUS", "SCENE_CONTACT",
        "SCENE_TRACKING_OMEGA", "TABLE_CENTER", "TABLE_TOP_HEIGHT",
        "TOOL_TIP_RADIUS", "AddEnvironment", "AddSceneObject",
        "AddToolContactWrench", "AddWorld", "PrescribedMotion",
        "SceneObject", "SetSceneState", "ToolContactWrench", "box_object",
        "check_period", "check_scene", "cylinder_object",
        "moving_plate_object", "read_logs", "sphere_object",
        "wedge_object"),
})

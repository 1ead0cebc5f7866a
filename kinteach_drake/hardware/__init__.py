"""On the robot (beyond the paper): libfranka's 1 kHz contract, a simulated
FR3 that keeps it (reflexes included), the real FR3 through pylibfranka,
and the teaching and execution loops that run on either.
"""

from kinteach_drake._exports import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "contract": (
        "CYCLE", "ERROR_NAMES", "MAX_TORQUE_RATE", "MOTION_ERRORS",
        "STATE_FIELDS", "TOLERATED_LOST_COMMANDS", "ActiveControl",
        "CollisionThresholds", "JointPositions", "JointVelocities", "Robot",
        "RobotError", "RobotState", "Torques"),
    "stepper": ("SystemStepper",),
    "simulated": ("DEFAULT_JOINT_IMPEDANCE", "SimulatedFr3"),
    "franka": ("PYLIBFRANKA_MISSING", "Fr3Robot", "error_of",
               "import_pylibfranka"),
    "surfaces_file": ("SCENE_FIELDS", "SURFACE_KINDS", "SurfacesFile",
                      "load_surfaces", "save_surfaces"),
    "loops": (
        "COMMAND_TORQUE_RATE", "EXECUTE_THRESHOLD_SCALE",
        "TEACH_THRESHOLD_SCALE", "BlendIn", "LoopResult", "TeachingLaw",
        "blend_in", "execute_loop", "teach_loop"),
})

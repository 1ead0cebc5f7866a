"""Execution (paper §V-D, §VI-C): PD+ tracking of a trajectory in
simulation and what to report about a run.
"""

from kinteach_drake._exports import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "metrics": (
        "cycle_times", "detect_touchdowns", "extracted_energy", "peak_forces",
        "touchdown_speeds"),
    "pdplus": (
        "DEFAULT_KP", "JointPdPlusController", "matched_damping"),
    "limits": (
        "MOTION_QUANTITIES", "QUANTITIES", "StreamCheck", "StreamChecker",
        "StreamContact", "StreamViolation", "check_command_stream",
        "check_trajectory", "contacts_of", "stream_torques"),
    "diagram": (
        "ExecutionDiagram", "MakeExecutionDiagram", "SimulateExecution",
        "tcp_velocities", "touchdowns", "tracking_error"),
})

"""Planning (paper §V-B–§V-D): the joint path q(s), the time-optimal
parameterization and the time-sampled trajectory.
"""

from kinteach_drake._exports import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "path": (
        "JointPath", "PathContact", "extract_path"),
    "dwell": (
        "DWELL_SPEED", "Dwell", "dwell_knots", "find_dwells",
        "join_with_holds", "split_at_dwells"),
    "trajectory": (
        "CSV_COLUMNS", "Trajectory", "load_trajectory_csv",
        "reconstruct_time", "resample", "sample_path_parameter",
        "smooth_motion"),
    "_program": (
        "CLARABEL_OPTIONS", "OSQP_OPTIONS", "ConstraintSlack", "TOPPError"),
    "topp": (
        "CONTACT_LIMIT_AT", "OBJECTIVES", "PAPER_TORQUE_LIMITS",
        "PAPER_VELOCITY_LIMITS", "PRESETS", "SOLVERS", "TOPP_PROFILES",
        "Refinement", "RefinementReport", "TOPPLimits", "TOPPResult",
        "contact_speed_coefficients", "make_grid",
        "path_torque_coefficients", "smooth_grid", "solve_topp"),
})

"""Recording (paper §V-A): the demonstration type and its file formats
(.npz, CSV, ROS 2 bags), contact-transition detection and manual
annotation, the touched surface's normal at each contact, the signal
filter.
"""

from kinteach_drake._exports import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "filters": (
        "low_pass",),
    "demonstration": (
        "CSV_TAG", "JOINT_LIMIT_TOLERANCE", "KINDS", "MIN_SAMPLES",
        "NPZ_FORMAT", "ContactTransition", "Demonstration",
        "demonstration_from_teaching", "load_demonstration"),
    "contacts": (
        "SOURCES", "ContactDetectionOptions", "DetectionSignals",
        "add_contact", "detect_contacts", "detection_signals",
        "remove_contact", "robust_noise"),
    "bag": (
        "BAG_TOPICS", "JOINT_STATE_TYPE", "WRENCH_TYPE", "is_bag",
        "read_bag"),
    "surface_normals": (
        "surface_normals_from_teaching", "with_surface_normals"),
})

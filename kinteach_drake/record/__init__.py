"""Recording (paper §V-A): the demonstration type and its file formats,
contact-transition detection and manual annotation, the touched surface's
normal at each contact, the signal filter.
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
        "ContactDetectionOptions", "DetectionSignals", "add_contact",
        "detect_contacts", "detection_signals", "remove_contact"),
    "surface_normals": (
        "surface_normals_from_teaching", "with_surface_normals"),
})

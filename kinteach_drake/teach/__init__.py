"""Teaching (paper §IV): the 1-D damping analysis, the surfaces, the
impact-aware compliance controller, the operator's hand, the teaching
diagram, Meshcat visualization and interactive teaching.
"""

from kinteach_drake._exports import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "damping": (
        "PROFILES", "ForceProfile", "arrival_time", "arrival_time_bound",
        "closed_loop_damping", "damping_coefficient"),
    "surfaces": (
        "SCENE_QUERIES", "SCENE_SHAPES", "Hyperplane", "SceneGeometry",
        "SceneQuery", "SceneSurface", "Surface", "pipe_scene_surface",
        "pipe_surface", "table_surface", "tangent_plane_above_cylinder"),
    "controller": (
        "DIAGNOSTICS", "INERTIA_MODELS", "METHODS", "PER_CONTEXT_PARAMS",
        "TASK_INERTIA_DAMPING",
        "TCP_STATE_SIZE", "Diagnostics", "ImpactAwareComplianceController",
        "ImpactAwareParams", "effective_inertia"),
    "hand": (
        "HAND_PATH", "PHASE_KINDS", "SLIDERS", "ConnectHand", "HandDriver",
        "HandImpedance",
        "MeshcatHand", "MeshcatSliders", "Participant", "Phase",
        "ScriptedForce", "SimulatedOperator", "SimulatedPerson",
        "TcpForceSource", "study_participants", "tcp_force",
        "tcp_force_template", "wiping_script"),
    "diagram": (
        "MakeTeachingDiagram", "StateSensor", "TeachingDiagram"),
    "visualization": (
        "FORCE_COLOR", "NORMAL_COLOR", "REGION_COLOR", "DampingForceArrow",
        "DrawDampingRegion", "DrawSceneRegion"),
    "replay": (
        "CAMERA_POSITION", "CAMERA_TARGET", "MAX_REPLAY_BYTES",
        "SetDefaultCamera", "StartMeshcatWithCamera", "WriteReplayHtml"),
    "interactive": (
        "STOP_BUTTON", "TeachingSession", "TeachInteractively"),
})

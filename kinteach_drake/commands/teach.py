"""``kinteach teach --meshcat --out FILE``: teach in simulation from the
browser (see kinteach_drake.teach.interactive)."""

from kinteach_drake.commands.law_options import add_law_arguments
from kinteach_drake.commands.recording_options import recording_output


def configure_parser(parser):
    parser.add_argument("--out", required=True,
                        help="recording to write (.npz or .csv)")
    parser.add_argument("--meshcat", action="store_true",
                        help="teach in Meshcat (the only way to teach in "
                             "simulation; on by default)")
    parser.add_argument("--environment", choices=("pipe", "table"),
                        default="pipe", help="the rigid surface to teach on")
    parser.add_argument("--surface", choices=("scene", "tangent-plane"),
                        default="scene",
                        help="what the law brakes toward: the environment's "
                             "real geometry read from SceneGraph, or the "
                             "paper's plane tangent to its top")
    add_law_arguments(parser)
    parser.add_argument("--max-duration", type=float, default=None,
                        help="stop after this many simulated seconds")


def run(args):
    from kinteach_drake import record, robot, teach
    from kinteach_drake.record import (detect_contacts,
                                       surface_normals_from_teaching,
                                       with_surface_normals)
    from kinteach_drake.teach import ImpactAwareParams, StartMeshcatWithCamera

    out = recording_output(args.out)
    if args.max_duration is not None and not args.max_duration > 0:
        raise ValueError("--max-duration: must be > 0 s")
    if args.surface == "scene":
        surface = teach.SceneSurface(args.environment)
    else:
        surface = teach.pipe_surface() if args.environment == "pipe" else \
            teach.table_surface()
    params = ImpactAwareParams(
        surfaces=(surface,), p_ths=args.p_ths, v_ths=args.v_ths,
        profile=args.profile,
        torque_rate_limit=robot.FR3_TORQUE_RATE_LIMIT).validated()
    meshcat = StartMeshcatWithCamera()
    session = teach.TeachInteractively(
        meshcat, params=params, environment=args.environment,
        max_duration=args.max_duration)
    demo = record.demonstration_from_teaching(*session)
    # Each contact carries the normal of the surface the law logged there.
    demo = demo.with_contacts(with_surface_normals(
        detect_contacts(demo), *surface_normals_from_teaching(
            session.teaching, session.root_context)))
    demo.save(out)
    print(f"wrote {out}: {demo.duration:.1f} s, {len(demo.contacts)} "
          "contact transitions")
    return 0

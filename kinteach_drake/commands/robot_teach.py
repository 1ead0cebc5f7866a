"""``kinteach robot teach --robot sim|IP --surfaces FILE --out RECORDING``:
teaching with the impact-aware law in torque control on an FR3 or on the
simulated FR3 (``hardware.teach_loop``). The robot compensates gravity, so
the law's g(q) term is left out of the command. With ``--robot sim`` a
person teaches through Meshcat (sliders or keys, as ``kinteach teach``).
Ctrl-C or the *Stop teaching* button ends it and saves the recording (every
channel: q, dq, tau_J, O_F_ext_hat_K, tau_ext_hat_filtered); a robot error
is reported in one line (exit 1), and what was recorded is saved too."""

from kinteach_drake.commands.law_options import add_law_arguments
from kinteach_drake.commands.recording_options import recording_output
from kinteach_drake.commands.robot_options import (add_robot_arguments,
                                                   check_robot_argument,
                                                   collision_thresholds,
                                                   real_robot,
                                                   recover_if_asked,
                                                   report_robot_error)


def configure_parser(parser):
    from kinteach_drake.hardware.loops import TEACH_THRESHOLD_SCALE

    add_robot_arguments(parser, threshold_scale=TEACH_THRESHOLD_SCALE)
    parser.add_argument("--surfaces", required=True, metavar="FILE",
                        help='surfaces JSON, base frame, m: {"surfaces": '
                             '[{"kind": "hyperplane", "normal": [..], '
                             '"point": [..]}]}')
    parser.add_argument("--out", required=True,
                        help="recording to write (.npz or .csv)")
    add_law_arguments(parser)
    parser.add_argument("--duration", type=float, default=None,
                        help="stop after this many seconds (none: the Stop "
                             "button or Ctrl-C ends it)")
    parser.add_argument("--environment", choices=("pipe", "table", "none"),
                        default="pipe",
                        help="--robot sim: the rigid world simulated")
    parser.add_argument("--start", type=float, nargs=3,
                        default=[0.5, -0.2, 0.42], metavar=("X", "Y", "Z"),
                        help="--robot sim: the TCP's start position, m")


def run(args):
    from kinteach_drake import hardware, robot
    from kinteach_drake.hardware import load_surfaces
    from kinteach_drake.teach import ImpactAwareParams

    address = check_robot_argument(args.robot)
    out = recording_output(args.out)
    if args.duration is not None and not args.duration > 0:
        raise ValueError("--duration: must be > 0 s")
    surfaces, scene = load_surfaces(args.surfaces)
    thresholds = collision_thresholds(args)
    try:
        params = ImpactAwareParams(
            surfaces=surfaces, p_ths=args.p_ths, v_ths=args.v_ths,
            profile=args.profile,
            torque_rate_limit=hardware.COMMAND_TORQUE_RATE).validated()
    except ValueError as error:
        raise ValueError(f"--{str(error).replace('_', '-', 1)}") from None
    should_stop, meshcat = None, None
    if address == "sim":
        from kinteach_drake.teach import (STOP_BUTTON, MeshcatHand,
                                          StartMeshcatWithCamera)

        start = tuple(args.start)
        environment = None if args.environment == "none" else \
            args.environment
        plant = robot.SharedFr3Plant(with_tool=True)
        q0 = robot.solve_tcp_pose(plant, start)
        meshcat = StartMeshcatWithCamera()
        meshcat.AddButton(STOP_BUTTON)
        on_robot = hardware.SimulatedFr3(
            environment=environment, q0=q0, meshcat=meshcat,
            realtime_rate=1.0, scene=scene,
            operator=lambda p: MeshcatHand(p, meshcat, start))
        from kinteach_drake.teach import (DrawDampingRegion, DrawSceneRegion,
                                          Hyperplane)
        for i, surface in enumerate(surfaces):
            if isinstance(surface, Hyperplane):
                DrawDampingRegion(meshcat, surface, params.p_ths,
                                  path=f"/damping_region/{i}")
                continue
            for j, geometry in enumerate(surface.geometries(
                    on_robot.plant, on_robot.scene_graph)):
                DrawSceneRegion(meshcat, geometry, params.p_ths,
                                path=f"/damping_region/{i}/{j}")
        print(f"teaching on the simulated FR3: move the hand with the "
              f"sliders or keys (A/D, S/W, Q/E) at {meshcat.web_url()}; "
              f"'{STOP_BUTTON}' or Ctrl-C ends it", flush=True)
        should_stop = (lambda: meshcat.GetButtonClicks(STOP_BUTTON) > 0)
    else:
        on_robot = real_robot(address)
        print(f"teaching on the {on_robot.name}: guide the arm; Ctrl-C ends "
              "it (keep the user stop in hand)", flush=True)
    recover_if_asked(args, on_robot)
    result = hardware.teach_loop(
        on_robot, params, thresholds=thresholds, duration=args.duration,
        should_stop=should_stop, meta={"robot": on_robot.name},
        scene=scene)
    if meshcat is not None:
        meshcat.DeleteButton(STOP_BUTTON)
    if result.recording is not None:
        result.recording.save(out)
        print(f"wrote {out}: {result.recording.duration:.2f} s, "
              f"{result.cycles} cycles ({result.ended})")
    else:
        print(f"nothing recorded ({result.cycles} cycles)")
    if result.error is not None:
        return report_robot_error(result.error)
    return 0

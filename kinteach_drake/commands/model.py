"""``kinteach model``: a summary of the FR3 model as Drake loads it."""


def configure_parser(parser):
    parser.add_argument("--no-tool", action="store_true",
                        help="load the arm without the wiping tool")


def summary(with_tool: bool = True) -> str:
    """A human-readable summary of the FR3 plant: bodies, mass, limits, TCP."""
    from kinteach_drake import robot

    plant = robot.MakeFr3Plant(with_tool=with_tool)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, robot.FR3_READY_Q)
    limits = robot.Fr3Limits.from_plant(plant)
    mass = sum(plant.get_body(b).default_mass()
               for b in plant.GetBodyIndices(
                   plant.GetModelInstanceByName(robot.FR3_MODEL_NAME)))
    frame = robot.GetTcpFrame(plant) if with_tool else \
        robot.GetFlangeFrame(plant)
    p = frame.CalcPoseInWorld(context).translation()
    fmt = lambda a: "[" + ", ".join(f"{x:.4g}" for x in a) + "]"  # noqa: E731
    lines = [
        f"FR3 model: {robot.FR3_URL}" + ("" if not with_tool else
                                         f" + {robot.WIPING_TOOL_URL}"),
        f"  positions {plant.num_positions()}, actuators "
        f"{plant.num_actuators()}, bodies {plant.num_bodies()}",
        f"  arm mass {mass:.3f} kg",
        f"  position lower (rad) {fmt(limits.position_lower)}",
        f"  position upper (rad) {fmt(limits.position_upper)}",
        f"  velocity (rad/s)     {fmt(limits.velocity)}",
        f"  effort (N·m)         {fmt(limits.effort)}",
        f"  {frame.name()} at ready pose (m) {fmt(p)}",
        "  holding torque at ready (N·m) "
        + fmt(-plant.CalcGravityGeneralizedForces(context)),
    ]
    return "\n".join(lines)


def run(args):
    print(summary(with_tool=not args.no_tool))
    return 0

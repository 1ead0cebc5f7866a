"""``kinteach demo``: the whole framework end to end (teach, record, detect,
path, optimize, execute). Until the pipeline exists it prints the model."""


def configure_parser(parser):
    parser.add_argument("--out", default="out/demo",
                        help="output folder")


def run(args):
    from kinteach_drake.commands.model import summary
    print(summary())
    return 0

"""The teaching law's options, shared by ``kinteach teach`` and ``kinteach
robot teach``: one definition of the flags and their defaults (those of
``teach.ImpactAwareParams``, which ``tests/test_cli.py`` compares)."""

DEFAULT_P_THS = 0.15  # m
DEFAULT_V_THS = -0.002  # m/s
DEFAULT_PROFILE = "h5"


def add_law_arguments(parser):
    """--p-ths, --v-ths and --profile."""
    parser.add_argument("--p-ths", type=float, default=DEFAULT_P_THS,
                        help="damping region thickness p_ths, m (> 0)")
    parser.add_argument("--v-ths", type=float, default=DEFAULT_V_THS,
                        help="touch-down speed v_ths, m/s (< 0)")
    parser.add_argument("--profile", default=DEFAULT_PROFILE,
                        help="force profile h1..h5")

"""The ``kinteach`` command.

Each subcommand lives in its own module, which provides
``configure_parser(parser)`` (arguments, with units and defaults in the help)
and ``run(args) -> int``. Bad input of any kind (a ValueError or TOPPError
raised at a boundary, an unreadable or unwritable file, an invalid option)
ends the command with exit code 2 and one line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import sys
import warnings

from kinteach_drake import __version__

# name -> (module, one-line help). Modules are imported only when needed.
COMMANDS = {
    "demo": ("kinteach_drake.commands.demo",
             "the whole framework end to end in simulation"),
    "model": ("kinteach_drake.commands.model",
              "print a summary of the FR3 model and its limits"),
    "inspect": ("kinteach_drake.commands.inspection",
                "summary and contact transitions of a recording"),
    "teach": ("kinteach_drake.commands.teach",
              "teach in simulation from the browser (Meshcat)"),
    "optimize": ("kinteach_drake.commands.optimize",
                 "time-optimal, contact-aware reference (trajectory.csv) "
                 "from a recording"),
    "execute": ("kinteach_drake.commands.execute",
                "simulate the PD+ execution of a trajectory CSV"),
    "check": ("kinteach_drake.commands.check",
              "check a 1 kHz trajectory CSV against the FR3's limits as the "
              "robot does (exit 1 on any violation)"),
}

# `kinteach experiment NAME`: name -> (module, one-line help).
EXPERIMENTS: dict[str, tuple[str, str]] = {
    "damping-law": ("kinteach_drake.experiments.damping_law",
                    "1-D damping law: Fig. 2 and the stop of a point mass"),
    "free-motion": ("kinteach_drake.experiments.free_motion",
                    "Experiment A: free motion toward a virtual plane "
                    "(Fig. 4)"),
    "comparison": ("kinteach_drake.experiments.comparison",
                   "method comparison with simulated participants "
                   "(Table I)"),
    "wiping": ("kinteach_drake.experiments.wiping",
               "Experiment C: teach the wiping task, optimize, execute "
               "(Fig. 6)"),
    "safety": ("kinteach_drake.experiments.safety",
               "safe-stop campaign over the workspace (and with a "
               "pushing operator)"),
    "sweep": ("kinteach_drake.experiments.sweep",
              "sweep of the safe-stop law's parameters over the "
              "campaign's trials (heat maps)"),
    "surfaces": ("kinteach_drake.experiments.surfaces",
                 "approaches to surfaces read from the scene: curved, two "
                 "at once, moving"),
}

# `kinteach robot NAME`: name -> (module, one-line help).
ROBOT_COMMANDS = {
    "teach": ("kinteach_drake.commands.robot_teach",
              "teach with the impact-aware law on an FR3 (--robot IP) or "
              "the simulated one (--robot sim)"),
    "execute": ("kinteach_drake.commands.robot_execute",
                "run a checked plan on an FR3 (--robot IP) or the simulated "
                "one (--robot sim)"),
}


class _OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (no usage block)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _formatter(prog):
    return argparse.ArgumentDefaultsHelpFormatter(prog, max_help_position=36)


def _add_commands(subparsers, table):
    for name, (module, help_text) in table.items():
        sub = subparsers.add_parser(name, help=help_text,
                                    description=help_text,
                                    formatter_class=_formatter)
        sub.set_defaults(_module=module)
        importlib.import_module(module).configure_parser(sub)


def build_parser() -> argparse.ArgumentParser:
    """The ``kinteach`` argument parser: one subcommand per entry of
    COMMANDS, and ``experiment NAME`` for each entry of EXPERIMENTS (each
    subcommand's module is imported to configure its arguments)."""
    parser = _OneLineParser(
        prog="kinteach",
        description="Kinesthetic teaching with contact transitions and "
                    "time-optimized execution for the Franka FR3 (Drake).",
        formatter_class=_formatter)
    parser.add_argument("--version", action="version",
                        version=f"kinteach {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND",
                                       parser_class=_OneLineParser)
    subparsers.required = True
    _add_commands(subparsers, COMMANDS)
    experiment = subparsers.add_parser(
        "experiment", help="run one of the paper's experiments",
        description="Run one of the paper's experiments; each writes "
                    "DIR/summary.json and its figures.",
        formatter_class=_formatter)
    names = experiment.add_subparsers(dest="experiment", metavar="NAME",
                                      parser_class=_OneLineParser)
    names.required = True
    _add_commands(names, EXPERIMENTS)
    on_robot = subparsers.add_parser(
        "robot", help="teach or execute on an FR3 or the simulated one",
        description="The 1 kHz teaching and execution loops on a real FR3 "
                    "(pylibfranka) or on the simulated FR3.",
        formatter_class=_formatter)
    names = on_robot.add_subparsers(dest="robot_command", metavar="NAME",
                                    parser_class=_OneLineParser)
    names.required = True
    _add_commands(names, ROBOT_COMMANDS)
    return parser


def _fail(message: str) -> int:
    first_line = str(message).strip().splitlines()[0] if str(message).strip() \
        else "failed"
    print(f"kinteach: error: {first_line}", file=sys.stderr)
    return 2


def _show_warning(message, category, filename, lineno, file=None,
                  line=None):
    """Warnings of the package's own checks, as one line each."""
    print(f"kinteach: warning: {message}", file=sys.stderr)


@contextlib.contextmanager
def reported_warnings():
    """Records every warning raised in the block (repeats included) and,
    once the block has finished without an exception, prints each as the
    line ``kinteach: warning: MESSAGE`` on stderr."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    for warning in caught:
        _show_warning(warning.message, warning.category, warning.filename,
                      warning.lineno)


def main(argv=None) -> int:
    """Runs ``kinteach`` with the arguments ``argv`` (default: the command
    line) and returns the exit code: the command's (0 on success), 2 for
    bad input (one ``kinteach: error: ...`` line on stderr), 130 when
    interrupted. Warnings are printed as ``kinteach: warning: ...``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    warnings.showwarning = _show_warning
    module = importlib.import_module(args._module)
    from kinteach_drake.errors import KinteachError
    try:
        return int(module.run(args) or 0)
    except (ValueError, KinteachError) as error:
        return _fail(str(error))
    except OSError as error:
        where = f" {error.filename}" if error.filename else ""
        return _fail(f"{error.strerror or error}{':' if where else ''}{where}")
    except KeyboardInterrupt:
        print("kinteach: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

"""The `kinteach` command: help, version, one-line errors (in-process
through ``cli.main``; the installed entry point's start-up and ``--help`` as
a real process)."""

import subprocess

import pytest

from kinteach_drake import __version__, cli


@pytest.fixture
def run_cli(run_kinteach_in_process):
    return run_kinteach_in_process


def test_version(run_cli):
    code, out, _ = run_cli("--version")
    assert code == 0
    assert out.strip() == f"kinteach {__version__}"


def test_help_lists_commands(installed_kinteach):
    # A real process: the console script starts, imports every command's
    # module for its arguments, and prints the help.
    result = subprocess.run([installed_kinteach, "--help"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    for name in cli.COMMANDS:
        assert name in result.stdout


@pytest.mark.parametrize("name", sorted(cli.COMMANDS))
def test_every_command_has_help(run_cli, name):
    code, out, err = run_cli(name, "--help")
    assert code == 0, err
    assert "usage:" in out


def test_unknown_command_is_one_line_exit_2(run_cli):
    code, _, err = run_cli("no-such-command")
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_model_summary(run_cli):
    code, out, err = run_cli("model")
    assert code == 0, err
    assert "actuators 7" in out


@pytest.mark.parametrize("command", [
    ["demo"], ["execute"], ["teach"], ["experiment", "free-motion"],
    ["experiment", "comparison"], ["experiment", "wiping"],
    ["experiment", "safety"]])
def test_live_meshcat_is_offered(run_cli, command):
    code, out, _ = run_cli(*command, "--help")
    assert code == 0 and "--meshcat" in out


@pytest.mark.parametrize("name", sorted(cli.EXPERIMENTS))
def test_every_experiment_has_help_with_defaults(run_cli, name):
    code, out, err = run_cli("experiment", name, "--help")
    assert code == 0, err
    assert "--out" in out and "default" in out


def test_the_teaching_commands_default_to_the_laws_parameters():
    """kinteach teach and kinteach robot teach: --p-ths, --v-ths and
    --profile default to ImpactAwareParams' own values."""
    from kinteach_drake.commands import law_options
    from kinteach_drake.teach import ImpactAwareParams

    defaults = ImpactAwareParams()
    assert (law_options.DEFAULT_P_THS, law_options.DEFAULT_V_THS,
            law_options.DEFAULT_PROFILE) == \
        (defaults.p_ths, defaults.v_ths, defaults.profile)
    parser = cli.build_parser()
    for command in (["teach", "--out", "r.npz"],
                    ["robot", "teach", "--robot", "sim", "--surfaces",
                     "s.json", "--out", "r.npz"]):
        args = parser.parse_args(command)
        assert (args.p_ths, args.v_ths, args.profile) == \
            (defaults.p_ths, defaults.v_ths, defaults.profile)

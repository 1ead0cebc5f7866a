"""The `kinteach` command: help, version, one-line errors."""

import subprocess
import sys

import pytest

from kinteach_drake import __version__, cli


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "kinteach_drake.cli", *args],
                          capture_output=True, text=True, timeout=120)


def test_version():
    result = run_cli("--version")
    assert result.returncode == 0
    assert result.stdout.strip() == f"kinteach {__version__}"


def test_help_lists_commands():
    result = run_cli("--help")
    assert result.returncode == 0
    for name in cli.COMMANDS:
        assert name in result.stdout


@pytest.mark.parametrize("name", sorted(cli.COMMANDS))
def test_every_command_has_help(name):
    result = run_cli(name, "--help")
    assert result.returncode == 0, result.stderr
    assert "usage:" in result.stdout


def test_unknown_command_is_one_line_exit_2():
    result = run_cli("no-such-command")
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1
    assert "Traceback" not in result.stderr


def test_model_summary():
    result = run_cli("model")
    assert result.returncode == 0, result.stderr
    assert "actuators 7" in result.stdout


@pytest.mark.parametrize("command", [
    ["demo"], ["execute"], ["teach"], ["experiment", "free-motion"],
    ["experiment", "comparison"], ["experiment", "wiping"],
    ["experiment", "safety"]])
def test_live_meshcat_is_offered(command):
    result = run_cli(*command, "--help")
    assert result.returncode == 0 and "--meshcat" in result.stdout


@pytest.mark.parametrize("name", sorted(cli.EXPERIMENTS))
def test_every_experiment_has_help_with_defaults(name):
    result = run_cli("experiment", name, "--help")
    assert result.returncode == 0, result.stderr
    assert "--out" in result.stdout and "default" in result.stdout

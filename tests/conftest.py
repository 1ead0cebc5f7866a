"""Fixtures shared by the test modules."""

import pytest

from kinteach_drake import cli


@pytest.fixture
def run_kinteach_in_process(capsys):
    """Runs ``kinteach ARGS`` in this process (``cli.main``); returns
    (exit code, stdout, stderr)."""
    def run(*args):
        code = cli.main([str(a) for a in args])
        out, err = capsys.readouterr()
        return code, out, err

    return run

"""Fixtures shared by the test modules."""

import os
import pathlib
import shutil
import sys
import warnings

import matplotlib
import pytest

from kinteach_drake import cli

# The warning filters of a fresh ``python`` (no -W, no PYTHONWARNINGS), most
# specific last as ``warnings.filterwarnings`` inserts at the front: a real
# ``kinteach`` process does not show DeprecationWarnings that pytest would.
_FRESH_PROCESS_FILTERS = (
    ("ignore", ResourceWarning, ""),
    ("ignore", ImportWarning, ""),
    ("ignore", PendingDeprecationWarning, ""),
    ("ignore", DeprecationWarning, ""),
    ("default", DeprecationWarning, "__main__"),
)


@pytest.fixture
def run_kinteach_in_process(capfd, monkeypatch):
    """Runs ``kinteach ARGS`` in this process (``cli.main``); returns
    (exit code, stdout, stderr).

    Like a real ``kinteach`` process: argparse's exits (``--help``,
    ``--version``, a bad option) are exit codes, not exceptions; stdout and
    stderr are captured at the file-descriptor level (so what Drake's C++
    code prints counts too); the warning filters are those of a fresh
    interpreter; help is formatted for 80 columns. An unexpected exception
    propagates (a real process would print a traceback and exit 1).

    Nothing leaks into later tests: the warning filters and
    ``warnings.showwarning`` (which ``cli.main`` replaces), the working
    directory, matplotlib's rcParams (but the backend) and any figure left
    open are restored.
    """
    monkeypatch.setenv("COLUMNS", "80")

    def run(*args):
        capfd.readouterr()  # only this run's output
        cwd = os.getcwd()
        pyplot = sys.modules.get("matplotlib.pyplot")
        figures = set(pyplot.get_fignums()) if pyplot else set()
        try:
            with warnings.catch_warnings(), matplotlib.rc_context():
                warnings.resetwarnings()
                for action, category, module in _FRESH_PROCESS_FILTERS:
                    warnings.filterwarnings(action, category=category,
                                            module=module)
                try:
                    code = cli.main([str(a) for a in args])
                except SystemExit as exit_:
                    code = exit_.code
        finally:
            os.chdir(cwd)
            pyplot = sys.modules.get("matplotlib.pyplot")
            for number in set(pyplot.get_fignums() if pyplot else ()) \
                    - figures:
                pyplot.close(number)
        if code is None:
            code = 0
        elif not isinstance(code, int):  # sys.exit("message")
            print(code, file=sys.stderr)
            code = 1
        out, err = capfd.readouterr()
        return code, out, err

    return run


@pytest.fixture(scope="session")
def installed_kinteach():
    """The installed ``kinteach`` console script: the one next to this
    interpreter (``.venv/bin/kinteach``), else the one on PATH."""
    script = pathlib.Path(sys.executable).with_name("kinteach")
    found = str(script) if script.is_file() else shutil.which("kinteach")
    assert found, ("the `kinteach` entry point is not installed: "
                   "pip install -e . (make test does it)")
    return found

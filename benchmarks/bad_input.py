"""Counts the bad-input catalogue (tests/test_bad_input.py) and runs it;
writes the "bad_input" section of benchmarks/RESULTS.md.

    python benchmarks/bad_input.py            # count, run, write the section
    python benchmarks/bad_input.py --no-run   # count only (no pass/time line)
"""

import argparse
import collections
import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import test_bad_input as catalogue  # noqa: E402
from results import machine, update_section  # noqa: E402


class _Outcomes:
    """pytest plugin: the outcome of each catalogue case."""

    def __init__(self):
        self.outcomes = {}

    def pytest_runtest_logreport(self, report):
        if report.failed or report.skipped:  # in setup, call or teardown
            self.outcomes[report.nodeid] = report.outcome
        elif report.when == "call":
            self.outcomes.setdefault(report.nodeid, "passed")


def run_catalogue():
    """(passed, failed node ids, wall time s) of one pytest run."""
    import pytest

    plugin = _Outcomes()
    started = time.perf_counter()
    pytest.main([str(ROOT / "tests" / "test_bad_input.py"), "-q",
                 "-p", "no:cacheprovider", "-k",
                 "test_api_bad_input or test_cli_bad_input"],
                plugins=[plugin])
    wall = time.perf_counter() - started
    failed = sorted(k for k, v in plugin.outcomes.items() if v != "passed")
    passed = sum(v == "passed" for v in plugin.outcomes.values())
    return passed, failed, wall


def section(run: bool) -> str:
    api = collections.Counter(c.family for c in catalogue.API_CASES)
    cli = collections.Counter(c.family for c in catalogue.CLI_CASES)
    n_api, n_cli = sum(api.values()), sum(cli.values())
    lines = [
        "## Bad-input catalogue (reliability, item 5)",
        "",
        f"Measured {machine()}; `benchmarks/bad_input.py`. "
        f"`tests/test_bad_input.py` lists **{n_api + n_cli}** malformed "
        f"inputs: {n_api} through the Python API (in-process: `ValueError`, "
        "or `TOPPError` for well-formed but infeasible limits, whose one-line "
        "message names the argument or the file's line and column; no numpy "
        "RuntimeWarning on the way; no file left in the output folder) and "
        f"{n_cli} through the `kinteach` command (`cli.main` in-process, output "
        "captured at the file descriptors: exit code 2, "
        "exactly one stderr line `kinteach[ COMMAND]: error: ...`, no "
        "traceback, nothing on stdout, no file left in the output folder).",
        "",
        "| family | API cases | CLI cases |",
        "|---|---:|---:|",
    ]
    for family in list(dict.fromkeys(list(api) + list(cli))):
        lines.append(f"| {family} | {api.get(family, 0)} | "
                     f"{cli.get(family, 0)} |")
    lines.append(f"| **total** | **{n_api}** | **{n_cli}** |")
    if run:
        passed, failed, wall = run_catalogue()
        import os
        load = os.getloadavg()[0]
        lines += ["", f"Run: {passed} of {n_api + n_cli} cases pass in "
                      f"{wall:.1f} s wall time (load average {load:.1f} at "
                      "the end)."]
        if failed:
            lines.append("Failing: " + ", ".join(f"`{f}`" for f in failed))
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-run", action="store_true",
                        help="only count the cases")
    args = parser.parse_args()
    text = section(run=not args.no_run)
    print(text)
    update_section("bad_input", text)


if __name__ == "__main__":
    main()

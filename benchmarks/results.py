"""Writes one benchmark's section of benchmarks/RESULTS.md.

Each benchmark owns a section between ``<!-- NAME:begin -->`` and
``<!-- NAME:end -->`` and replaces only that, so that benchmarks can be run
one at a time. The file is written atomically.
"""

import datetime
import pathlib
import platform
import re
import sys

RESULTS = pathlib.Path(__file__).resolve().parent / "RESULTS.md"
sys.path.insert(0, str(RESULTS.parents[1]))

from kinteach_drake.fileio import atomic_output

HEADER = "# Benchmark results\n\nWritten by the scripts in `benchmarks/`; each section says when and where it was measured.\n"


def machine() -> str:
    """One line describing where and when this was measured."""
    import importlib.metadata
    import os
    return (f"{datetime.date.today().isoformat()}, {platform.machine()}, "
            f"{os.cpu_count()} cores, Python {platform.python_version()}, "
            f"drake {importlib.metadata.version('drake')}")


def update_section(name: str, markdown: str) -> pathlib.Path:
    """Replaces (or appends) section ``name`` of RESULTS.md with ``markdown``."""
    text = RESULTS.read_text() if RESULTS.exists() else HEADER
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    block = f"{begin}\n{markdown.strip()}\n{end}"
    pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end), re.S)
    if pattern.search(text):
        text = pattern.sub(lambda _: block, text)
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    with atomic_output(RESULTS) as tmp:
        tmp.write_text(text)
    return RESULTS

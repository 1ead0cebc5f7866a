"""Trial functions for the runner tests, importable by the worker
processes (which inherit this test run's sys.path): quick, deterministic,
and some that fail or kill their worker on purpose."""

import math
import os
import pathlib
import time


def square(x):
    """A result that must come back exactly (floats through JSON too)."""
    return {"x": x, "square": x * x, "root": math.sqrt(abs(x)),
            "inf": math.inf}


def slow_square(x, delay, folder):
    """``square(x)`` after ``delay`` s; a file ``x.PID`` in ``folder`` marks
    each start (so a test sees which worker runs it, and how often)."""
    pathlib.Path(folder, f"{x}.{os.getpid()}").touch()
    time.sleep(delay)
    return square(x)


def fail_for(x, bad):
    if x == bad:
        raise ValueError(f"x: {x} is the bad one")
    return square(x)


def kill_worker(x, folder):
    """Ends its worker process at once (like a crash or the OOM killer),
    every time it runs; marks each start like ``slow_square``."""
    pathlib.Path(folder, f"{x}.{os.getpid()}").touch()
    time.sleep(0.2)
    os._exit(17)

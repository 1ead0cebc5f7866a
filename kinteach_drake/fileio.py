"""Atomic file output: nothing half-written is ever left behind.

Every file the package writes goes through :func:`atomic_output`: the data
goes to a temporary file in the target's folder, which is renamed onto the
target only once it is complete (``os.replace`` is atomic on POSIX).
"""

from __future__ import annotations

import contextlib
import json
import os
import pathlib
import tempfile

import numpy as np


def ensure_output_dir(path, *, argument: str = "out") -> pathlib.Path:
    """Creates the output folder ``path`` if needed and checks it is writable.

    Raises ValueError naming ``argument`` when it cannot be used.
    """
    path = pathlib.Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(
            f"{argument}: {path} exists and is not a folder; give a folder "
            "path")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ValueError(
            f"{argument}: cannot create folder {path} ({error.strerror}); "
            "choose a writable location") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise ValueError(
            f"{argument}: folder {path} is not writable; choose a writable "
            "location")
    return path


def check_output_dir(path, *, argument: str = "out") -> pathlib.Path:
    """Checks, without creating anything, that ``ensure_output_dir(path)``
    can succeed: ``path`` is a writable folder, or the nearest existing
    folder above it is writable. For commands that validate all their input
    before they create the output folder. Raises ValueError naming
    ``argument``."""
    path = pathlib.Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(
            f"{argument}: {path} exists and is not a folder; give a folder "
            "path")
    parent = path.absolute()
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(
            f"{argument}: cannot create folder {path} ({parent} is not a "
            "writable folder); choose a writable location")
    return path


@contextlib.contextmanager
def atomic_output(path, suffix: str | None = None):
    """Yields a temporary path next to ``path``; on normal exit it is renamed
    onto ``path``, on an exception it is removed.

    ``suffix`` is the temporary file's extension (defaults to the target's,
    so that writers that look at it, such as matplotlib or numpy, work).
    """
    path = pathlib.Path(path)
    if not path.parent.is_dir():
        raise ValueError(
            f"cannot write {path}: folder {path.parent} does not exist")
    suffix = path.suffix if suffix is None else suffix
    handle, tmp_name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=suffix,
                                        dir=path.parent)
    os.close(handle)
    tmp = pathlib.Path(tmp_name)
    try:
        yield tmp
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def json_default(value):
    """The ``json.dumps`` ``default=`` of the package: numpy arrays and
    scalars, and paths. (write_json turns arrays into lists beforehand, but
    recording's meta is dumped as is, so that NaN in it is an error.)"""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, pathlib.PurePath):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def write_json(path, data) -> pathlib.Path:
    """Writes ``data`` as indented JSON, atomically (numpy values allowed;
    NaN/inf are written as null, since JSON has no such numbers)."""
    text = json.dumps(_replace_nonfinite(data), indent=2, default=json_default,
                      allow_nan=False)
    with atomic_output(path) as tmp:
        tmp.write_text(text + "\n")
    return pathlib.Path(path)


def _replace_nonfinite(value):
    if isinstance(value, dict):
        return {k: _replace_nonfinite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_replace_nonfinite(v) for v in value]
    if isinstance(value, np.ndarray):
        return _replace_nonfinite(value.tolist())
    if isinstance(value, (float, np.floating)) and not np.isfinite(value):
        return None
    return value


def save_figure(fig, path) -> pathlib.Path:
    """Saves a matplotlib figure atomically (PNG at 120 dpi by default) and
    closes it (also when saving fails): every figure here is made to be
    written once."""
    import matplotlib.pyplot as plt

    try:
        with atomic_output(path) as tmp:
            fig.savefig(tmp, dpi=120, bbox_inches="tight")
    finally:
        plt.close(fig)
    return pathlib.Path(path)

"""The surfaces file of ``kinteach robot teach --surfaces FILE``: JSON,
the robot's base frame, metres::

    {"surfaces": [
        {"kind": "hyperplane", "normal": [0, 0, 1], "point": [0.5, 0, 0.26]}
    ]}

Each entry names its ``kind``: the surface kinds the teaching controller
supports (SURFACE_KINDS; today the hyperplane, ``teach.Hyperplane``:
unit ``normal`` pointing into free space, a ``point`` on the plane). The
TCP is the tool tip's centre, so raise a plane by the tip radius.
"""

from __future__ import annotations

import json
import pathlib

from kinteach_drake.fileio import write_json

SURFACE_KINDS = ("hyperplane",)


def _hyperplane(entry, where):
    from kinteach_drake.teach import Hyperplane

    unknown = sorted(set(entry) - {"kind", "normal", "point"})
    if unknown:
        raise ValueError(f"{where}: unknown field {unknown[0]!r} (a "
                         "hyperplane has normal and point)")
    for field in ("normal", "point"):
        if field not in entry:
            raise ValueError(f"{where}: missing {field!r} (3 numbers, base "
                             "frame)")
    try:
        return Hyperplane(entry["normal"], entry["point"])
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None


def load_surfaces(path, *, argument: str = "--surfaces") -> tuple:
    """The surfaces of a surfaces file (see the module docstring); a bad
    file is a ValueError naming ``argument``, the file, the entry and the
    field."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise ValueError(f"{argument}: {path}: no such file")
    try:
        data = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{argument}: {path} is not JSON ({error})") \
            from None
    entries = data.get("surfaces") if isinstance(data, dict) else None
    if not isinstance(entries, list) or not entries:
        raise ValueError(f"{argument}: {path}: expected "
                         '{"surfaces": [{"kind": "hyperplane", ...}, ...]} '
                         "with at least one surface")
    surfaces = []
    for i, entry in enumerate(entries, 1):
        where = f"{argument}: {path}: surface {i}"
        if not isinstance(entry, dict):
            raise ValueError(f"{where}: expected an object with a 'kind'")
        kind = entry.get("kind")
        if kind not in SURFACE_KINDS:
            raise ValueError(f"{where}: unknown kind {kind!r}; the kinds "
                             f"are {', '.join(SURFACE_KINDS)}")
        surfaces.append(_hyperplane(entry, where))
    return tuple(surfaces)


def save_surfaces(path, surfaces) -> pathlib.Path:
    """Writes ``surfaces`` (``teach.Hyperplane``s) as a surfaces file,
    atomically."""
    from kinteach_drake.teach import Hyperplane

    entries = []
    for surface in surfaces:
        if not isinstance(surface, Hyperplane):
            raise ValueError(f"surfaces: only the kinds {SURFACE_KINDS} can "
                             f"be saved, got {type(surface).__name__}")
        entries.append({"kind": "hyperplane",
                        "normal": surface.normal.tolist(),
                        "point": surface.point.tolist()})
    return write_json(path, {"surfaces": entries})

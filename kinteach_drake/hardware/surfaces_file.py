"""The surfaces file of ``kinteach robot teach --surfaces FILE``: JSON,
the robot's base frame, metres::

    {"surfaces": [
        {"kind": "hyperplane", "normal": [0, 0, 1], "point": [0.5, 0, 0.26]},
        {"kind": "cylinder", "center": [0.5, 0, 0.2], "axis": [0, 1, 0],
         "radius": 0.05, "length": 0.6},
        {"kind": "sphere", "center": [0.45, 0.2, 0.1], "radius": 0.06},
        {"kind": "box", "center": [0.6, -0.2, 0.05], "size": [0.2, 0.2, 0.1]}
    ]}

Each entry names its ``kind``, one of the surface kinds the teaching
controller supports (SURFACE_KINDS):

- ``hyperplane`` (``teach.Hyperplane``): unit ``normal`` pointing into free
  space, a ``point`` on the plane. The TCP is the tool tip's centre, so
  raise a plane by the tip radius;
- ``sphere``, ``box`` (axis-aligned, its 3 edge lengths ``size``) and
  ``cylinder`` (``axis``, ``radius``, ``length``), each at ``center``: an
  object of the scene (``robot.SceneObject``) whose real geometry the law
  reads through SceneGraph (``teach.SceneSurface``; distances are to the
  tool tip's surface). An optional ``name`` names it (default
  ``surface_<i>``).
"""

from __future__ import annotations

import json
import pathlib
from typing import NamedTuple

from kinteach_drake.fileio import write_json

SURFACE_KINDS = ("hyperplane", "sphere", "box", "cylinder")
# The fields of each scene kind (besides "kind" and the optional "name").
SCENE_FIELDS = {"sphere": ("center", "radius"),
                "box": ("center", "size"),
                "cylinder": ("center", "axis", "radius", "length")}


class SurfacesFile(NamedTuple):
    """A surfaces file: the law's ``surfaces`` (``teach.Hyperplane``s and
    ``teach.SceneSurface``s, in the file's order) and the ``scene``
    objects (``robot.SceneObject``s) the scene surfaces mark."""

    surfaces: tuple
    scene: tuple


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


def _scene_object(entry, kind, name, where):
    from kinteach_drake import robot

    fields = SCENE_FIELDS[kind]
    unknown = sorted(set(entry) - {"kind", "name", *fields})
    if unknown:
        raise ValueError(f"{where}: unknown field {unknown[0]!r} (a {kind} "
                         f"has {', '.join(fields)} and an optional name)")
    missing = [f for f in fields if f not in entry]
    if missing:
        raise ValueError(f"{where}: missing {missing[0]!r} (a {kind} has "
                         f"{', '.join(fields)}; metres, base frame)")
    values = [entry[f] for f in fields]
    try:
        if kind == "sphere":
            return robot.sphere_object(name, *values)
        if kind == "box":
            return robot.box_object(name, *values)
        return robot.cylinder_object(name, *values)
    except (ValueError, TypeError) as error:
        raise ValueError(f"{where}: {error}") from None


def load_surfaces(path, *, argument: str = "--surfaces") -> SurfacesFile:
    """The surfaces and scene objects of a surfaces file (see the module
    docstring); a bad file is a ValueError naming ``argument``, the file,
    the entry and the field."""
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
    from kinteach_drake.teach import SceneSurface

    surfaces, scene = [], []
    for i, entry in enumerate(entries, 1):
        where = f"{argument}: {path}: surface {i}"
        if not isinstance(entry, dict):
            raise ValueError(f"{where}: expected an object with a 'kind'")
        kind = entry.get("kind")
        if kind not in SURFACE_KINDS:
            raise ValueError(f"{where}: unknown kind {kind!r}; the kinds "
                             f"are {', '.join(SURFACE_KINDS)}")
        if kind == "hyperplane":
            surfaces.append(_hyperplane(entry, where))
            continue
        name = entry.get("name", f"surface_{i}")
        if not isinstance(name, str) or not name or name in {
                item.name for item in scene}:
            raise ValueError(f"{where}: name must be a new, non-empty "
                             f"string, got {name!r}")
        scene.append(_scene_object(entry, kind, name, where))
        surfaces.append(SceneSurface(name))
    return SurfacesFile(tuple(surfaces), tuple(scene))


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

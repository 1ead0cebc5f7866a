"""Lazy public names for the stage packages (PEP 562).

Each stage's ``__init__`` lists its public names and the module that
defines each one; a name is imported on first use. So
``from kinteach_drake.teach import damping`` (the 1-D analysis) does not
load Drake, and ``kinteach --help`` stays fast.
"""

from __future__ import annotations

import importlib


def lazy_exports(package: str, modules: dict):
    """``(__getattr__, __dir__, __all__)`` for ``package``, whose public
    names are given as {module (relative to the package): (names, ...)}."""
    where = {name: module for module, names in modules.items()
             for name in names}

    def __getattr__(name):
        module = where.get(name)
        if module is None:
            raise AttributeError(
                f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        globals_of_package = importlib.import_module(package).__dict__
        globals_of_package[name] = value
        return value

    def __dir__():
        return sorted(set(where) | set(
            importlib.import_module(package).__dict__))

    return __getattr__, __dir__, sorted(where)

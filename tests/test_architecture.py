"""The package's layout, checked on its source with ``ast``: one
sub-package per stage of the data flow, imported only downstream, no
module using another module's private names, each constant defined once.

Stages, upstream first (a module may import from its own stage and from
the stages before it):

    foundation (errors, fileio, _exports) → robot → teach → record →
    plan → execute → hardware → experiments → commands and cli
"""

import ast
import importlib
import pathlib

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "kinteach_drake"
STAGES = ("foundation", "robot", "teach", "record", "plan", "execute",
          "hardware", "experiments", "cli")
FOUNDATION = {"__init__", "errors", "fileio", "_exports"}
PUBLIC_PACKAGES = ("robot", "teach", "record", "plan", "execute",
                   "hardware")


def _module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _stage(module: str) -> int:
    """The index in STAGES of a kinteach_drake module."""
    parts = module.split(".")
    if len(parts) == 1 or (len(parts) == 2 and parts[1] in FOUNDATION):
        return 0
    top = parts[1]
    if top in ("commands", "cli"):
        return STAGES.index("cli")
    return STAGES.index(top)


def _sources():
    return {_module_name(p): ast.parse(p.read_text(), filename=str(p))
            for p in sorted(PACKAGE.rglob("*.py"))}


SOURCES = _sources()


def _imports(tree):
    """(imported module, imported name or None, line) of every import of a
    kinteach_drake module in ``tree``, at any depth (function-local
    imports count too)."""
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and \
                node.module and node.module.split(".")[0] == "kinteach_drake":
            for alias in node.names:
                yield node.module, alias.name, node.lineno
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "kinteach_drake":
                    yield alias.name, None, node.lineno


def _is_module(name: str) -> bool:
    return name in SOURCES


def test_the_scan_sees_the_stages():
    # A scan that found nothing would pass every check below.
    stages = {_stage(m) for m in SOURCES}
    assert stages == set(range(len(STAGES)))
    assert sum(1 for _ in _imports(SOURCES["kinteach_drake.plan.topp"])) > 3


def _downstream_imports(sources):
    found = []
    for module, tree in sources.items():
        for target, name, line in _imports(tree):
            full = f"{target}.{name}" if name and _is_module(
                f"{target}.{name}") else target
            if _stage(full) > _stage(module):
                found.append(f"{module}:{line} imports {full} "
                             f"({STAGES[_stage(full)]} is downstream of "
                             f"{STAGES[_stage(module)]})")
    return found


def test_stages_import_only_upstream():
    assert _downstream_imports(SOURCES) == []


def _private_uses(sources):
    """Private names of one module used in another: ``from m import _x``
    and ``alias._x`` where ``alias`` is an imported kinteach module."""
    found = []
    for module, tree in sources.items():
        aliases = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and \
                    node.module and node.module.startswith("kinteach_drake"):
                for alias in node.names:
                    if alias.name.startswith("_") and not \
                            alias.name.startswith("__") and not _is_module(
                            f"{node.module}.{alias.name}"):
                        found.append(f"{module}:{node.lineno} imports "
                                     f"{node.module}.{alias.name}")
                    if _is_module(f"{node.module}.{alias.name}"):
                        aliases[alias.asname or alias.name] = \
                            f"{node.module}.{alias.name}"
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.startswith("kinteach_drake") and \
                            alias.asname:
                        aliases[alias.asname] = alias.name
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and isinstance(
                    node.value, ast.Name) and node.value.id in aliases and \
                    node.attr.startswith("_") and not node.attr.startswith(
                        "__"):
                found.append(f"{module}:{node.lineno} uses "
                             f"{aliases[node.value.id]}.{node.attr}")
    return found


def test_no_module_uses_another_modules_private_names():
    assert _private_uses(SOURCES) == []


def _constants(sources):
    """{NAME: [modules]} of the module-level UPPER_CASE public names."""
    defined = {}
    for module, tree in sources.items():
        for node in tree.body:
            targets = (node.targets if isinstance(node, ast.Assign) else
                       [node.target] if isinstance(node, ast.AnnAssign)
                       else [])
            for target in targets:
                names = (target.elts if isinstance(target, ast.Tuple)
                         else [target])
                for name in names:
                    if isinstance(name, ast.Name) and name.id.isupper() \
                            and not name.id.startswith("_"):
                        defined.setdefault(name.id, []).append(module)
    return defined


def test_each_constant_is_defined_once():
    twice = {name: modules for name, modules in _constants(SOURCES).items()
             if len(modules) > 1}
    assert twice == {}


@pytest.mark.parametrize("package", PUBLIC_PACKAGES)
def test_every_public_name_of_a_stage_resolves(package):
    stage = importlib.import_module(f"kinteach_drake.{package}")
    assert stage.__all__, package
    for name in stage.__all__:
        assert not name.startswith("_")
        getattr(stage, name)  # each resolves to its module's definition
    with pytest.raises(AttributeError, match="no attribute"):
        getattr(stage, "no_such_name")


# The checks must fail on what they are meant to catch.

def _parse(**modules):
    return {name: ast.parse(text) for name, text in modules.items()}


def test_the_checks_catch_violations():
    bad = _parse(**{
        "kinteach_drake.teach.x": (
            "from kinteach_drake.plan import solve_topp\n"
            "from kinteach_drake.robot.model import _shared_fr3_plant\n"),
        "kinteach_drake.record.y": (
            "def f():\n"
            "    from kinteach_drake.execute import metrics\n"
            "    from kinteach_drake.plan import _program\n"
            "    return _program._presolve\n"
            "LIMIT = 1\n"),
        "kinteach_drake.plan.z": "LIMIT = 2\n",
    })
    down = _downstream_imports(bad)
    assert any("teach.x" in d and "plan" in d for d in down)
    assert any("record.y" in d and "execute" in d for d in down)
    private = _private_uses(bad)
    assert any("_shared_fr3_plant" in p for p in private)
    assert any("_program._presolve" in p for p in private)
    assert _constants(bad)["LIMIT"] == ["kinteach_drake.record.y",
                                        "kinteach_drake.plan.z"]

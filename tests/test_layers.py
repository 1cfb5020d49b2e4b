"""The package's layers, read from the imports in its source (module level and inside functions):
the maths imports no pipeline, simulator or faces; the pipeline and the data import neither the
simulator, the evaluation nor the faces; the evaluation imports no faces."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "litebot"

MATHS = {"rotations", "camera", "kabsch", "icp", "metrics", "noise", "resources", "jsonio",
         "tutorial", "settings"}  # tutorial: the notebooks' fast flag and references, no imports of ours
PIPELINE = {"robot", "keypoints", "matching", "foreground", "lifting", "estimate", "align",
            "transfer", "retrieval", "vit", "stages", "bot"}
DATA = {"demo", "scenes", "record"}
EVALUATION = {"evaluate", "report", "sweep"}  # sweep: notebook 09's settings against outcomes
SIM, FACES = {"sim"}, {"viz", "widgets", "cli"}


def _layer(module: str) -> str:
    top = module.split(".")[0]
    for name, members in (("maths", MATHS), ("pipeline", PIPELINE), ("data", DATA),
                          ("evaluation", EVALUATION), ("sim", SIM), ("faces", FACES)):
        if top in members:
            return name
    return "package" if module == "" else "unknown"


def _imports(path: Path) -> set:
    """The litebot modules ``path`` imports, relative to the package (``"sim.world"``)."""
    rel = path.relative_to(PACKAGE).with_suffix("")
    parts = list(rel.parts)
    package = parts[:-1] if parts[-1] != "__init__" else parts[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)] if node.level > 1 else package
                target = base + (node.module.split(".") if node.module else [])
            elif (node.module or "").split(".")[0] == "litebot":
                target = node.module.split(".")[1:]
            else:
                continue
            found.add(".".join(target))
            for alias in node.names:  # "from . import bot" names a module
                if (PACKAGE.joinpath(*target, alias.name + ".py")).exists():
                    found.add(".".join(target + [alias.name]))
        elif isinstance(node, ast.Import):
            found |= {a.name.split(".", 1)[1] if "." in a.name else "" for a in node.names
                      if a.name.split(".")[0] == "litebot"}
    return found


RULES = {"maths": {"pipeline", "data", "sim", "faces", "evaluation"},
         "pipeline": {"sim", "evaluation", "faces"},
         "data": {"sim", "evaluation", "faces"},
         "evaluation": {"faces"}}

MODULES = sorted(p for p in PACKAGE.rglob("*.py"))


def _name(path: Path) -> str:
    return ".".join(path.relative_to(PACKAGE).with_suffix("").parts).removesuffix("__init__").rstrip(".")


def test_every_module_has_a_layer():
    unknown = [_name(p) for p in MODULES if _layer(_name(p)) == "unknown"]
    assert unknown == [], f"give these modules a layer in tests/test_layers.py: {unknown}"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_module_imports_a_layer_it_must_not(path):
    me = _layer(_name(path))
    banned = RULES.get(me, set())
    bad = sorted(m for m in _imports(path) if _layer(m) in banned)
    assert bad == [], f"{path.relative_to(PACKAGE)} ({me}) imports {bad}"


def test_the_reader_sees_imports_inside_functions_too():
    # litebot/cli.py imports the evaluation inside its commands: the reader must see it
    assert "evaluate" in _imports(PACKAGE / "cli.py") and "viz.evaluate" in _imports(PACKAGE / "cli.py")
    assert "sim.world" in _imports(PACKAGE / "sim" / "process.py")

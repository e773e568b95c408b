"""sim.physics.engine: the one module that imports pybullet; everything else goes through it."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("protocol", "sim", "server", "worker", "taskmanager", "modgait")


def _imports_pybullet(path: Path) -> bool:
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import) and any(a.name.split(".")[0] == "pybullet" for a in node.names):
            return True
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "pybullet":
            return True
    return False


def test_only_the_engine_module_imports_pybullet() -> None:
    importers = sorted(
        str(p.relative_to(ROOT)) for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py") if _imports_pybullet(p)
    )
    assert importers == ["sim/physics/engine.py"]


def test_episode_values_are_pure() -> None:
    # sim.trial types and builds plans and outcomes without the engine
    assert not _imports_pybullet(ROOT / "sim" / "episode_values.py")
    tree = ast.parse((ROOT / "sim" / "episode_values.py").read_text())
    modules = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert not any(m and m.startswith("sim.physics") for m in modules)

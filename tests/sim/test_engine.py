"""modgait.sim.physics.engine: the one module that imports pybullet; everything else goes through it."""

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
    assert not any(m and m.startswith("modgait.sim.physics") for m in modules)


def test_trials_use_the_engine_client_even_if_another_connected_first() -> None:
    # before the adapter, body and episode calls went to pybullet's default client (the
    # first one connected in the process), so a client opened earlier by someone else
    # silently got half the trial: the walk "walked" 4 mm
    import json
    import subprocess
    import sys

    from modgait.sim.gaits import quadruped_cpg_walk

    from modgait import sim

    prob = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"},
            "sim": {"duration_s": 2.0}}
    code = (
        "import json, sys, pybullet\nfrom modgait import sim\n"
        "pybullet.connect(pybullet.DIRECT)\n"
        "from modgait.sim.gaits import quadruped_cpg_walk\n"
        "print(repr(sim.evaluate(json.loads(sys.argv[1]), quadruped_cpg_walk(), 3).fitness))\n"
    )
    out = subprocess.run([sys.executable, "-c", code, json.dumps(prob)], capture_output=True, text=True,
                         timeout=120, check=True)
    assert out.stdout.strip() == repr(sim.evaluate(prob, quadruped_cpg_walk(), 3).fitness)

"""The package graph, bottom to top, with no cycles (README, "Architecture"):

protocol, sim  ->  server, worker, taskmanager  ->  modgait (experiment application, CLI)

Each package may import only the packages listed for it below. Read from the source (every
import statement, including those inside functions), so a lazy import cannot hide an edge.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
OURS = ("protocol", "sim", "server", "worker", "taskmanager", "modgait")
ALLOWED = {
    "protocol": set(),
    "sim": set(),
    "server": {"protocol", "sim"},
    "worker": {"protocol", "sim"},
    "taskmanager": {"protocol", "sim"},
    "modgait": {"protocol", "sim", "server", "worker", "taskmanager"},
}


def imported_packages(package: str, root: Path = ROOT) -> dict[str, set[str]]:
    """Our top-level packages that `package` imports, each with the files that import it."""
    found: dict[str, set[str]] = {}
    for path in sorted((root / package).rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top in OURS and top != package:
                    found.setdefault(top, set()).add(str(path.relative_to(root)))
    return found


@pytest.mark.parametrize("package", OURS)
def test_package_imports_only_what_lies_below_it(package: str) -> None:
    found = imported_packages(package)
    illegal = {dep: sorted(files) for dep, files in found.items() if dep not in ALLOWED[package]}
    assert not illegal, f"{package} imports packages above or beside it: {illegal}"


def test_the_allowed_graph_has_no_cycles() -> None:
    # A guard on the table itself: an edge added both ways would make the test above useless.
    for package, deps in ALLOWED.items():
        for dep in deps:
            assert package not in ALLOWED[dep], f"{package} <-> {dep}"


def test_the_checker_sees_a_lazy_import(tmp_path: Path) -> None:
    # Lazy imports inside functions (as in the CLI) are edges too.
    (tmp_path / "sim").mkdir()
    (tmp_path / "sim" / "lazy.py").write_text("def f():\n    from server.app import create_app\n")
    assert imported_packages("sim", root=tmp_path) == {"server": {"sim/lazy.py"}}

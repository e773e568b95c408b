"""The package graph, bottom to top, with no cycles (README, "Architecture"):

modgait.protocol, modgait.sim  ->  modgait.server, .worker, .taskmanager  ->  modgait (CLI,
experiment application)  ->  bench/ (benchmarks) and experiments/ (a study's notebook code
beside its data), which nothing imports, not even each other

Everything imports as ``modgait.*``; the folders (``sim/``, ``server/``, ...) are where each
layer's files live. Each layer may import only the layers listed for it below. Read from the
source: every import statement, including those inside functions, and the imports hidden in
strings that a subprocess runs (``python -c "from modgait.cli import main"``,
``python -m modgait``), so neither a lazy import nor a child process can hide an edge.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("protocol", "sim", "server", "worker", "taskmanager")
TOP = "modgait"  # modgait/ itself: the CLI, the experiment application, the results helpers
ALLOWED = {
    "protocol": set(),
    "sim": set(),
    "server": {"protocol", "sim"},
    "worker": {"protocol", "sim"},
    "taskmanager": {"protocol", "sim"},
    TOP: {"protocol", "sim", "server", "worker", "taskmanager"},
    "bench": {"protocol", "sim", "server", "worker", "taskmanager", TOP},
    "experiments": {"protocol", "sim", "server", "worker", "taskmanager", TOP},
}
LABS = ("bench", "experiments")  # the folders above the product, which are not installed
# the import names before everything moved under modgait: nothing may use them any more
OLD_NAMES = set(LAYERS)


def layer_of(module: str, names: tuple[str, ...] = ()) -> set[str]:
    """The layers an import of `module` (``from module import names``) reaches."""
    parts = module.split(".")
    if parts[0] in LABS:
        return {parts[0]}
    if parts[0] != "modgait":
        return set()
    if len(parts) > 1:
        return {parts[1] if parts[1] in LAYERS else TOP}
    # `from modgait import sim` reaches sim; `from modgait import __version__` the top
    return {name if name in LAYERS else TOP for name in names} or {TOP}


def imports_in(tree: ast.AST) -> Iterator[tuple[str, tuple[str, ...]]]:
    """(module, imported names) of every import statement, and of the code in strings."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, ()
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module, tuple(alias.name for alias in node.names)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and "import " in node.value:
            try:
                inner = ast.parse(node.value)
            except SyntaxError:
                continue  # prose that mentions imports, not code
            yield from imports_in(inner)
        elif isinstance(node, (ast.List, ast.Tuple)):
            # [sys.executable, "-m", "modgait", ...]: a child process running a module
            values = [e.value if isinstance(e, ast.Constant) else None for e in node.elts]
            for flag, module in zip(values, values[1:], strict=False):
                if flag == "-m" and isinstance(module, str):
                    yield module, ()


def files_of(layer: str, root: Path) -> list[Path]:
    if layer == TOP:
        folder = root / "modgait"
    elif layer in LABS:
        folder = root / layer
    else:
        folder = root / layer
    return sorted(folder.rglob("*.py"))


def imported_layers(layer: str, root: Path = ROOT) -> dict[str, set[str]]:
    """The other layers that `layer`'s files import, each with the files that import it."""
    found: dict[str, set[str]] = {}
    for path in files_of(layer, root):
        tree = ast.parse(path.read_text(), filename=str(path))
        for module, names in imports_in(tree):
            for dep in layer_of(module, names):
                if dep != layer:
                    found.setdefault(dep, set()).add(str(path.relative_to(root)))
    return found


@pytest.mark.parametrize("layer", list(ALLOWED))
def test_layer_imports_only_what_lies_below_it(layer: str) -> None:
    found = imported_layers(layer)
    illegal = {dep: sorted(files) for dep, files in found.items() if dep not in ALLOWED[layer]}
    assert not illegal, f"{layer} imports layers above or beside it: {illegal}"


def test_the_allowed_graph_has_no_cycles() -> None:
    # A guard on the table itself: an edge added both ways would make the test above useless.
    for layer, deps in ALLOWED.items():
        for dep in deps:
            assert layer not in ALLOWED[dep], f"{layer} <-> {dep}"


def test_nothing_imports_the_old_top_level_names() -> None:
    # `import sim` would still resolve from a checkout (the repository is on sys.path in the
    # tests) and load a second copy of the package beside modgait.sim.
    offenders = []
    for path in sorted(ROOT.rglob("*.py")):
        if any(part.startswith(".") or part in {"build", "node_modules"} for part in path.relative_to(ROOT).parts):
            continue
        tree = ast.parse(path.read_text(), filename=str(path))
        for module, _ in imports_in(tree):
            if module.split(".")[0] in OLD_NAMES:
                offenders.append(f"{path.relative_to(ROOT)}: {module}")
    assert not offenders, offenders


def test_the_checker_sees_a_lazy_import(tmp_path: Path) -> None:
    # Lazy imports inside functions (as in the CLI) are edges too.
    (tmp_path / "sim").mkdir()
    (tmp_path / "sim" / "lazy.py").write_text("def f():\n    from modgait.server.app import create_app\n")
    assert imported_layers("sim", root=tmp_path) == {"server": {"sim/lazy.py"}}


def test_the_checker_sees_imports_a_subprocess_runs(tmp_path: Path) -> None:
    (tmp_path / "server").mkdir()
    (tmp_path / "server" / "child.py").write_text(
        "import sys\n"
        "A = [sys.executable, '-c', 'from modgait.cli import main; main()']\n"
        "B = [sys.executable, '-m', 'modgait.worker']\n"
    )
    assert imported_layers("server", root=tmp_path) == {TOP: {"server/child.py"}, "worker": {"server/child.py"}}


def test_the_checker_sees_a_product_module_naming_the_lab(tmp_path: Path) -> None:
    (tmp_path / "modgait").mkdir()
    (tmp_path / "modgait" / "lab.py").write_text("from bench import sim_speed\nfrom experiments.fast_gaits import common\n")
    assert imported_layers(TOP, root=tmp_path) == {"bench": {"modgait/lab.py"}, "experiments": {"modgait/lab.py"}}


def test_the_studies_notebook_code_lives_with_its_data_not_in_bench() -> None:
    # bench/ keeps benchmarks: a study's pipeline is under experiments/, beside the records it wrote
    assert not (ROOT / "bench" / "gait_study").exists()
    assert (ROOT / "experiments" / "fast_gaits" / "cli.py").exists()


def test_setup_installs_one_top_level_name(monkeypatch: pytest.MonkeyPatch) -> None:
    # What setup.py hands setuptools is what a wheel installs: every package under modgait,
    # and every folder of code in the repository's layers among them.
    import runpy

    import setuptools

    seen: dict[str, object] = {}
    monkeypatch.setattr(setuptools, "setup", lambda **kwargs: seen.update(kwargs))
    monkeypatch.chdir(ROOT)
    runpy.run_path(str(ROOT / "setup.py"))
    packages = set(seen["packages"])  # type: ignore[arg-type]
    assert {name.split(".")[0] for name in packages} == {"modgait"}
    for layer in (*LAYERS, TOP):
        for init in files_of(layer, ROOT):
            folder = init.parent.relative_to(ROOT).parts
            name = ".".join(folder if layer == TOP else ("modgait", *folder))
            assert name in packages, f"{init.parent} is not installed"

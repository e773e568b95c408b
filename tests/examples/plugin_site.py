"""Make examples/modgait-example-plugins importable *and discoverable* without pip.

``importlib.metadata`` finds entry points in ``*.dist-info`` folders on ``sys.path``; this
writes one (METADATA + entry_points.txt, generated from the example's own pyproject.toml,
so the test uses exactly the entry points a pip install would declare) into a temporary
folder. Together with the example's ``src`` folder, that folder is what a test puts on
``sys.path`` (in process) or on ``PYTHONPATH`` (child processes: server, workers, task
manager). This is what ``pip install`` would do, minus the copying: no network, no build,
and a child process without that ``PYTHONPATH`` is a host without the plugins.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "modgait-example-plugins"


def example_project() -> dict:
    return tomllib.loads((EXAMPLE / "pyproject.toml").read_text(encoding="utf-8"))["project"]


def write_site(folder: Path) -> list[str]:
    """The sys.path entries that make the example package installed; returns them."""
    project = example_project()
    name, version = project["name"], project["version"]
    info = folder / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir(parents=True, exist_ok=True)
    (info / "METADATA").write_text(
        f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n", encoding="utf-8"
    )
    lines = []
    for group, points in project["entry-points"].items():
        lines.append(f"[{group}]")
        lines += [f"{key} = {value}" for key, value in points.items()]
        lines.append("")
    (info / "entry_points.txt").write_text("\n".join(lines), encoding="utf-8")
    return [str(folder), str(EXAMPLE / "src")]

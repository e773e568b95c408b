"""The example plugin package, made discoverable for the tests (see plugin_site.py)."""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

_here = Path(__file__).resolve().parent
if str(_here) not in sys.path:
    sys.path.insert(0, str(_here))
plugin_site = importlib.import_module("plugin_site")


def _refresh() -> None:
    from modgait.sim.plugins import REGISTRIES

    from modgait.recipes import recipes

    for registry in (*REGISTRIES.values(), recipes):
        registry.refresh()
    importlib.invalidate_caches()


@pytest.fixture
def example_plugins(tmp_path: Path) -> Iterator[list[str]]:
    """The example package installed in this process (and on PYTHONPATH for children);
    removed again afterwards, so other tests see only modgait's own plugins."""
    entries = plugin_site.write_site(tmp_path / "site")
    old_path = list(sys.path)
    old_env = os.environ.get("PYTHONPATH")
    sys.path[:0] = entries
    os.environ["PYTHONPATH"] = os.pathsep.join([*entries, *([old_env] if old_env else [])])
    _refresh()
    try:
        yield entries
    finally:
        sys.path[:] = old_path
        if old_env is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = old_env
        for mod in [m for m in sys.modules if m.startswith("modgait_example_plugins")]:
            del sys.modules[mod]
        _refresh()


@pytest.fixture
def install_later(tmp_path: Path) -> Iterator[Callable[[], Path]]:
    """``install()`` puts the example package on sys.path *without* telling the registries
    (as ``pip install`` beside a running server would); returns its dist-info folder.
    Everything is removed again afterwards."""
    old_path = list(sys.path)
    _refresh()

    def install() -> Path:
        sys.path[:0] = plugin_site.write_site(tmp_path / "site")
        importlib.invalidate_caches()
        return next((tmp_path / "site").glob("*.dist-info"))

    try:
        yield install
    finally:
        sys.path[:] = old_path
        for mod in [m for m in sys.modules if m.startswith("modgait_example_plugins")]:
            del sys.modules[mod]
        _refresh()

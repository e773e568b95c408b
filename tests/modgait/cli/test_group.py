"""The `modgait` command group itself (modgait/cli/__init__.py)."""

from __future__ import annotations

import importlib
import sys
import types

import click
from click.testing import CliRunner

from modgait.cli import _COMMANDS, main


def test_ctrl_c_in_a_subcommand_exits_130_not_aborted(monkeypatch):
    """A Ctrl-C is status 130 (128 + SIGINT) as a shell reports it, wherever it lands,
    the subcommand's lazy import included; not click's "Aborted!" with status 1."""

    @click.command("boom")
    def boom() -> None:
        raise KeyboardInterrupt

    module = types.ModuleType("modgait_test_boom")
    module.boom = boom  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "modgait_test_boom", module)
    monkeypatch.setitem(_COMMANDS, "boom", ("modgait_test_boom", "boom", "raises"))
    result = CliRunner().invoke(main, ["boom"])
    assert result.exit_code == 130, result.output
    assert "Aborted" not in result.output and "interrupted" in result.output


def test_ctrl_c_that_python_drops_during_the_lazy_import_still_stops_the_command(monkeypatch, capsys, drop_in_finaliser):
    ran = []

    @click.command("quiet")
    def quiet() -> None:
        ran.append(True)

    module = types.ModuleType("modgait_test_quiet")
    module.quiet = quiet  # type: ignore[attr-defined]
    real_import = importlib.import_module

    def import_dropping_an_interrupt(name: str) -> types.ModuleType:
        if name == "modgait_test_quiet":
            drop_in_finaliser(KeyboardInterrupt())  # as a Ctrl-C landing in importlib's callback
            return module
        return real_import(name)

    monkeypatch.setattr(importlib, "import_module", import_dropping_an_interrupt)
    monkeypatch.setitem(_COMMANDS, "quiet", ("modgait_test_quiet", "quiet", "does nothing"))
    result = CliRunner().invoke(main, ["quiet"])
    assert result.exit_code == 130, result.output
    assert ran == [] and "interrupted" in result.output
    assert "Traceback" not in result.output + capsys.readouterr().err  # not printed as "Exception ignored"

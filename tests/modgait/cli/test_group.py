"""The `modgait` command group itself (modgait/cli/__init__.py)."""

from __future__ import annotations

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

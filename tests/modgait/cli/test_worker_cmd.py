"""`modgait worker`: its options reach the worker's configuration, bad ones are refused."""

from __future__ import annotations

from typing import Any

import pytest
from click.testing import CliRunner

from modgait.cli import main


def test_max_batch_reaches_the_worker_config(monkeypatch: pytest.MonkeyPatch) -> None:
    from modgait import worker

    seen: list[Any] = []
    monkeypatch.setattr(worker, "run_workers", lambda config: seen.append(config) or 0)
    result = CliRunner().invoke(main, ["worker", "--server", "http://127.0.0.1:1", "--batch", "2",
                                       "--max-batch", "3", "--procs", "1"])
    assert result.exit_code == 0, result.output
    assert seen[0].worker.batch == 2 and seen[0].worker.max_batch == 3


def test_max_batch_below_batch_is_a_usage_error(monkeypatch: pytest.MonkeyPatch) -> None:
    from modgait import worker

    monkeypatch.setattr(worker, "run_workers", lambda config: pytest.fail("must not start"))
    result = CliRunner().invoke(main, ["worker", "--batch", "4", "--max-batch", "2"])
    assert result.exit_code == 2 and "--max-batch" in result.output and "below --batch 4" in result.output

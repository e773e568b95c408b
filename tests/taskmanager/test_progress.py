"""The task manager's generation lines: failed and pruned evaluations named only when there are some."""

from __future__ import annotations

import io

from modgait.taskmanager.driver import GenerationReport
from modgait.taskmanager.progress import ProgressPrinter


def _line(**counts: int) -> str:
    out = io.StringIO()
    report = GenerationReport("r", 2, 24, 48, 8, counts.get("failed", 0), 1.0, 0.5, 1.5, False,
                              pruned=counts.get("pruned", 0))
    ProgressPrinter(out, live=False).generation(report)
    return out.getvalue()


def test_a_generation_line_counts_its_pruned_evaluations():
    assert "pruned 5" in _line(pruned=5) and "failed 1  pruned 5" in _line(failed=1, pruned=5)
    assert "pruned" not in _line() and "failed" not in _line()

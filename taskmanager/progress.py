"""Progress display of a task manager: one line per generation, plus a status line that
updates in place while a generation is being evaluated (only on a terminal)."""

from __future__ import annotations

import sys
import time
from typing import TextIO

from modgait.taskmanager.driver import GenerationReport


def _f(value: float | None) -> str:
    return "-" if value is None else f"{value:.4g}"


class ProgressPrinter:
    def __init__(self, stream: TextIO | None = None, *, live: bool | None = None) -> None:
        self.stream = stream or sys.stderr
        self.live = self.stream.isatty() if live is None else live
        self._dirty = False
        self._started = time.monotonic()
        self._last_wait = 0.0

    def generation(self, report: GenerationReport) -> None:
        budget = f"/{report.max_evaluations}" if report.max_evaluations else ""
        failed = f"  failed {report.failed}" if report.failed else ""
        failed += f"  pruned {report.pruned}" if report.pruned else ""  # a trial below prune_below
        replay = "  (stored)" if report.replayed else ""
        self._clear()
        self.stream.write(
            f"gen {report.generation:>3}  evals {report.evaluations_done}{budget}  "
            f"best {_f(report.best)}  mean {_f(report.mean)}  best so far {_f(report.best_so_far)}"
            f"{failed}  [{time.monotonic() - self._started:.0f}s]{replay}\n"
        )
        self.stream.flush()

    def waiting(self, generation: int, done: int, total: int) -> None:
        if not self.live:
            return
        now = time.monotonic()
        if now - self._last_wait < 0.5 and done < total:
            return
        self._last_wait = now
        self.stream.write(f"\r  gen {generation}: {done}/{total} evaluated ...")
        self.stream.flush()
        self._dirty = True

    def _clear(self) -> None:
        if self._dirty:
            self.stream.write("\r\033[K")
            self._dirty = False

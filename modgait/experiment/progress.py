"""Progress of a grid (or a study): one line per finished run and a periodic overall line."""

from __future__ import annotations

import sys
import time
from typing import TextIO

from modgait.experiment.execute import Outcome


def _f(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


class GridProgress:
    def __init__(self, total: int, budget: int, stream: TextIO | None = None, what: str = "grid") -> None:
        self.what = what  # "grid", "tuning" or "study NAME": the summary line says which
        self.total = total
        self.budget = budget
        self.stream = stream or sys.stdout
        self.started = time.monotonic()
        self.finished = 0
        self.new_runs = 0

    def _write(self, line: str) -> None:
        self.stream.write(line + "\n")
        self.stream.flush()

    def outcome(self, o: Outcome) -> None:
        self.finished += 1
        if o.action in ("created", "resumed"):
            self.new_runs += 1
        extra = f"  {o.message}" if o.message else ""
        if o.held_out:
            extra = "  held-out " + ", ".join(f"{ground or 'own'} {_f(score)}" for ground, score in o.held_out.items()) + extra
        self._write(
            f"[{self.finished:>3}/{self.total}] {o.cell.name:<48} {o.action:<8} {o.status or '-':<9} "
            f"evals {o.evaluations:>5}  best {_f(o.best_fitness)}  {o.wall_s:6.0f}s"
            f"  run {o.run_id or '-'}{extra}"
        )

    def tick(self, finished: int, total: int, new_evaluations: int) -> None:
        elapsed = time.monotonic() - self.started
        rate = new_evaluations / elapsed if elapsed > 0 else 0.0
        remaining = (total - finished) * self.budget
        eta = f"{remaining / rate / 60:.0f} min" if rate > 0 else "?"
        self._write(
            f"... {finished}/{total} runs done, {new_evaluations} evaluations in {elapsed / 60:.1f} min "
            f"({rate:.2f}/s), about {eta} to go (upper bound)"
        )

    def summary(self, outcomes: list[Outcome]) -> None:
        bad = [o for o in outcomes if o.action in ("error", "skipped")]
        self._write(
            f"{self.what} done in {(time.monotonic() - self.started) / 60:.1f} min: {len(outcomes) - len(bad)} runs "
            f"finished ({self.new_runs} driven now), {len(bad)} not"
        )

"""What the report and its verdicts both read: the data of one report (ReportData) and the
small helpers on it (number formats, a run's body length, trial length and speed, the grid's
finished runs, a cell by controller and method). Below every section module of
the report, so none imports another for these."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from modgait.experiment.aggregate import CellStats, RunHistory
from modgait.experiment.dataset import Run
from modgait.experiment.grid import GridConfig, TuningConfig, cells
from modgait.experiment.history import DatasetHistory

SPEED_TARGET_BL_S = 1.0  # issue goal for the best learned gait (held-out mean)


@dataclass
class ReportData:
    config: GridConfig
    tuning_config: TuningConfig
    runs: list[Run]
    machine: dict[str, str] = field(default_factory=dict)
    tuning: dict[str, Any] = field(default_factory=dict)
    plots: dict[str, str] = field(default_factory=dict)  # title -> relative path
    audit: dict[str, Any] = field(default_factory=dict)  # experiments/audit.json, when committed
    fingerprint: dict[str, str] = field(default_factory=dict)  # sha256 of the inputs (audit.data_fingerprint)
    history: DatasetHistory = field(default_factory=DatasetHistory)  # the data's history.json, when committed


def fmt(x: float | None, digits: int = 2) -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def plus_minus(mean: float | None, std: float | None) -> str:
    return "—" if mean is None else f"{mean:.2f} ± {fmt(std)}"


def held_out_interval(stats: CellStats) -> str:
    """The 95 % t-interval of a cell's held-out mean over its runs, '[low, high]' ('—' below
    2 runs with a held-out score): what a reader quoting the cell needs beside its mean ± std."""
    from modgait.experiment.stats import t_interval

    ci = t_interval(stats.held_out)
    return "—" if ci is None else f"[{ci[0]:.2f}, {ci[1]:.2f}]"


def duration(run: Run) -> float:
    return float(run.problem["sim"]["duration_s"])


def speed(held_out_mean: float | None, run: Run) -> float | None:
    """Body lengths per second of a held-out mean scored on `run`'s body and trial length."""
    from modgait.experiment.aggregate import body_lengths_per_s

    return None if held_out_mean is None else body_lengths_per_s(run.problem, held_out_mean)


def histories(runs: Sequence[Run]) -> list[RunHistory]:
    return [RunHistory(r.name, r.controller, r.method, r.seed, r.fitness, problem=r.problem,
                       best_params=r.best_params, held_out=r.held_out_mean) for r in runs]


def grid_runs(data: ReportData) -> list[Run]:
    """The finished runs of the planned grid (not the headline, not tuning)."""
    planned = {c.name for c in cells(data.config) if not c.tag and c.robot == data.config.robot}
    return [r for r in data.runs if r.name in planned and r.finished]


def grid_complete(data: ReportData) -> bool:
    """Every planned cell (other bodies and the headline run included) has a finished run."""
    by_name = {r.name: r for r in data.runs}
    return all(c.name in by_name and by_name[c.name].finished for c in cells(data.config))


def find_cell(stats: Sequence[CellStats], controller: str, method: str) -> CellStats | None:
    return next((s for s in stats if s.controller == controller and s.method == method), None)


def mean_of_known(values: Sequence[int | None]) -> float | None:
    known = [v for v in values if v is not None]
    return sum(known) / len(known) if known else None


def problem_dimension(run: Run) -> int:
    from modgait.sim.problem import parse_problem

    return int(parse_problem(run.problem).dimension)

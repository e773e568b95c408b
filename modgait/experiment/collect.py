"""Read a grid's finished runs back from the server: fitness histories (CSV export), the
best evaluation of each run, and the time span the runs took."""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from modgait.experiment.aggregate import RunHistory, parse_export_csv
from modgait.experiment.execute import runs_by_name
from modgait.experiment.grid import Cell
from protocol.client import ApiClient

log = logging.getLogger(__name__)


@dataclass
class Collected:
    histories: list[RunHistory] = field(default_factory=list)
    missing: list[Cell] = field(default_factory=list)  # not finished (yet)
    spans: list[tuple[str, str]] = field(default_factory=list)  # per run: (created, last updated)


def collect(client: ApiClient, cells: Sequence[Cell], label: Callable[[Cell], str] | None = None) -> Collected:
    """`label` names a cell's method in the histories (default: the method)."""
    runs = runs_by_name(client, cells)
    out = Collected()
    for cell in cells:
        run = runs.get(cell.name)
        if run is None or run["status"] != "finished":
            out.missing.append(cell)
            continue
        text = b"".join(client.export(run["id"], "csv")).decode()
        method = label(cell) if label is not None else cell.method
        history = RunHistory(cell.name, cell.controller, method, cell.seed, parse_export_csv(text),
                             run_id=run["id"])
        best = client.best(run["id"])
        if best is not None:
            history.best_params = [float(x) for x in best["params"]]
            trials = best.get("trials") or []
            history.best_trial_seeds = [int(t["seed"]) for t in trials]
            history.best_trial_fitness = [None if t.get("fitness") is None else float(t["fitness"])
                                          for t in trials]
            history.trial_wall_s = [float(w) for w in (_wall(t) for t in trials) if w is not None]
        history.problem = run["problem"]
        out.histories.append(history)
        created, updated = str(run.get("created_at") or ""), str(run.get("updated_at") or "")
        if created and updated:
            out.spans.append((created, updated))
    log.info("collected %d finished runs, %d missing", len(out.histories), len(out.missing))
    return out


def _wall(trial: dict[str, Any]) -> float | None:
    value = trial.get("wall_time_s")
    if value is None:
        value = (trial.get("metrics") or {}).get("wall_time_s")
    return None if value is None else float(value)

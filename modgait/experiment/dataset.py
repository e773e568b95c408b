"""The committed data of an experiment, and reading it back.

``experiments/evaluations.jsonl.gz``: one JSON object per evaluation of every run the
report uses (grid, headline and tuning runs; finished or not), with at least the keys
``run, controller, method, seed, budget, problem, algorithm, index, params, fitness,
trials`` (see ``EVALUATION_KEYS``). ``experiments/runs.json``: one object per run (its
status, times and the workers that computed it). ``experiments/held-out.jsonl``: the
held-out re-evaluation of each finished run's best vector (modgait.experiment.validate; a
study's records add ``grounds``, its held-out scores on each named ground).

The report is written from these files alone (``modgait experiment report --from
experiments/``), so every figure in it recomputes from what is committed.
"""

from __future__ import annotations

import gzip
import io
import json
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from modgait.protocol.status import RunStatus

EVALUATIONS = "evaluations.jsonl.gz"
RUNS = "runs.json"
HELD_OUT = "held-out.jsonl"
TUNING = "tuning-pass.json"  # experiments/tuning.json is the earlier CMA-ES pass (bench/physics_settings.py reads it)
EVALUATION_KEYS = ("run", "kind", "controller", "method", "origin", "seed", "budget", "robot", "tag",
                   "settings", "problem", "algorithm", "trials_per_evaluation", "index", "generation",
                   "status", "params", "fitness", "trials")


def write_jsonl_gz(path: Path, lines: Iterable[dict[str, Any]]) -> int:
    """Deterministic gzip (no timestamp, no file name): the same data gives the same bytes,
    so an unchanged export makes no git diff."""
    path.parent.mkdir(parents=True, exist_ok=True)
    n = 0
    buf = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", fileobj=buf, mtime=0, compresslevel=9) as gz:
        for line in lines:
            gz.write((json.dumps(line, sort_keys=True, separators=(",", ":")) + "\n").encode())
            n += 1
    path.write_bytes(buf.getvalue())
    return n


def read_jsonl_gz(path: Path) -> Iterator[dict[str, Any]]:
    with gzip.open(path, "rt") as fh:
        for line in fh:
            if line.strip():
                yield json.loads(line)


@dataclass
class Run:
    """One run as committed: its settings and its evaluations in index order."""

    name: str
    kind: str  # "grid" | "headline" | "tuning" | "separate" (see load)
    controller: str
    method: str
    origin: str
    seed: int
    budget: int
    robot: str
    tag: str
    settings: dict[str, Any]
    problem: dict[str, Any]
    algorithm: dict[str, Any]
    trials_per_evaluation: int
    fitness: list[float | None] = field(default_factory=list)
    params: list[list[float]] = field(default_factory=list)
    trials: list[list[dict[str, Any]]] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)  # from runs.json
    held_out: dict[str, Any] | None = None  # from held-out.jsonl
    statuses: list[str] = field(default_factory=list)  # each evaluation's status at export
    generations: list[int] = field(default_factory=list)  # the generation (batch) each was posted in

    @property
    def status(self) -> str:
        return str(self.meta.get("status") or (RunStatus.FINISHED if len(self.fitness) >= self.budget else RunStatus.RUNNING))

    @property
    def finished(self) -> bool:
        return self.status == RunStatus.FINISHED

    @property
    def best_index(self) -> int | None:
        """Index of the best evaluation (the first one on a tie, as the server's best)."""
        best, at = -math.inf, None
        for k, f in enumerate(self.fitness):
            if f is not None and math.isfinite(f) and f > best:
                best, at = f, k
        return at

    @property
    def best(self) -> float | None:
        k = self.best_index
        return None if k is None else self.fitness[k]

    @property
    def best_params(self) -> list[float] | None:
        k = self.best_index
        return None if k is None else self.params[k]

    @property
    def held_out_mean(self) -> float | None:
        if not self.held_out or not self.held_out.get("scores"):
            return None
        scores = self.held_out["scores"]
        return float(sum(scores) / len(scores))

    @property
    def done(self) -> int:
        """Evaluations with a fitness (the others were pending, running or failed at export)."""
        return sum(1 for f in self.fitness if f is not None)

    @property
    def trial_wall_s(self) -> list[float]:
        return [float(t["wall_time_s"]) for ts in self.trials for t in ts if t.get("wall_time_s") is not None]


SEPARATE_SUFFIX = "-separate"  # the name of an unfinished run of its own of the headline-prefix cell


def _index(row: dict[str, Any]) -> int:
    return int(row["index"])


def split_prefix_runs(rows: list[dict[str, Any]], metas: list[dict[str, Any]]
                      ) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The rows and run records with every ``run`` value naming one run (one server run).

    The grid's `ga-report` CPG seed-0 cell is the first evaluations of the headline run
    (grid.prefix_cell): its rows are the headline's first `budget` rows under the cell's
    name, marked ``derived_from``. An unfinished run the cell made of its own (a grid
    started without the headline run) keeps its rows under ``<cell>-separate`` (kind
    ``separate``): listed, never counted. A cell that ran to its end on its own is left
    as it is. Idempotent, so export (from the server) and load (committed files, also
    those exported before this split existed) both apply it."""
    from modgait.experiment.grid import HEADLINE_GENERATIONS, GridConfig, prefix_cell

    by_run: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        by_run.setdefault(row["run"], []).append(row)
    meta_by = {m["run"]: m for m in metas}
    for name, mine in list(by_run.items()):
        first = mine[0]
        if first.get("kind") != "headline" or first.get("tag") != f"{HEADLINE_GENERATIONS}gen":
            continue
        cell = prefix_cell(GridConfig(duration_s=float(first["problem"]["sim"]["duration_s"]),
                                      trials=int(first["trials_per_evaluation"]), robot=first.get("robot", "")))
        if cell is None:
            continue
        own = by_run.get(cell.name)
        if own is not None and (own[0].get("derived_from") or (meta_by.get(cell.name) or {}).get("status")
                                == "finished"):
            continue  # already split, or the cell ran to its end on its own: that run counts
        prefix = sorted(mine, key=_index)[:cell.budget]
        if len(prefix) < cell.budget or any(r["trials"] and any(t.get("fitness") is None for t in r["trials"])
                                            for r in prefix):
            continue  # the headline has not got that far yet
        if own is not None:
            separate = cell.name + SEPARATE_SUFFIX
            own = sorted(own, key=_index)
            repeats = len(own) <= len(prefix) and all(
                a["params"] == b["params"] and (a["fitness"] is None or a["fitness"] == b["fitness"])
                for a, b in zip(own, prefix, strict=False))
            by_run[separate] = [dict(r, run=separate, kind="separate") for r in own]
            own_meta = meta_by.pop(cell.name, {"run": cell.name})
            meta_by[separate] = dict(own_meta, run=separate, kind="separate", superseded_by=name,
                                     repeats_prefix=repeats, cell=cell.name)
        by_run[cell.name] = [dict(r, run=cell.name, kind="grid", budget=cell.budget, tag="", derived_from=name)
                             for r in prefix]
        workers = sorted({t["worker_id"] for r in prefix for t in r["trials"] if t.get("worker_id")})
        meta_by[cell.name] = dict(meta_by.get(name, {}), run=cell.name, kind="grid", status=str(RunStatus.FINISHED),
                                  evaluations=cell.budget, workers=workers, derived_from=name)
    out_rows = [r for name in by_run for r in by_run[name]]
    return out_rows, list(meta_by.values())


def load(directory: Path) -> list[Run]:
    """Every run in the committed files of `directory`, in the order first seen."""
    path = directory / EVALUATIONS
    return runs_of_rows(list(read_jsonl_gz(path)) if path.exists() else [], directory)


def runs_of_rows(rows: list[dict[str, Any]], directory: Path) -> list[Run]:
    """The runs of evaluation rows already read from `directory`'s evaluations file, with
    that directory's run metadata and held-out records."""
    runs: dict[str, Run] = {}
    path = directory / EVALUATIONS
    rows, metas = split_prefix_runs(rows, read_meta(directory).get("runs", []))
    rows.sort(key=lambda r: (r["run"], int(r["index"])))
    for row in rows:
        run = runs.get(row["run"])
        if run is None:
            run = runs[row["run"]] = Run(
                row["run"], row["kind"], row["controller"], row["method"], row.get("origin", ""), int(row["seed"]),
                int(row["budget"]), row.get("robot", ""), row.get("tag", ""), row.get("settings") or {},
                row["problem"], row["algorithm"], int(row["trials_per_evaluation"]))
        if int(row["index"]) != len(run.fitness):
            raise ValueError(f"{path}: run {row['run']} misses evaluation {len(run.fitness)}")
        run.fitness.append(None if row["fitness"] is None else float(row["fitness"]))
        run.params.append([float(x) for x in row["params"]])
        run.trials.append(row["trials"])
        run.statuses.append(str(row["status"]))
        run.generations.append(int(row["generation"]))
    for meta in metas:
        if meta["run"] in runs:
            runs[meta["run"]].meta = meta
    from modgait.experiment.validate import read_held_out

    for name, record in read_held_out(directory / HELD_OUT).items():
        run = runs.get(name)
        if run is not None and run.best_params == record["params"]:
            run.held_out = record
    return list(runs.values())


def read_meta(directory: Path) -> dict[str, Any]:
    path = directory / RUNS
    return json.loads(path.read_text()) if path.exists() else {}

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
TUNING = "tuning-pass.json"  # not experiments/tuning.json, an earlier session's pass (history.json: earlier_data)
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
    kind: str  # "grid" | "headline" | "tuning" | "separate" (grid.split_prefix_runs)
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
    upper_bounds: list[float | None] = field(default_factory=list)  # a pruned evaluation's bound, else None
    fitnesses: list[list[float] | None] = field(default_factory=list)  # a multi-objective evaluation's, else None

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


def load(directory: Path) -> list[Run]:
    """Every run in the committed files of `directory`, in the order first seen."""
    path = directory / EVALUATIONS
    return runs_of_rows(list(read_jsonl_gz(path)) if path.exists() else [], directory)


def runs_of_rows(rows: list[dict[str, Any]], directory: Path) -> list[Run]:
    """The runs of evaluation rows already read from `directory`'s evaluations file, with
    that directory's run metadata and held-out records."""
    runs: dict[str, Run] = {}
    path = directory / EVALUATIONS
    metas = read_meta(directory).get("runs", [])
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
        run.upper_bounds.append(None if row.get("upper_bound") is None else float(row["upper_bound"]))
        run.fitnesses.append(None if row.get("fitnesses") is None else [float(v) for v in row["fitnesses"]])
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

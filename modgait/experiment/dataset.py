"""The committed data of an experiment, and reading it back.

``experiments/evaluations.jsonl.gz``: one JSON object per evaluation of every run the
report uses (grid, headline and tuning runs; finished or not), with at least the keys
``run, controller, method, seed, budget, problem, algorithm, index, params, fitness,
trials`` (see ``EVALUATION_KEYS``). ``experiments/runs.json``: one object per run (its
status, times and the workers that computed it). ``experiments/held-out.jsonl``: the
held-out re-evaluation of each finished run's best vector (modgait.experiment.validate).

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
        return str(self.meta.get("status") or ("finished" if len(self.fitness) >= self.budget else "running"))

    @property
    def finished(self) -> bool:
        return self.status == "finished"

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


def load(directory: Path) -> list[Run]:
    """Every run in the committed files of `directory`, in the order first seen."""
    runs: dict[str, Run] = {}
    path = directory / EVALUATIONS
    rows = list(read_jsonl_gz(path)) if path.exists() else []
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
    meta_path = directory / RUNS
    if meta_path.exists():
        for meta in json.loads(meta_path.read_text()).get("runs", []):
            if meta["run"] in runs:
                runs[meta["run"]].meta = meta
    from modgait.experiment.grid import HEADLINE_GENERATIONS, GridConfig, prefix_cell
    from modgait.experiment.validate import read_held_out

    for run in [r for r in runs.values() if r.kind == "headline"]:
        duration = float(run.problem["sim"]["duration_s"])
        cell = prefix_cell(GridConfig(duration_s=duration, trials=run.trials_per_evaluation, robot=run.robot))
        if cell is None or run.tag != f"{HEADLINE_GENERATIONS}gen":
            continue
        own = runs.get(cell.name)
        if own is not None and own.finished:
            continue  # the cell also ran on its own to the end: that run counts
        derived = prefix_run(run, cell.name, cell.budget)
        if derived is None:
            continue
        if own is not None:
            # an unfinished run of the cell's own (e.g. a grid started without the headline
            # run): kept and listed, never counted; the headline's prefix stands for the cell
            own.name, own.kind = f"{cell.name} (separate)", "separate"
            own.meta = dict(own.meta, superseded_by=run.name, repeats_prefix=_repeats(own, run))
            runs[own.name] = own
        runs[cell.name] = derived
    for name, record in read_held_out(directory / HELD_OUT).items():
        run = runs.get(name)
        if run is not None and run.best_params == record["params"]:
            run.held_out = record
    return list(runs.values())


def _repeats(run: Run, source: Run) -> bool:
    """Whether `run`'s evaluations are `source`'s first ones: the same vectors, and the same
    fitness wherever `run` has one (a stopped run leaves its last evaluations without)."""
    return len(run.params) <= len(source.params) and all(
        p == q and (f is None or f == g)
        for p, q, f, g in zip(run.params, source.params, run.fitness, source.fitness, strict=False))


def prefix_run(source: Run, name: str, budget: int, kind: str = "grid") -> Run | None:
    """The run made of `source`'s first `budget` evaluations (grid.prefix_cell), or None
    while they are not all done. Its status is finished once they are."""
    if len(source.fitness) < budget or any(ts and any(t.get("fitness") is None for t in ts)
                                           for ts in source.trials[:budget]):
        return None
    meta = dict(source.meta, run=name, status="finished", derived_from=source.name)
    return Run(name, kind, source.controller, source.method, source.origin, source.seed, budget, source.robot, "",
               dict(source.settings), source.problem, source.algorithm, source.trials_per_evaluation,
               source.fitness[:budget], source.params[:budget], source.trials[:budget], meta,
               statuses=source.statuses[:budget], generations=source.generations[:budget])


def read_meta(directory: Path) -> dict[str, Any]:
    path = directory / RUNS
    return json.loads(path.read_text()) if path.exists() else {}

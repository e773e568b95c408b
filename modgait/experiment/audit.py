"""Re-simulate a random sample of the committed trials and compare them bit for bit.

The committed data claims that each stored trial fitness is what ``sim.evaluate(problem,
params, seed)`` gives. A trial is fully determined by those three, so anyone can check the
claim without a server: draw trials at random from ``evaluations.jsonl.gz`` (and from the
held-out records), simulate them again and compare. Any difference means the data was not
made by this code (a changed simulator, a wrong export, an edited file); runs computed by
checkouts at different commits stay comparable only while this holds.
"""

from __future__ import annotations

import logging
import random
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from modgait.experiment import dataset
from modgait.experiment.validate import trial_fitness

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class StoredTrial:
    """One trial as committed: where it is and what it claims."""

    where: str  # "run NAME evaluation I trial T" or "held-out RUN trial T"
    problem: dict[str, Any]
    params: list[float]
    seed: int
    fitness: float


@dataclass
class AuditResult:
    checked: list[StoredTrial] = field(default_factory=list)
    mismatches: list[tuple[StoredTrial, float]] = field(default_factory=list)  # (claim, re-simulated)

    @property
    def ok(self) -> bool:
        return bool(self.checked) and not self.mismatches


def stored_trials(directory: Path) -> list[StoredTrial]:
    """Every committed trial with a fitness, in file order: the evaluations' trials, then
    the trials of the held-out records the report uses (read once, as the report reads them)."""
    runs = dataset.load(directory) if (directory / dataset.EVALUATIONS).exists() else []
    out: list[StoredTrial] = []
    for run in runs:
        if run.meta.get("derived_from"):
            continue  # the first evaluations of another run: its trials are that run's
        for index, (params, trials) in enumerate(zip(run.params, run.trials, strict=True)):
            for t, trial in enumerate(trials):
                if trial.get("fitness") is not None and trial.get("seed") is not None:
                    out.append(StoredTrial(f"run {run.name} evaluation {index} trial {t}", run.problem, params,
                                           int(trial["seed"]), float(trial["fitness"])))
    for run in runs:
        record = run.held_out
        if record:
            for t, (seed, fit) in enumerate(zip(record["trial_seeds"], record["trial_fitness"], strict=True)):
                out.append(StoredTrial(f"held-out {run.name} trial {t}", run.problem,
                                       [float(x) for x in record["params"]], int(seed), float(fit)))
    return out


def draw(trials: Sequence[StoredTrial], n: int, seed: int) -> list[StoredTrial]:
    """`n` distinct trials (all of them if there are fewer), drawn with their own RNG so the
    same data, `n` and `seed` always audit the same trials."""
    unique = list({(t.seed, tuple(t.params), str(t.problem)): t for t in trials}.values())
    return random.Random(seed).sample(unique, min(n, len(unique)))


def audit(directory: Path, *, sample: int = 50, seed: int = 0, procs: int = 1) -> AuditResult:
    """Re-simulate `sample` committed trials of `directory` (local process pool of `procs`)."""
    chosen = draw(stored_trials(directory), sample, seed)
    log.info("re-simulating %d committed trials on %d local processes", len(chosen), procs)
    jobs = [(t.problem, t.params, t.seed) for t in chosen]
    with ProcessPoolExecutor(max_workers=procs) as pool:
        fits = list(pool.map(trial_fitness, jobs))
    result = AuditResult(checked=chosen)
    for trial, fit in zip(chosen, fits, strict=True):
        if fit != trial.fitness:
            result.mismatches.append((trial, fit))
    return result

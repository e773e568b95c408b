"""Trials of parameter vectors simulated here, without a server, exactly as workers do.

The one place that turns "this vector, on these trials" into fitnesses locally: the trial
seeds are the server's (``protocol.seeds.derive_seed``), each evaluation's fitness is the
run's aggregate (``protocol.aggregates``), and the trials run in a local process pool, in
order, with a progress callback. Held-out re-evaluation (``modgait.experiment.validate``),
the audit, ``modgait simulate`` and the benches all simulate through it, so a locally
computed trial is the stored trial bit for bit (a trial is a pure function of its problem,
params and seed).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from modgait.protocol.aggregates import aggregate_groups
from modgait.protocol.seeds import derive_seed

if TYPE_CHECKING:
    from modgait.sim import TrialResult

log = logging.getLogger(__name__)

# (problem, params, trial seeds): the trials of one vector, one task of the pool
TrialTask = tuple[dict[str, Any], Sequence[float], Sequence[int]]
Progress = Callable[[int, int], None]  # (tasks done, tasks) after each task, in order


def evaluation_seeds(run_seed: int, index: int, trials: int) -> list[int]:
    """The trial seeds of evaluation `index` of a run seeded `run_seed`: what the server
    gives the workers for that evaluation's trials 0 .. trials-1."""
    return [derive_seed(int(run_seed), int(index), t) for t in range(trials)]


def trial_fitnesses(task: TrialTask) -> list[float]:
    """The fitness of each trial of one task (a picklable pool task): ``sim.evaluate``."""
    from modgait.sim import evaluate

    problem, params, seeds = task
    return [float(evaluate(problem, list(params), int(s)).fitness) for s in seeds]


def trial_values(task: TrialTask) -> list[tuple[float, list[float] | None]]:
    """Each trial of one task (a picklable pool task) as its fitness and, for a
    multi-objective problem, every objective's value (None otherwise): ``sim.evaluate``."""
    from modgait.sim import evaluate

    problem, params, seeds = task
    out: list[tuple[float, list[float] | None]] = []
    for seed in seeds:
        result = evaluate(problem, list(params), int(seed))
        out.append((float(result.fitness), None if result.fitnesses is None else [float(v) for v in result.fitnesses]))
    return out


@dataclass(frozen=True)
class ScoredTrials:
    """One vector's trials simulated in this process: each trial's result, in seed order,
    and the evaluation's fitness under the run's aggregate."""

    seeds: list[int]
    results: list[TrialResult]
    aggregate: str
    fitness: float


def score_trials(problem: dict[str, Any], params: Sequence[float], seeds: Sequence[int], aggregate: str = "min",
                 progress: Callable[[int, TrialResult], None] | None = None) -> ScoredTrials:
    """Simulate `params` on `seeds` here, one trial after another (each result with its
    metrics; ``progress(i, result)`` after trial i), scored by `aggregate`."""
    from modgait.sim import evaluate, parse_problem

    if not seeds:
        raise ValueError("score_trials needs at least one seed")
    parsed = parse_problem(problem)
    results: list[TrialResult] = []
    for i, seed in enumerate(seeds):
        results.append(evaluate(parsed, list(params), int(seed)))
        if progress is not None:
            progress(i, results[-1])
    fitness = aggregate_groups(aggregate, [r.fitness for r in results], len(results))[0]
    return ScoredTrials([int(s) for s in seeds], results, aggregate, fitness)


def pool_note(procs: int) -> str:
    """Where a locally computed score was computed, as the records say it."""
    return f"local process pool ({procs} process{'' if procs == 1 else 'es'}, sim.evaluate in-process, no server)"


class TrialPool:
    """A local process pool of `procs` processes (default: one per CPU) simulating trial
    tasks. The processes start at the first task, so a pool with nothing to do costs nothing.
    Use it as a context manager, or call ``close``."""

    def __init__(self, procs: int | None = None, progress: Progress | None = None) -> None:
        self.procs = procs or os.cpu_count() or 1
        self.progress = progress
        self._pool: Executor | None = None

    def map(self, tasks: Sequence[Any], task: Callable[[Any], Any] = trial_fitnesses) -> list[Any]:
        """Each task's trial fitnesses (``task`` of it: a picklable function, ``trial_fitnesses``
        unless told), in the tasks' order."""
        return list(self.imap(tasks, task))

    def imap(self, tasks: Sequence[Any], task: Callable[[Any], Any] = trial_fitnesses) -> Iterator[Any]:
        """``map``, each result as soon as it and those before it are done (so a caller can
        keep what is done if it is interrupted)."""
        if not tasks:
            return
        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=self.procs)
        for done, result in enumerate(self._pool.map(task, tasks), start=1):
            if self.progress is not None:
                self.progress(done, len(tasks))
            yield result

    def trials(self, problem: dict[str, Any], params: Sequence[float], seeds: Sequence[int],
               per_task: int = 3) -> list[float]:
        """The trial fitnesses of one vector on `seeds`, in their order, `per_task` seeds to a
        pool task so that every process has work (one task of all would leave the rest idle)."""
        chunks = [list(seeds[k:k + per_task]) for k in range(0, len(seeds), per_task)]
        return [f for fits in self.map([(problem, params, chunk) for chunk in chunks]) for f in fits]

    def fitnesses(self, problem: dict[str, Any], vectors: Sequence[Sequence[float]], *, run_seed: int,
                  indices: Sequence[int], trials: int, aggregate: str = "min") -> list[float]:
        """The evaluation fitnesses of `vectors` stored as evaluations `indices` of a run seeded
        `run_seed` with `trials` trials and the run's `aggregate`: what the server stores."""
        tasks = [(problem, x, evaluation_seeds(run_seed, i, trials)) for i, x in zip(indices, vectors, strict=True)]
        return [aggregate_groups(aggregate, fits, trials)[0] for fits in self.map(tasks)]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def __enter__(self) -> TrialPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

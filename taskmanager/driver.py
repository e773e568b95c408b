"""The run driver: the task manager's loop over one run.

    ask a population -> POST it as batch "g<generation>" -> wait until all are done
    -> tell the fitnesses (a failed evaluation counts as -inf) -> PATCH the run's
    generation -> ... until the budget or the optimiser's own stop -> mark it finished

Resuming needs no state besides the server's: the optimiser is rebuilt from the run's
algorithm and seed, and the stored generations are replayed through it (ask, check the
asked vectors equal the stored batch, tell the stored fitnesses). Because optimisers are
deterministic and trials seeded by the server, a driver killed at any moment and started
again reaches the same final result, and the stored batches are reused rather than
evaluated again (re-posting a batch key is idempotent).
"""

from __future__ import annotations

import logging
import random
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from modgait.protocol.client import ApiClient, ApiError, ServerUnavailable
from modgait.protocol.status import (
    FINAL_EVAL_STATUSES,
    TERMINAL_RUN_STATUSES,
    EvalStatus,
    RunStatus,
)
from modgait.taskmanager.asktell import BudgetLoop, prune_threshold, told_values
from modgait.taskmanager.replay import check_asks

log = logging.getLogger(__name__)


class DriverError(RuntimeError):
    """The run cannot be driven (its stored history does not fit its optimiser, ...)."""


class RunStopped(DriverError):
    """Somebody else ended the run (e.g. cancelled it from the command line)."""


@dataclass
class GenerationReport:
    """What one finished generation looks like; passed to the progress callback."""

    run_id: str
    generation: int
    evaluations_done: int
    max_evaluations: int | None
    size: int
    failed: int
    best: float | None
    mean: float | None
    best_so_far: float | None
    replayed: bool
    pruned: int = 0  # evaluations pruned (a trial below the batch's prune_below)


@dataclass
class DriveResult:
    run_id: str
    status: str
    generations: int
    evaluations: int
    best_fitness: float | None
    best_params: list[float] | None
    best_evaluation_id: str | None
    gif_path: str | None = None
    reused_evaluations: int = 0
    posted_evaluations: int = 0
    history: list[GenerationReport] = field(default_factory=list)


def _default_make_optimiser(name: str, dimension: int, seed: int, options: dict[str, Any]) -> Any:
    from modgait.taskmanager.optimisers import make_optimiser

    return make_optimiser(name, dimension, seed, options)


class RunDriver:
    """Drives one run already created on the server.

    Args:
        client: API client.
        run_id: the run.
        make_optimiser: ``(name, dimension, seed, options) -> Optimiser``.
        on_generation: progress callback, one call per finished generation.
        on_wait: called while waiting, with (generation, done, total).
        wait_s: long-poll length of each `evaluations/wait`; the run's status (cancelled by a
            user?) is checked between polls, so this is also how soon a cancel is noticed.
        patience_s: how long to keep retrying while the server is unreachable (None: forever).
    """

    def __init__(
        self,
        client: ApiClient,
        run_id: str,
        *,
        make_optimiser: Callable[[str, int, int, dict[str, Any]], Any] = _default_make_optimiser,
        on_generation: Callable[[GenerationReport], None] | None = None,
        on_wait: Callable[[int, int, int], None] | None = None,
        wait_s: float = 10.0,
        patience_s: float | None = None,
    ) -> None:
        self.client = client
        self.run_id = run_id
        self.make_optimiser = make_optimiser
        self.on_generation = on_generation
        self.on_wait = on_wait
        self.wait_s = wait_s
        self.patience_s = patience_s
        self._rng = random.Random()
        self._history: dict[int, dict[str, Any]] | None = None  # the server's /history rows

    # -- server calls that survive the server going away ------------------------------

    def _closed_status(self) -> str:
        """The status of a run the server just called closed ("closed" if it cannot say)."""
        try:
            return str(self.client.get_run(self.run_id)["status"])
        except ApiError:
            return "closed"

    def _call(self, what: str, fn: Callable[[], Any]) -> Any:
        """Every call the driver makes is idempotent, so it can be repeated until the
        server is back (bounded by `patience_s`)."""
        started = time.monotonic()
        failures = 0
        while True:
            try:
                return fn()
            except ApiError as err:
                if err.status == 409 and err.code == "run_closed":
                    # Same words as when a wait finds the run closed, whichever call sees it first.
                    raise RunStopped(
                        f"run {self.run_id} was {self._closed_status()} by someone else: {err.message}"
                    ) from err
                if not isinstance(err, ServerUnavailable):
                    raise
                waited = time.monotonic() - started  # err is ServerUnavailable here
                if self.patience_s is not None and waited > self.patience_s:
                    raise
                pause = self._rng.uniform(0.5, 1.0) * min(30.0, 2.0 ** min(failures, 5))
                failures += 1
                log.warning(
                    "run %s: server unavailable during %s (%s); retrying in %.1fs",
                    self.run_id,
                    what,
                    err.message,
                    pause,
                )
                time.sleep(pause)

    # -- the loop ---------------------------------------------------------------------

    def drive(self) -> DriveResult:
        run = self._call("get run", lambda: self.client.get_run(self.run_id))
        budget = run.get("budget") or {}
        max_evals, max_gens = budget.get("max_evaluations"), budget.get("max_generations")
        result = DriveResult(self.run_id, run["status"], 0, 0, None, None, None)
        if run["status"] in TERMINAL_RUN_STATUSES:
            log.info("run %s is already %s", self.run_id, run["status"])
            self._fill_best(result)
            return result

        optimiser = run_optimiser(run, self.make_optimiser)
        stored = self._stored_generations()
        if stored:
            log.info("run %s: replaying %d stored generation(s) (%d evaluations)", self.run_id, len(stored),
                     sum(len(v) for v in stored.values()))
        if run["status"] != RunStatus.RUNNING:
            run = self._call("mark running", lambda: self.client.patch_run(self.run_id, status=RunStatus.RUNNING))
        current_generation = int(run.get("generation") or 0)

        objectives = int(getattr(optimiser, "objectives", 1))
        loop = BudgetLoop(optimiser, max_evaluations=max_evals, max_generations=max_gens)
        while (batch := loop.ask()) is not None:
            generation = batch.generation
            threshold = prune_threshold(optimiser, run["aggregate"], int(run["trials"]))
            ids, evaluations = self._generation_evaluations(generation, batch.vectors, stored.pop(generation, None),
                                                            result, threshold)
            if generation > current_generation:  # replayed generations are already recorded
                self._call("record generation", lambda g=generation: self.client.patch_run(self.run_id, generation=g))
                current_generation = generation
            replayed = len(evaluations) == len(ids)
            if not replayed:
                evaluations.update(self._wait(generation, ids, evaluations))
            # a cut batch is not told; a multi-objective optimiser is told each objective's value
            loop.tell([told_values(evaluations[i], objectives) for i in ids])
            result.evaluations = loop.evaluations
            report = self._report(generation, ids, evaluations, result, max_evals, replayed)
            result.history.append(report)
            if self.on_generation is not None:
                self.on_generation(report)
            result.generations = loop.generation
        self._log_stop(loop.stop, max_evals, max_gens, run["algorithm"]["name"], stored)
        self._call("mark finished", lambda: self.client.patch_run(self.run_id, status=RunStatus.FINISHED))
        result.status = RunStatus.FINISHED
        log.info("run %s finished: %d generations, %d evaluations", self.run_id, result.generations,
                 result.evaluations)
        self._fill_best(result)
        return result

    def _generation_evaluations(
        self, generation: int, vectors: Sequence[np.ndarray], existing: list[dict[str, Any]] | None,
        result: DriveResult, prune_below: float | None,
    ) -> tuple[list[str], dict[str, dict[str, Any]]]:
        """The evaluation ids of an asked generation and those already final: the stored
        ones (checked against the asks) when the server has the generation, else posted now
        (with the optimiser's pruning threshold, ``prune_below``)."""
        if existing is not None and len(existing) < len(vectors):
            # A batch the server only half stored (it died mid-insert): posting the same
            # batch key again completes it, keeping the evaluations it has.
            self._check_stored(generation, vectors[: len(existing)], existing)
            log.warning("run %s: generation %d has %d of %d evaluations stored; completing it", self.run_id,
                        generation, len(existing), len(vectors))
            existing = None
        if existing is not None:
            ids = self._check_stored(generation, vectors, existing)
            result.reused_evaluations += len(ids)
            return ids, {e["id"]: e for e in existing if e["status"] in FINAL_EVAL_STATUSES}
        ids = self._call(
            f"post generation {generation}",
            lambda: self.client.post_evaluations(self.run_id, generation, f"g{generation}",
                                                 [v.tolist() for v in vectors], prune_below=prune_below),
        )
        result.posted_evaluations += len(ids)
        log.info("run %s: posted generation %d (%d evaluations%s)", self.run_id, generation, len(ids),
                 "" if prune_below is None else f", pruned below {prune_below:.6g}")
        return ids, {}

    def _log_stop(self, stop: str | None, max_evals: int | None, max_gens: int | None, algorithm: str,
                  unreached: dict[int, list[dict[str, Any]]]) -> None:
        if stop == "evaluations":
            log.info("run %s: evaluation budget %d reached", self.run_id, max_evals)
        elif stop == "generations":
            log.info("run %s: generation budget %d reached", self.run_id, max_gens)
        elif stop == "optimiser":
            log.info("run %s: optimiser %s stopped by itself", self.run_id, algorithm)
        # "cut": the budget cut the last batch, which ends the run without a line of its own
        if unreached:
            log.warning("run %s: stored generations %s were not reached by the optimiser and are ignored",
                        self.run_id, sorted(unreached))

    # -- pieces -----------------------------------------------------------------------

    def _stored_generations(self) -> dict[int, list[dict[str, Any]]]:
        evaluations = self._call(
            "read stored evaluations",
            # the replay needs params and fitness only, not every trial's ground track
            lambda: list(
                self.client.iter_evaluations(
                    self.run_id, sort="index", page_size=1000, fields="summary"
                )
            ),
        )
        by_generation: dict[int, list[dict[str, Any]]] = {}
        for ev in evaluations:
            by_generation.setdefault(int(ev["generation"]), []).append(ev)
        for evs in by_generation.values():
            evs.sort(key=lambda e: int(e["index"]))
        return by_generation

    def _check_stored(
        self, generation: int, batch: Sequence[np.ndarray], existing: list[dict[str, Any]]
    ) -> list[str]:
        """The replayed optimiser must ask what was stored (``replay.check_asks``: the one
        tolerance every replay uses), or resuming would silently diverge from the original run."""
        if len(existing) != len(batch):
            raise DriverError(
                f"run {self.run_id}: stored generation {generation} has {len(existing)} "
                f"evaluations but the optimiser asks for {len(batch)}; the run's algorithm, "
                "options or budget do not match its history"
            )
        check = check_asks(batch, [ev["params"] for ev in existing])
        if check.mismatch is not None:
            k = check.mismatch
            raise DriverError(
                f"run {self.run_id}: generation {generation} vector {k} differs from the "
                f"stored evaluation {existing[k]['id']}; the optimiser is not reproducing this run"
            )
        rounding = check.max_abs_diff
        if rounding > 0.0:  # another CPU's BLAS kernel (docs/optimisers.md, "On another CPU")
            log.info("run %s: stored generation %d replayed only to rounding (max |diff| %.2g): this machine's "
                     "arithmetic is not the one that asked it", self.run_id, generation, rounding)
        return [ev["id"] for ev in existing]

    def _wait(
        self, generation: int, ids: list[str], known: dict[str, dict[str, Any]]
    ) -> dict[str, dict[str, Any]]:
        done: dict[str, dict[str, Any]] = dict(known)
        pending = [i for i in ids if i not in done]
        while pending:
            asked = time.monotonic()
            answer = self._call(
                f"wait for generation {generation}",
                lambda p=pending: self.client.wait_evaluations(p, self.wait_s, fields="summary"),
            )
            for ev in answer.get("done", []):
                if ev.get("status") in FINAL_EVAL_STATUSES:
                    done[ev["id"]] = ev
            pending = [i for i in ids if i not in done]
            if self.on_wait is not None:
                self.on_wait(generation, len(ids) - len(pending), len(ids))
            if pending:
                run = self._call("check run", lambda: self.client.get_run(self.run_id))
                if run["status"] in TERMINAL_RUN_STATUSES:
                    raise RunStopped(f"run {self.run_id} was {run['status']} by someone else")
                log.debug(
                    "run %s generation %d: %d/%d done",
                    self.run_id,
                    generation,
                    len(ids) - len(pending),
                    len(ids),
                )
                if time.monotonic() - asked < 0.5 and self.wait_s >= 1:
                    # A busy server answers a long poll at once; do not spin on it.
                    time.sleep(self._rng.uniform(0.5, 1.0))
        return done

    def _report(
        self,
        generation: int,
        ids: list[str],
        evaluations: dict[str, dict[str, Any]],
        result: DriveResult,
        max_evals: int | None,
        replayed: bool,
    ) -> GenerationReport:
        """The generation's figures as the server serves them (``/history``: computed by the
        database, the same numbers the dashboard and ``modgait runs show`` print), fetched
        once for all replayed generations and once after each evaluated one."""
        if self._history is None or not replayed:
            rows = self._call("read history", lambda: self.client.history(self.run_id))
            self._history = {int(row["generation"]): row for row in rows}
        row = self._history.get(generation) or {}
        return GenerationReport(
            run_id=self.run_id,
            generation=generation,
            evaluations_done=result.evaluations,
            max_evaluations=max_evals,
            size=len(ids),
            failed=sum(1 for i in ids if evaluations[i]["status"] == EvalStatus.FAILED),
            pruned=sum(1 for i in ids if evaluations[i]["status"] == EvalStatus.PRUNED),
            best=row.get("best"),
            mean=row.get("mean"),
            best_so_far=row.get("best_so_far"),
            replayed=replayed,
        )

    def _fill_best(self, result: DriveResult) -> None:
        best = self._call("read best", lambda: self.client.best(self.run_id))
        if best is not None:
            result.best_fitness = best.get("fitness")
            result.best_params = best.get("params")
            result.best_evaluation_id = best.get("id")


# How a run record's optimiser is rebuilt, for anything replaying a run's history offline
# (modgait experiment audit --replay, a study continuing a run) as the loop above does;
# the loop's own rules (budget cut, told values, when to stop) are taskmanager.asktell's.


def run_optimiser(
    run: Mapping[str, Any],
    make_optimiser: Callable[[str, int, int, dict[str, Any]], Any] = _default_make_optimiser,
) -> Any:
    """The optimiser of a run record (``algorithm`` with its stored options, ``dimension``,
    ``seed``): the run's seed is the optimiser's seed, as is, and the stored options are
    passed unchanged (run_spec stores them resolved), so a rebuilt one asks what the
    original asked."""
    algorithm = run["algorithm"]
    return make_optimiser(
        algorithm["name"],
        int(run["dimension"]),
        int(run["seed"]),
        dict(algorithm.get("options") or {}),
    )


def resolved_options(algorithm: str, options: dict[str, Any] | None) -> dict[str, Any]:
    """`options` validated and completed with the algorithm's defaults (JSON-ready)."""
    from modgait.taskmanager.optimisers import resolved_options as resolve

    return resolve(algorithm, options or {})


def run_spec(
    problem: dict[str, Any],
    *,
    algorithm: str,
    options: dict[str, Any] | None = None,
    max_evaluations: int | None = None,
    max_generations: int | None = None,
    trials: int = 3,
    aggregate: str = "min",
    seed: int | None = None,
    name: str | None = None,
) -> dict[str, Any]:
    """The body of ``POST /runs`` (docs/api.md, Runs)."""
    if max_evaluations is None and max_generations is None:
        raise ValueError("a run needs a budget: max_evaluations and/or max_generations")
    spec: dict[str, Any] = {
        "problem": problem,
        # Every option stored, defaults included: a run replays (resume) and reads back
        # exactly as it ran even after a library default changes.
        "algorithm": {"name": algorithm, "options": resolved_options(algorithm, options)},
        "budget": {"max_evaluations": max_evaluations, "max_generations": max_generations},
        "trials": trials,
        "aggregate": aggregate,
    }
    if seed is not None:  # else the server draws one and stores it (resume needs it)
        spec["seed"] = seed
    if name:
        spec["name"] = name
    return spec

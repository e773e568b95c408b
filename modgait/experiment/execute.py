"""Resumable execution of a grid: several task managers at once, each in its own thread
with its own API client, so the workers stay busy while one GA waits for its slowest trial.

For every cell the server's runs are looked up by the cell's deterministic name:
a finished run is reused as it is, a created/running one is resumed (the driver replays
its stored generations, so no evaluation is computed twice), and a missing one is created.
A finished run of a cell with held-out grounds (a study's) is then validated through the
workers on each (``Cell.held_out_grounds``; a stored validation is found, not redone).
A cancelled or failed run with that name is reported and left alone (delete it or change
the grid to redo it).
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from modgait.experiment.grid import Cell, GridConfig, headline_cell
from modgait.protocol.client import ApiClient, ApiError
from modgait.protocol.status import CLOSING_RUN_STATUSES, SPENT_EVAL_STATUSES, RunStatus
from modgait.taskmanager.driver import DriverError, GenerationReport

log = logging.getLogger(__name__)

_TERMINAL_BAD = CLOSING_RUN_STATUSES  # a cell whose run ended so is not redone by itself


@dataclass
class Outcome:
    cell: Cell
    action: str  # "reused" | "resumed" | "created" | "skipped" | "error"
    run_id: str | None
    status: str | None
    evaluations: int = 0
    best_fitness: float | None = None
    wall_s: float = 0.0
    message: str = ""
    held_out: dict[str, float | None] = field(default_factory=dict)  # ground -> the best vector's held-out score


def mismatch(run: dict[str, Any], cell: Cell) -> str | None:
    """Why a stored run carrying the cell's name is not that cell's run (None: it is).

    Names encode the grid settings, not every default: after a library default changes
    (a method's options, a controller's parameterisation) an old run of the same name
    was made with other settings and must not be reused or resumed as if it were new.
    Both sides are normalised with today's schemas before comparing.
    """
    from modgait.sim.problem import ProblemError, resolved_problem
    from modgait.taskmanager.optimisers import OptionsError, validate_options

    spec = cell.spec()
    try:
        stored = resolved_problem(run.get("problem"))
    except ProblemError:
        return "its problem no longer validates"
    if stored != resolved_problem(spec["problem"]):
        return "its problem differs"
    algorithm = run.get("algorithm") or {}
    if algorithm.get("name") != cell.algorithm:
        return f"its algorithm is {algorithm.get('name')}"
    try:
        options = validate_options(cell.algorithm, algorithm.get("options") or {}).model_dump(mode="json")
    except OptionsError:
        return "its options no longer validate"
    if options != spec["algorithm"]["options"]:  # run_spec stores them resolved the same way
        return "its algorithm options differ"
    budget = run.get("budget") or {}
    for key, want, got in (("seed", spec["seed"], run.get("seed")), ("trials", spec["trials"], run.get("trials")),
                           ("aggregate", spec["aggregate"], run.get("aggregate")),
                           ("budget", spec["budget"]["max_evaluations"], budget.get("max_evaluations"))):
        if want != got:
            return f"its {key} is {got!r}, not {want!r}"
    return None


def _coevolution_mismatch(client: ApiClient, run: dict[str, Any], cell: Cell) -> str | None:
    """Why a run named as a co-evolution cell is not its umbrella (None: it is): the run's
    settings say nothing of the outer loop, its document does."""
    config = getattr(cell, "coevolution", None)
    if config is None:
        return None
    from modgait.taskmanager.coevolution.driver import read_document

    try:
        document = read_document(client, run["id"])
    except DriverError:
        return "it is no co-evolution (it has no co-evolution document)"
    if document["config"] != config.model_dump(mode="json"):
        return "its co-evolution configuration differs"
    return None


def runs_by_name(client: ApiClient, cells: Iterable[Cell]) -> dict[str, dict[str, Any]]:
    """The server's run for each cell, by name. A run whose settings differ from the
    cell's (see `mismatch`) is stale and never chosen. With duplicates (e.g. a run created
    twice by hand) a finished run wins, then a live one, then the newest."""
    wanted = {c.name: c for c in cells}
    rank = {RunStatus.FINISHED: 3, RunStatus.RUNNING: 2, RunStatus.CREATED: 2}
    found: dict[str, dict[str, Any]] = {}
    for run in client.iter_runs(archived=True):  # an archived run is still a cell's run
        cell = wanted.get(run.get("name"))  # type: ignore[arg-type]
        if cell is None:
            continue
        why = mismatch(run, cell) or _coevolution_mismatch(client, run, cell)
        if why is not None:
            log.warning("run %s (%s) is stale: %s; a new run will be made for this cell", run["id"],
                        cell.name, why)
            continue
        old = found.get(cell.name)
        key = (rank.get(run["status"], 0), str(run.get("created_at") or ""))
        if old is None or key > (rank.get(old["status"], 0), str(old.get("created_at") or "")):
            found[cell.name] = run
    return found


def headline_finished(client: ApiClient, config: GridConfig) -> bool:
    """Whether the server holds a finished headline run of this grid's settings."""
    head = headline_cell(config)
    run = runs_by_name(client, [head]).get(head.name)
    return run is not None and run["status"] == RunStatus.FINISHED


class GridExecutor:
    """Runs cells through a server with `concurrency` task managers at a time.

    Args:
        make_client: a fresh ApiClient (one per thread: a requests session is not shared).
        on_outcome: called (from the main thread) once per finished cell.
        on_tick: called every `tick_s` seconds with (finished cells, total cells,
            evaluations done in this session).
    """

    def __init__(
        self,
        make_client: Callable[[], ApiClient],
        *,
        concurrency: int = 3,
        on_outcome: Callable[[Outcome], None] | None = None,
        on_tick: Callable[[int, int, int], None] | None = None,
        tick_s: float = 60.0,
    ) -> None:
        if concurrency < 1:
            raise ValueError("concurrency must be at least 1")
        self.make_client = make_client
        self.concurrency = concurrency
        self.on_outcome = on_outcome
        self.on_tick = on_tick
        self.tick_s = tick_s
        self._lock = threading.Lock()
        self._new_evaluations = 0

    def run(self, cells: list[Cell]) -> list[Outcome]:
        with self.make_client() as client:
            existing = runs_by_name(client, cells)
        todo: queue.Queue[Cell] = queue.Queue()
        for cell in cells:
            todo.put(cell)
        results: queue.Queue[Outcome] = queue.Queue()
        # Daemon threads: on Ctrl-C the process exits at once and the runs stay "running"
        # on the server, to be resumed by the next invocation.
        threads = [
            threading.Thread(target=self._worker, args=(todo, results, existing), daemon=True,
                             name=f"taskmanager-{k}")
            for k in range(min(self.concurrency, len(cells)))
        ]
        for t in threads:
            t.start()
        outcomes: list[Outcome] = []
        last_tick = time.monotonic()
        while len(outcomes) < len(cells):
            try:
                outcome = results.get(timeout=1.0)
            except queue.Empty:
                outcome = None
            if outcome is not None:
                outcomes.append(outcome)
                if self.on_outcome is not None:
                    self.on_outcome(outcome)
            if self.on_tick is not None and time.monotonic() - last_tick >= self.tick_s:
                last_tick = time.monotonic()
                self.on_tick(len(outcomes), len(cells), self._new_evaluations)
        for t in threads:
            t.join(timeout=5)
        order = {c: k for k, c in enumerate(cells)}
        return sorted(outcomes, key=lambda o: order[o.cell])

    def _worker(self, todo: queue.Queue[Cell], results: queue.Queue[Outcome],
                existing: dict[str, dict[str, Any]]) -> None:
        with self.make_client() as client:
            while True:
                try:
                    cell = todo.get_nowait()
                except queue.Empty:
                    return
                started = time.monotonic()
                try:
                    outcome = self._one(client, cell, existing.get(cell.name))
                except (ApiError, DriverError) as err:
                    log.error("cell %s: %s", cell.name, err)
                    outcome = Outcome(cell, "error", None, None, message=str(err))
                except Exception as err:  # noqa: BLE001 - one broken cell must not stop the grid
                    log.exception("cell %s failed", cell.name)
                    outcome = Outcome(cell, "error", None, None, message=f"{type(err).__name__}: {err}")
                outcome.wall_s = time.monotonic() - started
                results.put(outcome)

    def _count(self, report: GenerationReport) -> None:
        if not report.replayed:
            with self._lock:
                self._new_evaluations += report.size

    def _one(self, client: ApiClient, cell: Cell, run: dict[str, Any] | None) -> Outcome:
        coevolution = getattr(cell, "coevolution", None) is not None
        outcome = self._coevolve(client, cell, run) if coevolution else self._drive(client, cell, run)
        if outcome.status == RunStatus.FINISHED and outcome.run_id is not None:
            held = outcome.run_id if not coevolution else self._best_body_run(client, outcome.run_id)
            if held is None:  # a co-evolution none of whose bodies has a score: nothing to hold out
                outcome.action, outcome.message = "error", "no body of the co-evolution has a score to hold out"
                return outcome
            outcome.held_out = self._validate(client, cell, held)
            failed = [ground or "its own problem" for ground, score in outcome.held_out.items() if score is None]
            if failed:
                outcome.action, outcome.message = "error", f"held-out validation failed on {', '.join(failed)}"
        return outcome

    def _validate(self, client: ApiClient, cell: Cell, run_id: str) -> dict[str, float | None]:
        """The finished run's best vector validated by the workers on each of the cell's
        held-out grounds (``taskmanager.validation``): a validation already stored is found
        and not simulated again, an interrupted one continues."""
        from modgait.protocol.status import ValidationStatus
        from modgait.taskmanager.validation import validate_run

        scores: dict[str, float | None] = {}
        for ground, patch in cell.held_out_grounds.items():
            done = validate_run(client, run_id, problem_patch=patch or None)
            scores[ground] = done["vectors"][0]["score"] if done["status"] == ValidationStatus.DONE else None
            log.info("cell %s: held out on %s: validation %s %s, score %s", cell.name, ground or "its own problem",
                     done["id"], done["status"], scores[ground])
        return scores

    @staticmethod
    def _best_body_run(client: ApiClient, umbrella_id: str) -> str | None:
        """A finished co-evolution's best body run: its best body's brain is what is held out,
        as a fixed-body run's best vector is (None: no body has a score)."""
        from modgait.taskmanager.coevolution.driver import best_body_run, read_document

        best = best_body_run(read_document(client, umbrella_id))
        return None if best is None else best[0]

    def _coevolve(self, client: ApiClient, cell: Cell, run: dict[str, Any] | None) -> Outcome:
        """A co-evolution cell: its umbrella run created, resumed or reused as ``modgait
        coevolve`` and ``modgait resume`` drive it (``taskmanager.coevolution.driver``), with
        the cell's budget as its total evaluations."""
        from modgait.taskmanager.coevolution.driver import (
            CoevolutionDriver,
            best_body_run,
            create_coevolution,
            read_document,
        )

        config = cell.coevolution  # type: ignore[attr-defined]
        if run is not None and run["status"] in _TERMINAL_BAD:
            return Outcome(cell, "skipped", run["id"], run["status"],
                           message=f"run {run['id']} is {run['status']}; delete it to redo this cell")
        if run is None:
            run = create_coevolution(client, cell.problem(), config, seed=cell.seed, trials=cell.trials,
                                     aggregate=cell.aggregate, name=cell.name)  # type: ignore[attr-defined]
            action = "created"
            log.info("cell %s: created co-evolution %s", cell.name, run["id"])
        elif run["status"] == RunStatus.FINISHED:
            action = "reused"
        else:
            action = "resumed"
            log.info("cell %s: resuming co-evolution %s (%s)", cell.name, run["id"], run["status"])
        document = read_document(client, run["id"])
        if action == "reused":
            best = best_body_run(document)
            return Outcome(cell, action, run["id"], RunStatus.FINISHED, int(document["evaluations"]),
                           None if best is None else best[1])
        # progress as the bodies learn: each body run's generations (the replayed ones of a
        # resumed body run not counted), not once per outer generation, which takes hours
        result = CoevolutionDriver(client, run["id"], client_factory=self.make_client,
                                   on_body_generation=self._count).drive()
        return Outcome(cell, action, run["id"], result.status, result.evaluations, result.best_fitness)

    def _drive(self, client: ApiClient, cell: Cell, run: dict[str, Any] | None) -> Outcome:
        from modgait.taskmanager.manager import run_to_end

        if run is not None and run["status"] == RunStatus.FINISHED:
            best = client.best(run["id"])
            return Outcome(cell, "reused", run["id"], RunStatus.FINISHED, _done(run),
                           best.get("fitness") if best else None)
        if run is not None and run["status"] in _TERMINAL_BAD:
            return Outcome(cell, "skipped", run["id"], run["status"],
                           message=f"run {run['id']} is {run['status']}; delete it to redo this cell")
        if run is None:
            run = client.create_run(cell.spec())
            action = "created"
            log.info("cell %s: created run %s", cell.name, run["id"])
        else:
            action = "resumed"
            log.info("cell %s: resuming run %s (%s)", cell.name, run["id"], run["status"])
        # No per-run GIF: the report renders only the best gait of each controller.
        result = run_to_end(client, run["id"], render=False, on_generation=self._count)
        return Outcome(cell, action, run["id"], result.status, result.evaluations, result.best_fitness)


def _done(run: dict[str, Any]) -> int:
    counts = run.get("counts") or {}
    return sum(int(counts.get(status, 0)) for status in SPENT_EVAL_STATUSES)

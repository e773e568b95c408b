"""Co-evolution on the service: the outer loop over bodies, each body learned by its own run.

    umbrella = create_coevolution(client, problem, config, seed=7)
    result = CoevolutionDriver(client, umbrella["id"]).drive()

The whole co-evolution is one **umbrella run** (its problem is the base problem, its
algorithm the inner CMA-ES with its options, its budget the total evaluations), so it is
listed, cancelled and resumed like any run. Its ``coevolution.json`` artifact holds the
configuration, the outer loop's JSON state and which body run each body came from. Each
outer generation:

    ask the loop for bodies -> create one ordinary CMA-ES run per body (the base problem with
    that body as robot; named "<umbrella id>/g<generation>/b<index>") -> store the document
    (the pending bodies and their runs) -> drive every body run at once, one thread each
    (taskmanager.driver.RunDriver: every evaluation is an ordinary job for the workers)
    -> tell the loop each body's best fitness (its run's best evaluation: the run's
    aggregate of its trials) with its learned brain as payload -> store the document

Resuming needs only the server: the loop is restored from the document; a pending
generation's body runs are driven again (finished ones are read back, unfinished ones
resumed by RunDriver's own replay); body runs created before a crash could store the
document are found by name. Body runs' seeds derive from the umbrella's seed, the
generation and the body's index, so a resumed co-evolution reaches the identical archive.
A cancelled umbrella cancels its open body runs.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from modgait.protocol.client import ApiClient, ApiError
from modgait.protocol.status import TERMINAL_RUN_STATUSES, RunStatus
from modgait.sim.controllers.inherit import inherit_params
from modgait.sim.problem import parse_problem
from modgait.sim.robot.spec import ModuleSpec
from modgait.taskmanager.driver import (
    DriverError,
    GenerationReport,
    RunDriver,
    RunStopped,
    run_spec,
)

from . import BodyLoop, restore
from .config import (
    INNER_ALGORITHM,
    CoevolutionConfig,
    CoevolutionConfigError,
    check_config,
    make_loop,
)
from .elites import VIEW_ARTIFACT, archive_stats, archive_view, body_key, elites
from .held_out import validate_elites

log = logging.getLogger(__name__)

DOCUMENT = "coevolution.json"
DOCUMENT_FORMAT = "modgait-coevolution"
DOCUMENT_VERSION = 1


@dataclass
class OuterReport:
    """One told outer generation; passed to the progress callback."""

    run_id: str
    generation: int
    bodies: int
    evaluations: int  # inner evaluations of every told generation so far
    budget: int
    best: float | None  # of this generation's bodies
    best_so_far: float | None  # of the bodies the loop keeps
    kept: int  # the archive's filled cells (MAP-Elites) or the GA's population


@dataclass
class CoevolutionResult:
    run_id: str
    status: str
    generations: int
    evaluations: int
    best_fitness: float | None
    best_run_id: str | None
    stop: str | None
    history: list[OuterReport] = field(default_factory=list)


def body_run_seed(seed: int, generation: int, index: int) -> int:
    """A body run's seed, a pure function of the umbrella's seed and the body's place."""
    digest = hashlib.blake2b(
        f"modgait-coevolve:{seed}:{generation}:{index}".encode(), digest_size=8
    )
    return int.from_bytes(digest.digest(), "big") % 2**31


def body_run_name(umbrella_id: str, generation: int, index: int) -> str:
    return f"{umbrella_id}/g{generation}/b{index}"


def body_problem(base: dict[str, Any], body: ModuleSpec) -> dict[str, Any]:
    """The base problem with ``body`` as its robot."""
    return {**base, "robot": {"body": body.model_dump(mode="json")}}


def umbrella_spec(
    problem: dict[str, Any],
    config: CoevolutionConfig,
    *,
    seed: int | None = None,
    trials: int = 3,
    aggregate: str = "min",
    name: str | None = None,
) -> dict[str, Any]:
    """The umbrella run's body of POST /runs (the base problem, the inner CMA-ES with its
    options resolved, the total budget), after every check of ``check_config``
    (CoevolutionConfigError naming the field). A study's co-evolution cell is this run too."""
    inner = check_config(config, problem)
    if config.validate_trials is not None and config.validate_trials % trials:
        raise CoevolutionConfigError(
            f"validate_trials: {config.validate_trials} held-out trials are not whole "
            f"evaluations of {trials} trials"
        )
    return run_spec(
        problem,
        algorithm=INNER_ALGORITHM,
        options=inner,
        max_evaluations=config.budget,
        trials=trials,
        aggregate=aggregate,
        seed=seed,
        name=name or f"coevolve-{config.loop}",
    )


def create_coevolution(
    client: ApiClient,
    problem: dict[str, Any],
    config: CoevolutionConfig,
    *,
    seed: int | None = None,
    trials: int = 3,
    aggregate: str = "min",
    name: str | None = None,
) -> dict[str, Any]:
    """Check everything (CoevolutionConfigError naming the field: nothing is stored), then
    create the umbrella run and store its document. Returns the umbrella run."""
    spec = umbrella_spec(problem, config, seed=seed, trials=trials, aggregate=aggregate, name=name)
    run = client.create_run(spec)
    document: dict[str, Any] = {
        "format": DOCUMENT_FORMAT,
        "version": DOCUMENT_VERSION,
        "config": config.model_dump(mode="json"),
        "loop": None,  # made from the umbrella's seed on the first drive
        "evaluations": 0,
        "told": [],
        "pending": None,
        "stop": None,
        "curve": [],  # per told outer generation: best, coverage, QD-score (elites.archive_stats)
        "held_out": {},  # body run -> its elite's held-out score (held_out.validate_elites)
    }
    try:
        _put_document(client, run["id"], document)
    except BaseException:
        # without its document the umbrella would resume as plain CMA-ES on the base body:
        # close it (a kill -9 between the two calls still leaves that window, one request wide)
        with contextlib.suppress(Exception):
            client.patch_run(run["id"], status=RunStatus.CANCELLED)
        raise
    log.info(
        "co-evolution %s created: %s, budget %d, inner budget %d",
        run["id"],
        config.loop,
        config.budget,
        config.inner_budget,
    )
    return run


def read_document(client: ApiClient, run_id: str) -> dict[str, Any]:
    """The umbrella's document; DriverError if ``run_id`` is no co-evolution."""
    try:
        data, _ = client.get_artifact(run_id, DOCUMENT)
    except ApiError as err:
        if err.status == 404:
            raise DriverError(
                f"run {run_id} is not a co-evolution run (it has no {DOCUMENT})"
            ) from err
        raise
    document = json.loads(data)
    if document.get("format") != DOCUMENT_FORMAT or document.get("version") != DOCUMENT_VERSION:
        raise DriverError(
            f"run {run_id}: {DOCUMENT} is not a version {DOCUMENT_VERSION} co-evolution document"
        )
    return document


def outer_history(document: dict[str, Any]) -> list[dict[str, Any]]:
    """Per told outer generation: bodies, evaluations, its best fitness, the best so far
    and the body run that holds it (from the document alone)."""
    rows: list[dict[str, Any]] = []
    best: tuple[float, str] | None = None
    for generation in sorted({t["generation"] for t in document["told"]}):
        told = [t for t in document["told"] if t["generation"] == generation]
        scored = [(t["fitness"], t["run_id"]) for t in told if t["fitness"] is not None]
        top = max(scored) if scored else None
        if top is not None and (best is None or top[0] > best[0]):
            best = top
        rows.append(
            {
                "generation": generation,
                "bodies": len(told),
                "evaluations": sum(t["evaluations"] for t in told),
                "best": None if top is None else top[0],
                "best_so_far": None if best is None else best[0],
                "best_run_id": None if best is None else best[1],
            }
        )
    return rows


def best_body_run(document: dict[str, Any]) -> tuple[str, float] | None:
    """The body run holding the best told body and its fitness; None before any is scored."""
    told = [t for t in document["told"] if t["fitness"] is not None]
    if not told:
        return None
    top = max(told, key=lambda t: t["fitness"])
    return top["run_id"], top["fitness"]


def is_coevolution(client: ApiClient, run_id: str) -> bool:
    return any(a.get("name") == DOCUMENT for a in client.list_artifacts(run_id))


def store_document(client: ApiClient, run_id: str, document: dict[str, Any]) -> None:
    """Store the umbrella's document (and its dashboard view) as the driver does."""
    _put_document(client, run_id, document)


def _put_document(client: ApiClient, run_id: str, document: dict[str, Any]) -> None:
    """Store the document and, once the loop exists, the dashboard's view of its archive
    (``elites.archive_view``, derived from the document alone)."""
    # not sort_keys: the genome lists edits in the order of a body's children, which a sorted
    # dump would change, and the restored loop would ask other children
    data = json.dumps(document, allow_nan=False).encode()
    client.put_artifact(run_id, DOCUMENT, data, "application/json")
    if document["loop"] is not None:
        view = json.dumps(archive_view(document), allow_nan=False).encode()
        client.put_artifact(run_id, VIEW_ARTIFACT, view, "application/json")


class CoevolutionDriver:
    """Drives (or resumes) the co-evolution of an umbrella run to its end.

    Args:
        client: API client of the main thread.
        run_id: the umbrella run.
        client_factory: a fresh client per body-run thread (default: one like ``client``).
        on_generation: called after every told and stored outer generation.
        on_held_out: called with (elite, held-out record) after each stored held-out score.
        on_body_generation: called after every generation of every body run (from the
            body runs' threads, at once: it must be thread-safe), as ``RunDriver`` reports it.
        wait_s: long-poll length of each body run's waits, and how often the umbrella's
            status (cancelled?) is checked.
    """

    def __init__(
        self,
        client: ApiClient,
        run_id: str,
        *,
        client_factory: Callable[[], ApiClient] | None = None,
        on_generation: Callable[[OuterReport], None] | None = None,
        on_held_out: Callable[[dict[str, Any], dict[str, Any]], None] | None = None,
        on_body_generation: Callable[[GenerationReport], None] | None = None,
        wait_s: float = 10.0,
    ) -> None:
        self.client = client
        self.run_id = run_id
        self.client_factory = client_factory or client.clone
        self.on_generation = on_generation
        self.on_body_generation = on_body_generation
        self.on_held_out = on_held_out
        self.wait_s = wait_s
        self._created_one = False  # a generation of body runs created by this driver

    def drive(self) -> CoevolutionResult:
        run = self.client.get_run(self.run_id)
        document = read_document(self.client, self.run_id)
        config = CoevolutionConfig.model_validate(document["config"])
        loop = (
            make_loop(config, int(run["seed"]))
            if document["loop"] is None
            else restore(document["loop"])
        )
        result = CoevolutionResult(
            self.run_id,
            run["status"],
            loop.generation,
            document["evaluations"],
            None,
            None,
            document["stop"],
        )
        if run["status"] in TERMINAL_RUN_STATUSES:
            log.info("co-evolution %s is already %s", self.run_id, run["status"])
            return self._fill_best(result, document)
        if run["status"] != RunStatus.RUNNING:
            self.client.patch_run(self.run_id, status=RunStatus.RUNNING)
        started = time.monotonic()
        while (run_ids := self._generation_runs(run, config, loop, document, started)) is not None:
            bodies = loop.ask()
            outcomes = self._drive_bodies(run_ids)
            self._tell(loop, document, bodies, run_ids, outcomes)
            _put_document(self.client, self.run_id, document)
            self.client.patch_run(self.run_id, generation=loop.generation)
            report = self._report(loop, document, config, outcomes)
            result.history.append(report)
            log.info(
                "co-evolution %s: generation %d told (%d bodies), %d/%d evaluations, best %s",
                self.run_id,
                report.generation,
                report.bodies,
                report.evaluations,
                report.budget,
                report.best_so_far,
            )
            if self.on_generation is not None:
                self.on_generation(report)
        document["loop"] = loop.to_state()
        _put_document(self.client, self.run_id, document)
        self._finish_elites(config, document)
        self.client.patch_run(self.run_id, status=RunStatus.FINISHED)
        log.info(
            "co-evolution %s finished (%s): %d generations, %d evaluations",
            self.run_id,
            document["stop"],
            loop.generation,
            document["evaluations"],
        )
        result.status = RunStatus.FINISHED
        result.generations = loop.generation
        result.evaluations = document["evaluations"]
        result.stop = document["stop"]
        return self._fill_best(result, document)

    # -- one generation ----------------------------------------------------------------

    def _generation_runs(
        self,
        run: dict[str, Any],
        config: CoevolutionConfig,
        loop: BodyLoop,
        document: dict[str, Any],
        started: float,
    ) -> list[str] | None:
        """The body runs of the loop's pending generation: those the document lists (a
        resumed generation), or new ones, stored in the document before they are driven;
        None (and the document's ``stop`` set) when no further generation starts."""
        bodies = loop.ask()
        pending = document["pending"]
        if document["stop"] is not None:  # stopped before a crash (while validating its elites)
            return None
        if pending is not None and pending["generation"] == loop.generation:
            log.info(
                "co-evolution %s: resuming generation %d (%d body runs)",
                self.run_id,
                loop.generation,
                len(pending["runs"]),
            )
            return list(pending["runs"])
        self._check_open()  # a cancelled co-evolution starts no generation
        stop = self._stop(config, document, len(bodies), started)
        if stop is not None:
            document["stop"] = stop
            return None
        run_ids = self._create_body_runs(run, config, loop, bodies)
        document["pending"] = {"generation": loop.generation, "runs": run_ids}
        document["loop"] = loop.to_state()
        _put_document(self.client, self.run_id, document)
        return run_ids

    def _stop(
        self, config: CoevolutionConfig, document: dict[str, Any], size: int, started: float
    ) -> str | None:
        """Why no further generation starts: it would overrun the budget, or time is up."""
        if document["evaluations"] + size * config.inner_budget > config.budget:
            return "budget"
        if config.duration_s is not None and time.monotonic() - started >= config.duration_s:
            return "duration"
        return None

    def _create_body_runs(
        self,
        run: dict[str, Any],
        config: CoevolutionConfig,
        loop: BodyLoop,
        bodies: list[ModuleSpec],
    ) -> list[str]:
        """One CMA-ES run per body; a run created before a crash (same name) is reused."""
        names = [body_run_name(self.run_id, loop.generation, k) for k in range(len(bodies))]
        # Only the first generation this process creates can have been created in part by a
        # task manager that crashed before storing the document: look for its runs once.
        existing = {} if self._created_one else self._runs_named(set(names))
        self._created_one = True
        parents = loop.pending_parents
        seed = int(run["seed"])
        ids = []
        for k, (body, parent) in enumerate(zip(bodies, parents, strict=True)):
            if names[k] in existing:
                ids.append(existing[names[k]])
                continue
            problem = body_problem(run["problem"], body)
            options = dict(run["algorithm"]["options"])
            if config.lamarckian and parent is not None:
                options["x0"] = self._inherited(
                    run["problem"], parent, problem, seed, loop.generation, k
                )
            spec = run_spec(
                problem,
                algorithm=INNER_ALGORITHM,
                options=options,
                max_evaluations=config.inner_budget,
                trials=int(run["trials"]),
                aggregate=run["aggregate"],
                seed=body_run_seed(seed, loop.generation, k),
                name=names[k],
            )
            try:
                ids.append(self.client.create_run(spec)["id"])
            except ApiError as err:
                if err.status == 400:  # the genome promises buildable bodies: a bug, said plainly
                    raise CoevolutionConfigError(
                        f"body {k} of generation {loop.generation}: {err.message}"
                    ) from err
                raise
        log.info(
            "co-evolution %s: generation %d, %d body runs %s",
            self.run_id,
            loop.generation,
            len(ids),
            ", ".join(ids),
        )
        return ids

    def _runs_named(self, names: set[str]) -> dict[str, str]:
        """Runs of these names (body runs made before the document could say so)."""
        if not names:
            return {}
        found = {}
        for r in self.client.iter_runs(page_size=1000, archived=True):
            if r["name"] in names:
                found[r["name"]] = r["id"]
        return found

    @staticmethod
    def _inherited(
        base: dict[str, Any],
        parent: dict[str, Any],
        child_problem: dict[str, Any],
        seed: int,
        generation: int,
        index: int,
    ) -> list[float]:
        """The child's CMA-ES start: its parent's learned brain mapped onto its joints."""
        parent_problem = parse_problem(
            body_problem(base, ModuleSpec.model_validate(parent["body"]))
        )
        child = parse_problem(child_problem)
        rng = np.random.default_rng([seed, generation, index, 1])
        x0 = inherit_params(
            child.controller, parent_problem.layout, np.asarray(parent["params"]), child.layout, rng
        )
        return [float(v) for v in x0]

    def _drive_bodies(self, run_ids: list[str]) -> list[dict[str, Any]]:
        """Drive every body run at once; returns each run's outcome (best fitness, params,
        evaluations). Cancels the open body runs if the umbrella is cancelled meanwhile."""
        outcomes: list[dict[str, Any] | None] = [None] * len(run_ids)
        errors: list[BaseException] = []

        def drive_one(k: int, rid: str) -> None:
            try:
                with self.client_factory() as c:
                    try:
                        RunDriver(c, rid, wait_s=self.wait_s, on_generation=self.on_body_generation).drive()
                    except RunStopped as err:  # cancelled by hand: it keeps what it learned
                        log.warning(
                            "co-evolution %s: body run %s stopped: %s", self.run_id, rid, err
                        )
                    outcomes[k] = _outcome(c, rid)
            except BaseException as exc:  # noqa: BLE001 - handed to the main thread
                errors.append(exc)

        threads = [
            threading.Thread(target=drive_one, args=(k, rid), daemon=True, name=f"body-{rid}")
            for k, rid in enumerate(run_ids)
        ]
        for t in threads:
            t.start()
        while any(t.is_alive() for t in threads):
            for t in threads:
                t.join(timeout=self.wait_s / len(threads))
                if errors:
                    break
            if errors:
                raise errors[0]
            try:
                self._check_open()
            except RunStopped:
                self._cancel(run_ids)
                raise
        if errors:
            raise errors[0]
        return [o for o in outcomes if o is not None]

    def _check_open(self) -> None:
        status = self.client.get_run(self.run_id)["status"]
        if status in TERMINAL_RUN_STATUSES:
            raise RunStopped(f"co-evolution {self.run_id} was {status} by someone else")

    def _cancel(self, run_ids: list[str]) -> None:
        for rid in run_ids:
            try:
                self.client.patch_run(rid, status=RunStatus.CANCELLED)
            except ApiError as err:
                if err.status != 409:  # already closed
                    raise
        log.info(
            "co-evolution %s cancelled: body runs %s cancelled", self.run_id, ", ".join(run_ids)
        )

    def _tell(
        self,
        loop: BodyLoop,
        document: dict[str, Any],
        bodies: list[ModuleSpec],
        run_ids: list[str],
        outcomes: list[dict[str, Any]],
    ) -> None:
        generation = loop.generation
        fitnesses = [o["fitness"] for o in outcomes]
        payloads = [
            None
            if o["params"] is None
            else {
                "body": body.model_dump(mode="json"),
                "params": o["params"],
                "fitness": o["fitness"],
            }
            for body, o in zip(bodies, outcomes, strict=True)
        ]
        loop.tell(bodies, fitnesses, payloads)
        for k, (body, rid, o) in enumerate(zip(bodies, run_ids, outcomes, strict=True)):
            document["told"].append(
                {
                    "generation": generation,
                    "index": k,
                    "run_id": rid,
                    "fitness": o["fitness"],
                    "evaluations": o["evaluations"],
                    "body_key": body_key(body),  # which elite it is (elites.body_key)
                }
            )
        document["evaluations"] += sum(o["evaluations"] for o in outcomes)
        document["pending"] = None
        document["loop"] = loop.to_state()
        scores = [f for f in fitnesses if f is not None]
        document.setdefault("curve", []).append(
            {"generation": generation, "best": max(scores) if scores else None, **archive_stats(loop)}
        )

    def _finish_elites(self, config: CoevolutionConfig, document: dict[str, Any]) -> None:
        """Held-out scores for the best ``validate_top`` elites, then ``render_top`` of
        their gaits rendered to their body runs' best.gif; both resume where they stopped."""
        def store() -> None:
            _put_document(self.client, self.run_id, document)

        validate_elites(
            self.client,
            self.run_id,
            document,
            top=config.validate_top,
            trials=config.validate_trials,
            store=store,
            check_open=self._check_open,
            on_score=self.on_held_out,
            wait_s=self.wait_s,
        )
        for elite in [e for e in elites(document) if e["run_id"] is not None][: config.render_top]:
            self._render(elite["run_id"])

    def _render(self, body_run_id: str) -> None:
        """The body run's best gait as its best.gif (kept if it has one: a resumed run does
        not render again). A failed render is logged, never fails the co-evolution."""
        from modgait.taskmanager.render import ARTIFACT_NAME, NothingToRender, render_best

        if any(a.get("name") == ARTIFACT_NAME for a in self.client.list_artifacts(body_run_id)):
            return
        try:
            render_best(self.client, body_run_id)
        except (NothingToRender, ApiError, RuntimeError, OSError) as err:
            log.warning("co-evolution %s: body run %s not rendered: %s", self.run_id, body_run_id, err)

    def _report(
        self,
        loop: BodyLoop,
        document: dict[str, Any],
        config: CoevolutionConfig,
        outcomes: list[dict[str, Any]],
    ) -> OuterReport:
        scores = [o["fitness"] for o in outcomes if o["fitness"] is not None]
        best = loop.best
        return OuterReport(
            run_id=self.run_id,
            generation=loop.generation - 1,
            bodies=len(outcomes),
            evaluations=document["evaluations"],
            budget=config.budget,
            best=max(scores) if scores else None,
            best_so_far=best.fitness if best is not None else None,
            kept=len(loop.kept),
        )

    def _fill_best(self, result: CoevolutionResult, document: dict[str, Any]) -> CoevolutionResult:
        best = best_body_run(document)
        if best is not None:
            result.best_run_id, result.best_fitness = best
        return result


def _outcome(client: ApiClient, run_id: str) -> dict[str, Any]:
    """A finished body run's score (its best evaluation's fitness: the run's aggregate of
    its trials), learned brain and evaluations used, read back from the server."""
    best = client.best(run_id)
    counts = client.get_run(run_id)["counts"]
    fitness = None if best is None else best.get("fitness")
    if fitness is not None and not math.isfinite(fitness):
        fitness = None
    return {
        "fitness": fitness,
        "params": None if best is None or fitness is None else best.get("params"),
        "evaluations": int(sum(counts.values())),
    }

"""The store contract: one abstract base class that every backend implements.

Invariants every backend keeps (the shared suite in ``tests/server/store`` checks them):

* **Thread and process safety.** One store object may be used from many threads at once,
  and several server processes (gunicorn workers, or servers on other machines) may share
  one database. No state that matters lives in the Python object, except caches of
  immutable data (a run's problem).
* **Plain data out.** Every method returns fresh ``dict``/``list`` objects shaped like the
  wire models of ``protocol.wire`` (ids as strings, times as ISO-8601 UTC strings);
  callers may mutate them freely.
* **Atomic claim.** A job is held by at most one live lease at any moment; an expired lease
  is reclaimed lazily by the next ``claim`` (attempt + 1; MongoDB sweeps at most once per
  ``min(1 s, lease_s / 4)`` per process, so there it may be a later one), and after
  ``max_attempts`` claims the trial fails, and with it its evaluation.
* **Idempotent results.** A second result for a finished job returns ``False`` and changes
  nothing. A result or heartbeat from a worker that does not hold the job's lease raises
  ``LeaseLost`` and changes nothing.
* **One set of rules.** What a result or an expired lease does to a trial, when an
  evaluation settles, which evaluation is the best, what a batch must satisfy and which
  run status changes are allowed are the pure functions of ``server.store.rules``; a
  backend translates their answers into its database's writes and adds no rule of its own.
* **Idempotent close.** Closing a run (cancelled/failed) cancels its open work; the same
  status again changes nothing on healthy data and completes a close a crash interrupted.
* **One aggregate.** When the last trial of an evaluation finishes, exactly one writer
  computes its fitness (the run's ``aggregate`` of the trial fitnesses) and the run's
  ``best`` only ever moves to a better evaluation; of equally fit ones it is the one with
  the lowest index, whatever order they finished in (so a rerun gives the same best).
* **Errors.** Driver errors become ``StoreUnavailable``; unknown ids raise ``NotFound``;
  state conflicts raise ``Conflict``; malformed arguments raise ``InvalidArgument``.
"""

from __future__ import annotations

import logging
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from modgait.protocol.status import CLOSING_RUN_STATUSES
from modgait.protocol.wire import HELD_OUT, TrialOutcome

from . import validation
from .errors import Conflict, LeaseLost, NotFound
from .ids import DEFAULT_POOL, params_hash
from .listing import EvalListing
from .records import result_outcome

Page = tuple[list[dict[str, Any]], str | None]

log = logging.getLogger("modgait.store")


@dataclass(frozen=True)
class Batch:
    """A batch post: ``params`` for a generation of ``run_id``, with the ``batch_key`` that
    makes a re-post safe and the fingerprint (``ids.params_hash``) a re-post must match."""

    run_id: str
    generation: int
    params: Sequence[Sequence[float]]
    batch_key: str | None
    digest: str


@dataclass(frozen=True)
class Claim:
    """A claim of ``worker_id`` at time ``now`` for jobs leased until ``lease``."""

    worker_id: str
    max_jobs: int
    run_id: str | None
    host: str | None
    pool: str
    now: float
    lease: float
    # "kind:name" plugins the worker can run; None: any (workers that do not say)
    plugins: frozenset[str] | None = None


class Store(ABC):
    """Abstract store. Construct backends through ``server.store.open_store(url)``.

    Args:
        lease_s: seconds a claim holds a job before it may be handed to another worker.
        max_attempts: claims of one trial (expiries and error results) before it fails.
        clock: returns the current time in epoch seconds (tests pass a fake one).
    """

    url: str = ""

    def __init__(
        self,
        *,
        lease_s: float = 60.0,
        max_attempts: int = 3,
        clock: Callable[[], float] = time.time,
    ) -> None:
        if lease_s <= 0:
            raise ValueError("lease_s must be positive")
        if max_attempts < 1:
            raise ValueError("max_attempts must be at least 1")
        self.lease_s = float(lease_s)
        self.max_attempts = int(max_attempts)
        self.clock = clock

    # ------------------------------------------------------------------ runs
    @abstractmethod
    def create_run(self, spec: dict[str, Any]) -> dict[str, Any]:
        """Create a run.

        Args:
            spec: ``name``, ``problem`` (normalised JSON), ``dimension``, ``algorithm``,
                ``budget``, ``trials``, ``aggregate`` and ``seed`` (all already validated).
        Returns:
            The new Run (status ``created``).
        """

    @abstractmethod
    def get_run(self, run_id: str) -> dict[str, Any]:
        """Returns the Run. Raises ``NotFound``."""

    @abstractmethod
    def list_runs(self, *, status: str | None = None, limit: int = 100, cursor: str | None = None) -> Page:
        """Runs, newest first. Returns ``(runs, next_cursor)``; ``next_cursor`` is None on
        the last page. Raises ``InvalidArgument`` for a cursor it did not produce."""

    @abstractmethod
    def update_run(self, run_id: str, *, status: str | None = None, generation: int | None = None) -> dict[str, Any]:
        """Change a run's status and/or generation (``rules.run_transition``). Closing a run
        (cancelled/failed) cancels its open work: pending and running evaluations become
        ``cancelled``, and so do their unfinished jobs (a holder then gets ``LeaseLost`` /
        ``False``); closing it again with the same status does that step again (a no-op
        unless a crash interrupted the first close). Raises ``NotFound``; ``Conflict``
        (``run_closed``) when changing the status of a finished/cancelled/failed run,
        (``invalid_transition``) when a started run is set back to created."""

    # ----------------------------------------------------------- validations
    def create_validation(self, run_id: str, *, top: int = 1, trials: int | None = None) -> tuple[dict[str, Any], bool]:
        """The held-out validation of the closed run's best `top` done evaluations on
        `trials` held-out trials each (default three evaluations' worth): a linked run
        (``server.store.validation``) whose one batch is those vectors, each posted once per
        held-out evaluation. Idempotent: the same (run, top, trials) again returns the same
        validation run and completes its batch if a crash cut its creation short.

        Returns:
            ``(validation run, created)``.
        Raises:
            ``NotFound``; ``Conflict`` (``run_open``) while the run is still open,
            (``nothing_to_validate``) when none of its evaluations is done;
            (``validation_closed``) when that validation was cancelled or failed;
            ``InvalidArgument`` for trials that are not whole evaluations or a validation run.
        """
        run = self.get_run(run_id)
        n = validation.held_out_trials(run, top, trials)
        made = self._find_validation(validation.validation_key(run_id, top, n))
        created = False
        if made is None:
            sources, _ = self.list_evaluations(run_id, status="done", sort="-fitness", limit=top, with_metrics=False)
            if not sources:
                raise Conflict("nothing_to_validate", f"run {run_id!r} has no done evaluation to validate")
            made, created = self._insert_validation(validation.validation_spec(run, sources, top, n))
        elif made["status"] in CLOSING_RUN_STATUSES:
            raise Conflict("validation_closed", f"validation run {made['id']!r} of run {run_id!r} (top {top}, {n} trials) "
                                                f"was {made['status']}; ask for another top or number of trials")
        sources = self.get_evaluations(made["algorithm"]["options"]["evaluations"], with_metrics=False)
        batch = validation.held_out_batch(made, [ev["params"] for ev in sources])
        self.add_evaluations(made["id"], generation=0, params=batch, batch_key=HELD_OUT)
        return self.get_run(made["id"]), created

    def validations(self, run_id: str) -> list[dict[str, Any]]:
        """The validations of a run, oldest first, each summarised (``validation.summary``:
        its vectors' held-out trials and scores). Raises ``NotFound``."""
        out = []
        for made in self._validation_runs(run_id):
            evaluations, cursor = self.list_evaluations(made["id"], limit=1000, with_metrics=False)
            while cursor is not None:
                page, cursor = self.list_evaluations(made["id"], limit=1000, cursor=cursor, with_metrics=False)
                evaluations += page
            out.append(validation.summary(made, evaluations))
        return out

    @abstractmethod
    def _insert_validation(self, spec: dict[str, Any]) -> tuple[dict[str, Any], bool]:
        """Insert the validation run of ``spec`` unless one with its ``validation_key``
        exists (atomically: of two concurrent inserts one wins, the other gets its run).
        Returns ``(run, created)``."""

    @abstractmethod
    def _find_validation(self, key: str) -> dict[str, Any] | None:
        """The validation run with ``validation_key`` `key`, or None."""

    @abstractmethod
    def _validation_runs(self, run_id: str) -> list[dict[str, Any]]:
        """The validation runs of `run_id`, oldest first. Raises ``NotFound``."""

    # ----------------------------------------------------------- evaluations
    def add_evaluations(
        self,
        run_id: str,
        *,
        generation: int,
        params: Sequence[Sequence[float]],
        batch_key: str | None = None,
    ) -> tuple[list[str], bool]:
        """Create one evaluation per vector, with one pending job per trial. A new batch
        updates the run (``updated_at``; a re-post creates nothing and changes nothing).

        Returns:
            ``(ids, created)``. When ``batch_key`` was seen before for this run, returns
            the ids of that batch and ``created=False`` and creates nothing.
        Raises:
            ``NotFound``; ``Conflict`` (``run_closed``) for a closed run, or
            (``batch_key_conflict``) when the key was used with different vectors;
            ``InvalidArgument`` for a vector of the wrong dimension (``rules.check_batch``).
        """
        return self._add_evaluations(Batch(run_id, generation, params, batch_key, params_hash(params)))

    @abstractmethod
    def _add_evaluations(self, batch: Batch) -> tuple[list[str], bool]:
        """``add_evaluations`` of one ``Batch``."""

    @abstractmethod
    def get_evaluation(self, evaluation_id: str) -> dict[str, Any]:
        """Returns the Evaluation with its trials. Raises ``NotFound``."""

    @abstractmethod
    def get_evaluations(self, ids: Sequence[str], *, with_metrics: bool = True) -> list[dict[str, Any]]:
        """The Evaluations of ``ids``, in that order. ``with_metrics=False`` leaves the
        ``metrics`` key out of every trial, and the query does not read them. Raises
        ``NotFound`` for any unknown id."""

    @abstractmethod
    def evaluation_statuses(self, ids: Sequence[str]) -> dict[str, str]:
        """Status of each id (cheap: no trials). Raises ``NotFound`` for any unknown id."""

    def list_evaluations(
        self,
        run_id: str,
        *,
        generation: int | None = None,
        status: str | None = None,
        sort: str = "index",
        limit: int = 100,
        cursor: str | None = None,
        with_metrics: bool = True,
    ) -> Page:
        """A page of a run's evaluations. ``sort`` is ``index``, ``fitness`` or
        ``-fitness``; evaluations without fitness come last, by index. ``with_metrics`` as
        in ``get_evaluations``. Raises ``NotFound``, ``InvalidArgument``."""
        listing = EvalListing.of(run_id, generation=generation, status=status, sort=sort, limit=limit, cursor=cursor)
        records, more = self._list_evaluations(listing, with_metrics)
        return records, listing.next_cursor(records, more)

    @abstractmethod
    def _list_evaluations(self, listing: EvalListing, with_metrics: bool) -> tuple[list[dict[str, Any]], bool]:
        """The Evaluations of ``listing`` (each of its phases one query) and whether more
        follow. Raises ``NotFound`` for an unknown run."""

    @abstractmethod
    def best_evaluation(self, run_id: str) -> dict[str, Any] | None:
        """The run's best done Evaluation (ties: lowest index), or None. Raises ``NotFound``."""

    @abstractmethod
    def history(self, run_id: str) -> list[dict[str, Any]]:
        """Per generation with done evaluations: ``generation``, ``evaluations`` (done
        count), ``best``, ``mean``, ``median``, ``worst``, ``best_so_far``; computed by the
        database, not by loading every evaluation. Raises ``NotFound``."""

    @abstractmethod
    def iter_evaluations(self, run_id: str, *, chunk: int = 1000) -> Iterator[dict[str, Any]]:
        """Every Evaluation of a run by index, fetched ``chunk`` at a time (for export).
        Raises ``NotFound`` (before the first item)."""

    @abstractmethod
    def insert_finished_evaluations(self, run_id: str, rows: Iterable[tuple[int, Sequence[float], float]]) -> int:
        """Bulk-insert done evaluations ``(generation, params, fitness)`` whose trials all
        scored ``fitness``, bypassing jobs (benchmarks, fixtures, imports). Updates the
        run's best and ``updated_at``. Returns the number inserted."""

    # ------------------------------------------------------------------ jobs
    def claim(
        self,
        worker_id: str,
        *,
        max_jobs: int = 1,
        run_id: str | None = None,
        host: str | None = None,
        pool: str = DEFAULT_POOL,
        plugins: Iterable[str] | None = None,
    ) -> list[dict[str, Any]]:
        """Atomically lease up to ``max_jobs`` pending jobs, oldest first (of one run when
        ``run_id`` is given), reclaiming expired leases first. Of jobs posted at the same
        instant the order is the backend's: SQLite takes them in the order of the posts,
        MongoDB by (index in the run, trial), so two runs' batches posted at one instant
        interleave there. Records the worker as seen.
        With ``plugins`` (the ``"kind:name"`` plugins the worker can run), only jobs of runs
        whose ``requires`` are all among them. Returns Jobs (possibly none); never waits."""
        now = self.clock()
        can = None if plugins is None else frozenset(plugins)
        jobs = self._claim(Claim(worker_id, max_jobs, run_id, host, pool, now, now + self.lease_s, can))
        for job in jobs:
            log.info(
                "claim job=%s run=%s evaluation=%s worker=%s attempt=%d",
                job["job_id"], job["run_id"], job["evaluation_id"], worker_id, job["attempt"],
            )  # fmt: skip
        return jobs

    @abstractmethod
    def _claim(self, claim: Claim) -> list[dict[str, Any]]:
        """``claim`` of one ``Claim``: the Jobs leased until ``claim.lease``."""

    def has_claimable(
        self, *, run_id: str | None = None, pool: str = DEFAULT_POOL, plugins: Iterable[str] | None = None
    ) -> bool:
        """Cheap read-only hint for long polls: might a ``claim`` get something now (a
        pending job, or an expired lease)? May say True wrongly, never False wrongly
        except for races a later re-check resolves. The default always says True."""
        return True

    @abstractmethod
    def heartbeat(self, job_id: str, worker_id: str) -> str:
        """Extend the lease. Returns the new ``lease_expires_at``. Raises ``NotFound``,
        ``LeaseLost``."""

    @abstractmethod
    def post_result(self, job_id: str, worker_id: str, outcome: TrialOutcome) -> bool:
        """Record a trial's outcome (``rules.on_result``): a fitness finishes the trial; an
        error puts it back to pending until ``max_attempts`` is reached, then fails the
        trial and its evaluation.

        Returns:
            True when recorded; False when the job was already finished (nothing changes).
        Raises:
            ``NotFound``; ``LeaseLost`` when another worker holds it or it is pending.
        """

    def post_results(self, worker_id: str, results: Sequence[tuple[str, TrialOutcome]]) -> list[dict[str, Any]]:
        """Several results of one worker, as ``(job_id, outcome)``. Never raises
        ``NotFound``/``LeaseLost``: each item's outcome is reported as
        ``{"job_id", "accepted", "error": None | {"code", "message"}}``. Backends may apply
        the batch in one transaction; the default posts one by one."""
        outcomes = []
        for job_id, outcome in results:
            try:
                outcomes.append(result_outcome(job_id, self.post_result(job_id, worker_id, outcome)))
            except (NotFound, LeaseLost) as exc:
                outcomes.append(result_outcome(job_id, False, exc))
        return outcomes

    @abstractmethod
    def list_workers(self) -> list[dict[str, Any]]:
        """Every worker seen: ``worker_id``, ``host``, ``last_seen``, ``jobs_done``,
        ``jobs_failed``, ``current_job``, ``running_jobs``, ``alive``
        (``rules.worker_alive``)."""

    @abstractmethod
    def worker_exited(self, worker_id: str) -> dict[str, Any]:
        """Record that the worker stops (it said so: a clean exit), so it is no longer
        listed as alive; it counts as alive again once it claims or heartbeats. Returns
        its record (``list_workers``' shape). Raises ``NotFound`` for a worker never seen."""

    # ------------------------------------------------------------- artifacts
    @abstractmethod
    def put_artifact(self, run_id: str, name: str, content_type: str, data: bytes) -> dict[str, Any]:
        """Store (or replace) a run's artifact. Returns its metadata (``name``,
        ``content_type``, ``size``, ``created_at``). Raises ``NotFound``."""

    @abstractmethod
    def get_artifact(self, run_id: str, name: str) -> tuple[dict[str, Any], bytes]:
        """Returns ``(metadata, bytes)``. Raises ``NotFound``."""

    @abstractmethod
    def list_artifacts(self, run_id: str) -> list[dict[str, Any]]:
        """Metadata of a run's artifacts, by name. Raises ``NotFound``."""

    # --------------------------------------------------------------- service
    @abstractmethod
    def ping(self) -> None:
        """Raises ``StoreUnavailable`` when the database cannot be reached."""

    def close(self) -> None:  # noqa: B027 - optional hook, most backends need nothing
        """Release connections (the object must not be used afterwards)."""

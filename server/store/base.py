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
  nothing. A result or heartbeat from a worker that does not hold the job's lease, or does
  not present the lease's secret (``lease_token``, new with every claim), raises
  ``LeaseLost`` and changes nothing.
* **Bounded leases.** A claim leases no more than what is left under the caps on live
  leases per worker and per client address (``rules.claim_allowance``); heartbeats never
  move a lease past ``max_lease_s`` after its claim (``rules.lease_end``).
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

import json
import logging
import math
import secrets
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from modgait.protocol.status import CLOSING_RUN_STATUSES, EvalStatus
from modgait.protocol.wire import HELD_OUT, TrialOutcome

from . import rules, validation
from .errors import Conflict, InvalidArgument, InvalidResult, LeaseLost, NotFound
from .ids import DEFAULT_POOL, params_hash
from .legacy import is_legacy_pool
from .listing import EvalListing
from .records import result_outcome

Page = tuple[list[dict[str, Any]], str | None]

# the metrics one page of evaluations may carry (each trial's up to MAX_METRICS_BYTES)
MAX_PAGE_METRICS_BYTES = 8 * 1024 * 1024

DEFAULT_MAX_RUN_ARTIFACT_BYTES = 500 * 1024 * 1024  # 25 artifacts of the 20 MB maximum
DEFAULT_MAX_RUN_ARTIFACTS = 1000
DEFAULT_WORKER_RETENTION_S = 7 * 86400.0  # a worker unseen this long (holding nothing) is forgotten
PRUNE_EVERY_S = 60.0  # how often (per process) claims prune the worker registry
DEFAULT_MAX_LEASE_S = 3600.0  # an hour: far longer than any trial modgait ships
DEFAULT_MAX_LEASED_PER_WORKER = 100  # one claim's worth (MAX_JOBS_PER_CLAIM)
# a host of many workers (each prefetching up to 64 jobs) fits; one client under many worker
# ids cannot take a whole queue. Behind a proxy every worker has the proxy's address: raise it.
DEFAULT_MAX_LEASED_PER_ADDRESS = 512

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
    prune_below: float | None = None  # the batch's pruning threshold (``rules.settle``)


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
    # the client's network address (None: not known, no per-address cap)
    address: str | None = None


def new_lease_token() -> str:
    """The secret of one lease: 32 random bytes, URL-safe (like an SQS receipt handle)."""
    return secrets.token_urlsafe(32)


def worker_position(cursor: str) -> tuple[float, str]:
    """The ``(last_seen, worker_id)`` a workers cursor names: every string of its pattern is
    a position (a number beyond a double's range is before or after everything), as for the
    other cursors. Raises ``InvalidArgument`` for another shape."""
    seen, sep, worker_id = cursor.partition("~")
    try:
        last_seen = float(seen)
    except ValueError:
        last_seen = float("nan")
    if not sep or not worker_id or math.isnan(last_seen):
        raise InvalidArgument("cursor is not a workers cursor")
    return last_seen, worker_id


class Store(ABC):
    """Abstract store. Construct backends through ``server.store.open_store(url)``.

    Args:
        lease_s: seconds a claim holds a job before it may be handed to another worker.
        max_attempts: claims of one trial (expiries and error results) before it fails.
        max_lease_s: the longest a lease may last, heartbeats included, without a result.
        max_leased_per_worker: live leases one worker id may hold at once.
        max_leased_per_address: live leases the workers of one client address may hold.
        max_run_artifact_bytes, max_run_artifacts: one run's artifacts, in bytes and count.
        worker_retention_s: how long a worker unseen (and holding no job) stays registered.
        clock: returns the current time in epoch seconds (tests pass a fake one).
    """

    url: str = ""

    def __init__(
        self,
        *,
        lease_s: float = 60.0,
        max_attempts: int = 3,
        max_lease_s: float = DEFAULT_MAX_LEASE_S,
        max_leased_per_worker: int = DEFAULT_MAX_LEASED_PER_WORKER,
        max_leased_per_address: int = DEFAULT_MAX_LEASED_PER_ADDRESS,
        max_run_artifact_bytes: int = DEFAULT_MAX_RUN_ARTIFACT_BYTES,
        max_run_artifacts: int = DEFAULT_MAX_RUN_ARTIFACTS,
        worker_retention_s: float = DEFAULT_WORKER_RETENTION_S,
        clock: Callable[[], float] = time.time,
    ) -> None:
        if lease_s <= 0:
            raise ValueError("lease_s must be positive")
        if max_attempts < 1:
            raise ValueError("max_attempts must be at least 1")
        if max_lease_s < lease_s:
            raise ValueError("max_lease_s must be at least lease_s")
        if max_leased_per_worker < 1 or max_leased_per_address < 1:
            raise ValueError("the lease caps must be at least 1")
        self.lease_s = float(lease_s)
        self.max_attempts = int(max_attempts)
        self.max_lease_s = float(max_lease_s)
        self.max_leased_per_worker = int(max_leased_per_worker)
        self.max_leased_per_address = int(max_leased_per_address)
        self.max_run_artifact_bytes = int(max_run_artifact_bytes)
        self.max_run_artifacts = int(max_run_artifacts)
        self.worker_retention_s = float(worker_retention_s)
        self._next_prune = 0.0  # when claims prune the worker registry next (this process)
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
    def list_runs(
        self,
        *,
        status: str | None = None,
        limit: int = 100,
        cursor: str | None = None,
        tag: str | None = None,
        include_archived: bool = True,
    ) -> Page:
        """Runs, newest first; with ``tag``, only runs with that tag; without
        ``include_archived``, no archived run. Returns ``(runs, next_cursor)``;
        ``next_cursor`` is None on the last page. Raises ``InvalidArgument`` for a cursor it
        did not produce or a tag ``protocol.wire.run_tags`` refuses."""

    def label_run(
        self, run_id: str, *, tags: Sequence[str] | None = None, note: str | None = None, archived: bool | None = None
    ) -> dict[str, Any]:
        """Set what is given of a run's tags (replacing them), note (``""`` clears it) and
        archived flag, whatever the run's status; ``updated_at`` stays (they are about the
        run, not its progress). Returns the Run. Raises ``NotFound``; ``InvalidArgument``
        for tags or a note ``protocol.wire.run_tags``/``run_note`` refuse."""
        labels = rules.run_labels(tags, note, archived)
        if not labels:
            return self.get_run(run_id)
        return self._label_run(run_id, labels)

    @abstractmethod
    def _label_run(self, run_id: str, labels: dict[str, Any]) -> dict[str, Any]:
        """``label_run`` of checked ``labels`` (``tags``: a sorted list, ``note``: str,
        ``archived``: bool; only those given)."""

    def delete_run(self, run_id: str) -> list[str]:
        """Remove a closed run for good with its evaluations, trials (jobs), batches,
        artifacts and validation runs (theirs too). Returns the ids of the runs removed,
        the run's first. A crash midway leaves the run listed; deleting it again finishes.
        Raises ``NotFound``; ``Conflict`` (``run_open``, ``rules.check_deletable``) while
        the run or one of its validations is created or running."""
        run = self.get_run(run_id)
        doomed = [run, *self._validation_runs(run_id)]
        for each in doomed:
            rules.check_deletable(run_id, each)
        # the validations first: the run, removed last, stays findable until its parts are gone
        for each in doomed[::-1]:
            self._delete_run(each["id"])
        log.info("run deleted run=%s with %d validation run(s)", run_id, len(doomed) - 1)
        return [each["id"] for each in doomed]

    @abstractmethod
    def _delete_run(self, run_id: str) -> None:
        """Remove one run and everything stored under its id; the run's own record last.
        Idempotent (an unknown id removes nothing)."""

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
    def create_validation(self, run_id: str, *, top: int = 1, trials: int | None = None,
                          problem: dict[str, Any] | None = None, problem_patch: dict[str, Any] | None = None
                          ) -> tuple[dict[str, Any], bool]:
        """The held-out validation of the closed run's best `top` done evaluations on
        `trials` held-out trials each (default three evaluations' worth): a linked run
        (``server.store.validation``) whose one batch is those vectors, each posted once per
        held-out evaluation. Idempotent: the same (run, top, trials, problem) again returns
        the same validation run and completes its batch if a crash cut its creation short.
        `problem` (None: the run's own) is the run's with `problem_patch` merged in, already
        validated by the caller (same kind and dimension); the patch is kept with it.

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
        made = self._find_validation(validation.validation_key(run_id, top, n, problem))
        created = False
        if made is None:
            sources, _ = self.list_evaluations(run_id, status=EvalStatus.DONE, sort="-fitness", limit=top, with_metrics=False)
            if not sources:
                raise Conflict("nothing_to_validate", f"run {run_id!r} has no done evaluation to validate")
            made, created = self._insert_validation(validation.validation_spec(run, sources, top, n, problem,
                                                                               problem_patch))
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
        prune_below: float | None = None,
    ) -> tuple[list[str], bool]:
        """Create one evaluation per vector, with one pending job per trial. A new batch
        updates the run (``updated_at``; a re-post creates nothing and changes nothing).
        With ``prune_below`` an evaluation is pruned once a trial scores below it
        (``rules.settle``), and the batch's jobs are handed out trial by trial
        (``rules.claim_order``: trial 0 of every evaluation before any trial 1), so that the
        later trials are still queued when the first results arrive and those of a pruned
        evaluation are cancelled unrun.

        Returns:
            ``(ids, created)``. When ``batch_key`` was seen before for this run, returns
            the ids of that batch and ``created=False`` and creates nothing.
        Raises:
            ``NotFound``; ``Conflict`` (``run_closed``) for a closed run, or
            (``batch_key_conflict``) when the key was used with different vectors;
            ``InvalidArgument`` for a vector of the wrong dimension, or ``prune_below`` for a
            run whose aggregate is not min (``rules.check_batch``).
        """
        return self._add_evaluations(Batch(run_id, generation, params, batch_key, params_hash(params), prune_below))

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
        in ``get_evaluations``; a page with metrics ends early (with a ``next_cursor``)
        once they weigh ``MAX_PAGE_METRICS_BYTES``, and at least one evaluation is on it.
        Raises ``NotFound``, ``InvalidArgument``."""
        listing = EvalListing.of(run_id, generation=generation, status=status, sort=sort, limit=limit, cursor=cursor)
        bare, more = self._list_evaluations(listing, False)
        if not with_metrics:
            return bare, listing.next_cursor(bare, more)
        records = self.get_evaluations_within_budget([ev["id"] for ev in bare])
        cut = len(records) < len(bare)
        # the cursor of the page as it was listed: an evaluation that finished since has
        # another fitness, and a cursor made from that could skip or repeat evaluations
        return records, listing.next_cursor(bare[: len(records)], more or cut)

    def get_evaluations_within_budget(self, ids: Sequence[str]) -> list[dict[str, Any]]:
        """The first of the Evaluations of ``ids``, with their metrics, that fit
        ``MAX_PAGE_METRICS_BYTES`` of metrics (at least one), read a few at a time. Metrics
        are what can make an answer huge (up to 64 KB per trial): reading them only up to
        the budget keeps the work proportional to what the answer may hold. Raises
        ``NotFound`` for an unknown id among those read."""
        records: list[dict[str, Any]] = []
        spent, chunk = 0, 16
        while len(records) < len(ids):
            for ev in self.get_evaluations(ids[len(records) : len(records) + chunk], with_metrics=True):
                size = sum(len(json.dumps(trial["metrics"])) for trial in ev["trials"] if trial["metrics"] is not None)
                if records and spent + size > MAX_PAGE_METRICS_BYTES:
                    return records
                records.append(ev)
                spent += size
            per_evaluation = max(1, spent // len(records))
            chunk = max(1, min(200, (MAX_PAGE_METRICS_BYTES - spent) // per_evaluation))
        return records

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
        address: str | None = None,
    ) -> list[dict[str, Any]]:
        """Atomically lease up to ``max_jobs`` pending jobs (fewer when the worker, or the
        client ``address`` when given, holds leases near its cap), oldest first (of one run when
        ``run_id`` is given), reclaiming expired leases first; of one batch in
        ``rules.claim_order``. Of jobs posted at the same instant the order is the backend's:
        SQLite takes them in the order of the posts, MongoDB by (index in the run, trial), so
        two runs' batches posted at one instant interleave there. Records the worker as seen.
        With ``plugins`` (the ``"kind:name"`` plugins the worker can run), only jobs of runs
        whose ``requires`` are all among them. Each Job carries its lease's secret,
        ``lease_token``, which its heartbeats and result must present. Returns Jobs
        (possibly none); never waits."""
        now = self.clock()
        if now >= self._next_prune:
            # throttled per process: a registry flooded with made-up worker ids shrinks
            # back without every claim paying for it
            self._next_prune = now + PRUNE_EVERY_S
            self.prune_workers(now - self.worker_retention_s)
        can = None if plugins is None else frozenset(plugins)
        jobs = self._claim(Claim(worker_id, max_jobs, run_id, host, pool, now, now + self.lease_s, can, address))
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

    def _allowance(self, claim: Claim, held_by_worker: int, held_by_address: int | None) -> int:
        """``rules.claim_allowance`` of a claim, given the live leases its worker and its
        address hold (None: the claim has no address). The legacy API's workers all claim
        under one id, so in legacy pools only the cap per address applies."""
        return rules.claim_allowance(
            claim.max_jobs, held_by_worker=held_by_worker, held_by_address=held_by_address,
            max_per_worker=None if is_legacy_pool(claim.pool) else self.max_leased_per_worker,
            max_per_address=self.max_leased_per_address,
        )

    @abstractmethod
    def heartbeat(self, job_id: str, worker_id: str, lease_token: str) -> str:
        """Extend the lease (``rules.lease_end``: never beyond ``max_lease_s`` after the
        claim). Returns the new ``lease_expires_at``. Raises ``NotFound``; ``LeaseLost``
        (``rules.check_lease``) also once the lease's lifetime is over."""

    @abstractmethod
    def post_result(self, job_id: str, worker_id: str, lease_token: str, outcome: TrialOutcome) -> bool:
        """Record a trial's outcome (``rules.on_result``): a fitness finishes the trial; an
        error puts it back to pending until ``max_attempts`` is reached, then fails the
        trial and its evaluation.

        Returns:
            True when recorded; False when the job was already finished (nothing changes).
        Raises:
            ``NotFound``; ``LeaseLost`` when another worker holds it, it is pending, or
            ``lease_token`` is not its lease's secret; ``InvalidResult`` when a fitness
            comes with ``fitnesses`` that do not fit the run (``rules.check_fitnesses``):
            nothing changes and the lease stays the poster's.
        """

    def post_results(self, worker_id: str, results: Sequence[tuple[str, str, TrialOutcome]]) -> list[dict[str, Any]]:
        """Several results of one worker, as ``(job_id, lease_token, outcome)``. Never raises
        ``NotFound``/``LeaseLost``/``InvalidResult``: each item's outcome is reported as
        ``{"job_id", "accepted", "error": None | {"code", "message"}}`` (an invalid item
        changes nothing and keeps its lease; the others are applied). Backends may apply
        the batch in one transaction; the default posts one by one."""
        outcomes = []
        for job_id, lease_token, outcome in results:
            try:
                outcomes.append(result_outcome(job_id, self.post_result(job_id, worker_id, lease_token, outcome)))
            except (NotFound, LeaseLost, InvalidResult) as exc:
                outcomes.append(result_outcome(job_id, False, exc))
        return outcomes

    def list_workers(self) -> list[dict[str, Any]]:
        """Every registered worker, newest activity first (then by id): ``worker_id``,
        ``host``, ``last_seen``, ``jobs_done``, ``jobs_failed``, ``current_job``,
        ``running_jobs``, ``alive`` (``rules.worker_alive``)."""
        return [record for _, record in self._worker_rows(None, None)]

    def workers_page(self, *, limit: int, cursor: str | None = None) -> Page:
        """A page of ``list_workers`` and the cursor of the next (None on the last page):
        ``<last_seen>~<worker_id>`` of the page's last worker. Raises ``InvalidArgument``
        for a cursor of another shape."""
        rows = self._worker_rows(limit + 1, worker_position(cursor) if cursor else None)
        if len(rows) <= limit:
            return [record for _, record in rows], None
        last_seen, last = rows[limit - 1]
        return [record for _, record in rows[:limit]], f"{last_seen!r}~{last['worker_id']}"

    @abstractmethod
    def _worker_rows(self, limit: int | None, after: tuple[float, str] | None) -> list[tuple[float, dict[str, Any]]]:
        """``(last_seen as stored, Worker)`` in ``list_workers`` order: at most ``limit``,
        strictly after the position ``after`` (``(last_seen, worker_id)``)."""

    @abstractmethod
    def prune_workers(self, before: float) -> int:
        """Forget the workers last seen before ``before`` that hold no job. Returns how many."""

    @abstractmethod
    def worker_exited(self, worker_id: str) -> dict[str, Any]:
        """Record that the worker stops (it said so: a clean exit), so it is no longer
        listed as alive; it counts as alive again once it claims or heartbeats. Returns
        its record (``list_workers``' shape). Raises ``NotFound`` for a worker never seen."""

    # ------------------------------------------------------------- artifacts
    @abstractmethod
    def put_artifact(self, run_id: str, name: str, content_type: str, data: bytes) -> dict[str, Any]:
        """Store (or replace) a run's artifact. Returns its metadata (``name``,
        ``content_type``, ``size``, ``created_at``). Raises ``NotFound``; ``Conflict``
        (``artifact_quota``, ``rules.check_artifact_quota``) past the run's quota."""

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

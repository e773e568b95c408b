"""SQLite: claims, leases, results, aggregates and the worker registry.

Every outcome is one ``BEGIN IMMEDIATE`` transaction, so the job's state, its evaluation's
aggregate, the run's best and the worker's counters move together or not at all.
"""

from __future__ import annotations

import json
import logging
import sqlite3
from collections.abc import Sequence
from typing import Any, Literal

from modgait.protocol.status import TERMINAL_RUN_STATUSES, EvalStatus, TrialStatus
from modgait.protocol.wire import TrialOutcome

from .. import rules
from ..base import Claim, new_lease_token
from ..errors import InvalidResult, LeaseLost, NotFound
from ..ids import DEFAULT_POOL
from ..records import host_of, job_record, result_outcome, worker_record
from ..times import iso
from .base import SqliteBase
from .trials import TrialSet

log = logging.getLogger("modgait.store")


_TERMINAL_JSON = json.dumps(sorted(s.value for s in TERMINAL_RUN_STATUSES))


def pending_filter(pool: str, run_id: str | None, plugins: frozenset[str] | None = None) -> tuple[str, list[Any]]:
    """The pending jobs of a pool (of one run when ``run_id`` is given; of runs whose
    ``requires`` are all in ``plugins`` when that is given), in the column order of the
    index that answers it."""
    if run_id is None:
        where, args = f"pool = ? AND status = '{TrialStatus.PENDING}'", [pool]
    else:
        where, args = f"run_id = ? AND status = '{TrialStatus.PENDING}' AND pool = ?", [run_id, pool]
    if plugins is not None:
        where += (
            " AND run_id NOT IN (SELECT runs.id FROM runs, json_each(runs.requires) AS need"
            " WHERE runs.status NOT IN (SELECT value FROM json_each(?))"
            " AND need.value NOT IN (SELECT value FROM json_each(?)))"
        )
        args += [_TERMINAL_JSON, json.dumps(sorted(plugins))]
    return where, args


class SqliteJobs(SqliteBase):
    # ------------------------------------------------------------ claim
    def _claim(self, claim: Claim) -> list[dict[str, Any]]:
        jobs, params, problems = self._db.run(lambda conn: self._claim_in(conn, claim))
        # decoding and shaping happen after the commit: the write lock is held only for SQL
        return [
            job_record(job, json.loads(params[job["evaluation_id"]]), json.loads(problems[job["run_id"]])) for job in jobs
        ]

    def _claim_in(self, conn: sqlite3.Connection, claim: Claim) -> tuple[list[dict[str, Any]], dict[str, str], dict[str, str]]:
        """The claim's statements (inside a write transaction): the jobs leased, their
        evaluations' params and their runs' problems, as stored."""
        now, lease, worker_id = claim.now, claim.lease, claim.worker_id
        self._sweep_expired(conn, now)
        held_by_worker, held_by_address = conn.execute(
            "SELECT COUNT(*) FILTER (WHERE worker_id = ?), COUNT(*) FILTER (WHERE client_addr = ?)"
            f" FROM jobs WHERE status = '{TrialStatus.RUNNING}'",
            (worker_id, claim.address),
        ).fetchone()
        allowed = self._allowance(claim, held_by_worker, None if claim.address is None else held_by_address)
        where, args = pending_filter(claim.pool, claim.run_id, claim.plugins)
        # the jobs with their evaluations' params in one statement, and each table written
        # in one statement for the whole claim: few rounds through sqlite3 under the lock
        rows = conn.execute(
            "SELECT pick.*, evaluations.params, evaluations.prune_below FROM"
            f" (SELECT id, run_id, evaluation_id, trial, seed, attempt, seq FROM jobs WHERE {where} ORDER BY seq LIMIT ?)"
            " AS pick JOIN evaluations ON evaluations.id = pick.evaluation_id ORDER BY pick.seq",
            [*args, allowed],
        ).fetchall()
        # a secret per job it may lease, drawn up front as MongoDB does (one draw per place)
        tokens = [new_lease_token() for _ in range(allowed)]
        jobs = [{**row, "status": TrialStatus.RUNNING.value, "worker_id": worker_id, "attempt": row["attempt"] + 1,
                 "lease_expires_at": lease, "lease_token": token} for row, token in zip(map(dict, rows), tokens, strict=False)]  # fmt: skip
        params = {job["evaluation_id"]: job.pop("params") for job in jobs}
        if jobs:
            # each job its own secret, still one statement: the tokens as one JSON object by job id
            conn.execute(
                f"UPDATE jobs SET status = '{TrialStatus.RUNNING}', worker_id = ?, attempt = attempt + 1, lease_expires_at = ?,"
                " started_at = ?, client_addr = ?, lease_token = json_extract(?, '$.\"' || id || '\"')"
                " WHERE id IN (SELECT value FROM json_each(?))",
                (worker_id, lease, now, claim.address, json.dumps({job["id"]: job["lease_token"] for job in jobs}),
                 json.dumps([job["id"] for job in jobs])),
            )
            conn.execute(
                f"UPDATE evaluations SET status = '{EvalStatus.RUNNING}', updated_at = ?"
                f" WHERE id IN (SELECT value FROM json_each(?)) AND status = '{EvalStatus.PENDING}'",
                (now, json.dumps(sorted(params))),
            )
        self._touch_worker(conn, worker_id, now, host=claim.host, plugins=claim.plugins)
        problems = {run: self._run_constant(conn, run, "problem") for run in {job["run_id"] for job in jobs}}
        return jobs, params, problems

    def has_claimable(self, *, run_id: str | None = None, pool: str = DEFAULT_POOL, plugins: Any = None) -> bool:
        conn = self._db.conn()
        where, args = pending_filter(pool, run_id, None if plugins is None else frozenset(plugins))
        pending = conn.execute(f"SELECT 1 FROM jobs WHERE {where} LIMIT 1", args).fetchone()
        expired = conn.execute(
            f"SELECT 1 FROM jobs WHERE status = '{TrialStatus.RUNNING}' AND lease_expires_at < ? LIMIT 1", (self.clock(),)
        ).fetchone()
        return pending is not None or expired is not None

    def _run_constant(self, conn: sqlite3.Connection, run_id: str, column: Literal["problem", "aggregate"]) -> str:
        """A run's problem or aggregate: they never change, so they are read once per
        process instead of for every job."""
        value = self._constants.get((run_id, column))
        if value is None:
            value = conn.execute(f"SELECT {column} FROM runs WHERE id = ?", (run_id,)).fetchone()[column]
            self._constants[(run_id, column)] = value
        return value

    def _run_objectives(self, conn: sqlite3.Connection, run_id: str) -> tuple[str, ...]:
        """A run's objectives (``rules.objective_names``), from its problem read once per
        process: no statement per result."""
        names = self._objectives.get(run_id)
        if names is None:
            names = self._objectives[run_id] = rules.objective_names(self._run_constant(conn, run_id, "problem"))
        return names

    def _sweep_expired(self, conn: sqlite3.Connection, now: float) -> None:
        """Lazily reclaim expired leases (``rules.on_lease_expiry``)."""
        expired = conn.execute(
            "SELECT id, run_id, evaluation_id, attempt, worker_id FROM jobs"
            f" WHERE status = '{TrialStatus.RUNNING}' AND lease_expires_at < ? LIMIT 1000",
            (now,),
        ).fetchall()
        if not expired:
            return
        trials = self._trial_set(conn, now, [job["id"] for job in expired])
        for job in expired:
            change = rules.on_lease_expiry(job["attempt"], max_attempts=self.max_attempts, now=now)
            trials.change(job["id"], change)
            if change.final:
                log.warning(
                    "trial failed job=%s run=%s evaluation=%s worker=%s reason=lease expired (attempt %d)",
                    job["id"], job["run_id"], job["evaluation_id"], job["worker_id"], job["attempt"],
                )
            else:
                log.info(
                    "lease expired job=%s run=%s evaluation=%s worker=%s attempt=%d",
                    job["id"], job["run_id"], job["evaluation_id"], job["worker_id"], job["attempt"],
                )

        trials.write()

    def _trial_set(self, conn: sqlite3.Connection, now: float, job_ids: Sequence[str]) -> TrialSet:
        """The trials of the evaluations of ``job_ids``, to change by the rules and write."""
        return TrialSet(
            conn, now, job_ids,
            aggregate_of=lambda run_id: self._run_constant(conn, run_id, "aggregate"),
            best_of=lambda run_id: self._current_best(conn, run_id),
        )  # fmt: skip

    # -------------------------------------------------------- heartbeat
    def heartbeat(self, job_id: str, worker_id: str, lease_token: str) -> str:
        now = self.clock()

        def extend(conn: sqlite3.Connection) -> float:
            row = conn.execute("SELECT status, worker_id, lease_token, started_at FROM jobs WHERE id = ?", (job_id,)).fetchone()
            if row is None:
                raise NotFound("job", job_id)
            rules.check_lease(job_id, status=row["status"], holder=row["worker_id"], held_token=row["lease_token"],
                              worker_id=worker_id, token=lease_token)  # fmt: skip
            lease = rules.lease_end(now=now, started_at=row["started_at"], lease_s=self.lease_s, max_lease_s=self.max_lease_s)
            if lease <= now:
                raise LeaseLost(job_id)  # its lifetime is over: the next claim takes it back
            conn.execute("UPDATE jobs SET lease_expires_at = ? WHERE id = ?", (lease, job_id))
            self._touch_worker(conn, worker_id, now)
            return lease

        return iso(self._db.run(extend))

    # ----------------------------------------------------------- result
    def post_result(self, job_id: str, worker_id: str, lease_token: str, outcome: TrialOutcome) -> bool:
        now = self.clock()

        def record(conn: sqlite3.Connection) -> bool:
            (change,) = self._apply_results(conn, now, worker_id, [(job_id, lease_token, outcome)])
            if isinstance(change, Exception):
                raise change
            if change is not None:
                self._touch_worker(conn, worker_id, now, **change.tally)
            return change is not None

        return self._db.run(record)

    def post_results(self, worker_id: str, results: Sequence[tuple[str, str, TrialOutcome]]) -> list[dict[str, Any]]:
        # one transaction for the whole batch: one lock hand-over and one commit
        now = self.clock()

        def record(conn: sqlite3.Connection) -> list[dict[str, Any]]:
            outcomes = []
            tally = {"done": 0, "failed": 0}
            for (job_id, _, _), change in zip(results, self._apply_results(conn, now, worker_id, results), strict=True):
                if isinstance(change, Exception):
                    outcomes.append(result_outcome(job_id, False, change))
                    continue
                if change is not None:
                    tally = {key: n + change.tally[key] for key, n in tally.items()}
                outcomes.append(result_outcome(job_id, change is not None))
            if tally["done"] or tally["failed"]:  # one upsert for the batch, not one per result
                self._touch_worker(conn, worker_id, now, done=tally["done"], failed=tally["failed"])
            return outcomes

        return self._db.run(record)

    def _apply_results(
        self, conn: sqlite3.Connection, now: float, worker_id: str, results: Sequence[tuple[str, str, TrialOutcome]],
        *, force: bool = False,
    ) -> list[rules.TrialChange | None | NotFound | LeaseLost | InvalidResult]:
        """Apply results in their order (``rules.on_result``) inside the caller's transaction,
        which holds the write lock: the state the rule judged is the state written over
        (``TrialSet``: read in one statement, written back in a few). Returns per result
        the change made, None for a duplicate, or the error it is refused with (a result
        whose fitnesses do not fit its run changes nothing: ``rules.check_fitnesses``); the
        caller counts the changes for the worker."""
        trials = self._trial_set(conn, now, [job_id for job_id, _, _ in results])
        applied: list[rules.TrialChange | None | NotFound | LeaseLost | InvalidResult] = []
        for job_id, lease_token, outcome in results:
            job = trials.jobs.get(job_id)
            if job is None:
                applied.append(NotFound("job", job_id))
                continue
            try:
                change = rules.on_result(
                    job_id, status=job["status"], holder=job["worker_id"], held_token=job["lease_token"],
                    attempt=job["attempt"], worker_id=worker_id, token=lease_token, outcome=outcome,
                    max_attempts=self.max_attempts, now=now, objectives=self._run_objectives(conn, job["run_id"]),
                    force=force,
                )  # fmt: skip
            except InvalidResult as exc:
                log.warning("result refused job=%s run=%s evaluation=%s worker=%s: %s",
                            job_id, job["run_id"], job["evaluation_id"], worker_id, exc)
                applied.append(exc)
                continue
            except LeaseLost as exc:
                applied.append(exc)
                continue
            if change is not None:
                trials.change(job_id, change)
                log.info(
                    "result job=%s run=%s evaluation=%s worker=%s %s",
                    job_id, job["run_id"], job["evaluation_id"], worker_id,
                    f"error={outcome.error!r}" if outcome.error is not None else f"fitness={outcome.fitness}",
                )  # fmt: skip
            applied.append(change)
        trials.write()
        return applied

    # ---------------------------------------------------------- workers
    def _touch_worker(
        self, conn: sqlite3.Connection, worker_id: str, now: float, *, host: str | None = None, done: int = 0, failed: int = 0,
        plugins: frozenset[str] | None = None,
    ) -> None:
        can = None if plugins is None else json.dumps(sorted(plugins))
        conn.execute(
            "INSERT INTO workers (worker_id, host, first_seen, last_seen, jobs_done, jobs_failed, plugins)"
            " VALUES (?, ?, ?, ?, ?, ?, ?)"
            " ON CONFLICT (worker_id) DO UPDATE SET last_seen = excluded.last_seen,"
            " host = COALESCE(?, workers.host), jobs_done = workers.jobs_done + excluded.jobs_done,"
            " jobs_failed = workers.jobs_failed + excluded.jobs_failed, plugins = COALESCE(?, workers.plugins)",
            (worker_id, host or host_of(worker_id), now, now, done, failed, can, host, can),
        )

    def worker_exited(self, worker_id: str) -> dict[str, Any]:
        now = self.clock()

        def mark(conn: sqlite3.Connection) -> None:
            if conn.execute("UPDATE workers SET exited_at = ? WHERE worker_id = ?", (now, worker_id)).rowcount == 0:
                raise NotFound("worker", worker_id)

        self._db.run(mark)
        return next(w for w in self.list_workers() if w["worker_id"] == worker_id)

    def prune_workers(self, before: float) -> int:
        with self._db.write() as conn:
            gone = conn.execute(
                "DELETE FROM workers WHERE last_seen < ?"
                f" AND worker_id NOT IN (SELECT worker_id FROM jobs WHERE status = '{TrialStatus.RUNNING}' AND worker_id IS NOT NULL)",
                (before,),
            ).rowcount
        if gone:
            log.info("workers pruned count=%d (unseen since %s)", gone, iso(before))
        return gone

    def _worker_rows(self, limit: int | None, after: tuple[float, str] | None) -> list[tuple[float, dict[str, Any]]]:
        where, args = "", []
        if after is not None:
            where, args = " WHERE last_seen < ? OR (last_seen = ? AND worker_id > ?)", [after[0], after[0], after[1]]
        with self._db.read() as conn:
            rows = conn.execute(
                f"SELECT * FROM workers{where} ORDER BY last_seen DESC, worker_id LIMIT ?", [*args, -1 if limit is None else limit]
            ).fetchall()
            current = {
                wid: (job, n)
                for wid, job, n in conn.execute(
                    f"SELECT worker_id, MIN(id), COUNT(*) FROM jobs WHERE status = '{TrialStatus.RUNNING}' GROUP BY worker_id"
                )
            }
        now = self.clock()
        return [
            (row["last_seen"], worker_record(dict(row), rules.worker_alive(row["last_seen"], now=now, lease_s=self.lease_s,
                                                                           exited_at=row["exited_at"]),
                                             current.get(row["worker_id"], (None, 0))))
            for row in rows
        ]  # fmt: skip

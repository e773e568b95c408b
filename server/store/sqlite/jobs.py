"""SQLite: claims, leases, results, aggregates and the worker registry.

Every outcome is one ``BEGIN IMMEDIATE`` transaction, so the job's state, its evaluation's
aggregate, the run's best and the worker's counters move together or not at all.
"""

from __future__ import annotations

import json
import logging
import sqlite3
from collections.abc import Sequence
from typing import Any

from ..common import DEFAULT_POOL, FINAL_EVAL_STATUSES, FINAL_JOB_STATUSES, aggregate, iso
from ..errors import LeaseLost, NotFound
from ..records import host_of, job_record, result_outcome, worker_record
from .connection import Database

log = logging.getLogger("modgait.store")


class JobsMixin:
    _db: Database
    clock: Any
    lease_s: float
    max_attempts: int
    _problems: dict[str, str]
    _aggregates: dict[str, str]

    # ------------------------------------------------------------ claim
    def claim(
        self,
        worker_id: str,
        *,
        max_jobs: int = 1,
        run_id: str | None = None,
        host: str | None = None,
        pool: str = DEFAULT_POOL,
    ) -> list[dict[str, Any]]:
        now = self.clock()
        lease = now + self.lease_s
        with self._db.write() as conn:
            self._sweep_expired(conn, now)
            if run_id is not None:
                rows = conn.execute(
                    "SELECT * FROM jobs WHERE run_id = ? AND status = 'pending' AND pool = ? ORDER BY seq LIMIT ?",
                    (run_id, pool, max_jobs),
                ).fetchall()
            else:
                rows = conn.execute(
                    "SELECT * FROM jobs WHERE pool = ? AND status = 'pending' ORDER BY seq LIMIT ?",
                    (pool, max_jobs),
                ).fetchall()
            jobs = []
            for row in rows:
                job = dict(row)
                job.update(status="running", worker_id=worker_id, attempt=job["attempt"] + 1, lease_expires_at=lease)
                jobs.append(job)
            if jobs:
                conn.executemany(
                    "UPDATE jobs SET status = 'running', worker_id = ?, attempt = ?, lease_expires_at = ?, started_at = ?"
                    " WHERE id = ?",
                    [(worker_id, job["attempt"], lease, now, job["id"]) for job in jobs],
                )
                eval_ids = sorted({job["evaluation_id"] for job in jobs})
                marks = ",".join("?" * len(eval_ids))
                conn.execute(
                    f"UPDATE evaluations SET status = 'running', updated_at = ? WHERE id IN ({marks}) AND status = 'pending'",
                    [now, *eval_ids],
                )
                params = dict(conn.execute(f"SELECT id, params FROM evaluations WHERE id IN ({marks})", eval_ids).fetchall())
            self._touch_worker(conn, worker_id, now, host=host)
            problems = {run: self._problem_text(conn, run) for run in {job["run_id"] for job in jobs}}
        # decoding and shaping happen after the commit: the write lock is held only for SQL
        records = [
            job_record(job, json.loads(params[job["evaluation_id"]]), json.loads(problems[job["run_id"]])) for job in jobs
        ]
        for job in jobs:
            log.info(
                "claim job=%s run=%s evaluation=%s worker=%s attempt=%d",
                job["id"], job["run_id"], job["evaluation_id"], worker_id, job["attempt"],
            )
        return records

    def has_claimable(self, *, run_id: str | None = None, pool: str = DEFAULT_POOL) -> bool:
        conn = self._db.conn()
        if run_id is not None:
            pending = conn.execute(
                "SELECT 1 FROM jobs WHERE run_id = ? AND status = 'pending' AND pool = ? LIMIT 1", (run_id, pool)
            ).fetchone()
        else:
            pending = conn.execute("SELECT 1 FROM jobs WHERE pool = ? AND status = 'pending' LIMIT 1", (pool,)).fetchone()
        expired = conn.execute(
            "SELECT 1 FROM jobs WHERE status = 'running' AND lease_expires_at < ? LIMIT 1", (self.clock(),)
        ).fetchone()
        return pending is not None or expired is not None

    def _problem_text(self, conn: sqlite3.Connection, run_id: str) -> str:
        # a run's problem never changes: cache its text instead of re-reading it for every job
        text = self._problems.get(run_id)
        if text is None:
            text = conn.execute("SELECT problem FROM runs WHERE id = ?", (run_id,)).fetchone()["problem"]
            self._problems[run_id] = text
        return text

    def _aggregate_of(self, conn: sqlite3.Connection, run_id: str) -> str:
        # immutable too: one query less for every finished evaluation
        name = self._aggregates.get(run_id)
        if name is None:
            name = conn.execute("SELECT aggregate FROM runs WHERE id = ?", (run_id,)).fetchone()["aggregate"]
            self._aggregates[run_id] = name
        return name

    def _sweep_expired(self, conn: sqlite3.Connection, now: float) -> None:
        """Lazily reclaim expired leases: back to pending, or failed after max_attempts."""
        expired = conn.execute(
            "SELECT id, run_id, evaluation_id, attempt, worker_id FROM jobs"
            " WHERE status = 'running' AND lease_expires_at < ? LIMIT 1000",
            (now,),
        ).fetchall()
        for job in expired:
            if job["attempt"] >= self.max_attempts:
                conn.execute(
                    "UPDATE jobs SET status = 'failed', error = ?, finished_at = ? WHERE id = ?",
                    (f"lease expired {job['attempt']} times", now, job["id"]),
                )
                log.warning(
                    "trial failed job=%s run=%s evaluation=%s worker=%s reason=lease expired (attempt %d)",
                    job["id"], job["run_id"], job["evaluation_id"], job["worker_id"], job["attempt"],
                )
                self._settle(conn, job["evaluation_id"], now)
            else:
                conn.execute(
                    "UPDATE jobs SET status = 'pending', worker_id = NULL, lease_expires_at = NULL WHERE id = ?",
                    (job["id"],),
                )
                log.info(
                    "lease expired job=%s run=%s evaluation=%s worker=%s attempt=%d",
                    job["id"], job["run_id"], job["evaluation_id"], job["worker_id"], job["attempt"],
                )

    # -------------------------------------------------------- heartbeat
    def heartbeat(self, job_id: str, worker_id: str) -> str:
        now = self.clock()
        lease = now + self.lease_s
        with self._db.write() as conn:
            row = conn.execute("SELECT status, worker_id FROM jobs WHERE id = ?", (job_id,)).fetchone()
            if row is None:
                raise NotFound("job", job_id)
            if row["status"] != "running" or row["worker_id"] != worker_id:
                raise LeaseLost(job_id)
            conn.execute("UPDATE jobs SET lease_expires_at = ? WHERE id = ?", (lease, job_id))
            self._touch_worker(conn, worker_id, now)
        return iso(lease)  # type: ignore[return-value]

    # ----------------------------------------------------------- result
    def post_result(
        self,
        job_id: str,
        worker_id: str,
        *,
        fitness: float | None = None,
        metrics: dict[str, Any] | None = None,
        wall_time_s: float | None = None,
        error: str | None = None,
        force: bool = False,
    ) -> bool:
        now = self.clock()
        with self._db.write() as conn:
            return self._apply_result(conn, now, job_id, worker_id, fitness, metrics, wall_time_s, error, force)

    def post_results(self, worker_id: str, items: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
        # one transaction for the whole batch: one lock hand-over and one commit
        now = self.clock()
        outcomes = []
        tally = {"done": 0, "failed": 0}
        with self._db.write() as conn:
            for item in items:
                try:
                    accepted = self._apply_result(
                        conn, now, item["job_id"], worker_id, item.get("fitness"), item.get("metrics"),
                        item.get("wall_time_s"), item.get("error"), False, tally,
                    )  # fmt: skip
                    outcomes.append(result_outcome(item["job_id"], accepted))
                except (NotFound, LeaseLost) as exc:
                    outcomes.append(result_outcome(item["job_id"], False, exc))
            if tally["done"] or tally["failed"]:  # one upsert for the batch, not one per result
                self._touch_worker(conn, worker_id, now, done=tally["done"], failed=tally["failed"])
        return outcomes

    def _apply_result(
        self,
        conn: sqlite3.Connection,
        now: float,
        job_id: str,
        worker_id: str,
        fitness: float | None,
        metrics: dict[str, Any] | None,
        wall_time_s: float | None,
        error: str | None,
        force: bool,
        tally: dict[str, int] | None = None,
    ) -> bool:
        """Apply one result inside the caller's transaction. With ``tally`` the worker's
        counters are added up there for the caller to record once."""
        job = conn.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        if job is None:
            raise NotFound("job", job_id)
        if job["status"] in FINAL_JOB_STATUSES:
            return False
        if not force and (job["status"] != "running" or job["worker_id"] != worker_id):
            raise LeaseLost(job_id)
        if error is not None:
            final = job["attempt"] >= self.max_attempts
            if final:
                conn.execute(
                    "UPDATE jobs SET status = 'failed', error = ?, wall_time_s = ?, finished_at = ? WHERE id = ?",
                    (error, wall_time_s, now, job_id),
                )
            else:
                conn.execute(
                    "UPDATE jobs SET status = 'pending', worker_id = NULL, lease_expires_at = NULL, error = ? WHERE id = ?",
                    (error, job_id),
                )
            self._count_result(conn, worker_id, now, "failed", tally)
        else:
            final = True
            conn.execute(
                "UPDATE jobs SET status = 'done', worker_id = ?, fitness = ?, metrics = ?, wall_time_s = ?,"
                " error = NULL, finished_at = ? WHERE id = ?",
                (worker_id, fitness, json.dumps(metrics or {}), wall_time_s, now, job_id),
            )
            self._count_result(conn, worker_id, now, "done", tally)
        if final:
            self._settle(conn, job["evaluation_id"], now)
        log.info(
            "result job=%s run=%s evaluation=%s worker=%s %s",
            job_id, job["run_id"], job["evaluation_id"], worker_id,
            f"error={error!r}" if error is not None else f"fitness={fitness}",
        )
        return True

    def _settle(self, conn: sqlite3.Connection, evaluation_id: str, now: float) -> None:
        """Finish an evaluation whose trials are all finished (inside the caller's transaction,
        which holds the write lock: exactly one writer computes the aggregate)."""
        ev = conn.execute("SELECT run_id, status, idx FROM evaluations WHERE id = ?", (evaluation_id,)).fetchone()
        if ev is None or ev["status"] in FINAL_EVAL_STATUSES:
            return
        trials = conn.execute("SELECT status, fitness FROM jobs WHERE evaluation_id = ?", (evaluation_id,)).fetchall()
        if any(t["status"] == "failed" for t in trials):
            conn.execute(
                "UPDATE evaluations SET status = 'failed', updated_at = ?, finished_at = ? WHERE id = ?",
                (now, now, evaluation_id),
            )
            conn.execute(
                "UPDATE jobs SET status = 'cancelled', finished_at = ? WHERE evaluation_id = ? AND status = 'pending'",
                (now, evaluation_id),
            )
            log.warning("evaluation failed evaluation=%s run=%s", evaluation_id, ev["run_id"])
            return
        if not all(t["status"] == "done" for t in trials):
            return
        fitness = aggregate(self._aggregate_of(conn, ev["run_id"]), [t["fitness"] for t in trials])
        conn.execute(
            "UPDATE evaluations SET status = 'done', fitness = ?, updated_at = ?, finished_at = ? WHERE id = ?",
            (fitness, now, now, evaluation_id),
        )
        # a tie goes to the lower index, so the best does not depend on which finished first
        conn.execute(
            "UPDATE runs SET best_eval = ?, best_fitness = ?, updated_at = ?"
            " WHERE id = ? AND (best_fitness IS NULL OR best_fitness < ?"
            " OR (best_fitness = ? AND (SELECT idx FROM evaluations WHERE id = runs.best_eval) > ?))",
            (evaluation_id, fitness, now, ev["run_id"], fitness, fitness, ev["idx"]),
        )
        log.info("evaluation done evaluation=%s run=%s fitness=%s", evaluation_id, ev["run_id"], fitness)

    # ---------------------------------------------------------- workers
    def _count_result(
        self, conn: sqlite3.Connection, worker_id: str, now: float, kind: str, tally: dict[str, int] | None
    ) -> None:
        if tally is not None:
            tally[kind] += 1
        else:
            self._touch_worker(conn, worker_id, now, **{kind: 1})

    def _touch_worker(
        self, conn: sqlite3.Connection, worker_id: str, now: float, *, host: str | None = None, done: int = 0, failed: int = 0
    ) -> None:
        conn.execute(
            "INSERT INTO workers (worker_id, host, first_seen, last_seen, jobs_done, jobs_failed)"
            " VALUES (?, ?, ?, ?, ?, ?)"
            " ON CONFLICT (worker_id) DO UPDATE SET last_seen = excluded.last_seen,"
            " host = COALESCE(?, workers.host), jobs_done = workers.jobs_done + excluded.jobs_done,"
            " jobs_failed = workers.jobs_failed + excluded.jobs_failed",
            (worker_id, host or host_of(worker_id), now, now, done, failed, host),
        )

    def list_workers(self) -> list[dict[str, Any]]:
        with self._db.read() as conn:
            rows = conn.execute("SELECT * FROM workers ORDER BY last_seen DESC, worker_id").fetchall()
            current = {
                wid: (job, n)
                for wid, job, n in conn.execute(
                    "SELECT worker_id, MIN(id), COUNT(*) FROM jobs WHERE status = 'running' GROUP BY worker_id"
                )
            }
        out = []
        for row in rows:
            rec = worker_record(dict(row), self._alive(row["last_seen"]))
            job, n = current.get(row["worker_id"], (None, 0))
            rec["current_job"] = job
            rec["running_jobs"] = n
            out.append(rec)
        return out

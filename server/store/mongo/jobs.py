"""MongoDB: claims, leases, results, aggregates and the worker registry.

A job changes state only through ``find_one_and_update`` with its expected state in the
filter, so two writers can never both move it. A finished trial is then recorded on its
evaluation with a guarded ``$set``/``$inc`` (idempotent), and whoever sees the last trial
recorded sets the aggregate with a status-guarded update: exactly one writer wins, and any
writer that re-runs the steps (a retried result after a crash) repairs rather than doubles.
"""

from __future__ import annotations

import json
import logging
from typing import Any

from pymongo import ReturnDocument

from ..common import DEFAULT_POOL, FINAL_EVAL_STATUSES, FINAL_JOB_STATUSES, aggregate, iso
from ..errors import LeaseLost, NotFound
from ..records import host_of, job_record, worker_record
from .runs import as_row

log = logging.getLogger("modgait.store")

_CLAIM_ORDER = [("created_at", 1), ("idx", 1), ("trial", 1)]
_FINAL = sorted(FINAL_EVAL_STATUSES)


class JobsMixin:
    _runs: Any
    _evals: Any
    _jobs: Any
    _mdb: Any
    clock: Any
    lease_s: float
    max_attempts: int
    _problems: dict[str, str]
    _next_sweep: float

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
        if now >= self._next_sweep:
            # throttled per process: a lease is many seconds, sweeping on every claim of
            # every worker would only add round trips
            self._next_sweep = now + min(1.0, self.lease_s / 4)
            self._sweep_expired(now)
            self._repair_staged(now)  # type: ignore[attr-defined]
        query: dict[str, Any] = {"pool": pool, "status": "pending"}
        if run_id is not None:
            query["run_id"] = run_id
        lease = now + self.lease_s
        jobs = []
        for _ in range(max_jobs):
            doc = self._jobs.find_one_and_update(
                query,
                {"$set": {"status": "running", "worker_id": worker_id, "lease_expires_at": lease, "started_at": now},
                 "$inc": {"attempt": 1}},
                sort=_CLAIM_ORDER,
                return_document=ReturnDocument.AFTER,
            )  # fmt: skip
            if doc is None:
                break
            jobs.append(as_row(doc))
        self._touch_worker(worker_id, now, host=host)
        if not jobs:
            return []
        eval_ids = sorted({job["evaluation_id"] for job in jobs})
        self._evals.update_many(
            {"_id": {"$in": eval_ids}, "status": "pending"}, {"$set": {"status": "running", "updated_at": now}}
        )
        params = {doc["_id"]: doc["params"] for doc in self._evals.find({"_id": {"$in": eval_ids}}, {"params": 1})}
        for job in jobs:
            log.info(
                "claim job=%s run=%s evaluation=%s worker=%s attempt=%d",
                job["id"], job["run_id"], job["evaluation_id"], worker_id, job["attempt"],
            )
        return [job_record(job, params[job["evaluation_id"]], self._problem(job["run_id"])) for job in jobs]

    def has_claimable(self, *, run_id: str | None = None, pool: str = DEFAULT_POOL) -> bool:
        query: dict[str, Any] = {"pool": pool, "status": "pending"}
        if run_id is not None:
            query["run_id"] = run_id
        if self._jobs.count_documents(query, limit=1):
            return True
        return bool(self._jobs.count_documents({"status": "running", "lease_expires_at": {"$lt": self.clock()}}, limit=1))

    def _problem(self, run_id: str) -> Any:
        text = self._problems.get(run_id)
        if text is None:
            text = self._runs.find_one({"_id": run_id}, {"problem": 1})["problem"]
            self._problems[run_id] = text
        return json.loads(text)

    def _sweep_expired(self, now: float) -> None:
        """Lazily reclaim expired leases: failed after max_attempts, else back to pending."""
        for _ in range(1000):
            doc = self._jobs.find_one_and_update(
                {"status": "running", "lease_expires_at": {"$lt": now}, "attempt": {"$gte": self.max_attempts}},
                {"$set": {"status": "failed", "error": "lease expired on the last attempt", "finished_at": now}},
                return_document=ReturnDocument.AFTER,
            )
            if doc is None:
                break
            log.warning(
                "trial failed job=%s run=%s evaluation=%s worker=%s reason=lease expired (attempt %d)",
                doc["_id"], doc["run_id"], doc["evaluation_id"], doc["worker_id"], doc["attempt"],
            )
            self._record_trial(as_row(doc))
            self._settle(doc["evaluation_id"], now)
        expired = {"status": "running", "lease_expires_at": {"$lt": now}, "attempt": {"$lt": self.max_attempts}}
        ids = [doc["_id"] for doc in self._jobs.find(expired, {"_id": 1}).limit(1000)]
        if ids:
            self._jobs.update_many(
                {**expired, "_id": {"$in": ids}},
                {"$set": {"status": "pending", "worker_id": None, "lease_expires_at": None}},
            )
            log.info("lease expired jobs=%s", ",".join(ids))

    # -------------------------------------------------------- heartbeat
    def heartbeat(self, job_id: str, worker_id: str) -> str:
        now = self.clock()
        lease = now + self.lease_s
        doc = self._jobs.find_one_and_update(
            {"_id": job_id, "status": "running", "worker_id": worker_id}, {"$set": {"lease_expires_at": lease}}
        )
        if doc is None:
            if self._jobs.count_documents({"_id": job_id}, limit=1) == 0:
                raise NotFound("job", job_id)
            raise LeaseLost(job_id)
        self._touch_worker(worker_id, now)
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
        job = self._jobs.find_one({"_id": job_id})
        if job is None:
            raise NotFound("job", job_id)
        if job["status"] in FINAL_JOB_STATUSES:
            self._repair(job, now)
            return False
        if not force and (job["status"] != "running" or job["worker_id"] != worker_id):
            raise LeaseLost(job_id)
        if force:
            cond: dict[str, Any] = {"_id": job_id, "status": {"$in": ["pending", "running"]}}
        else:
            cond = {"_id": job_id, "status": "running", "worker_id": worker_id}
        if error is not None:
            final = job["attempt"] >= self.max_attempts
            if final:
                update = {"status": "failed", "error": error, "wall_time_s": wall_time_s, "finished_at": now}
            else:
                update = {"status": "pending", "worker_id": None, "lease_expires_at": None, "error": error}
        else:
            final = True
            update = {"status": "done", "worker_id": worker_id, "fitness": fitness, "metrics": json.dumps(metrics or {}),
                      "wall_time_s": wall_time_s, "error": None, "finished_at": now}  # fmt: skip
        new = self._jobs.find_one_and_update(cond, {"$set": update}, return_document=ReturnDocument.AFTER)
        if new is None:  # lost a race with another writer since our read
            current = self._jobs.find_one({"_id": job_id})
            if current is not None and current["status"] in FINAL_JOB_STATUSES:
                return False
            raise LeaseLost(job_id)
        self._touch_worker(worker_id, now, done=int(error is None), failed=int(error is not None))
        if final:
            self._record_trial(as_row(new))
            self._settle(new["evaluation_id"], now)
        log.info(
            "result job=%s run=%s evaluation=%s worker=%s %s",
            job_id, new["run_id"], new["evaluation_id"], worker_id,
            f"error={error!r}" if error is not None else f"fitness={fitness}",
        )
        return True

    def _repair(self, job: dict[str, Any], now: float) -> None:
        """A retried result for a finished job: redo the (idempotent) follow-up steps, in
        case the process that finished the job died before doing them."""
        if job["status"] in ("done", "failed"):
            self._record_trial(as_row(job))
            self._settle(job["evaluation_id"], now)

    def _record_trial(self, job: dict[str, Any]) -> None:
        key = f"tf.{job['trial']}"
        counter = "n_done" if job["status"] == "done" else "n_failed"
        self._evals.update_one(
            {"_id": job["evaluation_id"], key: {"$exists": False}},
            {"$set": {key: job.get("fitness")}, "$inc": {counter: 1}},
        )

    def _settle(self, evaluation_id: str, now: float) -> None:
        ev = self._evals.find_one({"_id": evaluation_id})
        if ev is None or ev["status"] in FINAL_EVAL_STATUSES:
            return
        if ev["n_failed"] > 0:
            res = self._evals.update_one(
                {"_id": evaluation_id, "status": {"$nin": _FINAL}},
                {"$set": {"status": "failed", "updated_at": now, "finished_at": now}},
            )
            if res.modified_count:
                self._jobs.update_many(
                    {"evaluation_id": evaluation_id, "status": "pending"},
                    {"$set": {"status": "cancelled", "finished_at": now}},
                )
                log.warning("evaluation failed evaluation=%s run=%s", evaluation_id, ev["run_id"])
            return
        if ev["n_done"] < ev["trials"]:
            return
        fitness = aggregate(ev["aggregate"], [float(v) for v in ev["tf"].values()])
        res = self._evals.update_one(
            {"_id": evaluation_id, "status": {"$nin": _FINAL}},
            {"$set": {"status": "done", "fitness": fitness, "updated_at": now, "finished_at": now}},
        )
        if res.modified_count:
            self._update_best(ev["run_id"], evaluation_id, ev["idx"], fitness, now)  # type: ignore[attr-defined]
            log.info("evaluation done evaluation=%s run=%s fitness=%s", evaluation_id, ev["run_id"], fitness)

    # ---------------------------------------------------------- workers
    def _touch_worker(self, worker_id: str, now: float, *, host: str | None = None, done: int = 0, failed: int = 0) -> None:
        update: dict[str, Any] = {
            "$set": {"last_seen": now},
            "$setOnInsert": {"first_seen": now},
            "$inc": {"jobs_done": done, "jobs_failed": failed},
        }
        if host:
            update["$set"]["host"] = host
        else:
            update["$setOnInsert"]["host"] = host_of(worker_id)
        self._mdb.workers.update_one({"_id": worker_id}, update, upsert=True)

    def list_workers(self) -> list[dict[str, Any]]:
        current = {
            row["_id"]: (row["job"], row["n"])
            for row in self._jobs.aggregate(
                [
                    {"$match": {"status": "running"}},
                    {"$group": {"_id": "$worker_id", "job": {"$min": "$_id"}, "n": {"$sum": 1}}},
                ]
            )
        }
        out = []
        for doc in self._mdb.workers.find().sort([("last_seen", -1), ("_id", 1)]):
            row = dict(doc)
            row["worker_id"] = row.pop("_id")
            rec = worker_record(row, self._alive(row["last_seen"]))  # type: ignore[attr-defined]
            job, n = current.get(rec["worker_id"], (None, 0))
            rec["current_job"] = job
            rec["running_jobs"] = n
            out.append(rec)
        return out

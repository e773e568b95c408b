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

from modgait.protocol.status import (
    FINAL_EVAL_STATUSES,
    FINAL_TRIAL_STATUSES,
    TERMINAL_RUN_STATUSES,
    EvalStatus,
    TrialStatus,
)
from modgait.protocol.wire import TrialOutcome
from pymongo import ReturnDocument

from .. import rules
from ..base import Claim, new_lease_token
from ..errors import InvalidResult, LeaseLost, NotFound
from ..ids import DEFAULT_POOL
from ..records import host_of, job_record, worker_record
from ..times import iso
from .base import MongoBase
from .documents import as_row

log = logging.getLogger("modgait.store")

# "round" puts a pruning batch's jobs trial by trial (rules.claim_round); jobs stored before
# it existed lack it, alike within their batch (one created_at), so their order is as before
_CLAIM_ORDER = [("created_at", 1), ("round", 1), ("idx", 1), ("trial", 1)]
_FINAL = sorted(FINAL_EVAL_STATUSES)


class MongoJobs(MongoBase):
    # ------------------------------------------------------------ claim
    def _claim(self, claim: Claim) -> list[dict[str, Any]]:
        now = claim.now
        if now >= self._next_sweep:
            # throttled per process: a lease is many seconds, sweeping on every claim of
            # every worker would only add round trips
            self._next_sweep = now + min(1.0, self.lease_s / 4)
            self._sweep_expired(now)
            self._repair_staged(now)
        query = self._pending_query(claim.pool, claim.run_id, claim.plugins)
        live = {"status": TrialStatus.RUNNING.value, "lease_expires_at": {"$gte": now}}
        held_by_address = None
        if claim.address is not None:
            held_by_address = self._jobs.count_documents({**live, "client_addr": claim.address})
        # counted before the claim: concurrent claims of one worker or address may each see
        # the same count, so on MongoDB a cap can be passed by what those claims take at once
        allowed = self._allowance(claim, self._jobs.count_documents({**live, "worker_id": claim.worker_id}), held_by_address)
        jobs = []
        # a secret per job it may lease, drawn up front as SQLite does: both hand out the
        # same number of draws per claim (the differential test relies on it)
        for token in [new_lease_token() for _ in range(allowed)]:
            take = {"$set": {"status": TrialStatus.RUNNING.value, "worker_id": claim.worker_id,
                             "lease_expires_at": claim.lease, "started_at": now, "lease_token": token,
                             "client_addr": claim.address}, "$inc": {"attempt": 1}}  # fmt: skip
            doc = self._jobs.find_one_and_update(query, take, sort=_CLAIM_ORDER, return_document=ReturnDocument.AFTER)
            if doc is None:
                break
            jobs.append(as_row(doc))
        self._touch_worker(claim.worker_id, now, host=claim.host, plugins=claim.plugins)
        if not jobs:
            return []
        eval_ids = sorted({job["evaluation_id"] for job in jobs})
        self._evals.update_many(
            {"_id": {"$in": eval_ids}, "status": EvalStatus.PENDING},
            {"$set": {"status": EvalStatus.RUNNING.value, "updated_at": now}},
        )
        evals = {doc["_id"]: doc for doc in self._evals.find({"_id": {"$in": eval_ids}}, {"params": 1, "prune_below": 1})}
        return [job_record({**job, "prune_below": evals[job["evaluation_id"]].get("prune_below")},
                           evals[job["evaluation_id"]]["params"], self._problem(job["run_id"])) for job in jobs]

    def _pending_query(self, pool: str, run_id: str | None, plugins: frozenset[str] | None) -> dict[str, Any]:
        """Pending jobs of a pool (of one run; of runs whose ``requires`` are all in
        ``plugins`` when that is given)."""
        query: dict[str, Any] = {"pool": pool, "status": TrialStatus.PENDING.value}
        if run_id is not None:
            query["run_id"] = run_id
        if plugins is not None:
            # open runs needing something this worker lacks (few: most runs are finished)
            blocked = self._runs.distinct(
                "_id",
                {"status": {"$nin": sorted(s.value for s in TERMINAL_RUN_STATUSES)}, "requires": {"$elemMatch": {"$nin": sorted(plugins)}}},
            )
            if blocked:
                query["run_id"] = {"$eq": run_id, "$nin": blocked} if run_id is not None else {"$nin": blocked}
        return query

    def has_claimable(self, *, run_id: str | None = None, pool: str = DEFAULT_POOL, plugins: Any = None) -> bool:
        query = self._pending_query(pool, run_id, None if plugins is None else frozenset(plugins))
        if self._jobs.count_documents(query, limit=1):
            return True
        return bool(self._jobs.count_documents({"status": TrialStatus.RUNNING, "lease_expires_at": {"$lt": self.clock()}}, limit=1))

    def _problem(self, run_id: str) -> Any:
        text = self._problems.get(run_id)
        if text is None:
            text = self._runs.find_one({"_id": run_id}, {"problem": 1})["problem"]
            self._problems[run_id] = text
        return json.loads(text)

    def _run_objectives(self, run_id: str) -> tuple[str, ...]:
        """A run's objectives (``rules.objective_names``), from its problem read once per
        process: no round trip per result."""
        names = self._objectives.get(run_id)
        if names is None:
            names = self._objectives[run_id] = rules.objective_names(self._problem(run_id))
        return names

    def _sweep_expired(self, now: float) -> None:
        """Lazily reclaim expired leases (``rules.on_lease_expiry``). Each update is guarded
        by the state the rule judged (still running, expired, same attempt), so a job that
        another sweeper or a claim moved meanwhile is left alone."""
        expired = {"status": TrialStatus.RUNNING.value, "lease_expires_at": {"$lt": now}}
        released: dict[int, list[str]] = {}  # by attempt
        for doc in self._jobs.find(expired, {"_id": 1, "attempt": 1}).limit(1000):
            change = rules.on_lease_expiry(doc["attempt"], max_attempts=self.max_attempts, now=now)
            if not change.final:
                released.setdefault(doc["attempt"], []).append(doc["_id"])
                continue
            new = self._jobs.find_one_and_update(
                {**expired, "_id": doc["_id"], "attempt": doc["attempt"]}, {"$set": change.fields},
                return_document=ReturnDocument.AFTER,
            )
            if new is None:
                continue
            log.warning(
                "trial failed job=%s run=%s evaluation=%s worker=%s reason=lease expired (attempt %d)",
                new["_id"], new["run_id"], new["evaluation_id"], new.get("worker_id"), new["attempt"],
            )
            self._record_trial(as_row(new))
            self._settle(new["evaluation_id"], now)
        for attempt, ids in released.items():
            change = rules.on_lease_expiry(attempt, max_attempts=self.max_attempts, now=now)
            self._jobs.update_many({**expired, "_id": {"$in": ids}, "attempt": attempt}, {"$set": change.fields})
            log.info("lease expired jobs=%s attempt=%d", ",".join(ids), attempt)
            self._cancel_if_evaluation_final(ids, change, now)

    def _cancel_if_evaluation_final(self, job_ids: list[str], change: rules.TrialChange, now: float) -> None:
        """Trials just handed back (`change`) whose evaluation is already final are cancelled
        instead (``rules.unless_evaluation_final``). This runs after the hand-back, and a
        failing evaluation marks itself final before it cancels its pending trials, so of
        two such writers racing one always sees the other's step: no trial stays queued."""
        jobs = list(self._jobs.find({"_id": {"$in": job_ids}, "status": TrialStatus.PENDING.value},
                                    {"evaluation_id": 1}))
        statuses = {ev["_id"]: ev["status"] for ev in self._evals.find(
            {"_id": {"$in": sorted({job["evaluation_id"] for job in jobs})}}, {"status": 1})}
        for job in jobs:
            cancel = rules.unless_evaluation_final(change, statuses.get(job["evaluation_id"]), now=now)
            if cancel is not change:
                self._jobs.update_one({"_id": job["_id"], "status": TrialStatus.PENDING.value}, {"$set": cancel.fields})
                log.info("trial cancelled job=%s evaluation=%s reason=evaluation already final", job["_id"],
                         job["evaluation_id"])

    # -------------------------------------------------------- heartbeat
    def heartbeat(self, job_id: str, worker_id: str, lease_token: str) -> str:
        now = self.clock()
        job = self._jobs.find_one({"_id": job_id}, {"status": 1, "worker_id": 1, "lease_token": 1, "started_at": 1})
        if job is None:
            raise NotFound("job", job_id)
        rules.check_lease(job_id, status=job["status"], holder=job.get("worker_id"), held_token=job.get("lease_token"),
                          worker_id=worker_id, token=lease_token)  # fmt: skip
        lease = rules.lease_end(now=now, started_at=job["started_at"], lease_s=self.lease_s, max_lease_s=self.max_lease_s)
        if lease <= now:
            raise LeaseLost(job_id)  # its lifetime is over: the next sweep takes it back
        # guarded by the lease the rule judged: a lease that ended meanwhile is not extended
        judged = {"_id": job_id, "status": TrialStatus.RUNNING.value, "worker_id": worker_id, "lease_token": job["lease_token"]}
        if self._jobs.find_one_and_update(judged, {"$set": {"lease_expires_at": lease}}) is None:
            raise LeaseLost(job_id)
        self._touch_worker(worker_id, now)
        return iso(lease)

    # ----------------------------------------------------------- result
    def post_result(self, job_id: str, worker_id: str, lease_token: str, outcome: TrialOutcome) -> bool:
        return self._apply_result(job_id, worker_id, lease_token, outcome) is not None

    def _apply_result(
        self, job_id: str, worker_id: str, lease_token: str, outcome: TrialOutcome, *, force: bool = False
    ) -> rules.TrialChange | None:
        """Apply one result (``rules.on_result``): the job's update is guarded by the state
        the rule judged, so of two writers racing only one moves it. Returns the change made,
        or None for a duplicate (whose follow-up steps are redone, see ``_repair``). Raises
        ``InvalidResult`` before any write (``rules.check_fitnesses``)."""
        now = self.clock()
        job = self._jobs.find_one({"_id": job_id})
        if job is None:
            raise NotFound("job", job_id)
        try:
            change = rules.on_result(
                job_id, status=job["status"], holder=job.get("worker_id"), held_token=job.get("lease_token"),
                attempt=job["attempt"], worker_id=worker_id, token=lease_token, outcome=outcome,
                max_attempts=self.max_attempts, now=now, objectives=self._run_objectives(job["run_id"]), force=force,
            )  # fmt: skip
        except InvalidResult as exc:
            log.warning("result refused job=%s run=%s evaluation=%s worker=%s: %s",
                        job_id, job["run_id"], job["evaluation_id"], worker_id, exc)
            raise
        if change is None:
            self._repair(job, now)
            return None
        judged = {"_id": job_id, "status": job["status"], "worker_id": job.get("worker_id"), "attempt": job["attempt"],
                  "lease_token": job.get("lease_token")}
        new = self._jobs.find_one_and_update(judged, {"$set": change.fields}, return_document=ReturnDocument.AFTER)
        if new is None:  # lost a race with another writer since our read
            current = self._jobs.find_one({"_id": job_id})
            if current is not None and current["status"] in FINAL_TRIAL_STATUSES:
                return None
            raise LeaseLost(job_id)
        self._touch_worker(worker_id, now, **change.tally)
        if change.final:
            self._record_trial(as_row(new))
            self._settle(new["evaluation_id"], now)
        else:
            self._cancel_if_evaluation_final([job_id], change, now)
        log.info(
            "result job=%s run=%s evaluation=%s worker=%s %s",
            job_id, new["run_id"], new["evaluation_id"], worker_id,
            f"error={outcome.error!r}" if outcome.error is not None else f"fitness={outcome.fitness}",
        )
        return change

    def _repair(self, job: dict[str, Any], now: float) -> None:
        """A retried result for a finished job: redo the (idempotent) follow-up steps, in
        case the process that finished the job died before doing them."""
        if job["status"] in (TrialStatus.DONE, TrialStatus.FAILED):
            self._record_trial(as_row(job))
            self._settle(job["evaluation_id"], now)

    def _record_trial(self, job: dict[str, Any]) -> None:
        key = f"tf.{job['trial']}"
        counter = "n_done" if job["status"] == TrialStatus.DONE else "n_failed"
        values = {key: job.get("fitness")}
        if job.get("fitnesses") is not None:  # a multi-objective trial's values, beside its fitness
            values[f"tfs.{job['trial']}"] = job["fitnesses"]
        self._evals.update_one(
            {"_id": job["evaluation_id"], key: {"$exists": False}},
            {"$set": values, "$inc": {counter: 1}},
        )

    def _settle(self, evaluation_id: str, now: float) -> None:
        """Finish an evaluation whose trials are all recorded (``rules.settle``): the update is
        guarded by its status, so exactly one writer settles it and sets the best."""
        ev = self._evals.find_one({"_id": evaluation_id})
        if ev is None or ev["status"] in FINAL_EVAL_STATUSES:
            return
        done = {trial: v for trial, v in ev["tf"].items() if v is not None}
        vectors = ev.get("tfs") or {}
        result = rules.settle(
            [float(v) for v in done.values()], failed=ev["n_failed"], trials=ev["trials"],
            aggregate_name=ev["aggregate"], prune_below=ev.get("prune_below"),
            vectors=[rules.trial_fitnesses(vectors.get(trial)) for trial in done],
        )  # fmt: skip
        if result is None:
            return
        res = self._evals.update_one(
            {"_id": evaluation_id, "status": {"$nin": _FINAL}},
            {"$set": {**result.fields, "updated_at": now, "finished_at": now}},
        )
        if not res.modified_count:
            return
        if result.cancels_pending:
            self._jobs.update_many(
                {"evaluation_id": evaluation_id, "status": {"$in": sorted(rules.cancelled_with(result))}},
                {"$set": {"status": TrialStatus.CANCELLED.value, "finished_at": now}},
            )
            if result.status == EvalStatus.FAILED:
                log.warning("evaluation failed evaluation=%s run=%s", evaluation_id, ev["run_id"])
            else:
                log.info("evaluation pruned evaluation=%s run=%s upper_bound=%s prune_below=%s", evaluation_id,
                         ev["run_id"], result.upper_bound, ev.get("prune_below"))
            return
        assert result.fitness is not None  # a done settlement always has one
        self._offer_best(ev["run_id"], evaluation_id, ev["idx"], result.fitness, now)
        log.info("evaluation done evaluation=%s run=%s fitness=%s", evaluation_id, ev["run_id"], result.fitness)

    # ---------------------------------------------------------- workers
    def _touch_worker(
        self, worker_id: str, now: float, *, host: str | None = None, done: int = 0, failed: int = 0,
        plugins: frozenset[str] | None = None,
    ) -> None:
        update: dict[str, Any] = {
            "$set": {"last_seen": now, **({} if plugins is None else {"plugins": json.dumps(sorted(plugins))})},
            "$setOnInsert": {"first_seen": now},
            "$inc": {"jobs_done": done, "jobs_failed": failed},
        }
        if host:
            update["$set"]["host"] = host
        else:
            update["$setOnInsert"]["host"] = host_of(worker_id)
        self._mdb.workers.update_one({"_id": worker_id}, update, upsert=True)

    def worker_exited(self, worker_id: str) -> dict[str, Any]:
        if self._mdb.workers.update_one({"_id": worker_id}, {"$set": {"exited_at": self.clock()}}).matched_count == 0:
            raise NotFound("worker", worker_id)
        return next(w for w in self.list_workers() if w["worker_id"] == worker_id)

    def prune_workers(self, before: float) -> int:
        holding = [w for w in self._jobs.distinct("worker_id", {"status": TrialStatus.RUNNING.value}) if w is not None]
        gone = self._mdb.workers.delete_many({"last_seen": {"$lt": before}, "_id": {"$nin": holding}}).deleted_count
        if gone:
            log.info("workers pruned count=%d (unseen since %s)", gone, iso(before))
        return gone

    def _worker_rows(self, limit: int | None, after: tuple[float, str] | None) -> list[tuple[float, dict[str, Any]]]:
        query: dict[str, Any] = {}
        if after is not None:  # values of a parsed cursor (a float and a string), never operators
            query = {"$or": [{"last_seen": {"$lt": after[0]}}, {"last_seen": after[0], "_id": {"$gt": after[1]}}]}
        docs = self._mdb.workers.find(query).sort([("last_seen", -1), ("_id", 1)])
        if limit is not None:
            docs = docs.limit(limit)
        docs = list(docs)
        current = {
            row["_id"]: (row["job"], row["n"])
            for row in self._jobs.aggregate(
                [
                    {"$match": {"status": TrialStatus.RUNNING}},
                    {"$group": {"_id": "$worker_id", "job": {"$min": "$_id"}, "n": {"$sum": 1}}},
                ]
            )
        }
        now = self.clock()
        return [
            (row["last_seen"], worker_record(row, rules.worker_alive(row["last_seen"], now=now, lease_s=self.lease_s,
                                                                     exited_at=row.get("exited_at")),
                                             current.get(row["worker_id"], (None, 0))))
            for row in ({**doc, "worker_id": doc["_id"]} for doc in docs)
        ]  # fmt: skip

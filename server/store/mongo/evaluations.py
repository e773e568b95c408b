"""MongoDB: evaluations, batches, history and export."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterable, Iterator, Sequence
from typing import Any

import pymongo
import pymongo.errors
from modgait.protocol.status import EvalStatus, TrialStatus

from .. import rules
from ..aggregates import cumulative_best, finite_stats
from ..base import Batch
from ..errors import require_found
from ..ids import new_id
from ..listing import EvalListing, Phase
from ..records import evaluation_record
from .base import MongoBase
from .documents import as_row, eval_doc, insert_ignoring_duplicates, job_docs

_EVAL_FIELDS = {"tf": 0, "batch_key": 0, "staging": 0}
WRITE_RETRIES = 2  # of a batch's inserts after a dropped connection (they are idempotent)


class MongoEvaluations(MongoBase):
    # ------------------------------------------------------------ helpers
    def _eval_records(self, docs: Sequence[dict[str, Any]], with_metrics: bool = True) -> list[dict[str, Any]]:
        if not docs:
            return []
        ids = [doc["_id"] for doc in docs]
        trials: dict[str, list[dict[str, Any]]] = {eid: [] for eid in ids}
        # without metrics the server never receives them (a ground track is ~6 kB a trial)
        for job in self._jobs.find({"evaluation_id": {"$in": ids}}, None if with_metrics else {"metrics": 0}):
            trials[job["evaluation_id"]].append(as_row(job))
        return [evaluation_record(as_row(doc), trials[doc["_id"]], with_metrics) for doc in docs]

    # ----------------------------------------------------------- writes
    def _add_evaluations(self, batch: Batch) -> tuple[list[str], bool]:
        now = self.clock()
        run = self._run_doc(batch.run_id)
        batch_id = f"{batch.run_id}:{batch.batch_key}"
        seen = self._mdb.batches.find_one({"_id": batch_id}) if batch.batch_key is not None else None
        rules.check_batch(
            batch.run_id, run_status=run["status"], dimension=run["dimension"], params=batch.params,
            batch_key=batch.batch_key, seen_hash=seen["params_hash"] if seen is not None else None, digest=batch.digest,
            aggregate_name=run["aggregate"], prune_below=batch.prune_below,
        )  # fmt: skip
        if seen is not None and seen.get("complete"):
            return list(seen["ids"]), False
        if batch.batch_key is not None and seen is None:
            # claim the key first: of two concurrent identical posts exactly one inserts
            seen = {"_id": batch_id, "run_id": batch.run_id, "ids": [new_id() for _ in batch.params],
                    "params_hash": batch.digest, "complete": False, "prune_below": batch.prune_below}  # fmt: skip
            try:
                self._mdb.batches.insert_one(seen)
            except pymongo.errors.DuplicateKeyError:
                return self._add_evaluations(batch)
            created = True
        else:
            created = seen is None
        ids = list(seen["ids"]) if seen is not None else [new_id() for _ in batch.params]
        if seen is not None and "prune_below" in seen:  # completing a half-written batch: its first threshold
            batch = dataclasses.replace(batch, prune_below=seen["prune_below"])
        self._insert_batch(run, batch, ids, self._index_range(batch.run_id, seen, len(ids), now), now)
        if seen is not None:
            self._mdb.batches.update_one({"_id": batch_id}, {"$set": {"complete": True}})
        started = rules.status_after_batch(run["status"])
        if started != run["status"]:
            self._runs.update_one({"_id": batch.run_id, "status": run["status"]}, {"$set": {"status": started, "updated_at": now}})
        # a cancel that landed between our status check and the inserts cancelled the run's
        # open work before these existed: close them too (SQLite does all of it in one
        # transaction and needs no such check)
        if self._is_closing(batch.run_id):
            self._close_run_work(batch.run_id, now)
        return ids, created

    def _index_range(self, run_id: str, seen: dict[str, Any] | None, n: int, now: float) -> int:
        """The first index of a batch of ``n``: taken from the run's counter once (a new batch
        updates the run, as every store does), and recorded on a keyed batch (``seen``) so
        whoever completes a half-written one reuses it."""
        if seen is not None and seen.get("index_start") is not None:
            return int(seen["index_start"])
        start = int(self._runs.find_one_and_update(
            {"_id": run_id}, {"$inc": {"next_index": n}, "$set": {"updated_at": now}}
        )["next_index"])
        if seen is not None:
            batches = self._mdb.batches
            res = batches.update_one({"_id": seen["_id"], "index_start": {"$exists": False}}, {"$set": {"index_start": start}})
            if res.modified_count == 0:  # a concurrent completer fixed the range first
                start = int(batches.find_one({"_id": seen["_id"]})["index_start"])
        return start

    def _insert_batch(self, run: dict[str, Any], batch: Batch, ids: list[str], start: int, now: float) -> None:
        """Insert a batch's evaluations and jobs. Their ids and the index range are fixed
        before the first write, so these steps can be repeated: a retry after a dropped
        connection, or a re-post of the batch_key, completes the batch instead of
        duplicating any of it."""
        evals, jobs = [], []
        for i, (eid, vec) in enumerate(zip(ids, batch.params, strict=True)):
            doc = eval_doc(run, eid, start + i, batch.generation, vec, now, batch.prune_below)
            doc["staging"] = True  # until its jobs are in: see _repair_staged
            evals.append(doc)
            jobs.extend(job_docs(run, eid, start + i, now, batch.prune_below))
        for attempt in range(WRITE_RETRIES + 1):
            try:
                insert_ignoring_duplicates(self._evals, evals)
                insert_ignoring_duplicates(self._jobs, jobs)
                self._evals.update_many({"_id": {"$in": ids}, "staging": True}, {"$unset": {"staging": ""}})
                return
            except pymongo.errors.AutoReconnect:
                if attempt == WRITE_RETRIES:
                    raise
                time.sleep(0.2 * (attempt + 1))

    def insert_finished_evaluations(self, run_id: str, rows: Iterable[tuple[int, Sequence[float], float]]) -> int:
        now = self.clock()
        run = self._run_doc(run_id)
        items = list(rows)
        rules.check_dimensions([vec for _, vec, _ in items], run["dimension"])
        before = self._runs.find_one_and_update(
            {"_id": run_id}, {"$inc": {"next_index": len(items)}, "$set": {"updated_at": now}}
        )
        start = before["next_index"]
        evals, jobs = [], []
        best: tuple[float, str, int] | None = None
        for i, (generation, vec, fitness) in enumerate(items):
            eid, f = new_id(), float(fitness)
            doc = eval_doc(run, eid, start + i, generation, vec, now)
            doc.update(status=EvalStatus.DONE.value, fitness=f, n_done=run["trials"], finished_at=now,
                       tf={str(t): f for t in range(run["trials"])})  # fmt: skip
            evals.append(doc)
            for job in job_docs(run, eid, start + i, now):
                job.update(status=TrialStatus.DONE.value, attempt=1, fitness=f, started_at=now, finished_at=now)
                jobs.append(job)
            if rules.is_better(f, start + i, best and (best[0], best[2])):
                best = (f, eid, start + i)
        for chunk in range(0, len(evals), 10_000):
            self._evals.insert_many(evals[chunk : chunk + 10_000], ordered=False)
        for chunk in range(0, len(jobs), 10_000):
            self._jobs.insert_many(jobs[chunk : chunk + 10_000], ordered=False)
        if best is not None:
            self._offer_best(run_id, best[1], best[2], best[0], now)
        return len(items)

    # ------------------------------------------------------------ reads
    def get_evaluation(self, evaluation_id: str) -> dict[str, Any]:
        return self.get_evaluations([evaluation_id])[0]

    def get_evaluations(self, ids: Sequence[str], *, with_metrics: bool = True) -> list[dict[str, Any]]:
        found = {doc["_id"]: doc for doc in self._evals.find({"_id": {"$in": list(ids)}}, _EVAL_FIELDS)}
        require_found("evaluation", ids, found)
        return self._eval_records([found[eid] for eid in ids], with_metrics)

    def evaluation_statuses(self, ids: Sequence[str]) -> dict[str, str]:
        out = {doc["_id"]: doc["status"] for doc in self._evals.find({"_id": {"$in": list(ids)}}, {"status": 1})}
        require_found("evaluation", ids, out)
        return out

    def _list_evaluations(self, listing: EvalListing, with_metrics: bool) -> tuple[list[dict[str, Any]], bool]:
        self._check_run(listing.run_id)
        docs, more = listing.collect(lambda phase, n: self._eval_phase(listing, phase, n))
        return self._eval_records(docs, with_metrics), more

    def _eval_phase(self, listing: EvalListing, phase: Phase, n: int) -> list[dict[str, Any]]:
        query: dict[str, Any] = {"run_id": listing.run_id}
        for field in ("generation", "status"):
            if getattr(listing, field) is not None:
                query[field] = getattr(listing, field)
        if phase.has_fitness is not None:
            query["fitness"] = {"$ne": None} if phase.has_fitness else None
        if phase.after is not None and phase.by_fitness:
            fitness, idx = phase.after
            later = [{"fitness": {"$lt" if phase.descending else "$gt": fitness}}, {"fitness": fitness, "idx": {"$gt": idx}}]
            query = {"$and": [query, {"$or": later}]}
        elif phase.after is not None:
            query["idx"] = {"$gt": phase.after[1]}
        order = [("fitness", -1 if phase.descending else 1), ("idx", 1)] if phase.by_fitness else [("idx", 1)]
        return list(self._evals.find(query, _EVAL_FIELDS).sort(order).limit(n))

    def best_evaluation(self, run_id: str) -> dict[str, Any] | None:
        run = self._run_doc(run_id)
        if not run.get("best_eval"):
            return None
        return self.get_evaluation(run["best_eval"])

    def history(self, run_id: str) -> list[dict[str, Any]]:
        self._check_run(run_id)
        # sorted before grouping, so each generation's pushed fitnesses arrive in order and
        # the median is picked inside the database; only one row per generation comes back
        # $match + $sort first: they run as one query the (run_id, generation, fitness) index
        # answers in order (fitness is set exactly on done evaluations), no blocking sort;
        # $push keeps the order of the documents entering $group (documented behaviour)
        pipeline = [
            {"$match": {"run_id": run_id, "fitness": {"$ne": None}}},
            {"$sort": {"generation": 1, "fitness": 1}},
            {"$project": {"_id": 0, "generation": 1, "fitness": 1}},
            {"$group": {"_id": "$generation", "n": {"$sum": 1}, "best": {"$max": "$fitness"},
                        "worst": {"$min": "$fitness"}, "mean": {"$avg": "$fitness"}, "fs": {"$push": "$fitness"}}},
            {"$project": {"n": 1, "best": 1, "worst": 1, "mean": 1,
                          "lo": {"$arrayElemAt": ["$fs", {"$toInt": {"$floor": {"$divide": [{"$subtract": ["$n", 1]}, 2]}}}]},
                          "hi": {"$arrayElemAt": ["$fs", {"$toInt": {"$floor": {"$divide": ["$n", 2]}}}]}}},
            {"$sort": {"_id": 1}},
        ]  # fmt: skip
        rows = [
            {"generation": row["_id"], "evaluations": row["n"], "best": row["best"], "mean": row["mean"],
             "median": (row["lo"] + row["hi"]) / 2, "worst": row["worst"]}
            for row in self._evals.aggregate(pipeline, allowDiskUse=True)
        ]  # fmt: skip

        def fitnesses(generation: int) -> list[float]:
            query = {"run_id": run_id, "generation": generation, "fitness": {"$ne": None}}
            return [doc["fitness"] for doc in self._evals.find(query, {"fitness": 1})]

        return cumulative_best([finite_stats(row, lambda g=row["generation"]: fitnesses(g)) for row in rows])

    def iter_evaluations(self, run_id: str, *, chunk: int = 1000) -> Iterator[dict[str, Any]]:
        self._check_run(run_id)
        last = -1
        while True:
            docs = list(self._evals.find({"run_id": run_id, "idx": {"$gt": last}}, _EVAL_FIELDS).sort("idx", 1).limit(chunk))
            yield from self._eval_records(docs)
            if len(docs) < chunk:
                return
            last = docs[-1]["idx"]

"""MongoDB: runs."""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

from ..common import (
    CLOSING_RUN_STATUSES,
    DEFAULT_POOL,
    OPEN_STATUSES,
    RUN_CURSOR,
    TERMINAL_RUN_STATUSES,
    decode_cursor,
    encode_cursor,
    new_id,
    refuse_restart,
)
from ..errors import Conflict, NotFound
from ..records import run_record


def as_row(doc: dict[str, Any]) -> dict[str, Any]:
    """A document in the backends' common row form (``_id`` -> ``id``)."""
    row = dict(doc)
    row["id"] = row.pop("_id")
    return row


class RunsMixin:
    _runs: Any
    _evals: Any
    _jobs: Any
    clock: Any

    def _run_doc(self, run_id: str) -> dict[str, Any]:
        doc = self._runs.find_one({"_id": run_id})
        if doc is None:
            raise NotFound("run", run_id)
        return doc

    def _run_records(self, docs: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
        if not docs:
            return []
        ids = [doc["_id"] for doc in docs]
        counts: dict[str, dict[str, int]] = {run_id: {} for run_id in ids}
        for row in self._evals.aggregate(
            [
                {"$match": {"run_id": {"$in": ids}}},
                {"$group": {"_id": {"r": "$run_id", "s": "$status"}, "n": {"$sum": 1}}},
            ]
        ):
            counts[row["_id"]["r"]][row["_id"]["s"]] = row["n"]
        best_ids = [doc["best_eval"] for doc in docs if doc.get("best_eval")]
        best_params = {
            ev["_id"]: ev["params"] for ev in self._evals.find({"_id": {"$in": best_ids}}, {"params": 1})
        } if best_ids else {}
        return [run_record(as_row(doc), counts[doc["_id"]], best_params.get(doc.get("best_eval"))) for doc in docs]

    def _close_run_work(self, run_id: str, now: float) -> None:
        """Cancel a closing run's open jobs, then its open evaluations.

        Jobs first: a result racing with this either lands before (the evaluation may
        still finish as done) or finds its job cancelled (``accepted: false``); the
        evaluation update is guarded by status, so a finished evaluation stays finished.
        """
        open_ = {"run_id": run_id, "status": {"$in": list(OPEN_STATUSES)}}
        self._jobs.update_many(open_, {"$set": {"status": "cancelled", "finished_at": now}})
        self._evals.update_many(open_, {"$set": {"status": "cancelled", "updated_at": now, "finished_at": now}})

    def create_run(self, spec: dict[str, Any]) -> dict[str, Any]:
        return self._insert_run(spec, pool=DEFAULT_POOL, legacy_key=None)

    def _insert_run(self, spec: dict[str, Any], *, pool: str, legacy_key: str | None) -> dict[str, Any]:
        now = self.clock()
        doc: dict[str, Any] = {
            "_id": new_id(),
            "name": spec["name"],
            "status": "created",
            # user-supplied structures are stored as JSON text: their keys can never be
            # taken for operators, and nothing queries inside them
            "problem": json.dumps(spec["problem"]),
            "dimension": int(spec["dimension"]),
            "algorithm": json.dumps(spec["algorithm"]),
            "budget": json.dumps(spec["budget"]),
            "trials": int(spec["trials"]),
            "aggregate": spec["aggregate"],
            "seed": int(spec["seed"]),
            "generation": 0,
            "next_index": 0,
            "best_eval": None,
            "best_fitness": None,
            "best_idx": None,
            "pool": pool,
            "created_at": now,
            "updated_at": now,
        }
        if legacy_key is not None:
            doc["legacy_key"] = legacy_key  # only legacy runs carry it (sparse unique index)
        self._runs.insert_one(doc)
        return self._run_records([doc])[0]

    def get_run(self, run_id: str) -> dict[str, Any]:
        return self._run_records([self._run_doc(run_id)])[0]

    def list_runs(self, *, status: str | None = None, limit: int = 100, cursor: str | None = None):
        query: dict[str, Any] = {}
        if status is not None:
            query["status"] = status
        if cursor is not None:
            state = decode_cursor(cursor, RUN_CURSOR)
            query["$or"] = [
                {"created_at": {"$lt": state["t"]}},
                {"created_at": state["t"], "_id": {"$lt": state["id"]}},
            ]
        docs = list(self._runs.find(query).sort([("created_at", -1), ("_id", -1)]).limit(limit + 1))
        more = len(docs) > limit
        docs = docs[:limit]
        next_cursor = encode_cursor({"t": docs[-1]["created_at"], "id": docs[-1]["_id"]}) if more else None
        return self._run_records(docs), next_cursor

    def update_run(self, run_id: str, *, status: str | None = None, generation: int | None = None):
        now = self.clock()
        doc = self._run_doc(run_id)
        if status is not None and status != doc["status"]:
            refuse_restart(run_id, doc["status"], status)
            # the filter makes "closed runs stay closed" atomic against a concurrent PATCH
            result = self._runs.update_one(
                {"_id": run_id, "status": {"$nin": sorted(TERMINAL_RUN_STATUSES)}},
                {"$set": {"status": status, "updated_at": now}},
            )
            if result.matched_count == 0:
                current = self._run_doc(run_id)["status"]
                if current != status:
                    raise Conflict("run_closed", f"run {run_id!r} is {current}; its status cannot change")
        if status in CLOSING_RUN_STATUSES:
            # also when the run already had this status: the steps are idempotent, so a
            # PATCH repeated after a crash between them completes the close
            self._close_run_work(run_id, now)
        if generation is not None:
            self._runs.update_one({"_id": run_id}, {"$set": {"generation": generation, "updated_at": now}})
        return self.get_run(run_id)

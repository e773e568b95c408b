"""MongoDB: runs."""

from __future__ import annotations

from typing import Any

import pymongo.errors

from .. import rules
from ..base import Page
from ..cursors import RUN_CURSOR, decode_cursor, run_cursor
from ..errors import NotFound, StoreUnavailable
from ..ids import DEFAULT_POOL
from .base import MongoBase

# status writes of one PATCH that may each lose to a concurrent one (created -> running ->
# closed: a status moves at most twice more before the rule refuses or allows nothing)
STATUS_ROUNDS = 4


class MongoRuns(MongoBase):
    def create_run(self, spec: dict[str, Any]) -> dict[str, Any]:
        return self._insert_run(spec, pool=DEFAULT_POOL, legacy_key=None)

    def _insert_validation(self, spec: dict[str, Any]) -> tuple[dict[str, Any], bool]:
        try:
            return self._insert_run(spec, pool=DEFAULT_POOL, legacy_key=None), True
        except pymongo.errors.DuplicateKeyError:  # a concurrent twin inserted it first: its run is this one
            found = self._find_validation(spec["validation_key"])
            if found is None:
                raise
            return found, False

    def _find_validation(self, key: str) -> dict[str, Any] | None:
        doc = self._runs.find_one({"validation_key": key})
        return None if doc is None else self._run_records([doc])[0]

    def _validation_runs(self, run_id: str) -> list[dict[str, Any]]:
        self._check_run(run_id)
        return self._run_records(list(self._runs.find({"validates": run_id}).sort([("created_at", 1), ("_id", 1)])))

    def get_run(self, run_id: str) -> dict[str, Any]:
        return self._run_records([self._run_doc(run_id)])[0]

    def list_runs(
        self,
        *,
        status: str | None = None,
        limit: int = 100,
        cursor: str | None = None,
        tag: str | None = None,
        include_archived: bool = True,
    ) -> Page:
        query: dict[str, Any] = {}
        if status is not None:
            query["status"] = status
        if tag is not None:
            query["tags"] = rules.check_tag_filter(tag)  # a plain word (never a dict: no operator)
        if not include_archived:
            query["archived"] = {"$ne": True}  # runs stored before archiving have no flag
        if cursor is not None:
            state = decode_cursor(cursor, RUN_CURSOR)
            query["$or"] = [
                {"created_at": {"$lt": state["t"]}},
                {"created_at": state["t"], "_id": {"$lt": state["id"]}},
            ]
        docs = list(self._runs.find(query).sort([("created_at", -1), ("_id", -1)]).limit(limit + 1))
        more = len(docs) > limit
        docs = docs[:limit]
        return self._run_records(docs), run_cursor(docs[-1]["created_at"], docs[-1]["_id"]) if more else None

    def update_run(self, run_id: str, *, status: str | None = None, generation: int | None = None) -> dict[str, Any]:
        now = self.clock()
        for _ in range(STATUS_ROUNDS):
            current = self._run_doc(run_id)["status"]
            step = rules.run_transition(run_id, current, status)
            if not step.write:
                break
            # guarded by the status the rule judged: a concurrent PATCH makes it match
            # nothing, and the rule judges again against what that PATCH left
            if self._runs.update_one({"_id": run_id, "status": current}, {"$set": {"status": status, "updated_at": now}}).modified_count:
                break
        else:
            raise StoreUnavailable(f"the status of run {run_id!r} kept changing; try again")
        if step.close:
            # the steps are idempotent: repeated by a PATCH to the same status, they complete
            # a close that a crash between them interrupted
            self._close_run_work(run_id, now)
        if generation is not None:
            self._runs.update_one({"_id": run_id}, {"$set": {"generation": generation, "updated_at": now}})
        return self.get_run(run_id)

    def _label_run(self, run_id: str, labels: dict[str, Any]) -> dict[str, Any]:
        # the keys are rules.run_labels' own; the values a sorted list of checked words, a str, a bool
        if self._runs.update_one({"_id": run_id}, {"$set": labels}).matched_count == 0:
            raise NotFound("run", run_id)
        return self.get_run(run_id)

    def _delete_run(self, run_id: str) -> None:
        # the parts first, the run document last: a crash midway leaves the run listed, and
        # deleting it again removes what is left
        self._jobs.delete_many({"run_id": run_id})
        self._evals.delete_many({"run_id": run_id})
        self._mdb.batches.delete_many({"run_id": run_id})
        names = [doc["_id"] for doc in self._mdb.artifacts.find({"run_id": run_id}, {"_id": 1})]
        if names:
            self._mdb.artifact_chunks.delete_many({"artifact": {"$in": names}})
            self._mdb.artifacts.delete_many({"run_id": run_id})
        self._runs.delete_one({"_id": run_id})
        self._problems.pop(run_id, None)
        self._objectives.pop(run_id, None)

"""MongoDB: the legacy API's runs, run numbers and results (``server.store.legacy``)."""

from __future__ import annotations

import json

import pymongo.errors
from modgait.protocol.wire import TrialOutcome
from pymongo import ReturnDocument

from ..errors import NotFound
from ..legacy import (
    LEGACY_WORKER,
    LegacyStore,
    is_legacy_pool,
    legacy_key,
    legacy_pool,
    legacy_run_spec,
)
from .jobs import MongoJobs


class MongoLegacy(MongoJobs, LegacyStore):
    def legacy_run(self, optim_problem: str, optim_run: int, dimension: int) -> str:
        key = legacy_key(optim_problem, optim_run)
        doc = self._runs.find_one({"legacy_key": key}, {"_id": 1})
        if doc is not None:
            return doc["_id"]
        spec = legacy_run_spec(optim_problem, optim_run, dimension)
        try:
            return self._insert_run(spec, pool=legacy_pool(optim_problem), legacy_key=key)["id"]
        except pymongo.errors.DuplicateKeyError:
            return self._runs.find_one({"legacy_key": key}, {"_id": 1})["_id"]

    def legacy_next_run_num(self, optim_problem: str) -> int:
        used = [
            json.loads(doc["legacy_key"])[1]
            for doc in self._runs.find({"pool": legacy_pool(optim_problem)}, {"legacy_key": 1})
        ]
        counters = self._mdb.legacy_counters
        # raise the counter past every used number, then take one: $inc hands each caller
        # a different number even when two ask at once
        counters.update_one({"_id": optim_problem}, {"$max": {"next_run": max([0, *(n + 1 for n in used)])}}, upsert=True)
        doc = counters.find_one_and_update(
            {"_id": optim_problem}, {"$inc": {"next_run": 1}}, return_document=ReturnDocument.BEFORE
        )
        return int(doc["next_run"])

    def legacy_post_result(self, evaluation_id: str, outcome: TrialOutcome) -> None:
        jobs = self._jobs.find({"evaluation_id": evaluation_id}, {"_id": 1, "pool": 1}).sort("trial", 1)
        # only jobs of legacy pools: a v1 evaluation is not a legacy evaluation (forced
        # results must never reach a job a v1 worker holds or will hold)
        ids = [doc["_id"] for doc in jobs if is_legacy_pool(doc["pool"])]
        if not ids:
            raise NotFound("evaluation", evaluation_id)
        for job_id in ids:
            self._apply_result(job_id, LEGACY_WORKER, "", outcome, force=True)  # no secret: forced

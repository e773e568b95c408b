"""MongoDB: the client, the collections, the caches and the steps every section shares.

The sections (runs, evaluations, jobs, artifacts, legacy) each derive from ``MongoBase``
and call one another only through what it defines here, so every call is typed.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from typing import Any

import pymongo
import pymongo.errors
from modgait.protocol.status import (
    CLOSING_RUN_STATUSES,
    OPEN_STATUSES,
    EvalStatus,
    RunStatus,
    TrialStatus,
)

from .. import rules
from ..base import Store
from ..errors import NotFound, StoreUnavailable
from ..ids import new_id
from ..records import run_record
from .documents import as_row, insert_ignoring_duplicates, job_docs

STAGING_GRACE_S = 30.0  # a post this old whose evaluations still lack jobs has died
BEST_RETRIES = 100  # compare-and-set rounds of one best update (each lost round: a better best)

log = logging.getLogger("modgait.store")

ASC, DESC = pymongo.ASCENDING, pymongo.DESCENDING

INDEXES: dict[str, list[tuple[list[tuple[str, int]], dict[str, Any]]]] = {
    "runs": [
        ([("created_at", DESC), ("_id", DESC)], {}),
        ([("status", ASC), ("created_at", DESC), ("_id", DESC)], {}),
        ([("validates", ASC), ("created_at", ASC)], {"sparse": True}),  # only validation runs have it
        ([("validation_key", ASC)], {"unique": True, "sparse": True}),
        ([("legacy_key", ASC)], {"unique": True, "sparse": True}),
        ([("tags", ASC)], {"sparse": True}),  # GET /runs?tag= (only labelled runs have tags)
    ],
    "evaluations": [
        ([("run_id", ASC), ("idx", ASC)], {"unique": True}),
        ([("run_id", ASC), ("generation", ASC), ("fitness", ASC)], {}),
        ([("run_id", ASC), ("fitness", DESC), ("idx", ASC)], {}),
        ([("run_id", ASC), ("status", ASC)], {}),
        ([("staging", ASC)], {"sparse": True}),  # only evaluations of a post in progress
    ],
    "jobs": [
        # the claim order (jobs._CLAIM_ORDER)
        ([("pool", ASC), ("status", ASC), ("created_at", ASC), ("round", ASC), ("idx", ASC), ("trial", ASC)], {}),
        ([("run_id", ASC), ("status", ASC), ("created_at", ASC), ("round", ASC), ("idx", ASC), ("trial", ASC)], {}),
        ([("status", ASC), ("lease_expires_at", ASC)], {}),
        ([("evaluation_id", ASC), ("trial", ASC)], {}),
        # the leases a worker or a client address holds (the claim caps count them)
        ([("status", ASC), ("worker_id", ASC)], {}),
        ([("status", ASC), ("client_addr", ASC)], {}),
    ],
    "workers": [([("last_seen", DESC), ("_id", ASC)], {})],  # GET /workers pages, the pruning
    "artifacts": [([("run_id", ASC)], {})],  # a run's artifacts (the quota check)
    "artifact_chunks": [([("artifact", ASC), ("version", ASC), ("n", ASC)], {})],
}


class MongoBase(Store):
    """Store in a MongoDB database.

    Args:
        client: a ``pymongo.MongoClient`` (or ``mongomock.MongoClient``).
        db_name: the database to use.
    """

    def __init__(self, client: Any, db_name: str, *, url: str = "", **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.url = url
        self._client = client
        # primary reads whatever the URL says: a claim reads the evaluations it just
        # marked running, and a secondary may not have them yet (read-your-writes)
        self._mdb = client.get_database(db_name, read_preference=pymongo.ReadPreference.PRIMARY)
        self._problems: dict[str, str] = {}  # a run's problem never changes
        self._objectives: dict[str, tuple[str, ...]] = {}  # nor its objectives (rules.objective_names)
        self._next_sweep = 0.0
        try:
            for coll, specs in INDEXES.items():
                for keys, opts in specs:
                    self._mdb[coll].create_index(keys, **opts)
        except pymongo.errors.PyMongoError as exc:
            raise StoreUnavailable(f"cannot reach MongoDB: {type(exc).__name__}") from exc

    @property
    def _runs(self) -> Any:
        return self._mdb.runs

    @property
    def _evals(self) -> Any:
        return self._mdb.evaluations

    @property
    def _jobs(self) -> Any:
        return self._mdb.jobs

    def ping(self) -> None:
        self._mdb.command("ping")

    def close(self) -> None:
        self._client.close()

    # ------------------------------------------------------------------ runs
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
        self._jobs.update_many(open_, {"$set": {"status": TrialStatus.CANCELLED.value, "finished_at": now}})
        self._evals.update_many(open_, {"$set": {"status": EvalStatus.CANCELLED.value, "updated_at": now, "finished_at": now}})

    def _check_run(self, run_id: str) -> None:
        if self._runs.count_documents({"_id": run_id}, limit=1) == 0:
            raise NotFound("run", run_id)

    def _insert_run(self, spec: dict[str, Any], *, pool: str, legacy_key: str | None) -> dict[str, Any]:
        now = self.clock()
        doc: dict[str, Any] = {
            "_id": new_id(),
            "name": spec["name"],
            "status": RunStatus.CREATED.value,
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
            # server-made "kind:name" strings (never user keys); a list, so claims query it
            "requires": sorted(spec.get("requires") or []),
            "environment": None if spec.get("environment") is None else json.dumps(spec["environment"]),
        }
        if legacy_key is not None:
            doc["legacy_key"] = legacy_key  # only legacy runs carry it (sparse unique index)
        if spec.get("validates"):  # only validation runs carry these (sparse indexes, the key unique)
            doc["validates"], doc["validation_key"] = spec["validates"], spec["validation_key"]
        self._runs.insert_one(doc)
        return self._run_records([doc])[0]

    def _is_closing(self, run_id: str) -> bool:
        return self._runs.find_one({"_id": run_id}, {"status": 1})["status"] in CLOSING_RUN_STATUSES

    def _offer_best(self, run_id: str, evaluation_id: str, idx: int, fitness: float, now: float) -> None:
        """Make a done evaluation the run's best if ``rules.is_better`` says so: a
        compare-and-set on the best it judged against, so concurrent finishers converge on
        the same best whatever order they finished in (a lost round means another best was
        set: judge again against it)."""
        for _ in range(BEST_RETRIES):
            run = self._runs.find_one({"_id": run_id}, {"best_eval": 1, "best_fitness": 1, "best_idx": 1})
            best = None if run.get("best_fitness") is None else (run["best_fitness"], run["best_idx"])
            if not rules.is_better(fitness, idx, best):
                return
            res = self._runs.update_one(
                {"_id": run_id, "best_eval": run.get("best_eval")},
                {"$set": {"best_eval": evaluation_id, "best_idx": idx, "best_fitness": fitness, "updated_at": now}},
            )
            if res.modified_count:
                return
        raise StoreUnavailable(f"the best of run {run_id!r} kept changing; try again")

    # ----------------------------------------------------------- maintenance
    def _repair_staged(self, now: float) -> None:
        """Give their jobs to evaluations left without them by a post that died between
        inserting the evaluations and their jobs (a server killed mid-request): otherwise
        they would stay pending forever. Job ids and seeds are derived, so this inserts
        exactly the missing ones, even alongside a post still in flight."""
        cutoff = now - STAGING_GRACE_S
        for doc in list(self._evals.find({"staging": True, "created_at": {"$lt": cutoff}}).limit(100)):
            run = self._runs.find_one({"_id": doc["run_id"]})
            if run is not None and doc["status"] in OPEN_STATUSES and run["status"] not in CLOSING_RUN_STATUSES:
                insert_ignoring_duplicates(self._jobs, job_docs(run, doc["_id"], doc["idx"], doc["created_at"],
                                                                doc.get("prune_below")))
                if self._is_closing(run["_id"]):
                    self._close_run_work(run["_id"], now)
            self._evals.update_one({"_id": doc["_id"]}, {"$unset": {"staging": ""}})
            log.warning("evaluation repaired evaluation=%s run=%s (its post was interrupted)", doc["_id"], doc["run_id"])


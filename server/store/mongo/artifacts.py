"""MongoDB: artifacts (in chunks, below the 16 MB document limit) and legacy bookkeeping."""

from __future__ import annotations

import json
from typing import Any

import pymongo.errors
from bson import Binary
from pymongo import ReturnDocument

from ..common import legacy_key, legacy_pool, legacy_run_spec, new_id
from ..errors import NotFound
from ..records import artifact_record

CHUNK_BYTES = 4 * 1024 * 1024


class ArtifactsMixin:
    """Needs ``EvaluationsMixin._check_run`` and ``RunsMixin._insert_run``."""

    _runs: Any
    _jobs: Any
    _mdb: Any
    clock: Any

    def put_artifact(self, run_id: str, name: str, content_type: str, data: bytes) -> dict[str, Any]:
        self._check_run(run_id)  # type: ignore[attr-defined]
        now = self.clock()
        art_id = f"{run_id}/{name}"
        version = new_id()
        chunks = [
            {"_id": f"{art_id}#{version}#{n}", "artifact": art_id, "version": version, "n": n,
             "data": Binary(data[start : start + CHUNK_BYTES])}
            for n, start in enumerate(range(0, max(len(data), 1), CHUNK_BYTES))
        ]  # fmt: skip
        # new chunks first, then the metadata points at them, then old chunks go: a reader
        # sees the old or the new artifact, never a mix
        self._mdb.artifact_chunks.insert_many(chunks)
        meta = {"run_id": run_id, "name": name, "content_type": content_type, "size": len(data),
                "created_at": now, "version": version}  # fmt: skip
        self._mdb.artifacts.replace_one({"_id": art_id}, meta, upsert=True)
        self._mdb.artifact_chunks.delete_many({"artifact": art_id, "version": {"$ne": version}})
        return artifact_record(meta)

    def get_artifact(self, run_id: str, name: str) -> tuple[dict[str, Any], bytes]:
        self._check_run(run_id)  # type: ignore[attr-defined]
        art_id = f"{run_id}/{name}"
        meta = self._mdb.artifacts.find_one({"_id": art_id})
        if meta is None:
            raise NotFound("artifact", name)
        parts = self._mdb.artifact_chunks.find({"artifact": art_id, "version": meta["version"]}).sort("n", 1)
        return artifact_record(meta), b"".join(bytes(part["data"]) for part in parts)

    def list_artifacts(self, run_id: str) -> list[dict[str, Any]]:
        self._check_run(run_id)  # type: ignore[attr-defined]
        return [artifact_record(doc) for doc in self._mdb.artifacts.find({"run_id": run_id}).sort("name", 1)]

    # ----------------------------------------------------------- legacy
    def legacy_run(self, optim_problem: str, optim_run: int, dimension: int) -> str:
        key = legacy_key(optim_problem, optim_run)
        doc = self._runs.find_one({"legacy_key": key}, {"_id": 1})
        if doc is not None:
            return doc["_id"]
        spec = legacy_run_spec(optim_problem, optim_run, dimension)
        try:
            return self._insert_run(spec, pool=legacy_pool(optim_problem), legacy_key=key)["id"]  # type: ignore[attr-defined]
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

    def job_ids_of(self, evaluation_id: str) -> list[str]:
        ids = [doc["_id"] for doc in self._jobs.find({"evaluation_id": evaluation_id}, {"_id": 1}).sort("trial", 1)]
        if not ids:
            raise NotFound("evaluation", evaluation_id)
        return ids

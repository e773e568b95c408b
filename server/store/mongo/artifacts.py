"""MongoDB: artifacts (in chunks, below the 16 MB document limit)."""

from __future__ import annotations

from typing import Any

from bson import Binary

from .. import rules
from ..errors import NotFound
from ..ids import new_id
from ..records import artifact_record
from .base import MongoBase

CHUNK_BYTES = 4 * 1024 * 1024


class MongoArtifacts(MongoBase):
    def put_artifact(self, run_id: str, name: str, content_type: str, data: bytes) -> dict[str, Any]:
        self._check_run(run_id)
        # read before the write: two puts racing may each see the other's absent, so on
        # MongoDB the quota can be passed by what concurrent puts add at once
        stored = [(doc["name"], doc["size"]) for doc in self._mdb.artifacts.find({"run_id": run_id}, {"name": 1, "size": 1})]
        rules.check_artifact_quota(run_id, name, len(data), stored,
                                   max_bytes=self.max_run_artifact_bytes, max_count=self.max_run_artifacts)  # fmt: skip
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
        self._check_run(run_id)
        art_id = f"{run_id}/{name}"
        meta = self._mdb.artifacts.find_one({"_id": art_id})
        if meta is None:
            raise NotFound("artifact", name)
        parts = self._mdb.artifact_chunks.find({"artifact": art_id, "version": meta["version"]}).sort("n", 1)
        return artifact_record(meta), b"".join(bytes(part["data"]) for part in parts)

    def list_artifacts(self, run_id: str) -> list[dict[str, Any]]:
        self._check_run(run_id)
        return [artifact_record(doc) for doc in self._mdb.artifacts.find({"run_id": run_id}).sort("name", 1)]

"""SQLite: artifacts (blobs in the database file)."""

from __future__ import annotations

import sqlite3
from typing import Any

from .. import rules
from ..errors import NotFound
from ..records import artifact_record
from .base import SqliteBase


class SqliteArtifacts(SqliteBase):
    def put_artifact(self, run_id: str, name: str, content_type: str, data: bytes) -> dict[str, Any]:
        now = self.clock()
        with self._db.write() as conn:
            self._check_run(conn, run_id)
            stored = conn.execute("SELECT name, size FROM artifacts WHERE run_id = ?", (run_id,)).fetchall()
            rules.check_artifact_quota(run_id, name, len(data), [(row["name"], row["size"]) for row in stored],
                                       max_bytes=self.max_run_artifact_bytes, max_count=self.max_run_artifacts)  # fmt: skip
            conn.execute(
                "INSERT INTO artifacts (run_id, name, content_type, size, data, created_at) VALUES (?, ?, ?, ?, ?, ?)"
                " ON CONFLICT (run_id, name) DO UPDATE SET content_type = excluded.content_type,"
                " size = excluded.size, data = excluded.data, created_at = excluded.created_at",
                (run_id, name, content_type, len(data), sqlite3.Binary(data), now),
            )
        return artifact_record({"name": name, "content_type": content_type, "size": len(data), "created_at": now})

    def get_artifact(self, run_id: str, name: str) -> tuple[dict[str, Any], bytes]:
        with self._db.read() as conn:
            self._check_run(conn, run_id)
            row = conn.execute("SELECT * FROM artifacts WHERE run_id = ? AND name = ?", (run_id, name)).fetchone()
        if row is None:
            raise NotFound("artifact", name)
        return artifact_record(dict(row)), bytes(row["data"])

    def list_artifacts(self, run_id: str) -> list[dict[str, Any]]:
        with self._db.read() as conn:
            self._check_run(conn, run_id)
            rows = conn.execute(
                "SELECT name, content_type, size, created_at FROM artifacts WHERE run_id = ? ORDER BY name", (run_id,)
            ).fetchall()
        return [artifact_record(dict(row)) for row in rows]

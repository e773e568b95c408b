"""SQLite: artifacts (blobs in the database file) and the legacy API's run bookkeeping."""

from __future__ import annotations

import json
import sqlite3
from typing import Any

from ..common import legacy_key, legacy_pool, legacy_run_spec
from ..errors import NotFound
from ..records import artifact_record
from .connection import Database


class ArtifactsMixin:
    """Needs ``EvaluationsMixin._check_run`` and ``RunsMixin._insert_run``."""

    _db: Database
    clock: Any

    def put_artifact(self, run_id: str, name: str, content_type: str, data: bytes) -> dict[str, Any]:
        now = self.clock()
        with self._db.write() as conn:
            self._check_run(conn, run_id)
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

    # ----------------------------------------------------------- legacy
    def legacy_run(self, optim_problem: str, optim_run: int, dimension: int) -> str:
        key = legacy_key(optim_problem, optim_run)
        row = self._db.conn().execute("SELECT id FROM runs WHERE legacy_key = ?", (key,)).fetchone()
        if row is not None:
            return row["id"]
        spec = legacy_run_spec(optim_problem, optim_run, dimension)
        try:
            return self._insert_run(spec, pool=legacy_pool(optim_problem), legacy_key=key)["id"]  # type: ignore[attr-defined]
        except sqlite3.IntegrityError:
            # another request created it between our SELECT and INSERT
            return self._db.conn().execute("SELECT id FROM runs WHERE legacy_key = ?", (key,)).fetchone()["id"]

    def legacy_next_run_num(self, optim_problem: str) -> int:
        with self._db.write() as conn:
            used = [
                json.loads(key)[1]
                for (key,) in conn.execute(
                    "SELECT legacy_key FROM runs WHERE pool = ? AND legacy_key IS NOT NULL", (legacy_pool(optim_problem),)
                )
            ]
            row = conn.execute("SELECT next_run FROM legacy_counters WHERE optim_problem = ?", (optim_problem,)).fetchone()
            number = max([row["next_run"] if row else 0, *(n + 1 for n in used)])
            conn.execute(
                "INSERT INTO legacy_counters (optim_problem, next_run) VALUES (?, ?)"
                " ON CONFLICT (optim_problem) DO UPDATE SET next_run = excluded.next_run",
                (optim_problem, number + 1),
            )
        return number

    def job_ids_of(self, evaluation_id: str) -> list[str]:
        rows = self._db.conn().execute(
            "SELECT id FROM jobs WHERE evaluation_id = ? ORDER BY trial", (evaluation_id,)
        ).fetchall()
        if not rows:
            raise NotFound("evaluation", evaluation_id)
        return [row["id"] for row in rows]

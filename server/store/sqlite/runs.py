"""SQLite: runs."""

from __future__ import annotations

import json
import sqlite3
from typing import Any

from modgait.protocol.status import OPEN_STATUSES, EvalStatus, TrialStatus

from .. import rules
from ..base import Page
from ..cursors import RUN_CURSOR, decode_cursor, run_cursor
from ..ids import DEFAULT_POOL
from .base import SqliteBase

# the open statuses as an SQL list: ('pending', 'running')
_OPEN = ", ".join(f"'{status}'" for status in OPEN_STATUSES)


def close_run_work(conn: sqlite3.Connection, run_id: str, now: float) -> None:
    """Cancel a closing run's open jobs and evaluations (inside the caller's transaction).

    Nobody should spend time on trials of a closed run: a worker still holding one is told
    ``lease_lost`` at its next heartbeat and its result is answered ``accepted: false``;
    and a task manager waiting for the evaluations gets them at once, as ``cancelled``.
    """
    conn.execute(
        f"UPDATE jobs SET status = '{TrialStatus.CANCELLED}', finished_at = ? WHERE run_id = ? AND status IN ({_OPEN})",
        (now, run_id),
    )
    conn.execute(
        f"UPDATE evaluations SET status = '{EvalStatus.CANCELLED}', updated_at = ?, finished_at = ?"
        f" WHERE run_id = ? AND status IN ({_OPEN})",
        (now, now, run_id),
    )


class SqliteRuns(SqliteBase):
    def create_run(self, spec: dict[str, Any]) -> dict[str, Any]:
        return self._insert_run(spec, pool=DEFAULT_POOL, legacy_key=None)

    def _insert_validation(self, spec: dict[str, Any]) -> tuple[dict[str, Any], bool]:
        # the look-up and the insert in one write transaction: a concurrent twin waits, then finds it
        with self._db.write() as conn:
            row = conn.execute("SELECT id FROM runs WHERE validation_key = ?", (spec["validation_key"],)).fetchone()
            created = row is None
            run_id = self._insert_run_row(conn, spec, DEFAULT_POOL, None) if created else row["id"]
            return self._run_records(conn, [self._run_row(conn, run_id)])[0], created

    def _find_validation(self, key: str) -> dict[str, Any] | None:
        with self._db.read() as conn:
            rows = conn.execute("SELECT * FROM runs WHERE validation_key = ?", (key,)).fetchall()
            return self._run_records(conn, rows)[0] if rows else None

    def _validation_runs(self, run_id: str) -> list[dict[str, Any]]:
        with self._db.read() as conn:
            self._check_run(conn, run_id)
            rows = conn.execute("SELECT * FROM runs WHERE validates = ? ORDER BY created_at, id", (run_id,)).fetchall()
            return self._run_records(conn, rows)

    def get_run(self, run_id: str) -> dict[str, Any]:
        with self._db.read() as conn:
            return self._run_records(conn, [self._run_row(conn, run_id)])[0]

    def list_runs(
        self,
        *,
        status: str | None = None,
        limit: int = 100,
        cursor: str | None = None,
        tag: str | None = None,
        include_archived: bool = True,
    ) -> Page:
        where: list[str] = []
        args: list[Any] = []
        if status is not None:
            where.append("status = ?")
            args.append(status)
        if tag is not None:
            where.append("EXISTS (SELECT 1 FROM json_each(runs.tags) WHERE json_each.value = ?)")
            args.append(rules.check_tag_filter(tag))
        if not include_archived:
            where.append("archived = 0")
        if cursor is not None:
            state = decode_cursor(cursor, RUN_CURSOR)
            where.append("(created_at < ? OR (created_at = ? AND id < ?))")
            args += [state["t"], state["t"], state["id"]]
        sql = "SELECT * FROM runs"
        if where:
            sql += " WHERE " + " AND ".join(where)
        sql += " ORDER BY created_at DESC, id DESC LIMIT ?"
        args.append(limit + 1)
        with self._db.read() as conn:
            rows = conn.execute(sql, args).fetchall()
            more = len(rows) > limit
            rows = rows[:limit]
            records = self._run_records(conn, rows)
        return records, run_cursor(rows[-1]["created_at"], rows[-1]["id"]) if more else None

    def update_run(self, run_id: str, *, status: str | None = None, generation: int | None = None) -> dict[str, Any]:
        now = self.clock()
        with self._db.write() as conn:
            step = rules.run_transition(run_id, self._run_row(conn, run_id)["status"], status)
            if step.write:
                conn.execute("UPDATE runs SET status = ?, updated_at = ? WHERE id = ?", (status, now, run_id))
            if step.close:
                close_run_work(conn, run_id, now)
            if generation is not None:
                conn.execute("UPDATE runs SET generation = ?, updated_at = ? WHERE id = ?", (generation, now, run_id))
            return self._run_records(conn, [self._run_row(conn, run_id)])[0]

    def _label_run(self, run_id: str, labels: dict[str, Any]) -> dict[str, Any]:
        stored = {"tags": json.dumps(labels["tags"]) if "tags" in labels else None,
                  "note": labels.get("note"), "archived": int(labels["archived"]) if "archived" in labels else None}
        # the column names are this code's own (the keys of rules.run_labels), never the caller's
        columns = [name for name in ("tags", "note", "archived") if name in labels]
        with self._db.write() as conn:
            self._check_run(conn, run_id)
            conn.execute(f"UPDATE runs SET {', '.join(f'{c} = ?' for c in columns)} WHERE id = ?",
                         [stored[c] for c in columns] + [run_id])  # fmt: skip
            return self._run_records(conn, [self._run_row(conn, run_id)])[0]

    def _delete_run(self, run_id: str) -> None:
        # one transaction: the run and all of it go at once, or (a crash) none of it
        with self._db.write() as conn:
            for table in ("jobs", "evaluations", "batches", "artifacts"):
                conn.execute(f"DELETE FROM {table} WHERE run_id = ?", (run_id,))
            conn.execute("DELETE FROM runs WHERE id = ?", (run_id,))

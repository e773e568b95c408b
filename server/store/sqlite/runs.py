"""SQLite: runs."""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Sequence
from typing import Any

from ..common import (
    CLOSING_RUN_STATUSES,
    DEFAULT_POOL,
    RUN_CURSOR,
    TERMINAL_RUN_STATUSES,
    decode_cursor,
    encode_cursor,
    new_id,
    refuse_restart,
)
from ..errors import Conflict, NotFound
from ..records import run_record
from .connection import Database


def close_run_work(conn: sqlite3.Connection, run_id: str, now: float) -> None:
    """Cancel a closing run's open jobs and evaluations (inside the caller's transaction).

    Nobody should spend time on trials of a closed run: a worker still holding one is told
    ``lease_lost`` at its next heartbeat and its result is answered ``accepted: false``;
    and a task manager waiting for the evaluations gets them at once, as ``cancelled``.
    """
    conn.execute(
        "UPDATE jobs SET status = 'cancelled', finished_at = ? WHERE run_id = ? AND status IN ('pending', 'running')",
        (now, run_id),
    )
    conn.execute(
        "UPDATE evaluations SET status = 'cancelled', updated_at = ?, finished_at = ?"
        " WHERE run_id = ? AND status IN ('pending', 'running')",
        (now, now, run_id),
    )


class RunsMixin:
    _db: Database
    clock: Any

    def _run_row(self, conn: sqlite3.Connection, run_id: str) -> sqlite3.Row:
        row = conn.execute("SELECT * FROM runs WHERE id = ?", (run_id,)).fetchone()
        if row is None:
            raise NotFound("run", run_id)
        return row

    def _run_records(self, conn: sqlite3.Connection, rows: Sequence[sqlite3.Row]) -> list[dict[str, Any]]:
        """Runs with their evaluation counts and best params, in two queries for any number."""
        if not rows:
            return []
        ids = [row["id"] for row in rows]
        marks = ",".join("?" * len(ids))
        counts: dict[str, dict[str, int]] = {run_id: {} for run_id in ids}
        for run_id, status, n in conn.execute(
            f"SELECT run_id, status, COUNT(*) FROM evaluations WHERE run_id IN ({marks}) GROUP BY run_id, status",
            ids,
        ):
            counts[run_id][status] = n
        best_ids = [row["best_eval"] for row in rows if row["best_eval"]]
        best_params: dict[str, list[float]] = {}
        if best_ids:
            bmarks = ",".join("?" * len(best_ids))
            for eid, params in conn.execute(f"SELECT id, params FROM evaluations WHERE id IN ({bmarks})", best_ids):
                best_params[eid] = json.loads(params)
        return [run_record(dict(row), counts[row["id"]], best_params.get(row["best_eval"])) for row in rows]

    def create_run(self, spec: dict[str, Any]) -> dict[str, Any]:
        return self._insert_run(spec, pool=DEFAULT_POOL, legacy_key=None)

    def _insert_run(self, spec: dict[str, Any], *, pool: str, legacy_key: str | None) -> dict[str, Any]:
        now = self.clock()
        run_id = new_id()
        with self._db.write() as conn:
            conn.execute(
                "INSERT INTO runs (id, name, status, problem, dimension, algorithm, budget, trials,"
                " aggregate, seed, pool, legacy_key, created_at, updated_at)"
                " VALUES (?, ?, 'created', ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    run_id,
                    spec["name"],
                    json.dumps(spec["problem"]),
                    int(spec["dimension"]),
                    json.dumps(spec["algorithm"]),
                    json.dumps(spec["budget"]),
                    int(spec["trials"]),
                    spec["aggregate"],
                    int(spec["seed"]),
                    pool,
                    legacy_key,
                    now,
                    now,
                ),
            )
            return self._run_records(conn, [self._run_row(conn, run_id)])[0]

    def get_run(self, run_id: str) -> dict[str, Any]:
        with self._db.read() as conn:
            return self._run_records(conn, [self._run_row(conn, run_id)])[0]

    def list_runs(self, *, status: str | None = None, limit: int = 100, cursor: str | None = None):
        where, args = [], []
        if status is not None:
            where.append("status = ?")
            args.append(status)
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
        next_cursor = encode_cursor({"t": rows[-1]["created_at"], "id": rows[-1]["id"]}) if more else None
        return records, next_cursor

    def update_run(self, run_id: str, *, status: str | None = None, generation: int | None = None):
        now = self.clock()
        with self._db.write() as conn:
            row = self._run_row(conn, run_id)
            if status is not None and status != row["status"]:
                refuse_restart(run_id, row["status"], status)
                if row["status"] in TERMINAL_RUN_STATUSES:
                    raise Conflict("run_closed", f"run {run_id!r} is {row['status']}; its status cannot change")
                conn.execute("UPDATE runs SET status = ?, updated_at = ? WHERE id = ?", (status, now, run_id))
                if status in CLOSING_RUN_STATUSES:
                    close_run_work(conn, run_id, now)
            if generation is not None:
                conn.execute("UPDATE runs SET generation = ?, updated_at = ? WHERE id = ?", (generation, now, run_id))
            return self._run_records(conn, [self._run_row(conn, run_id)])[0]

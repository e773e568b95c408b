"""SQLite: the connection, the caches and the queries every section of the backend shares.

The sections (runs, evaluations, jobs, artifacts, legacy) each derive from ``SqliteBase``
and call one another only through what it defines here, so every call is typed.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Sequence
from typing import Any

from modgait.protocol.status import RunStatus

from .. import rules
from ..base import Store
from ..errors import NotFound, StoreUnavailable
from ..ids import new_id
from ..records import run_record
from .connection import Database


class SqliteBase(Store):
    """Store in one SQLite file (WAL mode; safe for several processes on one machine).

    Args:
        path: the database file (created with its folder if missing).
        busy_timeout_ms: how long a writer waits for the write lock before the request
            fails with ``StoreUnavailable`` (503).
    """

    def __init__(self, path: str, *, busy_timeout_ms: int = 10_000, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.path = path
        self.url = f"sqlite:///{path}"
        # (run id, column) -> a column of a run that never changes (see SqliteJobs._run_constant)
        self._constants: dict[tuple[str, str], str] = {}
        # run id -> its objectives (rules.objective_names of its problem), for every result
        self._objectives: dict[str, tuple[str, ...]] = {}
        try:
            self._db = Database(path, busy_timeout_ms=busy_timeout_ms)
        except sqlite3.Error as exc:
            raise StoreUnavailable(f"cannot open SQLite database {path!r}: {exc}") from exc

    def ping(self) -> None:
        self._db.conn().execute("SELECT 1").fetchone()

    def close(self) -> None:
        self._db.close()

    # ------------------------------------------------------------------ runs
    def _run_row(self, conn: sqlite3.Connection, run_id: str) -> sqlite3.Row:
        row = conn.execute("SELECT * FROM runs WHERE id = ?", (run_id,)).fetchone()
        if row is None:
            raise NotFound("run", run_id)
        return row

    def _check_run(self, conn: sqlite3.Connection, run_id: str) -> None:
        if conn.execute("SELECT 1 FROM runs WHERE id = ?", (run_id,)).fetchone() is None:
            raise NotFound("run", run_id)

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

    def _insert_run(self, spec: dict[str, Any], *, pool: str, legacy_key: str | None) -> dict[str, Any]:
        with self._db.write() as conn:
            return self._run_records(conn, [self._run_row(conn, self._insert_run_row(conn, spec, pool, legacy_key))])[0]

    def _insert_run_row(self, conn: sqlite3.Connection, spec: dict[str, Any], pool: str, legacy_key: str | None) -> str:
        now = self.clock()
        run_id = new_id()
        conn.execute(
            "INSERT INTO runs (id, name, status, problem, dimension, algorithm, budget, trials,"
            " aggregate, seed, pool, legacy_key, created_at, updated_at, requires, environment, validates, validation_key)"
            f" VALUES (?, ?, '{RunStatus.CREATED}', ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                run_id, spec["name"], json.dumps(spec["problem"]), int(spec["dimension"]),
                json.dumps(spec["algorithm"]), json.dumps(spec["budget"]), int(spec["trials"]),
                spec["aggregate"], int(spec["seed"]), pool, legacy_key, now, now,
                json.dumps(sorted(spec.get("requires") or [])),
                None if spec.get("environment") is None else json.dumps(spec["environment"]),
                spec.get("validates"), spec.get("validation_key"),
            ),
        )  # fmt: skip
        return run_id

    def _current_best(self, conn: sqlite3.Connection, run_id: str) -> tuple[float, int] | None:
        """A run's best as ``rules.is_better`` takes it: (fitness, index), or None."""
        row = conn.execute(
            "SELECT runs.best_fitness, evaluations.idx FROM runs LEFT JOIN evaluations ON evaluations.id = runs.best_eval"
            " WHERE runs.id = ?",
            (run_id,),
        ).fetchone()
        return None if row["best_fitness"] is None else (row["best_fitness"], row["idx"])

    def _offer_best(self, conn: sqlite3.Connection, run_id: str, evaluation_id: str, idx: int, fitness: float, now: float) -> None:
        """Make a done evaluation the run's best if ``rules.is_better`` says so (inside the
        caller's transaction, which holds the write lock: the read and the write are one)."""
        if rules.is_better(fitness, idx, self._current_best(conn, run_id)):
            conn.execute(
                "UPDATE runs SET best_eval = ?, best_fitness = ?, updated_at = ? WHERE id = ?",
                (evaluation_id, fitness, now, run_id),
            )

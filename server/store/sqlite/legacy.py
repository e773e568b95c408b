"""SQLite: the legacy API's runs, run numbers and results (``server.store.legacy``)."""

from __future__ import annotations

import json
import sqlite3

from modgait.protocol.wire import TrialOutcome

from ..errors import NotFound
from ..legacy import (
    LEGACY_POOL_LIKE,
    LEGACY_WORKER,
    LegacyStore,
    legacy_key,
    legacy_pool,
    legacy_run_spec,
)
from .jobs import SqliteJobs


class SqliteLegacy(SqliteJobs, LegacyStore):
    def legacy_run(self, optim_problem: str, optim_run: int, dimension: int) -> str:
        key = legacy_key(optim_problem, optim_run)
        row = self._db.conn().execute("SELECT id FROM runs WHERE legacy_key = ?", (key,)).fetchone()
        if row is not None:
            return row["id"]
        spec = legacy_run_spec(optim_problem, optim_run, dimension)
        try:
            return self._insert_run(spec, pool=legacy_pool(optim_problem), legacy_key=key)["id"]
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

    def legacy_post_result(self, evaluation_id: str, outcome: TrialOutcome) -> None:
        now = self.clock()
        with self._db.write() as conn:
            # only jobs of legacy pools: a v1 evaluation is not a legacy evaluation (forced
            # results must never reach a job a v1 worker holds or will hold)
            ids = [row["id"] for row in conn.execute(
                "SELECT id FROM jobs WHERE evaluation_id = ? AND pool LIKE ? ORDER BY trial",
                (evaluation_id, LEGACY_POOL_LIKE))]  # fmt: skip
            if not ids:
                raise NotFound("evaluation", evaluation_id)
            tally = {"done": 0, "failed": 0}
            posts = [(job_id, "", outcome) for job_id in ids]  # no secret: forced (legacy workers have none)
            for change in self._apply_results(conn, now, LEGACY_WORKER, posts, force=True):
                assert not isinstance(change, Exception)  # the jobs exist, and force takes any holder
                if change is not None:
                    tally = {key: n + change.tally[key] for key, n in tally.items()}
            if tally["done"] or tally["failed"]:
                self._touch_worker(conn, LEGACY_WORKER, now, **tally)

"""SQLite: evaluations, batches, history and export."""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterable, Iterator, Sequence
from typing import Any

from modgait.protocol.seeds import derive_seed
from modgait.protocol.status import EvalStatus, TrialStatus

from .. import rules
from ..aggregates import finite_stats
from ..base import Batch
from ..errors import require_found
from ..ids import job_id_for, new_id
from ..listing import EvalListing, Phase
from ..records import evaluation_record
from .base import SqliteBase

_EVAL_COLS = "id, run_id, generation, idx, params, status, fitness, upper_bound, prune_below, created_at, finished_at"
_TRIAL_COLS = "id, evaluation_id, trial, seed, status, attempt, worker_id, fitness, error, wall_time_s, started_at, finished_at"


class SqliteEvaluations(SqliteBase):
    # ------------------------------------------------------------ helpers
    def _eval_records(
        self, conn: sqlite3.Connection, rows: Sequence[sqlite3.Row], with_metrics: bool = True
    ) -> list[dict[str, Any]]:
        if not rows:
            return []
        cols = f"{_TRIAL_COLS}, metrics" if with_metrics else _TRIAL_COLS
        ids = [row["id"] for row in rows]
        trials: dict[str, list[dict[str, Any]]] = {eid: [] for eid in ids}
        # chunks keep us below SQLite's bound-parameter limit
        for start in range(0, len(ids), 500):
            part = ids[start : start + 500]
            marks = ",".join("?" * len(part))
            for job in conn.execute(f"SELECT {cols} FROM jobs WHERE evaluation_id IN ({marks})", part):
                trials[job["evaluation_id"]].append(dict(job))
        out = []
        for row in rows:
            ev = dict(row)
            ev["params"] = json.loads(ev["params"])
            out.append(evaluation_record(ev, trials[ev["id"]], with_metrics))
        return out

    # ----------------------------------------------------------- writes
    def _add_evaluations(self, batch: Batch) -> tuple[list[str], bool]:
        with self._db.write() as conn:
            run = self._run_row(conn, batch.run_id)
            seen = None
            if batch.batch_key is not None:
                seen = conn.execute(
                    "SELECT ids, params_hash FROM batches WHERE run_id = ? AND batch_key = ?", (batch.run_id, batch.batch_key)
                ).fetchone()
            rules.check_batch(
                batch.run_id, run_status=run["status"], dimension=run["dimension"], params=batch.params,
                batch_key=batch.batch_key, seen_hash=seen["params_hash"] if seen is not None else None, digest=batch.digest,
                aggregate_name=run["aggregate"], prune_below=batch.prune_below,
            )  # fmt: skip
            if seen is not None:
                return json.loads(seen["ids"]), False
            return self._insert_batch(conn, run, batch), True

    def _insert_batch(self, conn: sqlite3.Connection, run: sqlite3.Row, batch: Batch) -> list[str]:
        now = self.clock()
        start, run_id = run["next_index"], batch.run_id
        ids = [new_id() for _ in batch.params]
        conn.executemany(
            "INSERT INTO evaluations (id, run_id, generation, idx, params, status, batch_key, prune_below, created_at,"
            f" updated_at) VALUES (?, ?, ?, ?, ?, '{EvalStatus.PENDING}', ?, ?, ?, ?)",
            [
                (eid, run_id, batch.generation, start + i, json.dumps([float(x) for x in row]), batch.batch_key,
                 batch.prune_below, now, now)
                for i, (eid, row) in enumerate(zip(ids, batch.params, strict=True))
            ],
        )
        # claims take jobs in the order of their rows: a pruning batch's trial by trial
        # (Store.add_evaluations), any other's evaluation by evaluation
        order = rules.claim_order(len(ids), run["trials"], batch.prune_below)
        conn.executemany(
            f"INSERT INTO jobs (id, run_id, evaluation_id, trial, seed, pool, status) VALUES (?, ?, ?, ?, ?, ?, '{TrialStatus.PENDING}')",
            [(job_id_for(ids[i], t), run_id, ids[i], t, derive_seed(run["seed"], start + i, t), run["pool"]) for i, t in order],
        )
        conn.execute(
            "UPDATE runs SET next_index = ?, status = ?, updated_at = ? WHERE id = ?",
            (start + len(ids), rules.status_after_batch(run["status"]), now, run_id),
        )
        if batch.batch_key is not None:
            conn.execute(
                "INSERT INTO batches (run_id, batch_key, ids, params_hash) VALUES (?, ?, ?, ?)",
                (run_id, batch.batch_key, json.dumps(ids), batch.digest),
            )
        return ids

    def insert_finished_evaluations(self, run_id: str, rows: Iterable[tuple[int, Sequence[float], float]]) -> int:
        now = self.clock()
        count = 0
        with self._db.write() as conn:
            run = self._run_row(conn, run_id)
            start = run["next_index"]
            evals, jobs = [], []
            best: tuple[float, int, str] | None = None
            for i, (generation, vec, fitness) in enumerate(rows):
                rules.check_dimensions([vec], run["dimension"])
                eid, idx, f = new_id(), start + i, float(fitness)
                evals.append((eid, run_id, int(generation), idx, json.dumps([float(x) for x in vec]), f, now, now, now))
                for t in range(run["trials"]):
                    jobs.append((job_id_for(eid, t), run_id, eid, t, derive_seed(run["seed"], idx, t), run["pool"], f, now, now))
                if rules.is_better(f, idx, best and best[:2]):
                    best = (f, idx, eid)
                count += 1
            conn.executemany(
                "INSERT INTO evaluations (id, run_id, generation, idx, params, status, fitness, created_at, updated_at, finished_at)"
                f" VALUES (?, ?, ?, ?, ?, '{EvalStatus.DONE}', ?, ?, ?, ?)",
                evals,
            )
            conn.executemany(
                "INSERT INTO jobs (id, run_id, evaluation_id, trial, seed, pool, status, attempt, fitness, started_at, finished_at)"
                f" VALUES (?, ?, ?, ?, ?, ?, '{EvalStatus.DONE}', 1, ?, ?, ?)",
                jobs,
            )
            conn.execute("UPDATE runs SET next_index = ?, updated_at = ? WHERE id = ?", (start + count, now, run_id))
            if best is not None:
                self._offer_best(conn, run_id, best[2], best[1], best[0], now)
        return count

    # ------------------------------------------------------------ reads
    def get_evaluation(self, evaluation_id: str) -> dict[str, Any]:
        return self.get_evaluations([evaluation_id])[0]

    def get_evaluations(self, ids: Sequence[str], *, with_metrics: bool = True) -> list[dict[str, Any]]:
        with self._db.read() as conn:
            found: dict[str, sqlite3.Row] = {}
            for start in range(0, len(ids), 500):
                part = list(ids[start : start + 500])
                marks = ",".join("?" * len(part))
                for row in conn.execute(f"SELECT {_EVAL_COLS} FROM evaluations WHERE id IN ({marks})", part):
                    found[row["id"]] = row
            require_found("evaluation", ids, found)
            return self._eval_records(conn, [found[eid] for eid in ids], with_metrics)

    def evaluation_statuses(self, ids: Sequence[str]) -> dict[str, str]:
        out: dict[str, str] = {}
        conn = self._db.conn()
        for start in range(0, len(ids), 500):
            part = list(ids[start : start + 500])
            marks = ",".join("?" * len(part))
            for eid, status in conn.execute(f"SELECT id, status FROM evaluations WHERE id IN ({marks})", part):
                out[eid] = status
        require_found("evaluation", ids, out)
        return out

    def _list_evaluations(self, listing: EvalListing, with_metrics: bool) -> tuple[list[dict[str, Any]], bool]:
        with self._db.read() as conn:  # one snapshot for every phase
            self._check_run(conn, listing.run_id)
            rows, more = listing.collect(lambda phase, n: self._eval_phase(conn, listing, phase, n))
            return self._eval_records(conn, rows, with_metrics), more

    def _eval_phase(self, conn: sqlite3.Connection, listing: EvalListing, phase: Phase, n: int) -> list[sqlite3.Row]:
        where: list[str] = ["run_id = ?"]
        args: list[Any] = [listing.run_id]
        for column in ("generation", "status"):
            if getattr(listing, column) is not None:
                where.append(f"{column} = ?")
                args.append(getattr(listing, column))
        if phase.has_fitness is not None:
            where.append("fitness IS NOT NULL" if phase.has_fitness else "fitness IS NULL")
        if phase.after is not None and phase.by_fitness:
            where.append(f"(fitness {'<' if phase.descending else '>'} ? OR (fitness = ? AND idx > ?))")
            args += [phase.after[0], phase.after[0], phase.after[1]]
        elif phase.after is not None:
            where.append("idx > ?")
            args.append(phase.after[1])
        order = ("fitness DESC, idx" if phase.descending else "fitness, idx") if phase.by_fitness else "idx"
        sql = f"SELECT {_EVAL_COLS} FROM evaluations WHERE {' AND '.join(where)} ORDER BY {order} LIMIT ?"
        return conn.execute(sql, [*args, n]).fetchall()

    def best_evaluation(self, run_id: str) -> dict[str, Any] | None:
        with self._db.read() as conn:
            run = self._run_row(conn, run_id)
            if run["best_eval"] is None:
                return None
            row = conn.execute(f"SELECT {_EVAL_COLS} FROM evaluations WHERE id = ?", (run["best_eval"],)).fetchone()
            return self._eval_records(conn, [row])[0]

    def history(self, run_id: str) -> list[dict[str, Any]]:
        # fitness IS NOT NULL exactly for done evaluations; the (run_id, generation, fitness)
        # index delivers rows already partitioned and ordered, so the window needs no sort
        sql = """
        WITH d AS (
            SELECT generation AS g, fitness AS f,
                   ROW_NUMBER() OVER (PARTITION BY generation ORDER BY fitness) AS rn,
                   COUNT(*) OVER (PARTITION BY generation) AS n
            FROM evaluations WHERE run_id = ? AND fitness IS NOT NULL
        )
        SELECT g, MAX(n) AS n, MAX(f) AS best, AVG(f) AS mean, MIN(f) AS worst,
               AVG(CASE WHEN rn IN ((n + 1) / 2, (n + 2) / 2) THEN f END) AS median,
               MAX(MAX(f)) OVER (ORDER BY g ROWS UNBOUNDED PRECEDING) AS best_so_far
        FROM d GROUP BY g ORDER BY g
        """
        with self._db.read() as conn:
            self._check_run(conn, run_id)
            rows = conn.execute(sql, (run_id,)).fetchall()

            def fitnesses(generation: int) -> list[float]:
                return [
                    f
                    for (f,) in conn.execute(
                        "SELECT fitness FROM evaluations WHERE run_id = ? AND generation = ? AND fitness IS NOT NULL",
                        (run_id, generation),
                    )
                ]

            return [
                finite_stats(
                    {
                        "generation": row["g"],
                        "evaluations": row["n"],
                        "best": row["best"],
                        "mean": row["mean"],
                        "median": row["median"],
                        "worst": row["worst"],
                        "best_so_far": row["best_so_far"],
                    },
                    lambda g=row["g"]: fitnesses(g),
                )
                for row in rows
            ]

    def iter_evaluations(self, run_id: str, *, chunk: int = 1000) -> Iterator[dict[str, Any]]:
        with self._db.read() as conn:
            self._check_run(conn, run_id)
        last = -1
        while True:
            # a fresh snapshot per chunk: a long export never pins the WAL
            with self._db.read() as conn:
                rows = conn.execute(
                    f"SELECT {_EVAL_COLS} FROM evaluations WHERE run_id = ? AND idx > ? ORDER BY idx LIMIT ?",
                    (run_id, last, chunk),
                ).fetchall()
                records = self._eval_records(conn, rows)
            yield from records
            if len(rows) < chunk:
                return
            last = rows[-1]["idx"]

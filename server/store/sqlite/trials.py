"""SQLite: the trials some outcomes touch, changed in memory and written back in a few
set-based statements.

A batch of results (or of expired leases) used to cost about six statements per trial,
each one a round through Python's ``sqlite3`` (bind, step, fetch) inside the write
transaction: read the job, write it, read its evaluation and its trials, write the
evaluation, read and write the run's best. Here the batch reads every trial of the
evaluations it touches, with their evaluation, in one statement; applies the rules
(``server.store.rules``) to those rows in memory, in the batch's order, exactly as the
statement-per-trial code did (each result sees the trials as the results before it left
them, an evaluation settles when its last trial finishes, a failed one cancels its pending
trials, the run's best is offered each done evaluation in turn); and writes the changed
rows back with one ``UPDATE ... FROM (VALUES ...)`` per table (per set of columns). The
caller's transaction holds the write lock throughout, so the rows read are the rows
written over.
"""

from __future__ import annotations

import json
import logging
import sqlite3
from collections.abc import Callable, Iterable
from typing import Any

from modgait.protocol.status import FINAL_EVAL_STATUSES, EvalStatus, TrialStatus

from .. import rules

log = logging.getLogger("modgait.store")

# bound parameters per statement: the lowest limit any SQLite has had (999 before 3.32)
_MAX_VARIABLES = 999
# UPDATE ... FROM came with SQLite 3.33 (2020); older libraries (Ubuntu 20.04's 3.31) get
# one UPDATE per row instead
_UPDATE_FROM = sqlite3.sqlite_version_info >= (3, 33, 0)


def update_rows(conn: sqlite3.Connection, table: str, changes: dict[str, dict[str, Any]]) -> None:
    """Set the columns of ``changes`` (row id -> column -> value) in ``table``: one
    statement for each set of columns that rows share (column names come from the rules,
    never from a request)."""
    groups: dict[tuple[str, ...], list[tuple[Any, ...]]] = {}
    for row_id, fields in changes.items():
        cols = tuple(fields)
        groups.setdefault(cols, []).append((*fields.values(), row_id))
    for cols, rows in groups.items():
        if not _UPDATE_FROM:
            conn.executemany(f"UPDATE {table} SET {', '.join(f'{col} = ?' for col in cols)} WHERE id = ?", rows)
            continue
        assign = ", ".join(f"{col} = v.column{i + 1}" for i, col in enumerate(cols))
        one = "(" + ", ".join("?" * (len(cols) + 1)) + ")"
        per = max(1, _MAX_VARIABLES // (len(cols) + 1))
        for start in range(0, len(rows), per):
            part = rows[start : start + per]
            conn.execute(
                f"UPDATE {table} SET {assign} FROM (VALUES {', '.join([one] * len(part))}) AS v"
                f" WHERE {table}.id = v.column{len(cols) + 1}",
                [value for row in part for value in row],
            )


class TrialSet:
    """Every trial of the evaluations of ``job_ids``, as stored when read, with the changes
    made to them since. ``aggregate_of(run_id)`` and ``best_of(run_id)`` give a run's
    aggregate name and its current best ``(fitness, index)`` (or None)."""

    def __init__(
        self,
        conn: sqlite3.Connection,
        now: float,
        job_ids: Iterable[str],
        *,
        aggregate_of: Callable[[str], str],
        best_of: Callable[[str], tuple[float, int] | None],
    ) -> None:
        self.conn, self.now = conn, now
        self._aggregate_of, self._best_of = aggregate_of, best_of
        self.jobs: dict[str, dict[str, Any]] = {}
        self._trials: dict[str, list[dict[str, Any]]] = {}  # evaluation id -> its jobs
        self._evals: dict[str, dict[str, Any]] = {}  # evaluation id -> run_id, status, idx
        rows = conn.execute(
            "SELECT jobs.*, evaluations.status AS ev_status, evaluations.idx AS ev_idx,"
            " evaluations.prune_below AS ev_prune_below FROM jobs"
            " LEFT JOIN evaluations ON evaluations.id = jobs.evaluation_id"
            " WHERE jobs.evaluation_id IN (SELECT evaluation_id FROM jobs WHERE id IN (SELECT value FROM json_each(?)))"
            " ORDER BY jobs.evaluation_id, jobs.trial",
            (json.dumps(sorted(set(job_ids))),),
        ).fetchall()
        for row in rows:
            job = dict(row)
            ev_status, ev_idx, prune_below = job.pop("ev_status"), job.pop("ev_idx"), job.pop("ev_prune_below")
            self.jobs[job["id"]] = job
            self._trials.setdefault(job["evaluation_id"], []).append(job)
            if ev_status is not None:
                self._evals[job["evaluation_id"]] = {"run_id": job["run_id"], "status": ev_status, "idx": ev_idx,
                                                     "prune_below": prune_below}
        self._job_changes: dict[str, dict[str, Any]] = {}
        self._eval_changes: dict[str, dict[str, Any]] = {}
        self._best: dict[str, tuple[float, int, str] | None] = {}  # run -> best (fitness, idx, evaluation)
        self._best_changed: set[str] = set()

    def change(self, job_id: str, change: rules.TrialChange) -> rules.TrialChange:
        """Apply a rule's change to a trial read here (a trial handed back to a final
        evaluation is cancelled instead: ``rules.unless_evaluation_final``); settle its
        evaluation when final. Returns the change made."""
        ev = self._evals.get(self.jobs[job_id]["evaluation_id"])
        change = rules.unless_evaluation_final(change, ev and ev["status"], now=self.now)
        self._set_job(self.jobs[job_id], change.fields)
        if change.final:
            self._settle(self.jobs[job_id]["evaluation_id"])
        return change

    def _set_job(self, job: dict[str, Any], fields: dict[str, Any]) -> None:
        job.update(fields)
        self._job_changes.setdefault(job["id"], {}).update(fields)

    def _settle(self, evaluation_id: str) -> None:
        """Finish an evaluation whose trials are all finished (``rules.settle``)."""
        ev = self._evals.get(evaluation_id)
        if ev is None or ev["status"] in FINAL_EVAL_STATUSES:
            return
        trials = self._trials[evaluation_id]
        result = rules.settle(
            [t["fitness"] for t in trials if t["status"] == TrialStatus.DONE],
            failed=sum(t["status"] == TrialStatus.FAILED for t in trials), trials=len(trials),
            aggregate_name=self._aggregate_of(ev["run_id"]), prune_below=ev["prune_below"],
        )  # fmt: skip
        if result is None:
            return
        ev["status"] = result.status
        self._eval_changes[evaluation_id] = {"status": result.status, "fitness": result.fitness,
                                             "upper_bound": result.upper_bound, "updated_at": self.now,
                                             "finished_at": self.now}  # fmt: skip
        if result.cancels_pending:
            cancelled = rules.cancelled_with(result)
            for trial in trials:
                if trial["status"] in cancelled:
                    self._set_job(trial, {"status": TrialStatus.CANCELLED.value, "finished_at": self.now})
            if result.status == EvalStatus.FAILED:
                log.warning("evaluation failed evaluation=%s run=%s", evaluation_id, ev["run_id"])
            else:
                log.info("evaluation pruned evaluation=%s run=%s upper_bound=%s prune_below=%s", evaluation_id,
                         ev["run_id"], result.upper_bound, ev["prune_below"])
            return
        assert result.fitness is not None  # a done settlement always has one
        self._offer_best(ev["run_id"], evaluation_id, ev["idx"], result.fitness)
        log.info("evaluation done evaluation=%s run=%s fitness=%s", evaluation_id, ev["run_id"], result.fitness)

    def _offer_best(self, run_id: str, evaluation_id: str, idx: int, fitness: float) -> None:
        if run_id not in self._best:
            best = self._best_of(run_id)
            self._best[run_id] = None if best is None else (best[0], best[1], "")
        current = self._best[run_id]
        if rules.is_better(fitness, idx, None if current is None else current[:2]):
            self._best[run_id] = (fitness, idx, evaluation_id)
            self._best_changed.add(run_id)

    def write(self) -> None:
        """Write every change made: jobs and evaluations set-based, one statement per run
        whose best changed."""
        update_rows(self.conn, "jobs", self._job_changes)
        update_rows(self.conn, "evaluations", self._eval_changes)
        for run_id in sorted(self._best_changed):
            best = self._best[run_id]
            assert best is not None
            self.conn.execute(
                "UPDATE runs SET best_eval = ?, best_fitness = ?, updated_at = ? WHERE id = ?",
                (best[2], best[0], self.now, run_id),
            )
        self._job_changes, self._eval_changes, self._best_changed = {}, {}, set()

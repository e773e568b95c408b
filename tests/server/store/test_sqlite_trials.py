"""A batch of results is applied as the same results one at a time would be
(``server/store/sqlite/trials.py``: read in one statement, changed in memory, written back
set-based), on SQLite and, as a cross-check of the rules, on mongomock."""

from __future__ import annotations

import sqlite3
from typing import Any

import pytest
from modgait.server.store import Store, TrialOutcome
from modgait.server.store.sqlite import trials

from tests.server.store.conftest import FakeClock, make_store, run_spec

V = [0.1, 0.2, 0.3]


def snapshot(store: Store, run_id: str) -> dict[str, Any]:
    """Everything the results may have changed, without the ids (each store makes its own)."""
    evals, _ = store.list_evaluations(run_id, limit=100)
    best = store.best_evaluation(run_id)
    return {
        "evaluations": [
            (ev["index"], ev["status"], ev["fitness"], ev["finished_at"],
             [{k: v for k, v in t.items() if k not in ("job_id", "seed")} for t in ev["trials"]])
            for ev in evals
        ],  # fmt: skip
        "best": None if best is None else (best["index"], best["fitness"]),
        "workers": sorted((w["worker_id"], w["jobs_done"], w["jobs_failed"]) for w in store.list_workers()),
    }


def play(store: Store, one_at_a_time: bool) -> tuple[list[list[tuple[bool, str | None]]], dict[str, Any]]:
    """A fixed scenario of two result batches: fitnesses that finish evaluations (a tie for
    the best, posted in reverse index order), a float that JSON would round, an error that
    puts a trial back, a result for that now pending trial, a duplicate in the batch, an
    unknown job; then errors that fail two evaluations, one of them with pending trials that
    are cancelled and then get a result in the same batch, and a late result for a running
    trial of a failed evaluation."""
    run = store.create_run(run_spec(trials=3, aggregate="mean"))
    store.add_evaluations(run["id"], generation=0, params=[V] * 5)
    jobs = store.claim("w1", max_jobs=13)  # evaluations 0-3 and the first trial of 4
    job = {(j["evaluation_id"], j["trial"]): j["job_id"] for j in jobs}
    token = {j["job_id"]: j["lease_token"] for j in jobs}  # each job's last lease's secret
    ev = sorted({j["evaluation_id"] for j in jobs}, key=[j["evaluation_id"] for j in jobs].index)
    ok = TrialOutcome

    def post(worker: str, items: list[tuple[str, TrialOutcome]]) -> list[tuple[bool, str | None]]:
        posts = [(job_id, token.get(job_id, "none"), outcome) for job_id, outcome in items]
        out = Store.post_results(store, worker, posts) if one_at_a_time else store.post_results(worker, posts)
        return [(o["accepted"], o["error"] and o["error"]["code"]) for o in out]

    first = post("w1", [
        (job[ev[0], 0], ok(fitness=1.0)), (job[ev[0], 1], ok(fitness=0.1 + 0.2)), (job[ev[0], 2], ok(fitness=3.0)),
        (job[ev[1], 0], ok(error="boom")), (job[ev[1], 0], ok(fitness=2.0)), (job[ev[1], 1], ok(fitness=2.0)),
        *[(job[ev[3], t], ok(fitness=5.0)) for t in range(3)],
        (job[ev[2], 0], ok(fitness=5.0)), (job[ev[2], 0], ok(fitness=4.0)),
        (job[ev[2], 1], ok(fitness=5.0)), (job[ev[2], 2], ok(fitness=5.0)),
        ("no-such-job", ok(fitness=1.0)), (job[ev[4], 0], ok(error="crash")),
    ])  # fmt: skip
    again = store.claim("w2", max_jobs=2)  # the two trials put back: evaluation 1's and 4's first
    token.update((j["job_id"], j["lease_token"]) for j in again)
    assert sorted(j["attempt"] for j in again) == [2, 2]
    pending = next(j["job_id"] for j in store.get_evaluation(ev[4])["trials"] if j["status"] == "pending")
    second = post("w2", [
        (job[ev[4], 0], ok(error="crash again")), (pending, ok(fitness=1.0)), (job[ev[1], 0], ok(error="boom again")),
    ])  # fmt: skip
    late = post("w1", [(job[ev[1], 2], ok(fitness=2.0))])
    return [first, second, late], snapshot(store, run["id"])


@pytest.mark.parametrize("backend", ["sqlite", "mongomock"])
def test_a_batch_of_results_changes_the_store_as_one_result_at_a_time_does(backend: str, tmp_path: Any) -> None:
    runs = []
    for one_at_a_time in (True, False):
        store, cleanup = make_store(backend, tmp_path, lease_s=60.0, max_attempts=2, clock=FakeClock())
        try:
            runs.append(play(store, one_at_a_time))
        finally:
            cleanup()
    assert runs[0] == runs[1]
    answers, state = runs[1]
    assert answers == [
        [(True, None)] * 4 + [(False, "lease_lost")] + [(True, None)] * 5 + [(False, None)] + [(True, None)] * 2
        + [(False, "not_found"), (True, None)],
        [(True, None), (False, None), (True, None)],
        [(True, None)],
    ]  # fmt: skip
    by_index = {index: (status, fitness, tried) for index, status, fitness, _, tried in state["evaluations"]}
    assert by_index[0][:2] == ("done", (1.0 + (0.1 + 0.2) + 3.0) / 3)  # the float exactly as posted
    assert by_index[1][0] == by_index[4][0] == "failed"
    assert [t["status"] for t in by_index[4][2]] == ["failed", "cancelled", "cancelled"]
    assert by_index[1][2][2]["status"] == "done"  # the late result of a running trial still counts
    assert state["best"] == (2, 5.0)  # of the tie, the lower index, though posted after the other
    assert state["workers"] == [("w1", 11, 2), ("w2", 0, 2)]


def count_statements(store: Any, call: Any) -> int:
    statements: list[str] = []
    conn: sqlite3.Connection = store._db.conn()  # the calling thread's: the one a lone write runs on
    conn.set_trace_callback(statements.append)
    try:
        call()
    finally:
        conn.set_trace_callback(None)
    return len(statements)


def test_a_batch_of_results_takes_as_many_statements_for_30_results_as_for_3(tmp_path: Any) -> None:
    if not trials._UPDATE_FROM:
        pytest.skip(f"SQLite {sqlite3.sqlite_version} has no UPDATE ... FROM (3.33+): one UPDATE per row")
    store, cleanup = make_store("sqlite", tmp_path)
    try:
        run = store.create_run(run_spec(trials=1))
        store.add_evaluations(run["id"], generation=0, params=[V] * 36)
        counts = []
        for n in (3, 3, 30):  # the first also reads the run's aggregate, once per process
            jobs = store.claim("w1", max_jobs=n)
            results = [(j["job_id"], j["lease_token"], TrialOutcome(fitness=-1.0 - i)) for i, j in enumerate(jobs)]
            counts.append(count_statements(store, lambda: store.post_results("w1", results)))  # noqa: B023
        assert counts[1] == counts[2] <= 10
        assert store.get_run(run["id"])["counts"]["done"] == 36
    finally:
        cleanup()


@pytest.mark.parametrize("update_from", [True, False], ids=["update-from", "row-by-row"])
def test_update_rows_writes_each_set_of_columns_in_chunks_exactly(
    tmp_path: Any, monkeypatch: Any, update_from: bool
) -> None:
    if update_from and not trials._UPDATE_FROM:
        pytest.skip(f"SQLite {sqlite3.sqlite_version} has no UPDATE ... FROM (3.33+)")
    monkeypatch.setattr(trials, "_MAX_VARIABLES", 6)  # 2 rows of (a, b) per statement
    monkeypatch.setattr(trials, "_UPDATE_FROM", update_from)
    conn = sqlite3.connect(str(tmp_path / "t.db"))
    conn.execute("CREATE TABLE t (id TEXT PRIMARY KEY, a REAL, b TEXT)")
    conn.executemany("INSERT INTO t VALUES (?, 0.0, 'old')", [(f"r{i}",) for i in range(6)])
    statements: list[str] = []
    conn.set_trace_callback(statements.append)
    changes = {f"r{i}": {"a": i / 3, "b": None} for i in range(5)} | {"r5": {"b": "only b"}}
    trials.update_rows(conn, "t", changes)
    # 5 rows of (a, b) in chunks of 2 and 1 row of (b); or one UPDATE per row
    assert len(statements) == (4 if update_from else 6)
    rows = {row[0]: row[1:] for row in conn.execute("SELECT * FROM t")}
    assert rows == {**{f"r{i}": (i / 3, None) for i in range(5)}, "r5": (0.0, "only b")}

"""Store contract: deleting a closed run removes it with everything stored under it."""

from __future__ import annotations

import pytest
from modgait.server.store import Conflict, NotFound


def _finished(store, make_run, finish, **overrides):
    run = make_run(trials=2, **overrides)
    store.add_evaluations(run["id"], generation=0, params=[[0.1, 0.0, 0.0], [0.2, 0.0, 0.0]], batch_key="b0")
    jobs = store.claim("w-0", max_jobs=100, run_id=run["id"])
    finish(store, jobs, "w-0", lambda job: 1.0 + job["trial"])
    store.put_artifact(run["id"], "best.gif", "image/gif", b"GIF89a" + b"x" * 100)
    store.update_run(run["id"], status="finished")
    return store.get_run(run["id"])


def test_delete_removes_the_run_its_evaluations_trials_artifacts_and_validations(store, make_run, finish):
    run = _finished(store, make_run, finish)
    other = _finished(store, make_run, finish)
    made, _ = store.create_validation(run["id"], top=1, trials=2)
    jobs = store.claim("w-1", max_jobs=100, run_id=made["id"])
    finish(store, jobs, "w-1", lambda job: 0.5)
    store.update_run(made["id"], status="finished")  # what `modgait validate` does once its trials are in
    evaluation_ids = [ev["id"] for ev in store.list_evaluations(run["id"])[0]]

    assert store.delete_run(run["id"]) == [run["id"], made["id"]]
    for gone in (run["id"], made["id"]):
        with pytest.raises(NotFound):
            store.get_run(gone)
        with pytest.raises(NotFound):
            store.list_artifacts(gone)
    with pytest.raises(NotFound):
        store.get_evaluations(evaluation_ids[:1])
    assert [r["id"] for r in store.list_runs()[0]] == [other["id"]]
    # the other run is whole
    assert store.get_run(other["id"]) == other
    assert len(store.list_evaluations(other["id"])[0]) == 2
    assert store.get_artifact(other["id"], "best.gif")[1].startswith(b"GIF89a")
    assert store.claim("w-2", max_jobs=100) == []
    with pytest.raises(NotFound):
        store.delete_run(run["id"])


@pytest.mark.parametrize("status", ["created", "running"])
def test_an_open_run_must_be_closed_first(store, make_run, status):
    run = make_run()
    store.update_run(run["id"], status=status)
    with pytest.raises(Conflict) as info:
        store.delete_run(run["id"])
    assert info.value.code == "run_open" and "cancel it first" in str(info.value)
    store.update_run(run["id"], status="cancelled")
    assert store.delete_run(run["id"]) == [run["id"]]


def test_a_run_with_an_open_validation_is_kept(store, make_run, finish):
    run = _finished(store, make_run, finish)
    made, _ = store.create_validation(run["id"], top=1, trials=2)  # running: workers may hold its trials
    with pytest.raises(Conflict) as info:
        store.delete_run(run["id"])
    assert info.value.code == "run_open" and made["id"] in str(info.value)
    assert store.get_run(run["id"])["id"] == run["id"]


def test_a_batch_key_of_a_deleted_run_is_forgotten(store, make_run, finish):
    """Nothing of a deleted run is left to collide with: its batches go with it."""
    run = _finished(store, make_run, finish)
    store.delete_run(run["id"])
    from modgait.server.store.sqlite import SqliteStore

    if isinstance(store, SqliteStore):
        with store._db.read() as conn:
            left = {t: conn.execute(f"SELECT COUNT(*) FROM {t} WHERE run_id = ?", (run["id"],)).fetchone()[0]
                    for t in ("jobs", "evaluations", "batches", "artifacts")}  # fmt: skip
    else:
        left = {c: store._mdb[c].count_documents({"run_id": run["id"]}) for c in ("jobs", "evaluations", "batches", "artifacts")}
        left["artifact_chunks"] = store._mdb.artifact_chunks.count_documents({})
    assert set(left.values()) == {0}

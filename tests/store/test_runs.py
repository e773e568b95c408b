"""Store contract: runs."""

from __future__ import annotations

import pytest

from server.store import Conflict, InvalidArgument, NotFound


def test_create_and_get_round_trip(store, make_run):
    run = make_run(name="quad", seed=11, trials=2, aggregate="median")
    assert run["status"] == "created"
    assert run["counts"] == {"pending": 0, "running": 0, "done": 0, "failed": 0}
    assert run["best"] is None and run["generation"] == 0
    again = store.get_run(run["id"])
    assert again == run
    assert again["problem"] == {"kind": "benchmark", "function": "sphere", "dimension": 3}
    assert again["algorithm"] == {"name": "random", "options": {"batch": 4}}
    assert (again["trials"], again["aggregate"], again["seed"], again["dimension"]) == (2, "median", 11, 3)
    assert again["created_at"].endswith("Z")


def test_get_unknown_run(store):
    with pytest.raises(NotFound):
        store.get_run("nope")


def test_returned_records_are_copies(store, make_run):
    run = make_run()
    run["problem"]["kind"] = "changed"
    assert store.get_run(run["id"])["problem"]["kind"] == "benchmark"


def test_list_newest_first_with_cursor_pages(store, make_run, clock):
    ids = []
    for _ in range(7):
        ids.append(make_run()["id"])
        clock.advance(1)
    seen, cursor = [], None
    while True:
        page, cursor = store.list_runs(limit=3, cursor=cursor)
        seen += [r["id"] for r in page]
        if cursor is None:
            break
    assert seen == ids[::-1]


def test_list_same_timestamp_pages_without_loss(store, make_run):
    ids = {make_run()["id"] for _ in range(5)}  # the fake clock stands still: all tie
    seen, cursor = [], None
    while True:
        page, cursor = store.list_runs(limit=2, cursor=cursor)
        seen += [r["id"] for r in page]
        if cursor is None:
            break
    assert sorted(seen) == sorted(ids) and len(seen) == 5


def test_list_filters_by_status(store, make_run):
    a, b = make_run(), make_run()
    store.update_run(b["id"], status="running")
    running, _ = store.list_runs(status="running")
    assert [r["id"] for r in running] == [b["id"]]
    created, _ = store.list_runs(status="created")
    assert [r["id"] for r in created] == [a["id"]]


@pytest.mark.parametrize("cursor", ["garbage!", "eyJ4IjoxfQ", "e30", "WyJhIl0"])
def test_forged_cursor_is_refused(store, make_run, cursor):
    make_run()
    with pytest.raises(InvalidArgument):
        store.list_runs(cursor=cursor)


def test_update_status_and_generation(store, make_run):
    run = make_run()
    updated = store.update_run(run["id"], status="running", generation=4)
    assert (updated["status"], updated["generation"]) == ("running", 4)
    assert store.update_run(run["id"], generation=5)["generation"] == 5


def test_terminal_status_is_final(store, make_run):
    run = make_run()
    store.update_run(run["id"], status="finished")
    assert store.update_run(run["id"], status="finished")["status"] == "finished"  # same status: fine
    with pytest.raises(Conflict) as info:
        store.update_run(run["id"], status="running")
    assert info.value.code == "run_closed"


def test_cancel_cancels_pending_jobs(store, make_run):
    run = make_run(trials=1)
    store.add_evaluations(run["id"], generation=0, params=[[0.0, 0.0, 0.0]] * 3)
    store.update_run(run["id"], status="cancelled")
    assert store.claim("w-1-0", max_jobs=10) == []
    with pytest.raises(Conflict):
        store.add_evaluations(run["id"], generation=1, params=[[0.0, 0.0, 0.0]])


def test_update_unknown_run(store):
    with pytest.raises(NotFound):
        store.update_run("missing", status="running")

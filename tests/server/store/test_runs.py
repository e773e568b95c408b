"""Store contract: runs."""

from __future__ import annotations

import pytest
from modgait.server.store import Conflict, InvalidArgument, LeaseLost, NotFound, TrialOutcome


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


def test_a_started_run_cannot_go_back_to_created(store, make_run):
    run = make_run()
    assert store.update_run(run["id"], status="created")["status"] == "created"  # no change: fine
    store.update_run(run["id"], status="running")
    with pytest.raises(Conflict) as info:
        store.update_run(run["id"], status="created")
    assert info.value.code == "invalid_transition"
    assert store.get_run(run["id"])["status"] == "running"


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


@pytest.mark.parametrize("closing", ["cancelled", "failed"])
def test_closing_run_cancels_open_evaluations_and_jobs(store, make_run, closing):
    run = make_run(trials=2)
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[[0.1, 0.2, 0.3]] * 3)
    jobs = store.claim("w-1-0", max_jobs=3)  # evaluation 0 fully claimed, evaluation 1 half
    assert store.post_result(jobs[0]["job_id"], "w-1-0", jobs[0]["lease_token"], TrialOutcome(fitness=1.0))
    assert store.post_result(jobs[1]["job_id"], "w-1-0", jobs[1]["lease_token"], TrialOutcome(fitness=2.0))  # evaluation 0 done
    closed = store.update_run(run["id"], status=closing)
    assert closed["counts"] == {"pending": 0, "running": 0, "done": 1, "failed": 0, "cancelled": 2}
    assert store.evaluation_statuses(ids) == {ids[0]: "done", ids[1]: "cancelled", ids[2]: "cancelled"}
    ev1, ev2 = store.get_evaluations(ids[1:])
    assert [t["status"] for t in ev1["trials"]] == ["cancelled", "cancelled"]  # the running one too
    assert ev1["fitness"] is None and ev1["finished_at"] is not None
    assert [t["status"] for t in ev2["trials"]] == ["cancelled", "cancelled"]
    # the worker still holding a trial of the closed run learns it and nothing changes
    with pytest.raises(LeaseLost):
        store.heartbeat(jobs[2]["job_id"], "w-1-0", jobs[2]["lease_token"])
    assert store.post_result(jobs[2]["job_id"], "w-1-0", jobs[2]["lease_token"], TrialOutcome(fitness=3.0)) is False
    assert store.get_evaluation(ids[1])["status"] == "cancelled"
    assert store.claim("w-1-0", max_jobs=10) == []
    listed, _ = store.list_evaluations(run["id"], status="cancelled")
    assert [e["id"] for e in listed] == ids[1:]
    # closing again with the same status is fine (and changes nothing)
    assert store.update_run(run["id"], status=closing)["counts"] == closed["counts"]


@pytest.mark.parametrize("closing", ["cancelled", "failed"])
def test_closing_again_is_a_no_op_that_completes_an_interrupted_close(store, make_run, reopen_work, closing):
    """The same closing status again answers the run unchanged on every backend, and closes
    any open work left behind (SQLite once skipped this step, MongoDB redid it)."""
    run = make_run(trials=2)
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[[0.1, 0.2, 0.3]] * 2)
    closed = store.update_run(run["id"], status=closing)
    assert store.update_run(run["id"], status=closing) == closed  # healthy data: nothing changes
    reopen_work(store, ids)  # a close interrupted half-way
    assert set(store.evaluation_statuses(ids).values()) == {"pending"}
    again = store.update_run(run["id"], status=closing)
    assert again == closed  # same status, counts and updated_at
    assert store.evaluation_statuses(ids) == {eid: "cancelled" for eid in ids}
    assert {t["status"] for ev in store.get_evaluations(ids) for t in ev["trials"]} == {"cancelled"}
    assert store.claim("w-1-0", max_jobs=10) == []


def test_finishing_a_run_leaves_its_evaluations_alone(store, make_run):
    run = make_run(trials=1)
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[[0.1, 0.2, 0.3]])
    finished = store.update_run(run["id"], status="finished")
    assert finished["counts"] == {"pending": 1, "running": 0, "done": 0, "failed": 0}  # no "cancelled" key
    assert store.evaluation_statuses(ids) == {ids[0]: "pending"}


def test_mongo_post_racing_a_cancel_is_cancelled_too(store_factory, spec_factory):
    """MongoDB checks the run's status, then inserts: a cancel landing in between must not
    leave open evaluations behind in the closed run."""
    store = store_factory("mongomock")
    run = store.create_run(spec_factory(trials=1))
    stale = store._run_doc(run["id"])
    store.update_run(run["id"], status="cancelled")
    store._run_doc = lambda run_id: stale  # the status check saw the run before the cancel
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[[0.0, 0.0, 0.0]] * 2)
    assert set(store.evaluation_statuses(ids).values()) == {"cancelled"}
    assert store.claim("w-1-0", max_jobs=5) == []

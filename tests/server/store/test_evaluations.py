"""Store contract: evaluations, batches, paging, history, export."""

from __future__ import annotations

import pytest
from modgait.protocol.seeds import derive_seed
from modgait.server.store import Conflict, InvalidArgument, NotFound, TrialOutcome
from modgait.server.store.times import iso


def _vec(x: float) -> list[float]:
    return [x, -x, x / 2]


def test_add_creates_pending_evaluations_with_seeded_trials(store, make_run):
    run = make_run(seed=42, trials=3)
    ids, created = store.add_evaluations(run["id"], generation=0, params=[_vec(0.1), _vec(0.2)])
    assert created and len(ids) == 2 and len(set(ids)) == 2
    evs = store.get_evaluations(ids)
    assert [e["index"] for e in evs] == [0, 1]
    assert [e["params"] for e in evs] == [_vec(0.1), _vec(0.2)]
    for ev in evs:
        assert ev["status"] == "pending" and ev["fitness"] is None
        assert [t["trial"] for t in ev["trials"]] == [0, 1, 2]
        assert [t["seed"] for t in ev["trials"]] == [derive_seed(42, ev["index"], t) for t in range(3)]
        assert all(t["status"] == "pending" and t["attempts"] == 0 for t in ev["trials"])
    run = store.get_run(run["id"])
    assert run["status"] == "running"  # the first batch starts a created run
    assert run["counts"]["pending"] == 2


def test_indices_continue_across_batches(store, make_run):
    run = make_run()
    store.add_evaluations(run["id"], generation=0, params=[_vec(0)] * 3)
    ids, _ = store.add_evaluations(run["id"], generation=1, params=[_vec(1)] * 2)
    assert [e["index"] for e in store.get_evaluations(ids)] == [3, 4]


def test_seeds_are_deterministic_and_in_range():
    seeds = {derive_seed(7, i, t) for i in range(200) for t in range(3)}
    assert len(seeds) == 600
    assert all(0 <= s < 2**31 for s in seeds)
    assert derive_seed(7, 5, 1) == derive_seed(7, 5, 1) != derive_seed(8, 5, 1)


def test_batch_key_repost_returns_same_ids_and_creates_nothing(store, make_run):
    run = make_run(trials=2)
    ids, created = store.add_evaluations(run["id"], generation=3, params=[_vec(0.1), _vec(0.3)], batch_key="g3")
    again, created_again = store.add_evaluations(run["id"], generation=3, params=[_vec(0.1), _vec(0.3)], batch_key="g3")
    assert created and not created_again and again == ids
    assert store.get_run(run["id"])["counts"]["pending"] == 2
    jobs = store.claim("w-1-0", max_jobs=100)
    assert len(jobs) == 4


def test_every_new_batch_updates_the_run(store, make_run, clock):
    """Found by the differential fuzz (test_differential.py): MongoDB moved ``updated_at``
    only for the batch that started the run, and never for inserted finished evaluations
    that did not become the best; SQLite for every new batch. A re-post creates nothing
    and leaves it."""
    run = make_run()
    store.add_evaluations(run["id"], generation=0, params=[_vec(0.1)])
    clock.advance(5)
    store.add_evaluations(run["id"], generation=1, params=[_vec(0.2)], batch_key="g1")
    assert store.get_run(run["id"])["updated_at"] == iso(clock.now)
    posted = clock.now
    clock.advance(5)
    store.add_evaluations(run["id"], generation=1, params=[_vec(0.2)], batch_key="g1")
    assert store.get_run(run["id"])["updated_at"] == iso(posted)
    store.insert_finished_evaluations(run["id"], [(2, _vec(0.3), 1.0)])
    clock.advance(5)
    store.insert_finished_evaluations(run["id"], [(2, _vec(0.4), 0.5)])  # not the best
    assert store.get_run(run["id"])["updated_at"] == iso(clock.now)


def test_batch_key_with_other_params_conflicts(store, make_run):
    run = make_run()
    store.add_evaluations(run["id"], generation=0, params=[_vec(0.1)], batch_key="g0")
    with pytest.raises(Conflict) as info:
        store.add_evaluations(run["id"], generation=0, params=[_vec(0.2)], batch_key="g0")
    assert info.value.code == "batch_key_conflict"


def test_batch_keys_are_per_run(store, make_run):
    a, b = make_run(), make_run()
    ids_a, _ = store.add_evaluations(a["id"], generation=0, params=[_vec(0.1)], batch_key="g0")
    ids_b, created = store.add_evaluations(b["id"], generation=0, params=[_vec(0.1)], batch_key="g0")
    assert created and ids_a != ids_b


def test_wrong_dimension_is_refused(store, make_run):
    run = make_run(dimension=3)
    with pytest.raises(InvalidArgument):
        store.add_evaluations(run["id"], generation=0, params=[[0.1, 0.2]])
    assert store.get_run(run["id"])["counts"]["pending"] == 0


def test_unknown_ids(store, make_run):
    run = make_run()
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[_vec(0)])
    with pytest.raises(NotFound):
        store.add_evaluations("nope", generation=0, params=[_vec(0)])
    with pytest.raises(NotFound):
        store.get_evaluation("nope")
    with pytest.raises(NotFound):
        store.get_evaluations([ids[0], "nope"])
    with pytest.raises(NotFound):
        store.evaluation_statuses([ids[0], "nope"])
    with pytest.raises(NotFound):
        store.list_evaluations("nope")
    with pytest.raises(NotFound):
        store.history("nope")


def _finish_all(store, fitness_by_index):
    jobs = store.claim("w-1-0", max_jobs=100)
    for job in jobs:
        index = store.get_evaluation(job["evaluation_id"])["index"]
        if index in fitness_by_index:  # others stay running
            store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(fitness=fitness_by_index[index]))


def test_list_sorted_by_fitness_pages_through_done_then_pending(store, make_run):
    run = make_run(trials=1)
    fitness = {0: 0.5, 1: -1.0, 2: 2.0, 3: 0.5, 4: 1.0}
    store.add_evaluations(run["id"], generation=0, params=[_vec(i / 10) for i in range(5)])
    _finish_all(store, fitness)
    store.add_evaluations(run["id"], generation=1, params=[_vec(0.9)] * 3)  # pending: no fitness
    for sort, expect in [
        ("-fitness", [2, 4, 0, 3, 1, 5, 6, 7]),
        ("fitness", [1, 0, 3, 4, 2, 5, 6, 7]),
        ("index", list(range(8))),
    ]:
        seen, cursor = [], None
        while True:
            page, cursor = store.list_evaluations(run["id"], sort=sort, limit=3, cursor=cursor)
            seen += [e["index"] for e in page]
            if cursor is None:
                break
        assert seen == expect, sort


def test_list_filters(store, make_run):
    run = make_run(trials=1)
    store.add_evaluations(run["id"], generation=0, params=[_vec(0)] * 2)
    store.add_evaluations(run["id"], generation=1, params=[_vec(1)] * 3)
    gen1, _ = store.list_evaluations(run["id"], generation=1)
    assert [e["index"] for e in gen1] == [2, 3, 4]
    job = store.claim("w-1-0")[0]
    store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(fitness=1.0))
    done, _ = store.list_evaluations(run["id"], status="done")
    pending, _ = store.list_evaluations(run["id"], status="pending")
    assert [e["index"] for e in done] == [0] and len(pending) == 4


def test_history_is_computed_per_generation(store, make_run):
    run = make_run(trials=1)
    fitness = {0: 1.0, 1: 3.0, 2: 2.0, 3: -1.0, 4: 0.0, 5: 5.0, 6: -2.0}
    store.add_evaluations(run["id"], generation=0, params=[_vec(0)] * 3)
    store.add_evaluations(run["id"], generation=1, params=[_vec(1)] * 2)
    store.add_evaluations(run["id"], generation=2, params=[_vec(2)] * 2)
    _finish_all(store, {k: v for k, v in fitness.items() if k != 6})
    store.add_evaluations(run["id"], generation=3, params=[_vec(3)])  # nothing done: no row
    hist = store.history(run["id"])
    assert [h["generation"] for h in hist] == [0, 1, 2]
    g0, g1, g2 = hist
    assert (g0["evaluations"], g0["best"], g0["worst"], g0["median"]) == (3, 3.0, 1.0, 2.0)
    assert g0["mean"] == pytest.approx(2.0)
    assert (g1["evaluations"], g1["best"], g1["worst"], g1["median"]) == (2, 0.0, -1.0, -0.5)
    assert (g2["evaluations"], g2["best"], g2["median"]) == (1, 5.0, 5.0)
    assert [h["best_so_far"] for h in hist] == [3.0, 3.0, 5.0]


def test_best_evaluation(store, make_run):
    run = make_run(trials=1)
    assert store.best_evaluation(run["id"]) is None
    store.add_evaluations(run["id"], generation=0, params=[_vec(0.1), _vec(0.2), _vec(0.3)])
    _finish_all(store, {0: 1.0, 1: 4.0, 2: 2.0})
    best = store.best_evaluation(run["id"])
    assert best["index"] == 1 and best["fitness"] == 4.0
    assert store.get_run(run["id"])["best"] == {"evaluation_id": best["id"], "fitness": 4.0, "params": _vec(0.2)}


def test_best_of_equally_fit_evaluations_is_the_lowest_index_whatever_finishes_first(store, make_run):
    # finishing order depends on the workers; the run's best must not
    run = make_run(trials=1)
    store.add_evaluations(run["id"], generation=0, params=[_vec(0.1), _vec(0.2), _vec(0.3)])
    jobs = {store.get_evaluation(j["evaluation_id"])["index"]: j for j in store.claim("w-1-0", max_jobs=3)}
    for index in (2, 1, 0):  # the last-indexed one first
        store.post_result(jobs[index]["job_id"], "w-1-0", jobs[index]["lease_token"], TrialOutcome(fitness=4.0 if index else 1.0))
    best = store.get_run(run["id"])["best"]
    assert best["fitness"] == 4.0 and best["params"] == _vec(0.2)
    assert store.best_evaluation(run["id"])["index"] == 1


@pytest.mark.parametrize("aggregate", ["mean", "median"])
def test_fitness_near_the_float_limit_gives_finite_aggregates_and_history(store, make_run, aggregate):
    # each value is finite (the protocol allows it) but their sum is not: the aggregate
    # raised OverflowError (a 500) and the history's mean came out as invalid JSON Infinity
    big = 1.7e308
    run = make_run(trials=2, aggregate=aggregate)
    store.add_evaluations(run["id"], generation=0, params=[_vec(0.1), _vec(0.2)])
    for job in store.claim("w-1-0", max_jobs=4):
        assert store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(fitness=big))
    evaluations, _ = store.list_evaluations(run["id"])
    assert [ev["fitness"] for ev in evaluations] == [big, big]
    (row,) = store.history(run["id"])
    assert (row["best"], row["mean"], row["median"], row["worst"]) == (big, big, big, big)


def test_iter_evaluations_streams_all_in_index_order(store, make_run):
    run = make_run(trials=2)
    store.add_evaluations(run["id"], generation=0, params=[_vec(i / 100) for i in range(23)])
    out = list(store.iter_evaluations(run["id"], chunk=5))
    assert [e["index"] for e in out] == list(range(23))
    assert all(len(e["trials"]) == 2 for e in out)


def test_insert_finished_evaluations(store, make_run):
    run = make_run(trials=3)
    rows = [(g, _vec(g / 10 + i / 100), float(g * 10 + i)) for g in range(4) for i in range(5)]
    assert store.insert_finished_evaluations(run["id"], rows) == 20
    got = store.get_run(run["id"])
    assert got["counts"]["done"] == 20 and got["best"]["fitness"] == 34.0
    hist = store.history(run["id"])
    assert [h["best"] for h in hist] == [4.0, 14.0, 24.0, 34.0]
    assert [h["median"] for h in hist] == [2.0, 12.0, 22.0, 32.0]
    ev = store.best_evaluation(run["id"])
    assert [t["status"] for t in ev["trials"]] == ["done"] * 3
    assert store.claim("w-1-0", max_jobs=10) == []


def test_evaluations_without_metrics(store, make_run):
    run = make_run(trials=2)
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[_vec(0.1), _vec(0.2)])
    for job in store.claim("w-1-0", max_jobs=4):
        store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(fitness=0.5, metrics={"path": [[0.0, 0.1, 0.2]] * 50}, wall_time_s=0.1))
    full, _ = store.list_evaluations(run["id"])
    summary, _ = store.list_evaluations(run["id"], with_metrics=False)
    assert all(t["metrics"]["path"] for e in full for t in e["trials"])
    assert [e["id"] for e in summary] == ids
    for f, s in zip(full, summary, strict=True):
        assert all("metrics" not in t for t in s["trials"])
        # everything else is the same: trial fitness, seed, status, worker
        assert s == {**f, "trials": [{k: v for k, v in t.items() if k != "metrics"} for t in f["trials"]]}
    got = store.get_evaluations(ids, with_metrics=False)
    assert got == summary
    assert "metrics" in store.get_evaluation(ids[0])["trials"][0]  # the default stays full


@pytest.mark.parametrize("cursor", ["n~" + "9" * 19, "0~-1", "0~1.5", "nan~0", "inf~0", "0.5~", "~3", "AAAA"])
def test_cursor_outside_its_grammar_is_refused(store, make_run, cursor):
    """modgait.protocol.wire's pattern is the grammar (an index of at most 18 digits fits SQLite
    and BSON); anything else is refused before a query sees it."""
    run = make_run()
    with pytest.raises(InvalidArgument):
        store.list_evaluations(run["id"], sort="fitness", cursor=cursor)


def test_every_cursor_of_the_grammar_is_a_position(store, make_run):
    """A number beyond a double's range is +-infinity: before or after every fitness."""
    run = make_run(trials=1)
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[_vec(0)] * 3)
    _finish_all(store, {0: 2.0, 1: 1.0})

    def listed(sort, cursor):
        return [e["id"] for e in store.list_evaluations(run["id"], sort=sort, cursor=cursor)[0]]

    assert listed("fitness", "-1e999~0") == [ids[1], ids[0], ids[2]]  # all, the unfinished last
    assert listed("fitness", "1e999~0") == [ids[2]]  # past every fitness: the unfinished one
    assert listed("-fitness", "1e999~0") == [ids[0], ids[1], ids[2]]
    assert listed("fitness", "n~0") == [ids[2]]
    assert listed("index", "n~999999999999999999") == []
    assert [r["id"] for r in store.list_runs(cursor="1e999~z")[0]] == [run["id"]]
    assert store.list_runs(cursor="-1e999~z")[0] == []


def test_mongo_post_interrupted_before_its_jobs_is_repaired(store_factory, spec_factory, clock, monkeypatch):
    """A server dying between inserting a batch's evaluations and their jobs must not leave
    evaluations pending forever: the next claims give them their jobs (exactly once)."""
    import pymongo.errors
    from modgait.server.store import StoreUnavailable
    from modgait.server.store.mongo import base as mongo_base
    from modgait.server.store.mongo import evaluations as mongo_evals

    store = store_factory("mongomock", clock=clock, lease_s=600.0)
    run = store.create_run(spec_factory(trials=2))
    real = mongo_evals.insert_ignoring_duplicates

    def flaky(collection, docs):
        if collection.name == "jobs":
            real(collection, docs[:1])  # part of the jobs made it, then the connection dropped
            raise pymongo.errors.AutoReconnect("connection reset")
        real(collection, docs)

    monkeypatch.setattr(mongo_evals, "insert_ignoring_duplicates", flaky)
    monkeypatch.setattr(mongo_evals.time, "sleep", lambda s: None)
    with pytest.raises(StoreUnavailable):
        store.add_evaluations(run["id"], generation=0, params=[_vec(0.1), _vec(0.2)])
    monkeypatch.setattr(mongo_evals, "insert_ignoring_duplicates", real)
    assert store.get_run(run["id"])["counts"]["pending"] == 2
    first = store.claim("w-1-0", max_jobs=10)
    assert len(first) == 1  # within the grace period: no repair yet
    clock.advance(mongo_base.STAGING_GRACE_S + 1)
    repaired = store.claim("w-1-0", max_jobs=10)
    evs = store.list_evaluations(run["id"])[0]
    assert sorted(j["job_id"] for j in first + repaired) == sorted(t["job_id"] for e in evs for t in e["trials"])
    assert all(t["seed"] == derive_seed(7, e["index"], t["trial"]) for e in evs for t in e["trials"])
    clock.advance(mongo_base.STAGING_GRACE_S + 1)
    assert store.claim("w-1-0", max_jobs=10) == []  # repaired once, nothing duplicated
    assert store._jobs.count_documents({"run_id": run["id"]}) == 4


def test_mongo_post_retries_a_dropped_connection_without_duplicates(store_factory, spec_factory, monkeypatch):
    import pymongo.errors
    from modgait.server.store.mongo import evaluations as mongo_evals

    store = store_factory("mongomock")
    run = store.create_run(spec_factory(trials=3))
    real, calls = mongo_evals.insert_ignoring_duplicates, []

    def flaky(collection, docs):
        calls.append(collection.name)
        real(collection, docs[: len(docs) // 2] if len(calls) == 2 else docs)
        if len(calls) == 2:
            raise pymongo.errors.AutoReconnect("connection reset")

    monkeypatch.setattr(mongo_evals, "insert_ignoring_duplicates", flaky)
    monkeypatch.setattr(mongo_evals.time, "sleep", lambda s: None)
    ids, created = store.add_evaluations(run["id"], generation=0, params=[_vec(0.1)] * 4)
    assert created and calls == ["evaluations", "jobs", "evaluations", "jobs"]
    assert store._evals.count_documents({"run_id": run["id"]}) == 4
    assert store._jobs.count_documents({"run_id": run["id"]}) == 12
    assert store._evals.count_documents({"staging": True}) == 0
    assert len(store.claim("w-1-0", max_jobs=100)) == 12

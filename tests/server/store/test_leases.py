"""Store contract: a lease is proven by its secret, leases are capped, and a lease has a
maximum lifetime (issue 33, items 2 and 3: hostile clients)."""

from __future__ import annotations

import pytest
from modgait.server.store import LeaseLost, NotFound, TrialOutcome
from modgait.server.store.times import iso

V = [0.1, 0.2, 0.3]


def test_each_lease_has_its_own_secret(store, make_run, clock):
    run = make_run(trials=1)
    store.add_evaluations(run["id"], generation=0, params=[V, V])
    first, second = store.claim("w-1-0", max_jobs=2)
    assert len(first["lease_token"]) >= 32 and first["lease_token"] != second["lease_token"]
    clock.advance(61)
    (again,) = store.claim("w-1-0", max_jobs=1)  # the same job, reclaimed by the same worker
    assert again["job_id"] == first["job_id"] and again["lease_token"] != first["lease_token"]
    # the first lease is over: its secret proves nothing, even to the worker that held it
    with pytest.raises(LeaseLost):
        store.post_result(first["job_id"], "w-1-0", first["lease_token"], TrialOutcome(fitness=1.0))
    assert store.post_result(again["job_id"], "w-1-0", again["lease_token"], TrialOutcome(fitness=1.0))


def test_a_result_without_the_lease_secret_changes_nothing(store, make_run):
    run = make_run(trials=1)
    (ev,), _ = store.add_evaluations(run["id"], generation=0, params=[V])
    (job,) = store.claim("honest-1-0")
    # the forger knows the job and the holder's id (GET /workers shows both), not the secret
    for token in ("x" * 32, "", job["lease_token"][:-1] + ("A" if job["lease_token"][-1] != "A" else "B")):
        with pytest.raises(LeaseLost):
            store.post_result(job["job_id"], "honest-1-0", token, TrialOutcome(fitness=1.797e308))
        with pytest.raises(LeaseLost):
            store.heartbeat(job["job_id"], "honest-1-0", token)
    out = store.post_results("honest-1-0", [(job["job_id"], "y" * 32, TrialOutcome(fitness=1.797e308))])
    assert out[0]["accepted"] is False and out[0]["error"]["code"] == "lease_lost"
    assert store.get_evaluation(ev)["status"] == "running" and store.get_run(run["id"])["best"] is None
    assert store.post_result(job["job_id"], "honest-1-0", job["lease_token"], TrialOutcome(fitness=0.5))
    assert store.get_run(run["id"])["best"]["fitness"] == 0.5


def test_the_secret_belongs_to_its_worker(store, make_run):
    run = make_run(trials=1)
    store.add_evaluations(run["id"], generation=0, params=[V])
    (job,) = store.claim("w-1-0")
    with pytest.raises(LeaseLost):
        store.post_result(job["job_id"], "w-2-0", job["lease_token"], TrialOutcome(fitness=1.0))
    with pytest.raises(LeaseLost):
        store.heartbeat(job["job_id"], "w-2-0", job["lease_token"])


def test_legacy_results_touch_legacy_jobs_only(store, make_run):
    run = make_run(trials=1)
    (held, pending), _ = store.add_evaluations(run["id"], generation=0, params=[V, V])
    store.claim("w-1-0", max_jobs=1)
    for evaluation_id in (held, pending):
        with pytest.raises(NotFound):
            store.legacy_post_result(evaluation_id, TrialOutcome(fitness=1.797e308))
    assert [store.get_evaluation(e)["status"] for e in (held, pending)] == ["running", "pending"]
    assert store.get_run(run["id"])["best"] is None


def test_claims_are_capped_per_worker_and_per_address(store_factory, backend, spec_factory):
    store = store_factory(backend, max_leased_per_worker=3, max_leased_per_address=5)
    run = store.create_run(spec_factory(trials=1))
    store.add_evaluations(run["id"], generation=0, params=[V] * 20)
    assert len(store.claim("w-1-0", max_jobs=2, address="10.0.0.1")) == 2
    assert len(store.claim("w-1-0", max_jobs=2, address="10.0.0.1")) == 1  # the worker's cap: 3
    assert store.claim("w-1-0", max_jobs=2, address="10.0.0.1") == []
    assert len(store.claim("w-2-0", max_jobs=9, address="10.0.0.1")) == 2  # the address's cap: 5
    assert store.claim("w-3-0", max_jobs=9, address="10.0.0.1") == []
    assert len(store.claim("w-4-0", max_jobs=9, address="10.0.0.2")) == 3  # another address
    (job,) = store.claim("w-5-0", max_jobs=1, address="10.0.0.3")
    assert store.post_result(job["job_id"], "w-5-0", job["lease_token"], TrialOutcome(fitness=1.0))
    assert len(store.claim("w-5-0", max_jobs=9, address="10.0.0.3")) == 3  # a result frees its place


def test_heartbeats_cannot_extend_a_lease_beyond_its_lifetime(store_factory, backend, spec_factory, clock):
    store = store_factory(backend, lease_s=60.0, max_lease_s=150.0, clock=clock)
    run = store.create_run(spec_factory(trials=1))
    store.add_evaluations(run["id"], generation=0, params=[V])
    (job,) = store.claim("w-1-0")
    started = clock.now
    clock.now += 50
    assert store.heartbeat(job["job_id"], "w-1-0", job["lease_token"]) == iso(started + 110)
    clock.now += 50
    assert store.heartbeat(job["job_id"], "w-1-0", job["lease_token"]) == iso(started + 150)  # not 160
    clock.now += 45
    assert store.heartbeat(job["job_id"], "w-1-0", job["lease_token"]) == iso(started + 150)
    clock.now += 10  # past the lifetime: the job goes to another worker
    (again,) = store.claim("w-2-0")
    assert again["job_id"] == job["job_id"] and again["attempt"] == 2
    with pytest.raises(LeaseLost):
        store.heartbeat(job["job_id"], "w-1-0", job["lease_token"])


def test_a_page_with_metrics_ends_at_its_byte_budget(store, make_run, monkeypatch):
    """Issue 33, item 4: 60 trials of 1 MB of metrics made one page 59 MB. A page with
    metrics ends once they weigh the budget, its cursor leads on, and no evaluation is lost."""
    import modgait.server.store.base as base

    monkeypatch.setattr(base, "MAX_PAGE_METRICS_BYTES", 10_000)
    run = make_run(trials=1)
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[V] * 7)
    for job in store.claim("w-1-0", max_jobs=7):
        metrics = {"blob": "x" * 3000}
        assert store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(fitness=1.0, metrics=metrics))
    pages, cursor = [], None
    while True:
        page, cursor = store.list_evaluations(run["id"], limit=100, cursor=cursor)
        pages.append([ev["id"] for ev in page])
        assert all(ev["trials"][0]["metrics"] == {"blob": "x" * 3000} for ev in page)
        if cursor is None:
            break
    assert [len(p) for p in pages] == [3, 3, 1] and [i for p in pages for i in p] == ids
    bare, cursor = store.list_evaluations(run["id"], limit=100, with_metrics=False)  # no metrics: no cut
    assert len(bare) == 7 and cursor is None


def test_the_worker_registry_is_paged_and_pruned(store_factory, backend, spec_factory, clock):
    """Issue 33, item 6: 3,000 made-up worker ids stayed registered for good and /workers
    listed them all in one answer."""
    from modgait.server.store import InvalidArgument

    store = store_factory(backend, worker_retention_s=3600.0, lease_s=7200.0, max_lease_s=7200.0, clock=clock)
    run = store.create_run(spec_factory(trials=1))
    store.add_evaluations(run["id"], generation=0, params=[V])
    (held,) = store.claim("holder-1-0")  # holds its job: kept, however long it is silent
    for i in range(5):
        clock.advance(1)
        store.claim(f"fake-{i}-0")
    pages, cursor = [], None
    while True:
        page, cursor = store.workers_page(limit=2, cursor=cursor)
        pages.append([w["worker_id"] for w in page])
        if cursor is None:
            break
    assert pages == [["fake-4-0", "fake-3-0"], ["fake-2-0", "fake-1-0"], ["fake-0-0", "holder-1-0"]]
    for forged in ("nonsense", "nan~x", "1~"):
        with pytest.raises(InvalidArgument):
            store.workers_page(limit=2, cursor=forged)
    assert store.workers_page(limit=2, cursor="-1e400~a") == ([], None)  # beyond a double: after everything
    assert len(store.workers_page(limit=9, cursor="1e400~a")[0]) == 6  # before everything
    clock.advance(3600 + 61)  # past the retention, and past the claims' pruning interval
    store.claim("fresh-1-0")  # a claim prunes (at most once a minute per process)
    assert sorted(w["worker_id"] for w in store.list_workers()) == ["fresh-1-0", "holder-1-0"]
    assert store.prune_workers(clock.now + 1) == 1  # the fresh one (it holds nothing), not the holder
    assert [w["worker_id"] for w in store.list_workers()] == ["holder-1-0"] and held["job_id"]

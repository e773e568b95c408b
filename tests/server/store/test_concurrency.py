"""Concurrency: many threads / processes claiming at once; every job exactly once.

Runs on SQLite (threads, and processes on one file) and on a live MongoDB when
``MODGAIT_TEST_MONGO_URI`` is set. mongomock is not thread-safe, so it is left out.
"""

from __future__ import annotations

import multiprocessing as mp
import threading
from collections import Counter

import pytest
from modgait.server.store import TrialOutcome, open_store

SPEC = {
    "name": "concurrency",
    "problem": {"kind": "benchmark", "function": "sphere", "dimension": 2},
    "dimension": 2,
    "algorithm": {"name": "random", "options": {}},
    "budget": {"max_evaluations": None, "max_generations": None},
    "aggregate": "min",
    "seed": 3,
}


@pytest.fixture(params=["sqlite", "mongo"])
def shared(request, store_factory):
    return store_factory(request.param, lease_s=60.0)


def _fitness(job):
    return float(job["params"][0] * 10 + job["trial"])


def _worker_loop(store, worker, max_jobs, claimed, barrier):
    barrier.wait()
    while True:
        jobs = store.claim(worker, max_jobs=max_jobs)
        if not jobs:
            return
        for job in jobs:
            claimed.append(job["job_id"])
            assert store.post_result(job["job_id"], worker, job["lease_token"], TrialOutcome(fitness=_fitness(job)))


def test_threads_claim_every_job_exactly_once(shared):
    run = shared.create_run({**SPEC, "trials": 3})
    shared.add_evaluations(run["id"], generation=0, params=[[i / 100, 0.0] for i in range(80)])
    claimed: list[str] = []
    n = 16
    barrier = threading.Barrier(n)
    threads = [
        threading.Thread(target=_worker_loop, args=(shared, f"t-{i}-0", 1 + i % 4, claimed, barrier)) for i in range(n)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    counts = Counter(claimed)
    assert len(counts) == 240 and set(counts.values()) == {1}
    got = shared.get_run(run["id"])
    assert got["counts"]["done"] == 80
    evs = list(shared.iter_evaluations(run["id"]))
    # min over trials 0..2 of (10 p0 + trial) is 10 p0: one correct aggregate each
    assert all(ev["fitness"] == pytest.approx(ev["params"][0] * 10) for ev in evs)
    assert got["best"]["fitness"] == pytest.approx(0.79 * 10)


def test_last_two_trials_finishing_together_give_one_aggregate(shared):
    run = shared.create_run({**SPEC, "trials": 2, "aggregate": "mean"})
    shared.add_evaluations(run["id"], generation=0, params=[[i / 50, 0.0] for i in range(40)])
    first = shared.claim("a-1-0", max_jobs=100)
    by_trial = {0: [j for j in first if j["trial"] == 0], 1: [j for j in first if j["trial"] == 1]}
    barrier = threading.Barrier(2)

    def finish(trial):
        barrier.wait()
        for job in by_trial[trial]:
            # both trials were claimed by a-1-0; post as that worker from two threads
            shared.post_result(job["job_id"], "a-1-0", job["lease_token"], TrialOutcome(fitness=_fitness(job)))

    threads = [threading.Thread(target=finish, args=(t,)) for t in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    evs = list(shared.iter_evaluations(run["id"]))
    assert all(ev["status"] == "done" for ev in evs)
    assert all(ev["fitness"] == pytest.approx(ev["params"][0] * 10 + 0.5) for ev in evs)
    assert shared.get_run(run["id"])["best"]["fitness"] == pytest.approx(0.78 * 10 + 0.5)


def _process_main(url, worker, queue, start):
    store = open_store(url)
    start.wait()
    mine = []
    while True:
        jobs = store.claim(worker, max_jobs=2)
        if not jobs:
            break
        for job in jobs:
            mine.append(job["job_id"])
            store.post_result(job["job_id"], worker, job["lease_token"], TrialOutcome(fitness=_fitness(job)))
    queue.put(mine)
    store.close()


@pytest.mark.parametrize("backend_name", ["sqlite", "mongo"])
def test_processes_claim_every_job_once(store_factory, backend_name):
    store = store_factory(backend_name)
    run = store.create_run({**SPEC, "trials": 2})
    store.add_evaluations(run["id"], generation=0, params=[[i / 100, 0.0] for i in range(60)])
    ctx = mp.get_context("fork")
    queue, start = ctx.Queue(), ctx.Event()
    procs = [ctx.Process(target=_process_main, args=(store.url, f"p-{i}-0", queue, start)) for i in range(4)]
    for p in procs:
        p.start()
    start.set()
    results = [queue.get(timeout=60) for _ in procs]
    for p in procs:
        p.join(timeout=30)
        assert p.exitcode == 0
    counts = Counter(job for part in results for job in part)
    assert len(counts) == 120 and set(counts.values()) == {1}
    assert store.get_run(run["id"])["counts"]["done"] == 60

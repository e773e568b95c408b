"""Store contract: claims, leases, results, aggregates, workers."""

from __future__ import annotations

import statistics

import pytest
from modgait.server.store import LeaseLost, NotFound, TrialOutcome

V = [0.1, 0.2, 0.3]


def test_claim_is_fifo_and_bounded(store, make_run):
    run = make_run(trials=2)
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[V, V, V])
    jobs = store.claim("w-1-0", max_jobs=3)
    assert [(j["evaluation_id"], j["trial"]) for j in jobs] == [(ids[0], 0), (ids[0], 1), (ids[1], 0)]
    job = jobs[0]
    assert job["params"] == V and job["problem"]["function"] == "sphere"
    assert job["attempt"] == 1 and job["run_id"] == run["id"] and job["lease_expires_at"].endswith("Z")
    rest = store.claim("w-2-0", max_jobs=10)
    assert len(rest) == 3
    assert not {j["job_id"] for j in jobs} & {j["job_id"] for j in rest}
    assert store.claim("w-3-0", max_jobs=10) == []
    assert store.get_run(run["id"])["counts"]["running"] == 3


def test_claim_by_run(store, make_run):
    a, b = make_run(trials=1), make_run(trials=1)
    store.add_evaluations(a["id"], generation=0, params=[V])
    store.add_evaluations(b["id"], generation=0, params=[V])
    jobs = store.claim("w-1-0", max_jobs=5, run_id=b["id"])
    assert [j["run_id"] for j in jobs] == [b["id"]]


def test_heartbeat_extends_lease(store, make_run, clock):
    run = make_run(trials=1)
    store.add_evaluations(run["id"], generation=0, params=[V])
    job = store.claim("w-1-0")[0]
    clock.advance(50)
    new_lease = store.heartbeat(job["job_id"], "w-1-0", job["lease_token"])
    assert new_lease > job["lease_expires_at"]
    clock.advance(50)  # 100 s after the claim, 50 s after the heartbeat: still held
    assert store.claim("w-2-0") == []
    assert store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(fitness=1.0))


def test_heartbeat_errors(store, make_run):
    run = make_run(trials=1)
    store.add_evaluations(run["id"], generation=0, params=[V])
    job = store.claim("w-1-0")[0]
    with pytest.raises(LeaseLost):
        store.heartbeat(job["job_id"], "w-2-0", job["lease_token"])
    with pytest.raises(NotFound):
        store.heartbeat("nope", "w-1-0", job["lease_token"])
    store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(fitness=1.0))
    with pytest.raises(LeaseLost):
        store.heartbeat(job["job_id"], "w-1-0", job["lease_token"])


def test_results_are_idempotent(store, make_run):
    run = make_run(trials=1)
    store.add_evaluations(run["id"], generation=0, params=[V])
    job = store.claim("w-1-0")[0]
    assert store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(fitness=2.0, metrics={"path": [[0, 0, 0]]}, wall_time_s=0.4))
    assert not store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(fitness=9.0))
    assert not store.post_result(job["job_id"], "w-9-0", job["lease_token"], TrialOutcome(error="late"))
    ev = store.get_evaluation(job["evaluation_id"])
    assert ev["fitness"] == 2.0 and ev["status"] == "done"
    trial = ev["trials"][0]
    assert trial["metrics"] == {"path": [[0, 0, 0]]} and trial["wall_time_s"] == 0.4
    assert trial["worker_id"] == "w-1-0" and trial["attempts"] == 1 and trial["finished_at"]
    assert store.get_run(run["id"])["best"]["fitness"] == 2.0


def test_result_from_non_holder_changes_nothing(store, make_run):
    run = make_run(trials=1)
    store.add_evaluations(run["id"], generation=0, params=[V, V])
    job = store.claim("w-1-0")[0]
    with pytest.raises(LeaseLost):
        store.post_result(job["job_id"], "w-2-0", job["lease_token"], TrialOutcome(fitness=5.0))
    pending = store.get_evaluations([e["id"] for e in store.list_evaluations(run["id"])[0]])[1]
    with pytest.raises(LeaseLost):  # nobody holds a pending job
        store.post_result(pending["trials"][0]["job_id"], "w-1-0", job["lease_token"], TrialOutcome(fitness=1.0))
    with pytest.raises(NotFound):
        store.post_result("nope", "w-1-0", job["lease_token"], TrialOutcome(fitness=1.0))
    assert store.get_evaluation(job["evaluation_id"])["status"] == "running"
    assert store.get_run(run["id"])["counts"] == {"pending": 1, "running": 1, "done": 0, "failed": 0}


@pytest.mark.parametrize(
    ("name", "fn"),
    [("min", min), ("max", max), ("mean", statistics.fmean), ("median", statistics.median)],
)
def test_aggregate(store, make_run, name, fn):
    run = make_run(trials=4, aggregate=name)
    store.add_evaluations(run["id"], generation=0, params=[V])
    values = [0.5, -1.25, 3.0, 2.0]
    for job in store.claim("w-1-0", max_jobs=4):
        ev = store.get_evaluation(job["evaluation_id"])
        assert ev["status"] == "running" and ev["fitness"] is None
        store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(fitness=values[job["trial"]]))
    ev = store.get_evaluation(job["evaluation_id"])
    assert ev["status"] == "done"
    assert ev["fitness"] == pytest.approx(fn(values))


def test_expired_lease_is_reclaimed_with_next_attempt(store, make_run, clock):
    run = make_run(trials=1)
    store.add_evaluations(run["id"], generation=0, params=[V])
    first = store.claim("w-1-0")[0]
    clock.advance(61)
    second = store.claim("w-2-0")
    assert [j["job_id"] for j in second] == [first["job_id"]]
    assert second[0]["attempt"] == 2 and second[0]["seed"] == first["seed"]
    with pytest.raises(LeaseLost):
        store.post_result(first["job_id"], "w-1-0", first["lease_token"], TrialOutcome(fitness=1.0))
    with pytest.raises(LeaseLost):
        store.heartbeat(first["job_id"], "w-1-0", first["lease_token"])
    assert store.post_result(first["job_id"], "w-2-0", second[0]["lease_token"], TrialOutcome(fitness=3.0))
    trial = store.get_evaluation(first["evaluation_id"])["trials"][0]
    assert (trial["worker_id"], trial["attempts"], trial["fitness"]) == ("w-2-0", 2, 3.0)


def test_late_result_before_anyone_reclaims_is_accepted(store, make_run, clock):
    run = make_run(trials=1)
    store.add_evaluations(run["id"], generation=0, params=[V])
    job = store.claim("w-1-0")[0]
    clock.advance(120)  # expired, but no claim has swept it: still this worker's
    assert store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(fitness=1.0))


def test_max_attempts_of_expiries_fails_trial_and_evaluation(store, make_run, clock):
    run = make_run(trials=2)
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[V])
    for attempt in (1, 2, 3):
        jobs = store.claim(f"w-{attempt}-0", max_jobs=1)
        assert jobs[0]["trial"] == 0 and jobs[0]["attempt"] == attempt
        clock.advance(61)
    assert store.claim("w-9-0", max_jobs=5) == []  # failed trial; its sibling is cancelled
    ev = store.get_evaluation(ids[0])
    assert ev["status"] == "failed" and ev["fitness"] is None
    assert [t["status"] for t in ev["trials"]] == ["failed", "cancelled"]
    assert store.get_run(run["id"])["counts"]["failed"] == 1


def test_error_results_retry_then_fail(store, make_run):
    run = make_run(trials=1)
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[V])
    for attempt in (1, 2):
        job = store.claim("w-1-0")[0]
        assert job["attempt"] == attempt
        assert store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(error="boom"))
        with pytest.raises(LeaseLost):  # a retransmitted error is not a second error
            store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(error="boom"))
        assert store.get_evaluation(ids[0])["status"] == "running"
    job = store.claim("w-1-0")[0]
    assert store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(error="boom again"))
    ev = store.get_evaluation(ids[0])
    assert ev["status"] == "failed"
    assert ev["trials"][0]["error"] == "boom again" and ev["trials"][0]["status"] == "failed"
    assert store.claim("w-1-0") == []
    worker = {w["worker_id"]: w for w in store.list_workers()}["w-1-0"]
    assert worker["jobs_failed"] == 3 and worker["jobs_done"] == 0


def test_a_trial_handed_back_to_a_failed_evaluation_is_cancelled_not_queued(store, make_run, clock):
    """Trials still running when their evaluation fails can no longer change it: when one
    errors or its lease expires it is cancelled, not put back in the queue to be simulated
    again for nothing; a late result of one is still stored."""
    run = make_run(trials=4)
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[V])
    first, erring, expiring, finishing = store.claim("w-1-0", max_jobs=4)
    assert store.post_result(first["job_id"], "w-1-0", first["lease_token"], TrialOutcome(error="boom"))
    for attempt in (2, 3):  # the first trial fails for good on its third attempt
        (job,) = store.claim(f"w-{attempt}-0", max_jobs=1)
        assert job["job_id"] == first["job_id"] and job["attempt"] == attempt
        assert store.post_result(job["job_id"], f"w-{attempt}-0", job["lease_token"], TrialOutcome(error="boom"))
    assert store.get_evaluation(ids[0])["status"] == "failed"
    assert store.post_result(erring["job_id"], "w-1-0", erring["lease_token"], TrialOutcome(error="late error"))
    assert store.post_result(finishing["job_id"], "w-1-0", finishing["lease_token"], TrialOutcome(fitness=2.0))
    clock.advance(61)  # the third one's lease runs out
    assert store.claim("w-9-0", max_jobs=5) == []
    ev = store.get_evaluation(ids[0])
    assert ev["status"] == "failed" and ev["fitness"] is None
    assert [t["status"] for t in ev["trials"]] == ["failed", "cancelled", "cancelled", "done"]
    worker = {w["worker_id"]: w for w in store.list_workers()}["w-1-0"]
    assert (worker["jobs_failed"], worker["jobs_done"]) == (2, 1)


def test_one_sweep_that_fails_an_evaluation_cancels_its_sibling_expiring_with_it(store, make_run, clock):
    """Two trials of one evaluation expire together: one on its last attempt (it fails, and
    the evaluation with it), one on its first. Whatever order the sweep takes them in, the
    second is cancelled, not handed out again."""
    run = make_run(trials=2)
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[V])
    last, sibling = store.claim("w-1-0", max_jobs=2)
    held = last
    for attempt in (2, 3):  # the first trial's earlier attempts end in errors
        assert store.post_result(last["job_id"], f"w-{attempt - 1}-0", held["lease_token"], TrialOutcome(error="boom"))
        (held,) = store.claim(f"w-{attempt}-0", max_jobs=1)
        job = held
        assert job["job_id"] == last["job_id"] and job["attempt"] == attempt
    clock.advance(61)  # both leases run out: attempt 3 of the first, attempt 1 of the sibling
    assert store.claim("w-9-0", max_jobs=5) == []
    ev = store.get_evaluation(ids[0])
    assert ev["status"] == "failed" and [t["status"] for t in ev["trials"]] == ["failed", "cancelled"]


def test_workers_registry(store, make_run, clock):
    run = make_run(trials=1)
    store.add_evaluations(run["id"], generation=0, params=[V, V])
    jobs = store.claim("lab-pc.local-1234-0", max_jobs=2)
    assert store.claim("idle-host-7-0") == []
    store.post_result(jobs[0]["job_id"], "lab-pc.local-1234-0", jobs[0]["lease_token"], TrialOutcome(fitness=1.0))
    workers = {w["worker_id"]: w for w in store.list_workers()}
    busy = workers["lab-pc.local-1234-0"]
    assert busy["host"] == "lab-pc.local" and busy["jobs_done"] == 1 and busy["alive"]
    assert busy["current_job"] == jobs[1]["job_id"] and busy["running_jobs"] == 1
    assert workers["idle-host-7-0"]["current_job"] is None
    clock.advance(121)  # two lease periods without a sign of life
    assert not any(w["alive"] for w in store.list_workers())


def test_a_worker_that_says_it_exits_is_not_alive_until_it_claims_again(store, make_run, clock):
    run = make_run(trials=1)
    store.add_evaluations(run["id"], generation=0, params=[V])
    (job,) = store.claim("lab-pc-1-0", max_jobs=1)
    store.post_result(job["job_id"], "lab-pc-1-0", job["lease_token"], TrialOutcome(fitness=1.0))
    clock.advance(1)
    gone = store.worker_exited("lab-pc-1-0")
    assert not gone["alive"] and gone["exited_at"] is not None and gone["jobs_done"] == 1
    (listed,) = store.list_workers()
    assert listed == gone
    clock.advance(1)
    store.claim("lab-pc-1-0", max_jobs=1)  # restarted with the same id: seen again
    (back,) = store.list_workers()
    assert back["alive"] and back["exited_at"] is None
    with pytest.raises(NotFound):
        store.worker_exited("never-seen-1-0")


def test_legacy_pool_is_separate(store):
    run_id = store.legacy_run("rosen", 0, 3)
    assert store.legacy_run("rosen", 0, 3) == run_id
    store.add_evaluations(run_id, generation=0, params=[V])
    assert store.claim("w-1-0", max_jobs=5) == []
    jobs = store.claim("legacy", max_jobs=5, pool="legacy:rosen")
    assert len(jobs) == 1 and jobs[0]["problem"]["optim_run"] == 0
    store.legacy_post_result(jobs[0]["evaluation_id"], TrialOutcome(fitness=1.5))  # from anyone: legacy workers have no id
    assert store.get_evaluation(jobs[0]["evaluation_id"])["fitness"] == 1.5
    store.legacy_post_result(jobs[0]["evaluation_id"], TrialOutcome(fitness=9.0))  # a finished trial keeps its fitness
    assert store.get_evaluation(jobs[0]["evaluation_id"])["fitness"] == 1.5
    with pytest.raises(NotFound):
        store.legacy_post_result("nope", TrialOutcome(fitness=1.0))


def test_legacy_run_numbers_are_fresh(store):
    store.legacy_run("p", 4, 2)
    numbers = [store.legacy_next_run_num("p") for _ in range(3)]
    assert numbers == [5, 6, 7]
    assert store.legacy_next_run_num("other") == 0


def test_batched_results_report_each_outcome(store, make_run):
    run = make_run(trials=1)
    store.add_evaluations(run["id"], generation=0, params=[V, V, V])
    jobs = store.claim("w-1-0", max_jobs=2)
    other = store.claim("w-2-0", max_jobs=1)[0]
    items = [(jobs[0]["job_id"], jobs[0]["lease_token"], TrialOutcome(fitness=1.0)),
             (other["job_id"], other["lease_token"], TrialOutcome(fitness=5.0)),
             ("nope", "x", TrialOutcome(fitness=1.0)), (jobs[1]["job_id"], jobs[1]["lease_token"], TrialOutcome(error="boom"))]  # fmt: skip
    out = store.post_results("w-1-0", items)
    assert [(o["accepted"], o["error"] and o["error"]["code"]) for o in out] == [
        (True, None), (False, "lease_lost"), (False, "not_found"), (True, None)
    ]
    assert store.post_results("w-1-0", items[:1]) == [{"job_id": jobs[0]["job_id"], "accepted": False, "error": None}]
    assert store.get_evaluation(jobs[0]["evaluation_id"])["fitness"] == 1.0
    assert store.get_evaluation(other["evaluation_id"])["status"] == "running"


def test_has_claimable_hint(store, make_run, clock):
    run = make_run(trials=1)
    assert not store.has_claimable()
    store.add_evaluations(run["id"], generation=0, params=[V])
    assert store.has_claimable() and store.has_claimable(run_id=run["id"])
    assert not store.has_claimable(run_id="other") and not store.has_claimable(pool="legacy:x")
    store.claim("w-1-0")
    assert not store.has_claimable()
    clock.advance(61)
    assert store.has_claimable()  # an expired lease can be reclaimed

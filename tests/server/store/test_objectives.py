"""Store contract: a multi-objective run's trials keep every objective's value and each
evaluation gets the run's aggregate of each objective on its own; a result whose values do
not fit its run is refused, storing nothing and keeping the lease (on every backend)."""

from __future__ import annotations

import pytest
from modgait.server.store import InvalidResult, TrialOutcome

# trial -> (distance, -energy): objective 0's worst trial is not objective 1's
VALUES = {0: [2.0, -5.0], 1: [1.0, -3.0], 2: [3.0, -9.0]}
# a stored problem of two objectives (the store reads only their names: it knows no problem schema)
TWO_OBJECTIVES = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"},
                  "objectives": [{"name": "distance", "options": {}}, {"name": "energy", "options": {}}]}


def _multi(make_run, aggregate: str = "min", trials: int = 3):
    return make_run(trials=trials, aggregate=aggregate, problem=TWO_OBJECTIVES)


def test_each_objective_is_aggregated_on_its_own(store, make_run):
    run = _multi(make_run)
    (eid,), _ = store.add_evaluations(run["id"], generation=0, params=[[0.1, 0.2, 0.3]])
    for job in store.claim("w-1-0", max_jobs=3):
        values = VALUES[job["trial"]]
        assert store.post_result(job["job_id"], "w-1-0", job["lease_token"],
                                 TrialOutcome(fitness=values[0], fitnesses=values))
    ev = store.get_evaluation(eid)
    assert ev["status"] == "done"
    assert ev["fitness"] == 1.0  # the first objective's min: what fitness, best and history follow
    assert ev["fitnesses"] == [1.0, -9.0]  # each objective's own worst trial
    assert [t["fitnesses"] for t in ev["trials"]] == [VALUES[0], VALUES[1], VALUES[2]]
    assert store.get_run(run["id"])["best"]["fitness"] == 1.0
    (listed,) = store.list_evaluations(run["id"])[0]
    assert listed["fitnesses"] == [1.0, -9.0]


def test_batched_results_aggregate_alike(store, make_run):
    run = _multi(make_run, aggregate="mean")
    (eid,), _ = store.add_evaluations(run["id"], generation=0, params=[[0.1, 0.2, 0.3]])
    jobs = store.claim("w-1-0", max_jobs=3)
    store.post_results("w-1-0", [(j["job_id"], j["lease_token"],
                                  TrialOutcome(fitness=VALUES[j["trial"]][0], fitnesses=VALUES[j["trial"]]))
                                 for j in jobs])
    ev = store.get_evaluation(eid)
    assert ev["fitness"] == 2.0 and ev["fitnesses"] == [2.0, -17.0 / 3]


def test_a_single_objective_evaluation_has_no_fitnesses(store, make_run):
    run = make_run(trials=1)
    (eid,), _ = store.add_evaluations(run["id"], generation=0, params=[[0.1, 0.2, 0.3]])
    (job,) = store.claim("w-1-0", max_jobs=1)
    store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(fitness=1.5))
    ev = store.get_evaluation(eid)
    assert ev["fitness"] == 1.5 and "fitnesses" not in ev and "fitnesses" not in ev["trials"][0]


def test_a_validation_scores_each_objective_on_the_held_out_trials(store, make_run):
    run = _multi(make_run, trials=1)
    store.add_evaluations(run["id"], generation=0, params=[[0.1, 0.2, 0.3], [0.3, 0.2, 0.1]])
    for job in store.claim("w-1-0", max_jobs=2):
        values = [1.0, -4.0] if job["trial"] == 0 and store.get_evaluation(job["evaluation_id"])["index"] == 0 else [2.0, -6.0]
        store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(fitness=values[0], fitnesses=values))
    store.update_run(run["id"], status="finished")
    made, _ = store.create_validation(run["id"], top=1, trials=2)  # the best by the first objective: index 1
    held = {0: [1.5, -5.0], 1: [2.5, -7.0]}  # by held-out evaluation
    index_of = {ev["id"]: ev["index"] for ev in store.list_evaluations(made["id"], with_metrics=False)[0]}
    for job in store.claim("w-1-0", max_jobs=10):
        values = held[index_of[job["evaluation_id"]]]
        store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(fitness=values[0], fitnesses=values))
    ((vector,),) = [v["vectors"] for v in store.validations(run["id"])]
    assert vector["index"] == 1 and vector["fitnesses"] == [2.0, -6.0]
    assert vector["score"] == 2.0 and vector["objective_scores"] == [2.0, -6.0]  # each the mean of 2 held-out evaluations


# ------------------------------------------------- fitnesses that do not fit the run
def _held(store, job) -> bool:
    """The poster still holds the job: its lease extends, so a corrected result may follow."""
    return bool(store.heartbeat(job["job_id"], "w-1-0", job["lease_token"]))


@pytest.mark.parametrize("fitnesses", [None, [2.0, -5.0, 1.0]])
def test_a_multi_objective_result_without_one_value_per_objective_is_refused_and_nothing_stored(store, make_run, fitnesses):
    run = _multi(make_run, trials=1)
    (eid,), _ = store.add_evaluations(run["id"], generation=0, params=[[0.1, 0.2, 0.3]])
    (job,) = store.claim("w-1-0", max_jobs=1)
    with pytest.raises(InvalidResult, match=r"^fitnesses: .* has 2 objectives \(distance, energy\)"):
        store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(fitness=2.0, fitnesses=fitnesses))
    ev = store.get_evaluation(eid)
    assert ev["status"] == "running" and ev["trials"][0]["status"] == "running" and ev["trials"][0]["fitness"] is None
    assert [w["jobs_done"] for w in store.list_workers()] == [0]
    assert _held(store, job)
    assert store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(fitness=2.0, fitnesses=[2.0, -5.0]))
    assert store.get_evaluation(eid)["fitnesses"] == [2.0, -5.0]


def test_a_single_objective_result_with_fitnesses_is_refused(store, make_run):
    run = make_run(trials=1)
    (eid,), _ = store.add_evaluations(run["id"], generation=0, params=[[0.1, 0.2, 0.3]])
    (job,) = store.claim("w-1-0", max_jobs=1)
    with pytest.raises(InvalidResult, match="has one objective"):
        store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(fitness=2.0, fitnesses=[2.0, -5.0]))
    assert store.get_evaluation(eid)["trials"][0]["status"] == "running" and _held(store, job)
    assert store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(fitness=2.0))


def test_an_error_result_of_a_multi_objective_run_needs_no_values(store, make_run):
    run = _multi(make_run, trials=1)
    store.add_evaluations(run["id"], generation=0, params=[[0.1, 0.2, 0.3]])
    (job,) = store.claim("w-1-0", max_jobs=1)
    assert store.post_result(job["job_id"], "w-1-0", job["lease_token"], TrialOutcome(error="diverged"))


def test_a_batch_refuses_only_its_misshaped_items_and_keeps_their_leases(store, make_run):
    run = _multi(make_run)
    (eid,), _ = store.add_evaluations(run["id"], generation=0, params=[[0.1, 0.2, 0.3]])
    jobs = sorted(store.claim("w-1-0", max_jobs=3), key=lambda j: j["trial"])
    shapes = {0: VALUES[0], 1: VALUES[1][:1] * 3, 2: VALUES[2]}  # trial 1: three values for two objectives
    outcomes = store.post_results("w-1-0", [(j["job_id"], j["lease_token"],
                                             TrialOutcome(fitness=shapes[j["trial"]][0], fitnesses=shapes[j["trial"]]))
                                            for j in jobs])
    assert [(o["accepted"], (o["error"] or {}).get("code")) for o in outcomes] == [
        (True, None), (False, "invalid_fitnesses"), (True, None)]
    assert outcomes[1]["error"]["message"].startswith("fitnesses: ") and "got 3 values" in outcomes[1]["error"]["message"]
    ev = store.get_evaluation(eid)
    assert [t["status"] for t in ev["trials"]] == ["done", "running", "done"] and ev["status"] == "running"
    assert "fitnesses" not in ev["trials"][1] and [w["jobs_done"] for w in store.list_workers()] == [2]
    assert _held(store, jobs[1])
    (again,) = store.post_results("w-1-0", [(jobs[1]["job_id"], jobs[1]["lease_token"],
                                             TrialOutcome(fitness=VALUES[1][0], fitnesses=VALUES[1]))])
    assert again["accepted"] and store.get_evaluation(eid)["fitnesses"] == [1.0, -9.0]

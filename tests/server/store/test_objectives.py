"""Store contract: a multi-objective run's trials keep every objective's value and each
evaluation gets the run's aggregate of each objective on its own (on every backend)."""

from __future__ import annotations

from modgait.server.store import TrialOutcome

# trial -> (distance, -energy): objective 0's worst trial is not objective 1's
VALUES = {0: [2.0, -5.0], 1: [1.0, -3.0], 2: [3.0, -9.0]}


def _multi(make_run, aggregate: str = "min"):
    return make_run(trials=3, aggregate=aggregate)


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
    run = make_run(trials=1)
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

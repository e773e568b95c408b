"""Store contract: batches posted with prune_below (an evaluation is pruned once one of its
trials scores below it; docs/api.md, "Pruning")."""

from __future__ import annotations

import pytest
from modgait.server.store import InvalidArgument, TrialOutcome

V = [0.1, 0.2, 0.3]


def _post(store, job, fitness, worker="w-1-0"):
    return store.post_result(job["job_id"], worker, job["lease_token"], TrialOutcome(fitness=fitness))


def test_a_pruning_batch_is_handed_out_trial_by_trial(store, make_run):
    run = make_run(trials=3)
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[V, V], prune_below=2.0)
    jobs = store.claim("w-1-0", max_jobs=3)
    assert [(j["evaluation_id"], j["trial"]) for j in jobs] == [(ids[0], 0), (ids[1], 0), (ids[0], 1)]


def test_a_trial_below_the_threshold_prunes_its_evaluation_and_cancels_its_queued_trials(store, make_run):
    run = make_run(trials=3)
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[V, V, V], prune_below=2.0)
    first = {j["evaluation_id"]: j for j in store.claim("w-1-0", max_jobs=3)}  # every trial 0
    assert _post(store, first[ids[0]], 1.5)
    assert _post(store, first[ids[1]], 2.0)  # at the threshold: not below it
    pruned = store.get_evaluation(ids[0])
    assert (pruned["status"], pruned["fitness"], pruned["upper_bound"], pruned["prune_below"]) == ("pruned", None, 1.5, 2.0)
    assert [t["status"] for t in pruned["trials"]] == ["done", "cancelled", "cancelled"]
    assert store.get_evaluation(ids[1])["status"] == "running"
    rest = store.claim("w-2-0", max_jobs=10)
    assert sorted((j["evaluation_id"], j["trial"]) for j in rest) == sorted(
        [(ids[1], 1), (ids[1], 2), (ids[2], 1), (ids[2], 2)]
    )
    assert store.get_run(run["id"])["counts"]["pruned"] == 1


def test_a_pruned_evaluation_is_never_a_fitness(store, make_run, finish):
    """Its bound is not the best, not in the history and not among the done ones, though
    it is higher than every done fitness."""
    run = make_run(trials=2)
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[V, V], prune_below=5.0)
    jobs = store.claim("w-1-0", max_jobs=4)
    assert _post(store, jobs[0], 4.0)  # (ids[0], 0): prunes it, and cancels (ids[0], 1)
    finish(store, [j for j in jobs if j["evaluation_id"] == ids[1]], "w-1-0", lambda j: 6.0 + j["trial"])
    assert [store.get_evaluation(i)["status"] for i in ids] == ["pruned", "done"]
    assert store.best_evaluation(run["id"])["id"] == ids[1]
    assert store.get_run(run["id"])["best"]["fitness"] == 6.0
    [row] = store.history(run["id"])
    assert (row["evaluations"], row["best"], row["worst"]) == (1, 6.0, 6.0)
    done, _ = store.list_evaluations(run["id"], status="done")
    assert [ev["id"] for ev in done] == [ids[1]]
    by_fitness, _ = store.list_evaluations(run["id"], sort="-fitness")
    assert [ev["id"] for ev in by_fitness] == [ids[1], ids[0]]  # no fitness: last


def test_a_pruned_evaluation_cancels_its_running_trials_and_refuses_their_results(store, make_run):
    run = make_run(trials=3)
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[V], prune_below=2.0)
    t0, t1 = store.claim("w-1-0", max_jobs=2)
    assert (t0["prune_below"], t1["prune_below"]) == (2.0, 2.0)  # so a holder can skip the rest
    assert _post(store, t0, 1.0)
    assert not _post(store, t1, 0.5)  # refused: the evaluation was final and told before it came
    ev = store.get_evaluation(ids[0])
    assert (ev["status"], ev["upper_bound"]) == ("pruned", 1.0)
    assert [(t["status"], t["fitness"]) for t in ev["trials"]] == [("done", 1.0), ("cancelled", None), ("cancelled", None)]
    assert store.get_run(run["id"])["counts"]["running"] == 0


def test_without_a_trial_below_it_an_evaluation_is_done_as_ever(store, make_run, finish):
    run = make_run(trials=2)
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[V], prune_below=2.0)
    finish(store, store.claim("w-1-0", max_jobs=2), "w-1-0", lambda j: 2.0 + j["trial"])
    ev = store.get_evaluation(ids[0])
    assert (ev["status"], ev["fitness"], ev["upper_bound"]) == ("done", 2.0, None)


@pytest.mark.parametrize("aggregate", ["mean", "median", "max"])
def test_prune_below_needs_a_min_run(store, make_run, aggregate):
    run = make_run(aggregate=aggregate)
    with pytest.raises(InvalidArgument, match="prune_below"):
        store.add_evaluations(run["id"], generation=0, params=[V], prune_below=1.0)


def test_a_repost_keeps_the_first_threshold(store, make_run):
    run = make_run(trials=1)
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[V], batch_key="g0", prune_below=1.0)
    again, created = store.add_evaluations(run["id"], generation=0, params=[V], batch_key="g0", prune_below=3.0)
    assert (again, created) == (ids, False)
    assert store.get_evaluation(ids[0])["prune_below"] == 1.0


def test_mongo_completes_a_half_written_pruning_batch_with_its_first_threshold(store_factory, spec_factory, monkeypatch):
    """A keyed post that died once it had claimed its key, before its evaluations, posted again
    without a threshold: the batch is completed as it was first posted (threshold and claim order)."""
    from modgait.server.store.mongo import evaluations as mongo_evals

    store = store_factory("mongomock")
    run = store.create_run(spec_factory(trials=2))
    real = mongo_evals.insert_ignoring_duplicates

    def dies(collection, docs):
        raise RuntimeError("server killed")

    monkeypatch.setattr(mongo_evals, "insert_ignoring_duplicates", dies)
    with pytest.raises(RuntimeError):
        store.add_evaluations(run["id"], generation=0, params=[V, V], batch_key="g0", prune_below=1.0)
    monkeypatch.setattr(mongo_evals, "insert_ignoring_duplicates", real)
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[V, V], batch_key="g0")
    assert [store.get_evaluation(i)["prune_below"] for i in ids] == [1.0, 1.0]
    jobs = store.claim("w-1-0", max_jobs=4)
    assert [(j["evaluation_id"], j["trial"], j["prune_below"]) for j in jobs] == [
        (ids[0], 0, 1.0), (ids[1], 0, 1.0), (ids[0], 1, 1.0), (ids[1], 1, 1.0)]

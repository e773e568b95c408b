"""Store contract: held-out validations, a linked run of held-out evaluations of a run's best."""

from __future__ import annotations

from typing import Any

import pytest
from modgait.protocol.seeds import derive_seed, held_out_run_seed
from modgait.server.store import Conflict, InvalidArgument, NotFound, Store


def _finished_run(store: Store, make_run: Any, finish: Any, fits: list[float]) -> dict[str, Any]:
    """A finished run of one evaluation per fitness in `fits` (every trial that fitness)."""
    run = make_run(trials=2)
    ids, _ = store.add_evaluations(run["id"], generation=0, params=[[f / 10, 0.0, 0.0] for f in fits])
    jobs = store.claim("w-0", max_jobs=100, run_id=run["id"])
    by_eval = dict(zip(ids, fits, strict=True))
    finish(store, jobs, "w-0", lambda job: by_eval[job["evaluation_id"]])
    store.update_run(run["id"], status="finished")
    return store.get_run(run["id"])


def test_a_validation_is_a_linked_run_of_the_best_vectors_on_held_out_seeds(store, make_run, finish) -> None:
    run = _finished_run(store, make_run, finish, [1.0, 3.0, 2.0, 3.0])
    made, created = store.create_validation(run["id"], top=2, trials=4)
    assert created and made["validates"] == run["id"] and "validates" not in store.get_run(run["id"])
    assert made["seed"] == held_out_run_seed(run["seed"]) and made["trials"] == 2 and made["status"] == "running"
    assert made["problem"] == run["problem"] and made["aggregate"] == run["aggregate"]
    # the best two (3.0 at index 1 before 3.0 at index 3), each posted twice: two held-out evaluations of two trials
    evs, _ = store.list_evaluations(made["id"], with_metrics=False)
    assert [ev["params"][0] for ev in evs] == [0.3, 0.3, 0.3, 0.3] and [ev["index"] for ev in evs] == [0, 1, 2, 3]
    assert [t["seed"] for t in evs[1]["trials"]] == [derive_seed(made["seed"], 1, t) for t in range(2)]
    assert store.get_run(run["id"])["counts"]["done"] == 4  # the run's own history untouched
    (pending,) = store.validations(run["id"])
    assert pending["status"] == "running" and [v["score"] for v in pending["vectors"]] == [None, None]

    jobs = store.claim("w-1", max_jobs=100)
    assert {job["run_id"] for job in jobs} == {made["id"]} and len(jobs) == 8
    index_of = {ev["id"]: ev["index"] for ev in evs}
    finish(store, jobs, "w-1", lambda job: 10.0 * index_of[job["evaluation_id"]] + job["trial"])
    evs, _ = store.list_evaluations(made["id"], with_metrics=False)
    (done,) = store.validations(run["id"])
    first, second = done["vectors"]
    assert done["status"] == "done" and done["top"] == 2 and done["trials"] == 4 and done["trials_per_evaluation"] == 2
    assert (first["rank"], first["index"], first["fitness"]) == (1, 1, 3.0) and second["index"] == 3
    assert first["trials"] == [0.0, 1.0, 10.0, 11.0] and first["scores"] == [0.0, 10.0] == [ev["fitness"] for ev in evs[:2]]
    assert first["score"] == 5.0 and second["score"] == 25.0 and first["status"] == "done"
    assert first["evaluations"] == [ev["id"] for ev in evs[:2]] and first["params"] == [0.3, 0.0, 0.0]


def test_asking_again_returns_the_same_validation(store, make_run, finish, clock) -> None:
    run = _finished_run(store, make_run, finish, [1.0, 2.0])
    made, created = store.create_validation(run["id"])
    again, twice = store.create_validation(run["id"], top=1, trials=6)  # the default: three evaluations
    assert created and not twice and again["id"] == made["id"] and again["counts"]["pending"] == 3
    clock.advance(1.0)
    other, new = store.create_validation(run["id"], top=2)
    assert new and other["id"] != made["id"]
    assert [v["id"] for v in store.validations(run["id"])] == [made["id"], other["id"]]


def test_what_cannot_be_validated_is_refused(store, make_run, finish) -> None:
    open_run = make_run(trials=2)
    with pytest.raises(Conflict) as err:
        store.create_validation(open_run["id"])
    assert err.value.code == "run_open"
    store.update_run(open_run["id"], status="cancelled")
    with pytest.raises(Conflict) as err:
        store.create_validation(open_run["id"])
    assert err.value.code == "nothing_to_validate"
    run = _finished_run(store, make_run, finish, [1.0])
    with pytest.raises(InvalidArgument, match="multiple"):
        store.create_validation(run["id"], trials=3)
    made, _ = store.create_validation(run["id"])
    store.update_run(made["id"], status="finished")
    with pytest.raises(InvalidArgument, match="validation run"):
        store.create_validation(made["id"])
    cancelled, _ = store.create_validation(run["id"], trials=2)
    store.update_run(cancelled["id"], status="cancelled")
    with pytest.raises(Conflict) as err:
        store.create_validation(run["id"], trials=2)
    assert err.value.code == "validation_closed" and cancelled["id"] in str(err.value)
    with pytest.raises(NotFound):
        store.create_validation("0" * 32)
    with pytest.raises(NotFound):
        store.validations("0" * 32)


def test_a_creation_cut_short_before_its_batch_is_completed(store, make_run, finish) -> None:
    from modgait.server.store import validation

    run = _finished_run(store, make_run, finish, [1.0, 2.0])
    sources, _ = store.list_evaluations(run["id"], status="done", sort="-fitness", limit=1, with_metrics=False)
    half, _ = store._insert_validation(validation.validation_spec(run, sources, 1, 6))  # a crash before its batch
    assert half["counts"]["pending"] == 0
    made, created = store.create_validation(run["id"])
    assert not created and made["id"] == half["id"] and made["counts"]["pending"] == 3


def test_of_two_inserts_of_one_validation_the_second_gets_the_first(store, make_run, finish) -> None:
    from modgait.server.store import validation

    run = _finished_run(store, make_run, finish, [1.0])
    sources, _ = store.list_evaluations(run["id"], status="done", sort="-fitness", limit=1, with_metrics=False)
    spec = validation.validation_spec(run, sources, 1, 6)
    first, made = store._insert_validation(spec)
    second, again = store._insert_validation(spec)  # as a concurrent twin whose look-up found nothing
    assert made and not again and second["id"] == first["id"]
    assert [r["id"] for r in store._validation_runs(run["id"])] == [first["id"]]


def test_a_validation_on_a_patched_problem_is_one_of_its_own(store, make_run, finish, clock) -> None:
    run = _finished_run(store, make_run, finish, [1.0, 2.0])
    own, _ = store.create_validation(run["id"])
    clock.advance(1.0)
    rastrigin = {**run["problem"], "function": "rastrigin"}  # as the API's sim.problem.patched_problem makes it
    patch = {"function": "rastrigin"}
    made, created = store.create_validation(run["id"], problem=rastrigin, problem_patch=patch)
    assert created and made["id"] != own["id"] and made["problem"] == rastrigin
    assert made["seed"] == own["seed"]  # the same held-out trial seeds: the grounds are compared pair by pair
    again, twice = store.create_validation(run["id"], problem=rastrigin, problem_patch=patch)
    assert not twice and again["id"] == made["id"]
    assert store.get_run(own["id"])["problem"] == run["problem"]
    assert [(v["id"], v["problem_patch"]) for v in store.validations(run["id"])] == [(own["id"], {}),
                                                                                     (made["id"], patch)]
    jobs = store.claim("w-1", max_jobs=100, run_id=made["id"])
    assert len(jobs) == 6 and {job["problem"]["function"] for job in jobs} == {"rastrigin"}

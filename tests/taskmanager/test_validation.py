"""taskmanager.validation: a run's best re-evaluated by workers on held-out trials."""

from __future__ import annotations

import pytest
from modgait.protocol.seeds import derive_seed, held_out_run_seed
from modgait.taskmanager import RunStopped, run_spec, run_to_end
from modgait.taskmanager.validation import validate_run

SPHERE = {"kind": "benchmark", "function": "sphere", "dimension": 3}


def _seeded(problem, params, seed):  # noqa: ANN001, ANN202
    """A trial whose fitness shows its seed, so held-out seeds can be told from training ones."""
    from modgait.sim import TrialResult

    return TrialResult(float(-sum(x * x for x in params)) - (seed % 1000) / 1e6, {})


def _ended_run(client, workers) -> str:  # noqa: ANN001
    run = client.create_run(run_spec(SPHERE, algorithm="random", max_evaluations=8, trials=2, seed=3))
    with workers(evaluate=_seeded):
        run_to_end(client, run["id"], render=False)
    return run["id"]


def test_the_best_is_validated_on_held_out_seeds_and_asking_again_simulates_nothing(client, workers) -> None:
    run_id = _ended_run(client, workers)
    best = client.best(run_id)
    seen: list[tuple[int, int]] = []
    with workers(evaluate=_seeded):
        done = validate_run(client, run_id, trials=4, on_wait=lambda d, n: seen.append((d, n)))
    (vector,) = done["vectors"]
    assert done["status"] == "done" and vector["evaluation_id"] == best["id"] and seen[-1] == (2, 2)
    seeds = [derive_seed(held_out_run_seed(3), i, t) for i in range(2) for t in range(2)]
    expected = [-sum(x * x for x in best["params"]) - (s % 1000) / 1e6 for s in seeds]
    assert vector["trials"] == expected and vector["score"] == (min(expected[:2]) + min(expected[2:])) / 2
    assert client.get_run(done["id"])["status"] == "finished"
    again = validate_run(client, run_id, trials=4)  # no workers: it must need none
    assert again == done


def test_a_validation_closed_by_someone_else_stops_the_wait(client, workers) -> None:
    from modgait.protocol.client import ApiError

    run_id = _ended_run(client, workers)

    def cancel_it(_done: int, _total: int) -> None:  # while it waits (no workers: it would wait forever)
        (made,) = client.validations(run_id)
        client.patch_run(made["id"], status="cancelled")

    with pytest.raises(RunStopped, match="was cancelled by someone else"):
        validate_run(client, run_id, wait_s=0.1, on_wait=cancel_it)
    with pytest.raises(ApiError) as err:  # asked again: refused, not waited for
        validate_run(client, run_id, wait_s=0.1)
    assert err.value.status == 409 and err.value.code == "validation_closed"


def test_a_patched_validation_is_simulated_on_the_patched_problem(client, workers) -> None:
    run_id = _ended_run(client, workers)

    def by_function(problem, params, seed):  # noqa: ANN001, ANN202
        from modgait.sim import TrialResult

        return TrialResult({"sphere": 1.0, "rastrigin": 2.0}[problem["function"]], {})

    with workers(evaluate=by_function):
        own = validate_run(client, run_id, trials=2)
        other = validate_run(client, run_id, trials=2, problem_patch={"function": "rastrigin"})
    assert (own["vectors"][0]["score"], other["vectors"][0]["score"]) == (1.0, 2.0)
    assert other["problem_patch"] == {"function": "rastrigin"} and own["problem_patch"] == {}
    assert other["vectors"][0]["trial_seeds"] == own["vectors"][0]["trial_seeds"]

"""The run driver against a live server with worker threads: budgets, failed evaluations,
resume after a kill (same result, nothing evaluated twice), history mismatch, cancel."""

from __future__ import annotations

import json
import math
import threading

import numpy as np
import pytest
from modgait.taskmanager import DriverError, RunDriver, RunStopped, run_spec
from modgait.taskmanager.optimisers import make_optimiser

from modgait import sim

SPHERE = {"kind": "benchmark", "function": "sphere", "dimension": 3}


class Killed(Exception):
    """Stands in for the task manager process dying."""


def all_evaluations(client, run_id):
    return list(client.iter_evaluations(run_id, sort="index"))


def test_run_reaches_budget_and_stores_every_trial(workers, client):
    run = client.create_run(
        run_spec(SPHERE, algorithm="cma-es", max_evaluations=30, trials=2, seed=3)
    )
    reports = []
    with workers():
        result = RunDriver(client, run["id"], wait_s=5, on_generation=reports.append).drive()
    assert result.status == "finished" and result.evaluations == 30
    final = client.get_run(run["id"])
    assert final["status"] == "finished"
    assert final["counts"] == {"pending": 0, "running": 0, "done": 30, "failed": 0}
    evals = all_evaluations(client, run["id"])
    assert len(evals) == 30
    for ev in evals:
        assert ev["status"] == "done" and len(ev["trials"]) == 2
        assert all(t["status"] == "done" for t in ev["trials"])
        assert ev["fitness"] == sim.evaluate(SPHERE, ev["params"], 0).fitness
    # popsize 7 for n=3: four whole generations and a last one cut to the budget
    assert [r.size for r in reports] == [7, 7, 7, 7, 2]
    assert [e["generation"] for e in evals] == [
        g for g in range(5) for _ in range([7, 7, 7, 7, 2][g])
    ]
    assert final["generation"] == 4
    best = max(e["fitness"] for e in evals)
    assert result.best_fitness == pytest.approx(best)
    assert reports[-1].best_so_far == pytest.approx(best)
    assert len(client.history(run["id"])) == 5


def test_generation_budget(workers, client):
    run = client.create_run(
        run_spec(
            SPHERE,
            algorithm="random",
            options={"batch_size": 5},
            max_generations=3,
            trials=1,
            seed=1,
        )
    )
    with workers():
        result = RunDriver(client, run["id"], wait_s=5).drive()
    assert (result.generations, result.evaluations) == (3, 15)


def test_failed_evaluation_told_as_worst(workers, client):
    told = []

    def recording(name, dim, seed, options):
        opt = make_optimiser(name, dim, seed, options)
        real_tell = opt.tell

        def tell(vectors, fitnesses):
            told.append(list(fitnesses))
            real_tell(vectors, fitnesses)

        opt.tell = tell
        return opt

    def evaluate(problem, params, seed):
        if params[0] > 0:
            raise RuntimeError("simulated crash")
        from modgait.sim import evaluate as real

        return real(problem, params, seed)

    run = client.create_run(
        run_spec(
            SPHERE,
            algorithm="random",
            options={"batch_size": 8},
            max_evaluations=16,
            trials=1,
            seed=5,
        )
    )
    with workers(evaluate=evaluate):
        result = RunDriver(client, run["id"], wait_s=5, make_optimiser=recording).drive()
    assert result.status == "finished"
    evals = all_evaluations(client, run["id"])
    flat = [f for gen in told for f in gen]
    assert len(flat) == 16
    for ev, f in zip(evals, flat, strict=True):
        if ev["params"][0] > 0:
            assert ev["status"] == "failed" and f == -math.inf
            assert "simulated crash" in ev["trials"][0]["error"]
        else:
            assert ev["status"] == "done" and f == ev["fitness"]
    assert any(f == -math.inf for f in flat) and any(math.isfinite(f) for f in flat)


@pytest.mark.parametrize("kill_at", ["after_generation", "mid_wait"])
def test_resume_after_kill_gives_same_result_without_reevaluating(workers, client, kill_at):
    spec = run_spec(
        SPHERE,
        algorithm="ga",
        options={"population_size": 6},
        max_evaluations=28,
        trials=2,
        seed=11,
    )
    with workers():
        reference = client.create_run(spec)
        ref = RunDriver(client, reference["id"], wait_s=5).drive()

        run = client.create_run(spec)
        state = {"generations": 0}

        def die_after_two(report):
            state["generations"] += 1
            if state["generations"] == 2:
                raise Killed

        class DiesAfterThirdPost(type(client)):
            """Killed after posting generation 2, before any of its results came back."""

            posts = 0

            def post_evaluations(self, *a, **kw):
                DiesAfterThirdPost.posts += 1
                return super().post_evaluations(*a, **kw)

            def wait_evaluations(self, ids, timeout_s=30.0, fields=None):
                if DiesAfterThirdPost.posts == 3:
                    raise Killed
                return super().wait_evaluations(ids, timeout_s, fields)

        if kill_at == "after_generation":
            with pytest.raises(Killed):
                RunDriver(client, run["id"], wait_s=5, on_generation=die_after_two).drive()
        else:
            with DiesAfterThirdPost(client.server) as dying, pytest.raises(Killed):
                RunDriver(dying, run["id"], wait_s=5).drive()
        assert client.get_run(run["id"])["status"] == "running"
        resumed = RunDriver(client, run["id"], wait_s=5).drive()

    assert resumed.status == "finished"
    assert resumed.reused_evaluations > 0
    assert resumed.reused_evaluations + resumed.posted_evaluations == 28
    assert resumed.best_fitness == ref.best_fitness
    a, b = all_evaluations(client, reference["id"]), all_evaluations(client, run["id"])
    assert [e["params"] for e in a] == [e["params"] for e in b]
    assert [e["fitness"] for e in a] == [e["fitness"] for e in b]
    assert len(b) == 28  # nothing posted twice
    for ev in b:  # and no trial simulated twice
        assert [t["attempts"] for t in ev["trials"]] == [1, 1]


def test_resume_refuses_history_that_does_not_match(workers, client):
    run = client.create_run(
        run_spec(
            SPHERE,
            algorithm="random",
            options={"batch_size": 4},
            max_evaluations=8,
            trials=1,
            seed=2,
        )
    )
    client.post_evaluations(run["id"], 0, "g0", np.zeros((4, 3)).tolist())
    with pytest.raises(DriverError, match="differs from the stored evaluation"):
        RunDriver(client, run["id"], wait_s=0.1).drive()


def test_resume_accepts_a_history_asked_on_other_arithmetic_and_says_so(workers, client, caplog):
    # what another CPU's BLAS kernel leaves: the stored vectors off the asks in the last digits
    spec = run_spec(SPHERE, algorithm="random", options={"batch_size": 4}, max_evaluations=8, trials=1, seed=2)
    run = client.create_run(spec)
    first = make_optimiser("random", 3, 2, {"batch_size": 4}).ask()
    client.post_evaluations(run["id"], 0, "g0", [(np.clip(v + 1e-12, -1.0, 1.0)).tolist() for v in first])
    with workers(), caplog.at_level("INFO", logger="modgait.taskmanager.driver"):
        result = RunDriver(client, run["id"], wait_s=5).drive()
    assert result.status == "finished" and result.evaluations == 8 and result.reused_evaluations == 4
    assert "stored generation 0 replayed only to rounding (max |diff| 1e-12)" in caplog.text


def test_cancelled_run_stops_the_driver(workers, client):
    run = client.create_run(
        run_spec(SPHERE, algorithm="random", max_evaluations=8, trials=1, seed=2)
    )
    timer = threading.Timer(0.5, lambda: client.patch_run(run["id"], status="cancelled"))
    timer.start()
    try:
        with pytest.raises(RunStopped, match="cancelled"):
            RunDriver(client, run["id"], wait_s=0.2).drive()  # no workers: it waits
    finally:
        timer.cancel()


def test_finished_run_is_not_driven_again(workers, client):
    run = client.create_run(
        run_spec(
            SPHERE,
            algorithm="random",
            options={"batch_size": 4},
            max_evaluations=4,
            trials=1,
            seed=2,
        )
    )
    with workers():
        first = RunDriver(client, run["id"], wait_s=5).drive()
    again = RunDriver(client, run["id"], wait_s=5).drive()
    assert again.status == "finished" and again.evaluations == 0
    assert again.best_fitness == first.best_fitness
    assert len(all_evaluations(client, run["id"])) == 4


def test_two_task_managers_drive_two_runs_at_once(workers, client, server):
    from modgait.protocol.client import ApiClient

    runs = [
        client.create_run(run_spec(SPHERE, algorithm=alg, max_evaluations=24, trials=2, seed=s))
        for alg, s in (("cma-es", 1), ("nelder-mead", 2))
    ]
    results: dict[str, object] = {}

    def drive(run_id: str) -> None:
        with ApiClient(server) as own:  # one client per thread
            results[run_id] = RunDriver(own, run_id, wait_s=5).drive()

    with workers():
        threads = [threading.Thread(target=drive, args=(r["id"],)) for r in runs]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=60)
    for r in runs:
        assert results[r["id"]].status == "finished"
        counts = client.get_run(r["id"])["counts"]
        assert counts["done"] + counts.get("pruned", 0) == 24  # nelder-mead prunes (docs/optimisers.md, "Pruning")


def test_run_spec_stores_every_option_so_a_later_default_change_cannot_alter_a_run():
    from modgait.taskmanager.optimisers import default_options

    spec = run_spec({"kind": "benchmark", "function": "sphere", "dimension": 3}, algorithm="cma-es",
                    options={"popsize": 6}, max_evaluations=10)
    stored = spec["algorithm"]["options"]
    assert stored == {**default_options("cma-es"), "popsize": 6}
    assert json.loads(json.dumps(stored)) == stored  # JSON-ready as it is


def test_ipop_restarts_through_the_driver_respect_the_budget_and_resume(workers, client):
    """CMA-ES restarts happen inside ask/tell: through the server the population grows at a
    restart, the last one is cut to the budget, and a run killed after a restart resumes
    (by replay) into the very same run."""
    spec = run_spec(
        SPHERE,
        algorithm="cma-es",
        options={"tolx": 0.2, "max_restarts": 3},
        max_evaluations=100,
        trials=1,
        seed=11,
    )
    with workers():
        reference = client.create_run(spec)
        reports: list = []
        ref = RunDriver(client, reference["id"], wait_s=5, on_generation=reports.append).drive()

        sizes = [r.size for r in reports]
        first = sizes.index(14)  # the first restart doubled pycma's 7
        assert set(sizes[:first]) == {7} and sum(sizes) == 100
        assert all(s == 14 for s in sizes[first:-1]) and sizes[-1] <= 14

        run = client.create_run(spec)
        seen = {"generations": 0}

        def die_after_a_restart(report):
            seen["generations"] += 1
            if seen["generations"] == first + 2:
                raise Killed

        with pytest.raises(Killed):
            RunDriver(client, run["id"], wait_s=5, on_generation=die_after_a_restart).drive()
        resumed = RunDriver(client, run["id"], wait_s=5).drive()

    assert ref.status == resumed.status == "finished" and ref.evaluations == 100
    assert resumed.reused_evaluations == sum(sizes[: first + 2])
    a, b = all_evaluations(client, reference["id"]), all_evaluations(client, run["id"])
    assert [e["params"] for e in a] == [e["params"] for e in b]
    assert resumed.best_fitness == ref.best_fitness


HALF_STORED = run_spec(
    SPHERE, algorithm="random", options={"batch_size": 4}, max_evaluations=8, trials=1, seed=2
)


def _reading_generation_0_half_written(client):
    """A client of the same server that reads generation 0 as a half-written batch (its
    first two evaluations only), as after a server that died mid-insert."""

    class SeesHalf(type(client)):
        def iter_evaluations(self, *a, **kw):
            return (
                e
                for e in super().iter_evaluations(*a, **kw)
                if int(e["generation"]) != 0 or int(e["index"]) < 2
            )

    return SeesHalf


def test_a_half_stored_generation_is_posted_again_and_the_run_goes_on(workers, client, caplog):
    """A generation the driver finds only partly stored (the server died mid-insert; the
    store's side, completing the batch, is tests/faults' job): the driver checks the stored
    part against what it asks, posts the same batch key again and drives on to the budget."""
    run = client.create_run(HALF_STORED)
    first = make_optimiser("random", 3, 2, {"batch_size": 4}).ask()
    ids = client.post_evaluations(run["id"], 0, "g0", [v.tolist() for v in first])
    posts: list[tuple[int, str, int]] = []

    class Recording(_reading_generation_0_half_written(client)):
        def post_evaluations(self, run_id, generation, batch_key, params, prune_below=None):
            posts.append((generation, batch_key, len(params)))
            return super().post_evaluations(run_id, generation, batch_key, params, prune_below=prune_below)

    with workers(), Recording(client.server) as half, caplog.at_level("WARNING", logger="modgait.taskmanager.driver"):
        result = RunDriver(half, run["id"], wait_s=5).drive()
    assert "generation 0 has 2 of 4 evaluations stored; completing it" in caplog.text
    assert posts == [(0, "g0", 4), (1, "g1", 4)]  # the whole batch again under its key, then on
    assert result.status == "finished" and result.evaluations == 8
    assert (result.posted_evaluations, result.reused_evaluations) == (8, 0)
    evals = all_evaluations(client, run["id"])
    assert len(evals) == 8 and [e["id"] for e in evals[:4]] == ids  # nothing stored twice


def test_a_half_stored_generation_that_differs_is_refused(workers, client):
    run = client.create_run(HALF_STORED)
    client.post_evaluations(run["id"], 0, "g0", np.zeros((4, 3)).tolist())
    with _reading_generation_0_half_written(client)(client.server) as half, pytest.raises(
        DriverError, match="differs from the stored"
    ):
        RunDriver(half, run["id"], wait_s=0.1).drive()

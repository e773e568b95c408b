"""Exact pruning through the driver, a live server and worker threads: a run with pruning
asks what the same run without it asks, bit for bit, and ends on the same best, in fewer
trials; a resumed run with pruned evaluations replays its history exactly."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from modgait.sim import benchmarks
from modgait.taskmanager import RunDriver, run_spec

SPHERE = {"kind": "benchmark", "function": "sphere", "dimension": 3}


@dataclass
class Noisy:
    """A trial as a locomotion trial behaves: the vector's value plus noise drawn from the
    trial's seed, so an evaluation's trials differ and its min-of-3 is lower than each."""

    fitness: float
    metrics: dict


def noisy(problem, params, seed):
    noise = float(np.random.default_rng(seed).normal(0.0, 1.0))
    return Noisy(-benchmarks.value(problem["function"], np.asarray(params)) + noise, {})


def _evaluations(client, run_id):
    return list(client.iter_evaluations(run_id, sort="index", fields="summary"))


def _trials_run(evaluations):
    return sum(t["status"] == "done" for ev in evaluations for t in ev["trials"])


# each with its exact threshold (docs/optimisers.md, "Pruning")
# (sequential Nelder-Mead, whose thresholds differ by phase, is the resume test's)
CASES = [
    ("random", {"batch_size": 8}, 32),
    ("nelder-mead", {"speculative": True}, 32),
    ("screened-cma-es", {"descent": 7, "screen": 12, "popsize": 7}, 26),
]


@pytest.mark.parametrize(("algorithm", "options", "budget"), CASES)
def test_a_pruned_run_asks_and_ends_as_the_full_one_in_fewer_trials(workers, client, algorithm, options, budget):
    runs = {}
    with workers(evaluate=noisy):
        for prune in (True, False):
            spec = run_spec(SPHERE, algorithm=algorithm, options={**options, "prune": prune}, max_evaluations=budget,
                            trials=3, seed=4)
            run = client.create_run(spec)
            result = RunDriver(client, run["id"], wait_s=5).drive()
            runs[prune] = (result, _evaluations(client, run["id"]), client.get_run(run["id"]))
    (pruned, pruned_evs, pruned_run), (full, full_evs, _) = runs[True], runs[False]
    assert [ev["params"] for ev in pruned_evs] == [ev["params"] for ev in full_evs]  # the same asks, bit for bit
    assert (pruned.best_fitness, pruned.best_params, pruned.best_evaluation_id is not None) == (
        full.best_fitness, full.best_params, True)
    assert pruned_run["counts"].get("pruned", 0) > 0
    assert _trials_run(pruned_evs) < _trials_run(full_evs)
    for a, b in zip(pruned_evs, full_evs, strict=True):
        if a["status"] == "pruned":  # its bound is the min of trials the full run also ran
            assert a["fitness"] is None and a["upper_bound"] >= b["fitness"] and a["upper_bound"] < a["prune_below"]
        else:
            assert (a["status"], a["fitness"]) == (b["status"], b["fitness"])


def test_a_run_without_a_threshold_to_give_posts_none(workers, client):
    """GA ranks every point (docs/optimisers.md): its batches carry no prune_below."""
    run = client.create_run(run_spec(SPHERE, algorithm="ga", options={"population_size": 6}, max_evaluations=12,
                                     trials=2, seed=2))
    with workers(evaluate=noisy):
        RunDriver(client, run["id"], wait_s=5).drive()
    assert {ev["prune_below"] for ev in _evaluations(client, run["id"])} == {None}


class Killed(Exception):
    """Stands in for the task manager process dying."""


def test_a_resumed_run_with_pruned_evaluations_replays_its_history(workers, client):
    spec = run_spec(SPHERE, algorithm="nelder-mead", options={"speculative": False}, max_evaluations=24, trials=3,
                    seed=9)
    state = {"pruned": 0}

    def die_after_the_first_pruned_and_one_more(report):
        if state["pruned"]:
            raise Killed
        state["pruned"] += report.pruned

    with workers(evaluate=noisy):
        reference = client.create_run(spec)
        ref = RunDriver(client, reference["id"], wait_s=5).drive()
        run = client.create_run(spec)
        with pytest.raises(Killed):
            RunDriver(client, run["id"], wait_s=5, on_generation=die_after_the_first_pruned_and_one_more).drive()
        assert client.get_run(run["id"])["counts"].get("pruned", 0) > 0  # the replay has pruned ones to tell
        resumed = RunDriver(client, run["id"], wait_s=5).drive()
    assert resumed.reused_evaluations > 0 and resumed.best_fitness == ref.best_fitness
    a, b = _evaluations(client, reference["id"]), _evaluations(client, run["id"])
    assert [(e["params"], e["status"], e["fitness"], e["prune_below"]) for e in a] == [
        (e["params"], e["status"], e["fitness"], e["prune_below"]) for e in b]
    assert [r["best_so_far"] for r in client.history(reference["id"])] == [
        r["best_so_far"] for r in client.history(run["id"])]


WALK = {"kind": "locomotion", "robot": {"preset": "snake"}, "controller": {"type": "cpg"}, "sim": {"duration_s": 0.5}}


def test_a_pruned_walk_asks_and_ends_as_the_full_one(workers, client):
    """The real thing, small: random search on short snake trials simulated in pybullet by
    the worker loop (one thread: pybullet is not thread-safe), with and without pruning."""
    runs = {}
    with workers(n=1, evaluate=None):
        for prune in (True, False):
            spec = run_spec(WALK, algorithm="random", options={"batch_size": 4, "prune": prune}, max_evaluations=8,
                            trials=3, seed=3)
            run = client.create_run(spec)
            result = RunDriver(client, run["id"], wait_s=5).drive()
            runs[prune] = (result, _evaluations(client, run["id"]), client.get_run(run["id"])["counts"])
    (pruned, pruned_evs, counts), (full, full_evs, _) = runs[True], runs[False]
    assert [ev["params"] for ev in pruned_evs] == [ev["params"] for ev in full_evs]
    assert (pruned.best_fitness, pruned.best_params) == (full.best_fitness, full.best_params)
    assert counts.get("pruned", 0) > 0
    assert _trials_run(pruned_evs) < _trials_run(full_evs) == 24


def test_cma_es_prunes_only_when_asked_and_below_the_previous_generations_quantile():
    from modgait.taskmanager.optimisers import make_optimiser, resolved_options

    assert "prune_quantile" not in resolved_options("cma-es", {})  # a default run stores what it always did
    plain = make_optimiser("cma-es", 3, 1, {"popsize": 6})
    opted = make_optimiser("cma-es", 3, 1, {"popsize": 6, "prune_quantile": 0.5})
    for opt in (plain, opted):
        opt.ask()
        assert opt.prune_below() is None  # no generation told yet
        opt.tell(opt.ask(), [1.0, 2.0, 3.0, 4.0, 5.0, float("-inf")])
        opt.ask()
    assert plain.prune_below() is None
    assert opted.prune_below() == 3.0  # the median of the finite fitnesses told

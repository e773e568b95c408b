"""The store's rules (``server.store.rules``), without a database."""

from __future__ import annotations

import json
import re

import pytest
from modgait.server.store import (
    Conflict,
    InvalidArgument,
    InvalidResult,
    LeaseLost,
    TrialOutcome,
    rules,
)

NOW = 1_800_000_000.0


def result(status="running", holder="w-1", attempt=1, worker="w-1", max_attempts=3, force=False, held_token="s3cret",
           token="s3cret", objectives=(), **outcome):
    return rules.on_result(
        "j-0", status=status, holder=holder, held_token=held_token, attempt=attempt, worker_id=worker, token=token,
        outcome=TrialOutcome(**outcome), max_attempts=max_attempts, now=NOW, objectives=objectives, force=force,
    )  # fmt: skip


# ------------------------------------------------------------------ results
def test_a_fitness_from_the_holder_finishes_the_trial():
    change = result(fitness=2.5, metrics={"path": [[0, 1]]}, wall_time_s=0.3)
    assert change is not None and change.final and change.counter == "done"
    assert change.fields["status"] == "done" and change.fields["fitness"] == 2.5
    assert json.loads(change.fields["metrics"]) == {"path": [[0, 1]]}  # stored as JSON text
    assert change.fields["worker_id"] == "w-1" and change.fields["finished_at"] == NOW
    assert change.fields["error"] is None
    assert change.tally == {"done": 1, "failed": 0}


def test_no_metrics_are_stored_as_an_empty_object():
    assert json.loads(result(fitness=1.0).fields["metrics"]) == {}


@pytest.mark.parametrize("status", ["done", "failed", "cancelled"])
def test_a_result_for_a_final_trial_is_a_duplicate(status):
    assert result(status=status, holder="someone-else", fitness=1.0) is None
    assert result(status=status, error="late") is None


@pytest.mark.parametrize(("status", "holder"), [("running", "w-2"), ("pending", None), ("pending", "w-1")])
def test_a_result_from_a_non_holder_loses_the_lease(status, holder):
    with pytest.raises(LeaseLost):
        result(status=status, holder=holder, fitness=1.0)


@pytest.mark.parametrize(("held", "given"), [("s3cret", "s3cre"), ("s3cret", ""), (None, ""), (None, "s3cret")])
def test_a_result_without_the_lease_secret_loses_the_lease(held, given):
    with pytest.raises(LeaseLost):
        result(held_token=held, token=given, fitness=1.0)
    with pytest.raises(LeaseLost):
        rules.check_lease("j-0", status="running", holder="w-1", held_token=held, worker_id="w-1", token=given)


def test_a_heartbeat_never_moves_a_lease_past_its_lifetime():
    assert rules.lease_end(now=NOW, started_at=NOW - 10, lease_s=60, max_lease_s=600) == NOW + 60
    assert rules.lease_end(now=NOW, started_at=NOW - 580, lease_s=60, max_lease_s=600) == NOW + 20


def test_a_claim_gets_what_is_left_under_the_caps():
    allow = rules.claim_allowance
    assert allow(10, held_by_worker=0, held_by_address=None, max_per_worker=4, max_per_address=1) == 4
    assert allow(10, held_by_worker=1, held_by_address=5, max_per_worker=4, max_per_address=7) == 2
    assert allow(3, held_by_worker=0, held_by_address=0, max_per_worker=100, max_per_address=100) == 3
    assert allow(3, held_by_worker=9, held_by_address=0, max_per_worker=4, max_per_address=100) == 0
    assert allow(3, held_by_worker=9, held_by_address=0, max_per_worker=None, max_per_address=100) == 3


def test_force_accepts_any_poster_of_an_unfinished_trial():
    change = result(status="pending", holder=None, worker="legacy", force=True, fitness=1.0)
    assert change is not None and change.fields["worker_id"] == "legacy"
    assert result(status="done", force=True, fitness=1.0) is None


def test_an_error_hands_the_trial_back_until_the_last_attempt():
    retry = result(attempt=2, error="boom")
    assert retry is not None and not retry.final and retry.counter == "failed"
    assert retry.fields == {"status": "pending", "worker_id": None, "lease_expires_at": None, "lease_token": None,
                            "error": "boom"}
    last = result(attempt=3, error="boom", wall_time_s=1.5)
    assert last is not None and last.final and last.counter == "failed"
    assert last.fields == {"status": "failed", "error": "boom", "wall_time_s": 1.5, "finished_at": NOW}


def test_the_outcome_is_one_of_fitness_and_error():
    with pytest.raises(ValueError, match="exactly one"):
        TrialOutcome(fitness=1.0, error="both")
    with pytest.raises(ValueError, match="exactly one"):
        TrialOutcome()


# ------------------------------------------------------------- objectives
TWO = ("distance", "energy")


def test_a_multi_objective_result_carries_one_value_per_objective():
    change = result(fitness=2.0, fitnesses=[2.0, -5.0], objectives=TWO)
    assert change is not None and json.loads(change.fields["fitnesses"]) == [2.0, -5.0]
    assert "fitnesses" not in result(fitness=2.0).fields  # a single-objective trial's columns as ever


@pytest.mark.parametrize(("fitnesses", "objectives", "said"), [
    (None, TWO, "has 2 objectives (distance, energy), so a done trial's result carries 2 fitnesses in that order; got none"),
    ([2.0, -5.0, 1.0], TWO, "got 3 values"),
    ([2.0, -5.0, 1.0], ("distance", "energy", "directed", "x"), "got 3 values"),
    ([2.0, -5.0], (), "has one objective, so its results carry fitness only; leave fitnesses out (got 2 values)"),
])
def test_fitnesses_that_do_not_fit_the_run_are_refused(fitnesses, objectives, said):
    with pytest.raises(InvalidResult, match=re.escape(said)) as caught:
        result(fitness=2.0, fitnesses=fitnesses, objectives=objectives)
    assert str(caught.value).startswith("fitnesses: ") and caught.value.code == "invalid_fitnesses"
    assert caught.value.job_id == "j-0"


def test_the_fitnesses_check_comes_after_the_lease_and_a_duplicate_and_spares_errors():
    with pytest.raises(LeaseLost):  # a poster without the lease learns nothing of the run
        result(holder="w-2", fitness=2.0, objectives=TWO)
    assert result(status="done", fitness=2.0, objectives=TWO) is None  # a duplicate, as ever
    assert result(error="diverged", objectives=TWO) is not None  # an error needs no values


def test_a_runs_objectives_are_read_from_its_stored_problem():
    two = {"kind": "locomotion", "objectives": [{"name": "distance", "options": {}}, {"name": "energy"}]}
    assert rules.objective_names(two) == TWO
    assert rules.objective_names(json.dumps(two)) == TWO  # as SQLite keeps it
    assert rules.objective_names({"kind": "locomotion", "objective": {"name": "distance"}}) == ()
    assert rules.objective_names({"kind": "benchmark", "function": "sphere", "dimension": 3}) == ()
    assert rules.objective_names(None) == ()


def test_the_store_reads_the_objectives_the_api_names():
    from modgait.sim.problem import new_problem, stored_objectives

    problem = new_problem({"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"},
                           "objectives": [{"name": "distance"}, {"name": "energy"}]})
    stored = problem.model_dump(mode="json")  # what POST /runs stores
    assert rules.objective_names(stored) == tuple(o["name"] for o in stored_objectives(stored))


# ------------------------------------------------------------------- expiry
def test_an_expired_lease_hands_the_trial_back():
    change = rules.on_lease_expiry(2, max_attempts=3, now=NOW)
    assert not change.final and change.counter is None
    assert change.fields == {"status": "pending", "worker_id": None, "lease_expires_at": None, "lease_token": None}


def test_an_expired_last_attempt_fails_the_trial():
    change = rules.on_lease_expiry(3, max_attempts=3, now=NOW)
    assert change.final
    assert change.fields == {"status": "failed", "error": "lease expired 3 times", "finished_at": NOW}
    # a lower max_attempts after a restart: a trial claimed more often than that fails too
    assert rules.on_lease_expiry(5, max_attempts=3, now=NOW).final


# -------------------------------------------------------------- settlement
def test_settle_waits_for_every_trial():
    assert rules.settle([1.0, 2.0], failed=0, trials=3, aggregate_name="min") is None


@pytest.mark.parametrize(("name", "fitness"), [("min", 1.0), ("max", 4.0), ("mean", 7 / 3), ("median", 2.0)])
def test_settle_aggregates_the_done_trials(name, fitness):
    assert rules.settle([2.0, 1.0, 4.0], failed=0, trials=3, aggregate_name=name) == rules.Settlement("done", pytest.approx(fitness))


def test_settle_aggregates_each_objective_and_never_a_mix_of_widths():
    both = rules.settle([2.0, 1.0], failed=0, trials=2, aggregate_name="min", vectors=[[2.0, -1.0], [1.0, -3.0]])
    assert both == rules.Settlement("done", 1.0, fitnesses=[1.0, -3.0])
    assert both.fields == {"status": "done", "fitness": 1.0, "upper_bound": None, "fitnesses": "[1.0, -3.0]"}
    for vectors in ([[2.0, -1.0], [1.0, -3.0, 0.0]], [[2.0, -1.0], None], []):  # a mix, one missing, none
        settled = rules.settle([2.0, 1.0], failed=0, trials=2, aggregate_name="min", vectors=vectors)
        assert settled == rules.Settlement("done", 1.0) and "fitnesses" not in settled.fields


def test_one_failed_trial_fails_the_evaluation_at_once():
    assert rules.settle([1.0], failed=1, trials=3, aggregate_name="min") == rules.Settlement("failed", None)


def test_one_trial_below_the_threshold_prunes_the_evaluation_with_the_min_as_its_bound():
    assert rules.settle([3.0, 1.0], failed=0, trials=3, aggregate_name="min", prune_below=2.0) == rules.Settlement(
        "pruned", None, 1.0)
    # every trial run and one below: pruned too, so the status never depends on the finishing order
    assert rules.settle([3.0, 1.0, 4.0], failed=0, trials=3, aggregate_name="min", prune_below=2.0).status == "pruned"
    assert rules.settle([2.0], failed=0, trials=3, aggregate_name="min", prune_below=2.0) is None  # not below
    assert rules.settle([2.0, 3.0], failed=0, trials=2, aggregate_name="min", prune_below=2.0) == rules.Settlement(
        "done", 2.0)
    assert rules.settle([1.0], failed=1, trials=3, aggregate_name="min", prune_below=2.0).status == "failed"


def test_a_pruning_batch_is_handed_out_trial_by_trial():
    assert rules.claim_order(2, 3, 1.0) == [(0, 0), (1, 0), (0, 1), (1, 1), (0, 2), (1, 2)]
    assert rules.claim_order(2, 3, None) == [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2)]
    assert [rules.claim_round(t, 1.0) for t in range(3)] == [0, 1, 2]
    assert [rules.claim_round(t, None) for t in range(3)] == [0, 0, 0]


def test_the_best_is_the_fittest_then_the_lowest_index():
    assert rules.is_better(1.0, 5, None)
    assert rules.is_better(2.0, 9, (1.0, 0))
    assert not rules.is_better(0.5, 0, (1.0, 9))
    assert rules.is_better(1.0, 3, (1.0, 7))  # a tie goes to the lower index ...
    assert not rules.is_better(1.0, 7, (1.0, 3))  # ... whichever finished first
    assert not rules.is_better(1.0, 3, (1.0, 3))


# ------------------------------------------------------------------ batches
def batch(**kw):
    args = {"run_status": "running", "dimension": 2, "params": [[0.1, 0.2]], "batch_key": "g0", "seen_hash": None,
            "digest": "h1"}  # fmt: skip
    rules.check_batch("r1", **{**args, **kw})


def test_a_new_batch_for_an_open_run_passes():
    batch()
    batch(run_status="created", batch_key=None)


def test_a_batch_key_reused_with_other_vectors_conflicts():
    with pytest.raises(Conflict) as info:
        batch(seen_hash="h0")
    assert info.value.code == "batch_key_conflict"


@pytest.mark.parametrize("status", ["finished", "cancelled", "failed"])
def test_a_closed_run_takes_no_new_batch_but_a_repost_is_answered(status):
    with pytest.raises(Conflict) as info:
        batch(run_status=status)
    assert info.value.code == "run_closed"
    batch(run_status=status, seen_hash="h1")  # the same batch again: its ids are returned


def test_every_vector_has_the_run_dimension():
    with pytest.raises(InvalidArgument, match="dimension 2, got 3"):
        batch(params=[[0.1, 0.2], [0.1, 0.2, 0.3]])


# --------------------------------------------------------------------- runs
@pytest.mark.parametrize(
    ("current", "new", "write", "close"),
    [
        ("created", "running", True, False),
        ("created", "cancelled", True, True),
        ("running", "failed", True, True),
        ("running", "finished", True, False),
        ("running", "running", False, False),
        ("created", "created", False, False),
        ("finished", "finished", False, False),
        # the same closing status again closes again: idempotent, it completes a close that a
        # crash interrupted (the repeated-cancel rule both backends follow)
        ("cancelled", "cancelled", False, True),
        ("failed", "failed", False, True),
        ("cancelled", None, False, False),
    ],
)
def test_run_transitions(current, new, write, close):
    assert rules.run_transition("r1", current, new) == rules.RunTransition(write=write, close=close)


CLOSED = ["finished", "cancelled", "failed"]


@pytest.mark.parametrize(("current", "new"), [(c, n) for c in CLOSED for n in ["running", *CLOSED] if n != c])
def test_a_closed_run_keeps_its_status(current, new):
    with pytest.raises(Conflict) as info:
        rules.run_transition("r1", current, new)
    assert info.value.code == "run_closed"


@pytest.mark.parametrize("current", ["running", "finished", "cancelled"])
def test_a_started_run_never_goes_back_to_created(current):
    with pytest.raises(Conflict) as info:
        rules.run_transition("r1", current, "created")
    assert info.value.code == "invalid_transition"


def test_the_first_batch_starts_a_created_run():
    assert rules.status_after_batch("created") == "running"
    assert rules.status_after_batch("running") == "running"
    assert rules.status_after_batch("finished") == "finished"


# ------------------------------------------------------------------ workers
def test_a_worker_is_alive_for_two_lease_periods():
    assert rules.worker_alive(NOW - 120, now=NOW, lease_s=60)
    assert not rules.worker_alive(NOW - 120.5, now=NOW, lease_s=60)
    assert not rules.worker_alive(None, now=NOW, lease_s=60)
    # a worker that said it exits is not alive, until it is seen again after that
    assert not rules.worker_alive(NOW - 5, now=NOW, lease_s=60, exited_at=NOW - 5)
    assert rules.worker_alive(NOW - 5, now=NOW, lease_s=60, exited_at=NOW - 6)


@pytest.mark.parametrize("evaluation", ["failed", "done", "cancelled"])
def test_a_trial_handed_back_to_a_final_evaluation_is_cancelled(evaluation):
    for handed_back in (result(error="boom"), rules.on_lease_expiry(1, max_attempts=3, now=NOW)):
        change = rules.unless_evaluation_final(handed_back, evaluation, now=NOW)
        assert change.fields["status"] == "cancelled" and change.fields["finished_at"] == NOW
        assert change.counter == handed_back.counter and not change.final


def test_other_changes_are_left_as_they_are():
    handed_back = result(error="boom")
    assert rules.unless_evaluation_final(handed_back, "running", now=NOW) is handed_back
    assert rules.unless_evaluation_final(handed_back, None, now=NOW) is handed_back
    for final in (result(fitness=1.0), result(attempt=3, error="boom"), rules.on_lease_expiry(3, max_attempts=3, now=NOW)):
        assert rules.unless_evaluation_final(final, "failed", now=NOW) is final

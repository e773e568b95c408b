"""The store's rules, written once.

Pure functions of the stored state: what a result or an expired lease does to a trial, when
an evaluation is finished and with what fitness, which evaluation is a run's best, what a
batch post must satisfy and which run status changes are allowed. Each backend only
translates their answers: SQLite into statements of one transaction, MongoDB into updates
guarded by the state the rule was given (so a concurrent writer makes them match nothing).
``tests/server/store/test_rules.py`` checks them without a database.
"""

from __future__ import annotations

import hmac
import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

from modgait.protocol.aggregates import aggregate, aggregate_objectives, prunes
from modgait.protocol.status import (
    CLOSING_RUN_STATUSES,
    FINAL_EVAL_STATUSES,
    FINAL_TRIAL_STATUSES,
    TERMINAL_RUN_STATUSES,
    EvalStatus,
    RunStatus,
    TrialStatus,
)
from modgait.protocol.wire import TrialOutcome, run_note, run_tags

from .errors import Conflict, InvalidArgument, InvalidResult, LeaseLost

__all__ = [
    "RunTransition",
    "Settlement",
    "TrialChange",
    "TrialOutcome",
    "check_batch",
    "check_fitnesses",
    "check_dimensions",
    "check_artifact_quota",
    "check_deletable",
    "check_tag_filter",
    "run_labels",
    "check_lease",
    "claim_allowance",
    "claim_order",
    "claim_round",
    "cancelled_with",
    "is_better",
    "lease_end",
    "objective_names",
    "on_lease_expiry",
    "on_result",
    "run_transition",
    "settle",
    "status_after_batch",
    "worker_alive",
]


# ------------------------------------------------------------------ trials
@dataclass(frozen=True)
class TrialChange:
    """What happens to a trial (one job).

    Attributes:
        fields: the job's columns to set (user structures already as JSON text, as every
            backend stores them).
        final: the trial is finished now, so its evaluation may settle.
        counter: the worker counter the result adds to (``None`` for an expiry).
    """

    fields: dict[str, Any]
    final: bool
    counter: Literal["done", "failed"] | None = None

    @property
    def tally(self) -> dict[str, int]:
        """The change to the worker's ``done``/``failed`` counters."""
        return {"done": int(self.counter == "done"), "failed": int(self.counter == "failed")}


def check_lease(
    job_id: str, *, status: str, holder: str | None, held_token: str | None, worker_id: str, token: str
) -> None:
    """Does the poster hold the job's lease? Only if the job is running, leased to
    ``worker_id``, and ``token`` is the secret that lease was handed out with (ids are
    public, ``GET /workers`` shows who holds which job: the secret is the proof, as an SQS
    receipt handle is). Compared in constant time. Raises ``LeaseLost``."""
    if status != TrialStatus.RUNNING or holder != worker_id or not held_token:
        raise LeaseLost(job_id)
    if not hmac.compare_digest(held_token.encode(), token.encode()):
        raise LeaseLost(job_id)


def on_result(
    job_id: str,
    *,
    status: str,
    holder: str | None,
    held_token: str | None,
    attempt: int,
    worker_id: str,
    token: str,
    outcome: TrialOutcome,
    max_attempts: int,
    now: float,
    objectives: Sequence[str],
    force: bool = False,
) -> TrialChange | None:
    """A result for a trial in state (``status``, ``holder``, ``held_token``, ``attempt``)
    of a run with these ``objectives`` (``objective_names``; none for a single-objective run).

    Returns ``None`` when the trial is already final: a duplicate, answered ``False``, that
    changes nothing. Raises ``LeaseLost`` when the poster does not hold the lease
    (``check_lease``: it expired and was reclaimed, the job is pending, or the secret is
    wrong), unless ``force``: the legacy API's workers have no identity and no secret, and
    the legacy API applies it to jobs of legacy pools only. Raises ``InvalidResult`` when
    a fitness comes with ``fitnesses`` that do not fit the run (``check_fitnesses``), only
    to the lease's holder: nothing changes and the lease stays its. An error puts the trial
    back to pending until the trial has been claimed ``max_attempts`` times; then it fails.
    """
    if status in FINAL_TRIAL_STATUSES:
        return None
    if not force:
        check_lease(job_id, status=status, holder=holder, held_token=held_token, worker_id=worker_id, token=token)
    check_fitnesses(job_id, outcome, objectives)
    if outcome.error is None:
        fields = {
            "status": TrialStatus.DONE.value, "worker_id": worker_id, "fitness": outcome.fitness,
            "metrics": json.dumps(outcome.metrics or {}), "wall_time_s": outcome.wall_time_s, "error": None,
            "finished_at": now,
            # a multi-objective trial's values; the column stays unset on every other trial
            **({"fitnesses": json.dumps(outcome.fitnesses)} if outcome.fitnesses is not None else {}),
        }  # fmt: skip
        return TrialChange(fields, final=True, counter="done")
    if attempt >= max_attempts:
        fields = {"status": TrialStatus.FAILED.value, "error": outcome.error, "wall_time_s": outcome.wall_time_s,
                  "finished_at": now}  # fmt: skip
        return TrialChange(fields, final=True, counter="failed")
    return TrialChange({**_RELEASED, "error": outcome.error}, final=False, counter="failed")


def objective_names(problem: Any) -> tuple[str, ...]:
    """The objectives of a run with this stored problem (its JSON text or its dict), whose
    every done trial carries one value each: a multi-objective problem's ``objectives``
    (2-3, ``sim.problem``), none for any other problem (its trials have a fitness only).
    Read from the JSON as stored, so the store needs no plugin to know them."""
    data = json.loads(problem) if isinstance(problem, str) else problem
    specs = data.get("objectives") if isinstance(data, dict) else None
    if not isinstance(specs, list):
        return ()
    return tuple(str(spec.get("name")) if isinstance(spec, dict) else str(spec) for spec in specs)


def check_fitnesses(job_id: str, outcome: TrialOutcome, objectives: Sequence[str]) -> None:
    """Does a result's ``fitnesses`` fit its run? A done trial of a run with N objectives
    carries exactly N values (one per objective, in the run's order), one of a
    single-objective run none; an error needs none (the wire model refuses values beside an
    error). Without this check a vector of another width would be stored on the trial and
    dropped by ``settle``, so the evaluation would go without: a lost result. Raises
    ``InvalidResult``."""
    if outcome.error is not None:
        return
    given = None if outcome.fitnesses is None else len(outcome.fitnesses)
    if not objectives:
        if given is not None:
            raise InvalidResult(job_id, f"fitnesses: the run of job {job_id!r} has one objective, so its results "
                                        f"carry fitness only; leave fitnesses out (got {given} values)")
        return
    if given != len(objectives):
        got = "none" if given is None else f"{given} values"
        raise InvalidResult(job_id, f"fitnesses: the run of job {job_id!r} has {len(objectives)} objectives "
                                    f"({', '.join(objectives)}), so a done trial's result carries {len(objectives)} "
                                    f"fitnesses in that order; got {got}")


# a trial handed back: anyone may claim it again (and its lease's secret proves nothing)
_RELEASED: dict[str, Any] = {"status": TrialStatus.PENDING.value, "worker_id": None, "lease_expires_at": None,
                             "lease_token": None}


def lease_end(*, now: float, started_at: float, lease_s: float, max_lease_s: float) -> float:
    """Where a heartbeat at ``now`` moves the end of a lease taken at ``started_at``: one
    lease period on, but never past ``max_lease_s`` after the claim. A worker that holds a
    job without a result cannot keep it for ever by heartbeats alone (a hoarder, or a
    simulation stuck in a loop): at the lifetime's end the job goes back to the queue."""
    return min(now + lease_s, started_at + max_lease_s)


def claim_allowance(want: int, *, held_by_worker: int, held_by_address: int | None, max_per_worker: int | None,
                    max_per_address: int) -> int:
    """How many jobs a claim of ``want`` may lease: what is left under the cap on live
    leases per worker and per client address (one client with many worker ids is still
    one address; ``held_by_address`` None: the address is not known, not capped;
    ``max_per_worker`` None: no cap per worker). Zero when a cap is reached."""
    left = want if max_per_worker is None else min(want, max_per_worker - held_by_worker)
    if held_by_address is not None:
        left = min(left, max_per_address - held_by_address)
    return max(0, left)


def on_lease_expiry(attempt: int, *, max_attempts: int, now: float) -> TrialChange:
    """A running trial whose lease has expired: back to pending, or failed once it has been
    claimed ``max_attempts`` times."""
    if attempt >= max_attempts:
        fields = {"status": TrialStatus.FAILED.value, "error": f"lease expired {attempt} times", "finished_at": now}
        return TrialChange(fields, final=True)
    return TrialChange(dict(_RELEASED), final=False)


def unless_evaluation_final(change: TrialChange, evaluation_status: str | None, *, now: float) -> TrialChange:
    """A trial handed back to the queue (an error or an expired lease with attempts left)
    whose evaluation is already final is cancelled instead: its result could no longer
    change the evaluation, so simulating it again would be for nothing. (A failing
    evaluation cancels its pending trials; this is for those that were running then and
    are handed back later. A late *result* of such a trial is still stored.) Any other
    change is returned as it is."""
    if (change.final or change.fields.get("status") != TrialStatus.PENDING.value
            or evaluation_status not in FINAL_EVAL_STATUSES):
        return change
    return TrialChange({**change.fields, "status": TrialStatus.CANCELLED.value, "finished_at": now},
                       final=False, counter=change.counter)


# ------------------------------------------------------------- evaluations
@dataclass(frozen=True)
class Settlement:
    """How an evaluation finishes: ``done`` with a fitness, ``failed``, or ``pruned`` with an
    upper bound and no fitness (some of the trials of a failed or pruned one are then
    cancelled: ``cancels_pending``, ``cancelled_with``)."""

    status: Literal["done", "failed", "pruned"]
    fitness: float | None = None
    upper_bound: float | None = None
    fitnesses: list[float] | None = None  # a multi-objective evaluation's, one per objective

    @property
    def cancels_pending(self) -> bool:
        return self.status != EvalStatus.DONE

    @property
    def fields(self) -> dict[str, Any]:
        """The evaluation's columns it sets (``fitnesses`` as JSON text, and only when it
        has them, so a single-objective evaluation's writes are what they always were)."""
        out: dict[str, Any] = {"status": self.status, "fitness": self.fitness, "upper_bound": self.upper_bound}
        if self.fitnesses is not None:
            out["fitnesses"] = json.dumps(self.fitnesses)
        return out


def cancelled_with(settlement: Settlement) -> frozenset[str]:
    """The trial statuses an evaluation's settlement cancels. A failed one cancels its
    pending trials; a late result of one running then is still stored. A pruned one cancels
    its running trials too: a result of theirs is refused (``False``, nothing stored, as for
    a closed run's), since the pruned evaluation is final and told with its bound, and the
    worker that scored the low trial skips the other trials of it that it holds unrun
    (``worker.loop``); another worker's simulation of one is not stopped, only not kept."""
    if settlement.status == EvalStatus.PRUNED:
        return frozenset({TrialStatus.PENDING.value, TrialStatus.RUNNING.value})
    if settlement.cancels_pending:
        return frozenset({TrialStatus.PENDING.value})
    return frozenset()


def settle(
    done: Sequence[float], *, failed: int, trials: int, aggregate_name: str, prune_below: float | None = None,
    vectors: Sequence[Sequence[float] | None] = (),
) -> Settlement | None:
    """An evaluation of ``trials`` trials, of which those in ``done`` finished with these
    fitnesses and ``failed`` failed. One failed trial fails it; one done trial strictly below
    ``prune_below`` (a ``min`` run's batch threshold) prunes it, with the min of the done
    trials as its upper bound, whether or not the other trials ran (so whether an evaluation
    is pruned depends on its trials' fitnesses only, never on the order they finished in);
    with every trial done its fitness is the run's aggregate; otherwise it is not finished
    (``None``). ``vectors``: the done trials' objective values (multi-objective runs; None
    for a trial without): when every done trial has them the evaluation gets each
    objective's aggregate (``protocol.aggregates.aggregate_objectives``)."""
    if failed:
        return Settlement(EvalStatus.FAILED.value)
    if done and prunes(min(done), prune_below):
        return Settlement(EvalStatus.PRUNED.value, upper_bound=float(min(done)))
    if len(done) < trials:
        return None
    fitnesses = None
    given = [list(v) for v in vectors if v is not None]
    # every done trial with as many values (check_fitnesses refuses a result of another
    # width; trials stored before it may mix widths, which is no vector: the evaluation
    # keeps its fitness and goes without, which the front and NSGA-II skip)
    if given and len(given) == len(done) and len({len(v) for v in given}) == 1:
        fitnesses = aggregate_objectives(aggregate_name, given)
    return Settlement(EvalStatus.DONE.value, aggregate(aggregate_name, done), fitnesses=fitnesses)


def trial_fitnesses(value: Any) -> list[float] | None:
    """A stored trial's objective values (JSON text, or a list) as floats; None without."""
    if isinstance(value, str):
        value = json.loads(value)
    return None if value is None else [float(v) for v in value]


def is_better(fitness: float, index: int, best: tuple[float, int] | None) -> bool:
    """Does a done evaluation (``fitness``, ``index``) replace the run's ``best`` (its fitness
    and index, or ``None``)? Higher fitness wins; of equal ones the lower index, so the best
    does not depend on the order in which evaluations finished."""
    if best is None:
        return True
    return fitness > best[0] or (fitness == best[0] and index < best[1])


# ------------------------------------------------------------------ batches
def check_dimensions(params: Sequence[Sequence[float]], dimension: int) -> None:
    """Every vector has the run's dimension (the API checked already: this is the last line)."""
    for vec in params:
        if len(vec) != dimension:
            raise InvalidArgument(f"params vectors must have dimension {dimension}, got {len(vec)}")


def check_batch(
    run_id: str,
    *,
    run_status: str,
    dimension: int,
    params: Sequence[Sequence[float]],
    batch_key: str | None,
    seen_hash: str | None,
    digest: str,
    aggregate_name: str = "min",
    prune_below: float | None = None,
) -> None:
    """A batch post, in this order: a ``batch_key`` seen before (``seen_hash``) with other
    vectors conflicts (``batch_key_conflict``), with the same ones it is a re-post, accepted
    whatever the run's status since (and keeping its first threshold); a new batch for a
    finished/cancelled/failed run is refused (``run_closed``); every vector has the run's
    dimension; ``prune_below`` is for runs whose aggregate is ``min`` only (one trial bounds
    a min, not a mean, median or max)."""
    if seen_hash is not None:
        if seen_hash != digest:
            raise Conflict("batch_key_conflict", f"batch_key {batch_key!r} was already used with different params")
    elif run_status in TERMINAL_RUN_STATUSES:
        raise Conflict("run_closed", f"run {run_id!r} is {run_status}; it takes no new evaluations")
    check_dimensions(params, dimension)
    if prune_below is not None and aggregate_name != "min":
        raise InvalidArgument(f"prune_below needs a run whose aggregate is min; run {run_id!r}'s is {aggregate_name}")


# --------------------------------------------------------------------- runs
@dataclass(frozen=True)
class RunTransition:
    """What a status PATCH does: write the new status, and/or close the run's open work."""

    write: bool
    close: bool


def run_transition(run_id: str, current: str, new: str | None) -> RunTransition:
    """A run's status change from ``current`` to ``new`` (``None``: no status given).

    * The same status again is allowed and writes nothing; for a closing status
      (cancelled/failed) it closes the open work again. That step is idempotent: on healthy
      data it finds nothing, after a close a crash interrupted it completes it. Every
      backend does it, so a repeated PATCH answers alike everywhere.
    * A started run never goes back to ``created`` (``invalid_transition``): a second task
      manager would think nobody drives it.
    * A finished/cancelled/failed run keeps its status (``run_closed``).
    """
    if new is None:
        return RunTransition(write=False, close=False)
    if new == current:
        return RunTransition(write=False, close=new in CLOSING_RUN_STATUSES)
    if new == RunStatus.CREATED:
        raise Conflict("invalid_transition", f"run {run_id!r} is {current}; it cannot go back to created")
    if current in TERMINAL_RUN_STATUSES:
        raise Conflict("run_closed", f"run {run_id!r} is {current}; its status cannot change")
    return RunTransition(write=True, close=new in CLOSING_RUN_STATUSES)


def claim_order(evaluations: int, trials: int, prune_below: float | None) -> list[tuple[int, int]]:
    """The order a batch's jobs are handed out in, as (evaluation in the batch, trial): with
    a pruning threshold trial by trial (every evaluation's trial 0, then every trial 1, ...),
    so that its later trials are still queued when the first results can prune them;
    otherwise evaluation by evaluation, so that evaluations finish one after the other."""
    if prune_below is not None:
        return [(i, t) for t in range(trials) for i in range(evaluations)]
    return [(i, t) for i in range(evaluations) for t in range(trials)]


def claim_round(trial: int, prune_below: float | None) -> int:
    """`claim_order` as a sort key that comes before (index, trial) (MongoDB's): a pruning
    batch's jobs are ranked by trial first, any other's all alike."""
    return trial if prune_below is not None else 0


def run_labels(tags: Sequence[str] | None, note: str | None, archived: bool | None) -> dict[str, Any]:
    """The labels of a ``label_run`` as every backend stores them: only those given, tags
    sorted without duplicates (``protocol.wire.run_tags``). Raises ``InvalidArgument``."""
    labels: dict[str, Any] = {}
    try:
        if tags is not None:
            labels["tags"] = run_tags(list(tags))
        if note is not None:
            labels["note"] = run_note(note)
    except ValueError as exc:
        raise InvalidArgument(str(exc)) from None
    if archived is not None:
        labels["archived"] = bool(archived)
    return labels


def check_tag_filter(tag: str) -> str:
    """A tag to list runs by: one ``run_tags`` accepts (so it is a plain word in a query,
    never an operator). Raises ``InvalidArgument``."""
    try:
        return run_tags([tag])[0]
    except ValueError as exc:
        raise InvalidArgument(str(exc)) from None


def check_deletable(run_id: str, run: dict[str, Any]) -> None:
    """A run (or a validation run of ``run_id``) may be deleted once closed: a created or
    running one still has a task manager or workers using it. Raises ``Conflict``
    (``run_open``)."""
    if run["status"] not in TERMINAL_RUN_STATUSES:
        what = f"run {run_id!r}" if run["id"] == run_id else f"validation run {run['id']!r} of run {run_id!r}"
        raise Conflict("run_open", f"{what} is {run['status']}; cancel it first (modgait runs cancel {run['id']})")


def status_after_batch(current: str) -> str:
    """The first batch starts a created run."""
    return RunStatus.RUNNING.value if current == RunStatus.CREATED else current


# ---------------------------------------------------------------- artifacts
def check_artifact_quota(run_id: str, name: str, size: int, stored: Sequence[tuple[str, int]], *,
                         max_bytes: int, max_count: int) -> None:
    """May ``name`` (``size`` bytes) be stored among a run's ``stored`` artifacts (name,
    size)? Replacing one frees its size first. Raises ``Conflict`` (``artifact_quota``) past
    ``max_count`` artifacts or ``max_bytes`` in all."""
    others = [(n, s) for n, s in stored if n != name]
    if len(others) + 1 > max_count:
        raise Conflict("artifact_quota", f"run {run_id!r} has {len(others)} artifacts; at most {max_count} per run")
    total = sum(s for _, s in others) + size
    if total > max_bytes:
        raise Conflict("artifact_quota", f"run {run_id!r}'s artifacts would take {total} bytes; at most {max_bytes} per run")


# ------------------------------------------------------------------ workers
def worker_alive(last_seen: float | None, *, now: float, lease_s: float, exited_at: float | None = None) -> bool:
    """A worker is alive when seen within two lease periods and its last word was not
    that it exits (``exited_at`` at or after ``last_seen``; a worker that comes back
    with the same id is seen again after it)."""
    if worker_exited(last_seen, exited_at):
        return False
    return last_seen is not None and now - last_seen <= 2 * lease_s


def worker_exited(last_seen: float | None, exited_at: float | None) -> bool:
    """The worker said it exits and has not been seen since."""
    return exited_at is not None and (last_seen is None or exited_at >= last_seen)

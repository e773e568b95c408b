"""The status vocabularies of runs, evaluations and trials (jobs), each written once with
its final set beside it. Every backend, client and page reads them from here."""

from __future__ import annotations

from enum import StrEnum
from typing import Literal


class RunStatus(StrEnum):
    CREATED = "created"
    RUNNING = "running"
    FINISHED = "finished"
    CANCELLED = "cancelled"
    FAILED = "failed"


class EvalStatus(StrEnum):
    """Of an evaluation, and of each of its trials (a trial is one job)."""

    PENDING = "pending"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    # the run was cancelled or failed before the evaluation finished
    CANCELLED = "cancelled"
    # of an evaluation only: a trial scored below the batch's prune_below, so its remaining
    # trials were skipped; its upper_bound (the min of the trials run) is not a fitness
    PRUNED = "pruned"


class ValidationStatus(StrEnum):
    """Of a held-out validation and of each vector it validates (docs/api.md, "Validations"):
    running until every held-out evaluation is final; failed if one failed or was cancelled."""

    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"


# A trial (job) moves through the same states as its evaluation.
TrialStatus = EvalStatus

TERMINAL_RUN_STATUSES = frozenset({RunStatus.FINISHED, RunStatus.CANCELLED, RunStatus.FAILED})
# Closing a run with one of these stops its work: open evaluations and jobs are cancelled.
# ("finished" does not: the task manager finishes a run once its work is done.)
CLOSING_RUN_STATUSES = frozenset({RunStatus.CANCELLED, RunStatus.FAILED})
FINAL_EVAL_STATUSES = frozenset({EvalStatus.DONE, EvalStatus.FAILED, EvalStatus.CANCELLED, EvalStatus.PRUNED})
FINAL_TRIAL_STATUSES = FINAL_EVAL_STATUSES
# of evaluations: those that spent their share of a run's evaluation budget (a cancelled one
# was cut short by the run's close, not by its own trials)
SPENT_EVAL_STATUSES = (EvalStatus.DONE, EvalStatus.FAILED, EvalStatus.PRUNED)
# of evaluations and trials: not final yet
OPEN_STATUSES = (EvalStatus.PENDING, EvalStatus.RUNNING)

# The same vocabularies as typing.Literal, for the pydantic wire models (strict request
# models take the plain JSON strings; the OpenAPI document lists them as an enum).
RunStatusName = Literal[tuple(s.value for s in RunStatus)]  # type: ignore[valid-type]
EvalStatusName = Literal[tuple(s.value for s in EvalStatus)]  # type: ignore[valid-type]
ValidationStatusName = Literal[tuple(s.value for s in ValidationStatus)]  # type: ignore[valid-type]

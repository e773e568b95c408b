"""Held-out validation of a run, the same on every backend: which of its vectors, the
linked run whose evaluations re-evaluate them on held-out trials, and the summary.

A validation is a run of its own (``validates`` names the run it validates) rather than
more evaluations of the validated run: that run's evaluations stay exactly the vectors its
optimiser tested with their fitnesses (its history, best, export and replay untouched),
while the held-out trials go through the same jobs, leases, workers and aggregate as every
other trial. Its seed is ``protocol.seeds.held_out_run_seed`` of the run's, so its trial
seeds are none the optimisation used; each vector is posted ``trials / run trials`` times,
each copy one held-out evaluation scored by the run's own aggregate.

A validation may simulate another problem than the run's: the run's with a patch merged in
(other ground, say). The caller validates that problem (the store knows no problem schema;
the API does it with ``sim.problem.patched_problem``); the store keeps the patch with the
validation and makes the problem part of its key, so the same vectors held out on flat and
on rough ground are two validations, each found again when asked again.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from typing import Any

from modgait.protocol.aggregates import HELD_OUT_EVALUATIONS, held_out_score
from modgait.protocol.seeds import held_out_run_seed
from modgait.protocol.status import (
    FINAL_EVAL_STATUSES,
    TERMINAL_RUN_STATUSES,
    EvalStatus,
    ValidationStatus,
)
from modgait.protocol.wire import HELD_OUT

from .errors import Conflict, InvalidArgument


def validation_key(run_id: str, top: int, trials: int, problem: dict[str, Any] | None = None) -> str:
    """One validation per (run, top, trials, problem): asking again finds it (idempotent).
    `problem` None is the run's own, whose key is the one validations had before patches."""
    key = f"{run_id}:{top}:{trials}"
    if problem is None:
        return key
    digest = hashlib.sha256(json.dumps(problem, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
    return f"{key}:{digest[:32]}"


def held_out_trials(run: dict[str, Any], top: int, trials: int | None) -> int:
    """The held-out trials per vector of a validation of `run`, checked: the run is closed
    (its best no longer moves) and not itself a validation, and the trials make whole
    evaluations of the run's trials."""
    if run.get("validates"):
        raise InvalidArgument(f"run {run['id']!r} is a validation run; validate the run it validates")
    if run["status"] not in TERMINAL_RUN_STATUSES:
        raise Conflict("run_open", f"run {run['id']!r} is {run['status']}: validate it once it has ended (its best may still change)")
    per = int(run["trials"])
    n = HELD_OUT_EVALUATIONS * per if trials is None else int(trials)
    if n % per:
        raise InvalidArgument(f"trials must be a multiple of the run's {per} trials per evaluation, not {n}")
    if top < 1:
        raise InvalidArgument("top must be at least 1")
    return n


def validation_spec(run: dict[str, Any], sources: Sequence[dict[str, Any]], top: int, trials: int,
                    problem: dict[str, Any] | None = None, problem_patch: dict[str, Any] | None = None
                    ) -> dict[str, Any]:
    """The linked run of a validation of `run`'s best `sources` (done evaluations, best first),
    on `problem` (the run's with `problem_patch` merged in) or, None, on the run's own."""
    copies = trials // int(run["trials"])
    options: dict[str, Any] = {
        "top": top, "trials": trials, "evaluations": [ev["id"] for ev in sources],
        "indices": [ev["index"] for ev in sources], "fitness": [ev["fitness"] for ev in sources],
    }
    if problem is not None:  # only then: a validation of the run's own problem is stored as before patches
        options["problem_patch"] = problem_patch or {}
    return {
        "name": f"{run['name']} {HELD_OUT}"[:200],
        "problem": run["problem"] if problem is None else problem,
        "dimension": run["dimension"],
        "algorithm": {"name": HELD_OUT, "options": options},
        "budget": {"max_evaluations": copies * len(sources), "max_generations": 1},
        "trials": run["trials"],
        "aggregate": run["aggregate"],
        "seed": held_out_run_seed(run["seed"]),
        "requires": run.get("requires") or [],
        "environment": run.get("environment"),
        "validates": run["id"],
        "validation_key": validation_key(run["id"], top, trials, problem),
    }


def held_out_batch(validation: dict[str, Any], params: Sequence[Sequence[float]]) -> list[list[float]]:
    """The validation run's one batch: each source vector (`params`, best first) posted once
    per held-out evaluation, consecutively."""
    options = validation["algorithm"]["options"]
    copies = int(options["trials"]) // int(validation["trials"])
    return [list(p) for p in params for _ in range(copies)]


def _status(statuses: Sequence[str]) -> ValidationStatus:
    """Of held-out evaluations (or of the vectors, whose statuses are these too)."""
    if any(s in (EvalStatus.FAILED, EvalStatus.CANCELLED, ValidationStatus.FAILED) for s in statuses):
        return ValidationStatus.FAILED
    if statuses and all(s in FINAL_EVAL_STATUSES or s == ValidationStatus.DONE for s in statuses):
        return ValidationStatus.DONE
    return ValidationStatus.RUNNING


def summary(validation: dict[str, Any], evaluations: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The wire ``Validation`` of a validation run and its evaluations (any order)."""
    options = validation["algorithm"]["options"]
    per = int(validation["trials"])
    copies = int(options["trials"]) // per
    by_index = {ev["index"]: ev for ev in evaluations}
    vectors = []
    for rank, (source, index, fitness) in enumerate(zip(options["evaluations"], options["indices"], options["fitness"],
                                                        strict=True)):
        mine = [by_index[k] for k in range(rank * copies, (rank + 1) * copies) if k in by_index]
        ordered = [t for ev in mine for t in sorted(ev["trials"], key=lambda t: t["trial"])]
        trials = [t["fitness"] for t in ordered]
        status = _status([ev["status"] for ev in mine]) if len(mine) == copies else ValidationStatus.RUNNING
        done = status == ValidationStatus.DONE
        vectors.append({
            "rank": rank + 1, "evaluation_id": source, "index": index, "fitness": fitness,
            "params": mine[0]["params"] if mine else [],
            "evaluations": [ev["id"] for ev in mine], "trials": trials, "trial_seeds": [t["seed"] for t in ordered],
            "scores": [ev["fitness"] for ev in mine],
            "score": held_out_score(validation["aggregate"], trials, per) if done else None,
            "status": status.value,
        })
    return {
        "id": validation["id"], "run_id": validation["validates"], "top": int(options["top"]),
        "trials": int(options["trials"]), "trials_per_evaluation": per, "seed": validation["seed"],
        "problem_patch": options.get("problem_patch") or {},
        "status": (_status([v["status"] for v in vectors]) if vectors else ValidationStatus.RUNNING).value,
        "vectors": vectors, "created_at": validation["created_at"],
    }

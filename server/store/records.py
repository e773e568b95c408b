"""Build wire-shaped records from the rows/documents of any backend.

Backends hand in plain dicts with one internal field set (``id`` for the primary key,
epoch-second floats for times, JSON text for user-supplied structures) and get back the
dicts the API returns, so both backends answer byte-for-byte alike.
"""

from __future__ import annotations

import json
from typing import Any

from . import rules
from .times import iso

COUNT_KEYS = ("pending", "running", "done", "failed")
# listed only when non-zero (runs that were cancelled or failed, runs whose batches set
# prune_below), so the counts of every other run keep their original four keys
OPTIONAL_COUNT_KEYS = ("cancelled", "pruned")


def loads(text: str | None) -> Any:
    return None if text is None else json.loads(text)


def _requires(value: Any) -> list[str]:
    """A list of strings a backend stored: JSON text (SQLite) or a list (MongoDB)."""
    if isinstance(value, str):  # SQLite keeps JSON text, MongoDB a list
        return list(loads(value))
    return list(value or [])


def run_record(row: dict[str, Any], counts: dict[str, int], best_params: list[float] | None) -> dict[str, Any]:
    best = None
    if row.get("best_eval") is not None and best_params is not None:
        best = {"evaluation_id": row["best_eval"], "fitness": row["best_fitness"], "params": best_params}
    return {
        "id": row["id"],
        "name": row["name"],
        "status": row["status"],
        "problem": loads(row["problem"]),
        "dimension": row["dimension"],
        "algorithm": loads(row["algorithm"]),
        "budget": loads(row["budget"]),
        "trials": row["trials"],
        "aggregate": row["aggregate"],
        "seed": row["seed"],
        "generation": row["generation"],
        "counts": {
            **{key: int(counts.get(key, 0)) for key in COUNT_KEYS},
            **{key: int(counts[key]) for key in OPTIONAL_COUNT_KEYS if counts.get(key)},
        },
        "best": best,
        # "kind:name" plugins a worker needs for this run's trials; what the server had
        "requires": _requires(row.get("requires")),
        "environment": loads(row["environment"]) if row.get("environment") else None,
        # people's labels (label_run); a run stored before them has none
        "tags": _requires(row.get("tags")),
        "note": row.get("note") or "",
        "archived": bool(row.get("archived")),
        "created_at": iso(row["created_at"]),
        "updated_at": iso(row["updated_at"]),
        # listed only on a validation run (server.store.validation), so every other run's
        # record keeps its keys
        **({"validates": row["validates"]} if row.get("validates") else {}),
    }


def trial_record(job: dict[str, Any], with_metrics: bool = True) -> dict[str, Any]:
    record = {
        "job_id": job["id"],
        "trial": job["trial"],
        "seed": job["seed"],
        "status": job["status"],
        "fitness": job.get("fitness"),
        "worker_id": job.get("worker_id"),
        "attempts": job.get("attempt", 0),
        "metrics": loads(job.get("metrics")),
        "error": job.get("error"),
        "wall_time_s": job.get("wall_time_s"),
        "started_at": iso(job.get("started_at")),
        "finished_at": iso(job.get("finished_at")),
    }
    if not with_metrics:
        del record["metrics"]  # the backends did not even read them
    return record


def evaluation_record(ev: dict[str, Any], trials: list[dict[str, Any]], with_metrics: bool = True) -> dict[str, Any]:
    return {
        "id": ev["id"],
        "run_id": ev["run_id"],
        "generation": ev["generation"],
        "index": ev["idx"],
        "params": ev["params"],
        "status": ev["status"],
        "fitness": ev.get("fitness"),
        # a pruned evaluation's only score: the min of the trials run when it was pruned, an
        # upper bound of the fitness it would have had (never a fitness: `fitness` stays null)
        "upper_bound": ev.get("upper_bound"),
        "prune_below": ev.get("prune_below"),  # its batch's threshold, or null
        "trials": [trial_record(job, with_metrics) for job in sorted(trials, key=lambda j: j["trial"])],
        "created_at": iso(ev["created_at"]),
        "finished_at": iso(ev.get("finished_at")),
    }


def job_record(job: dict[str, Any], params: list[float], problem: dict[str, Any]) -> dict[str, Any]:
    return {
        "job_id": job["id"],
        "run_id": job["run_id"],
        "evaluation_id": job["evaluation_id"],
        "trial": job["trial"],
        "seed": job["seed"],
        "params": params,
        "problem": problem,
        "attempt": job["attempt"],
        "lease_expires_at": iso(job["lease_expires_at"]),
        "lease_token": job["lease_token"],  # the lease's secret: only its claimer sees it
        # its evaluation's threshold: a worker holding several of its trials skips the rest
        # once one scores below it (the server prunes the evaluation on that result)
        "prune_below": job.get("prune_below"),
    }


def worker_record(row: dict[str, Any], alive: bool, running: tuple[str | None, int]) -> dict[str, Any]:
    """A worker, with ``running``: the first of the jobs it holds (or None) and how many."""
    return {
        "worker_id": row["worker_id"],
        "host": row.get("host"),
        "first_seen": iso(row.get("first_seen")),
        "last_seen": iso(row["last_seen"]),
        "jobs_done": int(row.get("jobs_done", 0)),
        "jobs_failed": int(row.get("jobs_failed", 0)),
        "current_job": running[0],
        "running_jobs": running[1],
        "alive": alive,
        # when it said it exits (a clean stop); None while it works or after it came back
        "exited_at": iso(row.get("exited_at")) if rules.worker_exited(row.get("last_seen"), row.get("exited_at")) else None,
        # what it advertised at its last claim ("kind:name"); None: it did not say
        "plugins": loads(row["plugins"]) if row.get("plugins") else None,
    }


def artifact_record(row: dict[str, Any]) -> dict[str, Any]:
    return {
        "name": row["name"],
        "content_type": row["content_type"],
        "size": int(row["size"]),
        "created_at": iso(row["created_at"]),
    }


def host_of(worker_id: str) -> str:
    """``host-1234-0`` -> ``host``: worker ids name host, pid and slot (see worker/)."""
    parts = worker_id.rsplit("-", 2)
    if len(parts) == 3 and parts[1].isdigit() and parts[2].isdigit():
        return parts[0]
    return worker_id


def result_outcome(job_id: str, accepted: bool, error: Exception | None = None) -> dict[str, Any]:
    """One item of a batched result post: accepted, a duplicate (False), or an error."""
    failure = None
    if error is not None:
        code = getattr(error, "code", "not_found")
        failure = {"code": code, "message": str(error)}
    return {"job_id": job_id, "accepted": accepted, "error": failure}

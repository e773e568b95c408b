"""MongoDB: the documents of evaluations and jobs, and the row form the records take."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import pymongo.errors
from modgait.protocol.seeds import derive_seed
from modgait.protocol.status import EvalStatus, TrialStatus

from .. import rules
from ..ids import job_id_for


def as_row(doc: dict[str, Any]) -> dict[str, Any]:
    """A document in the backends' common row form (``_id`` -> ``id``)."""
    row = dict(doc)
    row["id"] = row.pop("_id")
    return row


def eval_doc(run: dict[str, Any], eid: str, idx: int, generation: int, vec: Sequence[float], now: float,
             prune_below: float | None = None) -> dict[str, Any]:
    """A pending evaluation. ``tf`` collects its finished trials' fitnesses (by trial) and
    ``n_done``/``n_failed`` count them, so whoever records the last one (or one below
    ``prune_below``) can settle it."""
    return {
        "_id": eid, "run_id": run["_id"], "generation": int(generation), "idx": idx,
        "params": [float(x) for x in vec], "status": EvalStatus.PENDING.value, "fitness": None,
        "prune_below": prune_below, "upper_bound": None,
        "trials": run["trials"], "aggregate": run["aggregate"], "tf": {}, "n_done": 0, "n_failed": 0,
        "created_at": now, "updated_at": now, "finished_at": None,
    }  # fmt: skip


def job_docs(run: dict[str, Any], eid: str, idx: int, now: float, prune_below: float | None = None) -> list[dict[str, Any]]:
    """The pending jobs of an evaluation: ids and seeds derived, so re-inserting is a no-op."""
    return [
        {
            "_id": job_id_for(eid, t), "run_id": run["_id"], "evaluation_id": eid, "idx": idx, "trial": t,
            "round": rules.claim_round(t, prune_below),
            "seed": derive_seed(run["seed"], idx, t), "pool": run["pool"], "status": TrialStatus.PENDING.value,
            "attempt": 0, "worker_id": None, "lease_expires_at": None, "created_at": now,
        }  # fmt: skip
        for t in range(run["trials"])
    ]


def insert_ignoring_duplicates(collection: Any, docs: list[dict[str, Any]]) -> None:
    """Insert documents whose ``_id``\\ s may already exist (completing a half-written batch)."""
    if not docs:
        return
    try:
        collection.insert_many(docs, ordered=False)
    except pymongo.errors.BulkWriteError as exc:
        if any(err.get("code") != 11000 for err in exc.details.get("writeErrors", [])):
            raise

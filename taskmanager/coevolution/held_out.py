"""Held-out scores of a co-evolution's elites: each elite's learned brain re-evaluated
through the workers on trial seeds no optimisation used.

Each elite's brain is its body run's best evaluation, so an elite is validated by the
validation feature of any run (``taskmanager.validation``, docs/api.md "Validations"):
``top=1`` of its body run. Every elite's validation is posted before any is waited for, so
the fleet has all their held-out trials at once. Each score is stored in the document
(``held_out``, by body run) as soon as it is in: a resumed co-evolution asks only for the
elites without one, and a validation the server already holds is found again by the
server's idempotent create, so no held-out trial is simulated twice.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from modgait.protocol.client import ApiClient, ApiError
from modgait.protocol.status import ValidationStatus
from modgait.taskmanager.driver import RunStopped
from modgait.taskmanager.validation import validate_run

from .elites import elites

log = logging.getLogger(__name__)


def to_validate(document: dict[str, Any], top: int) -> list[dict[str, Any]]:
    """The best ``top`` elites that have a body run and no stored held-out score yet."""
    held = document.get("held_out") or {}
    chosen = [e for e in elites(document) if e["run_id"] is not None][:top]
    return [e for e in chosen if e["run_id"] not in held]


def _record(validation: dict[str, Any]) -> dict[str, Any]:
    vector = validation["vectors"][0] if validation["vectors"] else {}
    return {
        "validation_id": validation["id"],
        "trials": validation["trials"],
        "status": validation["status"],
        "score": vector.get("score"),
        "scores": vector.get("scores") or [],
    }


def validate_elites(
    client: ApiClient,
    run_id: str,
    document: dict[str, Any],
    *,
    top: int,
    trials: int | None,
    store: Callable[[], None],
    check_open: Callable[[], None],
    on_score: Callable[[dict[str, Any], dict[str, Any]], None] | None = None,
    wait_s: float = 10.0,
) -> None:
    """Validate the best ``top`` elites of the co-evolution ``run_id`` (``trials`` held-out
    trials each; None: the server's default), writing each result into
    ``document["held_out"]``, then calling ``store()`` and ``on_score(elite, record)``.
    ``check_open()`` raises when the co-evolution was cancelled meanwhile. A validation the
    server refuses (e.g. cancelled by hand) is stored as failed with the reason."""
    todo = to_validate(document, top)
    if not todo:
        return
    held = document.setdefault("held_out", {})
    refused: dict[str, str] = {}
    for elite in todo:  # post them all first: the workers get every held-out trial at once
        try:
            client.validate(elite["run_id"], 1, trials)
        except ApiError as err:
            if err.status != 409:  # closed by hand, nothing to validate: said, not asked again
                raise
            refused[elite["run_id"]] = err.message
    log.info("co-evolution %s: validating %d elites on held-out trials (body runs %s)", run_id, len(todo),
             ", ".join(e["run_id"] for e in todo))
    for elite in todo:
        rid = elite["run_id"]
        check_open()
        if rid in refused:
            held[rid] = {"validation_id": None, "trials": trials, "status": ValidationStatus.FAILED.value,
                         "score": None, "scores": [], "error": refused[rid]}
        else:
            try:
                held[rid] = _record(validate_run(client, rid, top=1, trials=trials, wait_s=wait_s))
            except RunStopped as err:  # its validation run was cancelled by hand
                held[rid] = {"validation_id": None, "trials": trials, "status": ValidationStatus.FAILED.value,
                             "score": None, "scores": [], "error": str(err)}
        log.info("co-evolution %s: elite %d (body run %s, validation %s): training %s, held-out %s (%s)", run_id,
                 elite["rank"], rid, held[rid]["validation_id"], elite["fitness"], held[rid]["score"],
                 held[rid]["status"])
        store()
        if on_score is not None:
            on_score(elite, held[rid])

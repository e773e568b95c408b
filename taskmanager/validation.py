"""Held-out validation of a run through the server's workers: post it (idempotent), wait for
its held-out evaluations, mark the validation run finished and return its scores.

The server says what a validation is (docs/api.md, "Validations"); this is the client side
that ``modgait validate`` and ``modgait optimise --validate`` share. Interrupted, it is
resumed by asking again: the server answers with the same validation and no held-out trial
is simulated twice.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from modgait.protocol.client import ApiClient
from modgait.protocol.status import CLOSING_RUN_STATUSES, FINAL_EVAL_STATUSES, RunStatus
from modgait.protocol.wire import MAX_WAIT_IDS
from modgait.taskmanager.driver import RunStopped

log = logging.getLogger(__name__)


def validate_run(client: ApiClient, run_id: str, *, top: int = 1, trials: int | None = None,
                 problem_patch: dict[str, Any] | None = None, wait_s: float = 30.0,
                 on_wait: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Validate the ended run `run_id`'s best `top` vectors on `trials` held-out trials each,
    on its problem with `problem_patch` merged in (default none: its own problem), and wait
    until every held-out evaluation is final; ``on_wait(done, total)`` after each wait.
    Returns the Validation (wire model), ``status`` done or failed."""
    made = client.validate(run_id, top, trials, problem_patch)
    ids = [e for vector in made["vectors"] for e in vector["evaluations"]]
    log.info("run %s: validation %s of %d vectors, %d held-out evaluations, problem patch %s", run_id, made["id"],
             len(made["vectors"]), len(ids), made.get("problem_patch") or {})
    pending = list(ids)
    while pending:
        answer = client.wait_evaluations(pending[:MAX_WAIT_IDS], wait_s, fields="summary")
        final = {ev["id"] for ev in answer.get("done", []) if ev.get("status") in FINAL_EVAL_STATUSES}
        pending = [i for i in pending if i not in final]
        if on_wait is not None:
            on_wait(len(ids) - len(pending), len(ids))
        if pending:
            _check_open(client, made["id"])
    _check_open(client, made["id"])  # closing it cancelled its open evaluations, which ended the wait
    client.patch_run(made["id"], status=RunStatus.FINISHED.value)  # its work is done (again: a no-op)
    done = next(v for v in client.validations(run_id) if v["id"] == made["id"])
    log.info("run %s: validation %s %s: held-out scores %s", run_id, done["id"], done["status"],
             [v["score"] for v in done["vectors"]])
    return done


def _check_open(client: ApiClient, validation_id: str) -> None:
    status = client.get_run(validation_id)["status"]
    if status in CLOSING_RUN_STATUSES:
        raise RunStopped(f"validation run {validation_id} was {status} by someone else")

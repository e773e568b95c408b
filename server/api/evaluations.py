"""Evaluations (task-manager side): post a batch, list, read, wait."""

from __future__ import annotations

import logging

from flask import current_app, jsonify
from modgait.protocol.status import FINAL_EVAL_STATUSES
from modgait.protocol.wire import (
    MAX_TIMEOUT_S,
    EvaluationsCreate,
    EvaluationsQuery,
    WaitRequest,
    batch_body_bytes,
)

from ..state import state, store
from ..validation import parse_body, parse_query
from . import bp

log = logging.getLogger("modgait.server")


@bp.post("/runs/<id:run_id>/evaluations")
def post_evaluations(run_id: str):
    # the run first: its dimension bounds what a valid body can weigh (issue 33: an 8 MB
    # body of params cost seconds of CPU and 280 MB before its vectors were found too long)
    dimension = store().get_run(run_id)["dimension"]
    body = parse_body(EvaluationsCreate, limit=batch_body_bytes(dimension))
    ids, created = store().add_evaluations(
        run_id, generation=body.generation, params=body.params, batch_key=body.batch_key, prune_below=body.prune_below
    )
    if created:
        state().jobs_changed.notify()
    log.info(
        "evaluations %s run=%s generation=%d batch_key=%s count=%d prune_below=%s",
        "posted" if created else "re-posted (no change)", run_id, body.generation, body.batch_key, len(ids),
        body.prune_below,
    )
    return jsonify({"ids": ids}), 201 if created else 200


@bp.get("/runs/<id:run_id>/evaluations")
def list_evaluations(run_id: str):
    q = parse_query(EvaluationsQuery)
    evaluations, cursor = store().list_evaluations(
        run_id, generation=q.generation, status=q.status, sort=q.sort, limit=q.limit, cursor=q.cursor,
        with_metrics=q.fields == "full",
    )
    return jsonify({"evaluations": evaluations, "next_cursor": cursor})


@bp.get("/evaluations/<evaluation_id:evaluation_id>")
def get_evaluation(evaluation_id: str):
    return jsonify(store().get_evaluation(evaluation_id))


@bp.post("/evaluations/wait")
def wait_evaluations():
    body = parse_body(WaitRequest)
    ids = list(dict.fromkeys(body.ids))  # duplicates would only be answered twice
    st, srv = store(), state()
    timeout = min(body.timeout_s, current_app.config.get("TIMEOUT_CAP_S", MAX_TIMEOUT_S))

    def all_final() -> dict[str, str] | None:
        statuses = st.evaluation_statuses(ids)  # 404 for unknown ids, before any waiting
        return statuses if all(s in FINAL_EVAL_STATUSES for s in statuses.values()) else None

    statuses = all_final()
    busy = False
    if statuses is None and timeout > 0:
        with srv.slots.slot() as got:
            busy = not got
            if got:
                statuses = srv.results_changed.wait_for(
                    all_final, timeout, max_poll_s=current_app.config["WAIT_POLL_MAX_S"]
                )
    if statuses is None:
        statuses = st.evaluation_statuses(ids)
    done_ids = [eid for eid in ids if statuses[eid] in FINAL_EVAL_STATUSES]
    pending = [eid for eid in ids if statuses[eid] not in FINAL_EVAL_STATUSES]
    if body.fields == "full":
        # at most a page's worth of metrics: finished ones beyond it are answered as pending,
        # and the next wait (which then answers at once) brings them
        done = st.get_evaluations_within_budget(done_ids) if done_ids else []
        pending += done_ids[len(done) :]
    else:
        done = st.get_evaluations(done_ids, with_metrics=False) if done_ids else []
    body = {"done": done, "pending": pending}
    if busy:  # no long-poll slot was free: tell the caller when to ask again
        body["retry_after_s"] = current_app.config["BUSY_RETRY_S"]
    return jsonify(body)

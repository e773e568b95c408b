"""The original optim_server endpoints, for clients written against it (``--legacy-api``).

Each vector posted is one evaluation (one trial) of a run named ``optim_problem/optim_run``;
its jobs live in their own pool, so v1 workers never receive them. When the server has a
token, these endpoints require it too (as a bearer header): a legacy client on a
token-less loopback server works unchanged.
"""

from __future__ import annotations

import logging
import math
import re

from flask import Blueprint, Response, jsonify, request
from modgait.protocol.status import FINAL_EVAL_STATUSES, EvalStatus
from modgait.protocol.wire import ID_PATTERN, LEGACY_PROBLEM_PATTERN, LegacyPostParams, TrialOutcome

from .api import check_token
from .errors import ApiError
from .state import state, store
from .store.legacy import LEGACY_WORKER, LegacyStore, legacy_pool
from .validation import parse_body

log = logging.getLogger("modgait.server")

bp = Blueprint("legacy", __name__)


@bp.before_request
def _auth() -> None:
    check_token()


def _arg(name: str, pattern: str | None = None) -> str:
    values = request.args.getlist(name)
    if len(values) != 1:
        raise ApiError(400, "invalid_query", f"give the query parameter {name!r} exactly once")
    value = values[0]
    if pattern is not None and not re.fullmatch(pattern.strip("^$"), value):
        raise ApiError(400, "invalid_query", f"query parameter {name!r} is malformed")
    return value


def _id_arg() -> str:
    return _arg("id", ID_PATTERN)


def _text(value: object) -> Response:
    return Response(str(value), mimetype="text/plain")


def legacy_store() -> LegacyStore:
    """The store, as the legacy part of the contract (every backend offers it)."""
    st = store()
    if not isinstance(st, LegacyStore):
        raise ApiError(501, "not_implemented", "this store does not serve the legacy API")
    return st


@bp.post("/post_params")
def post_params():
    body = parse_body(LegacyPostParams, require_type=False)
    st = legacy_store()
    run_id = st.legacy_run(body.optim_problem, body.optim_run, len(body.params))
    ids, _ = st.add_evaluations(run_id, generation=0, params=[body.params])
    state().jobs_changed.notify()
    log.info("legacy post_params run=%s evaluation=%s", run_id, ids[0])
    return _text(ids[0])


@bp.get("/get_params")
def get_params():
    problem = _arg("optim_problem", LEGACY_PROBLEM_PATTERN)
    jobs = store().claim(LEGACY_WORKER, max_jobs=1, pool=legacy_pool(problem), address=request.remote_addr)
    if not jobs:
        return jsonify(None)
    job = jobs[0]
    return jsonify({
        "_id": {"$oid": job["evaluation_id"]},
        "params": job["params"],
        "optim_problem": problem,
        "optim_run": job["problem"].get("optim_run", 0),
        "done": False,
        "assigned": True,
    })


@bp.get("/post_results")
def post_results():
    evaluation_id = _id_arg()
    raw = _arg("res")
    try:
        res = float(raw)
    except ValueError:
        raise ApiError(400, "invalid_query", "res must be a number") from None
    # Original workers send whatever their simulation returned (``"...&res={}".format(score)``),
    # so a diverged one sends nan or inf, and an HTTP error would crash it: that is a failed
    # attempt (retried like any trial error, up to the server's max attempts), not bad input.
    if math.isfinite(res):
        outcome = TrialOutcome(fitness=res)
    else:
        outcome = TrialOutcome(error=f"the worker reported res={raw}, not a finite number")
    legacy_store().legacy_post_result(evaluation_id, outcome)
    srv = state()
    srv.results_changed.notify()
    if outcome.error is not None:
        srv.jobs_changed.notify()  # the trial may be pending again
    return jsonify(None)


@bp.get("/get_results")
def get_results():
    ev = store().get_evaluation(_id_arg())
    if ev["status"] == EvalStatus.DONE:
        return jsonify({"res": ev["fitness"]})
    if ev["status"] in FINAL_EVAL_STATUSES:
        # Failed (or cancelled) for good. An original client polls while ``res`` is null, then
        # takes ``float(res)``: null forever would hang it, so it gets "nan" (float("nan") is
        # NaN, the no-number its own workers send for a failed trial; a string, since JSON has
        # no NaN), and the status for clients that look.
        return jsonify({"res": "nan", "status": ev["status"]})
    return jsonify({"res": None})


@bp.get("/get_run_num")
def get_run_num():
    return _text(legacy_store().legacy_next_run_num(_arg("optim_problem", LEGACY_PROBLEM_PATTERN)))

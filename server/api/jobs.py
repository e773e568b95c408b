"""Jobs (worker side): claim with a long poll, heartbeat, result; the worker registry."""

from __future__ import annotations

import logging
from typing import Any

from flask import current_app, jsonify, request
from modgait.protocol.status import EvalStatus, RunStatus
from modgait.protocol.wire import (
    MAX_RESULT_BODY_BYTES,
    MAX_WAIT_S,
    ClaimRequest,
    HeartbeatRequest,
    ResultRequest,
    ResultsRequest,
    WorkerExit,
    WorkersQuery,
)

from ..state import state, store
from ..validation import parse_body, parse_query
from . import bp

log = logging.getLogger("modgait.server")


@bp.post("/jobs/claim")
def claim_jobs():
    body = parse_body(ClaimRequest)
    st, srv = store(), state()
    wait = min(body.wait_s, current_app.config.get("WAIT_CAP_S", MAX_WAIT_S))

    # the peer's address caps what all worker ids of one client may hold (issue 33: one client
    # under many worker ids took every job)
    address = request.remote_addr

    def claim() -> list | None:
        return st.claim(body.worker_id, max_jobs=body.max_jobs, run_id=body.run_id, host=body.host, plugins=body.plugins,
                        address=address) or None

    def claim_if_any() -> list | None:
        # waiting claims re-check with a read first: idle workers cost no write transactions
        return claim() if st.has_claimable(run_id=body.run_id, plugins=body.plugins) else None

    jobs = claim()  # always once: it also records the worker as seen
    if jobs is None and wait > 0:
        with srv.slots.slot() as got:
            if not got:
                # every long-poll slot is taken: answer now so this thread serves others,
                # and tell the worker when to come back
                retry = current_app.config["BUSY_RETRY_S"]
                resp = jsonify({"jobs": [], "retry_after_s": retry})
                resp.headers["Retry-After"] = str(max(1, round(retry)))
                return resp
            jobs = srv.jobs_changed.wait_for(claim_if_any, wait, max_poll_s=current_app.config["CLAIM_POLL_MAX_S"])
    return jsonify({"jobs": jobs or []})


@bp.post("/jobs/<id:job_id>/heartbeat")
def heartbeat(job_id: str):
    body = parse_body(HeartbeatRequest)
    return jsonify({"lease_expires_at": store().heartbeat(job_id, body.worker_id, body.lease_token)})


@bp.post("/jobs/<id:job_id>/result")
def post_result(job_id: str):
    body = parse_body(ResultRequest, limit=MAX_RESULT_BODY_BYTES)  # a TrialOutcome, handed to the store as it is
    accepted = store().post_result(job_id, body.worker_id, body.lease_token, body)
    if accepted:
        srv = state()
        srv.results_changed.notify()
        if body.error is not None:
            srv.jobs_changed.notify()  # the job may be pending again
    return jsonify({"accepted": accepted})


@bp.post("/jobs/results")
def post_results():
    """Extension of the contract: many results in one request; each item's outcome is
    reported on its own (accepted / duplicate / not_found / lease_lost)."""
    body = parse_body(ResultsRequest)
    outcomes = store().post_results(body.worker_id, [(item.job_id, item.lease_token, item) for item in body.results])
    if any(o["accepted"] for o in outcomes):
        srv = state()
        srv.results_changed.notify()
        if any(item.error is not None for item in body.results):
            srv.jobs_changed.notify()
    return jsonify({"results": outcomes})


@bp.post("/workers/exit")
def worker_exit():
    """A worker stopping cleanly says so, so it is not listed as alive until its last
    sign of life is two leases old (it is alive again when it claims with the same id)."""
    body = parse_body(WorkerExit)
    worker = store().worker_exited(body.worker_id)  # 404 for a worker never seen
    log.info("worker exited worker=%s", body.worker_id)
    return jsonify(worker)


@bp.get("/workers")
def list_workers():
    q = parse_query(WorkersQuery)
    st = store()
    workers, cursor = st.workers_page(limit=q.limit, cursor=q.cursor)
    # what no live worker can run is a question about all of them, not one page
    everyone = st.list_workers() if cursor is not None or q.cursor is not None else workers
    return jsonify({"workers": workers, "waiting": waiting_runs(everyone), "next_cursor": cursor})


def waiting_runs(workers: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Running runs with waiting evaluations that no live worker can run (it lacks one of
    the run's plugins), with the plugins no live worker advertises. A worker that did not
    say what it can run (an older one) is taken to run anything."""
    alive = [w for w in workers if w["alive"]]
    runs, _ = store().list_runs(status=RunStatus.RUNNING, limit=1000)
    out = []
    for run in runs:
        need = set(run.get("requires") or [])
        if not need or not run["counts"][EvalStatus.PENDING]:
            continue
        if any(w.get("plugins") is None or need <= set(w["plugins"]) for w in alive):
            continue
        have = set().union(*(w["plugins"] for w in alive)) if alive else set()
        out.append({"run_id": run["id"], "name": run["name"], "pending": run["counts"][EvalStatus.PENDING],
                    "requires": sorted(need), "missing": sorted(need - have)})  # fmt: skip
    return out

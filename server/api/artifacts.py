"""Artifacts of a run: rendered gaits, plots (raw bytes with a content type)."""

from __future__ import annotations

import logging

from flask import Response, current_app, jsonify, request
from modgait.protocol.wire import ARTIFACT_TYPES

from ..errors import ApiError
from ..state import store
from ..validation import loads_strict, read_body
from . import bp

log = logging.getLogger("modgait.server")


def _check_name(name: str) -> None:
    if name in (".", ".."):
        raise ApiError(400, "invalid_name", "artifact name may not be '.' or '..'")


@bp.put("/runs/<id:run_id>/artifacts/<artifact:name>")
def put_artifact(run_id: str, name: str):
    _check_name(name)
    if request.mimetype not in ARTIFACT_TYPES:
        raise ApiError(415, "unsupported_media_type", f"artifact Content-Type must be one of {', '.join(ARTIFACT_TYPES)}")
    data = read_body(current_app.config["MAX_ARTIFACT_BYTES"], "artifacts")
    if request.mimetype == "application/json":
        loads_strict(data)  # a JSON artifact is JSON (400 invalid_json otherwise), as documented
    meta = store().put_artifact(run_id, name, request.mimetype, data)
    log.info("artifact stored run=%s name=%s bytes=%d", run_id, name, len(data))
    return jsonify(meta), 201


@bp.get("/runs/<id:run_id>/artifacts/<artifact:name>")
def get_artifact(run_id: str, name: str):
    _check_name(name)
    meta, data = store().get_artifact(run_id, name)
    resp = Response(data, mimetype=meta["content_type"])
    resp.headers["X-Content-Type-Options"] = "nosniff"
    resp.headers["Cache-Control"] = "no-cache"
    return resp


@bp.get("/runs/<id:run_id>/artifacts")
def list_artifacts(run_id: str):
    return jsonify({"artifacts": store().list_artifacts(run_id)})

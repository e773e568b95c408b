"""Service endpoints: health (open, for probes) and the OpenAPI document."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from flask import current_app, jsonify

from ..openapi import openapi_document
from ..state import state
from ..store import redact_url
from . import bp


def server_version() -> str:
    try:
        return version("modgait")
    except PackageNotFoundError:
        return "0"


@bp.get("/health")
def health():
    srv = state()
    srv.store.ping()  # StoreUnavailable -> 503 with the error JSON
    return jsonify({
        "status": "ok",
        "store": redact_url(srv.store_holder.url),
        "auth": bool(current_app.config.get("TOKEN")),
        "version": server_version(),
        "long_polls_waiting": srv.slots.waiting,
    })


@bp.get("/openapi.json")
def openapi():
    return jsonify(openapi_document(server_version()))

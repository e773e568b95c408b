"""Service endpoints: health (open, for probes) and the OpenAPI document."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from flask import current_app, jsonify

from ..errors import ApiError
from ..openapi import openapi_document
from ..state import state
from ..store import redact_url
from . import bp, check_token


def server_version() -> str:
    try:
        return version("modgait")
    except PackageNotFoundError:
        return "0"


@bp.get("/health")
def health():
    """Open, for probes: without the token (on a server that has one) it says only up or
    down; the store's URL, the version and the load are for those who hold the token."""
    srv = state()
    srv.store.ping()  # StoreUnavailable -> 503 with the error JSON (naming no URL)
    try:
        check_token()
    except ApiError:
        return jsonify({"status": "ok"})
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

"""The v1 API blueprint (``/api/v1``): one module per resource."""

from __future__ import annotations

import hmac

from flask import Blueprint, current_app, request

from ..errors import ApiError

bp = Blueprint("api", __name__, url_prefix="/api/v1")

OPEN_ENDPOINTS = frozenset({"api.health"})


def check_token() -> None:
    """Bearer auth in constant time; the token is never logged or echoed."""
    token: str | None = current_app.config.get("TOKEN")
    if not token:
        return
    header = request.headers.get("Authorization", "")
    scheme, _, given = header.partition(" ")
    if scheme.lower() != "bearer" or not hmac.compare_digest(given.strip().encode(), token.encode()):
        raise ApiError(401, "unauthorized", "missing or wrong bearer token")


@bp.before_request
def _auth() -> None:
    if request.endpoint not in OPEN_ENDPOINTS:
        check_token()


from . import artifacts, evaluations, failures, jobs, runs, service, validations  # noqa: E402,F401  (registers the routes)

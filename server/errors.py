"""JSON errors: one ``ApiError`` and one set of handlers (Flask's "apierrors" pattern).

Every error leaves the server as ``{"error": {"code", "message", "details"}}``; store
errors are mapped here; anything unexpected is logged with its traceback and answered with
a generic 500 that reveals nothing.
"""

from __future__ import annotations

import logging
from typing import Any

from flask import Flask, Response, jsonify
from werkzeug.exceptions import HTTPException

from .store import Conflict, InvalidArgument, NotFound, StoreUnavailable

log = logging.getLogger("modgait.server")

HTTP_CODES = {
    400: "bad_request",
    401: "unauthorized",
    404: "not_found",
    405: "method_not_allowed",
    408: "request_timeout",  # from the HTTP layer (server/serving.py): a request not read in time
    409: "conflict",
    413: "payload_too_large",
    415: "unsupported_media_type",
    431: "headers_too_large",  # from the HTTP layer
    503: "store_unavailable",
}


class ApiError(Exception):
    """An error answer: HTTP ``status``, snake_case ``code``, a human ``message``."""

    def __init__(self, status: int, code: str, message: str, details: Any = None) -> None:
        super().__init__(message)
        self.status = status
        self.code = code
        self.message = message
        self.details = details


def error_body(code: str, message: str, details: Any = None) -> dict[str, Any]:
    """The one shape of every error answer (also written by the HTTP layer, outside Flask)."""
    return {"error": {"code": code, "message": message, "details": details}}


def error_response(status: int, code: str, message: str, details: Any = None) -> tuple[Response, int]:
    return jsonify(error_body(code, message, details)), status


def register_error_handlers(app: Flask) -> None:
    @app.errorhandler(ApiError)
    def _api_error(exc: ApiError):
        resp, status = error_response(exc.status, exc.code, exc.message, exc.details)
        if exc.status == 401:
            resp.headers["WWW-Authenticate"] = "Bearer"
        return resp, status

    @app.errorhandler(NotFound)
    def _not_found(exc: NotFound):
        return error_response(404, "not_found", str(exc), {"kind": exc.kind, "id": exc.ident})

    @app.errorhandler(Conflict)
    def _conflict(exc: Conflict):
        return error_response(409, exc.code, str(exc))

    @app.errorhandler(InvalidArgument)
    def _invalid(exc: InvalidArgument):
        return error_response(400, "invalid_argument", str(exc))

    @app.errorhandler(StoreUnavailable)
    def _unavailable(exc: StoreUnavailable):
        log.warning("store unavailable: %s", exc)
        resp, status = error_response(503, "store_unavailable", "the store is unreachable; retry shortly")
        resp.headers["Retry-After"] = "1"
        return resp, status

    @app.errorhandler(HTTPException)
    def _http(exc: HTTPException):
        status = exc.code or 500
        code = HTTP_CODES.get(status, "http_error")
        message = exc.description or exc.name
        if status == 413:
            message = "request body too large"
        resp, status = error_response(status, code, message)
        valid = getattr(exc, "valid_methods", None)
        if status == 405 and valid:
            resp.headers["Allow"] = ", ".join(valid)
        return resp, status

    @app.errorhandler(Exception)
    def _unexpected(exc: Exception):
        log.exception("internal error: %s", type(exc).__name__)
        return error_response(500, "internal_error", "internal server error")

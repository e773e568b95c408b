"""JSON errors: one ``ApiError`` and one set of handlers (Flask's "apierrors" pattern).

Every error leaves the server as ``{"error": {"code", "message", "details"}}``; store
errors are mapped here; anything unexpected is logged with its traceback and answered with
a generic 500 that reveals nothing.
"""

from __future__ import annotations

import logging
from typing import Any

from flask import Flask, Response, jsonify, request
from werkzeug.exceptions import HTTPException

from .store import Conflict, InvalidArgument, InvalidResult, NotFound, StoreUnavailable
from .store.errors import StoreFull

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


def refused(status: int, code: str, message: str, details: Any = None) -> tuple[Response, int]:
    """The answer to a request refused for what it asked (4xx), and its one log line: what,
    from where, why; never its body, a traceback or the token (a hostile client could
    otherwise fill the log)."""
    log.info(
        "refused %s %r status=%d code=%s from=%s: %s",
        request.method, request.path[:200], status, code, request.remote_addr, message[:200],
    )  # fmt: skip
    return error_response(status, code, message, details)


def register_error_handlers(app: Flask) -> None:
    @app.errorhandler(ApiError)
    def _api_error(exc: ApiError):
        answer = refused if exc.status < 500 else error_response
        resp, status = answer(exc.status, exc.code, exc.message, exc.details)
        if exc.status == 401:
            resp.headers["WWW-Authenticate"] = "Bearer"
        return resp, status

    @app.errorhandler(NotFound)
    def _not_found(exc: NotFound):
        return refused(404, "not_found", str(exc), {"kind": exc.kind, "id": exc.ident})

    @app.errorhandler(Conflict)
    def _conflict(exc: Conflict):
        return refused(409, exc.code, str(exc))

    @app.errorhandler(InvalidResult)
    def _invalid_result(exc: InvalidResult):
        # a result the run cannot take (rules.check_fitnesses): the field and what the run expects
        return refused(400, exc.code, str(exc), [{"loc": exc.field, "msg": str(exc).removeprefix(f"{exc.field}: ")}])

    @app.errorhandler(InvalidArgument)
    def _invalid(exc: InvalidArgument):
        return refused(400, "invalid_argument", str(exc))

    @app.errorhandler(StoreUnavailable)
    def _unavailable(exc: StoreUnavailable):
        if isinstance(exc, StoreFull):
            log.error("store full (writes fail until space is freed): %s", exc)
            resp, status = error_response(503, "store_full", "the store's disk is full; retry once space is freed")
        else:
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
        resp, status = (refused if status < 500 else error_response)(status, code, message)
        valid = getattr(exc, "valid_methods", None)
        if status == 405 and valid:
            resp.headers["Allow"] = ", ".join(valid)
        return resp, status

    @app.errorhandler(Exception)
    def _unexpected(exc: Exception):
        log.exception("internal error: %s", type(exc).__name__)
        return error_response(500, "internal_error", "internal server error")

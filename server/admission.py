"""A bound on large requests in flight: each costs memory and CPU in proportion to its
body (a JSON body of several MB takes seconds and hundreds of MB to parse), so a few at
once are served and the others are told to come back (``503 server_busy`` with
``Retry-After``) instead of all sharing, and exhausting, the process.
"""

from __future__ import annotations

import threading

from flask import Flask, Response, current_app, g, request

from .errors import ApiError


def is_large(content_length: int | None, chunked: bool, threshold: int) -> bool:
    """A body over ``threshold`` bytes, or one of unknown length (chunked)."""
    return chunked or (content_length is not None and content_length > threshold)


def register_large_request_bound(app: Flask) -> None:
    """At most ``LARGE_REQUESTS`` requests with a body over ``LARGE_BODY_BYTES`` at once
    per process; the next one answers ``503`` at once, before its body is read."""
    slots = threading.BoundedSemaphore(int(app.config["LARGE_REQUESTS"]))
    app.extensions["modgait.large_requests"] = slots

    @app.before_request
    def _admit() -> None:
        chunked = "chunked" in request.headers.get("Transfer-Encoding", "").lower()
        if not is_large(request.content_length, chunked, int(current_app.config["LARGE_BODY_BYTES"])):
            return
        if not slots.acquire(blocking=False):
            raise ApiError(503, "server_busy", "too many large requests at once; retry in a moment")
        g.large_request_slot = True

    @app.teardown_request
    def _release(_exc: BaseException | None) -> None:
        if g.pop("large_request_slot", False):
            slots.release()

    @app.after_request
    def _retry_after(resp: Response) -> Response:
        if resp.status_code == 503 and "Retry-After" not in resp.headers:
            resp.headers["Retry-After"] = "1"
        return resp

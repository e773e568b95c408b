"""The web dashboard: a single page served at `/`, talking only to the public v1 API.

Everything the page needs (HTML, CSS, JavaScript, icon) is in `static/` and served by
this blueprint, so the dashboard works with no network access beyond the server itself.
The charts are inline SVG drawn by small hand-written modules: no build step, no CDN.
Client-side routing uses the URL fragment (`/#/runs/<id>`), so `/` is the only page route.
"""

from __future__ import annotations

from pathlib import Path

from flask import Blueprint, Response, send_from_directory

STATIC_DIR = Path(__file__).parent / "static"

bp = Blueprint(
    "dashboard",
    __name__,
    static_folder="static",
    static_url_path="/dashboard/static",
)

# The page loads nothing from anywhere but this server: the policy makes that a rule the
# browser enforces (and a test would see a violation as a console error). `blob:` images
# are the artifacts, fetched with the bearer token and shown from memory.
_CSP = (
    "default-src 'self'; img-src 'self' blob: data:; style-src 'self'; script-src 'self'; "
    "connect-src 'self'; object-src 'none'; base-uri 'none'; frame-ancestors 'none'; "
    "form-action 'self'"
)


def _secure(resp: Response) -> Response:
    resp.headers["Content-Security-Policy"] = _CSP
    resp.headers["X-Content-Type-Options"] = "nosniff"
    resp.headers["Referrer-Policy"] = "no-referrer"
    return resp


@bp.get("/")
def index() -> Response:
    """The single-page app; its routes live after `#`."""
    resp = send_from_directory(STATIC_DIR, "index.html", max_age=0)
    return _secure(resp)


@bp.get("/favicon.ico")
def favicon() -> Response:
    # Browsers ask for /favicon.ico whatever the page says; answer rather than log a 404.
    resp = send_from_directory(STATIC_DIR, "favicon.svg", mimetype="image/svg+xml", max_age=86400)
    return _secure(resp)


@bp.after_request
def _static_headers(resp: Response) -> Response:
    resp.headers.setdefault("X-Content-Type-Options", "nosniff")
    return resp

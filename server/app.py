"""The Flask application factory.

``create_app(config)`` sets defaults, applies ``config``, opens the store (lazily), and
registers the v1 API, the legacy API (when ``LEGACY_API``), the dashboard blueprint (when
``server.dashboard`` is installed; it owns ``/``) and the JSON error handlers.
"""

from __future__ import annotations

import importlib
import importlib.util
import logging
from typing import Any

from flask import Flask, Response

from .admission import register_large_request_bound
from .errors import register_error_handlers
from .hosts import register_host_check
from .longpoll import LongPollSlots
from .state import ServerState, StoreHolder
from .store import DEFAULT_STORE_URL, redact_url, timing
from .store.base import (
    DEFAULT_MAX_LEASE_S,
    DEFAULT_MAX_LEASED_PER_ADDRESS,
    DEFAULT_MAX_LEASED_PER_WORKER,
    DEFAULT_MAX_RUN_ARTIFACT_BYTES,
    DEFAULT_MAX_RUN_ARTIFACTS,
)
from .validation import ArtifactNameConverter, EvaluationIdConverter, IdConverter

log = logging.getLogger("modgait.server")

MB = 1024 * 1024

DEFAULTS: dict[str, Any] = {
    "STORE_URL": DEFAULT_STORE_URL,  # where the data lives (see server.store.open_store)
    "STORE": None,  # or a ready Store object (tests)
    "TOKEN": None,  # bearer token; None: no auth (the CLI then binds to loopback only)
    # Host names answered besides the loopback ones, with a token (none given: any); see hosts.py
    "PUBLIC_HOSTS": (),
    "LEASE_S": 60.0,  # seconds a claim holds a job
    "MAX_ATTEMPTS": 3,  # claims of a trial before it fails
    "MAX_LEASE_S": DEFAULT_MAX_LEASE_S,  # the longest lease, heartbeats included, without a result
    "MAX_LEASED_PER_WORKER": DEFAULT_MAX_LEASED_PER_WORKER,  # live leases of one worker id
    "MAX_LEASED_PER_ADDRESS": DEFAULT_MAX_LEASED_PER_ADDRESS,  # live leases of one client address
    "LEGACY_API": False,  # serve the original optim_server endpoints too
    "MAX_ARTIFACT_BYTES": 20 * MB,
    "MAX_RUN_ARTIFACT_BYTES": DEFAULT_MAX_RUN_ARTIFACT_BYTES,  # all artifacts of one run
    "MAX_RUN_ARTIFACTS": DEFAULT_MAX_RUN_ARTIFACTS,
    "MAX_JSON_BYTES": 8 * MB,
    "MAX_CONTENT_LENGTH": 20 * MB + 64 * 1024,  # werkzeug's hard cap on any body (413)
    "LARGE_BODY_BYTES": 1 * MB,  # a body over this is a large request (admission.py) ...
    "LARGE_REQUESTS": 4,  # ... and this many are served at once per process (others: 503)
    "LONGPOLL_SLOTS": None,  # long polls that may wait at once per process (None: no limit)
    "WAIT_CAP_S": 30.0,  # jobs/claim wait_s cap
    "TIMEOUT_CAP_S": 60.0,  # evaluations/wait timeout_s cap
    "CLAIM_POLL_MAX_S": 1.0,  # longest pause between store re-checks of a waiting claim
    "WAIT_POLL_MAX_S": 0.25,  # ... of a waiting evaluations/wait
    "BUSY_RETRY_S": 1.0,  # retry_after_s when no long-poll slot is free
    "DASHBOARD": True,  # register server.dashboard when it is installed
}


def register_server_timing(app: Flask) -> None:
    """Every answer says where its time went on the server (``Server-Timing``: the write
    lock's wait and hold, the whole request), so a client can tell server time from the
    network and its own (``bench/server_load.py`` prints it)."""

    @app.before_request
    def _timing_begin() -> None:
        timing.begin()

    @app.after_request
    def _timing_end(resp: Response) -> Response:
        value = timing.header()
        if value:
            resp.headers["Server-Timing"] = value
        return resp


def create_app(config: dict[str, Any] | None = None) -> Flask:
    """Build the task server app.

    Args:
        config: overrides of ``DEFAULTS`` (and any Flask setting).
    """
    app = Flask(__name__)
    app.config.update(DEFAULTS)
    app.config.update(config or {})
    app.json.sort_keys = False  # type: ignore[attr-defined]
    app.url_map.converters["id"] = IdConverter
    app.url_map.converters["evaluation_id"] = EvaluationIdConverter
    app.url_map.converters["artifact"] = ArtifactNameConverter
    app.url_map.strict_slashes = False

    if float(app.config["MAX_LEASE_S"]) < float(app.config["LEASE_S"]):
        raise ValueError(f"MAX_LEASE_S {app.config['MAX_LEASE_S']} is shorter than LEASE_S {app.config['LEASE_S']}")
    store_kwargs = {
        "lease_s": float(app.config["LEASE_S"]), "max_attempts": int(app.config["MAX_ATTEMPTS"]),
        "max_lease_s": float(app.config["MAX_LEASE_S"]), "max_leased_per_worker": int(app.config["MAX_LEASED_PER_WORKER"]),
        "max_leased_per_address": int(app.config["MAX_LEASED_PER_ADDRESS"]),
        "max_run_artifact_bytes": int(app.config["MAX_RUN_ARTIFACT_BYTES"]),
        "max_run_artifacts": int(app.config["MAX_RUN_ARTIFACTS"]),
    }  # fmt: skip
    holder = StoreHolder(app.config["STORE_URL"], store_kwargs, store=app.config["STORE"])
    app.extensions["modgait"] = ServerState(store_holder=holder, slots=LongPollSlots(app.config["LONGPOLL_SLOTS"]))

    register_error_handlers(app)
    register_host_check(app)
    register_large_request_bound(app)
    register_server_timing(app)

    from .api import bp as api_bp

    app.register_blueprint(api_bp)
    if app.config["LEGACY_API"]:
        from .legacy import bp as legacy_bp

        app.register_blueprint(legacy_bp)
    if app.config["DASHBOARD"] and importlib.util.find_spec("modgait.server.dashboard") is not None:
        try:
            dashboard = importlib.import_module("modgait.server.dashboard")
            app.register_blueprint(dashboard.bp)
        except Exception:  # a broken dashboard must not take the API down with it
            log.exception("dashboard failed to load; serving the API only")
    log.info(
        "app ready store=%s auth=%s legacy_api=%s", redact_url(holder.url), bool(app.config["TOKEN"]), app.config["LEGACY_API"]
    )
    return app

"""Start real task servers for tests and benchmarks (loopback only).

* ``live_server(store_url)``: the app in this process, on a werkzeug threaded server
  (one thread per request, so long polls never starve) on a free loopback port.
(``modgait.local_server.server_process`` runs ``modgait server`` as a child process: it
lives above the CLI it starts, not here.)

Both are context managers yielding a ``LiveServer``: a ``str`` (the base URL, e.g.
``http://127.0.0.1:54321``) that also carries ``.url``, ``.token`` and, in-process,
``.app`` / ``.store``, or, for a child, ``.proc``.
"""

from __future__ import annotations

import logging
import socket
import subprocess
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from typing import Any

import requests
from werkzeug.serving import ThreadedWSGIServer

from .app import create_app


class LiveServer(str):
    """The base URL of a running server, with handles to it."""

    url: str
    token: str | None
    app: Any
    store: Any
    proc: subprocess.Popen[bytes] | None

    def __new__(cls, url: str, **attrs: Any) -> LiveServer:
        obj = super().__new__(cls, url)
        obj.url = url
        obj.token = attrs.pop("token", None)
        obj.app = attrs.pop("app", None)
        obj.store = attrs.pop("store", None)
        obj.proc = attrs.pop("proc", None)
        return obj

    def headers(self) -> dict[str, str]:
        """Authorization header for this server's token (empty without one)."""
        return {"Authorization": f"Bearer {self.token}"} if self.token else {}

    def end_long_polls(self) -> None:
        """An in-process server that is about to stop answers every waiting long poll now,
        and later ones without waiting: the warm stop of workers parked in a claim then
        does not wait out the claim's poll. Nothing for a child process."""
        if self.app is not None:
            self.app.extensions["modgait"].end_long_polls()


class _JoinableServer(ThreadedWSGIServer):
    """werkzeug's threaded server, keeping its request threads so that stopping can wait
    for them. They stay daemon threads (a stuck client never blocks the exit), but a
    request left running when the interpreter finalises is cut off mid-call; inside a
    compiled extension (pydantic-core) that aborts the whole process ("FATAL: exception
    not rethrown")."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._handlers: dict[threading.Thread, socket.socket] = {}  # each with its connection
        self._handlers_lock = threading.Lock()

    def process_request_thread(self, request: Any, client_address: Any) -> None:
        me = threading.current_thread()
        with self._handlers_lock:
            self._handlers[me] = request
        try:
            super().process_request_thread(request, client_address)
        finally:
            with self._handlers_lock:
                self._handlers.pop(me, None)

    def join_handlers(self, timeout_s: float) -> None:
        """Wait up to ``timeout_s`` in all for the requests in flight to end.

        Every connection stops being read first (answers still go out): a kept-alive one
        whose next request never comes would otherwise hold its thread, and the stop, for
        all of ``timeout_s``. A client interrupted in the middle of a request (Ctrl-C in
        ``modgait demo``) keeps its socket open until its exception is done with."""
        deadline = time.monotonic() + timeout_s
        with self._handlers_lock:
            handlers = list(self._handlers.items())
        for _, connection in handlers:
            with suppress(OSError):  # already closed by its handler
                connection.shutdown(socket.SHUT_RD)
        for thread, _ in handlers:
            thread.join(max(0.0, deadline - time.monotonic()))


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


def wait_healthy(url: str, timeout_s: float = 20.0, proc: subprocess.Popen[bytes] | None = None) -> None:
    """Poll ``/api/v1/health`` until it answers 200 (raises ``TimeoutError``)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"server process exited with code {proc.returncode}")
        try:
            if requests.get(f"{url}/api/v1/health", timeout=2).status_code == 200:
                return
        except requests.RequestException:
            pass
        time.sleep(0.1)
    raise TimeoutError(f"server at {url} did not become healthy within {timeout_s} s")


@contextmanager
def live_server(
    store_url: str | None = None,
    *,
    token: str | None = None,
    config: dict[str, Any] | None = None,
    host: str = "127.0.0.1",
    port: int = 0,
) -> Iterator[LiveServer]:
    """Run the app in a background thread of this process.

    Args:
        store_url: e.g. ``f"sqlite:///{tmp_path}/modgait.db"`` (or ``mongomock://name``).
        token: require this bearer token.
        config: further ``create_app`` settings (``LEASE_S``, ``LEGACY_API``, ``STORE``, ...).
        port: 0 picks a free port.
    """
    settings: dict[str, Any] = {"TOKEN": token, **(config or {})}
    if store_url is not None:
        settings["STORE_URL"] = store_url
    app = create_app(settings)
    logging.getLogger("werkzeug").setLevel(logging.WARNING)
    server = _JoinableServer(host, port, app)
    thread = threading.Thread(target=server.serve_forever, name="modgait-live-server", daemon=True)
    thread.start()
    url = f"http://{host}:{server.server_port}"
    holder = app.extensions["modgait"].store_holder
    try:
        yield LiveServer(url, token=token, app=app, store=holder.get())
    finally:
        app.extensions["modgait"].end_long_polls()  # waiting claims answer now
        server.shutdown()
        server.server_close()
        thread.join(timeout=5)
        server.join_handlers(timeout_s=10)  # before the store closes under them
        if settings.get("STORE") is None:
            holder.close()

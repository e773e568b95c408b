"""Start real task servers for tests and benchmarks (loopback only).

* ``live_server(store_url)``: the app in this process, on a werkzeug threaded server
  (one thread per request, so long polls never starve) on a free loopback port.
* ``server_process(store_url)``: ``modgait server`` as a child process (gunicorn, or
  ``dev=True`` for Flask's server), for tests that kill or restart the server.

Both are context managers yielding a ``LiveServer``: a ``str`` (the base URL, e.g.
``http://127.0.0.1:54321``) that also carries ``.url``, ``.token`` and, in-process,
``.app`` / ``.store``, or, for a child, ``.proc``.
"""

from __future__ import annotations

import logging
import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import requests
from werkzeug.serving import make_server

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
    server = make_server(host, port, app, threaded=True)
    server.daemon_threads = True  # a long poll in flight never blocks shutdown
    thread = threading.Thread(target=server.serve_forever, name="modgait-live-server", daemon=True)
    thread.start()
    url = f"http://{host}:{server.server_port}"
    holder = app.extensions["modgait"].store_holder
    try:
        yield LiveServer(url, token=token, app=app, store=holder.get())
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=5)
        if settings.get("STORE") is None:
            holder.close()


@contextmanager
def server_process(
    store_url: str,
    *,
    token: str | None = None,
    port: int | None = None,
    workers: int = 1,
    threads: int = 32,
    lease_s: float | None = None,
    dev: bool = False,
    extra_args: Sequence[str] = (),
    env: dict[str, str] | None = None,
    log_path: str | None = None,
    startup_timeout_s: float = 30.0,
    new_session: bool = False,
) -> Iterator[LiveServer]:
    """Run ``modgait server`` as a child process on loopback; stopped (SIGTERM, then
    SIGKILL) on exit. ``.proc`` is the ``Popen`` (tests may kill it themselves).

    ``new_session`` starts it in a session of its own (``setsid``), as a deployed server
    runs, apart from the caller's: on Linux it is then scheduled as a group of its own
    (autogroup) instead of thread by thread among the caller's threads (a load generator's),
    and a Ctrl-C in the caller's terminal does not reach it (it is still stopped on exit)."""
    port = port or free_port()
    args = [sys.executable, "-c", "from modgait.cli import main; main()", "server",
            "--host", "127.0.0.1", "--port", str(port), "--store", store_url]  # fmt: skip
    if dev:
        args.append("--dev")
    else:
        args += ["--http-procs", str(workers), "--threads", str(threads)]
    if lease_s is not None:
        args += ["--lease-s", str(lease_s)]
    args += list(extra_args)
    child_env = {**os.environ, **(env or {})}
    child_env.pop("MODGAIT_TOKEN", None)
    if token:
        child_env["MODGAIT_TOKEN"] = token  # not on the command line, where ps would show it
    out = open(log_path, "ab") if log_path else subprocess.DEVNULL  # noqa: SIM115 - closed below
    proc = subprocess.Popen(args, env=child_env, stdout=out, stderr=subprocess.STDOUT, start_new_session=new_session)
    url = f"http://127.0.0.1:{port}"
    try:
        wait_healthy(url, startup_timeout_s, proc)
        yield LiveServer(url, token=token, proc=proc)
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
        if log_path:
            out.close()  # type: ignore[union-attr]

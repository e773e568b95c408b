"""`modgait server`: the task server under gunicorn processes whose HTTP I/O is waitress'
(``modgait.server.serving``), or Flask's own server with ``--dev``.

A request gets a thread only once it has been read whole, so slow and idle connections cost
no thread. Long polls hold a request (and a thread) for up to 30 s, so each process runs
many threads, and the app is told how many of them long polls may occupy (the rest stay
free for ordinary requests).
"""

from __future__ import annotations

import ipaddress
import logging
import sys
from typing import Any

import click

from modgait.cli.conventions import RenamedOption
from modgait.server.app import DEFAULTS
from modgait.server.serving import ServingLimits
from modgait.server.store import DEFAULT_STORE_URL, StoreUnavailable, open_store, redact_url
from modgait.server.store.base import (
    DEFAULT_MAX_LEASE_S,
    DEFAULT_MAX_LEASED_PER_ADDRESS,
    DEFAULT_MAX_LEASED_PER_WORKER,
)

log = logging.getLogger("modgait.server")
HTTP_DEFAULTS = ServingLimits()  # the flags' defaults: one place, modgait.server.serving


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: assume it is reachable from elsewhere


def longpoll_slots(threads: int) -> int:
    """Threads per process that long polls may hold: all but a reserve for other requests."""
    return max(1, threads - max(4, threads // 8))


def _default_store(data_dir: str | None) -> str:
    return f"sqlite:///{data_dir.rstrip('/')}/modgait.db" if data_dir else DEFAULT_STORE_URL


def _setup_logging(level: str) -> None:
    logging.basicConfig(
        level=getattr(logging, level.upper()),
        format="%(asctime)s %(levelname)s %(name)s [%(process)d] %(message)s",
        stream=sys.stderr,
    )


def _gunicorn_options(bind: str, workers: int, threads: int, log_level: str) -> dict[str, Any]:
    return {
        "bind": bind,
        "workers": workers,
        "threads": threads,
        # the worker's liveness heartbeat (its I/O loop beats twice a second), not a
        # request limit: it only has to exceed a stalled loop
        "timeout": 120,
        "graceful_timeout": 10,
        "accesslog": None,
        "errorlog": "-",
        "loglevel": "warning" if log_level == "info" else log_level,
        "proc_name": "modgait-server",
    }


def _gunicorn(app_config: dict[str, Any], options: dict[str, Any], limits: ServingLimits) -> None:
    from gunicorn.app.base import BaseApplication

    from modgait.server import create_app
    from modgait.server.serving import worker_class

    options = {**options, "worker_class": worker_class(limits)}

    class ModgaitGunicorn(BaseApplication):
        """gunicorn without a config file or import string: the factory is called in each
        worker process after the fork (no preload), so no store connection is shared."""

        def load_config(self) -> None:
            for key, value in options.items():
                self.cfg.set(key, value)

        def load(self) -> Any:
            return create_app(app_config)

    ModgaitGunicorn().run()



def _checked_access(host: str, token: str | None, public_hosts: tuple[str, ...]) -> tuple[str, ...]:
    """The public host names, after refusing setups that would expose a server without a token."""
    if not token and not is_loopback(host):
        raise click.UsageError(
            f"refusing to listen on {host} without a token: anyone on the network could use the "
            "server. Set MODGAIT_TOKEN (or --token), or listen on 127.0.0.1."
        )
    names = tuple(name for value in public_hosts for name in value.replace(",", " ").split())
    if names and not token:
        raise click.UsageError("--public-host needs a token: a server reached by a public name is reachable from elsewhere")
    return names


def _open_once(store_url: str) -> None:
    """Open the store once up front: it creates the schema before any worker starts and
    reports a bad URL at once; an unreachable database is only a warning (the server answers
    503 until it is back)."""
    try:
        open_store(store_url).close()
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--store") from exc
    except StoreUnavailable as exc:
        click.echo(f"warning: store not reachable yet ({exc}); serving 503 until it is", err=True)


def _echo_limits(limits: ServingLimits) -> None:
    cap = f"{limits.conns_per_addr} connections per address" if limits.conns_per_addr else "no cap per address"
    click.echo(f"  http:  headers within {limits.header_timeout_s:g} s, body within {limits.body_timeout_s:g} s, "
               f"idle {limits.idle_timeout_s} s; {cap}")


@click.command("server")
@click.option("--host", envvar=["MODGAIT_HOST", "MODGAIT_SERVER_HOST"], default="127.0.0.1", show_default=True, show_envvar=True,
              help="Address to listen on. A non-loopback address needs a token.")
@click.option("--port", envvar=["MODGAIT_PORT", "MODGAIT_SERVER_PORT"], type=click.IntRange(1, 65535), default=8642, show_default=True,
              show_envvar=True, help="TCP port.")
@click.option("--store", "store_url", envvar="MODGAIT_STORE", default=None, show_envvar=True,
              help=f"sqlite:///path/to/file.db or mongodb://host:27017/db  [default: {DEFAULT_STORE_URL}, "
                   "or modgait.db in MODGAIT_DATA_DIR]")
@click.option("--data-dir", envvar="MODGAIT_DATA_DIR", default=None, show_envvar=True,
              help="Folder of the default SQLite store.")
@click.option("--token", envvar="MODGAIT_TOKEN", default=None, show_envvar=True,
              help="Require this bearer token on the API (prefer the environment variable: "
                   "command lines are visible to other users).")
@click.option("--public-host", "public_hosts", multiple=True, envvar="MODGAIT_PUBLIC_HOST", show_envvar=True,
              help="With a token: a Host name the server answers besides the loopback names (repeat it, or "
                   "separate names by spaces in the variable); none given: any. Without a token only "
                   "loopback names are answered (against DNS rebinding).")
# `--http-procs`, not `--workers`: in modgait a worker is a simulator process (`modgait worker`,
# `--procs`); the old spelling and MODGAIT_SERVER_WORKERS still work.
@click.option("--http-procs", "--workers", "workers", cls=RenamedOption, old=("--workers",),
              type=click.IntRange(1, 64), default=1, show_default=True,
              envvar=["MODGAIT_SERVER_HTTP_PROCS", "MODGAIT_SERVER_WORKERS"], show_envvar=True,
              help="HTTP server processes (gunicorn supervises them; they share the port).")
@click.option("--threads", type=click.IntRange(2, 2048), default=128, show_default=True,
              envvar="MODGAIT_SERVER_THREADS", show_envvar=True,
              help="Request threads per HTTP server process. A request gets one only once it has been "
                   "read whole; each waiting long poll holds one.")
@click.option("--header-timeout", "header_timeout_s", type=click.FloatRange(0.1, 3600), default=HTTP_DEFAULTS.header_timeout_s,
              show_default=True, envvar="MODGAIT_SERVER_HEADER_TIMEOUT", show_envvar=True,
              help="Seconds a client has to send a request's line and headers (from its first byte); "
                   "then 408 and the connection is closed.")
@click.option("--body-timeout", "body_timeout_s", type=click.FloatRange(0.1, 3600), default=HTTP_DEFAULTS.body_timeout_s,
              show_default=True, envvar="MODGAIT_SERVER_BODY_TIMEOUT", show_envvar=True,
              help="Seconds a client has to send a request's body (from the end of its headers); then 408 and close.")
@click.option("--idle-timeout", "idle_timeout_s", type=click.IntRange(1, 3600), default=HTTP_DEFAULTS.idle_timeout_s,
              show_default=True, envvar="MODGAIT_SERVER_IDLE_TIMEOUT", show_envvar=True,
              help="Seconds a connection may stay silent with no request in flight (keep-alive) before it is closed.")
@click.option("--conns-per-addr", type=click.IntRange(0, 1_000_000), default=HTTP_DEFAULTS.conns_per_addr,
              show_default=True, envvar="MODGAIT_SERVER_CONNS_PER_ADDR", show_envvar=True,
              help="Open connections one client address may have per HTTP process; more are closed at once. "
                   "0: no cap (behind a reverse proxy, which then caps them).")
@click.option("--lease-s", type=click.FloatRange(1, 86400), default=60.0, show_default=True,
              help="Seconds a claimed job stays leased without a heartbeat.")
@click.option("--max-attempts", type=click.IntRange(1, 100), default=3, show_default=True,
              help="Claims of a trial (expiries or errors) before it fails.")
@click.option("--max-lease-s", type=click.FloatRange(1, 7 * 86400), default=DEFAULT_MAX_LEASE_S, show_default=True,
              help="The longest a job stays leased without a result, heartbeats or not (at least --lease-s).")
@click.option("--max-leased-per-worker", type=click.IntRange(1, 1_000_000), default=DEFAULT_MAX_LEASED_PER_WORKER,
              show_default=True, help="Jobs one worker id may hold leased at once.")
@click.option("--max-leased-per-address", type=click.IntRange(1, 10_000_000), default=DEFAULT_MAX_LEASED_PER_ADDRESS,
              show_default=True, help="Jobs the workers of one client address may hold leased at once "
                                      "(behind a proxy every worker has the proxy's address).")
@click.option("--legacy-api", is_flag=True, help="Also serve the original optim_server endpoints.")
@click.option("--dev", is_flag=True, help="Flask's development server (one process) instead of gunicorn.")
@click.option("--log-level", type=click.Choice(["debug", "info", "warning", "error"]), default="info",
              show_default=True, help="Log level of the server's event log.")
def server(  # one parameter per option above, in their order
    host: str, port: int, store_url: str | None, data_dir: str | None, token: str | None,
    public_hosts: tuple[str, ...], workers: int, threads: int, header_timeout_s: float,
    body_timeout_s: float, idle_timeout_s: int, conns_per_addr: int, lease_s: float, max_attempts: int,
    max_lease_s: float, max_leased_per_worker: int, max_leased_per_address: int, legacy_api: bool,
    dev: bool, log_level: str,
) -> None:
    """Run the task server: the v1 API, the dashboard at /, and (optionally) the legacy API."""
    token = token or None
    public_hosts = _checked_access(host, token, public_hosts)
    if max_lease_s < lease_s:
        raise click.BadParameter(f"{max_lease_s:g} is shorter than --lease-s {lease_s:g}", param_hint="--max-lease-s")
    store_url = store_url or _default_store(data_dir)
    _setup_logging(log_level)
    _open_once(store_url)

    app_config = {
        "STORE_URL": store_url,
        "TOKEN": token,
        "PUBLIC_HOSTS": public_hosts,
        "LEASE_S": lease_s,
        "MAX_ATTEMPTS": max_attempts,
        "MAX_LEASE_S": max_lease_s,
        "MAX_LEASED_PER_WORKER": max_leased_per_worker,
        "MAX_LEASED_PER_ADDRESS": max_leased_per_address,
        "LEGACY_API": legacy_api,
        "LONGPOLL_SLOTS": None if dev else longpoll_slots(threads),
    }
    shown_host = f"[{host}]" if ":" in host else host
    mode = "flask dev server" if dev else f"gunicorn + waitress, {workers} process(es) x {threads} threads"
    click.echo(f"modgait server on http://{shown_host}:{port}/  ({mode})")
    click.echo(f"  store: {redact_url(store_url)}")
    click.echo(f"  auth:  {'on (bearer token)' if token else 'off (loopback only)'}")
    click.echo(f"  lease: {lease_s:g} s (at most {max_lease_s:g} s), max attempts {max_attempts}; "
               f"at most {max_leased_per_worker} leased per worker, {max_leased_per_address} per address; "
               f"legacy API {'on' if legacy_api else 'off'}")
    limits = ServingLimits(
        header_timeout_s=header_timeout_s,
        body_timeout_s=body_timeout_s,
        idle_timeout_s=idle_timeout_s,
        conns_per_addr=conns_per_addr,
        # waitress answers a longer body with 413 before any thread reads it
        max_body_bytes=DEFAULTS["MAX_CONTENT_LENGTH"],
    )
    if not dev:
        _echo_limits(limits)
    sys.stdout.flush()

    if dev:
        from modgait.server import create_app

        create_app(app_config).run(host=host, port=port, threaded=True, debug=False, use_reloader=False)
        return
    _gunicorn(app_config, _gunicorn_options(f"{shown_host}:{port}", workers, threads, log_level), limits)

"""`modgait server`: the task server under gunicorn (threaded workers), or Flask's own
server with ``--dev``.

Long polls hold a request (and a thread) for up to 30 s, so each gunicorn process runs the
``gthread`` worker with many threads, and the app is told how many of them long polls may
occupy (the rest stay free for ordinary requests).
"""

from __future__ import annotations

import ipaddress
import logging
import sys
from typing import Any

import click

from modgait.cli.conventions import RenamedOption
from modgait.server.store import DEFAULT_STORE_URL, StoreUnavailable, open_store, redact_url
from modgait.server.store.base import (
    DEFAULT_MAX_LEASE_S,
    DEFAULT_MAX_LEASED_PER_ADDRESS,
    DEFAULT_MAX_LEASED_PER_WORKER,
)

log = logging.getLogger("modgait.server")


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


def _gunicorn(app_config: dict[str, Any], options: dict[str, Any]) -> None:
    from gunicorn.app.base import BaseApplication

    from modgait.server import create_app

    class ModgaitGunicorn(BaseApplication):
        """gunicorn without a config file or import string: the factory is called in each
        worker process after the fork (no preload), so no store connection is shared."""

        def load_config(self) -> None:
            for key, value in options.items():
                self.cfg.set(key, value)

        def load(self) -> Any:
            return create_app(app_config)

    ModgaitGunicorn().run()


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
              help="HTTP server (gunicorn) processes.")
@click.option("--threads", type=click.IntRange(2, 2048), default=128, show_default=True,
              envvar="MODGAIT_SERVER_THREADS", show_envvar=True,
              help="Threads per HTTP server process (each long poll holds one).")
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
def server(
    host: str,
    port: int,
    store_url: str | None,
    data_dir: str | None,
    token: str | None,
    public_hosts: tuple[str, ...],
    workers: int,
    threads: int,
    lease_s: float,
    max_attempts: int,
    max_lease_s: float,
    max_leased_per_worker: int,
    max_leased_per_address: int,
    legacy_api: bool,
    dev: bool,
    log_level: str,
) -> None:
    """Run the task server: the v1 API, the dashboard at /, and (optionally) the legacy API."""
    token = token or None
    if not token and not is_loopback(host):
        raise click.UsageError(
            f"refusing to listen on {host} without a token: anyone on the network could use the "
            "server. Set MODGAIT_TOKEN (or --token), or listen on 127.0.0.1."
        )
    public_hosts = tuple(name for value in public_hosts for name in value.replace(",", " ").split())
    if public_hosts and not token:
        raise click.UsageError("--public-host needs a token: a server reached by a public name is reachable from elsewhere")
    if max_lease_s < lease_s:
        raise click.BadParameter(f"{max_lease_s:g} is shorter than --lease-s {lease_s:g}", param_hint="--max-lease-s")
    store_url = store_url or _default_store(data_dir)
    _setup_logging(log_level)
    # open once up front: creates the schema before any worker starts, and reports a bad
    # URL at once; an unreachable database is only a warning (the server answers 503
    # until it is back)
    try:
        open_store(store_url).close()
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--store") from exc
    except StoreUnavailable as exc:
        click.echo(f"warning: store not reachable yet ({exc}); serving 503 until it is", err=True)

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
    mode = "flask dev server" if dev else f"gunicorn gthread, {workers} process(es) x {threads} threads"
    click.echo(f"modgait server on http://{shown_host}:{port}/  ({mode})")
    click.echo(f"  store: {redact_url(store_url)}")
    click.echo(f"  auth:  {'on (bearer token)' if token else 'off (loopback only)'}")
    click.echo(f"  lease: {lease_s:g} s (at most {max_lease_s:g} s), max attempts {max_attempts}; "
               f"at most {max_leased_per_worker} leased per worker, {max_leased_per_address} per address; "
               f"legacy API {'on' if legacy_api else 'off'}")
    sys.stdout.flush()

    if dev:
        from modgait.server import create_app

        create_app(app_config).run(host=host, port=port, threaded=True, debug=False, use_reloader=False)
        return
    _gunicorn(
        app_config,
        {
            "bind": f"{shown_host}:{port}",
            "workers": workers,
            "worker_class": "gthread",
            "threads": threads,
            # gthread's timeout is the worker's liveness heartbeat, not a request limit, so
            # long polls are fine; it only has to exceed a stalled-store wait
            "timeout": 120,
            "graceful_timeout": 10,
            "keepalive": 30,
            "worker_connections": 4 * threads,
            "accesslog": None,
            "errorlog": "-",
            "loglevel": "warning" if log_level == "info" else log_level,
            "proc_name": "modgait-server",
        },
    )

"""An embedded task server (SQLite in a data folder) and workers on this machine's cores,
as child processes, for an experiment that is not given a `--server`.

The server is ``modgait server`` started by ``modgait.local_server.server_process`` (a real
gunicorn server on loopback, stopped on exit); the workers are one ``modgait worker``
supervisor (``worker.run_workers``) with one process per core, stopped with SIGTERM
(warm shutdown: current trials finish).
"""

from __future__ import annotations

import logging
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

log = logging.getLogger(__name__)


def store_url(data_dir: Path) -> str:
    return f"sqlite:///{(data_dir / 'modgait.db').resolve()}"


@contextmanager
def embedded_server(data_dir: Path, *, port: int | None = None) -> Iterator[str]:
    """Start the server on the data folder's SQLite store; yields its URL."""
    from modgait.local_server import server_process

    data_dir.mkdir(parents=True, exist_ok=True)
    with server_process(
        store_url(data_dir), port=port, workers=1, threads=64, log_path=str(data_dir / "server.log")
    ) as url:
        log.info("embedded server %s on %s", url, store_url(data_dir))
        yield str(url)


@contextmanager
def local_workers(server: str, procs: int, data_dir: Path, token: str | None = None) -> Iterator[None]:
    """``modgait worker --procs N`` against `server`, logging to data_dir/worker.log."""
    import os

    args = [sys.executable, "-c", "from modgait.cli import main; main()", "worker",
            "--server", server, "--procs", str(procs), "--wait", "5", "--status-every", "120"]  # fmt: skip
    env = dict(os.environ)
    env.pop("MODGAIT_TOKEN", None)
    if token:
        env["MODGAIT_TOKEN"] = token  # not on the command line, where ps shows it
    with open(data_dir / "worker.log", "ab") as out:
        proc = subprocess.Popen(args, env=env, stdout=out, stderr=subprocess.STDOUT)
        log.info("started %d worker process(es) (pid %d)", procs, proc.pid)
        try:
            yield
        finally:
            if proc.poll() is None:
                proc.terminate()  # warm shutdown: the current trials finish
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(timeout=10)

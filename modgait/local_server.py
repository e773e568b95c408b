"""``modgait server`` as a child process on loopback, for tests, benchmarks and the experiment
application that kill, restart or load the server as a deployment would run it.

It starts the CLI (``modgait.cli``), so it lives at the top of the package graph, beside it;
``modgait.server.embedded`` keeps what runs in-process (``live_server``) and the helpers.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

from modgait.server.embedded import LiveServer, free_port, wait_healthy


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

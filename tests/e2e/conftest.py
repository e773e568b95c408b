"""Real processes over loopback: `modgait server` (gunicorn, SQLite), `modgait worker`
and `modgait optimise` / `resume` as the user would start them."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from modgait.protocol.client import ApiClient, Retry

from modgait.local_server import server_process

MODGAIT = [sys.executable, "-m", "modgait"]


class Procs:
    """Child processes of one test; all stopped at its end, whatever happened."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.started: list[subprocess.Popen[bytes]] = []

    def start(self, *args: str, log: str) -> subprocess.Popen[bytes]:
        out = open(self.tmp / log, "ab")  # noqa: SIM115 - the child owns it; closed at exit
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        env.pop("MODGAIT_TOKEN", None)
        proc = subprocess.Popen([*MODGAIT, *args], stdout=out, stderr=subprocess.STDOUT, env=env)
        out.close()
        self.started.append(proc)
        return proc

    def run(self, *args: str, log: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
        proc = self.start(*args, log=log)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise AssertionError(
                f"{' '.join(args[:2])} did not end in {timeout}s:\n{self.log(log)}"
            ) from None
        return subprocess.CompletedProcess(args, proc.returncode, self.log(log), "")

    def log(self, name: str) -> str:
        path = self.tmp / name
        return path.read_text(errors="replace") if path.exists() else ""

    def workers(
        self, url: str, n: int = 2, *extra: str, log: str = "workers.log"
    ) -> subprocess.Popen[bytes]:
        """`modgait worker --procs n`: one supervisor with n worker processes."""
        return self.start(
            "worker",
            "--server",
            url,
            "--procs",
            str(n),
            "--wait",
            "2",
            "--status-every",
            "5",
            *extra,
            log=log,
        )

    @staticmethod
    def wait_for(predicate: Any, timeout_s: float, what: str, pause_s: float = 0.05) -> Any:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            value = predicate()
            if value:
                return value
            time.sleep(pause_s)
        raise AssertionError(f"timed out waiting for {what}")

    def stop_all(self) -> None:
        for proc in self.started:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + 10
        for proc in self.started:
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)


@pytest.fixture
def procs(tmp_path) -> Iterator[Procs]:
    p = Procs(tmp_path)
    yield p
    p.stop_all()


@pytest.fixture
def store_url(tmp_path) -> str:
    return f"sqlite:///{tmp_path}/modgait.db"


@pytest.fixture(scope="module")
def server(tmp_path_factory) -> Iterator[Any]:
    """One server for a module's tests (starting and stopping one takes seconds): `client`
    leaves it as each test found it, with no client connected and no run under way."""
    folder = tmp_path_factory.mktemp("server")
    with server_process(f"sqlite:///{folder}/modgait.db", lease_s=5, log_path=str(folder / "server.log")) as url:
        yield url


@pytest.fixture
def client(server, procs) -> Iterator[ApiClient]:
    with ApiClient(server, retry=Retry(attempts=5, base_s=0.1, max_s=1.0)) as c:
        yield c
        # the test's clients first (no long poll then holds the server's shutdown up), and
        # its runs left unfinished cancelled: their pending trials never reach the next
        # test's workers
        procs.stop_all()
        for status in ("created", "running"):
            for run in c.iter_runs(status=status):
                c.patch_run(run["id"], status="cancelled")

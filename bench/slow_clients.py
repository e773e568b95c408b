"""Slow and idle clients against a real task server on loopback: do other clients still get
answers?

For each setup it starts a server on a temporary SQLite file, opens ``--slow`` slow-header
connections (a request line, then one header line every ``--slow-interval`` seconds, never
finishing; a connection the server closes is opened again at the next tick; all from
127.0.0.2, one attacker) and ``--polls`` idle long polls (claims with ``wait_s`` 30 of a run
that has no jobs, each from a loopback address of its own, 127.0.1.x, as a fleet of worker
hosts would; each polls again as soon as it is answered). Then, for at most ``--probe-s``
seconds, it sends ``--probes`` health requests and as many claims of a run that has jobs
(each on a new connection from 127.0.0.1, as another client), and prints their p50 / p99 /
max latency and how many got no answer within ``--probe-timeout`` seconds (counted at the
timeout in the percentiles), and the server's threads and resident memory (its processes
together) at the end of the probes.

Setups: ``new`` is ``modgait server`` with its defaults (as the README starts it); ``old``
is the serving setup it replaced, gunicorn's ``gthread`` worker with the same app and
options as before (1 process x 128 threads, long polls limited to 112 of them), started by
this script. By default both run, one after the other, in the same run.

    python bench/slow_clients.py                       # old, then new: 300 slow + 200 polls
    python bench/slow_clients.py --setups new --slow 1000 --polls 400
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import select
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from modgait.server.embedded import free_port, wait_healthy  # noqa: E402

PROBLEM = {"kind": "benchmark", "function": "sphere", "dimension": 2}
ATTACKER = "127.0.0.2"
PROBER = "127.0.0.1"

# the serving setup `modgait server` had before modgait.server.serving: gunicorn gthread
OLD_SERVER = r"""
import sys
from gunicorn.app.base import BaseApplication
from modgait.cli.server_cmd import longpoll_slots
from modgait.server import create_app

port, store_url, threads = sys.argv[1], sys.argv[2], int(sys.argv[3])
config = {"STORE_URL": store_url, "TOKEN": None, "LEASE_S": 60.0, "MAX_ATTEMPTS": 3,
          "LEGACY_API": False, "LONGPOLL_SLOTS": longpoll_slots(threads)}
options = {"bind": f"127.0.0.1:{port}", "workers": 1, "worker_class": "gthread", "threads": threads,
           "timeout": 120, "graceful_timeout": 10, "keepalive": 30, "worker_connections": 4 * threads,
           "accesslog": None, "errorlog": "-", "loglevel": "warning", "proc_name": "modgait-server"}

class Old(BaseApplication):
    def load_config(self):
        for key, value in options.items():
            self.cfg.set(key, value)
    def load(self):
        return create_app(config)

Old().run()
"""


@contextmanager
def running(setup: str, folder: str) -> Iterator[tuple[str, subprocess.Popen[bytes]]]:
    port = free_port()
    store = f"sqlite:///{folder}/{setup}.db"
    if setup == "old":
        args = [sys.executable, "-c", OLD_SERVER, str(port), store, "128"]
    else:  # the defaults: nothing but the port and the store
        args = [sys.executable, "-c", "from modgait.cli import main; main()", "server", "--port", str(port), "--store", store]
    env = {k: v for k, v in os.environ.items() if k != "MODGAIT_TOKEN"}
    with open(f"{folder}/{setup}.log", "ab") as log:
        proc = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, env=env)
    url = f"http://127.0.0.1:{port}"
    try:
        wait_healthy(url, 60, proc)
        yield url, proc
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def call(url: str, method: str, path: str, body: Any = None, *, source: str = PROBER, timeout: float = 10) -> tuple[int, Any]:
    host, port = url.rsplit("//", 1)[1].split(":")
    conn = http.client.HTTPConnection(host, int(port), timeout=timeout, source_address=(source, 0))
    try:
        data = json.dumps(body).encode() if body is not None else None
        conn.request(method, path, body=data, headers={"Content-Type": "application/json"} if data else {})
        resp = conn.getresponse()
        return resp.status, json.loads(resp.read() or b"null")
    finally:
        conn.close()


class SlowClients:
    """``n`` connections that send their headers one line per ``interval`` seconds, forever;
    one thread, non-blocking sends, a bounded loop (until ``stop``)."""

    def __init__(self, url: str, n: int, interval: float) -> None:
        self.addr = ("127.0.0.1", int(url.rsplit(":", 1)[1]))
        self.n, self.interval = n, interval
        self.socks: list[socket.socket | None] = [None] * n
        self.opened = self.closed_by_server = self.failed = 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _open(self, i: int) -> None:
        try:
            sock = socket.create_connection(self.addr, timeout=5, source_address=(ATTACKER, 0))
            sock.setblocking(False)
            sock.send(b"POST /api/v1/jobs/claim HTTP/1.1\r\nHost: 127.0.0.1\r\n")
            self.socks[i] = sock
            self.opened += 1
        except OSError:
            self.failed += 1

    def _tick(self) -> None:
        live = [s for s in self.socks if s is not None]
        readable = set(select.select(live, [], [], 0)[0]) if live else set()
        for i, sock in enumerate(self.socks):
            if sock is None:
                self._open(i)
                continue
            if sock in readable:  # an answer (408) or EOF: the server closed it
                sock.close()
                self.socks[i] = None
                self.closed_by_server += 1
                continue
            try:
                sock.send(b"X-Slow: 1\r\n")
            except OSError:
                sock.close()
                self.socks[i] = None
                self.closed_by_server += 1

    def _run(self) -> None:
        while not self.stop.is_set():
            self._tick()
            self.stop.wait(self.interval)
        for sock in self.socks:
            if sock is not None:
                sock.close()

    def open_count(self) -> int:
        return sum(s is not None for s in self.socks)


class IdlePolls:
    """``n`` workers long-polling a run that has no jobs, each from its own loopback address."""

    def __init__(self, url: str, n: int, run_id: str) -> None:
        self.url, self.run_id = url, run_id
        self.answers = self.busy = self.errors = 0
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.threads = [threading.Thread(target=self._poll, args=(i,), daemon=True) for i in range(n)]

    def _poll(self, i: int) -> None:
        source = f"127.0.1.{1 + i % 250}" if i < 250 else f"127.0.2.{1 + i % 250}"
        body = {"worker_id": f"idle-{i}", "wait_s": 30, "run_id": self.run_id}
        while not self.stop.is_set():
            try:
                status, answer = call(self.url, "POST", "/api/v1/jobs/claim", body, source=source, timeout=60)
                retry = (answer or {}).get("retry_after_s") if status == 200 else 1.0
                with self.lock:
                    self.answers += 1
                    self.busy += bool(retry)
                if retry:
                    self.stop.wait(retry)
            except OSError:
                with self.lock:
                    self.errors += 1
                self.stop.wait(1.0)


def server_footprint(pid: int) -> str:
    """Threads and resident memory of a server and its child processes (Linux /proc)."""
    pids, threads, rss_kb = [pid], 0, 0
    try:
        while pids:
            current = pids.pop()
            for line in Path(f"/proc/{current}/status").read_text().splitlines():
                if line.startswith("Threads:"):
                    threads += int(line.split()[1])
                elif line.startswith("VmRSS:"):
                    rss_kb += int(line.split()[1])
            for task in Path(f"/proc/{current}/task").iterdir():
                pids += [int(child) for child in (task / "children").read_text().split()]
    except (OSError, ValueError):
        return "?"
    return f"{threads} threads, {rss_kb / 1024:.0f} MB"


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q / 100 * (len(ordered) - 1))))]


def probe(url: str, busy_run: str, count: int, limit_s: float, timeout: float) -> dict[str, list[float | None]]:
    """Health and claim requests from another client; None for one not answered in time."""
    out: dict[str, list[float | None]] = {"health": [], "claim": []}
    end = time.monotonic() + limit_s
    for i in range(count):
        for kind in ("health", "claim"):
            if time.monotonic() > end:
                return out
            t0 = time.perf_counter()
            try:
                if kind == "health":
                    status, _ = call(url, "GET", "/api/v1/health", timeout=timeout)
                else:
                    status, _ = call(url, "POST", "/api/v1/jobs/claim", {"worker_id": f"probe-{i}", "max_jobs": 1,
                                                                        "wait_s": 0, "run_id": busy_run}, timeout=timeout)  # fmt: skip
                out[kind].append(time.perf_counter() - t0 if status == 200 else None)
            except OSError:
                out[kind].append(None)
        time.sleep(0.1)
    return out


def bench(setup: str, args: argparse.Namespace, folder: str) -> list[str]:
    rows = []
    with running(setup, folder) as (url, proc):
        _, idle = call(url, "POST", "/api/v1/runs", {"problem": PROBLEM, "trials": 1})
        _, busy = call(url, "POST", "/api/v1/runs", {"problem": PROBLEM, "trials": 1})
        call(url, "POST", f"/api/v1/runs/{busy['id']}/evaluations", {"params": [[0.1, 0.2]] * (2 * args.probes + 10)})
        slow = SlowClients(url, args.slow, args.slow_interval)
        polls = IdlePolls(url, args.polls, idle["id"])
        slow.thread.start()
        for t in polls.threads:
            t.start()
        time.sleep(args.settle_s)  # every slow connection open, every poll waiting
        open_before = slow.open_count()
        results = probe(url, busy["id"], args.probes, args.probe_s, args.probe_timeout)
        footprint = server_footprint(proc.pid)
        try:  # the server's own count of the long polls waiting now (the others were told to retry)
            waiting = str(call(url, "GET", "/api/v1/health", timeout=args.probe_timeout)[1]["long_polls_waiting"])
        except (OSError, KeyError, TypeError):
            waiting = "?"
        slow.stop.set()
        polls.stop.set()
        for kind, values in results.items():
            answered = [v for v in values if v is not None]
            counted = [v if v is not None else args.probe_timeout for v in values]
            if not counted:
                continue
            rows.append(
                f"| {setup} | {kind} | {len(answered)}/{len(values)} | {1000 * statistics.median(counted):.0f} ms "
                f"| {1000 * percentile(counted, 99):.0f} ms | {1000 * max(counted):.0f} ms "
                f"| {open_before} open, {slow.opened} opened, {slow.closed_by_server} closed by server "
                f"| {waiting} waiting; {polls.answers} answers ({polls.busy} 'retry later'), {polls.errors} errors "
                f"| {footprint} |"
            )
        slow.thread.join(timeout=10)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--setups", nargs="+", choices=["old", "new"], default=["old", "new"])
    parser.add_argument("--slow", type=int, default=300, help="slow-header connections")
    parser.add_argument("--slow-interval", type=float, default=5.0, help="seconds between their header lines")
    parser.add_argument("--polls", type=int, default=200, help="idle long polls (max 500)")
    parser.add_argument("--settle-s", type=float, default=8.0, help="seconds between opening them and probing")
    parser.add_argument("--probes", type=int, default=100, help="health probes (and as many claims)")
    parser.add_argument("--probe-s", type=float, default=60.0, help="longest probing phase, seconds")
    parser.add_argument("--probe-timeout", type=float, default=5.0, help="a probe not answered by then failed")
    args = parser.parse_args()
    if not 0 < args.polls <= 500:
        parser.error("--polls must be 1-500 (one loopback address each)")
    header = ["| setup | probe | answered | p50 | p99 | max | slow connections | idle long polls | server under load |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    rows = []
    with tempfile.TemporaryDirectory(prefix="modgait-slow-") as folder:
        for setup in args.setups:
            rows += bench(setup, args, folder)
            print(f"{setup}: done", file=sys.stderr, flush=True)
    print("\n".join(header + rows))
    print(f"\n{args.slow} slow-header connections (a line every {args.slow_interval:g} s), {args.polls} idle long polls; "
          f"probes on new connections, {args.probe_timeout:g} s timeout (counted as such)")


if __name__ == "__main__":
    main()

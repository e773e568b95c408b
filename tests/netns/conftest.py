"""A multi-host test bed made of Linux network namespaces.

Topology (one bed per test module, names carry this pytest's pid so runs never collide)::

                        mgn<pid>-sw: bridge br0
          +-----------+-----------+-----------+-----------+
        p-srv       p-lab1      p-lab2      p-lab3       p-tm        (veth, switch side)
          |           |           |           |           |
        eth0        eth0        eth0        eth0        eth0         (veth, host side)
      -srv        -lab1       -lab2       -lab3        -tm
    198.18.0.1  198.18.0.11 198.18.0.12 198.18.0.13  198.18.0.20     /24, no default route

Addresses are from 198.18.0.0/15 (RFC 2544 benchmarking) and exist only inside these
namespaces: there is no route out of them and the root namespace has none into them.

The server (gunicorn, SQLite, a token, a short lease) listens on 198.18.0.1; each lab runs
`modgait worker --procs 1` against that address; the task manager runs in -tm. Every process
runs under `unshare --uts` with its host's name, so worker ids read ``lab1-<pid>-0``.
The test process observes the server over HTTP from inside -srv (it enters that namespace
with setns(2) around each request), so cutting a host's link never blinds the observer.

A link cut is `ip link set eth0 down` inside the host's namespace. Latency and loss come
from faultproxy.py (no netem here), run inside -srv in front of the server.

Everything is torn down at the end, even on failure: process groups killed, namespaces
deleted; namespaces left by an earlier pytest that died are deleted on setup.
"""

from __future__ import annotations

import ctypes
import importlib.util
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

import pytest
import requests

HERE = Path(__file__).resolve().parent
PREFIX = "mgn"
SUBNET = "198.18.0"
SERVER_IP = f"{SUBNET}.1"
HOSTS = {"srv": f"{SUBNET}.1", "lab1": f"{SUBNET}.11", "lab2": f"{SUBNET}.12", "lab3": f"{SUBNET}.13", "tm": f"{SUBNET}.20"}
LABS = ("lab1", "lab2", "lab3")
PORT = 8642  # fresh namespaces: every port is free
PROXY_PORT = 8643
TM_PROXY_PORT = 8644
LEASE_S = 3.0
TOKEN = "netns-test-token-" + "5" * 16
MODGAIT = [sys.executable, "-m", "modgait"]
CLONE_NEWNET = 0x40000000


def _load_fault_harness() -> Any:
    """The fixed-seed run and its checks live in tests/faults/conftest.py (one place); conftest
    modules cannot be imported by name, so load that file as a module of its own."""
    path = HERE.parent / "faults" / "conftest.py"
    spec = importlib.util.spec_from_file_location("modgait_fault_harness", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


harness = _load_fault_harness()
RUN_ARGS: list[str] = harness.RUN_ARGS
Snapshot = harness.Snapshot


# -- namespaces ---------------------------------------------------------------------------


def ip(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30, check=check)


def _why_no_namespaces() -> str | None:
    if sys.platform != "linux":
        return "network namespaces need Linux"
    if os.geteuid() != 0:
        return "network namespaces need root (run as root, as CI does)"
    for tool in ("ip", "unshare"):
        if shutil.which(tool) is None:
            return f"`{tool}` is not installed"
    return None


def _sweep_stale() -> None:
    """Delete namespaces of earlier pytest processes that are gone (killed mid-run)."""
    listing = ip("netns", "list", check=False).stdout
    for name in re.findall(rf"^({PREFIX}(\d+)-\w+)", listing, flags=re.M):
        ns, pid = name[0], int(name[1])
        if pid != os.getpid() and not Path(f"/proc/{pid}").exists():
            ip("netns", "del", ns, check=False)


_libc = ctypes.CDLL(None, use_errno=True)


@contextmanager
def in_netns(name: str) -> Iterator[None]:
    """Run this thread inside namespace `name` for a while (sockets made here stay there)."""
    home = os.open("/proc/thread-self/ns/net", os.O_RDONLY)
    target = os.open(f"/run/netns/{name}", os.O_RDONLY)
    try:
        if _libc.setns(target, CLONE_NEWNET) != 0:
            raise OSError(ctypes.get_errno(), f"setns {name}")
        try:
            yield
        finally:
            if _libc.setns(home, CLONE_NEWNET) != 0:
                raise OSError(ctypes.get_errno(), "setns back home")
    finally:
        os.close(target)
        os.close(home)


class Bed:
    """The namespaces and links of one test module."""

    def __init__(self) -> None:
        self.tag = f"{PREFIX}{os.getpid()}"
        self.ns = {host: f"{self.tag}-{host}" for host in HOSTS}
        self.switch = f"{self.tag}-sw"
        self.made: list[str] = []

    def create(self) -> None:
        for name in [self.switch, *self.ns.values()]:
            ip("netns", "add", name)
            self.made.append(name)
        sw = self.switch
        ip("-n", sw, "link", "add", "br0", "type", "bridge")
        ip("-n", sw, "link", "set", "br0", "up")
        for host, addr in HOSTS.items():
            ns = self.ns[host]
            ip("-n", sw, "link", "add", f"p-{host}", "type", "veth", "peer", "name", "eth0", "netns", ns)
            ip("-n", sw, "link", "set", f"p-{host}", "master", "br0", "up")
            ip("-n", ns, "link", "set", "lo", "up")
            ip("-n", ns, "addr", "add", f"{addr}/24", "dev", "eth0")
            ip("-n", ns, "link", "set", "eth0", "up")

    def destroy(self) -> None:
        for name in reversed(self.made):
            ip("netns", "del", name, check=False)
        self.made.clear()

    def link(self, host: str, up: bool) -> None:
        ip("-n", self.ns[host], "link", "set", "eth0", "up" if up else "down")

    def link_is_up(self, host: str) -> bool:
        out = ip("-n", self.ns[host], "-o", "link", "show", "eth0").stdout
        return "state UP" in out or ",UP" in out.split(">")[0]

    def routes(self, host: str) -> str:
        return ip("-n", self.ns[host], "route", "show").stdout


# -- processes ----------------------------------------------------------------------------


class Proc:
    """One process tree in a host's namespace (its own session), with its log file."""

    def __init__(self, name: str, host: str, argv: Sequence[str], log_path: Path) -> None:
        self.name, self.host, self.log_path = name, host, log_path
        env = {k: v for k, v in os.environ.items() if not k.startswith("MODGAIT_")}
        env.update(PYTHONUNBUFFERED="1", MODGAIT_TOKEN=TOKEN)  # the token never on a command line
        with open(log_path, "ab") as log:
            self.popen = subprocess.Popen(
                list(argv), stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True
            )

    def alive(self) -> bool:
        return self.popen.poll() is None

    def signal(self, sig: int) -> None:
        """The whole group: `ip netns exec`, `unshare` and `sh` all exec, so the group is ours."""
        if self.alive():
            with suppress(ProcessLookupError):
                os.killpg(self.popen.pid, sig)

    def kill(self) -> None:
        self.signal(signal.SIGCONT)
        self.signal(signal.SIGKILL)
        with suppress(subprocess.TimeoutExpired):
            self.popen.wait(timeout=10)

    def output(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""


class Cluster:
    """The server, three labs and a task manager of one test, in the bed's namespaces."""

    # the bed's constants, for the tests (a test module cannot import its conftest)
    HOSTS, LABS, LEASE_S, SERVER_IP, PORT = HOSTS, LABS, LEASE_S, SERVER_IP, PORT
    PROXY_PORT, TM_PROXY_PORT = PROXY_PORT, TM_PROXY_PORT

    def __init__(self, bed: Bed, root: Path, lease_s: float = LEASE_S) -> None:
        self.bed, self.root, self.lease_s = bed, root, lease_s
        self.store_url = f"sqlite:///{root / 'modgait.db'}"
        self.url = f"http://{SERVER_IP}:{PORT}"
        self.procs: list[Proc] = []
        self.server: Proc | None = None
        self.workers: dict[str, Proc] = {}
        self.http = requests.Session()
        self.http.headers["Authorization"] = f"Bearer {TOKEN}"
        self._n = 0

    # -- starting things ------------------------------------------------------------------
    def spawn(self, name: str, host: str, argv: Sequence[str]) -> Proc:
        self._n += 1
        wrapped = ["ip", "netns", "exec", self.bed.ns[host], "unshare", "--uts",
                   "sh", "-c", 'hostname "$0" && exec "$@"', host, *argv]  # fmt: skip
        proc = Proc(name, host, wrapped, self.root / f"{self._n:02d}-{name}.log")
        self.procs.append(proc)
        return proc

    def start_server(self, *extra: str) -> Proc:
        self.server = self.spawn("server", "srv", [
            *MODGAIT, "server", "--host", SERVER_IP, "--port", str(PORT), "--store", self.store_url,
            "--lease-s", str(self.lease_s), "--workers", "1", "--threads", "32", *extra,
        ])  # fmt: skip
        self.wait_until(self.healthy, 60, "server up", proc=self.server)
        return self.server

    def start_workers(self, urls: dict[str, str] | None = None) -> None:
        for lab in LABS:
            url = (urls or {}).get(lab, self.url)
            self.workers[lab] = self.spawn(f"worker-{lab}", lab, [
                # --max-batch 2: the run's ~30 ms trials would otherwise go to whichever
                # labs claim first (a second's worth each), and a lab the test must catch
                # holding a lease could be left without work while a fast machine ends the run
                *MODGAIT, "worker", "--server", url, "--procs", "1", "--batch", "2", "--max-batch", "2",
                "--wait", "2", "--status-every", "5",
            ])  # fmt: skip

    def start_optimise(self, name: str, url: str | None = None) -> Proc:
        return self.spawn("optimise", "tm", [*MODGAIT, "optimise", "--server", url or self.url,
                                             *RUN_ARGS, "--name", name])  # fmt: skip

    def start_resume(self, run_id: str) -> Proc:
        return self.spawn("resume", "tm", [*MODGAIT, "resume", run_id, "--server", self.url, "--no-render"])

    def start_proxy(self, name: str, port: int, *args: str) -> tuple[Proc, Path]:
        events = self.root / f"{name}-events.jsonl"
        proc = self.spawn(name, "srv", [
            sys.executable, str(HERE / "faultproxy.py"), "--listen", f"{SERVER_IP}:{port}",
            "--upstream", f"{SERVER_IP}:{PORT}", "--events", str(events), *args,
        ])  # fmt: skip
        self.wait_until(lambda: events.exists() and "listening" in events.read_text(), 30, f"{name} up", proc=proc)
        return proc, events

    def close(self) -> None:
        for proc in reversed(self.procs):
            proc.kill()
        self.http.close()
        for host in HOSTS:  # the next test starts with every link up
            with suppress(subprocess.SubprocessError):
                self.bed.link(host, up=True)

    # -- observing --------------------------------------------------------------------------
    def get(self, path: str, **params: Any) -> Any:
        with in_netns(self.bed.ns["srv"]):
            resp = self.http.get(f"{self.url}/api/v1{path}", params=params or None, timeout=10)
        resp.raise_for_status()
        return resp.json()

    def try_get(self, path: str, **params: Any) -> Any | None:
        try:
            return self.get(path, **params)
        except (requests.RequestException, ValueError):
            return None

    def healthy(self) -> bool:
        return self.try_get("/health") is not None

    def wait_until(self, predicate: Callable[[], Any], timeout_s: float, what: str, *,
                   proc: Proc | None = None, poll_s: float = 0.05) -> Any:  # fmt: skip
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            value = predicate()
            if value:
                return value
            if proc is not None and not proc.alive():
                raise AssertionError(f"{proc.name} exited ({proc.popen.returncode}) before {what}\n{self.logs()}")
            time.sleep(poll_s)
        raise AssertionError(f"timed out after {timeout_s} s waiting for {what}\n{self.logs()}")

    def run_id(self, name: str, timeout_s: float = 60) -> str:
        def find() -> str | None:
            for run in (self.try_get("/runs", limit=20) or {}).get("runs", []):
                if run["name"] == name:
                    return run["id"]
            return None

        return self.wait_until(find, timeout_s, f"run {name}")

    def counts(self, run_id: str) -> dict[str, int]:
        run = self.try_get(f"/runs/{run_id}")
        return run["counts"] if run else {}

    def running_trials(self, run_id: str) -> list[dict[str, Any]]:
        """Every trial leased right now, with its evaluation id added."""
        page = self.try_get(f"/runs/{run_id}/evaluations", status="running", limit=100) or {"evaluations": []}
        return [
            {**t, "evaluation_id": ev["id"]}
            for ev in page["evaluations"]
            for t in ev["trials"]
            if t["status"] == "running"
        ]

    def trial(self, snap: Any, job_id: str) -> dict[str, Any]:
        for t in snap.trials():
            if t["job_id"] == job_id:
                return t
        raise AssertionError(f"job {job_id} is in no evaluation")

    def snapshot(self, run_id: str) -> Any:
        run = self.get(f"/runs/{run_id}")
        evaluations: list[dict[str, Any]] = []
        cursor = None
        while True:
            params: dict[str, Any] = {"sort": "index", "limit": 10}
            if cursor:
                params["cursor"] = cursor
            page = self.get(f"/runs/{run_id}/evaluations", **params)
            evaluations += page["evaluations"]
            cursor = page["next_cursor"]
            if not cursor:
                return Snapshot(run=run, evaluations=evaluations)

    def finish(self, proc: Proc, timeout_s: float = 150) -> None:
        try:
            code = proc.popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{proc.name} still running after {timeout_s} s\n{self.logs()}") from None
        assert code == 0, f"{proc.name} exited {code}\n{self.logs()}"

    def logs(self, tail: int = 2000) -> str:
        return "\n".join(
            f"--- {p.log_path.name} (rc {p.popen.poll()})\n{p.output()[-tail:]}" for p in self.procs
        )

    # -- faults -----------------------------------------------------------------------------
    def freeze(self, procs: Sequence[Proc]) -> None:
        for proc in procs:
            proc.signal(signal.SIGSTOP)

    def thaw(self, procs: Sequence[Proc]) -> None:
        for proc in procs:
            proc.signal(signal.SIGCONT)

    @staticmethod
    def events(path: Path, kind: str | None = None) -> list[dict[str, Any]]:
        """The faults a proxy made (its JSON-lines file), of one kind or all."""
        if not path.exists():
            return []
        rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        return [r for r in rows if kind is None or r["event"] == kind]


@pytest.fixture(scope="module")
def bed() -> Iterator[Bed]:
    reason = _why_no_namespaces()
    if reason:
        pytest.skip(reason)
    _sweep_stale()
    b = Bed()
    try:
        b.create()
    except subprocess.CalledProcessError as exc:
        b.destroy()
        pytest.skip(f"cannot make network namespaces here: {' '.join(exc.cmd)}: {exc.stderr.strip()}")
    try:
        yield b
    finally:
        b.destroy()


@pytest.fixture()
def cluster(bed: Bed, tmp_path: Path) -> Iterator[Cluster]:
    c = Cluster(bed, tmp_path)
    try:
        yield c
    finally:
        c.close()


@pytest.fixture(scope="module")
def reference(bed: Bed, tmp_path_factory: pytest.TempPathFactory) -> Any:
    """The fixed-seed run undisturbed, in the same namespaces: server, three labs, task manager."""
    c = Cluster(bed, tmp_path_factory.mktemp("netns-reference"))
    try:
        c.start_server()
        c.start_workers()
        tm = c.start_optimise("netns-run")
        c.finish(tm)
        snap = c.snapshot(c.run_id("netns-run"))
        snap.check_complete()
        return snap
    finally:
        c.close()

"""Harness of the fault tests: real `modgait` processes on loopback, and run snapshots.

Every test drives the same small fixed-seed run (RUN_ARGS) while injecting one fault and
compares the stored result with the same run done undisturbed (the session's `reference`):
same evaluations (index, generation, params, trial seeds, trial fitnesses, fitness), same
best, every evaluation stored exactly once with all of its trials done.

Processes are started in their own session (process group), so a "SIGKILL" takes down
the whole process tree at once, as a crash or a power cut would; they are only ever
signalled through the group id of a process this harness started.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import requests
from modgait.server.embedded import free_port

LEASE_S = 2.0  # short leases: a killed worker's trials come back within seconds
TRIALS = 3
RUN_SEED = 11
# A 1-second quadruped gait (CPG, 12 parameters), GA with 8 individuals: 24 evaluations in
# 5 generations (8 + 4 x 4), 72 trials of ~30 ms each.
RUN_ARGS = [
    "--robot", "quadruped", "--controller", "cpg", "--duration", "1",
    "--algorithm", "ga", "-o", "population_size=8", "--budget", "24",
    "--trials", str(TRIALS), "--seed", str(RUN_SEED), "--no-render",
]  # fmt: skip
EVALUATIONS = 24
MODGAIT = [sys.executable, "-m", "modgait"]


class Proc:
    """One child process tree (its own session) with its log file."""

    def __init__(self, name: str, argv: Sequence[str], log_path: Path, env: dict[str, str]) -> None:
        self.name = name
        self.argv = list(argv)
        self.log_path = log_path
        self._log = open(log_path, "ab")  # noqa: SIM115 - closed in wait()/close()
        self.popen = subprocess.Popen(
            self.argv, stdout=self._log, stderr=subprocess.STDOUT, env=env, start_new_session=True
        )

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def signal(self, sig: int) -> None:
        """Signal the whole process group (the pgid is our child's pid: start_new_session)."""
        if self.alive():
            os.killpg(self.popen.pid, sig)

    def kill(self) -> None:
        self.signal(signal.SIGKILL)
        self.wait(10)

    def wait(self, timeout: float) -> int:
        try:
            return self.popen.wait(timeout=timeout)
        finally:
            if self.popen.returncode is not None:
                self._log.close()

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def close(self) -> None:
        if self.alive():
            self.signal(signal.SIGCONT)
            self.signal(signal.SIGKILL)
        try:
            self.popen.wait(timeout=10)
        finally:
            self._log.close()


@dataclass
class Snapshot:
    """A run and all its evaluations (sorted by index), as the API returns them."""

    run: dict[str, Any]
    evaluations: list[dict[str, Any]]

    def canonical(self) -> list[tuple[Any, ...]]:
        """What must be identical between a disturbed and an undisturbed run. Ids, worker
        ids, attempts and times legitimately differ."""
        rows = []
        for ev in self.evaluations:
            trials = tuple(
                (t["trial"], t["seed"], t["status"], t["fitness"])
                for t in sorted(ev["trials"], key=lambda t: t["trial"])
            )
            rows.append((ev["index"], ev["generation"], tuple(ev["params"]), ev["status"], ev["fitness"], trials))
        return rows

    def diff(self, reference: Snapshot, limit: int = 12) -> str:
        """The differing trials, one line each (with the workers that computed them)."""
        lines = []
        ref = {ev["index"]: ev for ev in reference.evaluations}
        for ev in self.evaluations:
            other = ref.get(ev["index"])
            if other is None:
                lines.append(f"evaluation {ev['index']}: not in the reference")
                continue
            if ev["params"] != other["params"]:
                lines.append(f"evaluation {ev['index']} (generation {ev['generation']}): other params")
                continue
            theirs = {t["trial"]: t for t in other["trials"]}
            for t in ev["trials"]:
                o = theirs.get(t["trial"], {})
                if (t["seed"], t["fitness"]) != (o.get("seed"), o.get("fitness")):
                    lines.append(
                        f"evaluation {ev['index']} trial {t['trial']}: seed {t['seed']} fitness {t['fitness']!r} "
                        f"by {t['worker_id']} (attempts {t['attempts']}) vs seed {o.get('seed')} "
                        f"fitness {o.get('fitness')!r} by {o.get('worker_id')}"
                    )
        if len(self.evaluations) != len(reference.evaluations):
            lines.append(f"{len(self.evaluations)} evaluations vs {len(reference.evaluations)}")
        return "\n".join(lines[:limit] + ([f"... {len(lines) - limit} more"] if len(lines) > limit else []))

    def trials(self) -> list[dict[str, Any]]:
        return [t for ev in self.evaluations for t in ev["trials"]]

    def check_complete(self, trials: int = TRIALS, evaluations: int = EVALUATIONS) -> None:
        """Every evaluation stored once, with all of its trials done; the aggregates right."""
        assert self.run["status"] == "finished", self.run
        indexes = [ev["index"] for ev in self.evaluations]
        assert indexes == list(range(evaluations)), f"lost or duplicated evaluations: {indexes}"
        assert len({ev["id"] for ev in self.evaluations}) == evaluations
        for ev in self.evaluations:
            assert ev["status"] == "done", ev
            numbers = sorted(t["trial"] for t in ev["trials"])
            assert numbers == list(range(trials)), f"evaluation {ev['index']} trials {numbers}"
            fitnesses = [t["fitness"] for t in ev["trials"]]
            assert all(t["status"] == "done" for t in ev["trials"]), ev["trials"]
            assert all(isinstance(f, float) and math.isfinite(f) for f in fitnesses)
            assert ev["fitness"] == min(fitnesses)  # the run's aggregate: min of three
        counts = self.run["counts"]
        assert counts == {"pending": 0, "running": 0, "done": evaluations, "failed": 0}, counts
        best = max(self.evaluations, key=lambda ev: ev["fitness"])
        assert self.run["best"]["fitness"] == best["fitness"]
        assert self.run["best"]["params"] == best["params"]

    def assert_same_as(self, reference: Snapshot) -> None:
        self.check_complete()
        mine, theirs = self.canonical(), reference.canonical()
        if mine != theirs:
            raise AssertionError("run differs from the undisturbed reference:\n" + self.diff(reference))
        assert self.run["best"]["params"] == reference.run["best"]["params"]
        assert self.run["best"]["fitness"] == reference.run["best"]["fitness"]


class Cluster:
    """A server, workers and task managers for one test, all on one SQLite file."""

    def __init__(self, root: Path, lease_s: float = LEASE_S) -> None:
        self.root = root
        self.lease_s = lease_s
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.db = root / "modgait.db"
        self.store_url = f"sqlite:///{self.db}"
        self.procs: list[Proc] = []
        self.server: Proc | None = None
        self._counter = 0
        self.http = requests.Session()

    # -- processes --------------------------------------------------------------------
    def _env(self) -> dict[str, str]:
        env = {k: v for k, v in os.environ.items() if not k.startswith("MODGAIT_")}
        env["PYTHONUNBUFFERED"] = "1"
        return env

    def spawn(self, name: str, args: Sequence[str]) -> Proc:
        self._counter += 1
        proc = Proc(name, [*MODGAIT, *args], self.root / f"{self._counter:02d}-{name}.log", self._env())
        self.procs.append(proc)
        return proc

    def attach(self, url: str) -> None:
        """Use a server this harness did not start (e.g. one running in the test process)."""
        self.url = url.rstrip("/")
        self.port = int(self.url.rsplit(":", 1)[1])

    def start_server(self, *, dev: bool = False, timeout_s: float = 30.0, store_url: str | None = None,
                     wait: Callable[[], bool] | None = None) -> Proc:
        args = ["server", "--host", "127.0.0.1", "--port", str(self.port), "--store", store_url or self.store_url,
                "--lease-s", str(self.lease_s)]  # fmt: skip
        args += ["--dev"] if dev else ["--workers", "1", "--threads", "32"]
        self.server = self.spawn("server", args)
        self.wait_until(wait or self.healthy, timeout_s, "server up", proc=self.server)
        return self.server

    def answers(self) -> bool:
        """The server answers HTTP at all (healthy or not)."""
        try:
            self.http.get(f"{self.url}/api/v1/health", timeout=10)
            return True
        except requests.RequestException:
            return False

    def start_worker(self, *, procs: int = 1, batch: int = 2) -> Proc:
        return self.spawn("worker", ["worker", "--server", self.url, "--procs", str(procs),
                                     "--batch", str(batch), "--wait", "2", "--status-every", "5"])  # fmt: skip

    def start_optimise(self, name: str = "fault-run") -> Proc:
        return self.spawn("optimise", ["optimise", "--server", self.url, *RUN_ARGS, "--name", name])

    def start_resume(self, run_id: str) -> Proc:
        return self.spawn("resume", ["resume", run_id, "--server", self.url, "--no-render"])

    def close(self) -> None:
        for proc in self.procs:
            proc.close()
        self.http.close()

    # -- observing --------------------------------------------------------------------
    def healthy(self) -> bool:
        try:
            return self.http.get(f"{self.url}/api/v1/health", timeout=2).status_code == 200
        except requests.RequestException:
            return False

    def get(self, path: str, **params: Any) -> Any:
        resp = self.http.get(f"{self.url}/api/v1{path}", params=params or None, timeout=10)
        resp.raise_for_status()
        return resp.json()

    def try_get(self, path: str, **params: Any) -> Any | None:
        """Like get(), but None while the server is away."""
        try:
            return self.get(path, **params)
        except (requests.RequestException, ValueError):
            return None

    def wait_until(
        self,
        predicate: Callable[[], Any],
        timeout_s: float,
        what: str,
        *,
        proc: Proc | None = None,
        poll_s: float = 0.05,
    ) -> Any:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            value = predicate()
            if value:
                return value
            if proc is not None and not proc.alive():
                raise AssertionError(f"{proc.name} exited ({proc.popen.returncode}) before {what}:\n{proc.output()[-3000:]}")
            time.sleep(poll_s)
        raise AssertionError(f"timed out after {timeout_s} s waiting for {what}\n{self.logs()}")

    def run_named(self, name: str = "fault-run") -> dict[str, Any] | None:
        listing = self.try_get("/runs", limit=10)
        for run in (listing or {}).get("runs", []):
            if run["name"] == name:
                return run
        return None

    def wait_run_id(self, name: str = "fault-run", timeout_s: float = 30.0) -> str:
        return self.wait_until(lambda: (self.run_named(name) or {}).get("id"), timeout_s, f"run {name}")

    def counts(self, run_id: str) -> dict[str, int] | None:
        run = self.try_get(f"/runs/{run_id}")
        return None if run is None else run["counts"]

    def snapshot(self, run_id: str) -> Snapshot:
        run = self.get(f"/runs/{run_id}")
        evaluations: list[dict[str, Any]] = []
        cursor = None
        while True:
            params: dict[str, Any] = {"sort": "index", "limit": 10}  # small pages: paging is part of the check
            if cursor:
                params["cursor"] = cursor
            page = self.get(f"/runs/{run_id}/evaluations", **params)
            evaluations += page["evaluations"]
            cursor = page["next_cursor"]
            if not cursor:
                break
        return Snapshot(run=run, evaluations=evaluations)

    def finish(self, tm: Proc, timeout_s: float = 90.0) -> int:
        """Wait for a task manager to exit 0 and return nothing else than its code."""
        try:
            code = tm.wait(timeout_s)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{tm.name} still running after {timeout_s} s\n{self.logs()}") from None
        assert code == 0, f"{tm.name} exited {code}\n{self.logs()}"
        return code

    def logs(self, tail: int = 1500) -> str:
        parts = []
        for proc in self.procs:
            parts.append(f"--- {proc.log_path.name} (pid {proc.pid}, rc {proc.popen.poll()})\n{proc.output()[-tail:]}")
        return "\n".join(parts)


@pytest.fixture()
def cluster(tmp_path: Path) -> Iterator[Cluster]:
    c = Cluster(tmp_path)
    try:
        yield c
    finally:
        c.close()


@pytest.fixture(scope="session")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Snapshot:
    """The run done without any fault: one server, two workers, one task manager."""
    c = Cluster(tmp_path_factory.mktemp("reference"))
    try:
        c.start_server()
        c.start_worker()
        c.start_worker()
        tm = c.start_optimise()
        c.finish(tm)
        snap = c.snapshot(c.wait_run_id())
        snap.check_complete()
        return snap
    finally:
        c.close()

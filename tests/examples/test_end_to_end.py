"""The example plugins end to end, as a lab would use them: a gunicorn server, a worker and
`modgait optimise` / `modgait resume`, real processes over loopback, every one of them with
the example package on its path (see plugin_site.py). The run uses the example optimiser,
controller and objective together; a task manager killed mid-run is resumed to the same
result as an uninterrupted reference run. A worker without the package never takes their
jobs, and the server (`GET /workers`, `modgait workers`) says why they wait."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from modgait.protocol.client import ApiClient, Retry

from modgait.local_server import server_process

pytestmark = pytest.mark.e2e

MODGAIT = [sys.executable, "-m", "modgait"]
PROBLEM = {
    "kind": "locomotion",
    "robot": {"preset": "quadruped"},
    "controller": {"type": "example-sine"},
    "objective": {"name": "example-distance-minus-energy"},
    "sim": {"duration_s": 1.0},
}
SPEC = ["--problem", json.dumps(PROBLEM), "-a", "example-hill-climber", "-o", "batch_size=4",
        "--budget", "12", "--trials", "1", "--seed", "5", "--no-render"]  # fmt: skip
CREATED = re.compile(r"created run ([A-Za-z0-9_-]+)")


class Children:
    def __init__(self, tmp: Path) -> None:
        self.tmp, self.procs = tmp, []

    def start(self, *args: str, log: str, plugins: bool = True) -> subprocess.Popen[bytes]:
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        if not plugins:  # a host without the example package
            env.pop("PYTHONPATH", None)
        with open(self.tmp / log, "ab") as out:
            proc = subprocess.Popen([*MODGAIT, *args], stdout=out, stderr=subprocess.STDOUT, env=env)
        self.procs.append(proc)
        return proc

    def log(self, name: str) -> str:
        path = self.tmp / name
        return path.read_text(errors="replace") if path.exists() else ""

    def run(self, *args: str, log: str, timeout: float = 180, plugins: bool = True) -> str:
        proc = self.start(*args, log=log, plugins=plugins)
        try:
            code = proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise AssertionError(f"{args[0]} did not end in {timeout}s:\n{self.log(log)}") from None
        assert code == 0, self.log(log)
        return self.log(log)

    def stop(self) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in self.procs:
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)


def wait_for(predicate, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def test_example_plugins_run_and_resume_end_to_end(example_plugins, tmp_path):
    kids = Children(tmp_path)
    url = f"sqlite:///{tmp_path}/modgait.db"
    with server_process(url, lease_s=10, log_path=str(tmp_path / "server.log")) as server:
        try:
            client = ApiClient(server, retry=Retry(attempts=5, base_s=0.1, max_s=1.0))
            # 1: only a worker without the plugins: the run's jobs wait, and the server says why
            kids.start("worker", "--server", server, "--procs", "1", "--wait", "1", log="plain.log", plugins=False)
            tm = kids.start("optimise", "--server", server, *SPEC, log="tm1.log")
            run_id = wait_for(lambda: CREATED.search(kids.log("tm1.log")), 60, "run created").group(1)
            wait_for(lambda: client.get_run(run_id)["counts"]["pending"] == 4, 60, "generation 0 posted")
            waiting = wait_for(lambda: client.workers_overview()["waiting"], 60, "the run listed as waiting")
            assert waiting[0]["run_id"] == run_id
            assert waiting[0]["missing"] == ["controller:example-sine", "objective:example-distance-minus-energy"]
            time.sleep(3.0)  # the plain worker keeps claiming (1 s polls) and gets nothing
            assert client.get_run(run_id)["counts"] == {"pending": 4, "running": 0, "done": 0, "failed": 0}
            shown = kids.run("workers", "--server", server, log="workers-cmd.log", plugins=False)
            assert f"waiting: run {run_id}" in shown and "controller:example-sine" in shown
            tm.kill()  # and the task manager dies
            tm.wait(timeout=10)

            # 2: workers with the plugins; a reference run, and the killed one resumed
            kids.start("worker", "--server", server, "--procs", "2", "--wait", "2", log="workers.log")
            reference = CREATED.search(kids.run("optimise", "--server", server, *SPEC, log="ref.log")).group(1)
            resumed = kids.run("resume", run_id, "--server", server, "--no-render", log="tm2.log")
            assert "stored evaluations reused" in resumed

            runs = [client.get_run(r) for r in (reference, run_id)]
            evs = [list(client.iter_evaluations(r, sort="index")) for r in (reference, run_id)]
            for run, ev in zip(runs, evs, strict=True):
                assert run["status"] == "finished" and run["dimension"] == 12
                assert run["problem"]["controller"]["type"] == "example-sine"
                assert len(ev) == 12 and all(e["status"] == "done" for e in ev)
                assert all(t["metrics"]["objective"] == "example-distance-minus-energy" for e in ev for t in e["trials"])
            assert [e["params"] for e in evs[0]] == [e["params"] for e in evs[1]]
            assert [e["fitness"] for e in evs[0]] == [e["fitness"] for e in evs[1]]
            assert runs[0]["best"]["fitness"] == runs[1]["best"]["fitness"]
            # the plain worker never took one of their jobs
            lab = {w["worker_id"] for w in client.list_workers() if "controller:example-sine" in (w["plugins"] or [])}
            plain = {w["worker_id"] for w in client.list_workers()} - lab
            assert lab and plain
            assert {t["worker_id"] for ev in evs for e in ev for t in e["trials"]} <= lab
            assert client.workers_overview()["waiting"] == []
            # the run records what it ran with
            env = runs[1]["environment"]
            assert env["plugins"]["controller"] == {"name": "example-sine", "package": "modgait-example-plugins", "version": "0.1.0"}
            assert env["plugins"]["optimiser"]["package"] == "modgait-example-plugins"
            assert env["modgait"] and env["pybullet"]
            assert runs[1]["requires"] == ["controller:example-sine", "objective:example-distance-minus-energy"]
            client.close()
        finally:
            kids.stop()

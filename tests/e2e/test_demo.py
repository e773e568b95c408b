"""`modgait demo` on a tiny budget: it finishes, reports, renders, and leaves no process
behind — also when interrupted with Ctrl-C."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.e2e

# Started from a terminal, the demo gets Python's own Ctrl-C handler. A test run started in
# the background (`pytest &` in a script) passes SIGINT on ignored, and Python keeps it so:
# give the demo what a terminal gives.
MODGAIT = [
    sys.executable,
    "-c",
    "import signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
    "from modgait.cli import main; main()",
]


def session_processes(sid: int) -> list[int]:
    """Pids still alive (not zombies) in a session; the demo's workers have a session of
    their own and are checked through the pids in their log instead."""
    alive = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        if fields[0] != "Z" and int(fields[3]) == sid:
            alive.append(int(entry.name))
    return alive


def worker_pids_of(data_dir: Path) -> set[int]:
    log = (data_dir / "workers.log").read_text() if (data_dir / "workers.log").exists() else ""
    return {int(p) for p in re.findall(r"\[(\d+)\] modgait\.worker\.", log)}  # supervisor + worker processes


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().split(") ")[1][0] != "Z"


def start_demo(data_dir: Path, *extra: str) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        [
            *MODGAIT,
            "demo",
            "--data-dir",
            str(data_dir),
            "--procs",
            "2",
            "--trials",
            "1",
            "--duration",
            "0.5",
            *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
        start_new_session=True,
    )


def test_demo_runs_to_the_end_and_stops_everything(tmp_path):
    data = tmp_path / "data"
    proc = start_demo(data, "--budget", "6", "--algorithm", "random")
    out, _ = proc.communicate(timeout=180)
    assert proc.returncode == 0, out
    assert re.search(r"best fitness\s+-?\d", out)
    run_id = re.search(r"run id\s+(\w+)", out).group(1)
    gif = Path(re.search(r"^best gait\s+(\S+)", out, re.M).group(1))
    assert gif.read_bytes()[:3] == b"GIF" and run_id in gif.name
    assert (data / "modgait.db").exists()
    assert "modgait server --store sqlite:///" in out
    pids = worker_pids_of(data)
    assert len(pids) == 3 and not any(alive(p) for p in pids)
    assert session_processes(proc.pid) == []


def marked_processes(mark: str) -> list[int]:
    """Pids still alive (not zombies) whose environment carries this test's mark: the demo
    and everything it started, however early (before the workers log anything)."""
    found = []
    needle = f"MODGAIT_TEST_MARK={mark}".encode()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            environ = (entry / "environ").read_bytes()
        except OSError:
            continue
        if needle in environ.split(b"\0") and alive(int(entry.name)):
            found.append(int(entry.name))
    return found


def importing_the_server(pid: int) -> bool:
    """Whether the demo is importing the server's libraries (pydantic's or SQLite's
    extension module is mapped): its command line is parsed and the demo has begun."""
    try:
        maps = Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False
    return "_pydantic_core" in maps or "_sqlite3" in maps


class Output:
    """The demo's output, read line by line as it comes."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(proc,), daemon=True)
        self._thread.start()

    def _read(self, proc: subprocess.Popen[str]) -> None:
        for line in proc.stdout:
            self.lines.append(line)

    def has(self, prefix: str) -> bool:
        return any(line.startswith(prefix) for line in self.lines)

    def text(self) -> str:
        self._thread.join(timeout=10)
        return "".join(self.lines)


# Moments of a Ctrl-C: while the demo imports the server (its first second), right after the server is up (the workers are being started), right after the
# workers are started (they are still importing; the run is being created), right after the
# run is created, and in the middle of the run with workers simulating.
MOMENTS = ["importing", "server-up", "workers-started", "run-created", "simulating"]


@pytest.mark.parametrize("moment", MOMENTS)
def test_demo_ctrl_c_stops_everything(tmp_path, monkeypatch, moment):
    data = tmp_path / "data"
    mark = f"{os.getpid()}-{moment}"
    monkeypatch.setenv("MODGAIT_TEST_MARK", mark)
    proc = start_demo(data, "--budget", "400", "--algorithm", "random", "--no-render")
    out = Output(proc)
    ready = {
        "importing": lambda: importing_the_server(proc.pid),
        "server-up": lambda: out.has("server "),
        "workers-started": lambda: out.has("workers "),
        "run-created": lambda: out.has("run "),
        "simulating": lambda: len(worker_pids_of(data)) == 3,  # supervisor and both workers
    }[moment]
    deadline = time.monotonic() + 90
    while not ready():
        if time.monotonic() > deadline or proc.poll() is not None:
            proc.kill()
            pytest.fail(f"demo did not reach {moment}:\n{out.text()}")
        time.sleep(0.01)
    if moment == "simulating":
        time.sleep(2.0)  # some generations in
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C in the demo's terminal
    try:
        proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail(f"demo did not stop within 60 s of Ctrl-C:\n{out.text()}")
    text = out.text()
    assert proc.returncode == 130, text
    assert "Aborted" not in text and "Traceback" not in text, text
    if out.has("run "):
        assert "modgait resume" in text
    assert marked_processes(mark) == [], text
    assert session_processes(proc.pid) == []
    if moment == "simulating":
        pids = worker_pids_of(data)
        assert len(pids) == 3 and not any(alive(p) for p in pids)

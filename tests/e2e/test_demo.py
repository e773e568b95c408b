"""`modgait demo` on a tiny budget: it finishes, reports, renders, and leaves no process
behind — also when interrupted with Ctrl-C."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.e2e

MODGAIT = [sys.executable, "-c", "from modgait.cli import main; main()"]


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
    return {int(p) for p in re.findall(r"\[(\d+)\] worker\.", log)}  # supervisor + worker processes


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


def test_demo_ctrl_c_stops_everything(tmp_path):
    data = tmp_path / "data"
    proc = start_demo(data, "--budget", "400", "--algorithm", "random", "--no-render")
    deadline = time.monotonic() + 90
    while not worker_pids_of(data):  # workers are up and simulating
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail("demo did not get going")
        time.sleep(0.2)
    time.sleep(2.0)  # some generations in
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C in the demo's terminal
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130, out
    assert "modgait resume" in out
    pids = worker_pids_of(data)
    assert len(pids) == 3 and not any(alive(p) for p in pids)
    assert session_processes(proc.pid) == []

"""``modgait worker`` as a child process on this machine, for what runs a whole optimisation
here: ``modgait demo`` and ``modgait.notebook.optimise``.

Workers are processes, never threads: pybullet is not thread-safe. The child runs in a
session of its own, so a Ctrl-C in the caller's terminal (or a notebook's interrupt) reaches
only the caller, which then stops the workers itself (warm first); ``--idle-exit`` ends them
even if the caller were killed outright.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

MODGAIT = [sys.executable, "-c", "from modgait.cli import main; main()"]


def start_workers(url: str, procs: int, log_path: Path, *, idle_exit_s: int = 120) -> subprocess.Popen[bytes]:
    """``modgait worker --server URL --procs N``, its output appended to `log_path`."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.pop("MODGAIT_TOKEN", None)
    args = [*MODGAIT, "worker", "--server", url, "--procs", str(procs), "--wait", "2",
            "--idle-exit", str(idle_exit_s), "--status-every", "30"]  # fmt: skip
    with open(log_path, "ab") as log:
        return subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)


def stop_workers(proc: subprocess.Popen[Any]) -> None:
    """Stop the workers: warm (they finish their claimed trials), then cold, then SIGKILL."""
    if proc.poll() is not None:
        return
    proc.send_signal(signal.SIGTERM)  # warm: finish the claimed trials
    try:
        proc.wait(timeout=15)
        return
    except subprocess.TimeoutExpired:
        pass
    proc.send_signal(signal.SIGTERM)  # cold
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=5)

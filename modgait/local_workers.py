"""``modgait worker`` as a child process on this machine, for what runs a whole optimisation
here: ``modgait demo``, ``modgait.notebook.optimise``, and the benchmarks and tests that
need real worker processes.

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


def worker_args(url: str, procs: int, *, batch: int | None = None, wait_s: float = 2,
                idle_exit_s: float | None = 120, status_every_s: float = 30, quiet: bool = False) -> list[str]:
    """The ``modgait worker`` command line of `start_workers` (its options are the same)."""
    args = [*MODGAIT, "worker", "--server", url, "--procs", str(procs), "--wait", f"{wait_s:g}",
            "--status-every", f"{status_every_s:g}"]  # fmt: skip
    if batch is not None:
        args += ["--batch", str(batch)]
    if idle_exit_s is not None:
        args += ["--idle-exit", f"{idle_exit_s:g}"]
    if quiet:
        args.append("-q")
    return args


def start_workers(url: str, procs: int, log_path: Path | None = None, *, batch: int | None = None,
                  wait_s: float = 2, idle_exit_s: float | None = 120, status_every_s: float = 30,
                  quiet: bool = False) -> subprocess.Popen[bytes]:
    """``modgait worker --server URL --procs N``, its output appended to `log_path` (or, without
    one, on this process's stdout and stderr).

    `batch` is the fewest jobs a process claims at once (None: the worker's default; 1 spreads
    a small generation over every process, as a benchmark of utilisation wants); `wait_s` the
    claim's long-poll; `idle_exit_s` None never exits while idle (the caller stops them).
    """
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.pop("MODGAIT_TOKEN", None)
    args = worker_args(url, procs, batch=batch, wait_s=wait_s, idle_exit_s=idle_exit_s,
                       status_every_s=status_every_s, quiet=quiet)
    if log_path is None:
        return subprocess.Popen(args, env=env, start_new_session=True)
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

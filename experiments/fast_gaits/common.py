"""What every command of the fast-gait study shares: the problem it builds, the local
process pool it simulates in, and the JSON-lines file of records it appends to."""

from __future__ import annotations

import argparse
import fcntl
import json
import os
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from modgait.protocol.aggregates import HELD_OUT_EVALUATIONS

from modgait.offline import TrialPool, trial_fitnesses

ROOT = Path(__file__).resolve().parents[2]  # the repository
OUT = ROOT / "experiments" / "fast-gait-exploration.jsonl"
TRIALS = 3
HELD_OUT_EVALS = HELD_OUT_EVALUATIONS  # the product's held-out evaluations per vector
BEST_SO_FAR_AT = (48, 100, 200, 360, 720, 1000, 1500, 2000, 3000)  # a run record's best_so_far checkpoints


def quadruped_problem(controller: dict[str, Any], robot: str = "quadruped",
                      duration_s: float = 20.0) -> dict[str, Any]:
    return {"kind": "locomotion", "robot": {"preset": robot}, "controller": controller,
            "sim": {"duration_s": duration_s}}


class Compute(TrialPool):
    """The product's local trial pool (``modgait.offline.TrialPool``) holding an optional
    flock in bounded chunks, so a study shares the machine with other users of the lock."""

    def __init__(self, procs: int, lock: str | None, chunk_s: float) -> None:
        super().__init__(procs)
        self.lock_path, self.chunk_s = lock, chunk_s
        self._fd: int | None = None
        self._since = 0.0

    def _hold(self) -> None:
        if self.lock_path is None:
            return
        if self._fd is not None and time.monotonic() - self._since > self.chunk_s:
            self.release()
            time.sleep(2.0)  # let a waiting user of the lock in
        if self._fd is None:
            self._fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o666)
            fcntl.flock(self._fd, fcntl.LOCK_EX)
            self._since = time.monotonic()

    def release(self) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def imap(self, tasks: Sequence[Any], task: Callable[[Any], Any] = trial_fitnesses) -> Iterator[Any]:
        """``task`` (a picklable function, ``trial_fitnesses`` unless told) of each task, in the
        pool, holding the lock."""
        self._hold()
        return super().imap(tasks, task)

    def close(self) -> None:
        self.release()
        super().close()


@contextmanager
def compute(args: argparse.Namespace) -> Iterator[Compute]:
    c = Compute(args.procs, args.lock, args.chunk_s)
    try:
        yield c
    finally:
        c.close()


def append(path: Path, record: dict[str, Any]) -> None:
    """Add `record` to the JSON-lines file, with the CPU and BLAS kernel it was computed on:
    Fourier and LSM trials and every optimiser's asks depend on the kernel
    (docs/optimisers.md, "On another CPU")."""
    from modgait.experiment.audit import platform_identity

    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as fh:
        fh.write(json.dumps({**record, "platform": platform_identity()}, sort_keys=True) + "\n")


def read(path: Path) -> list[dict[str, Any]]:
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()] if path.exists() else []

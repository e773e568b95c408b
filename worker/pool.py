"""Start N worker processes (default: one per core) and supervise them.

The children ignore SIGINT: a Ctrl-C in the terminal reaches the whole process group, and
it is the supervisor that turns each SIGINT/SIGTERM it gets into one SIGTERM per child, so
that the first Ctrl-C is a warm shutdown everywhere and the second a cold one. A SIGTERM
sent to the whole group (Slurm's scancel, systemd) reaches a child both directly and through
the supervisor; the children count the supervisor's forwards so that it stays one request
(Shutdown.stop_requests). Children also stop when their supervisor disappears (e.g. killed
with SIGKILL).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import re
import signal
import socket
from dataclasses import dataclass
from multiprocessing.sharedctypes import Synchronized
from types import FrameType

from modgait.protocol.client import ApiClient
from modgait.worker.loop import FatalWorkerError, Worker, WorkerConfig, WorkerStats
from modgait.worker.shutdown import ColdShutdown, Shutdown

log = logging.getLogger(__name__)

_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}

LOG_FORMAT = "%(asctime)s %(levelname)s %(processName)s[%(process)d] %(name)s: %(message)s"


def make_worker_id(slot: int, pid: int | None = None, host: str | None = None) -> str:
    """``host-pid-slot``: which machine, which `modgait worker` command, which process."""
    host = (
        re.sub(r"[^A-Za-z0-9-]", "-", (host or socket.gethostname()).split(".")[0])[:64] or "host"
    )
    return f"{host}-{pid if pid is not None else os.getpid()}-{slot}"


@dataclass(frozen=True)
class PoolConfig:
    server: str | None
    token: str | None
    procs: int = 0  # 0: one per core
    worker: WorkerConfig = WorkerConfig()
    log_level: int = logging.INFO


def default_procs() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def run_workers(config: PoolConfig) -> int:
    """Run the workers until they stop; returns a process exit code (0 = clean)."""
    # Kept whole (over 60 lines): the order of blocking the stop signals, installing the forwarder,
    # starting the children and unblocking is the correctness of a stop during start-up; one scope shows it.
    procs = config.procs or default_procs()
    supervisor = os.getpid()
    if procs == 1:
        return _run_one(config, 0, supervisor, in_child=False)
    ctx = multiprocessing.get_context("spawn")  # fresh interpreters: no pybullet state forked
    # stop signals passed on so far, read by the children (Shutdown.stop_requests)
    forwarded = ctx.Value("i", 0)
    children = [
        ctx.Process(
            target=_child_main,
            args=(config, slot, supervisor, forwarded),
            name=f"worker-{slot}",
            daemon=False,
        )
        for slot in range(procs)
    ]
    signals = 0

    def forward(signum: int, frame: FrameType | None) -> None:
        nonlocal signals
        signals += 1
        what = "warm" if signals == 1 else "cold"
        log.info(
            "%s shutdown of %d worker process(es) (%s)", what, procs, signal.Signals(signum).name
        )
        with forwarded.get_lock():
            forwarded.value += 1  # before the signal, so that a child never sees it uncounted
        for child in children:
            if child.pid is not None and child.is_alive():
                os.kill(child.pid, signal.SIGTERM)

    # A stop signal that comes while the children are being started must reach every one
    # of them, not only those started before it: it is held back (blocked) until all have
    # started. The children inherit the blocked mask and unblock once their handlers are
    # in place (_run_one), so a signal aimed at a child meanwhile waits for its handler.
    # (ctx.Value above has already started multiprocessing's resource tracker, whose start
    # would otherwise unblock the signals in this process in the middle of this.)
    signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
    previous = {s: signal.signal(s, forward) for s in _STOP_SIGNALS}
    try:
        try:
            for child in children:
                child.start()
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)
        log.info(
            "started %d worker process(es) %s against %s",
            procs,
            ", ".join(make_worker_id(c, supervisor) for c in range(procs)),
            config.server,
        )
        while any(child.is_alive() for child in children):
            for child in children:
                child.join(timeout=0.5)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    codes = [child.exitcode or 0 for child in children]
    return max(codes, key=abs) if any(codes) else 0


def _child_main(config: PoolConfig, slot: int, supervisor: int, forwarded: Synchronized[int]) -> None:
    logging.basicConfig(level=config.log_level, format=LOG_FORMAT)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the supervisor forwards Ctrl-C as SIGTERM
    raise SystemExit(_run_one(config, slot, supervisor, in_child=True, forwarded=forwarded))


def _run_one(
    config: PoolConfig,
    slot: int,
    supervisor: int,
    *,
    in_child: bool,
    forwarded: Synchronized[int] | None = None,
) -> int:
    shutdown = Shutdown(forwarded=(lambda: forwarded.value) if forwarded is not None else None)
    shutdown.install((signal.SIGTERM,) if in_child else (signal.SIGTERM, signal.SIGINT))
    if in_child:
        # A child starts with the stop signals blocked, as its supervisor had them while
        # starting the children (the mask is inherited across exec); a signal held back
        # meanwhile is delivered here, to the handler just installed.
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)

    def orphaned() -> str | None:
        return "supervisor gone" if in_child and os.getppid() != supervisor else None

    def make_client() -> ApiClient:
        return ApiClient(config.server, config.token)

    worker_id = make_worker_id(slot, supervisor)
    try:
        worker = Worker(
            make_client, worker_id, config.worker, shutdown=shutdown, should_stop=orphaned
        )
        stats: WorkerStats = worker.work()
    except FatalWorkerError as err:
        log.error("worker %s: %s", worker_id, err)
        return 2
    except ColdShutdown:
        return 0
    return 0 if stats.unsent == 0 else 1

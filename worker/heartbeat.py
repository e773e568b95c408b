"""Background thread that keeps the leases of the jobs a worker holds alive.

The worker's main thread is busy inside the simulation, so leases are extended from here,
with a client of its own (sessions are not thread-safe). A 409 answer means the lease was
lost (it expired and went to another worker, or the job is already done); the job is then
marked lost, which the worker logs. Its result is still posted: the server accepts it or
answers "not accepted" idempotently, so nothing breaks.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

from modgait.protocol.client import ApiClient, ApiError, ServerUnavailable

log = logging.getLogger(__name__)

DEFAULT_INTERVAL_S = 10.0
MIN_INTERVAL_S = 0.2
MAX_INTERVAL_S = 15.0


def heartbeat_interval(lease_expires_at: str | None, now: datetime | None = None) -> float:
    """A third of the lease still left, within [0.2 s, 15 s].

    The lease end is server time; when it looks implausible from here (clock skew between
    machines), fall back to the default interval.
    """
    if not lease_expires_at:
        return DEFAULT_INTERVAL_S
    try:
        expires = datetime.fromisoformat(lease_expires_at)
    except ValueError:
        return DEFAULT_INTERVAL_S
    if expires.tzinfo is None:
        expires = expires.replace(tzinfo=UTC)
    left = (expires - (now or datetime.now(UTC))).total_seconds()
    if not 0 < left < 3600:
        return DEFAULT_INTERVAL_S
    return max(MIN_INTERVAL_S, min(MAX_INTERVAL_S, left / 3))


@dataclass
class _Held:
    job: dict[str, Any]
    interval_s: float
    due: float
    lost: bool = False
    beats: int = field(default=0)


class Heartbeater(threading.Thread):
    def __init__(self, make_client: Callable[[], ApiClient], worker_id: str) -> None:
        super().__init__(name=f"heartbeat-{worker_id}", daemon=True)
        self._make_client = make_client
        self.worker_id = worker_id
        self._held: dict[str, _Held] = {}
        self._lock = threading.Lock()
        self._halt = threading.Event()
        self._wake = threading.Event()

    def hold(self, job: dict[str, Any]) -> None:
        interval = heartbeat_interval(job.get("lease_expires_at"))
        with self._lock:
            self._held[job["job_id"]] = _Held(job, interval, time.monotonic() + interval)
        self._wake.set()

    def release(self, job_id: str) -> bool:
        """Stop heartbeating a job; returns True if its lease had been lost meanwhile."""
        with self._lock:
            held = self._held.pop(job_id, None)
        return bool(held and held.lost)

    def stop(self) -> None:
        self._halt.set()
        self._wake.set()
        if self.is_alive():
            self.join(timeout=2)  # a daemon thread: never hold the exit up for long

    def run(self) -> None:
        client = self._make_client()
        try:
            while not self._halt.is_set():
                self._beat_due(client)
                self._wake.wait(timeout=self._next_wait())
                self._wake.clear()
        finally:
            client.close()

    def _next_wait(self) -> float:
        with self._lock:
            dues = [h.due for h in self._held.values() if not h.lost]
        if not dues:
            return 1.0
        return max(0.05, min(dues) - time.monotonic())

    def _beat_due(self, client: ApiClient) -> None:
        now = time.monotonic()
        with self._lock:
            due = [(jid, h) for jid, h in self._held.items() if not h.lost and h.due <= now]
        for job_id, held in due:
            if self._halt.is_set():
                return
            try:
                answer = client.heartbeat(job_id, self.worker_id, held.job["lease_token"])
            except ServerUnavailable as err:
                # Retry soon: the lease is still running on the server's side.
                held.due = time.monotonic() + min(held.interval_s, 1.0)
                log.debug("heartbeat of job %s failed, server away: %s", job_id, err.message)
                continue
            except ApiError as err:
                if err.status in (404, 409):
                    held.lost = True
                    log.warning(
                        "lease of job %s (evaluation %s trial %s) lost: %s",
                        job_id,
                        held.job.get("evaluation_id"),
                        held.job.get("trial"),
                        err.message,
                    )
                else:
                    held.due = time.monotonic() + held.interval_s
                    log.warning("heartbeat of job %s refused: %s", job_id, err)
                continue
            held.beats += 1
            held.interval_s = heartbeat_interval(answer.get("lease_expires_at"))
            held.due = time.monotonic() + held.interval_s
            log.debug("heartbeat job %s, lease until %s", job_id, answer.get("lease_expires_at"))

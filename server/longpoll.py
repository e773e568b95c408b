"""Long polls without busy loops.

A waiting request sleeps on an in-process condition that the views notify when something
it may wait for happens (new jobs, finished trials). Other server processes sharing the
store cannot notify it, so it also re-checks the store on a bounded backoff
(``min_poll_s`` doubling to ``max_poll_s``): a few queries per waiter per second at most.

Each waiter holds a server thread, so waiters are limited by ``LongPollSlots``: beyond the
limit a long poll answers at once (the client is told to retry later), which keeps threads
free for ordinary requests however many workers poll.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TypeVar

T = TypeVar("T")


class Notifier:
    """A condition with a version counter, so a notification between a check and the
    wait is never missed."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._version = 0
        self._closed = False

    def notify(self) -> None:
        with self._cond:
            self._version += 1
            self._cond.notify_all()

    def close(self) -> None:
        """The server is stopping: every waiter checks once more and answers now, and
        later waits do not wait (so in-flight requests end and can be joined)."""
        with self._cond:
            self._closed = True
            self._version += 1
            self._cond.notify_all()

    def wait_for(
        self,
        check: Callable[[], T | None],
        timeout: float,
        *,
        min_poll_s: float = 0.05,
        max_poll_s: float = 1.0,
    ) -> T | None:
        """Call ``check`` until it returns something other than None, or ``timeout``
        seconds pass (then None). Re-checks when notified, and on the backoff."""
        deadline = time.monotonic() + timeout
        poll = min_poll_s
        while True:
            with self._cond:
                seen = self._version
            result = check()
            if result is not None:
                return result
            remaining = deadline - time.monotonic()
            if remaining <= 0 or self._closed:
                return None
            with self._cond:
                if self._version == seen:
                    self._cond.wait(min(poll, remaining))
                    poll = min(poll * 2, max_poll_s)


class LongPollSlots:
    """At most ``limit`` requests may wait at once (None: no limit)."""

    def __init__(self, limit: int | None) -> None:
        self.limit = limit
        self._sem = threading.BoundedSemaphore(limit) if limit else None
        self._lock = threading.Lock()
        self.waiting = 0

    @contextmanager
    def slot(self) -> Iterator[bool]:
        """Yields True with a slot held, or False when all are taken."""
        if self._sem is not None and not self._sem.acquire(blocking=False):
            yield False
            return
        with self._lock:
            self.waiting += 1
        try:
            yield True
        finally:
            with self._lock:
                self.waiting -= 1
            if self._sem is not None:
                self._sem.release()

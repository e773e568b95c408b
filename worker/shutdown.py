"""Signal handling for a worker process, as in rq: the first SIGTERM/SIGINT asks for a
warm shutdown (finish the jobs already claimed, post their results, exit); the second one
is a cold shutdown (abandon them at once; their leases expire and other workers take them).

Unlike rq's blocking pop on Redis, an HTTP long poll cannot be withdrawn: the server would
still hand jobs to a claim whose worker stopped listening, and they would sit leased to
nobody until the lease expires. So a warm shutdown never interrupts a claim in flight; it
waits for its answer (at most the claim's wait) and finishes whatever that answer brought.
"""

from __future__ import annotations

import logging
import signal
import threading
from collections.abc import Callable
from types import FrameType

log = logging.getLogger(__name__)


class ColdShutdown(BaseException):
    """Raised inside the worker's main thread to abandon what it is doing right now.

    A BaseException, so that the `except Exception` around a trial (which turns a
    failing simulation into an error result) cannot swallow it.
    """


class Shutdown:
    """Shared stop state of one worker process.

    `requested` is set by the first signal (or by `request()`); pauses of the worker wait
    on it, so they end at once. `claiming` is set while a claim is in flight, only to tell
    the user why the worker does not stop immediately.
    """

    def __init__(self, forwarded: Callable[[], int] | None = None) -> None:
        """`forwarded`, in a child of `modgait worker --procs N`: how many stop signals its
        supervisor has passed on to the children so far (see `stop_requests`)."""
        self.requested = threading.Event()
        self.signals = 0
        self.claiming = False
        self._forwarded = forwarded

    def stop_requests(self) -> int:
        """How many times this process was asked to stop.

        A signal sent to the whole process group at once (Slurm's `scancel`, systemd's
        stop, `kill -- -PGID`) reaches a child twice: directly, and passed on by the
        supervisor that got it too. Counting signals would make that one request a cold
        shutdown. So a child counts the supervisor's forwards and the signals that came on
        top of them, whichever is more: one group-wide signal is one request, two are two,
        and two sent to the child alone are two as well."""
        forwarded = self._forwarded() if self._forwarded is not None else 0
        return max(forwarded, self.signals - forwarded)

    def request(self, reason: str = "requested") -> None:
        if not self.requested.is_set():
            log.info("warm shutdown (%s): finishing the claimed jobs, then exiting", reason)
        self.requested.set()

    def install(self, signums: tuple[int, ...] = (signal.SIGTERM, signal.SIGINT)) -> None:
        """Install the handlers; must run in the main thread."""
        for signum in signums:
            signal.signal(signum, self._handle)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.signals += 1
        name = signal.Signals(signum).name
        if self.stop_requests() <= 1:
            self.request(name)
            if self.claiming:
                log.info(
                    "waiting for the claim in flight to answer (send %s again to quit now)", name
                )
        else:
            log.warning("cold shutdown (second %s): abandoning the claimed jobs", name)
            self.requested.set()
            raise ColdShutdown(name)

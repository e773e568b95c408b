"""Signal handling for a worker process, as in rq: the first SIGTERM/SIGINT asks for a
warm shutdown (finish the current job, post its result, exit); the second one is a cold
shutdown (abandon the current job at once; its lease expires and another worker takes it).
"""

from __future__ import annotations

import logging
import signal
import threading
from types import FrameType

log = logging.getLogger(__name__)


class ColdShutdown(BaseException):
    """Raised inside the worker's main thread to abandon what it is doing right now.

    A BaseException, so that the `except Exception` around a trial (which turns a
    failing simulation into an error result) cannot swallow it.
    """


class Shutdown:
    """Shared stop state of one worker process.

    `requested` is set by the first signal (or by `request()`); while the worker is `idle`
    (waiting for work or backing off) the first signal already interrupts it, because there
    is nothing to finish.
    """

    def __init__(self) -> None:
        self.requested = threading.Event()
        self.signals = 0
        self.idle = False

    def request(self, reason: str = "requested") -> None:
        if not self.requested.is_set():
            log.info("warm shutdown (%s): finishing the current job, then exiting", reason)
        self.requested.set()

    def install(self, signums: tuple[int, ...] = (signal.SIGTERM, signal.SIGINT)) -> None:
        """Install the handlers; must run in the main thread."""
        for signum in signums:
            signal.signal(signum, self._handle)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.signals += 1
        name = signal.Signals(signum).name
        if self.signals == 1:
            self.request(name)
            if self.idle:
                raise ColdShutdown(name)
        else:
            log.warning("cold shutdown (second %s): abandoning the current job", name)
            self.requested.set()
            raise ColdShutdown(name)

"""Who writes next, and the writes one writer runs for the others (flat combining).

SQLite has one write lock. Handing it from thread to thread is not free under load: the
thread woken to take it must first get the GIL, which the other request threads of the
process (parsing JSON, routing) hold in turns, so each hand-over cost ~1 ms, up to several,
on a busy 2-core server: as much as the write itself. When many writes wait at once (64
workers answering a new generation), the waits added up to 100-200 ms.

Here writes wait in one FIFO queue, and the thread holding the write role runs the
operations queued behind its own, in the same transaction (``Database.run_group``: one
savepoint each, so one failing operation does not undo the others), before handing the
role on; their threads only pick up their answers. An operation is answered only after
its transaction has committed. A write that cannot be run by another thread (a ``with
db.write()`` block) takes the role itself in its turn.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from typing import Any

# ops run for others per pass, and passes, before the role is handed on: bounds how long a
# thread works for others before it answers its own request (about 1 ms per op)
MAX_GROUP = 64
MAX_PASSES = 4


class Slot:
    """One write waiting for its turn: ``op`` (None for a write block, which its own thread
    runs) and, once done, its ``result`` or ``error``."""

    __slots__ = ("op", "done", "result", "error", "lead", "started", "finished")

    def __init__(self, op: Callable[[Any], Any] | None) -> None:
        self.op = op
        self.done = threading.Event()  # set when finished by another thread, or handed the role
        self.result: Any = None
        self.error: BaseException | None = None
        self.lead = False  # handed the write role (rather than finished by someone else)
        self.started = self.finished = 0.0  # perf_counter() around the op (Server-Timing)

    def outcome(self) -> Any:
        if self.error is not None:
            raise self.error
        return self.result


class WriteQueue:
    """The write role of one process: held by one thread at a time, passed on in FIFO order."""

    def __init__(self) -> None:
        self._mutex = threading.Lock()
        self._queue: deque[Slot] = deque()
        self._busy = False  # some thread holds the role

    def wait_turn(self, slot: Slot, timeout: float) -> bool:
        """Queue ``slot``; True when this thread now holds the write role, False when another
        thread ran the slot's op (its outcome is in the slot).

        Raises ``TimeoutError`` when the slot did not start within ``timeout`` (it is then
        withdrawn); once started it is always waited for."""
        with self._mutex:
            if not self._busy:
                self._busy = True
                return True
            self._queue.append(slot)
        if not slot.done.wait(timeout):
            with self._mutex:
                if slot in self._queue:
                    self._queue.remove(slot)
                    raise TimeoutError("write lock not obtained in time")
            slot.done.wait()  # taken by a writer just now: it finishes (or hands us the role)
        return slot.lead

    def take_ops(self) -> list[Slot]:
        """The ops queued next (up to the first write block, which must run in its own
        thread), for the role holder to run."""
        with self._mutex:
            group: list[Slot] = []
            while self._queue and self._queue[0].op is not None and len(group) < MAX_GROUP:
                group.append(self._queue.popleft())
            return group

    def hand_on(self) -> None:
        """Give up the role: to the oldest waiter if any (it was not run: a write block, or
        an op left over after ``MAX_PASSES``), else free it."""
        with self._mutex:
            if self._queue:
                nxt = self._queue.popleft()
                nxt.lead = True
                nxt.done.set()  # the role passes directly: _busy stays True
            else:
                self._busy = False

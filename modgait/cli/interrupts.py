"""Ctrl-C that is never lost.

Python drops an exception raised while it runs a ``__del__`` or a weakref callback (it
only prints "Exception ignored"), and importing runs such callbacks: importlib's module
locks are released through one. A SIGINT whose handler runs there would vanish, and a
command that was interrupted while it started would go on as if nothing had happened.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType


@contextmanager
def interrupts_kept() -> Iterator[None]:
    """Run the block with a SIGINT handler that notes the interrupt before raising it, and
    raise it again at the block's end if Python dropped it on the way.

    Only where Python's own Ctrl-C handler is in place (in the main thread): a command
    that ignores SIGINT, or handles it itself, keeps its handling."""
    if (
        threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    ):
        yield
        return
    noted = False

    def note_and_raise(signum: int, frame: FrameType | None) -> None:
        nonlocal noted
        noted = True
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, note_and_raise)
    try:
        yield
    finally:
        if signal.getsignal(signal.SIGINT) is note_and_raise:  # the block set none of its own
            signal.signal(signal.SIGINT, signal.default_int_handler)
    if noted:  # reached only if the block ended without the KeyboardInterrupt
        raise KeyboardInterrupt

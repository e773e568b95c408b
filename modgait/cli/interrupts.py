"""Ctrl-C that is never lost.

Python drops an exception raised while it runs a ``__del__`` or a weakref callback: it hands
it to ``sys.unraisablehook``, which prints "Exception ignored" and a traceback, and goes on.
Importing runs such callbacks (importlib's module locks are released through one), so a
SIGINT whose handler runs there would vanish, and a command interrupted while it starts
would go on as if nothing had happened.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any


@contextmanager
def dropped_interrupts_noted(note: Callable[[], None]) -> Iterator[None]:
    """While the block runs, a KeyboardInterrupt that Python drops calls `note` instead of
    being printed with a traceback; every other dropped exception is reported as before."""
    previous = sys.unraisablehook

    def hook(unraisable: Any) -> None:
        if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
            note()
        else:
            previous(unraisable)

    sys.unraisablehook = hook
    try:
        yield
    finally:
        if sys.unraisablehook is hook:  # the block set none of its own
            sys.unraisablehook = previous


@contextmanager
def interrupts_kept() -> Iterator[None]:
    """Raise a Ctrl-C that Python dropped inside the block at the block's end, or in place
    of another exception the block ends with (a dropped interrupt can make a library fail
    some other way, e.g. an import fall back and then miss its module).

    Only in the main thread, the one Python delivers Ctrl-C to."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    dropped = False

    def note() -> None:
        nonlocal dropped
        dropped = True

    try:
        with dropped_interrupts_noted(note):
            yield
    except KeyboardInterrupt:
        raise
    except BaseException as exc:
        if dropped:
            raise KeyboardInterrupt from exc
        raise
    if dropped:
        raise KeyboardInterrupt

"""Progress of a video being filmed (``replay --out``, ``render``): simulating and drawing
every frame of a 20 s trial takes a minute or more, so the terminal says how far it is.

On a terminal one line is rewritten in place (at most every 0.2 s); otherwise (a log file,
CI) a line is written at every 25 % so the log stays short.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO


class FilmProgress:
    """``progress(t, duration_s)`` for sim.render_gif / render_mp4; ``done()`` ends the line."""

    def __init__(
        self, label: str, stream: TextIO | None = None, *, live: bool | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        self.live = self.stream.isatty() if live is None else live
        self._clock = clock
        self._started = clock()
        self._last = 0.0
        self._quarter = 0  # quarters reported (not live)
        self._dirty = False

    def __call__(self, t: float, duration_s: float) -> None:
        share = min(1.0, max(0.0, t / duration_s)) if duration_s > 0 else 1.0
        now = self._clock()
        elapsed = now - self._started
        text = f"{self.label}: {t:.1f} of {duration_s:g} s simulated ({share:.0%}) [{elapsed:.0f}s]"
        if self.live:
            if now - self._last < 0.2 and share < 1.0:
                return
            self._last = now
            self.stream.write(f"\r{text}")
            self._dirty = True
        else:
            quarter = int(share * 4)
            if quarter <= self._quarter:
                return
            self._quarter = quarter
            self.stream.write(f"{text}\n")
        self.stream.flush()

    def done(self) -> None:
        if self._dirty:
            self.stream.write("\n")
            self.stream.flush()
            self._dirty = False

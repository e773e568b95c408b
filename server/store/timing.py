"""Where a request's time went on the server: per-thread sums that the store adds to
(``lockwait``: waiting for the write lock; ``lock``: the request's own writes while holding
it; ``commit``: from the end of its writes until it is answered) and the app reports, with the request's whole time (``app``), in a ``Server-Timing``
header (the W3C format: ``name;dur=milliseconds``)."""

from __future__ import annotations

import threading
import time

_local = threading.local()


def begin() -> None:
    """Start timing the calling thread's request."""
    _local.sums = {}
    _local.t0 = time.perf_counter()


def add(name: str, seconds: float) -> None:
    """Add to a sum of the calling thread's request (nothing outside a request)."""
    sums = getattr(_local, "sums", None)
    if sums is not None:
        sums[name] = sums.get(name, 0.0) + seconds


def header() -> str | None:
    """The ``Server-Timing`` value of the request that ``begin`` started, which ends."""
    sums = getattr(_local, "sums", None)
    if sums is None:
        return None
    _local.sums = None
    parts = [f"{name};dur={1000 * s:.2f}" for name, s in sums.items()]
    return ", ".join([*parts, f"app;dur={1000 * (time.perf_counter() - _local.t0):.2f}"])

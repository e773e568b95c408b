"""Errors raised by every store backend.

Backends translate their driver's errors at their own edge (see ``server.store.base``),
so the HTTP layer only ever sees these classes.
"""

from __future__ import annotations

from collections.abc import Container, Iterable

from modgait.protocol.wire import INVALID_FITNESSES


class StoreError(Exception):
    """Base class of every store error."""


class StoreUnavailable(StoreError):
    """The database cannot be reached or is locked for too long (HTTP 503)."""


class StoreFull(StoreUnavailable):
    """The database's disk is full (HTTP 503 ``store_full``): writes fail until space is
    freed; reads still work. Said as such, so that an operator looks at the disk."""


# how drivers say a disk is full: SQLite's SQLITE_FULL and the OS's ENOSPC, MongoDB's
# OutOfDiskSpace (error code 14031)
_FULL_MARKERS = ("database or disk is full", "no space left on device", "outofdiskspace", "out of disk space")


def is_disk_full(exc: BaseException) -> bool:
    return getattr(exc, "code", None) == 14031 or any(marker in str(exc).lower() for marker in _FULL_MARKERS)


class InvalidArgument(StoreError, ValueError):
    """A request the store refuses as malformed, e.g. a forged cursor or a vector of the
    wrong dimension (HTTP 400). The HTTP layer validates first; this is the last line."""


class InvalidResult(InvalidArgument):
    """A trial result whose ``fitnesses`` do not fit its run (``rules.check_fitnesses``):
    HTTP 400 ``invalid_fitnesses`` for one result, that item's outcome in a batch. Nothing
    is stored and the lease stays the poster's, so a corrected result may follow."""

    code = INVALID_FITNESSES
    field = "fitnesses"

    def __init__(self, job_id: str, message: str) -> None:
        super().__init__(message)
        self.job_id = job_id


class NotFound(StoreError):
    """An id that does not exist (HTTP 404)."""

    def __init__(self, kind: str, ident: str) -> None:
        super().__init__(f"{kind} {ident!r} not found")
        self.kind = kind
        self.ident = ident


class Conflict(StoreError):
    """The request conflicts with the stored state (HTTP 409).

    ``code`` is the snake_case error code returned to clients.
    """

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code


class LeaseLost(Conflict):
    """A worker acted on a job it no longer holds (expired and reclaimed, or done)."""

    def __init__(self, job_id: str) -> None:
        super().__init__("lease_lost", f"the lease of job {job_id!r} is not held by this worker")
        self.job_id = job_id


def require_found(kind: str, ids: Iterable[str], found: Container[str]) -> None:
    """Raise ``NotFound`` for the first of ``ids`` that is not in ``found``."""
    for item in ids:
        if item not in found:
            raise NotFound(kind, item)

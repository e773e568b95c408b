"""Per-app service objects: the store (opened lazily, reopened after failures), the
long-poll notifiers and slots. Kept in ``app.extensions["modgait"]``."""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from flask import current_app

from .longpoll import LongPollSlots, Notifier
from .store import Store, StoreUnavailable, open_store, redact_url

log = logging.getLogger("modgait.server")


class StoreHolder:
    """Opens the store on first use, so a server started while its database is away comes
    up anyway and answers 503 until the database is back."""

    RETRY_S = 1.0  # after a failed open, answer 503 at once for this long

    def __init__(self, url: str | None, kwargs: dict[str, Any], store: Store | None = None) -> None:
        self.url = url or (store.url if store is not None else "")
        self._kwargs = kwargs
        self._store = store
        self._lock = threading.Lock()
        self._retry_at = 0.0  # monotonic time before which a failed open is not retried
        self._last_error = ""

    def get(self) -> Store:
        store = self._store
        if store is not None:
            return store
        with self._lock:
            if self._store is None:
                # One failed attempt (a MongoDB connect can take seconds) answers every
                # request for a moment: otherwise concurrent requests would queue on the lock,
                # each waiting for its own attempt, and the N-th would wait N attempts.
                if time.monotonic() < self._retry_at:
                    raise StoreUnavailable(self._last_error)
                try:
                    self._store = open_store(self.url, **self._kwargs)
                except (StoreUnavailable, OSError) as exc:
                    self._retry_at = time.monotonic() + self.RETRY_S
                    self._last_error = f"cannot open store: {exc}"
                    raise StoreUnavailable(self._last_error) from exc
                log.info("store opened %s", redact_url(self.url))
            return self._store

    def close(self) -> None:
        with self._lock:
            if self._store is not None:
                self._store.close()
                self._store = None


@dataclass
class ServerState:
    store_holder: StoreHolder
    slots: LongPollSlots
    jobs_changed: Notifier = field(default_factory=Notifier)
    results_changed: Notifier = field(default_factory=Notifier)

    @property
    def store(self) -> Store:
        return self.store_holder.get()

    def end_long_polls(self) -> None:
        """Answer every waiting long poll now (the server is stopping)."""
        self.jobs_changed.close()
        self.results_changed.close()


def state() -> ServerState:
    return current_app.extensions["modgait"]


def store() -> Store:
    return state().store

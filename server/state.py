"""Per-app service objects: the store (opened lazily, reopened after failures), the
long-poll notifiers and slots. Kept in ``app.extensions["modgait"]``."""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass, field
from typing import Any

from flask import current_app

from .longpoll import LongPollSlots, Notifier
from .store import Store, StoreUnavailable, open_store, redact_url

log = logging.getLogger("modgait.server")


class StoreHolder:
    """Opens the store on first use, so a server started while its database is away comes
    up anyway and answers 503 until the database is back."""

    def __init__(self, url: str | None, kwargs: dict[str, Any], store: Store | None = None) -> None:
        self.url = url or (store.url if store is not None else "")
        self._kwargs = kwargs
        self._store = store
        self._lock = threading.Lock()

    def get(self) -> Store:
        store = self._store
        if store is not None:
            return store
        with self._lock:
            if self._store is None:
                try:
                    self._store = open_store(self.url, **self._kwargs)
                except OSError as exc:
                    raise StoreUnavailable(f"cannot open store: {exc}") from exc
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


def state() -> ServerState:
    return current_app.extensions["modgait"]


def store() -> Store:
    return state().store

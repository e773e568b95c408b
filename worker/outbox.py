"""Results computed but not yet delivered to the server.

A worker never throws away a result it could still deliver: when the server is away the
result waits here (in memory, in order) and is posted on the next flush.
"""

from __future__ import annotations

import logging
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

from protocol.client import ApiClient, ApiError, ServerUnavailable

log = logging.getLogger(__name__)

# Answers after which a result can never be delivered, so keeping it would only retry forever:
# 400 (the server rejects the body), 404 (job gone), 409 (job no longer ours and not storable).
_UNDELIVERABLE = {400, 404, 409, 413}
# Answers about the body itself (too large, e.g. huge metrics; or invalid metrics): the
# fitness is still worth storing, so the result is sent once more without its metrics
# rather than dropped (which would leave the trial to fail only after its leases expire).
_BODY_REFUSED = {400, 413}


def slim(body: dict[str, Any], status: int) -> dict[str, Any] | None:
    """The result without its metrics, or None when it had none to drop."""
    if not body.get("metrics"):
        return None
    out = {k: v for k, v in body.items() if k != "metrics"}
    out["metrics"] = {"metrics_dropped": f"the server refused the full result ({status})"}
    return out


@dataclass
class FlushReport:
    posted: int = 0
    dropped: int = 0
    server_away: bool = False


class Outbox:
    def __init__(self) -> None:
        self._items: OrderedDict[str, dict[str, Any]] = OrderedDict()
        self._meta: dict[str, str] = {}

    def __len__(self) -> int:
        return len(self._items)

    def add(self, job_id: str, body: dict[str, Any], label: str = "") -> None:
        self._items[job_id] = body
        self._meta[job_id] = label

    def flush(self, client: ApiClient) -> FlushReport:
        """Post every waiting result; stops at the first sign that the server is away."""
        report = FlushReport()
        for job_id in list(self._items):
            body = self._items[job_id]
            label = self._meta.get(job_id, "")
            try:
                accepted, body = self._post(client, job_id, body, label)
            except ServerUnavailable as err:
                log.warning(
                    "server away, %d result(s) kept for later: %s", len(self._items), err.message
                )
                report.server_away = True
                return report
            except ApiError as err:
                if err.status >= 500:
                    # the server failed on this one (a bug, an overloaded proxy): it may well
                    # take it later, so keep it, try the others, and back off as if away
                    log.warning("server error on result of job %s %s, kept: %s", job_id, label, err)
                    report.server_away = True
                    continue
                if err.status not in _UNDELIVERABLE:
                    # e.g. 401 after a token change: keep the result, the caller decides.
                    raise
                log.warning("result of job %s %s dropped: %s", job_id, label, err)
                report.dropped += 1
            else:
                kind = "error" if "error" in body else f"fitness {body.get('fitness'):.6g}"
                log.info(
                    "posted job %s %s: %s%s",
                    job_id,
                    label,
                    kind,
                    "" if accepted else " (not accepted: already done)",
                )
                report.posted += 1
            del self._items[job_id]
            self._meta.pop(job_id, None)
        return report

    @staticmethod
    def _post(client: ApiClient, job_id: str, body: dict[str, Any], label: str) -> tuple[bool, dict[str, Any]]:
        """Post one result; a body the server refuses is sent once more without metrics.
        Returns (accepted, the body that was stored)."""
        try:
            return client.post_result(job_id, body), body
        except ApiError as err:
            smaller = slim(body, err.status) if err.status in _BODY_REFUSED else None
            if smaller is None:
                raise
            log.warning("result of job %s %s refused (%s): sending it without metrics", job_id, label, err)
            return client.post_result(job_id, smaller), smaller

    def flush_until(self, client: ApiClient, deadline_s: float, pause_s: float = 1.0) -> bool:
        """Keep flushing until empty or `deadline_s` seconds passed; True when empty."""
        end = time.monotonic() + deadline_s
        while self._items:
            if not self.flush(client).server_away or not self._items:
                continue
            if time.monotonic() + pause_s > end:
                break
            time.sleep(pause_s)
        return not self._items

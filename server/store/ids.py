"""Ids, job pools and batch fingerprints, the same on every backend."""

from __future__ import annotations

import hashlib
import json
import uuid
from collections.abc import Sequence

# the pool of every run made through the v1 API (legacy runs have pools of their own)
DEFAULT_POOL = "default"


def new_id() -> str:
    """A fresh opaque id (uuid4 hex, 32 characters)."""
    return uuid.uuid4().hex


def job_id_for(evaluation_id: str, trial: int) -> str:
    """Job ids are derived from their evaluation so a half-written batch can be completed
    idempotently (re-inserting the same job is a no-op, not a duplicate)."""
    return f"{evaluation_id}-{trial}"


def params_hash(params: Sequence[Sequence[float]]) -> str:
    """Fingerprint of a batch, to tell a safe re-post from a different batch under one key."""
    text = json.dumps([[float(x) for x in row] for row in params], separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()

"""Opaque paging cursors: what the two paged listings carry, encoded and checked."""

from __future__ import annotations

import base64
import binascii
import json
import math
from typing import Any

from .errors import InvalidArgument

# what the cursors of the two paged listings carry (checked by ``decode_cursor``)
RUN_CURSOR = {"t": (float, int), "id": (str,)}  # created_at, id of the last run
EVAL_CURSOR = {"f": (float, int, type(None)), "i": (int,)}  # fitness, index of the last one
EVAL_SORTS = ("index", "fitness", "-fitness")


def encode_cursor(state: dict[str, Any]) -> str:
    raw = json.dumps(state, separators=(",", ":")).encode()
    return base64.urlsafe_b64encode(raw).decode().rstrip("=")


def decode_cursor(cursor: str, fields: dict[str, tuple[type, ...]]) -> dict[str, Any]:
    """Decode an opaque cursor and check every field's type, so nothing a client
    crafted reaches a query unchecked."""
    try:
        padded = cursor + "=" * (-len(cursor) % 4)
        state = json.loads(base64.urlsafe_b64decode(padded.encode()))
    except (binascii.Error, ValueError, UnicodeDecodeError) as exc:
        raise InvalidArgument("cursor is not valid") from exc
    if not isinstance(state, dict) or set(state) != set(fields):
        raise InvalidArgument("cursor is not valid")
    for key, types in fields.items():
        value = state[key]
        if isinstance(value, bool) or not isinstance(value, types):
            raise InvalidArgument("cursor is not valid")
        if isinstance(value, float) and not math.isfinite(value):
            raise InvalidArgument("cursor is not valid")
        # neither SQLite nor BSON stores integers beyond 64 bits: the query would crash (500)
        if isinstance(value, int) and not -(2**63) <= value < 2**63:
            raise InvalidArgument("cursor is not valid")
    return state


def run_cursor(created_at: float, run_id: str) -> str:
    """The cursor after a run of the newest-first listing."""
    return encode_cursor({"t": created_at, "id": run_id})


def check_sort(sort: str) -> None:
    if sort not in EVAL_SORTS:
        raise InvalidArgument(f"unknown sort {sort!r}")


def eval_cursor(sort: str, fitness: float | None, idx: int) -> str:
    """The cursor after an evaluation of a listing sorted by ``sort``."""
    return encode_cursor({"f": None if sort == "index" else fitness, "i": idx})

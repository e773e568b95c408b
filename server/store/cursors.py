"""Paging cursors: what the two paged listings carry, written and read.

A cursor is a position in a listing, as text whose grammar is a pattern of
``protocol.wire`` (the one the OpenAPI document gives for the ``cursor`` parameter), so
every string that matches is accepted and every other is refused: ``<created_at>~<id>``
for runs, ``<fitness or n>~<index>`` for evaluations.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from modgait.protocol.wire import EVAL_CURSOR_PATTERN, RUN_CURSOR_PATTERN

from .errors import InvalidArgument


@dataclass(frozen=True)
class CursorFormat:
    """A cursor's fields, in order, its pattern and how each field is read."""

    keys: tuple[str, ...]
    pattern: re.Pattern[str]
    parsers: tuple[Callable[[str], Any], ...]


def _number_or_none(text: str) -> float | None:
    return None if text == "n" else float(text)


# created_at and id of the last run; fitness (or None) and index of the last evaluation
RUN_CURSOR = CursorFormat(("t", "id"), re.compile(RUN_CURSOR_PATTERN), (float, str))
EVAL_CURSOR = CursorFormat(("f", "i"), re.compile(EVAL_CURSOR_PATTERN), (_number_or_none, int))
EVAL_SORTS = ("index", "fitness", "-fitness")


def _text(value: Any) -> str:
    if value is None:
        return "n"
    return repr(value) if isinstance(value, float) else str(value)


def encode_cursor(fmt: CursorFormat, state: dict[str, Any]) -> str:
    return "~".join(_text(state[key]) for key in fmt.keys)


def decode_cursor(cursor: str, fmt: CursorFormat) -> dict[str, Any]:
    """Read a cursor of format ``fmt``. Any string its pattern matches is a position (a
    number beyond a double's range is +-infinity, before or after every item; an index has
    at most 18 digits, so it fits SQLite and BSON); others raise ``InvalidArgument``."""
    match = fmt.pattern.fullmatch(cursor)
    if match is None:
        raise InvalidArgument("cursor is not valid")
    return {key: parse(text) for key, parse, text in zip(fmt.keys, fmt.parsers, match.groups(), strict=True)}


def run_cursor(created_at: float, run_id: str) -> str:
    """The cursor after a run of the newest-first listing."""
    return encode_cursor(RUN_CURSOR, {"t": created_at, "id": run_id})


def check_sort(sort: str) -> None:
    if sort not in EVAL_SORTS:
        raise InvalidArgument(f"unknown sort {sort!r}")


def eval_cursor(sort: str, fitness: float | None, idx: int) -> str:
    """The cursor after an evaluation of a listing sorted by ``sort``."""
    return encode_cursor(EVAL_CURSOR, {"f": None if sort == "index" else fitness, "i": idx})

"""Pieces shared by the store backends: ids, seeds, aggregates, times and cursors."""

from __future__ import annotations

import base64
import binascii
import functools
import hashlib
import inspect
import json
import math
import statistics
import uuid
from collections.abc import Callable, Container, Iterable, Sequence
from datetime import UTC, datetime
from typing import Any, TypeVar

from protocol.seeds import SEED_MODULUS, derive_seed  # noqa: F401 - part of the store's API
from protocol.status import (  # noqa: F401 - part of the store's API
    CLOSING_RUN_STATUSES,
    FINAL_EVAL_STATUSES,
    OPEN_STATUSES,
    TERMINAL_RUN_STATUSES,
)
from protocol.status import FINAL_TRIAL_STATUSES as FINAL_JOB_STATUSES  # noqa: F401

from .errors import Conflict, InvalidArgument, NotFound, StoreError, StoreUnavailable

DEFAULT_POOL = "default"


def refuse_restart(run_id: str, current: str, new: str) -> None:
    """A run that has started never goes back to "created" (that would make a second task
    manager think nobody drives it). Terminal statuses are checked by each backend."""
    if new == "created" and current != "created":
        raise Conflict("invalid_transition", f"run {run_id!r} is {current}; it cannot go back to created")


def new_id() -> str:
    """A fresh opaque id (uuid4 hex, 32 characters)."""
    return uuid.uuid4().hex


def job_id_for(evaluation_id: str, trial: int) -> str:
    """Job ids are derived from their evaluation so a half-written batch can be completed
    idempotently (re-inserting the same job is a no-op, not a duplicate)."""
    return f"{evaluation_id}-{trial}"


def aggregate(name: str, values: Sequence[float]) -> float:
    """The evaluation fitness from its trial fitnesses."""
    if not values:
        raise ValueError("aggregate of no values")
    if name == "min":
        return float(min(values))
    if name == "max":
        return float(max(values))
    if name == "mean":
        return safe_mean(values)
    if name == "median":
        return safe_median(values)
    raise ValueError(f"unknown aggregate {name!r}")


# Every fitness is finite, but the sum (or the middle pair) of values near the float limit
# is not: fsum would raise (a 500) and an average come out infinite (invalid JSON). These
# give the usual result, and divide before adding only when the usual way overflows.


def safe_mean(values: Sequence[float]) -> float:
    n = len(values)
    try:
        mean = math.fsum(values) / n
    except OverflowError:
        mean = math.inf
    return float(mean if math.isfinite(mean) else math.fsum(v / n for v in values))


def safe_median(values: Sequence[float]) -> float:
    median = float(statistics.median(values))
    if math.isfinite(median):
        return median
    ordered = sorted(values)
    lo, hi = ordered[(len(ordered) - 1) // 2], ordered[len(ordered) // 2]
    return float(lo / 2 + hi / 2)


def finite_stats(row: dict[str, Any], fitnesses: Callable[[], Sequence[float]]) -> dict[str, Any]:
    """A history row whose database-computed mean or median overflowed, recomputed from the
    generation's ``fitnesses()`` (only then: it costs a query)."""
    if all(math.isfinite(row[key]) for key in ("mean", "median")):
        return row
    values = fitnesses()
    return {**row, "mean": safe_mean(values), "median": safe_median(values)}


def params_hash(params: Sequence[Sequence[float]]) -> str:
    """Fingerprint of a batch, to tell a safe re-post from a different batch under one key."""
    text = json.dumps([[float(x) for x in row] for row in params], separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def iso(ts: float | None) -> str | None:
    """Epoch seconds -> ISO-8601 UTC string (millisecond precision), None stays None."""
    if ts is None:
        return None
    return datetime.fromtimestamp(ts, UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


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


# what the cursors of the two paged listings carry (checked by ``decode_cursor``)
RUN_CURSOR = {"t": (float, int), "id": (str,)}  # created_at, id of the last run
EVAL_CURSOR = {"f": (float, int, type(None)), "i": (int,)}  # fitness, index of the last one
EVAL_SORTS = ("index", "fitness", "-fitness")


def check_sort(sort: str) -> None:
    if sort not in EVAL_SORTS:
        raise InvalidArgument(f"unknown sort {sort!r}")


def eval_cursor(sort: str, fitness: float | None, idx: int) -> str:
    """The cursor after an evaluation of a listing sorted by ``sort``."""
    return encode_cursor({"f": None if sort == "index" else fitness, "i": idx})


def require_found(kind: str, ids: Iterable[str], found: Container[str]) -> None:
    """Raise ``NotFound`` for the first of ``ids`` that is not in ``found``."""
    for item in ids:
        if item not in found:
            raise NotFound(kind, item)


def legacy_key(optim_problem: str, optim_run: int) -> str:
    return json.dumps([optim_problem, optim_run])


def legacy_pool(optim_problem: str) -> str:
    """Legacy runs of one problem share a job pool: a legacy worker asks per problem."""
    return f"legacy:{optim_problem}"


def legacy_run_spec(optim_problem: str, optim_run: int, dimension: int) -> dict[str, Any]:
    """The run that holds the vectors of one legacy (problem, run number): one trial each."""
    return {
        "name": f"{optim_problem}/{optim_run}",
        "problem": {"kind": "legacy", "optim_problem": optim_problem, "optim_run": optim_run},
        "dimension": dimension,
        "algorithm": {"name": "legacy", "options": {}},
        "budget": {"max_evaluations": None, "max_generations": None},
        "trials": 1,
        "aggregate": "min",
        "seed": 0,
    }


def cumulative_best(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Add ``best_so_far`` (running max of ``best``) to generation rows sorted by generation."""
    out = []
    best: float | None = None
    for row in rows:
        best = row["best"] if best is None else max(best, row["best"])
        out.append({**row, "best_so_far": best})
    return out


F = TypeVar("F", bound=Callable[..., Any])


def translate_errors(
    driver_errors: tuple[type[BaseException], ...], bugs: tuple[type[BaseException], ...] = ()
) -> Callable[[type], type]:
    """Class decorator: every public method turns ``driver_errors`` into ``StoreUnavailable``,
    except ``bugs`` (e.g. a constraint violation: our mistake, not an outage; it stays a 500).

    Generators are wrapped too, so a failure while streaming an export is translated.
    Our own ``StoreError``\\ s pass through untouched.
    """

    def wrap(fn: F) -> F:
        if inspect.isgeneratorfunction(fn):

            @functools.wraps(fn)
            def gen_wrapper(*args: Any, **kwargs: Any) -> Any:
                try:
                    yield from fn(*args, **kwargs)
                except (StoreError, *bugs):
                    raise
                except driver_errors as exc:
                    raise StoreUnavailable(f"store unavailable: {type(exc).__name__}") from exc

            return gen_wrapper  # type: ignore[return-value]

        @functools.wraps(fn)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            try:
                return fn(*args, **kwargs)
            except (StoreError, *bugs):
                raise
            except driver_errors as exc:
                raise StoreUnavailable(f"store unavailable: {type(exc).__name__}") from exc

        return wrapper  # type: ignore[return-value]

    def decorate(cls: type) -> type:
        for name in dir(cls):
            if name.startswith("_"):
                continue
            attr = inspect.getattr_static(cls, name)
            if inspect.isfunction(attr):
                setattr(cls, name, wrap(attr))
        return cls

    return decorate

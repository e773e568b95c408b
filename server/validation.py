"""Validation at the boundary: JSON bodies, query strings and path ids.

Bodies are parsed with a JSON reader that refuses NaN/Infinity (and numbers that overflow
to infinity), then validated by the strict models of ``protocol.wire``. Nothing from a
request reaches a store query without passing through here.
"""

from __future__ import annotations

import json
import math
from typing import Any, TypeVar

from flask import current_app, request
from modgait.protocol.wire import ARTIFACT_NAME_PATTERN, EVALUATION_ID_PATTERN, ID_PATTERN
from pydantic import BaseModel, ValidationError
from werkzeug.routing import BaseConverter

from .errors import ApiError

M = TypeVar("M", bound=BaseModel)


class IdConverter(BaseConverter):
    """``<id:run_id>``: a path segment that is a well-formed id (others are plain 404s)."""

    regex = ID_PATTERN.strip("^$")


class EvaluationIdConverter(BaseConverter):
    """``<evaluation_id:...>``: an id other than "wait" (``/evaluations/wait`` is POST only)."""

    regex = EVALUATION_ID_PATTERN.strip("^$")


class ArtifactNameConverter(BaseConverter):
    regex = ARTIFACT_NAME_PATTERN.strip("^$")


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not allowed: numbers must be finite")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"number {text[:40]} is out of range")
    return value


class _NonFinite(float):
    """A number the strict reader refuses, kept to say where it is (``_where_non_finite``)."""


def _lenient_float(text: str) -> float:
    value = float(text)
    return value if math.isfinite(value) else _NonFinite(value)


def _non_finite_at(value: Any, path: str = "") -> str | None:
    """The path (``prune_below``, ``params[0][2]``) of the first non-finite number in a body
    read leniently, or None."""
    if isinstance(value, _NonFinite):
        return path or "the body"
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, item in items:
        found = _non_finite_at(item, f"{path}[{key}]" if isinstance(key, int) else f"{path}.{key}" if path else str(key))
        if found is not None:
            return found
    return None


def _where_non_finite(data: bytes | str) -> str:
    """`` (at <field>)`` for a body refused for a non-finite number, so the error names the
    field as a validation error would; empty when it cannot be told."""
    try:
        lenient = json.loads(data, parse_constant=_NonFinite, parse_float=_lenient_float)
    except (ValueError, RecursionError):
        return ""
    where = _non_finite_at(lenient)
    return f" (at {where})" if where else ""


def loads_strict(data: bytes | str) -> Any:
    """``json.loads`` that refuses non-finite numbers, naming where one is. Raises
    ``ApiError`` (400)."""
    try:
        return json.loads(data, parse_constant=_reject_constant, parse_float=_finite_float)
    except RecursionError:
        raise ApiError(400, "invalid_json", "JSON nested too deeply") from None
    except ValueError as exc:  # includes JSONDecodeError and UnicodeDecodeError
        where = _where_non_finite(data) if not isinstance(exc, json.JSONDecodeError) else ""
        raise ApiError(400, "invalid_json", f"body is not valid JSON: {str(exc)[:200]}{where}") from None


def read_body(limit: int, what: str) -> bytes:
    """The request's raw body, at most ``limit`` bytes (else 413 "<what> are limited to ...").
    The declared length is checked first, so an oversized upload is refused unread."""
    if request.content_length is not None and request.content_length > limit:
        raise ApiError(413, "payload_too_large", f"{what} are limited to {limit} bytes")
    data = request.stream.read(limit + 1)  # a body without a length (chunked) is read no further either
    if len(data) > limit:
        raise ApiError(413, "payload_too_large", f"{what} are limited to {limit} bytes")
    return data


# the media types a page on another site can POST without the browser asking first (CORS
# "simple requests": a form or fetch with no preflight); never taken as JSON
CROSS_SITE_TYPES = frozenset({"text/plain", "application/x-www-form-urlencoded", "multipart/form-data"})


def read_json(*, require_type: bool = True, limit: int | None = None) -> Any:
    """The request's JSON document, size-checked (413) and parsed strictly (400/415).
    ``require_type=False`` (the legacy API: original clients may send no type) still
    refuses the types another site's page can send (``CROSS_SITE_TYPES``). ``limit``: a
    tighter byte budget than ``MAX_JSON_BYTES`` for this route."""
    if (require_type and request.mimetype != "application/json") or request.mimetype in CROSS_SITE_TYPES:
        raise ApiError(415, "unsupported_media_type", "send the body as application/json")
    cap = current_app.config["MAX_JSON_BYTES"]
    return loads_strict(read_body(cap if limit is None else min(cap, limit), "JSON bodies" if limit is None else "these bodies"))


def _errors(exc: ValidationError) -> list[dict[str, str]]:
    # loc + message only: echoing the input could reflect huge or hostile values
    return [
        {"loc": ".".join(str(part) for part in err["loc"]), "msg": err["msg"], "type": err["type"]}
        for err in exc.errors(include_url=False, include_input=False)[:20]
    ]


def _summary(details: list[dict[str, str]]) -> str:
    first = details[0] if details else {"loc": "", "msg": "invalid"}
    where = f"{first['loc']}: " if first["loc"] else ""
    more = f" (and {len(details) - 1} more)" if len(details) > 1 else ""
    return f"{where}{first['msg']}{more}"


def parse_body(model: type[M], *, require_type: bool = True, limit: int | None = None) -> M:
    """Validate the JSON body against ``model`` (400 ``invalid_body`` with details); a body
    over ``limit`` bytes (or ``MAX_JSON_BYTES``) is ``413`` before it is parsed."""
    data = read_json(require_type=require_type, limit=limit)
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        details = _errors(exc)
        raise ApiError(400, "invalid_body", f"invalid body: {_summary(details)}", details) from None


def parse_query(model: type[M]) -> M:
    """Validate the query string against ``model`` (400 ``invalid_query``)."""
    args = request.args
    for key in args:
        if len(args.getlist(key)) > 1:
            raise ApiError(400, "invalid_query", f"query parameter {key!r} given more than once")
    try:
        return model.model_validate(args.to_dict())
    except ValidationError as exc:
        details = _errors(exc)
        raise ApiError(400, "invalid_query", f"invalid query: {_summary(details)}", details) from None

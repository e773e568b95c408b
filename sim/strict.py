"""Strict JSON numbers for validation at a boundary (problems, plugin options).

Strict validation refuses strings and booleans where numbers belong, and floats where
integers belong; but JSON Schema's ``integer`` is a value, not a spelling: ``32.0`` is the
integer 32. ``integral_floats`` writes every integral float of a JSON value as an int
before strict validation, so integer fields take ``32.0`` and float fields (which take
ints as the same number) notice nothing. (``protocol.wire`` applies the same rule to the
wire models' integer fields; the layering keeps the two packages apart.)
"""

from __future__ import annotations

from typing import Any

_INT64 = 2**63


def integral_floats(value: Any) -> Any:
    """A copy of the JSON value ``value`` with every integral float (within 64 bits) an int."""
    if isinstance(value, float) and value.is_integer() and abs(value) < _INT64:
        return int(value)
    if isinstance(value, dict):
        return {k: integral_floats(v) for k, v in value.items()}
    if isinstance(value, list):
        return [integral_floats(v) for v in value]
    return value

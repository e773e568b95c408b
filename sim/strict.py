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


def _leaf(value: Any) -> Any:
    if isinstance(value, float) and value.is_integer() and abs(value) < _INT64:
        return int(value)
    return value


def integral_floats(value: Any) -> Any:
    """A copy of the JSON value ``value`` with every integral float (within 64 bits) an int.

    Iterative, with a stack of its own: a value nested deeper than Python's recursion limit
    (a 5 KB body can nest 1,000 levels) is copied like any other, never a RecursionError."""
    if not isinstance(value, dict | list):
        return _leaf(value)
    root: Any = {} if isinstance(value, dict) else []
    stack: list[tuple[Any, Any]] = [(value, root)]  # (source container, its copy to fill)
    while stack:
        source, copy = stack.pop()
        items = source.items() if isinstance(source, dict) else enumerate(source)
        for key, item in items:
            if isinstance(item, dict | list):
                child: Any = {} if isinstance(item, dict) else []
                stack.append((item, child))
            else:
                child = _leaf(item)
            if isinstance(copy, dict):
                copy[key] = child
            else:
                copy.append(child)
    return root

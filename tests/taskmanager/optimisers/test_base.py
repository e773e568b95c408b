"""taskmanager/optimisers/base.py: the rule for "the same ask"."""

from __future__ import annotations

import math

from modgait.taskmanager.optimisers.base import SAME_VECTOR_ATOL, max_abs_diff


def test_max_abs_diff_is_what_the_same_vector_bound_compares() -> None:
    assert max_abs_diff([0.5, -0.25], [0.5, -0.25]) == 0.0
    assert max_abs_diff([0.5, -0.25], [0.5 + 1e-12, -0.25]) <= SAME_VECTOR_ATOL
    assert max_abs_diff([0.5, 0.0], [0.5, 1e-8]) > SAME_VECTOR_ATOL
    for off in ([0.5, math.nan], [math.nan, 0.0], [0.5]):  # a NaN anywhere, or another length: never the same
        assert max_abs_diff([0.5, 0.0], off) == math.inf

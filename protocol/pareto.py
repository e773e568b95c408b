"""The non-dominated front of several maximised objectives, written once: the server's
``GET /runs/{id}/front``, ``modgait runs show`` and the tests read a run's Pareto front
through it.

Every objective is maximised (an energy objective is signed so: ``-J``). A point dominates
another when it is at least as good in every objective and better in one; the front is the
points no other point dominates. Equal points are all on the front (none dominates the
other). Two objectives: a sweep in O(n log n); three: each point against the front so far,
vectorised with numpy (O(n x front)); bench/pareto_front.py times both.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def dominates(a: Sequence[float], b: Sequence[float]) -> bool:
    """Is ``a`` at least as good as ``b`` in every (maximised) objective and better in one?"""
    return all(x >= y for x, y in zip(a, b, strict=True)) and any(x > y for x, y in zip(a, b, strict=True))


def non_dominated(points: Sequence[Sequence[float]]) -> list[int]:
    """The positions of the points on the front, in the order given."""
    # sorted best first, objective by objective: a point can only be dominated by one
    # before it in that order, and then by one on the front already (dominance is transitive)
    order = sorted(range(len(points)), key=lambda i: tuple(-v for v in points[i]))
    if points and len(points[0]) == 2:
        return _two_objectives(points, order)
    return _by_front(np.asarray(points, dtype=float), order)


def _by_front(values: np.ndarray, order: list[int]) -> list[int]:
    """Three objectives: each point, in ``order``, against the front so far, vectorised
    (the front of three objectives is often most of the points)."""
    front = np.empty_like(values)  # the members so far, in their first rows
    members: list[int] = []
    for i in order:
        ahead = front[: len(members)]
        point = values[i]
        if not bool(np.any(np.all(ahead >= point, axis=1) & np.any(ahead > point, axis=1))):
            front[len(members)] = point
            members.append(i)
    return sorted(members)


def _two_objectives(points: Sequence[Sequence[float]], order: list[int]) -> list[int]:
    """The sweep for two objectives, O(n log n) however large the front: every point before
    one in ``order`` that is not equal to it is at least as good in the first objective and
    better in one of the two, so it dominates exactly when its second value is at least as
    high; a point is on the front when its second value beats every earlier unequal point's."""
    front: list[int] = []
    best_before = -math.inf  # the highest second value of the points before the current group
    k = 0
    while k < len(order):
        group = [order[k]]  # a run of equal points: none dominates another
        while k + len(group) < len(order) and list(points[order[k + len(group)]]) == list(points[order[k]]):
            group.append(order[k + len(group)])
        second = points[order[k]][1]
        if second > best_before:
            front += group
        best_before = max(best_before, second)
        k += len(group)
    return sorted(front)

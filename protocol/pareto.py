"""The non-dominated front of several maximised objectives, written once: the server's
``GET /runs/{id}/front``, ``modgait runs show`` and the tests read a run's Pareto front
through it.

Every objective is maximised (an energy objective is signed so: ``-J``). A point dominates
another when it is at least as good in every objective and better in one; the front is the
points no other point dominates. Equal points are all on the front (none dominates the
other). Pure Python, O(n^2) comparisons on a run's done evaluations (a few thousand at
most), so no numpy is needed by the server for it.
"""

from __future__ import annotations

from collections.abc import Sequence


def dominates(a: Sequence[float], b: Sequence[float]) -> bool:
    """Is ``a`` at least as good as ``b`` in every (maximised) objective and better in one?"""
    return all(x >= y for x, y in zip(a, b, strict=True)) and any(x > y for x, y in zip(a, b, strict=True))


def non_dominated(points: Sequence[Sequence[float]]) -> list[int]:
    """The positions of the points on the front, in the order given."""
    # sorted by the first objective, best first: a point can only be dominated by one
    # before it in that order (or equal to it in that objective), which halves the work
    order = sorted(range(len(points)), key=lambda i: tuple(-v for v in points[i]))
    front: list[int] = []
    for i in order:
        if not any(dominates(points[j], points[i]) for j in front):
            front.append(i)
    return sorted(front)

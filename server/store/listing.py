"""A page of a run's evaluations, planned once for every backend.

Sorting by fitness lists, on every backend, the evaluations with a fitness by (fitness,
index) and then those without one by index. ``EvalListing`` turns the request (sort,
cursor, filters) into these phases; a backend only translates one phase into a query.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

from .cursors import EVAL_CURSOR, check_sort, decode_cursor, eval_cursor

Row = TypeVar("Row")


@dataclass(frozen=True)
class Phase:
    """One query of a listing.

    Attributes:
        has_fitness: only evaluations with (True) or without (False) a fitness; None: all.
        descending: by fitness, highest first (only with ``has_fitness``).
        after: ``(fitness, index)`` of the last evaluation shown: strictly after it in this
            phase's order (with ``has_fitness``: by fitness then index, else by index).
    """

    has_fitness: bool | None
    descending: bool = False
    after: tuple[float | None, int] | None = None

    @property
    def by_fitness(self) -> bool:
        return self.has_fitness is True


@dataclass(frozen=True)
class EvalListing:
    run_id: str
    generation: int | None
    status: str | None
    sort: str
    limit: int
    phases: tuple[Phase, ...]

    @classmethod
    def of(
        cls, run_id: str, *, generation: int | None, status: str | None, sort: str, limit: int, cursor: str | None
    ) -> EvalListing:
        """Raises ``InvalidArgument`` for an unknown sort or a cursor we did not make."""
        check_sort(sort)
        state = decode_cursor(cursor, EVAL_CURSOR) if cursor else None
        after = (state["f"], state["i"]) if state is not None else None
        if sort == "index":
            phases: tuple[Phase, ...] = (Phase(None, after=after),)
        elif after is not None and after[0] is None:  # the cursor is in the second phase already
            phases = (Phase(False, after=after),)
        else:
            phases = (Phase(True, descending=sort == "-fitness", after=after), Phase(False))
        return cls(run_id, generation, status, sort, limit, phases)

    def collect(self, fetch: Callable[[Phase, int], Sequence[Row]]) -> tuple[list[Row], bool]:
        """The rows of this page, from ``fetch(phase, at_most)`` phase after phase, and
        whether more follow."""
        rows: list[Row] = []
        for phase in self.phases:
            if len(rows) > self.limit:
                break
            rows += fetch(phase, self.limit + 1 - len(rows))
        return rows[: self.limit], len(rows) > self.limit

    def next_cursor(self, records: Sequence[dict[str, Any]], more: bool) -> str | None:
        """The cursor after the page's last evaluation (None on the last page)."""
        if not more:
            return None
        last = records[-1]
        return eval_cursor(self.sort, last["fitness"], last["index"])

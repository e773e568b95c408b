"""The plan of a page of evaluations (``server.store.listing``), without a database."""

from __future__ import annotations

import pytest
from modgait.server.store import InvalidArgument
from modgait.server.store.cursors import eval_cursor
from modgait.server.store.listing import EvalListing, Phase


def plan(sort: str = "index", cursor: str | None = None, limit: int = 3) -> EvalListing:
    return EvalListing.of("r1", generation=None, status=None, sort=sort, limit=limit, cursor=cursor)


def test_by_index_is_one_phase_after_the_cursor():
    assert plan().phases == (Phase(None),)
    assert plan(cursor=eval_cursor("index", 9.0, 4)).phases == (Phase(None, after=(None, 4)),)


@pytest.mark.parametrize(("sort", "descending"), [("fitness", False), ("-fitness", True)])
def test_by_fitness_lists_the_fit_ones_then_the_rest(sort, descending):
    assert plan(sort).phases == (Phase(True, descending=descending), Phase(False))
    after = plan(sort, eval_cursor(sort, 1.5, 7)).phases
    assert after == (Phase(True, descending=descending, after=(1.5, 7)), Phase(False))
    # a cursor among the evaluations without fitness: only the second phase is left
    assert plan(sort, eval_cursor(sort, None, 7)).phases == (Phase(False, after=(None, 7)),)


def test_collect_fills_the_page_phase_after_phase_and_says_if_more_follow():
    listing = plan("fitness", limit=3)
    asked = []

    def fetch(phase: Phase, n: int) -> list[int]:
        asked.append((phase.has_fitness, n))
        return [1, 2] if phase.has_fitness else [3, 4, 5][:n]

    assert listing.collect(fetch) == ([1, 2, 3], True)
    assert asked == [(True, 4), (False, 2)]
    assert plan(limit=5).collect(lambda phase, n: [1, 2]) == ([1, 2], False)


def test_next_cursor_points_after_the_last_record():
    listing = plan("-fitness")
    records = [{"fitness": 3.0, "index": 1}, {"fitness": 2.0, "index": 0}]
    assert listing.next_cursor(records, more=True) == eval_cursor("-fitness", 2.0, 0)
    assert listing.next_cursor(records, more=False) is None


def test_unknown_sorts_and_forged_cursors_are_refused():
    with pytest.raises(InvalidArgument):
        plan("name")
    with pytest.raises(InvalidArgument):
        plan(cursor="garbage!")

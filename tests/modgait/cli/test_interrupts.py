"""modgait/cli/interrupts.py: a Ctrl-C that Python drops is raised at the block's end."""

from __future__ import annotations

import sys
import threading

import pytest

from modgait.cli.interrupts import dropped_interrupts_noted, interrupts_kept


@pytest.fixture
def reported(monkeypatch):
    """What reaches the unraisable hook in place when the block starts (Python's prints
    "Exception ignored" and a traceback)."""
    seen: list[type[BaseException]] = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: seen.append(u.exc_type))
    return seen


def test_a_dropped_interrupt_is_raised_at_the_blocks_end_and_not_printed(reported, drop_in_finaliser):
    after = []
    with pytest.raises(KeyboardInterrupt), interrupts_kept():
        drop_in_finaliser(KeyboardInterrupt())
        after.append("the block went on")  # Python dropped it: nothing stopped the block
    assert after == ["the block went on"] and reported == []


def test_other_dropped_exceptions_are_reported_as_before(reported, drop_in_finaliser):
    with interrupts_kept():
        drop_in_finaliser(ValueError("in a finaliser"))
    assert reported == [ValueError]


def test_a_dropped_interrupt_wins_over_the_failure_it_caused(reported, drop_in_finaliser):
    with pytest.raises(KeyboardInterrupt) as info, interrupts_kept():
        drop_in_finaliser(KeyboardInterrupt())
        raise ModuleNotFoundError("the import fell back and missed")
    assert isinstance(info.value.__cause__, ModuleNotFoundError)


def test_without_a_drop_exceptions_pass_unchanged(reported):
    with pytest.raises(ModuleNotFoundError), interrupts_kept():
        raise ModuleNotFoundError("nothing to do with Ctrl-C")
    with pytest.raises(KeyboardInterrupt), interrupts_kept():
        raise KeyboardInterrupt
    assert reported == []


def test_the_hook_in_place_is_put_back_unless_the_block_set_its_own(reported):
    before = sys.unraisablehook
    with interrupts_kept():
        pass
    assert sys.unraisablehook is before

    def own(unraisable):
        pass

    with dropped_interrupts_noted(lambda: None):
        sys.unraisablehook = own
    assert sys.unraisablehook is own


def test_outside_the_main_thread_nothing_is_kept(reported):
    hooks = []

    def body():
        with interrupts_kept():
            hooks.append(sys.unraisablehook)

    thread = threading.Thread(target=body)
    thread.start()
    thread.join(timeout=10)
    assert hooks == [sys.unraisablehook]

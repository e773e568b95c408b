"""modgait/cli/interrupts.py: a Ctrl-C that Python drops is raised at the block's end."""

from __future__ import annotations

import signal
import threading

import pytest

from modgait.cli.interrupts import interrupts_kept


class _DropsTheInterrupt:
    def __del__(self) -> None:
        signal.raise_signal(signal.SIGINT)  # the handler runs here, inside __del__: dropped


@pytest.fixture
def terminal_sigint():
    """Python's own Ctrl-C handler, as a terminal gives it (a test run started in the
    background inherits SIGINT ignored)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # the drop itself
def test_a_dropped_interrupt_is_raised_at_the_blocks_end(terminal_sigint):
    after = []
    with pytest.raises(KeyboardInterrupt), interrupts_kept():
        _DropsTheInterrupt()  # collected at once
        after.append("the block went on")  # Python dropped it: nothing stopped the block
    assert after == ["the block went on"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_an_interrupt_in_the_block_propagates_as_usual(terminal_sigint):
    with pytest.raises(KeyboardInterrupt), interrupts_kept():
        signal.raise_signal(signal.SIGINT)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_handler_the_block_sets_stays(terminal_sigint):
    def own(signum, frame):
        pass

    with interrupts_kept():
        signal.signal(signal.SIGINT, own)
    assert signal.getsignal(signal.SIGINT) is own


def test_ignored_ctrl_c_stays_ignored():
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with interrupts_kept():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            signal.raise_signal(signal.SIGINT)  # ignored: nothing raised
    finally:
        signal.signal(signal.SIGINT, previous)


def test_outside_the_main_thread_nothing_is_installed(terminal_sigint):
    seen = []

    def body():
        with interrupts_kept():
            seen.append(signal.getsignal(signal.SIGINT))

    thread = threading.Thread(target=body)
    thread.start()
    thread.join(timeout=10)
    assert seen == [signal.default_int_handler]

"""The demo's Ctrl-C: an interrupt Python drops (raised inside a ``__del__``) is raised again
at the demo's next check, so the demo still stops with 130 instead of running to the end."""

import os
import signal
import time

import pytest

from modgait.cli.demo_cmd import _checked, _Interrupt


class _DropsTheInterrupt:
    def __del__(self) -> None:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)  # the handler runs here, inside __del__: Python prints and drops it


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # the drop itself
def test_an_interrupt_raised_inside_a_finaliser_is_raised_again_at_the_next_check():
    interrupt = _Interrupt()
    interrupt.install()
    try:
        _DropsTheInterrupt()  # collected at once: the KeyboardInterrupt is lost
        assert interrupt.raised and not interrupt.delivered
        seen = []
        with pytest.raises(KeyboardInterrupt):
            _checked(interrupt, seen.append)("generation 3")
        assert seen == []  # raised before the callback ran
    finally:
        interrupt.uninstall()


def test_once_the_demo_caught_it_later_interrupts_are_ignored_and_checks_pass():
    interrupt = _Interrupt()
    interrupt.install()
    try:
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)
        interrupt.delivered = True  # what the demo's handler does
        os.kill(os.getpid(), signal.SIGINT)  # a second Ctrl-C while stopping: ignored
        time.sleep(0.05)
        seen = []
        _checked(interrupt, seen.append)("generation 4")
        assert seen == ["generation 4"]
    finally:
        interrupt.uninstall()

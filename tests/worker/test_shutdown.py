"""worker/shutdown.py: how many stop requests a worker process has had, and when the next
signal abandons its trials (cold shutdown)."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator

import pytest
from modgait.worker.shutdown import ColdShutdown, Shutdown


class Forwards:
    """The supervisor's count of stop signals passed on to its children."""

    def __init__(self) -> None:
        self.value = 0

    def signal_child(self) -> None:
        self.value += 1
        os.kill(os.getpid(), signal.SIGUSR1)


@pytest.fixture
def on_usr1() -> Iterator[None]:
    previous = signal.getsignal(signal.SIGUSR1)
    yield
    signal.signal(signal.SIGUSR1, previous)


def direct() -> None:
    os.kill(os.getpid(), signal.SIGUSR1)


def test_a_signal_to_the_whole_group_is_one_request_in_a_child(on_usr1: None) -> None:
    # scancel / systemd: the child gets SIGTERM itself and once more from the supervisor
    forwards = Forwards()
    shutdown = Shutdown(forwarded=lambda: forwards.value)
    shutdown.install((signal.SIGUSR1,))
    direct()
    forwards.signal_child()
    assert shutdown.requested.is_set() and shutdown.stop_requests() == 1  # warm: no ColdShutdown
    # the other order (the supervisor was quicker) is the same one request
    shutdown = Shutdown(forwarded=lambda: forwards.value)
    forwards.value = 0
    shutdown.install((signal.SIGUSR1,))
    forwards.signal_child()
    direct()
    assert shutdown.stop_requests() == 1


def test_a_second_request_is_cold_however_it_comes(on_usr1: None) -> None:
    forwards = Forwards()
    shutdown = Shutdown(forwarded=lambda: forwards.value)
    shutdown.install((signal.SIGUSR1,))
    direct()
    forwards.signal_child()
    with pytest.raises(ColdShutdown):  # a second group-wide signal: the supervisor forwards again
        direct()
        forwards.signal_child()
    # two signals to the child alone (nothing forwarded) are two requests too
    shutdown = Shutdown(forwarded=lambda: 0)
    shutdown.install((signal.SIGUSR1,))
    direct()
    with pytest.raises(ColdShutdown):
        direct()


def test_a_process_without_supervisor_counts_signals(on_usr1: None) -> None:
    shutdown = Shutdown()
    shutdown.install((signal.SIGUSR1,))
    direct()
    assert shutdown.stop_requests() == 1
    with pytest.raises(ColdShutdown):
        direct()

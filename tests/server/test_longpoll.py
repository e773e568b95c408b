"""The long-poll primitive: woken by notifications, re-checks on a bounded backoff."""

from __future__ import annotations

import threading
import time

from modgait.server.longpoll import LongPollSlots, Notifier


def test_notify_wakes_waiter_promptly():
    notifier, box, calls = Notifier(), [], []

    def check():
        calls.append(1)
        return box[0] if box else None

    def later():
        time.sleep(0.3)
        box.append("ready")
        notifier.notify()

    threading.Thread(target=later).start()
    start = time.monotonic()
    assert notifier.wait_for(check, 60, min_poll_s=30, max_poll_s=30) == "ready"
    assert time.monotonic() - start < 10  # not the 30 s poll (bounds far from each other: no timing window)
    assert len(calls) <= 3  # no busy loop


def test_backoff_finds_changes_nobody_notified():
    notifier, box = Notifier(), []
    threading.Timer(0.3, lambda: box.append(1)).start()  # another process's write: no notify
    start = time.monotonic()
    assert notifier.wait_for(lambda: box[0] if box else None, 60, min_poll_s=0.05, max_poll_s=0.2) == 1
    assert time.monotonic() - start < 10  # found by a re-check long before the 60 s timeout


def test_times_out_with_few_checks():
    calls = []
    start = time.monotonic()
    assert Notifier().wait_for(lambda: calls.append(1), 1.0, min_poll_s=0.05, max_poll_s=0.4) is None
    assert 0.95 <= time.monotonic() - start < 10
    assert len(calls) <= 8  # 0.05, 0.1, 0.2, 0.4, 0.4 ... pauses


def test_the_last_pause_ends_at_the_timeout():
    start = time.monotonic()
    assert Notifier().wait_for(lambda: None, 1.0, min_poll_s=5, max_poll_s=5) is None
    assert 0.95 <= time.monotonic() - start < 4  # not the 5 s pause


def test_slots():
    slots = LongPollSlots(1)
    with slots.slot() as first:
        assert first and slots.waiting == 1
        with slots.slot() as second:
            assert not second
    assert slots.waiting == 0
    with LongPollSlots(None).slot() as unlimited:
        assert unlimited


def test_close_answers_a_waiter_now_and_later_waits_do_not_wait():
    notifier, answers = Notifier(), []
    waiter = threading.Thread(target=lambda: answers.append(notifier.wait_for(lambda: None, 60, min_poll_s=30, max_poll_s=30)))
    waiter.start()
    time.sleep(0.2)
    notifier.close()
    waiter.join(timeout=20)
    assert not waiter.is_alive() and answers == [None]  # not the 60 s timeout
    calls = []
    assert notifier.wait_for(lambda: calls.append(1), 60) is None and calls == [1]  # checked once, no wait

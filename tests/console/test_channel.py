"""The hand-over from the mission loop: the newest value only, the writer never waits."""

from __future__ import annotations

import threading
import time

from gcs.console.channel import LatestValue
from gcs.console.server import Client


def test_a_reader_gets_the_newest_value_once_and_missed_ones_are_counted() -> None:
    ch: LatestValue[int] = LatestValue()
    assert ch.take() is None
    for k in range(5):
        ch.put(k)
    assert ch.take() == 4
    assert ch.take() is None
    assert ch.replaced == 4
    assert ch.peek() == 4


def test_the_writer_does_not_wait_for_a_reader_that_holds_what_it_took() -> None:
    ch: LatestValue[list[int]] = LatestValue()
    stop = threading.Event()

    def slow_reader() -> None:
        while not stop.is_set():
            v = ch.take()
            if v is not None:
                time.sleep(0.05)  # a slow browser's frame being built and sent

    t = threading.Thread(target=slow_reader)
    t.start()
    try:
        worst = 0.0
        for k in range(2000):
            t0 = time.perf_counter()
            ch.put([k])
            worst = max(worst, time.perf_counter() - t0)
    finally:
        stop.set()
        t.join()
    assert worst < 0.02  # the lock is held for an assignment, never for the reader's work
    assert ch.replaced > 1000


def test_a_browser_that_has_not_sent_its_frame_loses_it_to_the_next() -> None:
    c = Client()
    c.give("a")
    c.give("b")
    c.give("c")
    assert c.slot == "c" and c.dropped == 2

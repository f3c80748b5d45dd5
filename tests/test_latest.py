"""The one-slot hand-over between the camera callback and the perception stages."""
import threading
import time

import pytest

from croprow_perception.ros.latest import LatestSlot

pytestmark = [pytest.mark.unit]


def test_the_newest_item_wins_and_the_replaced_ones_are_counted():
    slot = LatestSlot()
    for i in range(3):
        slot.put(i)
    assert slot.take(timeout=0) == 2
    assert (slot.received, slot.dropped) == (3, 2)
    assert slot.take(timeout=0) is None


def test_a_producer_waits_until_its_item_was_taken():
    slot = LatestSlot()
    assert slot.wait_empty(timeout=0)  # nothing in it
    slot.put("frame")
    assert not slot.wait_empty(timeout=0.05)  # nobody took it
    taker = threading.Timer(0.05, slot.take)
    taker.start()
    assert slot.wait_empty(timeout=10)
    taker.join()


def test_closing_releases_a_waiting_producer():
    slot = LatestSlot()
    slot.put("frame")
    threading.Timer(0.05, slot.close).start()
    t0 = time.monotonic()
    assert slot.wait_empty(timeout=30) is False  # the item is still there
    assert slot.closed and time.monotonic() - t0 < 20  # woken by close, not by the time-out

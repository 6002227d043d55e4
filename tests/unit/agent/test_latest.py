"""agent.node.Latest: the odometry's hand-over from Zenoh's callback thread to the loop."""

from __future__ import annotations

import threading
import time

from agent.node import Latest


def test_the_latest_item_wins_and_an_empty_box_times_out() -> None:
    box: Latest[int] = Latest()
    t0 = time.monotonic()
    assert box.get(0.05) is None
    assert time.monotonic() - t0 >= 0.04  # it waited (the lock's timeout, not a busy loop)
    for i in range(3):
        box.put(i)
    assert box.get(0.0) == 2
    assert box.get(0.0) is None  # the older ones went with it
    box.put(7)
    box.clear()
    assert box.get(0.0) is None


def test_every_put_from_another_thread_wakes_the_consumer_and_none_is_lost() -> None:
    """A consumer that gets after each put (lockstep: one odometry per tick) sees every item:
    the last one put is never left in the box behind a lock that stays held."""
    box: Latest[int] = Latest()
    got: list[int] = []
    n = 2000
    ack = threading.Semaphore(0)

    def consume() -> None:
        while len(got) < n:
            item = box.get(2.0)
            if item is not None:
                got.append(item)
                ack.release()

    consumer = threading.Thread(target=consume)
    consumer.start()
    for i in range(n):
        box.put(i)
        assert ack.acquire(timeout=2.0), f"item {i} was not delivered"
    consumer.join(timeout=5.0)
    assert got == list(range(n))

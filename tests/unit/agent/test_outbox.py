"""The agent's phased outbox (realtime): held messages go out at their phase, or at once when
the next tick comes first, and the neighbours' Peers are read once, at the reading phase."""

from __future__ import annotations

import math

import pytest

from agent.outbox import PUBLISH_PHASE, READ_PHASE, PhasedOutbox


class Recorder:
    """A publisher stand-in that records what was put (the outbox only calls ``put``)."""

    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def put(self, payload: bytes) -> None:
        self.sent.append(payload)


DT_S = 0.02  # the shipped scenarios' control period (50 Hz)
SKEW_S = 0.004  # how far apart two agents' ticks may begin (wake-ups on a loaded machine)


def _schedule(began: float) -> tuple[float, float]:
    """(when the Peer goes out, when the neighbours' are read) for an agent whose tick began at
    ``began``: its outbox held as agent.node holds it, a clock walked through the loop's waits."""
    pub, box = Recorder(), PhasedOutbox()
    box.hold(began + PUBLISH_PHASE * DT_S, [(pub, b"peer")], read_due=began + READ_PHASE * DT_S)
    sent_at = read_at = math.nan
    now = began
    while now < began + DT_S:
        box.flush(now)
        if pub.sent and math.isnan(sent_at):
            sent_at = now
        if box.take_read(now):
            read_at = now
        now += max(box.wait_s(now, DT_S), 1e-6)  # 1 µs: past a due time that rounding missed
    return sent_at, read_at


@pytest.mark.parametrize("skew_s", [0.0, 0.001, SKEW_S, -SKEW_S])
def test_within_the_period_every_peer_is_out_before_a_neighbour_reads(skew_s: float) -> None:
    """Two agents whose ticks begin ``skew_s`` apart: each publishes its Peer after its tick
    began and reads the other's after that Peer went out, both within the period."""
    a_began, b_began = 10.0, 10.0 + skew_s
    (a_sent, a_read), (b_sent, b_read) = _schedule(a_began), _schedule(b_began)
    assert a_began < a_sent < a_read < a_began + DT_S
    assert b_began < b_sent < b_read < b_began + DT_S
    assert a_sent < b_read and b_sent < a_read


def test_held_messages_go_at_their_phase_and_not_before() -> None:
    pub, box = Recorder(), PhasedOutbox()
    box.hold(10.0, [(pub, b"peer"), (pub, b"tel")], read_due=10.5)
    box.flush(9.999)
    assert pub.sent == []
    assert box.wait_s(9.9, 0.2) == pytest.approx(0.1)  # until the publishing phase
    box.flush(10.0)
    assert pub.sent == [b"peer", b"tel"]  # in the order given
    box.flush(11.0)
    assert pub.sent == [b"peer", b"tel"]  # once


def test_after_publishing_the_loop_wakes_for_the_reading_then_not_again() -> None:
    pub, box = Recorder(), PhasedOutbox()
    box.hold(10.0, [(pub, b"peer")], read_due=10.5)
    box.flush(10.0)
    assert box.wait_s(10.2, 0.2) == pytest.approx(0.2)
    assert box.wait_s(10.4, 0.2) == pytest.approx(0.1)
    assert not box.take_read(10.49)
    assert box.take_read(10.5)
    assert not box.take_read(10.6)  # once a tick
    assert box.wait_s(10.6, 0.2) == 0.2  # nothing due: the longest wait


def test_a_new_hold_sends_what_is_still_held() -> None:
    """The next odometry came before the phase: the last tick's messages go at once."""
    pub, box = Recorder(), PhasedOutbox()
    box.hold(10.0, [(pub, b"old")], read_due=10.5)
    box.hold(10.02, [(pub, b"new")], read_due=10.52)
    assert pub.sent == [b"old"]
    assert box.read_due == 10.52


def test_past_due_gives_no_negative_wait_and_no_reading_by_default() -> None:
    pub, box = Recorder(), PhasedOutbox()
    box.hold(10.0, [(pub, b"x")])
    assert box.wait_s(12.0, 0.2) == 0.0
    assert box.read_due == math.inf and not box.take_read(1e9)

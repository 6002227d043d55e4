"""A neighbour's Peers kept by tick, whatever order its cells' channels deliver them in."""

from __future__ import annotations

import itertools

import pytest

from agent.node import PEER_REORDER_TICKS, keep_newest
from swarm.messages import Peer


def _peer(tick: int, rid: int = 3) -> Peer:
    return Peer(
        t_s=tick * 0.02, tick=tick, id=rid, x_m=0.1 * tick, y_m=0.0,
        vx_mps=0.2, vy_mps=0.0, ax_mps2=0.0, ay_mps2=0.0, radius_m=0.15,
    )  # fmt: skip


def _fold(ticks: tuple[int, ...]) -> tuple[int | None, int]:
    held = None
    for t in ticks:
        held = keep_newest(held, _peer(t))
    assert held is not None
    prev, latest = held
    return (None if prev is None else prev.tick), latest.tick


@pytest.mark.parametrize("ticks", list(itertools.permutations((10, 11, 12))))
def test_any_arrival_order_keeps_the_two_newest(ticks: tuple[int, ...]) -> None:
    """A robot crossing a cell border sends t − 1 and t on two keys: drained in either order,
    the previous and latest are the two highest ticks (what lockstep waits on)."""
    assert _fold(ticks) == (11, 12)


def test_duplicates_and_older_ones_change_nothing() -> None:
    assert _fold((11, 12, 12, 11, 9)) == (11, 12)
    assert _fold((12, 12)) == (None, 12)


def test_a_restarted_clock_is_taken_as_new() -> None:
    """A sender whose ticks start again (a new world, a restarted adapter) is not stuck on
    its old, higher tick; a reordering window's worth older is still a straggler."""
    assert _fold((500, 501, 2)) == (501, 2)
    assert _fold((500, 501, 2, 3)) == (2, 3)
    assert _fold((500, 501 + PEER_REORDER_TICKS, 501)) == (501, 501 + PEER_REORDER_TICKS)

"""swarm.counters: counts, the once-per-key WARNING, and refusal of unknown names."""

from __future__ import annotations

import logging

import pytest

from swarm.counters import COUNTERS, Counters


def test_counts_and_snapshot_lists_every_counter() -> None:
    c = Counters(logging.getLogger("t"))
    c.count("implausible", "swarm/robot/1/peer", "x_m out of the arena")
    c.count("implausible", "swarm/robot/1/peer", n=2)
    assert c["implausible"] == 3
    snap = c.snapshot()
    assert set(snap) == set(COUNTERS) and snap["implausible"] == 3 and snap["decode_errors"] == 0


def test_logs_first_of_each_key_then_rate_limited(caplog: pytest.LogCaptureFixture) -> None:
    c = Counters(logging.getLogger("t"), period_s=3600.0)
    with caplog.at_level(logging.WARNING, logger="t"):
        for _ in range(100):
            c.count("spoofed_commands", "robot 1", "no claim token")
        c.count("spoofed_commands", "robot 2", "no claim token")
    lines = [r.getMessage() for r in caplog.records]
    assert lines == [
        "spoofed_commands robot 1: no claim token (1 so far)",
        "spoofed_commands robot 2: no claim token (101 so far)",
    ]


def test_unknown_counter_is_refused() -> None:
    with pytest.raises(KeyError, match="unknown counter 'implausable'"):
        Counters(logging.getLogger("t")).count("implausable")

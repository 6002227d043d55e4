"""swarm.counters: counts, the once-per-key WARNING, and refusal of unknown names."""

from __future__ import annotations

import logging

import pytest

from swarm.counters import COUNTERS, DROPPED, Counters, ReportedCounts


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


def test_nonzero_is_rebuilt_only_after_a_count() -> None:
    c = Counters(logging.getLogger("t"))
    empty = c.nonzero()
    assert empty == {} and c.nonzero() is empty  # the same dict every tick of a good run
    c.count("overruns")
    assert c.nonzero() == {"overruns": 1} and c.nonzero() is c.nonzero()


def test_dropped_names_are_counters() -> None:
    assert set(DROPPED) <= set(COUNTERS)


def test_reported_counts_keep_the_last_report_and_add_a_restarted_agents() -> None:
    r = ReportedCounts()
    r.update(0, {"decode_errors": 2})
    r.update(0, {"decode_errors": 5, "implausible": 1})
    r.update(3, {})
    assert r.snapshot()["0"] == {**dict.fromkeys(COUNTERS, 0), "decode_errors": 5, "implausible": 1}
    assert r.snapshot()["3"] == dict.fromkeys(COUNTERS, 0)
    # Robot 0's agent restarts and counts from zero: its predecessor's counts stay.
    r.update(0, {})
    r.update(0, {"decode_errors": 1})
    assert r.snapshot()["0"]["decode_errors"] == 6 and r.snapshot()["0"]["implausible"] == 1
    # A name this build does not know (a newer agent) is not in the snapshot.
    r.update(1, {"a_newer_counter": 4})
    assert r.snapshot()["1"] == dict.fromkeys(COUNTERS, 0)
    assert list(r.snapshot()) == ["0", "1", "3"]

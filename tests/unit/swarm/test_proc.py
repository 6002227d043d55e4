"""Process plumbing shared by every node: the log format and --log-level, stopping, publishers."""

from __future__ import annotations

import argparse
import datetime
import logging
import os
import signal

import pytest
import zenoh

from swarm.proc import (
    EXIT_MEANING,
    LOG_FORMAT,
    LOG_LINE,
    LOG_TIME_FORMAT,
    Exit,
    add_log_arguments,
    setup_logging,
    stop_on_signals,
)
from swarm.session import publisher_options


def test_a_logged_line_parses_back_to_its_time_node_level_and_message() -> None:
    record = logging.LogRecord(
        "world", logging.WARNING, __file__, 1, "robot %d stopped", (3,), None
    )
    line = logging.Formatter(LOG_FORMAT.format(node="world")).format(record)
    m = LOG_LINE.match(line)
    assert m is not None, line
    assert (m["node"], m["level"], m["message"]) == ("world", "WARNING", "robot 3 stopped")
    when = datetime.datetime.strptime(m["time"], LOG_TIME_FORMAT).timestamp()
    assert abs(when - record.created) < 1e-3 + 1e-6  # millisecond resolution


def test_log_level_flag_sets_the_root_level(monkeypatch: pytest.MonkeyPatch) -> None:
    p = argparse.ArgumentParser()
    add_log_arguments(p)
    assert p.parse_args([]).log_level == "info"
    root = logging.getLogger()
    monkeypatch.setattr(root, "handlers", [])  # basicConfig acts only on a bare root logger
    monkeypatch.setattr(root, "level", root.level)
    setup_logging("agent", p.parse_args(["--log-level", "debug"]).log_level)
    assert root.level == logging.DEBUG
    assert root.handlers[0].formatter is not None
    assert root.handlers[0].formatter._fmt == LOG_FORMAT.format(node="agent")
    with pytest.raises(SystemExit):
        p.parse_args(["--log-level", "loud"])


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_sets_the_stop_flag_and_a_second_one_is_not_caught(sig: int) -> None:
    saved = signal.getsignal(sig)
    try:
        stop = stop_on_signals()
        assert not stop.is_set()
        os.kill(os.getpid(), sig)
        assert stop.wait(1.0)
        assert signal.getsignal(sig) == signal.SIG_DFL  # the next one ends the process
    finally:
        signal.signal(sig, saved)


@pytest.mark.parametrize(
    ("lockstep", "congestion"),
    [(True, zenoh.CongestionControl.BLOCK), (False, zenoh.CongestionControl.DROP)],
)
def test_publisher_options_block_only_in_lockstep(
    lockstep: bool, congestion: zenoh.CongestionControl
) -> None:
    opts = publisher_options(lockstep=lockstep)
    assert opts == {"congestion_control": congestion, "reliability": zenoh.Reliability.RELIABLE}


def test_every_exit_status_has_its_meaning() -> None:
    assert list(EXIT_MEANING) == list(Exit)  # the CLI reference lists them in this order
    assert all(meaning.strip() for meaning in EXIT_MEANING.values())

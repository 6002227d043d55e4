"""Process plumbing shared by every node: the log format, its parser and --log-level."""

from __future__ import annotations

import argparse
import datetime
import logging

import pytest

from swarm.proc import (
    LOG_FORMAT,
    LOG_LINE,
    LOG_TIME_FORMAT,
    add_log_arguments,
    setup_logging,
)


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

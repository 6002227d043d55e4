"""What every node process shares: exit codes, logging, signal handling and rate-limited
warnings."""

from __future__ import annotations

import argparse
import logging
import math
import re
import signal
import sys
import threading
import time
from enum import IntEnum


class Exit(IntEnum):
    """The exit status of every command and node (README, "Exit status")."""

    OK = 0
    FAILED = 1  # ran, but could not do its job (e.g. the world's agents never joined)
    BAD_INPUT = 2  # scenario file, arguments, a missing optional dependency
    NO_ROUTER = 3  # the Zenoh session could not be opened
    JOIN_REFUSED = 4  # world/join refused the robot (or nobody answered)
    INTERRUPTED = 130  # Ctrl-C or SIGTERM (128 + SIGINT, the shell's convention)


# What each status means to a user; the CLI reference is generated from this.
EXIT_MEANING: dict[Exit, str] = {
    Exit.OK: "success",
    Exit.FAILED: "failed (a process of the run died, or a node could not do its job)",
    Exit.BAD_INPUT: "bad input (scenario file, arguments, a missing optional dependency)",
    Exit.NO_ROUTER: "no router reachable",
    Exit.JOIN_REFUSED: "join refused",
    Exit.INTERRUPTED: "interrupted (Ctrl-C or SIGTERM)",
}


# --- logging: one format for every node, which tests and log readers parse ---------------------

LOG_LEVELS = ("debug", "info", "warning", "error")
DEFAULT_LOG_LEVEL = "info"
LOG_FORMAT = "%(asctime)s {node} %(levelname)s %(message)s"
# What %(asctime)s writes (local wall time to the millisecond), for datetime.strptime ...
LOG_TIME_FORMAT = "%Y-%m-%d %H:%M:%S,%f"
# ... and a line of LOG_FORMAT: its time, node name, level and message.
LOG_LINE = re.compile(
    r"^(?P<time>\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3}) (?P<node>\S+) "
    r"(?P<level>[A-Z]+) (?P<message>.*)$"
)


def add_log_arguments(p: argparse.ArgumentParser) -> None:
    """``--log-level`` (every node has it)."""
    p.add_argument(
        "--log-level",
        choices=LOG_LEVELS,
        default=DEFAULT_LOG_LEVEL,
        help=f"least severe log messages shown (default {DEFAULT_LOG_LEVEL})",
    )


def setup_logging(node: str, level: str = DEFAULT_LOG_LEVEL) -> None:
    """Log to stderr in :data:`LOG_FORMAT`, naming ``node``, from ``level`` up (once per
    process: a later call, e.g. a second node run in the same test process, changes nothing)."""
    logging.basicConfig(level=level.upper(), format=LOG_FORMAT.format(node=node))


# --- stopping ------------------------------------------------------------------------------------


def stop_on_signals() -> threading.Event:
    """How every node stops: SIGINT and SIGTERM set the returned flag, which the node's loop
    polls, so it leaves through its ``with`` blocks (Zenoh session closed, record finished,
    robot sent a zero command). A second signal ends the process at once (the default action
    is restored), for a clean stop that hangs. A node whose job a signal cuts short (the world,
    an agent) then exits :attr:`Exit.INTERRUPTED`; one that a signal is the normal end of (a
    router, the hardware adapter, a dashboard) exits :attr:`Exit.OK`."""
    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        stop.set()
        signal.signal(signum, signal.SIG_DFL)

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    return stop


# Set by the handler below: a loop that polls it (the launcher's) still ends when the
# KeyboardInterrupt itself was lost, e.g. raised while a library call swallowed it.
INTERRUPTED = threading.Event()


def sigterm_as_interrupt() -> None:
    """For the applications on the roof (``swarm run``, the benchmarks), not for nodes: make
    SIGTERM end the process like Ctrl-C, a KeyboardInterrupt that unwinds the nested ``with``
    blocks of the launcher and the in-process runner (children stopped, record finished) without
    each of them polling a flag. SIGINT goes through the same handler, which also sets
    :data:`INTERRUPTED`."""
    signal.signal(signal.SIGTERM, _interrupt)
    signal.signal(signal.SIGINT, _interrupt)


def _interrupt(signum: int, frame: object) -> None:
    INTERRUPTED.set()
    raise KeyboardInterrupt


class RateLimitedLog:
    """Log a problem once per key per second (DESIGN.md: dropped, counted, logged once)."""

    def __init__(self, logger: logging.Logger, *, period_s: float = 1.0) -> None:
        self._log = logger
        self._period_s = period_s
        self._last: dict[str, float] = {}

    def warn(self, key: str, msg: str) -> None:
        now = time.monotonic()
        if now - self._last.get(key, -math.inf) >= self._period_s:
            self._last[key] = now
            self._log.warning("%s: %s", key, msg)


# Python hands the GIL from a busy thread to a waiting one only every switch interval (5 ms by
# default). A node's Zenoh callbacks run on Zenoh's threads and need the GIL: with the default,
# a command arriving while the world's loop publishes may wait that long, a large part of the
# odom → cmd_vel latency. 0.2 ms keeps that wait well under a millisecond for the cost of more
# frequent (cheap) GIL hand-offs.
REALTIME_SWITCH_INTERVAL_S = 0.0002


def realtime_gil() -> None:
    """Shorten the GIL switch interval in a realtime node (see above)."""
    sys.setswitchinterval(REALTIME_SWITCH_INTERVAL_S)

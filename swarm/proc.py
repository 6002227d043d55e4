"""What every node process shares: signal handling and rate-limited warnings."""

from __future__ import annotations

import logging
import math
import signal
import time


def sigterm_as_interrupt() -> None:
    """Make SIGTERM end the process like Ctrl-C: KeyboardInterrupt unwinds the ``with`` blocks,
    so every Zenoh session is closed and every record finished (Python as PID 1, or under a
    launcher, would otherwise die without cleaning up)."""
    signal.signal(signal.SIGTERM, _interrupt)


def _interrupt(signum: int, frame: object) -> None:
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

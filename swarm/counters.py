"""Named event counters of one process: what it dropped, refused or braked for, and why.

Every node (world, agent, hardware adapter, dashboard) keeps one :class:`Counters`. Counting an
event logs it at WARNING the first time its (counter, key) pair is seen, then at most once per
``period_s`` for that pair (DESIGN.md: dropped, counted, logged once per key per second), so a
flood is visible without drowning the log. The names and their meanings are :data:`COUNTERS`,
the one list that the summary, the report and the docs read.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Mapping

# name → what one count means. Add names here, never ad hoc: a counter that is not listed is
# refused (a typo would otherwise count into a name that no summary reports).
COUNTERS: Mapping[str, str] = {
    "decode_errors": "a malformed message (not msgpack, a wrong type, NaN, a wrong shape) dropped",
    "implausible": "a well-formed message outside physical bounds (position, speed, stamp, id) "
    "dropped",
    "spoofed_commands": "a command for a robot from a session that did not claim it, dropped",
    "step_faults": "a control step that produced a non-finite value or raised: braked instead",
    "stale_brakes": "a control step whose inputs were older than the staleness bound: braked",
    "overruns": "a control step that took longer than its control period",
    "late_ticks": "a world tick that started later than one control period behind schedule",
    "stale_commands": "a command whose stamp was too far behind the current tick: robot braked",
    "commanded_excess": "a command beyond the robot's limits (clamped by the base before use)",
}


class Counters:
    """Thread-safe named counts, each logged at WARNING on its first occurrence (see module)."""

    def __init__(self, logger: logging.Logger, *, period_s: float = 1.0) -> None:
        self._log = logger
        self._period_s = period_s
        self._counts: dict[str, int] = dict.fromkeys(COUNTERS, 0)
        self._last_log: dict[tuple[str, str], float] = {}
        self._lock = threading.Lock()

    def count(self, name: str, key: str = "", why: str = "", *, n: int = 1) -> None:
        """Add ``n`` to counter ``name``; ``key`` (a key expression, a robot) and ``why`` go to
        the log line, which is rate-limited per (name, key)."""
        if name not in self._counts:
            raise KeyError(f"unknown counter {name!r}: add it to swarm.counters.COUNTERS")
        now = time.monotonic()
        with self._lock:
            self._counts[name] += n
            total = self._counts[name]
            last = self._last_log.get((name, key), -math.inf)
            due = now - last >= self._period_s
            if due:
                self._last_log[(name, key)] = now
        if due:
            where = f" {key}" if key else ""
            self._log.warning("%s%s: %s (%d so far)", name, where, why or COUNTERS[name], total)

    def __getitem__(self, name: str) -> int:
        with self._lock:
            return self._counts[name]

    def snapshot(self) -> dict[str, int]:
        """Every counter's value now (all of :data:`COUNTERS`, zeros included)."""
        with self._lock:
            return dict(self._counts)

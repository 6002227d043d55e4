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
    "peer_waits": "lockstep: a neighbour's Peer of the previous tick that did not come within "
    "the wait: the step used an older one (the run may not reproduce)",
    "fallbacks": "a tick whose QP was infeasible or failed: the agent applied its braking fallback",
    "watchdog_stops": "a robot stopped because its last command was older than the watchdog",
    "liveliness_stops": "a robot stopped at once because its agent's liveliness token went away",
    "hold_stops": "a robot-tick held at rest: its last command was older than --hold-max-s",
    "mapping_errors": "a ROS 2 message the hardware adapter could not map (bad frame or values)",
}
# The counters whose one count is one message received and not acted upon: their sum over the
# run's processes is the summary's ``dropped_messages``.
DROPPED: tuple[str, ...] = (
    "decode_errors",
    "implausible",
    "spoofed_commands",
    "stale_commands",
    "mapping_errors",
)


# Log keys remembered for rate limiting: a hostile client putting on ever new key expressions
# (robot/123456/peer, ...) must not grow a node's memory; past this, new keys share one line.
MAX_LOG_KEYS = 1024
OTHER_KEYS = "(other keys)"


class Counters:
    """Thread-safe named counts, each logged at WARNING on its first occurrence (see module)."""

    def __init__(self, logger: logging.Logger, *, period_s: float = 1.0) -> None:
        self._log = logger
        self._period_s = period_s
        self._counts: dict[str, int] = dict.fromkeys(COUNTERS, 0)
        self._last_log: dict[tuple[str, str], float] = {}
        self._nonzero: dict[str, int] | None = {}
        self._lock = threading.Lock()

    def count(
        self, name: str, key: str = "", why: str = "", *, n: int = 1, log: bool = True
    ) -> None:
        """Add ``n`` to counter ``name``; ``key`` (a key expression, a robot) and ``why`` go to
        the log line, which is rate-limited per (name, key). ``log=False``: the caller logs
        the event its own way (the first refused command of each source, swarm.join)."""
        if name not in self._counts:
            raise KeyError(f"unknown counter {name!r}: add it to swarm.counters.COUNTERS")
        now = time.monotonic()
        with self._lock:
            self._counts[name] += n
            self._nonzero = None
            total = self._counts[name]
            if not log:
                return
            if (name, key) not in self._last_log and len(self._last_log) >= MAX_LOG_KEYS:
                key = OTHER_KEYS
            last = self._last_log.get((name, key), -math.inf)
            due = now - last >= self._period_s
            if due:
                self._last_log[(name, key)] = now
        if due:
            where = f" {key}" if key else ""
            self._log.warning("%s%s: %s (%d so far)", name, where, why or COUNTERS[name], total)

    def __getitem__(self, name: str) -> int:
        with self._lock:
            if name not in self._counts:
                raise KeyError(f"unknown counter {name!r}: add it to swarm.counters.COUNTERS")
            return self._counts[name]

    def snapshot(self) -> dict[str, int]:
        """Every counter's value now (all of :data:`COUNTERS`, zeros included)."""
        with self._lock:
            return dict(self._counts)

    def nonzero(self) -> dict[str, int]:
        """The counters that are not zero: what a node sends in its Telemetry each tick. The
        dict is rebuilt only after a count (a good run sends the same empty dict every tick);
        do not change it."""
        cached = self._nonzero  # one attribute read, atomic: no lock on the per-tick path
        if cached is not None:
            return cached
        with self._lock:
            if self._nonzero is None:
                self._nonzero = {k: v for k, v in self._counts.items() if v}
            return self._nonzero


class ReportedCounts:
    """What each robot's agent reported of its counters (cumulative, in its Telemetry), kept by
    the world for the run's summary.

    The latest report of each robot stays after its agent left or died. An agent restarted for
    the same robot counts from zero again: a report lower than the last one for any name starts
    a new process, and what the previous ones counted is kept on top. Names this build does not
    know (a newer agent) are ignored: the summary has the names of :data:`COUNTERS`.
    """

    def __init__(self) -> None:
        self._latest: dict[int, Mapping[str, int]] = {}
        self._before: dict[int, dict[str, int]] = {}  # counted by earlier agents of the robot

    def update(self, robot: int, counts: Mapping[str, int]) -> None:
        """Robot ``robot``'s agent reports ``counts`` (its non-zero counters); cheap when
        nothing changed (the same dict, or an equal one, every tick)."""
        last = self._latest.get(robot)
        if last is counts or last == counts:
            return
        if last is not None and any(counts.get(k, 0) < v for k, v in last.items()):
            before = self._before.setdefault(robot, {})
            for k, v in last.items():
                before[k] = before.get(k, 0) + v
        self._latest[robot] = counts

    def snapshot(self) -> dict[str, dict[str, int]]:
        """Robot id (as a string, a JSON key) → every counter of :data:`COUNTERS`, for each
        robot whose agent ever reported."""
        out = {}
        for robot in sorted(self._latest):
            latest, before = self._latest[robot], self._before.get(robot, {})
            out[str(robot)] = {k: latest.get(k, 0) + before.get(k, 0) for k in COUNTERS}
        return out

"""The agent's phased outbox: a step's Peer and telemetry held until a common phase of the
control period (realtime), and the moment to read the neighbours' Peers."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

# Realtime: a step's Peer and telemetry are published at this fraction of the control period
# after the tick began (PhasedOutbox), the same moment for every agent.
PUBLISH_PHASE = 0.5
# Realtime: the neighbours' Peers (sent at PUBLISH_PHASE) are decoded at this fraction of the
# period, while the agent would otherwise wait, so that the next tick's path from odometry to
# command holds the step and the few Peers that came in later, not all of them.
READ_PHASE = 0.75


@dataclass
class PhasedOutbox:
    """A step's messages held until a common phase of the control period, and the moment to
    read the neighbours' (realtime).

    Every agent's Peer goes to every other agent: N² deliveries a tick. Published as each agent
    finishes its step they reach a subscriber one by one, and each one wakes its Zenoh worker;
    published at the same moment by everyone (``due`` is the tick's start, from the odometry's
    Zenoh timestamp, plus a fixed phase) they arrive together and are read in a few batches,
    which costs a receiver several times less per message (docs/BENCHMARKS.md). Nothing is
    fresher either way: a neighbour reads Peers when its next tick begins, after the phase. The
    command is not held (the world waits for it), and the messages go out at once if the next
    odometry comes first.

    ``read_due`` is when the loop decodes the Peers that came in at that phase (``take_read``),
    instead of when the next odometry arrives: the same work, off the path from odometry to
    command (``swarm bench e2e --agents 20`` shows the gain).
    """

    pending: list[tuple[Any, bytes]] = field(default_factory=list)  # (publisher, payload)
    due: float = math.inf  # time.monotonic() at which they go
    read_due: float = math.inf  # time.monotonic() at which the neighbours' Peers are read

    def hold(
        self, due: float, messages: list[tuple[Any, bytes]], *, read_due: float = math.inf
    ) -> None:
        self.flush()
        self.pending, self.due, self.read_due = messages, due, read_due

    def wait_s(self, now: float, longest_s: float) -> float:
        """How long the loop may block before the held messages or the reading are due."""
        first = min(self.due if self.pending else math.inf, self.read_due)
        return min(longest_s, max(0.0, first - now))

    def flush(self, now: float = math.inf) -> None:
        """Publish what is held if it is due by ``now`` (by default: whatever is held)."""
        if self.pending and now >= self.due:
            for publisher, payload in self.pending:
                publisher.put(payload)
            self.pending, self.due = [], math.inf

    def take_read(self, now: float) -> bool:
        """True once, when the reading is due by ``now``."""
        if now >= self.read_due:
            self.read_due = math.inf
            return True
        return False

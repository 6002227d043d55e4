"""The ``world/join`` claim server: who drives which robot (the world and the hardware adapter).

An agent asks ``world/join`` for a robot (``want_id`` K, or None for any free one) and gets an
:class:`~swarm.messages.Assignment`. :class:`ClaimTable` is the pure decision — no Zenoh, no
clock of its own (the caller passes ``now_s``) — over the robots one server answers for:

* a robot is *taken* while its agent's liveliness token is present (:meth:`ClaimTable.agent_up`
  / :meth:`ClaimTable.agent_gone`), or for :data:`CLAIM_TIMEOUT_S` after it was granted and
  before that token showed up (an agent that never starts frees its robot again);
* ``want_id`` None gets the lowest free robot; a taken robot is refused, except to its token
  holder asking again (``rejoin``, after a world restart).

A server answers for every robot of the swarm (the world: ``serves_all``) or for some of them
only (a hardware adapter standing in for the world, for its own robot): such a server stays
silent about the others — another one may answer — and about an auto request it cannot grant.

:class:`JoinServer` is the queryable around a table: decode, decide under the node's lock,
reply with the node's Assignment.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import zenoh

from swarm.messages import Assignment, DecodeError, JoinRequest

CLAIM_TIMEOUT_S = 10.0  # a robot granted to an agent that never shows its token is freed again


@dataclass(frozen=True)
class Grant:
    robot: int


@dataclass(frozen=True)
class Refusal:
    error: str


Decision = Grant | Refusal | None  # None: not this server's to answer


class ClaimTable:
    """Which of ``robots`` are driven (tokens) or promised (recent grants); see the module."""

    def __init__(
        self,
        robots: Iterable[int],
        *,
        serves_all: bool,
        claim_timeout_s: float = CLAIM_TIMEOUT_S,
    ) -> None:
        self.robots = sorted(robots)
        self.serves_all = serves_all
        self.claim_timeout_s = claim_timeout_s
        self.live: set[int] = set()  # robots whose agent's token is present
        self._claims: dict[int, float] = {}  # robot → now_s of its grant, until its token comes

    def agent_up(self, robot: int) -> None:
        self.live.add(robot)
        self._claims.pop(robot, None)

    def agent_gone(self, robot: int) -> None:
        self.live.discard(robot)

    def taken(self, now_s: float) -> set[int]:
        """The robots driven or promised at ``now_s`` (expired promises are dropped)."""
        for robot, t_s in list(self._claims.items()):
            if now_s - t_s > self.claim_timeout_s:
                del self._claims[robot]
        return self.live | set(self._claims)

    def decide(self, want_id: int | None, *, rejoin: bool, now_s: float) -> Decision:
        """Grant, refuse or ignore a request; a grant is recorded as a claim at ``now_s``."""
        taken = self.taken(now_s)
        decision = self._decision(want_id, rejoin=rejoin, taken=taken)
        if isinstance(decision, Grant):
            self._claims[decision.robot] = now_s
        return decision

    def _decision(self, want_id: int | None, *, rejoin: bool, taken: set[int]) -> Decision:
        if want_id is None:
            free = [r for r in self.robots if r not in taken]
            if free:
                return Grant(free[0])
            n = len(self.robots)
            return Refusal(f"all {n} robots are driven already") if self.serves_all else None
        if want_id not in self.robots:
            if not self.serves_all:
                return None  # another robot's server answers for that one
            return Refusal(f"robot {want_id} does not exist (0..{len(self.robots) - 1})")
        if rejoin and want_id in self.live:
            return Grant(want_id)  # the token holder asks again (a restarted world)
        if want_id in taken:
            return Refusal(f"robot {want_id} is driven by another agent")
        return Grant(want_id)


class JoinServer:
    """The ``world/join`` queryable over a :class:`ClaimTable`.

    ``lock`` guards the table (the node's lock: its token callbacks change the table too);
    ``assignment(robot, error, request)`` builds the reply, outside the lock (robot None: a
    refusal); ``on_bad(why)`` counts and logs an undecodable request, which is refused."""

    def __init__(
        self,
        table: ClaimTable,
        *,
        lock: threading.Condition | threading.Lock,
        assignment: Callable[[int | None, str, JoinRequest | None], Assignment],
        on_bad: Callable[[str], None],
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.table = table
        self._lock = lock
        self._assignment = assignment
        self._on_bad = on_bad
        self._clock = clock

    def on_query(self, query: zenoh.Query) -> None:
        try:
            req = JoinRequest.decode(query.payload.to_bytes() if query.payload else b"")
        except DecodeError as exc:
            self._on_bad(str(exc))
            reply = self._assignment(None, f"bad request: {exc}", None)
            query.reply(query.key_expr, reply.encode())
            return
        with self._lock:
            decision = self.table.decide(req.want_id, rejoin=req.rejoin, now_s=self._clock())
        if decision is None:
            return
        if isinstance(decision, Grant):
            reply = self._assignment(decision.robot, "", req)
        else:
            reply = self._assignment(None, decision.error, req)
        query.reply(query.key_expr, reply.encode())

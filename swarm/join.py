"""The ``world/join`` claim server: who drives which robot (the world and the hardware adapter).

An agent asks ``world/join`` for a robot (``want_id`` K, or None for any free one) and gets an
:class:`~swarm.messages.Assignment`. :class:`ClaimTable` is the pure decision — no Zenoh, no
clock of its own (the caller passes ``now_s``) — over the robots one server answers for:

* a robot is *taken* while its agent's liveliness token is present (:meth:`ClaimTable.agent_up`
  / :meth:`ClaimTable.agent_gone`), or for :data:`CLAIM_TIMEOUT_S` after it was granted and
  before that token showed up (an agent that never starts frees its robot again);
* ``want_id`` None gets the lowest free robot; a taken robot is refused, except to its agent
  asking again (``rejoin``, after a world restart) with the claim token of its last grant.

Claim tokens (DESIGN.md: a robot obeys only the agent that claimed it): every grant carries a
random token (``Grant.token``, the Assignment's ``token``), which the agent sends in the Zenoh
attachment of every Cmd. The table keeps the token of each claimed robot and
:meth:`ClaimTable.accepts` a command only with it; the token is forgotten when the robot's
agent token goes (or its grant expires unused), and then no command moves the robot until a
new claim. A rejoin is granted only with the token held for the robot; a restarted server,
which holds none, adopts the token presented for a robot whose agent token is live (the
residual race of that adoption: docs/decisions.md, "Claim tokens"; ACL and TLS are the strong
layer).

A server answers for every robot of the swarm (the world: ``serves_all``) or for some of them
only (a hardware adapter standing in for the world, for its own robot): such a server stays
silent about the others — another one may answer — and about an auto request it cannot grant.

:class:`JoinServer` is the queryable around a table: decode, decide under the node's lock,
reply with the node's Assignment.
"""

from __future__ import annotations

import hmac
import logging
import secrets
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace

import zenoh

from swarm.messages import Assignment, DecodeError, JoinRequest
from swarm.proc import RateLimitedLog

CLAIM_TIMEOUT_S = 10.0  # a robot granted to an agent that never shows its token is freed again
TOKEN_BYTES = 16  # 128 random bits: not guessable at any rate a network allows


def new_token() -> str:
    """A fresh claim token: 32 hex digits from the OS's CSPRNG."""
    return secrets.token_hex(TOKEN_BYTES)


def well_formed(token: str) -> bool:
    """Whether ``token`` has the form of :func:`new_token` (what a server may adopt)."""
    return len(token) == 2 * TOKEN_BYTES and all(c in "0123456789abcdef" for c in token)


@dataclass(frozen=True)
class Grant:
    robot: int
    token: str = ""  # the claim token the agent must present with its commands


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
        token: Callable[[], str] = new_token,
    ) -> None:
        self.robots = sorted(robots)
        self.serves_all = serves_all
        self.claim_timeout_s = claim_timeout_s
        self.live: set[int] = set()  # robots whose agent's token is present
        self._claims: dict[int, float] = {}  # robot → now_s of its grant, until its token comes
        self._tokens: dict[int, str] = {}  # robot → the claim token of its current grant
        self._new_token = token

    def agent_up(self, robot: int) -> None:
        self.live.add(robot)
        self._claims.pop(robot, None)

    def agent_gone(self, robot: int) -> None:
        """Its agent left: the robot is free, and no command moves it until a new claim."""
        self.live.discard(robot)
        self._claims.pop(robot, None)
        self._tokens.pop(robot, None)

    def token_of(self, robot: int) -> str | None:
        return self._tokens.get(robot)

    def accepts(self, robot: int, presented: bytes | None) -> bool:
        """Whether a command for ``robot`` presenting ``presented`` (its attachment: the token's
        UTF-8 bytes, :func:`token_attachment`) comes from the agent that claimed it."""
        held = self._tokens.get(robot)
        if held is None or presented is None:
            return False
        # compare_digest: a timing side channel must not reveal the token digit by digit
        return hmac.compare_digest(held.encode(), presented)

    def taken(self, now_s: float) -> set[int]:
        """The robots driven or promised at ``now_s`` (expired promises are dropped)."""
        for robot, t_s in list(self._claims.items()):
            if now_s - t_s > self.claim_timeout_s:
                del self._claims[robot]
                if robot not in self.live:
                    self._tokens.pop(robot, None)
        return self.live | set(self._claims)

    def decide(
        self, want_id: int | None, *, rejoin: bool, now_s: float, token: str = ""
    ) -> Decision:
        """Grant, refuse or ignore a request; a grant is recorded as a claim at ``now_s`` with
        its token. ``token``: the claim token a rejoining agent presents."""
        taken = self.taken(now_s)
        decision = self._decision(want_id, rejoin=rejoin, token=token, taken=taken)
        if isinstance(decision, Grant):
            if decision.robot not in self.live:  # a live agent's rejoin promises nothing new
                self._claims[decision.robot] = now_s
            self._tokens[decision.robot] = decision.token
        return decision

    def _decision(
        self, want_id: int | None, *, rejoin: bool, token: str, taken: set[int]
    ) -> Decision:
        if want_id is None:
            free = [r for r in self.robots if r not in taken]
            if free:
                return Grant(free[0], self._new_token())
            n = len(self.robots)
            return Refusal(f"all {n} robots are driven already") if self.serves_all else None
        if want_id not in self.robots:
            if not self.serves_all:
                return None  # another robot's server answers for that one
            return Refusal(f"robot {want_id} does not exist (0..{len(self.robots) - 1})")
        if rejoin and want_id in taken:
            held = self._tokens.get(want_id)
            if held is not None:  # its agent asks again: only with the token of its grant
                if token and hmac.compare_digest(held, token):
                    return Grant(want_id, held)
                return Refusal(f"robot {want_id} is driven by another agent (claim token differs)")
            if want_id in self.live and well_formed(token):
                return Grant(want_id, token)  # a restarted server adopts the live agent's token
        if want_id in taken:
            return Refusal(f"robot {want_id} is driven by another agent")
        return Grant(want_id, self._new_token())


class JoinServer:
    """The ``world/join`` queryable over a :class:`ClaimTable`.

    ``lock`` guards the table (the node's lock: its token callbacks change the table too);
    ``assignment(robot, error, request)`` builds the reply, outside the lock (robot None: a
    refusal), and the server adds the grant's claim token to it; ``on_bad(why)`` counts and
    logs an undecodable request, which is refused."""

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
            decision = self.table.decide(
                req.want_id, rejoin=req.rejoin, token=req.token, now_s=self._clock()
            )
        if decision is None:
            return
        if isinstance(decision, Grant):
            reply = replace(self._assignment(decision.robot, "", req), token=decision.token)
        else:
            reply = self._assignment(None, decision.error, req)
        query.reply(query.key_expr, reply.encode())


def token_attachment(token: str) -> bytes:
    """The Zenoh attachment an agent puts with each Cmd: its claim token's UTF-8 bytes."""
    return token.encode()


def presented_token(sample: zenoh.Sample) -> bytes | None:
    """The claim token a command presents: its Zenoh attachment's bytes (None: none)."""
    att = sample.attachment
    return None if att is None else att.to_bytes()


class SpoofLog:
    """Logs the first refused command of each source at WARNING, then nothing for it.

    A source is the pair (robot, presented attachment): a zenoh 1.x Sample names no sender
    (``source_info`` is None unless the sender sets it, so it proves nothing), and what a
    spoofer presents is the one thing it cannot choose without changing source. At most
    ``max_sources`` are remembered — a spoofer that varies its token every put must not grow
    the node's memory — after which new sources are logged once per second."""

    def __init__(self, logger: logging.Logger, *, max_sources: int = 1024) -> None:
        self._log = logger
        self._seen: set[tuple[int, bytes | None]] = set()
        self._max = max_sources
        self._overflow = RateLimitedLog(logger)

    def refused(self, key: str, robot: int, presented: bytes | None, total: int) -> None:
        source = (robot, presented)
        if source in self._seen:
            return
        shown = "no claim token" if presented is None else f"token {presented[:8]!r}…"
        why = f"command refused for robot {robot}: {shown} (spoofed_commands: {total} so far)"
        if len(self._seen) >= self._max:
            self._overflow.warn(key, f"{why}; too many sources to log each")
            return
        self._seen.add(source)
        self._log.warning("%s: %s", key, why)

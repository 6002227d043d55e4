"""The world/join claim table (no Zenoh): auto ids, refusals, rejoin, token loss, expiry, and the
claim tokens: issued per grant, required of every command, forgotten with the agent."""

from __future__ import annotations

import itertools
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import pytest

from swarm.join import (
    CLAIM_TIMEOUT_S,
    ClaimTable,
    Grant,
    JoinServer,
    Refusal,
    new_token,
    token_attachment,
    well_formed,
)
from swarm.messages import Assignment, JoinRequest


def tokens() -> Callable[[], str]:
    """Injected token generator: t0, t1, ... in grant order (the real one is random)."""
    count = itertools.count()
    return lambda: f"t{next(count)}"


def world_table(n: int = 3) -> ClaimTable:
    return ClaimTable(range(n), serves_all=True, token=tokens())


def test_auto_ids_are_handed_out_lowest_first_until_none_is_free() -> None:
    t = world_table(3)
    assert [t.decide(None, rejoin=False, now_s=0.0) for _ in range(3)] == [
        Grant(0, "t0"),
        Grant(1, "t1"),
        Grant(2, "t2"),
    ]
    assert t.decide(None, rejoin=False, now_s=0.0) == Refusal("all 3 robots are driven already")


def test_a_taken_robot_is_refused_and_an_unknown_one_named() -> None:
    t = world_table(2)
    assert t.decide(1, rejoin=False, now_s=0.0) == Grant(1, "t0")
    assert t.decide(1, rejoin=False, now_s=1.0) == Refusal("robot 1 is driven by another agent")
    assert t.decide(None, rejoin=False, now_s=1.0) == Grant(0, "t1")  # 1 is promised: skipped
    assert t.decide(5, rejoin=False, now_s=1.0) == Refusal("robot 5 does not exist (0..1)")


def test_a_promise_expires_but_a_token_holds_the_robot() -> None:
    t = world_table(2)
    assert t.decide(0, rejoin=False, now_s=0.0) == Grant(0, "t0")
    assert t.decide(0, rejoin=False, now_s=CLAIM_TIMEOUT_S) == Refusal(
        "robot 0 is driven by another agent"
    )
    # never showed up: free again, with a new token (the old one no longer drives it)
    assert t.decide(0, rejoin=False, now_s=CLAIM_TIMEOUT_S + 0.1) == Grant(0, "t1")
    assert not t.accepts(0, b"t0") and t.accepts(0, b"t1")
    t.agent_up(0)
    assert t.live == {0}
    assert isinstance(t.decide(0, rejoin=False, now_s=1e6), Refusal)  # held by its token


def test_rejoin_is_granted_to_the_token_holder_only_and_token_loss_frees_it() -> None:
    t = world_table(2)
    assert t.decide(1, rejoin=False, now_s=0.0) == Grant(1, "t0")
    t.agent_up(1)
    # the same agent, after a restart of its link: only with the token of its grant
    assert t.decide(1, rejoin=True, token="t0", now_s=1.0) == Grant(1, "t0")
    assert t.decide(1, rejoin=True, token="t9", now_s=1.0) == Refusal(
        "robot 1 is driven by another agent (claim token differs)"
    )
    assert isinstance(t.decide(1, rejoin=True, now_s=1.0), Refusal)  # no token presented
    assert isinstance(t.decide(1, rejoin=False, now_s=1.0), Refusal)  # anyone else
    assert t.decide(0, rejoin=True, now_s=1.0) == Grant(0, "t1")  # free: an ordinary claim
    assert isinstance(t.decide(0, rejoin=True, now_s=1.0), Refusal)
    t.agent_gone(1)
    assert t.live == set()
    assert t.decide(1, rejoin=False, now_s=CLAIM_TIMEOUT_S + 1) == Grant(1, "t2")


ADOPTED = "0123456789abcdef" * 2  # the form of new_token()'s tokens


def test_a_restarted_server_adopts_the_token_of_a_live_agent_and_then_holds_to_it() -> None:
    t = world_table(2)  # a fresh server: it has issued no token
    t.agent_up(1)  # robot 1's agent token is live (it claimed robot 1 of the previous world)
    assert not t.accepts(1, token_attachment(ADOPTED))  # no command before the rejoin
    assert t.decide(1, rejoin=True, token=ADOPTED, now_s=0.0) == Grant(1, ADOPTED)
    assert t.accepts(1, token_attachment(ADOPTED))
    other = "f" * 32
    assert isinstance(t.decide(1, rejoin=True, token=other, now_s=0.0), Refusal)  # held now
    assert not t.accepts(1, token_attachment(other))
    # adoption needs a live agent token and a token of the right form
    assert t.decide(0, rejoin=True, token=other, now_s=0.0) == Grant(0, "t0")  # free: fresh
    fresh = world_table(2)
    fresh.agent_up(1)
    assert isinstance(fresh.decide(1, rejoin=True, token="not-a-token", now_s=0.0), Refusal)
    assert fresh.token_of(1) is None


def test_commands_are_accepted_only_with_the_current_token_and_refused_once_the_agent_left() -> (
    None
):
    t = world_table(2)
    assert not t.accepts(0, None) and not t.accepts(0, b"")  # never claimed: nothing moves it
    (grant,) = [t.decide(0, rejoin=False, now_s=0.0)]
    assert isinstance(grant, Grant)
    t.agent_up(0)
    assert t.accepts(0, token_attachment(grant.token))
    assert not t.accepts(0, None)  # no attachment
    assert not t.accepts(0, b"t1")  # a guess
    assert not t.accepts(1, token_attachment(grant.token))  # robot 0's token drives robot 0 only
    t.agent_gone(0)
    assert t.token_of(0) is None
    assert not t.accepts(0, token_attachment(grant.token))  # refused until a new claim
    assert t.decide(0, rejoin=False, now_s=1.0) == Grant(0, "t1")
    assert t.accepts(0, b"t1")


def test_the_real_token_generator_is_random_and_of_the_adoptable_form() -> None:
    a, b = new_token(), new_token()
    assert a != b and well_formed(a) and well_formed(b) and len(a) == 32
    assert not well_formed("A" * 32) and not well_formed("0" * 31)
    t = ClaimTable(range(1), serves_all=True)
    grant = t.decide(0, rejoin=False, now_s=0.0)
    assert isinstance(grant, Grant) and well_formed(grant.token)


def test_a_server_for_one_robot_is_silent_about_the_others() -> None:
    t = ClaimTable([4], serves_all=False, token=tokens())
    assert t.decide(3, rejoin=False, now_s=0.0) is None
    assert t.decide(None, rejoin=False, now_s=0.0) == Grant(4, "t0")
    assert t.decide(None, rejoin=False, now_s=0.0) is None  # nothing free: another may answer
    assert t.decide(4, rejoin=False, now_s=0.0) == Refusal("robot 4 is driven by another agent")


# --- the queryable, with a fake query ------------------------------------------------------------


@dataclass
class _Payload:
    data: bytes

    def to_bytes(self) -> bytes:
        return self.data


@dataclass
class _Query:
    payload: _Payload | None
    key_expr: str = "swarm/world/join"
    replies: list[Assignment] = field(default_factory=list)

    def reply(self, key: str, payload: bytes) -> None:
        self.replies.append(Assignment.decode(payload))


def _server(table: ClaimTable, bad: list[str]) -> JoinServer:
    def assignment(robot: int | None, error: str, req: JoinRequest | None) -> Assignment:
        return Assignment(
            ok=robot is not None, id=robot or 0, error=error, scenario={}, clock="lockstep", t0_s=0
        )

    return JoinServer(
        table, lock=threading.Lock(), assignment=assignment, on_bad=bad.append, clock=lambda: 0.0
    )


@pytest.mark.parametrize(
    ("want", "ok", "robot", "error"),
    [(None, True, 0, ""), (1, True, 1, ""), (7, False, 0, "robot 7 does not exist (0..1)")],
)
def test_join_server_replies_with_the_decision(
    want: int | None, ok: bool, robot: int, error: str
) -> None:
    bad: list[str] = []
    q = _Query(_Payload(JoinRequest(want_id=want, name="t").encode()))
    _server(world_table(2), bad).on_query(q)  # type: ignore[arg-type]
    ((a,),) = [q.replies]
    assert (a.ok, a.id, a.error) == (ok, robot, error)
    assert a.token == ("t0" if ok else "")  # the grant's claim token travels in the reply
    assert bad == []


def test_join_server_refuses_and_counts_a_bad_request_and_ignores_what_is_not_its_own() -> None:
    bad: list[str] = []
    server = _server(ClaimTable([0], serves_all=False), bad)
    garbage = _Query(_Payload(b"\xc1not msgpack"))
    server.on_query(garbage)  # type: ignore[arg-type]
    assert len(bad) == 1 and not garbage.replies[0].ok
    assert garbage.replies[0].error.startswith("bad request")
    other = _Query(_Payload(JoinRequest(want_id=3, name="t").encode()))
    server.on_query(other)  # type: ignore[arg-type]
    assert other.replies == []

"""Access control over real Zenoh: a `swarm router --acl DIR` process (router mode, the access
control and the user/password dictionary written by `swarm acl`) and real client sessions on
loopback.

* agent 1's credentials cannot command robot 2 nor read world/truth or robot 2's scan, while the
  same sessions do exchange what they are allowed to (positive controls in the same test, so
  that "nothing arrived" cannot mean "nothing worked");
* no credentials, or a wrong password: the session is refused at the handshake (it never opens);
* a whole swarm (router, world, two agents, all with their own credentials) completes headon.
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import pytest
import zenoh

from swarm.acl import read_credentials
from swarm.keys import Keys
from swarm.metrics import summarize
from swarm.record import read_record
from swarm.session import SessionConfig, SessionError, open_session
from tests.integration.procs import ENV, Proc, endpoint, processes, swarm_cli

pytestmark = pytest.mark.timeout(240)
KEYS = Keys()
N_ROBOTS = 3
SETTLE_S = 0.5  # declarations reach the router and come back
PUTS = 10


def _make_acl(out: Path, ep: str, *args: str) -> None:
    """`swarm acl ARGS --out OUT --listen EP` (the CLI, as a user runs it)."""
    swarm_cli("acl", *args, "--out", str(out), "--listen", ep)


def _client(
    ep: str, acl: Path | None, user: str | None, *, timeout_ms: int = 5000
) -> SessionConfig:
    if user is None or acl is None:
        return SessionConfig(connect=(ep,), connect_timeout_ms=timeout_ms)
    name, password = read_credentials(acl / f"{user}.json")
    return SessionConfig(connect=(ep,), connect_timeout_ms=timeout_ms, user=name, password=password)


def _creds(acl: Path, user: str) -> list[str]:
    return ["--credentials", str(acl / f"{user}.json")]


class Inbox:
    """Every sample each subscriber received, by key expression."""

    def __init__(self) -> None:
        self.got: dict[str, list[bytes]] = defaultdict(list)

    def subscribe(self, session: zenoh.Session, key: str) -> None:
        session.declare_subscriber(
            key, lambda s: self.got[str(s.key_expr)].append(s.payload.to_bytes())
        )


def _publish(session: zenoh.Session, key: str, payload: bytes) -> None:
    """Through a declared publisher (what the nodes do) and a plain put."""
    pub = session.declare_publisher(key)
    time.sleep(SETTLE_S)
    for _ in range(PUTS):
        pub.put(payload)
        session.put(key, payload)
        time.sleep(0.01)


@pytest.fixture
def router(tmp_path: Path):  # type: ignore[no-untyped-def]
    ep = endpoint()
    acl = tmp_path / "acl"
    _make_acl(acl, ep, "circle", "--n", str(N_ROBOTS))
    with processes(tmp_path) as procs:
        proc = Proc("router", ["-m", "swarm", "router", "--acl", str(acl)], tmp_path)
        procs.append(proc)
        proc.wait_log("listening on")
        yield ep, acl


def test_agent_1_cannot_command_robot_2_nor_read_what_is_not_its_own(router) -> None:  # type: ignore[no-untyped-def]
    ep, acl = router
    world_in, agent1_in, dash_in = Inbox(), Inbox(), Inbox()
    with (
        open_session(_client(ep, acl, "world")) as world,
        open_session(_client(ep, acl, "agent-1")) as agent1,
        open_session(_client(ep, acl, "agent-2")) as agent2,
        open_session(_client(ep, acl, "dashboard")) as dash,
    ):
        world_in.subscribe(world, KEYS.robot("*", "cmd_vel"))  # what the world listens to
        for key in (KEYS.truth, KEYS.scan(2), KEYS.odom(2), KEYS.scan(1)):
            agent1_in.subscribe(agent1, key)
        dash_in.subscribe(dash, KEYS.truth)
        time.sleep(SETTLE_S)
        # Denied: agent 1 commands robot 2; a dashboard commands robot 0.
        _publish(agent1, KEYS.cmd_vel(2), b"agent-1 drives robot 2")
        _publish(dash, KEYS.cmd_vel(0), b"dashboard drives robot 0")
        # Allowed (controls): agent 2 commands robot 2, agent 1 robot 1.
        _publish(agent2, KEYS.cmd_vel(2), b"agent-2 drives robot 2")
        _publish(agent1, KEYS.cmd_vel(1), b"agent-1 drives robot 1")
        # The world publishes truth and robot 2's sensors (denied to agent 1), robot 1's scan.
        _publish(world, KEYS.truth, b"truth")
        _publish(world, KEYS.scan(2), b"scan 2")
        _publish(world, KEYS.odom(2), b"odom 2")
        _publish(world, KEYS.scan(1), b"scan 1")
        time.sleep(SETTLE_S)  # the subject: time for a denied sample to arrive, if it could
    cmd2 = world_in.got[KEYS.cmd_vel(2)]
    assert b"agent-1 drives robot 2" not in cmd2  # robot 2 never receives agent 1's command
    assert cmd2 and set(cmd2) == {b"agent-2 drives robot 2"}  # ... but its own agent's
    assert set(world_in.got[KEYS.cmd_vel(1)]) == {b"agent-1 drives robot 1"}
    assert KEYS.cmd_vel(0) not in world_in.got  # dashboards are read-only
    assert set(agent1_in.got) == {KEYS.scan(1)}  # no truth, no robot 2 scan/odom
    assert set(agent1_in.got[KEYS.scan(1)]) == {b"scan 1"}
    assert set(dash_in.got[KEYS.truth]) == {b"truth"}


@pytest.mark.parametrize("who", ["no credentials", "wrong password", "unknown user"])
def test_a_session_without_valid_credentials_is_refused(router, who: str) -> None:  # type: ignore[no-untyped-def]
    """Refused at the handshake: the session never opens (so nothing can flow at all)."""
    ep, acl = router
    config = {
        "no credentials": _client(ep, None, None, timeout_ms=2000),
        "wrong password": SessionConfig(
            connect=(ep,), connect_timeout_ms=2000, user="agent-1", password="guessed"
        ),
        "unknown user": SessionConfig(
            connect=(ep,), connect_timeout_ms=2000, user="mallory", password="x"
        ),
    }[who]
    with pytest.raises(SessionError, match="cannot open"), open_session(config):
        pass
    with open_session(_client(ep, acl, "agent-1")):  # the router is still there for the valid
        pass


def test_a_swarm_runs_under_the_acl(tmp_path: Path) -> None:
    """swarm router --acl, swarm world and two agents with their own credentials: headon
    completes (both robots reach their goals, no collision); an agent without credentials
    cannot even connect (exit 3)."""
    ep = endpoint()
    acl = tmp_path / "acl"
    _make_acl(acl, ep, "headon")
    common = ["--connect", ep, "--connect-timeout-ms", "3000"]
    with processes(tmp_path) as procs:
        router = Proc("router", ["-m", "swarm", "router", "--acl", str(acl)], tmp_path)
        procs.append(router)
        router.wait_log("listening on")
        world = Proc(
            "world",
            [
                "-m",
                "world",
                "headon",
                "--out",
                str(tmp_path / "run"),
                *common,
                *_creds(acl, "world"),
            ],
            tmp_path,
        )
        procs.append(world)
        for i in range(2):
            procs.append(
                Proc(
                    f"agent{i}",
                    ["-m", "agent", "--id", str(i), *common, *_creds(acl, f"agent-{i}")],
                    tmp_path,
                )
            )
        intruder = Proc("intruder", ["-m", "agent", "--id", "auto", *common], tmp_path)
        procs.append(intruder)
        assert intruder.popen.wait(timeout=60) == 3, intruder.log()[-2000:]
        assert world.popen.wait(timeout=180) == 0, world.log()[-3000:]
    s = summarize(read_record(tmp_path / "run"))
    assert (s["collisions"], s["reached"], s["decode_errors"]) == (0, 2, 0)


def test_swarm_run_acl_gives_every_process_its_own_credentials(tmp_path: Path) -> None:
    """`swarm run headon --acl`: the embedded router enforces the ACL and the run completes."""
    import json

    out = tmp_path / "run"
    r = subprocess.run(
        [sys.executable, "-m", "swarm", "run", "headon", "--acl", "--quiet", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        env=ENV,
        check=False,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["collisions"] == 0 and summary["reached"] == 2
    assert summary["decode_errors"] == 0
    for user in ("world", "dashboard", "agent-0", "agent-1"):
        assert (out / "acl" / f"{user}.json").stat().st_mode & 0o777 == 0o600

"""Access control by default (issue 24): a node that listens beyond loopback refuses to start
open. The decision, the generated configuration (every subject only its keys), the files, and
how `swarm router`, `swarm world --listen`, `swarm hw --listen` and the agents' flags apply it
(no Zenoh session opened here: tests/integration/test_acl_default.py runs the real thing)."""

from __future__ import annotations

import json
import logging
import stat
from pathlib import Path

import pytest

from agent.cli import NoFreeCredentialsError, _robot_from_credentials
from hw_adapter.cli import _config_from_args as hw_config_from_args
from swarm import acl
from swarm.app.cli import build_parser, main
from swarm.app.router import config_from_args
from swarm.keys import Keys
from swarm.session import SessionConfig, secure_listener

KEYS = Keys()
LOG = logging.getLogger("test")


@pytest.mark.parametrize(
    "endpoint",
    [
        "tcp/127.0.0.1:7447",
        "tcp/127.8.9.10:1",
        "tcp/localhost:7447",
        "tcp/[::1]:7447",
        "udp/127.0.0.1:7447#iface=lo",
        "tls/localhost:7447",
        "unixsock-stream//tmp/zenoh.sock",
    ],
)
def test_loopback_listeners_stay_open(endpoint: str) -> None:
    assert acl.is_loopback(endpoint)
    assert acl.access_decision([endpoint], configured=False, insecure_open=False) == (
        acl.OPEN_LOOPBACK
    )


@pytest.mark.parametrize(
    "endpoint",
    [
        "tcp/0.0.0.0:7447",  # every interface
        "tcp/[::]:7447",
        "tcp/192.168.1.20:7447",  # a LAN address
        "tcp/10.0.0.1:7447#iface=eth0",
        "tls/robot-1.local:7447",  # a name: it may resolve anywhere, nothing is looked up
        "quic/[fe80::1]:7447",
        "tcp/no-port",  # unparsable: fail safe
    ],
)
def test_a_listener_beyond_loopback_needs_access_control(endpoint: str) -> None:
    assert not acl.is_loopback(endpoint)
    decide = acl.access_decision
    assert decide([endpoint], configured=False, insecure_open=False) == acl.GENERATE
    # one exposed endpoint among loopback ones is enough
    assert decide(["tcp/127.0.0.1:1", endpoint], configured=False, insecure_open=False) == (
        acl.GENERATE
    )
    assert decide([endpoint], configured=False, insecure_open=True) == acl.INSECURE_OPEN
    assert decide([endpoint], configured=True, insecure_open=False) == acl.CONFIGURED
    with pytest.raises(ValueError, match="contradicts"):
        decide([endpoint], configured=True, insecure_open=True)


def _rules_of(section: dict, user: str) -> list[dict]:
    (policy,) = [p for p in section["policies"] if p["subjects"] == [user]]
    return [r for r in section["rules"] if r["id"] in policy["rules"]]


@pytest.mark.parametrize("n", [1, 3, 5])
def test_the_generated_configuration_grants_every_subject_only_its_keys(n: int) -> None:
    """Read back from the Zenoh configuration a listener enforces: agent K sends only on
    robot/K and is sent only robot K's sensors plus what every agent shares (peers, clock,
    events, join replies, world tokens); hw-K only robot K's part; the dashboard only reads."""
    grants = acl.run_grants(KEYS, n, hardware=True)
    section = json.loads(acl.listener_overrides(Path("/x"), grants)["access_control"])
    assert section["enabled"] and section["default_permission"] == "deny"
    assert {s["id"] for s in section["subjects"]} == {g.user for g in grants}
    shared = {KEYS.peers, KEYS.clock, KEYS.events, KEYS.join}
    for k in range(n):
        own = {KEYS.robot(k, kind) for kind in ("scan", "odom", "cmd_vel", "telemetry")}
        for rule in _rules_of(section, acl.agent_user(k)):
            keys = set(rule["key_exprs"])
            if rule["messages"] == ["put"] and rule["flows"] == ["ingress"]:
                assert keys == {KEYS.cmd_vel(k), KEYS.peers_of(k), KEYS.telemetry(k)}
            elif rule["messages"] == ["put"]:  # what it is sent
                assert keys == {KEYS.scan(k), KEYS.odom(k)} | (shared - {KEYS.join})
            elif rule["messages"] == ["declare_subscriber"] and rule["flows"] == ["egress"]:
                # only told of the subscribers of what it may publish: no data flows
                puts = (KEYS.cmd_vel(k), KEYS.peers_of(k), KEYS.telemetry(k))
                assert all(any(acl.intersects(key, p) for p in puts) for key in keys), rule
            else:
                alive = {KEYS.alive("agent", k), KEYS.alive("world", "*")}
                assert keys <= own | shared | alive, rule
        for rule in _rules_of(section, acl.hw_user(k)):
            if rule["messages"] == ["declare_subscriber"] and rule["flows"] == ["egress"]:
                puts = (KEYS.scan(k), KEYS.odom(k))  # told of who reads its sensors
                assert all(any(acl.intersects(key, p) for p in puts) for key in rule["key_exprs"])
                continue
            for key in rule["key_exprs"]:
                assert "/robot/" not in key or key.startswith(f"{KEYS.ns}/robot/{k}/"), rule
    (dash,) = [r for r in _rules_of(section, acl.DASHBOARD) if r["flows"] == ["ingress"]]
    assert dash["messages"] == ["declare_subscriber"]  # no put, no query, no token


def test_a_listener_beyond_loopback_generates_and_enforces_credentials(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    folder = tmp_path / "acl"
    grants = acl.run_grants(KEYS, 2, mode="state")
    config = SessionConfig(mode="router", listen=("tcp/0.0.0.0:7447",), connect=())
    with caplog.at_level(logging.INFO):
        secured = secure_listener(
            config, lambda: grants, acl_dir=folder, insecure_open=False, log=LOG
        )
    assert str(folder) in caplog.text and "--credentials" in caplog.text
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    users = {"agent-0", "agent-1", "world", "dashboard"}
    assert {p.stem for p in folder.glob("*.json")} == users
    assert all(stat.S_IMODE(p.stat().st_mode) == 0o600 for p in folder.iterdir())
    z = secured.to_zenoh()  # Zenoh takes it
    assert json.loads(z.get_json("access_control/enabled"))
    dictionary = Path(json.loads(z.get_json("transport/auth/usrpwd/dictionary_file")))
    assert dictionary == (folder / acl.DICTIONARY_FILE).resolve()
    lines = dict(line.split(":") for line in dictionary.read_text().splitlines())
    assert set(lines) == users
    # Started again (a restart): the same passwords, so running clients stay valid.
    before = {u: acl.read_credentials(folder / f"{u}.json") for u in users}
    inode = (folder / "agent-0.json").stat().st_ino
    secure_listener(config, lambda: grants, acl_dir=folder, insecure_open=False, log=LOG)
    assert {u: acl.read_credentials(folder / f"{u}.json") for u in users} == before
    assert (folder / "agent-0.json").stat().st_ino == inode  # untouched: an agent's lock holds


def test_insecure_open_and_loopback_change_nothing(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    exposed = SessionConfig(mode="router", listen=("tcp/0.0.0.0:7447",), connect=())
    with caplog.at_level(logging.WARNING):
        out = secure_listener(
            exposed, lambda: [], acl_dir=tmp_path / "a", insecure_open=True, log=LOG
        )
    assert out == exposed and not (tmp_path / "a").exists()
    (record,) = caplog.records
    assert record.levelno == logging.WARNING and "NO access control" in record.message
    assert "tcp/0.0.0.0:7447" in record.message
    local = SessionConfig(mode="router", listen=("tcp/127.0.0.1:7447",), connect=())
    assert secure_listener(local, lambda: [], acl_dir=None, insecure_open=False, log=LOG) == local


def test_the_default_folder_is_under_the_user_config(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_CONFIG_HOME", "/cfg")
    assert acl.default_acl_dir() == Path("/cfg/safeswarm/acl")
    monkeypatch.delenv("XDG_CONFIG_HOME")
    monkeypatch.setenv("HOME", "/home/u")
    assert acl.default_acl_dir() == Path("/home/u/.config/safeswarm/acl")


# --- the commands ------------------------------------------------------------------------------
parse = build_parser().parse_args


def test_swarm_router_beyond_loopback(tmp_path: Path) -> None:
    d = tmp_path / "acl"
    c = config_from_args(parse(["router", "--listen", "tcp/0.0.0.0:1", "--acl-dir", str(d)]))
    section = json.loads(c.extra["access_control"])
    users = {s["id"] for s in section["subjects"]}
    n = acl.DEFAULT_ROBOTS
    assert len(users) == 2 * n + 2 and {"agent-15", "hw-15", "world", "dashboard"} <= users
    b = str(tmp_path / "b")
    c = config_from_args(
        parse(["router", "--listen", "tcp/0.0.0.0:1", "--robots", "2", "--acl-dir", b])
    )
    assert len(json.loads(c.extra["access_control"])["subjects"]) == 6
    assert (
        config_from_args(parse(["router", "--listen", "tcp/0.0.0.0:1", "--insecure-open"])).extra
        == {}
    )
    assert config_from_args(parse(["router"])).extra == {}  # tcp/127.0.0.1:7447, as ever
    # Its own access control (swarm acl) is used as it is; --insecure-open contradicts it.
    acl.write_acl(tmp_path / "own", acl.run_grants(KEYS, 1), listen=["tcp/0.0.0.0:2"])
    c = config_from_args(parse(["router", "--acl", str(tmp_path / "own")]))
    assert c.extra == {} and c.listen == ("tcp/0.0.0.0:2",)
    with pytest.raises(ValueError, match="contradicts"):
        config_from_args(parse(["router", "--acl", str(tmp_path / "own"), "--insecure-open"]))
    with pytest.raises(SystemExit):  # argparse: --robots must be in [1, 500]
        parse(["router", "--robots", "0"])


def test_swarm_hw_listening_on_the_robot(tmp_path: Path) -> None:
    d = tmp_path / "acl"
    args = parse(["hw", "headon", "--id", "1", "--listen", "tcp/0.0.0.0:1", "--acl-dir", str(d)])
    session = hw_config_from_args(args).swarm_session
    assert session.mode == "router"
    users = {s["id"] for s in json.loads(session.extra["access_control"])["subjects"]}
    assert users == {"agent-0", "agent-1", "hw-0", "hw-1", "world", "dashboard"}
    args = parse(["hw", "--id", "3", "--listen", "tcp/0.0.0.0:1", "--insecure-open"])
    assert hw_config_from_args(args).swarm_session.extra == {}


def _agent_args(*flags: str):  # type: ignore[no-untyped-def]
    return parse(["agent", *flags])


def test_an_agent_drives_the_robot_of_its_credentials(tmp_path: Path) -> None:
    acl.write_acl(tmp_path, acl.run_grants(KEYS, 3), listen=["tcp/0.0.0.0:1"])
    two = str(tmp_path / "agent-2.json")
    assert _robot_from_credentials(_agent_args("--credentials", two)) == (2, None)
    assert _robot_from_credentials(_agent_args("--id", "2", "--credentials", two)) == (2, None)
    with pytest.raises(ValueError, match="robot 2 only"):
        _robot_from_credentials(_agent_args("--id", "1", "--credentials", two))
    world = str(tmp_path / "world.json")
    assert _robot_from_credentials(_agent_args("--credentials", world)) == (None, None)


def test_replicas_each_claim_a_free_agents_credentials(tmp_path: Path) -> None:
    acl.write_acl(tmp_path, acl.run_grants(KEYS, 2), listen=["tcp/0.0.0.0:1"])
    flags = ("--id", "auto", "--credentials-dir", str(tmp_path))
    first, second = _agent_args(*flags), _agent_args(*flags)
    k0, held0 = _robot_from_credentials(first)
    k1, held1 = _robot_from_credentials(second)
    assert (k0, k1) == (0, 1)
    assert first.credentials == acl.read_credentials(tmp_path / "agent-0.json")
    assert second.credentials[0] == "agent-1"
    with pytest.raises(NoFreeCredentialsError, match="held by a running agent"):
        _robot_from_credentials(_agent_args(*flags))  # a standby: exit 4
    assert held0 is not None and held1 is not None
    held0.close()  # agent 0 died: its robot is free again
    k, held = _robot_from_credentials(_agent_args(*flags))
    assert k == 0 and held is not None
    held.close()
    held1.close()
    with pytest.raises(ValueError, match="not with"):
        _robot_from_credentials(_agent_args("--id", "1", "--credentials-dir", str(tmp_path)))
    with pytest.raises(ValueError, match="no such folder"):
        _robot_from_credentials(_agent_args("--credentials-dir", str(tmp_path / "none")))


def test_swarm_acl_keep_keeps_the_passwords(tmp_path: Path) -> None:
    """What the compose `acl` service runs on every `up`: --keep reuses the passwords already
    in the folder (adding the subjects a larger scenario needs); without it they are new."""
    out = tmp_path / "acl"
    assert main(["acl", "headon", "--out", str(out), "--keep"]) == 0
    first = acl.read_credentials(out / "agent-1.json")
    assert main(["acl", "circle", "--out", str(out), "--keep"]) == 0
    assert acl.read_credentials(out / "agent-1.json") == first
    assert (out / "agent-4.json").exists()
    assert main(["acl", "headon", "--out", str(out)]) == 0
    assert acl.read_credentials(out / "agent-1.json") != first

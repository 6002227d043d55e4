"""The access-control configuration, the credentials files and the shared session flags (pure;
the real router is exercised in tests/integration/test_acl.py and test_tls.py)."""

from __future__ import annotations

import contextlib
import json
import stat
from pathlib import Path

import pytest
import zenoh

from swarm import acl
from swarm.app.cli import build_parser, main
from swarm.app.router import config_from_args
from swarm.keys import Keys
from swarm.modes import MODES, mode_spec
from swarm.session import SessionConfig, TlsConfig, session_from_args

KEYS = Keys()
N = 4


@pytest.fixture(scope="module")
def grants() -> dict[str, acl.Grant]:
    return {g.user: g for g in acl.swarm_grants(KEYS, N)}


def _all(grants: dict[str, acl.Grant], flow: str, message: str) -> dict[str, set[str]]:
    return {u: set(getattr(g, flow).get(message, ())) for u, g in grants.items()}


def test_an_agent_publishes_only_its_own_keys(grants: dict[str, acl.Grant]) -> None:
    for k in range(N):
        g = grants[acl.agent_user(k)]
        assert set(g.ingress["put"]) == {KEYS.cmd_vel(k), KEYS.peers_of(k), KEYS.telemetry(k)}
        assert set(g.ingress["liveliness_token"]) == {KEYS.alive("agent", k)}
        assert set(g.ingress["query"]) == {KEYS.join}
        assert "declare_queryable" not in g.ingress and "reply" not in g.ingress


def test_an_agent_reads_only_its_own_sensors_every_peer_and_the_clock(
    grants: dict[str, acl.Grant],
) -> None:
    for k in range(N):
        g = grants[acl.agent_user(k)]
        readable = {KEYS.scan(k), KEYS.odom(k), KEYS.peers, KEYS.clock, KEYS.events}
        assert set(g.ingress["declare_subscriber"]) == readable
        assert set(g.egress["put"]) == readable
        assert KEYS.truth not in g.egress["put"]


def test_an_agent_is_granted_what_its_mode_reads_and_sends() -> None:
    """With the run's mode known (the launcher), an agent gets that mode's keys only (the
    table in swarm.modes); without it, every mode's (the default, tested above)."""
    k = 1
    for spec in MODES:
        (g,) = [
            g
            for g in acl.swarm_grants(KEYS, 2, hardware=False, modes=(spec,))
            if g.user == acl.agent_user(k)
        ]
        subscribed, puts = set(g.ingress["declare_subscriber"]), set(g.ingress["put"])
        assert set(g.egress["put"]) == subscribed
        assert (KEYS.scan(k) in subscribed) == spec.reads_scan, spec.name
        assert (KEYS.peers in subscribed) == spec.reads_peers, spec.name
        assert (KEYS.peers_of(k) in puts) == spec.publishes_peer, spec.name
        assert {KEYS.odom(k), KEYS.clock, KEYS.events} <= subscribed
        assert {KEYS.cmd_vel(k), KEYS.telemetry(k)} <= puts
    union = acl.agent_grant(KEYS, k, modes=(mode_spec("state"), mode_spec("vision")))
    assert acl.agent_grant(KEYS, k) == acl.agent_grant(KEYS, k, modes=MODES)
    assert set(union.ingress["put"]) == set(acl.agent_grant(KEYS, k).ingress["put"])


def test_only_the_world_or_a_hardware_adapter_publishes_sensors_truth_and_serves_join(
    grants: dict[str, acl.Grant],
) -> None:
    world_only = {KEYS.truth, KEYS.clock, KEYS.events, KEYS.robot("*", "scan")}
    world_only |= {KEYS.robot("*", "odom")} | {KEYS.scan(k) for k in range(N)}
    world_only |= {KEYS.odom(k) for k in range(N)}
    for user, puts in _all(grants, "ingress", "put").items():
        if user != acl.WORLD and not user.startswith("hw-"):
            assert not puts & world_only, user
    for message in ("declare_queryable", "reply"):
        servers = {u for u, keys in _all(grants, "ingress", message).items() if keys}
        assert servers == {acl.WORLD} | {acl.hw_user(k) for k in range(N)}
    for k in range(N):  # a hardware adapter is the world of its own robot only
        hw = grants[acl.hw_user(k)]
        assert set(hw.ingress["put"]) == {KEYS.scan(k), KEYS.odom(k)}
        assert set(hw.egress["put"]) == {KEYS.cmd_vel(k)}


def test_dashboards_are_read_only(grants: dict[str, acl.Grant]) -> None:
    g = grants[acl.DASHBOARD]
    assert set(g.ingress) == {"declare_subscriber"}
    assert set(g.ingress["declare_subscriber"]) == {
        KEYS.truth,
        KEYS.events,
        KEYS.robot("*", "telemetry"),
        KEYS.robot("*", "scan"),
    }


def test_publishers_are_told_of_the_subscribers_they_feed(grants: dict[str, acl.Grant]) -> None:
    """A declared publisher sends only once told of a matching subscriber (egress
    declare_subscriber): the world's wildcard cmd_vel subscriber reaches each agent."""
    agent = grants[acl.agent_user(1)].egress["declare_subscriber"]
    assert KEYS.robot("*", "cmd_vel") in agent and KEYS.peers in agent
    assert KEYS.robot("*", "telemetry") in agent
    world = grants[acl.WORLD].egress["declare_subscriber"]
    assert {KEYS.scan(0), KEYS.odom(3), KEYS.truth, KEYS.robot("*", "scan")} <= set(world)
    assert "declare_subscriber" not in grants[acl.DASHBOARD].egress  # it publishes nothing


def test_intersects() -> None:
    assert acl.intersects("a/*/c", "a/b/c") and acl.intersects("a/b/c", "a/*/c")
    assert not acl.intersects("a/*/c", "a/b/d") and not acl.intersects("a/b", "a/b/c")


def test_the_config_is_valid_zenoh_and_denies_by_default(grants: dict[str, acl.Grant]) -> None:
    section = acl.access_control(grants.values())
    assert section["enabled"] and section["default_permission"] == "deny"
    assert all(r["permission"] == "allow" for r in section["rules"])
    ids = [r["id"] for r in section["rules"]]
    assert len(ids) == len(set(ids))
    zenoh.Config().insert_json5("access_control", json.dumps(section))  # Zenoh's own schema


def test_every_key_comes_from_the_namespace() -> None:
    keys = Keys("lab/a")
    section = acl.access_control(acl.swarm_grants(keys, 2))
    for rule in section["rules"]:
        assert all(k.startswith("lab/a/") for k in rule["key_exprs"]), rule


def test_bad_grants_are_refused() -> None:
    with pytest.raises(ValueError, match="message type"):
        acl.Grant("x", ingress={"publish": ("a",)})
    with pytest.raises(ValueError, match="user name"):
        acl.Grant("a:b")
    with pytest.raises(ValueError, match="at least one"):
        acl.swarm_grants(KEYS, 0)


def test_write_acl_files(tmp_path: Path) -> None:
    grants = acl.swarm_grants(KEYS, 2, hardware=False)
    written = acl.write_acl(tmp_path, grants, listen=["tcp/127.0.0.1:7999"])
    users = {"agent-0", "agent-1", "world", "dashboard"}
    assert set(written) == {"router", "dictionary"} | users
    for path in written.values():
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
    lines = (tmp_path / acl.DICTIONARY_FILE).read_text().splitlines()
    creds = dict(line.split(":") for line in lines)
    assert set(creds) == users
    assert len(set(creds.values())) == len(users) and min(map(len, creds.values())) >= 32
    for user in users:
        assert acl.read_credentials(written[user]) == (user, creds[user])
        zenoh.Config.from_file(str(written[user]))  # a Zenoh client configuration fragment
    conf = SessionConfig(mode="router", listen=(), connect=(), base_file=written["router"])
    z = conf.to_zenoh()
    dictionary = json.loads(z.get_json("transport/auth/usrpwd/dictionary_file"))
    assert Path(dictionary) == (tmp_path / acl.DICTIONARY_FILE).resolve()  # relative to the file
    assert json.loads(z.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7999"]
    assert json.loads(z.get_json("access_control/enabled"))


def test_read_credentials_rejects_other_files(tmp_path: Path) -> None:
    bad = tmp_path / "x.json"
    bad.write_text('{"user": "a"}')
    with pytest.raises(ValueError, match="not a credentials file"):
        acl.read_credentials(bad)


def test_swarm_acl_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["acl", "headon", "--out", str(tmp_path / "a"), "--no-hw"]) == 0
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == [
        "agent-0.json",
        "agent-1.json",
        "credentials.txt",
        "dashboard.json",
        "router.json5",
        "world.json",
    ]
    assert main(["acl", "no-such-scenario", "--out", str(tmp_path / "b")]) == 2


# --- the session flags every node shares --------------------------------------------------------


@pytest.fixture
def creds(tmp_path: Path) -> Path:
    written = acl.write_acl(tmp_path, [acl.agent_grant(KEYS, 0)], listen=["tcp/127.0.0.1:1"])
    return written["agent-0"]


def _pem(path: Path) -> Path:
    """A file that reads as PEM (the flags check that much; Zenoh reads the certificate)."""
    path.write_text("-----BEGIN CERTIFICATE-----\nMIIB\n-----END CERTIFICATE-----\n")
    return path


@pytest.mark.parametrize(
    "node", [["agent"], ["world", "headon"], ["dashboard", "--scenario", "headon"], ["hw"]]
)
def test_every_node_takes_the_same_session_flags(node: list[str], creds: Path) -> None:
    extra = ["--id", "0"] if node == ["hw"] else []
    pem = _pem(creds.with_name("ca.pem"))
    flags = ["--connect", "tls/127.0.0.1:9", "--credentials", str(creds), "--tls-ca", str(pem)]
    args = build_parser().parse_args([*node, *extra, *flags, "--namespace", "lab"])
    s = session_from_args(args)
    user, password = acl.read_credentials(creds)
    assert (s.mode, s.connect, s.user, s.password) == (
        "client",
        ("tls/127.0.0.1:9",),
        user,
        password,
    )
    assert s.tls == TlsConfig(root_ca=pem)
    assert args.namespace == "lab"
    z = s.to_zenoh()
    assert json.loads(z.get_json("transport/auth/usrpwd/user")) == user
    assert json.loads(z.get_json("transport/link/tls/root_ca_certificate")) == str(pem)


def test_session_flag_defaults_and_overrides(creds: Path) -> None:
    parse = build_parser().parse_args
    s = session_from_args(parse(["agent"]))
    assert (s.mode, s.connect, s.user, s.tls) == ("client", ("tcp/127.0.0.1:7447",), None, None)
    s = session_from_args(parse(["agent", "--credentials", str(creds), "--user", "other"]))
    assert s.user == "other" and s.password == acl.read_credentials(creds)[1]
    s = session_from_args(parse(["world", "headon", "--listen", "tcp/127.0.0.1:9"]))
    assert (s.mode, s.listen, s.connect) == ("router", ("tcp/127.0.0.1:9",), ())
    with pytest.raises(ValueError, match="password"):
        session_from_args(parse(["agent", "--user", "u"]))
    with pytest.raises(ValueError, match="private key"):
        session_from_args(parse(["agent", "--tls-cert", str(_pem(creds.with_name("a.pem")))]))


def test_a_bad_credentials_file_is_a_usage_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    for path in (bad, tmp_path / "missing.json"):
        with pytest.raises(SystemExit) as exit_info:
            build_parser().parse_args(["agent", "--credentials", str(path)])
        assert exit_info.value.code == 2


def test_tls_config_keys(tmp_path: Path) -> None:
    pem = tmp_path / "x.pem"
    tls = TlsConfig(root_ca=pem, certificate=pem, private_key=pem, mutual=True)
    router = SessionConfig(mode="router", listen=("tls/127.0.0.1:9",), connect=(), tls=tls)
    z = json.loads(router.to_zenoh().get_json("transport/link/tls"))
    assert (z["listen_certificate"], z["enable_mtls"], z["connect_certificate"]) == (
        str(pem),
        True,
        None,
    )
    client = SessionConfig(connect=("tls/127.0.0.1:9",), tls=TlsConfig(root_ca=pem))
    z = json.loads(client.to_zenoh().get_json("transport/link/tls"))
    assert (z["root_ca_certificate"], z["connect_certificate"], z["enable_mtls"]) == (
        str(pem),
        None,
        None,
    )
    with pytest.raises(ValueError, match="CA"):
        TlsConfig(mutual=True)


def test_router_acl_dir_and_listen_override(tmp_path: Path) -> None:
    acl.write_acl(tmp_path, [acl.dashboard_grant(KEYS)], listen=["tcp/127.0.0.1:7998"])
    parse = build_parser().parse_args
    c = config_from_args(parse(["router", "--acl", str(tmp_path)]))
    assert c.base_file == tmp_path / acl.ROUTER_CONFIG_FILE and c.listen == ("tcp/127.0.0.1:7998",)
    c = config_from_args(parse(["router", "--acl", str(tmp_path), "--listen", "tcp/127.0.0.1:1"]))
    assert c.listen == ("tcp/127.0.0.1:1",)
    with pytest.raises(
        ValueError, match=r"router\.json5: cannot read Zenoh configuration: no such"
    ):
        config_from_args(parse(["router", "--acl", str(tmp_path / "nope")]))


# --- linked routers -------------------------------------------------------------------------------


def _link_grants() -> tuple[dict[str, acl.Grant], dict[str, acl.Grant]]:
    at_a = {g.user: g for g in acl.swarm_grants(KEYS, N, links={"router-b": (2, 3)})}
    at_b = {
        g.user: g
        for g in acl.linked_router_grants(
            KEYS, N, name="router-b", robots=(2, 3), upstream_cn="router"
        )
    }
    return at_a, at_b


def test_a_link_may_do_what_its_agents_may_together_and_no_more() -> None:
    at_a, _ = _link_grants()
    link = at_a["router-b"]
    puts = set(link.ingress["put"])
    assert {KEYS.cmd_vel(2), KEYS.cmd_vel(3), KEYS.peers_of(2), KEYS.telemetry(3)} <= puts
    assert not puts & {KEYS.cmd_vel(0), KEYS.cmd_vel(1), KEYS.truth, KEYS.scan(2)}
    received = set(link.egress["put"])
    assert {KEYS.scan(2), KEYS.odom(3), KEYS.peers, KEYS.clock} <= received
    assert not received & {KEYS.scan(0), KEYS.odom(1), KEYS.truth}
    assert link.egress["declare_queryable"] == (KEYS.join,)  # routers route world/join
    # Identified by its password and its certificate's common name, both.
    subject = next(
        s for s in acl.access_control(at_a.values())["subjects"] if s["id"] == "router-b"
    )
    assert subject == {
        "id": "router-b",
        "usernames": ["router-b"],
        "cert_common_names": ["router-b"],
    }


def test_the_linked_routers_side_is_the_mirror_of_the_link() -> None:
    at_a, at_b = _link_grants()
    link, up = at_a["router-b"], at_b[acl.UPLINK]
    assert set(at_b) == {"agent-2", "agent-3", acl.UPLINK}
    for message, keys in link.egress.items():
        assert set(keys) <= set(up.ingress[message]), message
    for message, keys in link.ingress.items():
        assert set(keys) <= set(up.egress[message]), message
    subject = next(s for s in acl.access_control(at_b.values())["subjects"] if s["id"] == "uplink")
    assert subject == {"id": "uplink", "cert_common_names": ["router"]}  # no password: it listens


def test_a_linked_routers_folder_has_no_password_for_the_uplink(tmp_path: Path) -> None:
    _, at_b = _link_grants()
    written = acl.write_acl(tmp_path, list(at_b.values()), listen=["tcp/127.0.0.1:7999"])
    assert set(written) == {"router", "dictionary", "agent-2", "agent-3"}
    users = {line.split(":")[0] for line in (tmp_path / acl.DICTIONARY_FILE).read_text().split()}
    assert users == {"agent-2", "agent-3"}


@pytest.mark.parametrize(
    ("args", "why"),
    [
        (["--link", "router-b=2,9"], "need some of 0..3"),
        (["--link", "router-b"], "NAME=K,K"),
        (["--link", "router-b=x"], "NAME=K,K"),
        (["--linked", "b=1", "--link", "c=2"], "no --link"),
    ],
)
def test_swarm_acl_link_flags_are_checked(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], why: str
) -> None:
    with (
        pytest.raises(SystemExit)
        if "=" not in args[1] or args[1].endswith("=x")
        else contextlib.nullcontext()
    ):
        code = main(["acl", "circle", "--n", str(N), "--out", str(tmp_path / "a"), *args])
        assert code == 2
    assert why in capsys.readouterr().err
    assert not (tmp_path / "a").exists()  # nothing written


def test_grant_needs_a_password_or_a_certificate() -> None:
    with pytest.raises(ValueError, match="password or a certificate"):
        acl.Grant("x", password=False)


def test_router_presents_credentials_on_its_links_only(tmp_path: Path) -> None:
    written = acl.write_acl(tmp_path, [acl.dashboard_grant(KEYS)], listen=["tcp/127.0.0.1:7997"])
    parse = build_parser().parse_args
    creds = ["--credentials", str(written["dashboard"])]
    c = config_from_args(parse(["router", "--connect", "tcp/127.0.0.1:2", *creds]))
    assert (c.user, c.connect) == ("dashboard", ("tcp/127.0.0.1:2",))
    with pytest.raises(ValueError, match="give --connect too"):
        config_from_args(parse(["router", *creds]))

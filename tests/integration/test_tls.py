"""TLS on loopback with certificates from `swarm certs`: a `swarm router` process listening on
``tls/127.0.0.1:PORT`` and real client sessions.

* a client with the CA connects and exchanges a message with another one;
* a client without a valid certificate chain is refused: no CA (the system's roots do not know
  ours), another deployment's CA;
* with ``--mtls`` the router also demands a client certificate from our CA: one without, or with
  another CA's, is refused;
* the access control of `swarm acl` works over TLS too (and TLS alone does not let a session in).
"""

from __future__ import annotations

import stat
from pathlib import Path

import pytest

from swarm.acl import read_credentials, swarm_grants, write_acl
from swarm.app.launcher import free_tcp_port
from swarm.keys import Keys
from swarm.session import SessionConfig, SessionError, TlsConfig, open_session
from tests.integration.procs import Proc, processes, swarm_cli, wait_until

pytestmark = pytest.mark.timeout(180)


def _certs(out: Path) -> Path:
    swarm_cli("certs", "--out", str(out), "--client", "agent-0")
    return out


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Our deployment's certificates, and another deployment's (a CA we do not trust)."""
    base = tmp_path_factory.mktemp("pki")
    return _certs(base / "ours"), _certs(base / "theirs")


def _router(tmp_path: Path, procs: list[Proc], certs: Path, *, mtls: bool) -> str:
    ep = f"tls/127.0.0.1:{free_tcp_port()}"
    args = ["-m", "swarm", "router", "--listen", ep]
    args += ["--tls-cert", str(certs / "router.pem"), "--tls-key", str(certs / "router.key")]
    if mtls:
        args += ["--tls-ca", str(certs / "ca.pem"), "--mtls"]
    proc = Proc("router", args, tmp_path)
    procs.append(proc)
    proc.wait_log("listening on")
    return ep


def _client(ep: str, tls: TlsConfig | None) -> SessionConfig:
    return SessionConfig(connect=(ep,), connect_timeout_ms=3000, tls=tls)


def _exchange(ep: str, tls: TlsConfig) -> list[bytes]:
    got: list[bytes] = []
    with open_session(_client(ep, tls)) as sub, open_session(_client(ep, tls)) as pub:
        sub.declare_subscriber("swarm/tls/test", lambda s: got.append(s.payload.to_bytes()))
        publisher = pub.declare_publisher("swarm/tls/test")
        wait_until(lambda: publisher.matching_status.matching, timeout_s=5.0, what="the subscriber")
        publisher.put(b"over tls")
        wait_until(lambda: got, timeout_s=5.0, what="the sample over TLS")
    return got


def _refused(ep: str, tls: TlsConfig | None) -> bool:
    try:
        with open_session(_client(ep, tls)):
            return False
    except SessionError:
        return True


def test_certs_files(pki: tuple[Path, Path]) -> None:
    ours, _ = pki
    for name in ("ca", "router", "agent-0"):
        assert (ours / f"{name}.pem").read_bytes().startswith(b"-----BEGIN CERTIFICATE-----")
        assert stat.S_IMODE((ours / f"{name}.key").stat().st_mode) == 0o600


def test_tls_client_with_the_ca_connects_and_others_are_refused(
    tmp_path: Path, pki: tuple[Path, Path]
) -> None:
    ours, theirs = pki
    with processes(tmp_path) as procs:
        ep = _router(tmp_path, procs, ours, mtls=False)
        assert _exchange(ep, TlsConfig(root_ca=ours / "ca.pem")) == [b"over tls"]
        assert _refused(ep, None)  # no CA: the system roots do not know ours
        assert _refused(ep, TlsConfig(root_ca=theirs / "ca.pem"))  # another deployment's CA


def test_mutual_tls_needs_a_client_certificate_from_our_ca(
    tmp_path: Path, pki: tuple[Path, Path]
) -> None:
    ours, theirs = pki
    with processes(tmp_path) as procs:
        ep = _router(tmp_path, procs, ours, mtls=True)
        mine = TlsConfig(
            root_ca=ours / "ca.pem",
            certificate=ours / "agent-0.pem",
            private_key=ours / "agent-0.key",
        )
        assert _exchange(ep, mine) == [b"over tls"]
        assert _refused(ep, TlsConfig(root_ca=ours / "ca.pem"))  # no client certificate
        foreign = TlsConfig(
            root_ca=ours / "ca.pem",
            certificate=theirs / "agent-0.pem",
            private_key=theirs / "agent-0.key",
        )
        assert _refused(ep, foreign)  # a client certificate from another CA


def test_acl_over_tls(tmp_path: Path, pki: tuple[Path, Path]) -> None:
    """`swarm router --acl DIR` on a tls/ endpoint: credentials and certificates together."""
    ours, _ = pki
    ep = f"tls/127.0.0.1:{free_tcp_port()}"
    acl_dir = tmp_path / "acl"
    write_acl(acl_dir, swarm_grants(Keys(), 1, hardware=False), listen=[ep])
    args = ["-m", "swarm", "router", "--acl", str(acl_dir)]
    args += ["--tls-cert", str(ours / "router.pem"), "--tls-key", str(ours / "router.key")]
    tls = TlsConfig(root_ca=ours / "ca.pem")
    keys = Keys()
    with processes(tmp_path) as procs:
        router = Proc("router", args, tmp_path)
        procs.append(router)
        router.wait_log("listening on")
        world_user, world_pw = read_credentials(acl_dir / "world.json")
        agent_user, agent_pw = read_credentials(acl_dir / "agent-0.json")
        got: list[bytes] = []
        with (
            open_session(
                SessionConfig(connect=(ep,), tls=tls, user=world_user, password=world_pw)
            ) as world,
            open_session(
                SessionConfig(connect=(ep,), tls=tls, user=agent_user, password=agent_pw)
            ) as agent,
        ):
            world.declare_subscriber(keys.cmd_vel(0), lambda s: got.append(s.payload.to_bytes()))
            cmd = agent.declare_publisher(keys.cmd_vel(0))
            wait_until(lambda: cmd.matching_status.matching, timeout_s=5.0, what="the world")
            cmd.put(b"go")
            wait_until(lambda: got, timeout_s=5.0, what="the agent's command at the world")
        assert got == [b"go"]
        assert _refused(ep, tls)  # TLS alone is not enough: no credentials

"""Access control by default, with real processes (issue 24): `swarm world --listen` on every
interface of this machine (``tcp/0.0.0.0:PORT``, reached through its own non-loopback address
where it has one) refuses to start open.

* It generates credentials into ``--acl-dir`` and enforces them: a session without credentials
  never opens, so it can neither command a robot nor read a sensor; a session with agent 1's
  credentials is sent robot 1's odometry but never robot 0's, and its commands for robot 0 never
  reach the world (they are garbage: the world would have counted a decode error); the two
  legitimate agents, given only their credentials files, drive headon to the end.
* ``--insecure-open`` starts open, with a WARNING, and writes no credentials.
"""

from __future__ import annotations

import socket
import threading
import time
from collections import Counter
from pathlib import Path

import pytest

from swarm.acl import read_credentials
from swarm.app.launcher import free_tcp_port
from swarm.keys import Keys
from swarm.metrics import summarize
from swarm.record import read_record
from swarm.session import SessionConfig, SessionError, open_session
from tests.integration.procs import Proc, processes, wait_until

pytestmark = pytest.mark.timeout(300)
KEYS = Keys()


def host_address() -> str:
    """This machine's address on its default route (no packet is sent: a UDP socket's
    ``connect`` only picks the route), else loopback (then the listener on 0.0.0.0 is still
    beyond loopback; only the path the test reaches it by is local)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))  # TEST-NET-1: never routed anywhere real
            return str(s.getsockname()[0])
        except OSError:
            return "127.0.0.1"


def _world(tmp_path: Path, port: int, *flags: str) -> Proc:
    return Proc(
        "world",
        [
            *("-m", "world", "headon", "--listen", f"tcp/0.0.0.0:{port}"),
            *("--out", str(tmp_path / "run"), *flags),
        ],
        tmp_path,
    )


def test_a_world_listening_beyond_loopback_enforces_generated_credentials(
    tmp_path: Path,
) -> None:
    port, acl = free_tcp_port(), tmp_path / "acl"
    ep = f"tcp/{host_address()}:{port}"
    with processes(tmp_path) as procs:
        world = _world(tmp_path, port, "--acl-dir", str(acl))
        procs.append(world)
        world.wait_log("access control on", timeout_s=120)
        assert f"--credentials {acl}" in world.log()  # where, and how a client uses them
        assert {p.name for p in acl.glob("*.json")} == {
            "agent-0.json",
            "agent-1.json",
            "world.json",
            "dashboard.json",
        }
        assert all(p.stat().st_mode & 0o777 == 0o600 for p in acl.iterdir())

        # No credentials: refused at the handshake, so no cmd_vel and no scan at all.
        stranger = SessionConfig(connect=(ep,), connect_timeout_ms=3000)
        with pytest.raises(SessionError, match="cannot open"), open_session(stranger):
            pass

        # A second session with agent 1's credentials, during the whole run.
        user, password = read_credentials(acl / "agent-1.json")
        spy = SessionConfig(connect=(ep,), connect_timeout_ms=5000, user=user, password=password)
        got: Counter[str] = Counter()
        done = threading.Event()
        with open_session(spy) as session:
            for key in (KEYS.odom(0), KEYS.scan(0), KEYS.odom(1)):
                session.declare_subscriber(key, lambda s: got.update([str(s.key_expr)]))
            spoof = session.declare_publisher(KEYS.cmd_vel(0))

            def flood() -> None:
                while not done.is_set():
                    spoof.put(b"not a command: agent 1 steering robot 0")
                    time.sleep(0.005)

            flooder = threading.Thread(target=flood, daemon=True)
            flooder.start()
            agents = [
                Proc(
                    f"agent{k}",
                    ["-m", "agent", "--connect", ep, "--credentials", str(acl / f"agent-{k}.json")],
                    tmp_path,
                )
                for k in (0, 1)
            ]
            procs.extend(agents)
            try:
                assert world.popen.wait(timeout=200) == 0, world.log()[-3000:]
            finally:
                done.set()
                flooder.join()
        for k, a in enumerate(agents):
            assert f"driving robot {k} of headon" in a.log(), a.log()[-2000:]
    assert got[KEYS.odom(1)] > 0  # the control: its own odometry did arrive
    assert got[KEYS.odom(0)] == got[KEYS.scan(0)] == 0  # never robot 0's sensors
    s = summarize(read_record(tmp_path / "run"))
    assert (s["collisions"], s["reached"]) == (0, 2)
    assert s["decode_errors"] == 0  # not one of the spoofed commands reached the world


def test_insecure_open_starts_open_with_a_warning(tmp_path: Path) -> None:
    port, acl = free_tcp_port(), tmp_path / "acl"
    with processes(tmp_path) as procs:
        world = _world(tmp_path, port, "--acl-dir", str(acl), "--insecure-open")
        procs.append(world)
        wait_until(
            lambda: "NO access control" in world.log(),
            timeout_s=120,
            what="the warning",
            procs=[world],
        )
        (line,) = [x for x in world.log().splitlines() if "NO access control" in x]
        assert " WARNING " in line and f"tcp/0.0.0.0:{port}" in line
        anyone = SessionConfig(connect=(f"tcp/{host_address()}:{port}",), connect_timeout_ms=5000)
        with open_session(anyone) as session:  # no credentials, and it opens
            assert session.info.zid() is not None
        assert not acl.exists()

"""Access control across linked routers: each router checks its own clients, and the link
between two routers is mutual TLS, each end naming the other by its certificate's common name
(`swarm acl --link NAME=K,...` at the swarm's router, `--linked NAME=K,...` at the other).

* a lockstep run with the world and agents 0, 1 behind router A and agents 2, 3 behind router B
  (each with its own credentials, from its own router's folder) equals the in-process run;
* a router presenting another certificate of the same CA, with the link's password, gets
  nothing through: robot 2's command from behind it never reaches the world, while the same
  command from behind B does.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from swarm.acl import read_credentials
from swarm.app.launcher import free_tcp_port
from swarm.keys import Keys
from swarm.metrics import summarize
from swarm.record import read_record
from swarm.session import SessionConfig, open_session
from tests.integration.procs import (
    Proc,
    assert_same_as_inprocess,
    processes,
    swarm_cli,
    tls_args,
    wait_until,
)

pytestmark = pytest.mark.timeout(240)
KEYS = Keys()
LINK = "router-b"
BEHIND_B = (2, 3)
SCENARIO = """\
name = "linked"
mode = "state"
duration_s = 20.0
seed = 0

[layout]
kind = "circle"
n = 4
radius_m = 1.5
center_m = [0.0, 0.0]
angle_offset_rad = 0.3
"""


class Mesh:
    """Router A (the swarm's: tcp for its clients, mutual TLS for links) and the folders."""

    def __init__(self, tmp_path: Path, scenario: Path) -> None:
        self.tmp, self.scenario = tmp_path, str(scenario)
        self.pki, self.acl_a, self.acl_b = tmp_path / "pki", tmp_path / "acl-a", tmp_path / "acl-b"
        self.a = f"tcp/127.0.0.1:{free_tcp_port()}"
        self.link = f"tls/127.0.0.1:{free_tcp_port()}"
        swarm_cli("certs", "--out", str(self.pki), "--client", LINK, "--client", "intruder")
        ids = ",".join(map(str, BEHIND_B))
        swarm_cli("acl", self.scenario, "--out", str(self.acl_a), "--link", f"{LINK}={ids}")
        swarm_cli("acl", self.scenario, "--out", str(self.acl_b), "--linked", f"{LINK}={ids}")

    def tls(self, name: str) -> list[str]:
        return tls_args(self.pki, name)

    def router_a(self) -> Proc:
        args = ["-m", "swarm", "router", "--acl", str(self.acl_a), "--listen", self.a]
        args += ["--listen", self.link, *self.tls("router"), "--mtls"]
        return Proc("router-a", args, self.tmp)

    def router_b(self, *, cert: str = LINK, name: str = "router-b") -> tuple[Proc, str]:
        ep = f"tcp/127.0.0.1:{free_tcp_port()}"
        args = ["-m", "swarm", "router", "--acl", str(self.acl_b), "--listen", ep]
        args += ["--connect", self.link, *self.tls(cert)]
        args += ["--credentials", str(self.acl_a / f"{LINK}.json")]
        return Proc(name, args, self.tmp), ep

    def client(self, ep: str, acl: Path, user: str) -> SessionConfig:
        name, password = read_credentials(acl / f"{user}.json")
        return SessionConfig(connect=(ep,), connect_timeout_ms=5000, user=name, password=password)


@pytest.fixture
def mesh(tmp_path: Path) -> Mesh:
    scenario = tmp_path / "linked.toml"
    scenario.write_text(SCENARIO)
    return Mesh(tmp_path, scenario)


def test_lockstep_across_two_access_controlled_routers_equals_the_inprocess_run(
    mesh: Mesh, tmp_path: Path
) -> None:
    with processes(tmp_path) as procs:
        procs.append(mesh.router_a())
        procs[-1].wait_log("listening on")
        router_b, b = mesh.router_b()
        procs.append(router_b)
        router_b.wait_log("listening on")
        world_args = ["-m", "world", mesh.scenario, "--connect", mesh.a, "--wait-for", "4"]
        world_args += ["--out", str(tmp_path / "run")]
        world_args += ["--credentials", str(mesh.acl_a / "world.json")]
        world = Proc("world", world_args, tmp_path)
        procs.append(world)
        for k in range(4):
            ep, acl = (b, mesh.acl_b) if k in BEHIND_B else (mesh.a, mesh.acl_a)
            args = ["-m", "agent", "--id", str(k), "--connect", ep]
            procs.append(
                Proc(f"agent{k}", [*args, "--credentials", str(acl / f"agent-{k}.json")], tmp_path)
            )
        assert world.popen.wait(timeout=180) == 0, world.log()[-3000:]
    assert_same_as_inprocess(tmp_path / "run", mesh.scenario, tmp_path / "inproc")
    a = read_record(tmp_path / "run")
    s = summarize(a)
    assert (s["collisions"], s["reached"], s["decode_errors"]) == (0, 4, 0)


def _commands_reach_the_world(mesh: Mesh, router_ep: str, acl: Path) -> bool:
    """Whether robot 2's commands from behind ``router_ep`` (agent-2 of ``acl``) reach a
    world subscriber at router A within a few seconds."""
    got: list[bytes] = []
    with (
        open_session(mesh.client(mesh.a, mesh.acl_a, "world")) as world,
        open_session(mesh.client(router_ep, acl, "agent-2")) as agent,
    ):
        world.declare_subscriber(KEYS.cmd_vel(2), lambda s: got.append(s.payload.to_bytes()))
        deadline = time.monotonic() + 4.0  # the link forms and declarations cross it
        while not got and time.monotonic() < deadline:
            agent.put(KEYS.cmd_vel(2), b"robot 2, go")
            time.sleep(0.05)
    return bool(got)


def test_a_router_with_another_certificate_gets_nothing_through(mesh: Mesh, tmp_path: Path) -> None:
    with processes(tmp_path) as procs:
        procs.append(mesh.router_a())
        procs[-1].wait_log("listening on")
        intruder, i_ep = mesh.router_b(cert="intruder", name="router-intruder")
        procs.append(intruder)
        intruder.wait_log("listening on")
        assert not _commands_reach_the_world(mesh, i_ep, mesh.acl_b)
        router_b, b = mesh.router_b()
        procs.append(router_b)
        router_b.wait_log("listening on")
        wait_until(
            lambda: _commands_reach_the_world(mesh, b, mesh.acl_b),
            timeout_s=20.0,
            what="robot 2's command through router B",
            procs=procs,
        )

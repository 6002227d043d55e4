"""One swarm over several hosts, each with its own Zenoh router, the routers linked.

Hosts are Linux network namespaces: host 0 is the root namespace (its router, the world, some
agents); hosts 1 and 2 are namespaces joined to it by a veth pair, each running its own router
(listening on its own loopback, linked to host 0's over the veth) and agents connected to that
router only. Every Peer between hosts crosses two routers, and only towards the cells its
readers subscribe to (swarm.interest: the routers filter).

Every router enforces access control (`swarm acl`): host 0's grants its own clients and, per
linked router, the union of that host's agents (`--link`); each linked router grants its agents
their keys and host 0's router the mirror of the link (`--linked`). The links are mutual TLS,
each end naming the other by its certificate (docs/decisions.md, "Linked routers under access
control"), and every client logs in with its own credentials, from its own host's folder.

- Lockstep: the run over three routers equals the in-process run (trajectories and commands
  to 1e-9; the same summary), as a run on one router does (tests/integration/test_zenoh_swarm.py).
- Realtime: cutting host 1's link stops its robots within the watchdog's 0.5 s, while the
  robots of hosts 0 and 2 drive on (no watchdog stop, no collision); when the link returns
  host 1's robots resume and every robot reaches its goal.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from swarm.app.launcher import free_tcp_port
from swarm.metrics import summarize
from swarm.record import read_record
from tests.faults.harness import (
    STOP_TOLERANCE_S,
    Host,
    Swarm,
    Timeline,
    assert_safe,
    complete_record,
    distance_to_goal,
    finish_when_reached,
    first,
    hosts,
    ip,
    netns_unusable,
    now,
    report,
    still,
    stop_after,
    swarm,
)
from tests.integration.procs import (
    Proc,
    assert_same_as_inprocess,
    endpoint,
    swarm_cli,
    tls_args,
)

pytestmark = pytest.mark.timeout(240)
# Where each robot's agent runs: host 0 (the root namespace, beside the world) or a namespace.
PLACES = (0, 0, 1, 1, 2, 2)
CUT_HOST = 1
CUT_AT_S = 3.0
CUT_FOR_S = 2.0  # within Zenoh's 10 s lease: the routers' link survives, TCP retransmits

# Six robots on a circle swap through its centre: robots of every host meet there.
SCENARIO = """\
name = "hosts"
mode = "state"
duration_s = {duration_s}
seed = 0

[layout]
kind = "circle"
n = 6
radius_m = 2.0
center_m = [0.0, 0.0]
angle_offset_rad = 0.17
"""


@pytest.fixture(scope="module")
def netns() -> None:
    why = netns_unusable()
    if why is not None:
        pytest.skip(f"network namespaces unavailable: {why}")


@dataclass(frozen=True)
class Mesh:
    """The folders of a mesh under access control: the certificates, host 0's access control
    (``acl/0``) and each linked host's (``acl/K``)."""

    pki: Path
    acl: Path

    def credentials(self, host: int, subject: str) -> list[str]:
        return ["--credentials", str(self.acl / str(host) / f"{subject}.json")]

    def tls(self, name: str) -> list[str]:
        return tls_args(self.pki, name)


def _mesh(tmp_path: Path, scenario: Path, net: Sequence[Host]) -> Mesh:
    """Certificates for host 0's router (reached at every veth address) and for each linked
    router; the access control of every router."""
    mesh = Mesh(tmp_path / "pki", tmp_path / "acl")
    hosts_of = {
        k: ",".join(str(r) for r, p in enumerate(PLACES) if p == k) for k in range(1, len(net) + 1)
    }
    certs = ["certs", "--out", str(mesh.pki)]
    for k, h in enumerate(net, start=1):
        certs += ["--host", h.host_ip, "--client", f"host{k}"]
    swarm_cli(*certs)
    links = [arg for k in hosts_of for arg in ("--link", f"host{k}={hosts_of[k]}")]
    swarm_cli("acl", str(scenario), "--out", str(mesh.acl / "0"), *links)
    for k in hosts_of:
        out = str(mesh.acl / str(k))
        swarm_cli("acl", str(scenario), "--out", out, "--linked", f"host{k}={hosts_of[k]}")
    return mesh


@contextmanager
def linked_hosts(
    tmp_path: Path, scenario: Path, count: int
) -> Iterator[tuple[Swarm, list[Host], str, Mesh]]:
    """Host 0's router (its clients on loopback, mutual TLS on every veth), and on each of
    ``count`` namespaces a router of its own, its clients on its loopback, linked to host 0's;
    the swarm, its endpoint on loopback (the same port in every namespace: each has its own
    loopback) and the mesh's folders."""
    port = endpoint().rsplit(":", 1)[1]
    local = f"tcp/127.0.0.1:{port}"
    link_port = free_tcp_port()
    with hosts(count) as net:
        mesh = _mesh(tmp_path, scenario, net)
        with swarm(tmp_path, ep=local) as s:
            args = ["-m", "swarm", "router", "--acl", str(mesh.acl / "0"), "--listen", local]
            for h in net:
                args += ["--listen", f"tls/{h.host_ip}:{link_port}"]
            s.add(Proc("router0", [*args, *mesh.tls("router"), "--mtls"], tmp_path))
            for k, h in enumerate(net, start=1):
                args = ["-m", "swarm", "router", "--acl", str(mesh.acl / str(k)), "--listen", local]
                args += ["--connect", f"tls/{h.host_ip}:{link_port}", *mesh.tls(f"host{k}")]
                args += mesh.credentials(0, f"host{k}")
                s.add(Proc(f"router{k}", args, tmp_path, prefix=h.prefix))
            yield s, net, local, mesh


def _agents(s: Swarm, net: Sequence[Host], ep: str, mesh: Mesh) -> None:
    for rid, place in enumerate(PLACES):
        prefix = () if place == 0 else net[place - 1].prefix
        s.agent(rid, connect=ep, prefix=prefix, extra=mesh.credentials(place, f"agent-{rid}"))


@pytest.mark.usefixtures("netns")
def test_lockstep_over_three_linked_routers_matches_the_inprocess_run(tmp_path: Path) -> None:
    scenario = tmp_path / "hosts.toml"
    scenario.write_text(SCENARIO.format(duration_s=25.0))
    with linked_hosts(tmp_path, scenario, 2) as (s, net, ep, mesh):
        args = ["-m", "world", str(scenario), "--connect", ep, "--out", str(tmp_path / "world")]
        args += ["--wait-for", str(len(PLACES)), *mesh.credentials(0, "world")]
        world = s.add(Proc("world", args, tmp_path))
        _agents(s, net, ep, mesh)
        assert world.popen.wait(timeout=180) == 0, world.log()[-3000:]
    # Bit for bit, as on one router: the agents keep each neighbour's Peers by tick, whichever
    # router path or cell channel brought them first (agent.node.keep_newest).
    assert_same_as_inprocess(tmp_path / "world", str(scenario), tmp_path / "inproc")
    sa = summarize(read_record(tmp_path / "world"))
    assert sa["collisions"] == 0 and sa["reached"] == len(PLACES)


@pytest.mark.usefixtures("netns")
def test_cutting_one_hosts_link_stops_its_robots_and_the_others_drive_on(
    tmp_path: Path, record_property: Any
) -> None:
    scenario = tmp_path / "hosts.toml"
    scenario.write_text(SCENARIO.format(duration_s=60.0))
    cut_robots = [rid for rid, place in enumerate(PLACES) if place == CUT_HOST]
    with linked_hosts(tmp_path, scenario, 2) as (s, net, ep, mesh):
        world = s.world(scenario, wait_for=len(PLACES), extra=mesh.credentials(0, "world"))
        _agents(s, net, ep, mesh)
        world.wait_log("run_started", timeout_s=90)
        time.sleep(CUT_AT_S)
        link = net[CUT_HOST - 1].host_if
        before = now()
        ip("link", "set", link, "down")
        cut = (before + now()) / 2
        time.sleep(CUT_FOR_S)
        before = now()
        ip("link", "set", link, "up")
        restored = (before + now()) / 2
        finish_when_reached(world, tmp_path / "world", timeout_s=90)
    record = complete_record(tmp_path / "world")
    timeline = Timeline(record, world)
    for rid in cut_robots:
        offset = timeline.offset("watchdog_stop", rid)
        stop = stop_after(timeline, rid, fault_wall=cut, offset=offset)
        assert stop.latency_s <= STOP_TOLERANCE_S, (rid, stop.latency_s)
        resumed = first(~still(record, rid), stop.index)
        assert resumed is not None, f"robot {rid} never moved again"
        report(record_property, f"multihost_stop_s_robot{rid}", stop.latency_s)
        resume_s = float(record.t_s[resumed]) - (restored - offset)
        report(record_property, f"multihost_restore_to_motion_s_robot{rid}", resume_s)
    for rid, place in enumerate(PLACES):
        if place != CUT_HOST:  # the other hosts' robots are never held up by the cut
            assert not timeline.events("watchdog_stop", rid), rid
            assert not timeline.events("agent_left", rid), rid
    summary = assert_safe(record)
    report(record_property, "multihost_min_separation_m", summary["min_separation_m"], "m")
    assert summary["reached"] == len(PLACES), [
        distance_to_goal(record, i) for i in range(len(PLACES))
    ]

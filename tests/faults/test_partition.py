"""A network partition between hosts: each agent runs in its own Linux network namespace (its
"host"), joined to the root namespace — router and world — by a veth pair. Cutting one link
(``ip link set down``) stops that robot within 0.5 s by the world's command watchdog (the
Zenoh session itself only notices after its lease, 10 s); restoring it lets the robot resume
and the run finish without a collision. The other robot drives on throughout.

Two cuts: a short one, within the lease (the session survives, TCP retransmits), and a long
one, past it (the router drops the agent's session; the agent reconnects by itself and rejoins).
The long one is also the regression test of publishers using ``CongestionControl.BLOCK`` in
realtime: the router's queue towards the cut agent filled and held up the other agent's
``Peer`` publisher, whose robot the watchdog then stopped, ~4 s into the cut."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pytest

from tests.faults.harness import (
    STOP_TOLERANCE_S,
    Timeline,
    assert_safe,
    assert_stays_still,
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
    write_pair,
)
from tests.integration.procs import endpoint

pytestmark = pytest.mark.timeout(150)
CUT_AT_S = 3.0
LEASE_S = 10.0  # Zenoh's default transport lease


@pytest.fixture(scope="module")
def netns() -> None:
    why = netns_unusable()
    if why is not None:
        pytest.skip(f"network namespaces unavailable: {why}")


@pytest.mark.usefixtures("netns")
@pytest.mark.parametrize("cut_for_s", [1.5, LEASE_S + 2.0], ids=["within-lease", "past-lease"])
def test_cut_link_stops_its_robot_and_a_restored_link_resumes_it(
    cut_for_s: float, tmp_path: Path, record_property: Any
) -> None:
    scenario = write_pair(tmp_path, duration_s=50.0)
    port = endpoint().rsplit(":", 1)[1]
    with hosts(2) as net:
        local = f"tcp/127.0.0.1:{port}"  # the world, beside the router
        listen = [local, *(f"tcp/{h.host_ip}:{port}" for h in net)]
        with swarm(tmp_path, router_listen=listen, ep=local) as s:
            s.router()
            world = s.world(scenario, wait_for=2)
            for k, h in enumerate(net):
                s.agent(k, connect=f"tcp/{h.host_ip}:{port}", prefix=h.prefix)
            world.wait_log("run_started", timeout_s=60)
            time.sleep(CUT_AT_S)
            before = now()
            ip("link", "set", net[1].host_if, "down")
            cut = (before + now()) / 2  # the link went down during the `ip` call
            time.sleep(cut_for_s)
            before = now()
            ip("link", "set", net[1].host_if, "up")
            restored = (before + now()) / 2
            finish_when_reached(world, tmp_path / "world", timeout_s=60)
    record = complete_record(tmp_path / "world")
    timeline = Timeline(record, world)
    offset = timeline.offset("watchdog_stop", 1)  # logged on the very tick it stops the robot
    stop = stop_after(timeline, 1, fault_wall=cut, offset=offset)
    left = timeline.events("agent_left", 1)
    if cut_for_s < LEASE_S:
        assert not left, "the session noticed a cut shorter than its lease"
    else:
        assert left, "the router kept the session of an agent cut off past its lease"
        expired_s = timeline.event_wall("agent_left", 1) - cut
        report(record_property, "partition_cut_to_session_expiry_s", expired_s)
    resumed = first(~still(record, 1), stop.index)
    assert resumed is not None, "robot 1 never moved again"
    assert_stays_still(record, 1, stop.index, resumed)
    tag = "partition_long" if cut_for_s >= LEASE_S else "partition"
    report(record_property, f"{tag}_stop_s", stop.latency_s)
    resume_s = float(record.t_s[resumed]) - (restored - offset)
    report(record_property, f"{tag}_restore_to_motion_s", resume_s)
    assert stop.latency_s <= STOP_TOLERANCE_S
    # The other robot is never held up by its neighbour's cut link.
    assert not timeline.events("watchdog_stop", 0) and not timeline.events("agent_left", 0)
    summary = assert_safe(record)
    report(record_property, f"{tag}_min_separation_m", summary["min_separation_m"], "m")
    assert summary["reached"] == 2, [distance_to_goal(record, i) for i in range(2)]

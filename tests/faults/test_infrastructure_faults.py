"""The world or the router dies mid-run in realtime: agents idle and keep running, and the
swarm carries on when the process is back (a new world picks the agents up; every client
reconnects to a restarted router by itself)."""

from __future__ import annotations

import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swarm.keys import Keys
from swarm.record import read_record
from tests.faults.harness import (
    RECONNECT_SPEC_S,
    Timeline,
    assert_safe,
    assert_ticks_contiguous,
    complete_record,
    distance_to_goal,
    finish_when_reached,
    first,
    now,
    report,
    swarm,
    wait_listening,
    write_pair,
)
from tests.faults.observe import read_observed
from tests.integration.procs import Proc

pytestmark = pytest.mark.timeout(120)
KEYS = Keys()
FLUSH_S = 1.0  # the record is flushed at least this often (swarm/record.py)


def test_killed_world_leaves_agents_idle_and_a_restarted_world_picks_them_up(
    tmp_path: Path, record_property: Any
) -> None:
    scenario = write_pair(tmp_path, duration_s=35.0)
    wire = tmp_path / "cmd_vel.txt"
    with swarm(tmp_path) as s:
        s.router()
        watch = ["--connect", s.endpoint, "--key", KEYS.robot("*", "cmd_vel"), "--out", str(wire)]
        observer = s.add(Proc("observer", ["-m", "tests.faults.observe", *watch], tmp_path))
        world = s.world(scenario, name="first", wait_for=2)
        agents = [s.agent(0), s.agent(1)]
        observer.wait_log("observing")
        world.wait_log("run_started", timeout_s=60)
        time.sleep(2.0)
        killed = now()
        world.signal(signal.SIGKILL)
        world.popen.wait()
        for a in agents:
            a.wait_log("world is gone")
        time.sleep(1.5)
        assert all(a.popen.poll() is None for a in agents), "an agent exited with the world"
        restarted = now()
        second = s.world(scenario, name="second", wait_for=2)
        finish_when_reached(second, tmp_path / "second", timeout_s=60)
    # On the wire: the agents command until the world dies and not once while it is away.
    commands = [t for t, _ in read_observed(wire)]
    assert any(t < killed for t in commands)
    idle = [t - killed for t in commands if killed + 0.1 < t < restarted]
    assert not idle, f"agents commanded {len(idle)} times without a world"
    noticed = max(a.log_times("world is gone")[0] for a in agents) - killed
    report(record_property, "world_kill_noticed_by_agents_s", noticed)
    # The killed world's record: readable, every tick up to its last flush before the kill.
    partial = read_record(tmp_path / "first")
    assert partial.partial and partial.end is None
    assert_ticks_contiguous(partial)
    kill_sim = killed - Timeline(partial, world).offset("run_started")
    lost_s = kill_sim - float(partial.t_s[-1])
    report(record_property, "world_kill_record_tail_lost_s", lost_s)
    assert lost_s <= FLUSH_S + 0.1
    # The new world: both agents drive again, to the end, safely.
    record = complete_record(tmp_path / "second")
    back = first(np.isfinite(record.cmd[:, :, 0]).all(axis=1))
    assert back is not None, "the restarted world never had a command from every agent"
    started = Timeline(record, second).event_wall("run_started")
    report(record_property, "world_restart_to_commands_s", started + record.t_s[back] - restarted)
    summary = assert_safe(record)
    assert summary["reached"] == 2, [distance_to_goal(record, i) for i in range(2)]


def test_restarted_router_every_client_reconnects_and_the_run_continues(
    tmp_path: Path, record_property: Any
) -> None:
    scenario = write_pair(tmp_path, duration_s=40.0)
    with swarm(tmp_path) as s:
        router = s.router()
        world = s.world(scenario, wait_for=2)
        s.agent(0)
        s.agent(1)
        world.wait_log("run_started", timeout_s=60)
        time.sleep(3.0)
        killed = now()
        router.signal(signal.SIGKILL)
        router.popen.wait()
        restarted = now()
        s.router(name="router-restarted")  # on the same endpoint
        listening = wait_listening(s.endpoint, timeout_s=20)
        finish_when_reached(world, tmp_path / "world", timeout_s=60)
    record = complete_record(tmp_path / "world")
    timeline = Timeline(record, world)
    # Back on the world's timeline through its agent_joined events of the reconnection.
    offset = timeline.offset("agent_joined", 0, nth=1)
    commanded = np.isfinite(record.cmd[:, :, 0]).all(axis=1)
    gap = first(~commanded, timeline.index_at(killed - offset))
    assert gap is not None, "the commands never stopped while the router was away"
    back = first(commanded, gap)
    assert back is not None, "the world never heard from every agent again"
    # Reconnection: from the router accepting connections again until the world receives a
    # command from every agent — the world and both agents have reconnected, the agents have
    # seen the world's token again and have rejoined. The router's own start-up (`swarm
    # router` is a Python process: 1-2.5 s here, by the load) is measured apart.
    back_sim = float(record.t_s[back])
    reconnect_s = back_sim - (listening - offset)
    report(record_property, "router_restart_to_listening_s", listening - restarted)
    report(record_property, "router_listening_to_all_commands_s", reconnect_s)
    report(record_property, "router_restart_to_all_commands_s", back_sim - (restarted - offset))
    assert reconnect_s <= RECONNECT_SPEC_S
    summary = assert_safe(record)
    assert summary["reached"] == 2, [distance_to_goal(record, i) for i in range(2)]

"""An agent killed (SIGKILL) or frozen (SIGSTOP) mid-run in realtime: its robot stops within
0.5 s, the others carry on without collision, and the robot resumes when its agent does."""

from __future__ import annotations

import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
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
    now,
    report,
    still,
    stop_after,
    swarm,
    write_pair,
)

pytestmark = pytest.mark.timeout(120)
FAULT_AT_S = 3.0  # after the run starts: both robots are under way
OUT_S = 1.5  # how long the agent stays away


def test_killed_agent_stops_its_robot_and_a_respawned_agent_resumes_it(
    tmp_path: Path, record_property: Any
) -> None:
    scenario = write_pair(tmp_path, duration_s=35.0)
    with swarm(tmp_path) as s:
        s.router()
        world = s.world(scenario, wait_for=2)
        s.agent(0)
        victim = s.agent(1)
        world.wait_log("run_started", timeout_s=60)
        time.sleep(FAULT_AT_S)
        killed = now()
        victim.signal(signal.SIGKILL)
        time.sleep(OUT_S)
        respawned = now()
        s.agent(1, name="agent1-respawned")  # `swarm agent --id 1`, as an operator would
        finish_when_reached(world, tmp_path / "world", timeout_s=60)
    record = complete_record(tmp_path / "world")
    timeline = Timeline(record, world)
    # Its token goes with its TCP connection: the world frees the robot at once.
    stop = stop_after(timeline, 1, fault_wall=killed, offset=timeline.offset("agent_left", 1))
    # Bound from the world's side alone: its last command from agent 1 came before the kill.
    last_cmd = int(np.flatnonzero(np.isfinite(record.cmd[: stop.index, 1, 0]))[-1])
    resumed = first(~still(record, 1), stop.index)
    assert resumed is not None, "robot 1 never moved again"
    assert_stays_still(record, 1, stop.index, resumed)
    resume_s = float(record.t_s[resumed]) - (respawned - timeline.offset("agent_joined", 1, 1))
    report(record_property, "sigkill_stop_s", stop.latency_s)
    since_cmd_s = float(record.t_s[stop.index] - record.t_s[last_cmd])
    report(record_property, "sigkill_stop_after_last_command_s", since_cmd_s)
    report(record_property, "sigkill_respawn_to_motion_s", resume_s)
    assert stop.latency_s <= STOP_TOLERANCE_S
    assert since_cmd_s <= STOP_TOLERANCE_S
    summary = assert_safe(record)
    report(record_property, "sigkill_min_separation_m", summary["min_separation_m"], "m")
    assert summary["reached"] == 2, [distance_to_goal(record, i) for i in range(2)]


def test_frozen_agent_is_stopped_by_the_watchdog_and_resumes(
    tmp_path: Path, record_property: Any
) -> None:
    """SIGSTOP keeps the agent's TCP connection and liveliness token (it would take the lease,
    10 s, to notice): the world's command watchdog is what stops its robot."""
    scenario = write_pair(tmp_path, duration_s=35.0)
    with swarm(tmp_path) as s:
        s.router()
        world = s.world(scenario, wait_for=2)
        s.agent(0)
        victim = s.agent(1)
        world.wait_log("run_started", timeout_s=60)
        time.sleep(FAULT_AT_S)
        frozen = now()
        victim.signal(signal.SIGSTOP)
        time.sleep(OUT_S)
        thawed = now()
        victim.signal(signal.SIGCONT)
        finish_when_reached(world, tmp_path / "world", timeout_s=60)
    record = complete_record(tmp_path / "world")
    timeline = Timeline(record, world)
    # The watchdog_stop event is logged on the very tick whose command it replaces by a stop.
    offset = timeline.offset("watchdog_stop", 1)
    stop = stop_after(timeline, 1, fault_wall=frozen, offset=offset)
    assert not timeline.events("agent_left", 1), "liveliness noticed the freeze"
    assert not timeline.events("watchdog_stop", 0), "the frozen agent held up the other one"
    resumed = first(~still(record, 1), stop.index)
    assert resumed is not None, "robot 1 never moved again"
    assert_stays_still(record, 1, stop.index, resumed)
    resume_s = float(record.t_s[resumed]) - (thawed - offset)
    report(record_property, "sigstop_stop_s", stop.latency_s)
    report(record_property, "sigcont_to_motion_s", resume_s)
    assert stop.latency_s <= STOP_TOLERANCE_S
    summary = assert_safe(record)
    report(record_property, "sigstop_min_separation_m", summary["min_separation_m"], "m")
    assert summary["reached"] == 2, [distance_to_goal(record, i) for i in range(2)]
    assert record.end is not None and record.end["counters"]["watchdog_stops"] == 1

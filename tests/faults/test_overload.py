"""A stalled agent in realtime (its inputs reach it 150 ms late, --inject-delay-ms): past the
staleness bound derived from the safety margin (swarm.staleness: 6 ticks = 120 ms for a Burger
at 50 Hz) its robot must not move on what it answers. The agent brakes itself (stale_brakes), the
world refuses its late commands (stale_commands), and the other robot drives around it to its
goal without contact."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swarm.staleness import StalenessBound
from tests.faults.harness import (
    DT_S,
    assert_safe,
    complete_record,
    distance_to_goal,
    finish_when_reached,
    report,
    still,
    swarm,
)

pytestmark = pytest.mark.timeout(150)
# Robot 1 stands 0.3 m beside robot 0's straight path (closer than 2r + δ = 0.35 m): robot 0
# has to pass it. Robot 1's goal is its start, so the run ends once robot 0 is home.
SCENARIO = """\
name = "stalled"
mode = "state"
duration_s = 40.0
seed = 0

[layout]
kind = "explicit"

[[robots]]
start = { x_m = -1.5, y_m = 0.0, theta_rad = 0.0 }
goal = { x_m = 1.5, y_m = 0.0 }

[[robots]]
start = { x_m = 0.0, y_m = 0.3, theta_rad = 3.141592653589793 }
goal = { x_m = 0.0, y_m = 0.3 }
"""
DELAY_MS = 150  # > the bound: every input of agent 1 is too old to act on


def _agent_counters(log: str) -> dict[str, int]:
    found = re.search(r'(\{"event": "counters".*\})\s*$', log, re.MULTILINE)
    assert found, f"no counters line in the agent's log:\n{log[-2000:]}"
    counters: dict[str, int] = json.loads(found.group(1))["counters"]
    return counters


def test_a_stalled_agent_brakes_its_robot_and_the_other_passes_it(
    tmp_path: Path, record_property: Any
) -> None:
    bound = StalenessBound.of(safety_margin_m=0.05, v_max_mps=0.22, dt_s=DT_S)
    assert DELAY_MS * 1e-3 > bound.command_ticks * DT_S  # the premise of the test
    scenario = tmp_path / "stalled.toml"
    scenario.write_text(SCENARIO)
    with swarm(tmp_path) as s:
        s.router()
        world = s.world(scenario, wait_for=2)
        healthy = s.agent(0)
        stalled = s.agent(1, extra=["--inject-delay-ms", str(DELAY_MS)])
        stalled.wait_log(f"delay {DELAY_MS} ms")
        finish_when_reached(world, tmp_path / "world", timeout_s=100)
        healthy.stop()
        stalled.stop()
    record = complete_record(tmp_path / "world")
    summary = assert_safe(record)
    report(record_property, "stalled_min_separation_m", summary["min_separation_m"], "m")
    assert distance_to_goal(record, 0) <= record.scenario["goal"]["tolerance_m"]
    assert still(record, 1).all(), "the stalled robot moved"
    assert record.end is not None
    stale_commands = record.end["counters"]["stale_commands"]
    report(record_property, "stalled_stale_commands", stale_commands, "")
    # Agent 1 answers every odometry it gets (all of them 150 ms late): the world refuses them.
    assert stale_commands > 0.5 * record.tick.size
    brakes = _agent_counters(stalled.log())["stale_brakes"]
    report(record_property, "stalled_stale_brakes", brakes, "")
    assert brakes > 0.5 * record.tick.size
    assert _agent_counters(healthy.log())["stale_brakes"] == 0
    # The healthy agent's commands were all applied (none refused as stale), and it moved.
    assert np.isfinite(record.cmd[:, 0, 0]).mean() > 0.9

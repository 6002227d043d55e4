"""30 % message loss and 50 ms of delay on every agent's inputs (odom, scan, peer), injected
by configuration (:mod:`swarm.faults`), in a realtime run of a crowded swap: no collision, every
robot home. The agents plan from their odometry predicted forward by its age (agent/node.py)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

from swarm.faults import ENV_DELAY_MS, ENV_LOSS, ENV_SEED
from tests.faults.harness import (
    assert_safe,
    complete_record,
    distance_to_goal,
    finish_when_reached,
    report,
    swarm,
    write_circle,
)
from tests.integration.procs import ENV

pytestmark = pytest.mark.timeout(150)
N = 4
LOSS = 0.3
DELAY_MS = 50


def _dropped(log: str) -> tuple[int, int]:
    found = re.search(r"injected faults dropped (\d+) of (\d+) samples", log)
    assert found, f"no injection count in the agent's log:\n{log[-2000:]}"
    return int(found.group(1)), int(found.group(2))


def test_loss_and_delay_on_agent_inputs_cause_no_collision(
    tmp_path: Path, record_property: Any
) -> None:
    scenario = write_circle(tmp_path, n=N, radius_m=1.25, duration_s=45.0)
    with swarm(tmp_path) as s:
        s.router()
        world = s.world(scenario, wait_for=N)
        flags = ["--inject-loss", str(LOSS), "--inject-delay-ms", str(DELAY_MS)]
        agents = [s.agent(i, extra=[*flags, "--inject-seed", str(i)]) for i in range(N - 1)]
        # The last one is configured through the environment, as a launcher would do it.
        env = {**ENV, ENV_LOSS: str(LOSS), ENV_DELAY_MS: str(DELAY_MS), ENV_SEED: str(N - 1)}
        agents.append(s.agent(N - 1, env=env))
        for a in agents:
            a.wait_log(f"injecting faults on the receive path: loss 30%, delay {DELAY_MS} ms")
        finish_when_reached(world, tmp_path / "world", timeout_s=90)
        for a in agents:
            a.stop()
    record = complete_record(tmp_path / "world")
    summary = assert_safe(record)
    report(record_property, "loss_delay_min_separation_m", summary["min_separation_m"], "m")
    assert summary["reached"] == N, [distance_to_goal(record, i) for i in range(N)]
    dropped, received = map(sum, zip(*(_dropped(a.log()) for a in agents), strict=True))
    report(record_property, "loss_delay_dropped_share", dropped / received, "")
    assert abs(dropped / received - LOSS) < 0.03
    # Every command answers odometry at least two ticks old: the delay was there.
    assert record.end is not None
    late = record.end["extra"]["late_commands"]
    report(record_property, "loss_delay_late_command_share", late / (N * record.tick.size), "")
    assert late / (N * record.tick.size) > 0.5

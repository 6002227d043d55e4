"""A world restarted with ANOTHER scenario: the running agents re-join and adopt its Assignment
in full — goal, mode and controller — without being restarted (issue 23; in compose,
``SCENARIO=circle10 docker compose up -d world`` on a running stack).

Real processes on real Zenoh, realtime as in compose: a world with scenario A (a head-on swap
in mode state), two agents drive it; the world is killed and one with scenario B starts (a
parallel drive in mode tracking: other starts, other goals, another mode and so other
subscriptions). The same two agent processes bring both of B's robots to B's goals: driving to
A's would leave each ~1.3 m or more from its goal."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest

from tests.faults.harness import (
    assert_safe,
    complete_record,
    distance_to_goal,
    finish_when_reached,
    swarm,
    write_pair,
)

pytestmark = pytest.mark.timeout(150)

PARALLEL = """\
# Two robots drive side by side, 1 m apart, in mode tracking (no neighbours read).
name = "parallel"
mode = "tracking"
duration_s = 30.0
seed = 0

[layout]
kind = "explicit"

[[robots]]
start = { x_m = -1.0, y_m = 0.5, theta_rad = 0.0 }
goal = { x_m = 1.0, y_m = 0.5 }

[[robots]]
start = { x_m = -1.0, y_m = -0.5, theta_rad = 0.0 }
goal = { x_m = 1.0, y_m = -0.5 }
"""


def test_agents_adopt_the_scenario_of_a_world_restarted_with_another(tmp_path: Path) -> None:
    pair = write_pair(tmp_path, duration_s=30.0)
    parallel = tmp_path / "parallel.toml"
    parallel.write_text(PARALLEL)
    with swarm(tmp_path) as s:
        s.router()
        first = s.world(pair, name="first", wait_for=2)
        agents = [s.agent(0), s.agent(1)]
        for a in agents:
            a.wait_log("driving robot", timeout_s=60)
        first.wait_log("run_started", timeout_s=60)
        time.sleep(2.0)  # both drive scenario A
        first.signal(signal.SIGKILL)
        first.popen.wait()
        for a in agents:
            a.wait_log("world is gone")
        second = s.world(parallel, name="second", wait_for=2)
        finish_when_reached(second, tmp_path / "second", timeout_s=60)
        assert all(a.popen.poll() is None for a in agents), "an agent exited: not adopted"
        for rid, a in enumerate(agents):
            assert f"driving robot {rid} of parallel in mode tracking" in a.log()
        # The world names its run folder at start and at the end (compose: in the runs volume).
        named = f"run folder {(tmp_path / 'second').resolve()}"
        assert second.log().count(named) == 2, second.log()[-2000:]
    record = complete_record(tmp_path / "second")
    summary = assert_safe(record)
    assert summary["reached"] == 2, [distance_to_goal(record, i) for i in range(2)]

"""The realtime world's choice of command per robot and tick (world.node, no Zenoh session):
a command is applied only while its stamp is within the staleness bound of the tick and it
arrived less than hold_max_s ago; otherwise the robot brakes, and each refusal is counted."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from swarm.messages import Cmd
from swarm.scenario import load_scenario
from swarm.session import SessionConfig
from swarm.staleness import StalenessBound
from world.node import WorldNode, WorldNodeConfig, tick_due

NOW = 1000.0  # a monotonic wall time (s)
TICK = 200


@pytest.fixture
def world(tmp_path: Path) -> WorldNode:
    scenario = load_scenario("headon")  # two robots
    config = WorldNodeConfig(
        scenario=scenario,
        out_dir=tmp_path,
        session=SessionConfig(),  # never opened
        realtime=True,
    )
    return WorldNode(config)


def _bound(world: WorldNode) -> int:
    robot = world.cfg.scenario.robot
    return StalenessBound.of(
        safety_margin_m=robot.safety_margin_m,
        v_max_mps=robot.v_max_mps,
        dt_s=world.episode.world.dt_s,
    ).command_ticks


def _give(world: WorldNode, robot: int, *, tick: int, arrived_s_ago: float) -> None:
    world._cmds[robot] = Cmd(t_s=tick * 0.02, tick=tick, v_mps=0.2, omega_radps=0.1)
    world._cmd_wall[robot] = NOW - arrived_s_ago


def test_the_bound_of_a_burger_at_50_hz_is_six_ticks(world: WorldNode) -> None:
    assert _bound(world) == 6


def test_a_command_within_the_bound_is_applied_and_one_beyond_brakes(world: WorldNode) -> None:
    n_max = _bound(world)
    _give(world, 0, tick=TICK - n_max, arrived_s_ago=0.01)  # as old as allowed
    _give(world, 1, tick=TICK - n_max - 1, arrived_s_ago=0.01)  # one tick older
    cmds, stopped = world._realtime_commands(TICK, NOW, n_max)
    np.testing.assert_array_equal(cmds[0], (0.2, 0.1))
    assert np.isnan(cmds[1]).all()  # NaN: the simulator stops the robot (world.sim.saturate)
    assert world.episode.counters["stale_commands"] == 1
    assert world._late == 1  # robot 0's command was applied, but not for this tick
    assert stopped == []


def test_a_command_stamped_in_the_future_brakes(world: WorldNode) -> None:
    _give(world, 0, tick=TICK + 1, arrived_s_ago=0.0)
    cmds, _ = world._realtime_commands(TICK, NOW, _bound(world))
    assert np.isnan(cmds[0]).all()
    assert world.episode.counters["stale_commands"] == 1


def test_silent_agents_are_held_then_stopped_by_the_watchdog(world: WorldNode) -> None:
    cfg = world.cfg
    assert cfg.hold_max_s < cfg.watchdog_s
    # Fresh stamp, but nothing arrived for longer than hold_max_s: held at rest (not "stale").
    _give(world, 0, tick=TICK, arrived_s_ago=cfg.hold_max_s + 0.001)
    _give(world, 1, tick=TICK, arrived_s_ago=cfg.watchdog_s + 0.001)
    cmds, stopped = world._realtime_commands(TICK, NOW, _bound(world))
    assert np.isnan(cmds).all()
    c = world.episode.counters
    assert (c["hold_stops"], c["watchdog_stops"], c["stale_commands"]) == (1, 1, 0)
    assert stopped == [1]
    _, stopped = world._realtime_commands(TICK + 1, NOW + 0.02, _bound(world))
    assert stopped == [] and c["watchdog_stops"] == 1  # counted once per silence


def test_a_late_tick_slips_the_schedule_instead_of_catching_up() -> None:
    dt = 0.02
    assert tick_due(10.0, 10.0 + dt, dt) == (10.0, False)  # up to one period late: on schedule
    assert tick_due(10.0, 10.0 + dt + 1e-6, dt) == (10.0 + dt + 1e-6, True)  # later: from now

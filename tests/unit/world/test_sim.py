"""The world's batched payloads (WorldModel.odom_payloads, scan_payloads) against the messages
that WorldModel.odom and WorldModel.scans build, encoded one by one by the generic encoder."""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest

from swarm.scenario import parse_scenario, scenario_path
from world.sim import WorldModel, WorldState


def _moving_world() -> tuple[WorldModel, WorldState]:
    """The vision scenario (robots and obstacles) a few ticks in, every robot on its own arc."""
    world = WorldModel(parse_scenario(tomllib.loads(scenario_path("vision").read_text())))
    n = world.n_robots
    commands = np.column_stack((np.full(n, 0.2), np.linspace(-1.0, 1.0, n)))
    state = world.initial_state()
    for _ in range(7):
        state = world.step(state, commands)
    return world, state


def test_odometry_payloads_are_each_odom_encoded() -> None:
    world, state = _moving_world()
    want = [world.odom(state, i).encode() for i in range(world.n_robots)]
    assert world.odom_payloads(state) == want
    reported = state.pose + np.random.default_rng(1).normal(0.0, 0.05, state.pose.shape)
    assert world.odom_payloads(state, pose=reported) == [
        dataclasses.replace(
            world.odom(state, i), x_m=float(x), y_m=float(y), theta_rad=float(th)
        ).encode()
        for i, (x, y, th) in enumerate(reported.tolist())
    ]


@pytest.mark.parametrize("varied", [False, True])
def test_scan_payloads_are_each_scan_encoded(varied: bool) -> None:
    """Noise on (the same draws on both paths), one beam count or several, stamps shared or
    one per robot."""
    world, state = _moving_world()
    n = world.n_robots
    beams = np.array([360, 357, 363, 360, 357][:n]) if varied else None
    stamps = state.t_s + np.linspace(-0.01, 0.01, n) if varied else None
    scans = world.scans(state, np.random.default_rng(5), beams=beams)
    if stamps is not None:
        scans = [dataclasses.replace(s, t_s=t) for s, t in zip(scans, stamps.tolist(), strict=True)]
    got = world.scan_payloads(state, np.random.default_rng(5), beams=beams, stamps_s=stamps)
    assert got == [s.encode() for s in scans]
    assert len({len(s.ranges_m) for s in scans}) == (3 if varied else 1)

"""swarm.plausible's bounds, and the node boundaries that apply them: an implausible message is
dropped and counted like a malformed one (agent, world, hardware adapter), and an agent whose
control step raises brakes, counts it and goes on."""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from agent.build import build_controller
from agent.control.controller import Controller
from agent.control.pipeline import Observation
from agent.node import AgentNode, AgentNodeConfig
from hw_adapter.node import HwNode, HwNodeConfig
from swarm.config.control import ControlConfig
from swarm.interest import CellGrid, Hearing
from swarm.join import Grant, token_attachment
from swarm.keys import Keys
from swarm.messages import Cmd, Odom, Peer, Scan
from swarm.plausible import (
    OPEN_TICK_MAX,
    POSITION_MARGIN_M,
    STAMP_WINDOW_S,
    Bounds,
    cmd_reason,
    odom_reason,
    peer_reason,
    scan_reason,
)
from swarm.scenario import load_scenario
from swarm.session import SessionConfig
from tests.fakes.messages import FakeSample
from world.node import WorldNode, WorldNodeConfig

KEYS = Keys()
CIRCLE = load_scenario("circle")
B = Bounds.from_scenario(CIRCLE)
ODOM = Odom(t_s=10.0, tick=500, x_m=1.0, y_m=-1.0, theta_rad=0.5, v_mps=0.2, omega_radps=1.0)
PEER = Peer(
    t_s=9.98,
    tick=499,
    id=1,
    x_m=0.0,
    y_m=0.0,
    vx_mps=0.1,
    vy_mps=0.1,
    ax_mps2=0.5,
    ay_mps2=-0.5,
    radius_m=0.15,
)


def _with(msg: Any, **changes: Any) -> Any:
    return type(msg)(**{**msg.__dict__, **changes})


def test_bounds_of_the_circle() -> None:
    r = CIRCLE.robot
    assert B.x_m == (-2.5 - POSITION_MARGIN_M, 2.5 + POSITION_MARGIN_M)
    assert B.speed_mps == pytest.approx(10 * r.v_max_mps)
    assert B.accel_mps2 == pytest.approx(10 * 2 * r.v_max_mps * 50.0)  # a reversal in one tick
    assert B.n_robots == 5
    assert B.t_s == (-STAMP_WINDOW_S, 90.0 + STAMP_WINDOW_S)
    assert Bounds.from_scenario(CIRCLE, run_clock=False).tick_max == OPEN_TICK_MAX


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"x_m": 1e200}, "position"),
        ({"y_m": -30.0}, "position"),
        ({"theta_rad": 1e300}, "theta"),
        ({"v_mps": 2.3}, "v_mps"),
        ({"omega_radps": -1e10}, "omega"),
        ({"t_s": 1e300}, "t_s"),
        ({"tick": 2**62}, "tick"),
    ],
)
def test_implausible_odometry(changes: dict[str, Any], words: str) -> None:
    assert odom_reason(B, ODOM) is None
    why = odom_reason(B, _with(ODOM, **changes))
    assert why is not None and words in why


@pytest.mark.parametrize(
    ("changes", "key_id", "words"),
    [
        ({"id": 5}, 5, "no such robot"),
        ({}, 2, "key"),
        ({"x_m": 1e200}, 1, "position"),
        ({"vx_mps": 1e10}, 1, "velocity"),
        ({"ay_mps2": 1e5}, 1, "acceleration"),
        ({"radius_m": 1.0}, 1, "radius"),
        ({"t_s": 10.0 + STAMP_WINDOW_S + 1}, 1, "from now"),
    ],
)
def test_implausible_peer(changes: dict[str, Any], key_id: int, words: str) -> None:
    assert peer_reason(B, PEER, key_id=1, now_t_s=ODOM.t_s) is None
    why = peer_reason(B, _with(PEER, **changes), key_id=key_id, now_t_s=ODOM.t_s)
    assert why is not None and words in why


def test_scans_and_commands() -> None:
    scan = Scan(
        t_s=10.0,
        tick=500,
        angle_min_rad=-math.pi,
        angle_increment_rad=2 * math.pi / 360,
        range_min_m=0.12,
        range_max_m=3.5,
        ranges_m=np.full(360, 1.0, dtype=np.float32),
    )
    assert scan_reason(B, scan, now_t_s=10.0) is None
    assert "range_max" in (scan_reason(B, _with(scan, range_max_m=1e300), now_t_s=10.0) or "")
    assert "from now" in (scan_reason(B, _with(scan, t_s=50.0), now_t_s=10.0) or "")
    cmd = Cmd(t_s=10.0, tick=500, v_mps=0.5, omega_radps=-3.0)  # beyond the limits: valid
    assert cmd_reason(B, cmd, now_tick=500) is None
    assert "beyond" in (cmd_reason(B, _with(cmd, v_mps=50.0), now_tick=500) or "")
    assert "ahead" in (cmd_reason(B, _with(cmd, tick=502), now_tick=500) or "")


def _sample(key: str, msg: Any) -> Any:
    return FakeSample(key, msg.encode())


def test_agent_drops_and_counts_implausible_odometry() -> None:
    node = AgentNode(AgentNodeConfig(session=SessionConfig()))
    node._bounds = B
    stored: list[Odom] = []
    on_sample = node._decoder(Odom.decode, stored.append, check=node._check_odom)
    on_sample(_sample(KEYS.odom(0), _with(ODOM, x_m=1e308)))  # type: ignore[arg-type]
    assert stored == [] and node.counters["implausible"] == 1
    on_sample(_sample(KEYS.odom(0), ODOM))  # type: ignore[arg-type]
    assert stored == [ODOM] and node._now_t_s == ODOM.t_s
    # A Peer stamped 1e300 s is "now"-checked against that odometry.
    assert node._check_peer(_with(PEER, t_s=1e300), KEYS.peer(1, (0, 0))) is not None
    assert node._check_peer(PEER, KEYS.peer(1, (0, 0))) is None


def test_agent_brakes_and_goes_on_when_a_step_raises(caplog: pytest.LogCaptureFixture) -> None:
    node = AgentNode(AgentNodeConfig(session=SessionConfig()))
    ctrl = build_controller(CIRCLE, 0)
    moving = _with(ODOM, x_m=2.4, y_m=0.0, theta_rad=math.pi, v_mps=0.2)

    def broken(state: Any, obs: Observation) -> Any:
        raise KeyError("a bug")

    ctrl._mode_step = broken
    with caplog.at_level(logging.ERROR, logger="agent"):
        for _ in range(3):
            cmd, state, diag = node._control(ctrl, ctrl.initial_state(), Observation(odom=moving))
            assert 0.0 <= cmd.v_mps < moving.v_mps and cmd.omega_radps == 0.0  # braking
            assert "KeyError" in diag.step_fault and state.faulted
    assert sum("Traceback" in r.getMessage() for r in caplog.records) == 1  # once


def test_controller_turns_a_numeric_fault_into_braking() -> None:
    ctrl: Controller = build_controller(CIRCLE, 0)
    moving = _with(ODOM, x_m=2.4, y_m=0.0, theta_rad=math.pi, v_mps=0.2)
    peer = _with(PEER, x_m=1e200)  # the Peer: x² overflows
    cmd, state, diag = ctrl.step(ctrl.initial_state(), Observation(odom=moving, peers=[peer]))
    assert diag.step_fault.startswith("OverflowError")
    assert cmd.v_mps == pytest.approx(0.2 - CIRCLE.robot.accel_max_mps2 * ctrl.dt_s)
    cmd, state, diag = ctrl.step(state, Observation(odom=_with(moving, t_s=10.02)))
    assert diag.step_fault == "" and not state.faulted


def test_world_drops_and_counts_an_implausible_command(tmp_path: Path) -> None:
    world = WorldNode(WorldNodeConfig(scenario=CIRCLE, out_dir=tmp_path, session=SessionConfig()))
    world._on_cmd(_sample(KEYS.cmd_vel(1), Cmd(t_s=0.0, tick=0, v_mps=50.0, omega_radps=0.0)))
    assert world._cmds[1] is None and world.episode.counters["implausible"] == 1
    grant = world._claims.decide(1, rejoin=False, now_s=time.monotonic())
    assert isinstance(grant, Grant)
    ok = _sample(KEYS.cmd_vel(1), Cmd(t_s=0.0, tick=0, v_mps=0.3, omega_radps=0.0))
    ok.attachment = FakeSample._Payload(token_attachment(grant.token))  # from its agent
    world._on_cmd(ok)
    assert world._cmds[1] is not None and world.episode.counters["decode_errors"] == 0
    assert world.episode.counters["spoofed_commands"] == 0


def test_hw_adapter_sends_nothing_for_an_implausible_command() -> None:
    node = HwNode(
        HwNodeConfig(robot_id=0, swarm_session=SessionConfig(), ros_session=SessionConfig())
    )
    sent: list[Cmd] = []

    class Robot:
        def send_cmd(self, cmd: Cmd) -> None:
            sent.append(cmd)

    node._transport = Robot()  # type: ignore[assignment]
    node._on_cmd(_sample(KEYS.cmd_vel(0), Cmd(t_s=0.0, tick=0, v_mps=-50.0, omega_radps=0.0)))
    assert sent == [] and node.counters["implausible"] == 1
    node._on_cmd(_sample(KEYS.cmd_vel(0), Cmd(t_s=0.0, tick=0, v_mps=0.1, omega_radps=0.0)))
    assert len(sent) == 1


def test_agent_drops_a_peer_on_the_key_of_another_cell() -> None:
    """A Peer travels on its own cell's key (swarm.interest): on another's it would be heard
    by the wrong agents, and is refused as implausible."""
    node = AgentNode(AgentNodeConfig(session=SessionConfig()))
    node._bounds = B
    grid = CellGrid.of(ControlConfig(), v_max_mps=0.22)
    node._hearing = Hearing(grid)
    own = grid.cell_of(PEER.x_m, PEER.y_m)
    assert node._check_peer(PEER, KEYS.peer(1, own)) is None
    why = node._check_peer(PEER, KEYS.peer(1, (own[0] + 1, own[1])))
    assert why is not None and "cell" in why

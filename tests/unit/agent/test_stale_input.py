"""The agent's realtime staleness check (agent.node.AgentNode._stale_input, no Zenoh session):
it brakes on odometry older than the bound and on a near neighbour's Peer older than the bound,
and not on a far one, nor on a silent one (older than peer_timeout_s: a standing disc for the
controller, so that a dead neighbour never freezes the others)."""

from __future__ import annotations

import pytest

from agent.build import build_controller
from agent.control.controller import Controller
from agent.node import AgentNode, AgentNodeConfig, _LoopState
from swarm.messages import Odom, Peer
from swarm.scenario import load_scenario
from swarm.session import SessionConfig
from swarm.staleness import StalenessBound

T_S = 10.0  # the odometry's sim time


@pytest.fixture(scope="module")
def controller() -> Controller:
    return build_controller(load_scenario("headon"), 0)


class Check:
    """``_stale_input`` of one agent on robot 0's odometry at ``T_S``, with the given inputs."""

    def __init__(self, controller: Controller) -> None:
        self.node = AgentNode(AgentNodeConfig(session=SessionConfig()))  # never opened
        self.controller = controller
        robot = controller.robot
        self.bound = StalenessBound.of(
            safety_margin_m=robot.safety_margin_m,
            v_max_mps=robot.limits.v_max_mps,
            dt_s=controller.dt_s,
        )
        self.loop = _LoopState(state=controller.initial_state(), bound=self.bound)
        self.odom = Odom(
            t_s=T_S, tick=500, x_m=0.0, y_m=0.0, theta_rad=0.0, v_mps=0.2, omega_radps=0.0
        )

    def __call__(self, *, age_s: float = 0.0, peers: tuple[Peer, ...] = ()) -> str | None:
        return self.node._stale_input(self.loop, self.controller, self.odom, age_s, list(peers))


@pytest.fixture
def check(controller: Controller) -> Check:
    return Check(controller)


def _peer(*, x_m: float, age_s: float) -> Peer:
    return Peer(
        t_s=T_S - age_s,
        tick=0,
        id=1,
        x_m=x_m,
        y_m=0.0,
        vx_mps=-0.2,
        vy_mps=0.0,
        ax_mps2=0.0,
        ay_mps2=0.0,
        radius_m=0.15,
    )


def test_fresh_inputs_are_acted_on(check: Check) -> None:
    assert check(age_s=0.01, peers=(_peer(x_m=0.4, age_s=0.02),)) is None


def test_old_odometry_brakes(check: Check) -> None:
    bound = check.bound
    assert check(age_s=bound.odom_age_max_s) is None
    why = check(age_s=bound.odom_age_max_s + 0.005)
    assert why is not None and "odometry 105 ms old" in why


def test_a_near_stale_peer_brakes_a_far_or_silent_one_does_not(check: Check) -> None:
    bound = check.bound
    stale_s = bound.peer_age_max_s + 0.05  # 184 ms
    # Contact distance 2r + δ = 0.35 m; reach 2 · 0.22 · (0.184 + 0.12) = 0.134 m.
    assert "robot 1's Peer" in (check(peers=(_peer(x_m=0.45, age_s=stale_s),)) or "")
    assert check(peers=(_peer(x_m=0.6, age_s=stale_s),)) is None  # too far to matter
    assert check(peers=(_peer(x_m=0.45, age_s=bound.peer_age_max_s - 0.001),)) is None
    silent_s = 0.5 + 0.01  # > ControlConfig.peer_timeout_s: its robot stands (the controller's)
    assert check(peers=(_peer(x_m=0.45, age_s=silent_s),)) is None

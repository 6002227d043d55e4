"""The mode registry against the table of modes (swarm.modes), and a smoke test of every
registered mode on a shipped scenario: a few closed-loop steps give finite commands within the
limits, the mode's own state type and well-formed diagnostics (mujoco_playground's smoke test
of every registered environment)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.build import build_controller
from agent.control.modes import REGISTRY
from agent.control.pipeline import Diagnostics, ModeState, Observation
from swarm.geometry import integrate_pose
from swarm.messages import Cmd, Odom, Peer, QpStatus, Scan
from swarm.modes import MODE_NAMES, MODES, find_mode, mode_spec
from swarm.scenario import load_scenario

STEPS = 30


def test_the_registry_covers_exactly_the_table_of_modes() -> None:
    assert tuple(REGISTRY) == MODE_NAMES
    assert len(set(MODE_NAMES)) == len(MODES)  # no mode twice


def test_the_table_is_consistent() -> None:
    for spec in MODES:
        assert mode_spec(spec.name) is spec and find_mode(spec.name) is spec
        assert spec.description
        assert not (spec.reads_scan and spec.reads_peers)  # our modes sense one way or the other
        assert spec.publishes_peer == spec.reads_peers  # who reads Peers sends one
        assert not spec.tracks_robots or spec.reads_scan  # estimates come from the scan
    assert [m.name for m in MODES if m.is_baseline] == ["robotarium", "orca"]
    assert [m.name for m in MODES if m.reads_scan] == ["vision", "brake"]
    assert find_mode("fly") is None
    with pytest.raises(ValueError, match="available"):
        mode_spec("fly")


def _scan(t_s: float, tick: int, pose: tuple[float, float, float], wall_x_m: float) -> Scan:
    """A 360-beam scan of a wall x = wall_x_m seen from ``pose``; inf where it is out of range."""
    beams, r_max = 360, 3.5
    ang = pose[2] + np.arange(beams) * (2 * math.pi / beams)
    with np.errstate(divide="ignore"):
        r = (wall_x_m - pose[0]) / np.cos(ang)
    r = np.where((r > 0.12) & (r < r_max), r, np.inf)
    return Scan(
        t_s=t_s,
        tick=tick,
        angle_min_rad=0.0,
        angle_increment_rad=2 * math.pi / beams,
        range_min_m=0.12,
        range_max_m=r_max,
        ranges_m=r.astype(np.float32),
    )


@pytest.mark.parametrize("mode", MODE_NAMES)
def test_every_mode_steps_a_shipped_scenario(mode: str) -> None:
    """Robot 0 of the head-on pair, robot 1 standing in its way (a Peer every tick, a wall in
    its scan): every step's command is finite, within the limits, of the right types."""
    scenario = load_scenario("headon", mode=mode)
    ctrl = build_controller(scenario, 0)
    spec, lim, dt = mode_spec(mode), ctrl.robot.limits, ctrl.dt_s
    start, other = scenario.robots[0].start, scenario.robots[1].start
    pose, v = (start.x_m, start.y_m, start.theta_rad), 0.0
    state = ctrl.initial_state()
    assert isinstance(state, ModeState) and state.steps == 0
    for k in range(1, STEPS + 1):
        t = k * dt
        odom = Odom(t_s=t, tick=k, x_m=pose[0], y_m=pose[1], theta_rad=pose[2], v_mps=v,
                    omega_radps=0.0)  # fmt: skip
        peer = Peer(t_s=t - dt, tick=k - 1, id=1, x_m=other.x_m, y_m=other.y_m, vx_mps=0.0,
                    vy_mps=0.0, ax_mps2=0.0, ay_mps2=0.0, radius_m=ctrl.robot.radius_m)  # fmt: skip
        obs = Observation(
            odom=odom,
            scan=_scan(t, k, pose, other.x_m) if spec.reads_scan else None,
            peers=[peer] if spec.reads_peers else (),
        )
        cmd, new_state, diag = ctrl.step(state, obs)
        assert isinstance(cmd, Cmd) and isinstance(diag, Diagnostics)
        assert type(new_state) is type(state) and new_state.steps == k
        assert (cmd.t_s, cmd.tick) == (t, k)
        assert math.isfinite(cmd.v_mps) and math.isfinite(cmd.omega_radps)
        assert abs(cmd.v_mps) <= lim.v_max_mps + 1e-9
        assert abs(cmd.omega_radps) <= lim.omega_max_radps + 1e-9
        assert abs(cmd.v_mps - v) <= lim.accel_max_mps2 * dt + 1e-9
        assert isinstance(diag.qp_status, QpStatus) and diag.qp_status != QpStatus.INFEASIBLE
        assert all(math.isfinite(x) for x in (*diag.z_track, *diag.z_safe, *diag.bias))
        assert new_state.last_t_s == t and new_state.qp_failures == 0
        if spec.publishes_peer:
            msg = ctrl.peer_message(odom, new_state)
            assert msg.id == 0 and (msg.ax_mps2, msg.ay_mps2) == tuple(new_state.z_applied)
        pose, v, state = integrate_pose(pose, cmd.v_mps, cmd.omega_radps, dt), cmd.v_mps, new_state
    assert state.steps == STEPS
    assert v > 0.0  # it set off towards its goal

"""Obstacle tracks of mode brake (agent.control.perception.obstacles) and their barrier row,
against scans ray cast by the simulator from discs and walls we placed (the truth is known).

Tolerances: a walker's velocity within 5 cm/s after 2 s of 10 Hz scans (the filter's speed σ
settles near 3.5 cm/s with the segment-centroid detections; 5 cm/s is well inside the margin
between 0.1 m/s and the 0.05 m/s static threshold); the barrier row's hand-computed values to
1e-12 (a few floating-point operations).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.control.barriers import RECOVERY_FRACTION, moving_point_row
from agent.control.perception.obstacles import ObstacleState, update_obstacles
from swarm.config.perception import PerceptionConfig
from tests.unit.agent.test_perception import lidar, make_scan

CFG = PerceptionConfig()
DT_S = 0.1
ARENA = (np.array([-3.0, -3.0]), np.array([3.0, 3.0]))


def _run(*, walker0, walker_v, radius_m, ego_v, seed: int, scans: int = 20):
    """The obstacle state after ``scans`` scans of an ego driving at ``ego_v`` along x from
    the origin (heading rotating slowly), a walker from ``walker0`` at ``walker_v``."""
    model = lidar(noise_std_m=0.01)
    rng = np.random.default_rng(seed)
    state = ObstacleState()
    for k in range(scans):
        t = k * DT_S
        pose = (-1.0 + ego_v * t, -0.5, 0.3 * t)
        centre = np.asarray(walker0) + np.asarray(walker_v) * t
        scan, odom = make_scan(
            model, pose, [centre], [radius_m], arena=ARENA, rng=rng, t_s=t, tick=k
        )
        state = update_obstacles(state, scan, odom, CFG)
    return state, centre


@pytest.mark.parametrize("seed", range(6))
def test_a_walker_is_one_moving_track_with_its_velocity_and_walls_stay_static(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    heading = rng.uniform(-math.pi, math.pi)
    speed = 0.15
    v = (speed * math.cos(heading), speed * math.sin(heading))
    radius = 0.2 if seed % 2 else 0.3
    state, centre = _run(walker0=(0.8, 0.6), walker_v=v, radius_m=radius, ego_v=0.1, seed=seed)
    assert len(state.moving) == 1, state.moving
    m = state.moving[0]
    assert math.hypot(m.v_mps[0] - v[0], m.v_mps[1] - v[1]) <= 0.05
    # Its points lie on the walker's surface, none on a wall.
    dist = np.hypot(*(m.points_world - centre).T)
    assert np.abs(dist - radius).max() <= 0.05
    assert state.static_points_world.shape[0] > 100  # the walls, left static


def test_a_static_post_never_moves_while_the_ego_drives_past() -> None:
    for seed in range(4):
        model = lidar(noise_std_m=0.01)
        rng = np.random.default_rng(seed)
        state = ObstacleState()
        for k in range(40):
            t = k * DT_S
            pose = (-1.5 + 0.22 * t, 0.4, 0.0)  # passes the post at 0.4 m
            scan, odom = make_scan(
                model, pose, [(0.0, 0.0)], [0.3], arena=ARENA, rng=rng, t_s=t, tick=k
            )
            state = update_obstacles(state, scan, odom, CFG)
            assert state.moving == (), f"seed {seed}, scan {k}: {state.moving}"


def test_a_scan_that_goes_back_in_time_is_counted_and_changes_nothing() -> None:
    model = lidar()
    scan, odom = make_scan(model, (0.0, 0.0, 0.0), [(1.0, 0.0)], [0.2], t_s=1.0)
    state = update_obstacles(ObstacleState(), scan, odom, CFG)
    again = update_obstacles(state, scan, odom, CFG)
    assert again.rejected_scans == 1 and again.tracking is state.tracking


def test_moving_row_hand_computed() -> None:
    """Robot at the origin heading +x, obstacle point 0.5 m ahead closing at 0.1 m/s."""
    p, heading, q = (0.0, 0.0), (1.0, 0.0), (0.5, 0.0)
    D, gamma = 0.2, 5.0
    a, b, h = moving_point_row(
        p,
        heading,
        q,
        v_o=(0.0, 0.0),
        v_cov=(0.0, 0.0, 0.0),
        distance_m=D,
        gamma_per_s=gamma,
        sigmas=2.0,
        v_max_mps=0.22,
    )
    assert (a, b, h) == pytest.approx((-1.0, -gamma * (0.25 - 0.04), 0.25 - 0.04), abs=1e-12)
    # Closing at 0.1 m/s: the demand rises by 2 dᵀ v_o = 2·(−0.5)·(−0.1) = 0.1.
    _, b_v, _ = moving_point_row(
        p,
        heading,
        q,
        v_o=(-0.1, 0.0),
        v_cov=(0.0, 0.0, 0.0),
        distance_m=D,
        gamma_per_s=gamma,
        sigmas=2.0,
        v_max_mps=0.22,
    )
    assert b_v == pytest.approx(b + 0.1, abs=1e-12)
    # σ = 0.03 m/s along d: + 2·2·0.5·0.03 = 0.06.
    _, b_s, _ = moving_point_row(
        p,
        heading,
        q,
        v_o=(-0.1, 0.0),
        v_cov=(0.03**2, 0.0, 0.0),
        distance_m=D,
        gamma_per_s=gamma,
        sigmas=2.0,
        v_max_mps=0.22,
    )
    assert b_s == pytest.approx(b_v + 0.06, abs=1e-12)


def test_moving_row_inside_the_margin_is_capped_and_the_hedge_never_makes_it_infeasible() -> None:
    """0.15 m from a point closing at 0.15 m/s (h < 0): the exact recovery would demand more
    than v_max allows; the row asks RECOVERY_FRACTION of it, and the σ hedge only up to it."""
    p, heading, q = (0.0, 0.0), (1.0, 0.0), (0.15, 0.0)
    kw = {"distance_m": 0.2, "gamma_per_s": 5.0, "sigmas": 2.0, "v_max_mps": 0.22}
    a, b, h = moving_point_row(p, heading, q, v_o=(-0.15, 0.0), v_cov=(0.0, 0.0, 0.0), **kw)
    achievable = abs(a) * 0.22
    floor = 2.0 * 0.15 * 0.15
    assert h < 0.0 and b == pytest.approx(max(floor, RECOVERY_FRACTION * achievable), abs=1e-12)
    _, b_hedged, _ = moving_point_row(
        p, heading, q, v_o=(-0.15, 0.0), v_cov=(0.05**2, 0.0, 0.0), **kw
    )
    assert b_hedged == pytest.approx(achievable, abs=1e-12)  # feasible: v = −v_max meets it

"""swarm.metrics against hand-built records whose answers are known in closed form."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swarm import geometry, metrics
from swarm.geometry import pairwise_min_distance_m
from swarm.metrics import (
    obstacle_clearance_m,
    summarize,
    write_summary,
)
from swarm.record import RECORD_FILE, QpStatus, RecordWriter, read_record

# Exact-arithmetic answers computed through float64 sums/differences: 1e-12 m is far below any
# physical meaning and far above rounding of numbers of order 1.
TOL_M = 1e-12

RADIUS_M = 0.15
V_MAX_MPS = 0.22
OMEGA_MAX_RADPS = 2.84

SUMMARY_KEYS = [
    "scenario",
    "mode",
    "transport",
    "robots",
    "seed",
    "sim_time_s",
    "wall_time_s",
    "ticks",
    "collisions",
    "min_separation_m",
    "obstacle_contacts",
    "min_obstacle_clearance_m",
    "reached",
    "time_to_goal_s",
    "makespan_s",
    "deadlocks",
    "max_speed_mps",
    "max_omega_radps",
    "limit_violations",
    "control_step_us",
    "qp_solve_us",
    "qp_failures",
    "fallbacks",
    "watchdog_stops",
    "hold_stops",
    "stale_commands",
    "late_ticks",
    "decode_errors",
    "dropped_messages",
    "e2e_latency_us",
    "late_commands",
    "late_command_share",
    "partial",
    "min_barrier_h",
]


def make_scenario(
    *,
    goals_m: list[tuple[float, float]],
    obstacles: list[dict[str, Any]] | None = None,
    arena: dict[str, Any] | None = None,
    tolerance_m: float = 0.05,
    deadlock_window_s: float = 2.0,
) -> dict[str, Any]:
    """A resolved scenario dict (DESIGN.md schema, explicit layout); starts are not used here."""
    scenario: dict[str, Any] = {
        "name": "synthetic",
        "mode": "state",
        "duration_s": 10.0,
        "seed": 7,
        "timing": {"control_hz": 10.0, "lidar_hz": 10.0},
        "robot": {
            "radius_m": RADIUS_M,
            "safety_margin_m": 0.05,
            "v_max_mps": V_MAX_MPS,
            "omega_max_radps": OMEGA_MAX_RADPS,
            "accel_max_mps2": 1.0,
        },
        "lidar": {
            "beams": 360,
            "range_min_m": 0.12,
            "range_max_m": 3.5,
            "noise_std_m": 0.0,
            "dropout_prob": 0.0,
        },
        "goal": {"tolerance_m": tolerance_m, "deadlock_window_s": deadlock_window_s},
        "layout": {"kind": "explicit"},
        "robots": [
            {"start": {"x_m": 0.0, "y_m": 0.0, "theta_rad": 0.0}, "goal": {"x_m": x, "y_m": y}}
            for x, y in goals_m
        ],
        "obstacles": obstacles or [],
    }
    if arena is not None:
        scenario["arena"] = arena
    return scenario


def write_run(
    run_dir: Path,
    *,
    scenario: dict[str, Any],
    t_s: np.ndarray,
    xy_m: np.ndarray,
    cmd: np.ndarray | None = None,
    obstacles_m: np.ndarray | None = None,
    min_h: np.ndarray | None = None,
    qp_status: np.ndarray | None = None,
    control_us: np.ndarray | None = None,
    qp_us: np.ndarray | None = None,
    counters: dict[str, int] | None = None,
    wall_time_s: float = 1.5,
    end: bool = True,
) -> tuple[Path, list[int]]:
    """Write a record; return its path and the file size after each tick (flushed)."""
    n_ticks, n_robots = xy_m.shape[:2]
    n_obstacles = len(scenario["obstacles"])
    pose = np.concatenate([xy_m, np.zeros((n_ticks, n_robots, 1))], axis=2)
    nan_n = np.full((n_ticks, n_robots), np.nan)
    cmd = np.zeros((n_ticks, n_robots, 2)) if cmd is None else cmd
    obstacles_m = np.zeros((n_ticks, n_obstacles, 2)) if obstacles_m is None else obstacles_m
    min_h = nan_n if min_h is None else min_h
    qp_status = np.full((n_ticks, n_robots), QpStatus.OK) if qp_status is None else qp_status
    control_us = nan_n if control_us is None else control_us
    qp_us = nan_n if qp_us is None else qp_us
    path = run_dir / RECORD_FILE
    writer = RecordWriter(path)
    writer.header(
        scenario=scenario, robots=n_robots, obstacles=n_obstacles, dt_s=0.1, transport="inproc"
    )
    sizes = []
    for k in range(n_ticks):
        writer.tick(
            tick=k,
            t_s=float(t_s[k]),
            pose=pose[k],
            applied=cmd[k],
            cmd=cmd[k],
            obstacles=obstacles_m[k],
            min_h=min_h[k],
            qp_status=qp_status[k],
            control_us=control_us[k],
            qp_us=qp_us[k],
        )
        writer.flush()
        sizes.append(path.stat().st_size)
    if end:
        writer.end(wall_time_s=wall_time_s, counters=counters or {})
    else:
        writer.close()
    return path, sizes


def summarize_run(tmp_path: Path, **kwargs: Any) -> dict[str, Any]:
    write_run(tmp_path, **kwargs)
    return summarize(read_record(tmp_path))


def static_xy(points_m: list[tuple[float, float]], n_ticks: int) -> np.ndarray:
    return np.repeat(np.array(points_m, dtype=float)[None], n_ticks, axis=0)


# --- robot-robot --------------------------------------------------------------------------------


def test_two_robots_passing_at_known_distance(tmp_path: Path) -> None:
    # Robot 0 along y = 0 from x = -2 to 2, robot 1 along y = 0.5 from 2 to -2: they are abreast
    # at x = 0 at tick 20 (t = 2 s), 0.5 m apart centre to centre, more than 2r = 0.3 m.
    t_s = np.linspace(0.0, 4.0, 41)
    x0 = np.linspace(-2.0, 2.0, 41)
    xy = np.stack(
        [np.stack([x0, np.zeros(41)], axis=1), np.stack([-x0, np.full(41, 0.5)], axis=1)], axis=1
    )
    s = summarize_run(
        tmp_path, scenario=make_scenario(goals_m=[(2.0, 0.0), (-2.0, 0.5)]), t_s=t_s, xy_m=xy
    )
    assert list(s) == SUMMARY_KEYS
    assert s["min_separation_m"] == pytest.approx(0.5, abs=TOL_M)
    assert s["collisions"] == 0
    # Both end exactly on their goals and were 0.1 m away one tick earlier.
    assert s["reached"] == 2
    assert s["time_to_goal_s"] == [pytest.approx(4.0), pytest.approx(4.0)]
    assert s["makespan_s"] == pytest.approx(4.0)
    assert s["deadlocks"] == 0
    assert s["ticks"] == 41
    assert s["sim_time_s"] == pytest.approx(4.0)
    assert s["min_obstacle_clearance_m"] is None
    assert s["obstacle_contacts"] == 0


@pytest.mark.parametrize(
    ("third_robot_x_m", "expected_collisions"),
    [(0.2 + 0.31, 1), (0.2 + 0.29, 2)],
)
def test_collisions_count_pairs_not_ticks(
    tmp_path: Path, third_robot_x_m: float, expected_collisions: int
) -> None:
    # Robots 0 and 1 overlap (0.2 m < 2r) on every one of 10 ticks: one pair. Robot 2 sits just
    # outside (0.31 m) or just inside (0.29 m) contact with robot 1.
    xy = static_xy([(0.0, 0.0), (0.2, 0.0), (third_robot_x_m, 0.0)], 10)
    s = summarize_run(
        tmp_path,
        scenario=make_scenario(goals_m=[(5.0, 0.0)] * 3),
        t_s=np.arange(10) * 0.1,
        xy_m=xy,
    )
    assert s["collisions"] == expected_collisions
    assert s["min_separation_m"] == pytest.approx(0.2, abs=TOL_M)


def test_single_robot_has_no_separation(tmp_path: Path) -> None:
    s = summarize_run(
        tmp_path,
        scenario=make_scenario(goals_m=[(1.0, 0.0)]),
        t_s=np.arange(5) * 0.1,
        xy_m=static_xy([(0.0, 0.0)], 5),
    )
    assert s["min_separation_m"] is None
    assert s["collisions"] == 0


# --- goals and deadlocks -------------------------------------------------------------------------


def test_time_to_goal_is_the_last_entry_into_tolerance(tmp_path: Path) -> None:
    # Goal (1, 0), tolerance 0.05 m. Robot 0's distance to the goal per tick (dt = 0.5 s): it is
    # inside at t = 2.5 s, leaves at 3.0 s, re-enters at 3.5 s and stays. Robot 1 starts inside its
    # tolerance and never leaves. Robot 2 never gets there.
    dist0 = [1.0, 0.8, 0.6, 0.4, 0.2, 0.04, 0.1, 0.03, 0.0, 0.0, 0.0]
    n_ticks = len(dist0)
    t_s = np.arange(n_ticks) * 0.5
    xy = np.zeros((n_ticks, 3, 2))
    xy[:, 0, 0] = 1.0 - np.array(dist0)
    xy[:, 1] = (3.0, 3.02)  # 0.02 m from its goal (3, 3)
    xy[:, 2, 0] = -5.0 + 0.1 * np.arange(n_ticks)  # moving, far from its goal
    s = summarize_run(
        tmp_path,
        scenario=make_scenario(goals_m=[(1.0, 0.0), (3.0, 3.0), (9.0, 0.0)]),
        t_s=t_s,
        xy_m=xy,
    )
    assert s["reached"] == 2
    assert s["time_to_goal_s"] == [pytest.approx(3.5), pytest.approx(0.0), None]
    assert s["makespan_s"] is None
    assert s["deadlocks"] == 0  # robot 2 moves 0.1 m per tick


def test_makespan_is_the_latest_arrival(tmp_path: Path) -> None:
    n_ticks = 11
    t_s = np.arange(n_ticks) * 1.0
    xy = np.zeros((n_ticks, 2, 2))
    xy[:, 0, 0] = np.minimum(np.arange(n_ticks), 4.0)  # at x = 4 from t = 4 s on
    xy[:, 1, 0] = 10.0 + np.minimum(np.arange(n_ticks), 7.0)  # at x = 17 from t = 7 s on
    s = summarize_run(
        tmp_path, scenario=make_scenario(goals_m=[(4.0, 0.0), (17.0, 0.0)]), t_s=t_s, xy_m=xy
    )
    assert s["time_to_goal_s"] == [pytest.approx(4.0), pytest.approx(7.0)]
    assert s["makespan_s"] == pytest.approx(7.0)


def test_deadlocks(tmp_path: Path) -> None:
    # 10 s at 10 Hz, deadlock window 2 s, every goal far away except robot 3's.
    n_ticks = 101
    t_s = np.arange(n_ticks) * 0.1
    k = np.arange(n_ticks)
    xy = np.zeros((n_ticks, 6, 2))
    xy[:, :, 1] = 10.0 * np.arange(6)  # robots far apart
    # 0: never moves -> deadlock.
    # 1: jitters by ±5 mm (10 mm peak to peak) -> deadlock.
    xy[:, 1, 0] = 0.005 * (-1.0) ** k
    # 2: creeps at 0.02 m/s: 0.04 m over the window -> moving.
    xy[:, 2, 0] = 0.02 * t_s
    # 3: stationary on its goal -> reached, not a deadlock.
    # 4: drives for 7 s, then stops for the last 3 s (> window) -> deadlock.
    xy[:, 4, 0] = 0.1 * np.minimum(t_s, 7.0)
    # 5: drives for 9 s, then stops for the last 1 s (< window) -> moving.
    xy[:, 5, 0] = 0.1 * np.minimum(t_s, 9.0)
    goals = [(50.0, 10.0 * i) for i in range(6)]
    goals[3] = (0.0, 30.0)
    s = summarize_run(tmp_path, scenario=make_scenario(goals_m=goals), t_s=t_s, xy_m=xy)
    assert s["reached"] == 1
    assert s["deadlocks"] == 3
    assert metrics.DEADLOCK_DISPLACEMENT_TOL_M == 0.02


def test_no_deadlock_in_a_run_shorter_than_the_window(tmp_path: Path) -> None:
    s = summarize_run(
        tmp_path,
        scenario=make_scenario(goals_m=[(5.0, 0.0)], deadlock_window_s=2.0),
        t_s=np.arange(10) * 0.1,  # 0.9 s
        xy_m=static_xy([(0.0, 0.0)], 10),
    )
    assert s["deadlocks"] == 0


# --- commands ------------------------------------------------------------------------------------


def test_limit_violations_and_max_commands(tmp_path: Path) -> None:
    v, w = V_MAX_MPS, OMEGA_MAX_RADPS
    nan = math.nan
    cmd = np.array(
        [
            [[v, w], [-v, -w]],  # exactly at the limits: fine
            [[v * (1 + 1e-6), 0.0], [nan, nan]],  # v over; no command: fine
            [[0.0, -w * 1.1], [1.5 * v, 2.0 * w]],  # ω over; both over (one violation)
            [[v * (1 + 1e-12), 0.0], [nan, nan]],  # within the 1e-9 slack: fine
        ]
    )
    s = summarize_run(
        tmp_path,
        scenario=make_scenario(goals_m=[(5.0, 0.0), (5.0, 5.0)]),
        t_s=np.arange(4) * 0.1,
        xy_m=static_xy([(0.0, 0.0), (0.0, 5.0)], 4),
        cmd=cmd,
    )
    assert s["limit_violations"] == 3
    assert s["max_speed_mps"] == pytest.approx(1.5 * v, rel=1e-15)
    assert s["max_omega_radps"] == pytest.approx(2.0 * w, rel=1e-15)


def test_no_commands_at_all(tmp_path: Path) -> None:
    s = summarize_run(
        tmp_path,
        scenario=make_scenario(goals_m=[(5.0, 0.0)]),
        t_s=np.arange(3) * 0.1,
        xy_m=static_xy([(0.0, 0.0)], 3),
        cmd=np.full((3, 1, 2), np.nan),
    )
    assert s["limit_violations"] == 0
    assert s["max_speed_mps"] is None
    assert s["max_omega_radps"] is None


# --- obstacles and walls -------------------------------------------------------------------------


def test_obstacle_contact(tmp_path: Path) -> None:
    # Robot 0 drives along y = 0.3 past obstacle A (r = 0.2 at (1, 0)): centre distance 0.3 m at
    # x = 1 (tick 10) < r + r_A = 0.35 m, so it touches, clearance -0.05 m. Obstacle B is far.
    # Robot 1 stays clear of both (closest: 0.5 m from A's centre, clearance 0.15 m).
    obstacles = [
        {"radius_m": 0.2, "center_m": [1.0, 0.0], "speed_mps": 0.0, "loop": False},
        {"radius_m": 0.3, "center_m": [5.0, 5.0], "speed_mps": 0.0, "loop": False},
    ]
    n_ticks = 21
    xy = np.zeros((n_ticks, 2, 2))
    xy[:, 0, 0] = np.linspace(0.0, 2.0, n_ticks)
    xy[:, 0, 1] = 0.3
    xy[:, 1] = (1.0, -0.5)
    s = summarize_run(
        tmp_path,
        scenario=make_scenario(goals_m=[(2.0, 0.3), (1.0, -0.5)], obstacles=obstacles),
        t_s=np.arange(n_ticks) * 0.1,
        xy_m=xy,
        obstacles_m=static_xy([(1.0, 0.0), (5.0, 5.0)], n_ticks),
    )
    assert s["obstacle_contacts"] == 1
    assert s["min_obstacle_clearance_m"] == pytest.approx(-0.05, abs=TOL_M)
    assert s["collisions"] == 0


def test_moving_obstacle_contact_uses_recorded_positions(tmp_path: Path) -> None:
    # The obstacle (r = 0.1) moves from (1, 0) to (0.2, 0) onto a robot parked at the origin:
    # closest centre distance 0.2 m < 0.25 m. Its scenario waypoints are deliberately elsewhere.
    obstacles = [
        {"radius_m": 0.1, "waypoints_m": [[9.0, 9.0], [9.0, 8.0]], "speed_mps": 0.4, "loop": False}
    ]
    n_ticks = 9
    obstacle_xy = np.zeros((n_ticks, 1, 2))
    obstacle_xy[:, 0, 0] = np.linspace(1.0, 0.2, n_ticks)
    s = summarize_run(
        tmp_path,
        scenario=make_scenario(goals_m=[(0.0, 0.0)], obstacles=obstacles),
        t_s=np.arange(n_ticks) * 0.1,
        xy_m=static_xy([(0.0, 0.0)], n_ticks),
        obstacles_m=obstacle_xy,
    )
    assert s["obstacle_contacts"] == 1
    assert s["min_obstacle_clearance_m"] == pytest.approx(0.2 - 0.25, abs=TOL_M)


def test_wall_contacts(tmp_path: Path) -> None:
    # Arena [-1, 1]²: robot 0 is 0.1 m from the x_max wall (< r: one contact, clearance -0.05 m);
    # robot 1 is in the (x_min, y_min) corner, 0.1 m and 0.05 m from those walls (two contacts,
    # clearance -0.1 m); robot 2 is in the middle, 1 m from every wall.
    arena = {"min_m": [-1.0, -1.0], "max_m": [1.0, 1.0]}
    s = summarize_run(
        tmp_path,
        scenario=make_scenario(goals_m=[(0.9, 0.0), (-0.9, -0.95), (0.0, 0.0)], arena=arena),
        t_s=np.arange(4) * 0.1,
        xy_m=static_xy([(0.9, 0.0), (-0.9, -0.95), (0.0, 0.0)], 4),
    )
    assert s["obstacle_contacts"] == 3
    assert s["min_obstacle_clearance_m"] == pytest.approx(0.05 - RADIUS_M, abs=TOL_M)


# --- record bookkeeping --------------------------------------------------------------------------


def test_truncated_record_is_partial_with_the_prefix(tmp_path: Path) -> None:
    n_ticks = 10
    t_s = np.arange(n_ticks) * 0.1
    path, sizes = write_run(
        tmp_path,
        scenario=make_scenario(goals_m=[(5.0, 0.0)]),
        t_s=t_s,
        xy_m=static_xy([(0.0, 0.0)], n_ticks),
        qp_status=np.full((n_ticks, 1), QpStatus.INFEASIBLE),
        counters={"fallbacks": 99},
    )
    # Cut the file 5 bytes into tick 6: ticks 0..5 survive, the end item (counters) is lost.
    with path.open("r+b") as f:
        f.truncate(sizes[5] + 5)
    record = read_record(tmp_path)
    s = summarize(record)
    assert s["partial"] is True
    assert s["ticks"] == 6
    assert s["sim_time_s"] == pytest.approx(0.5)
    assert s["wall_time_s"] is None
    assert s["qp_failures"] == 6
    assert s["fallbacks"] == 6  # no counters survived: fallbacks = QP failures
    assert summarize(record, wall_time_s=3.25)["wall_time_s"] == 3.25


def test_header_counters_timing_and_barrier(tmp_path: Path) -> None:
    n_ticks, n_robots = 50, 2
    # Robots 0 and 1 measured 1 … 100 µs; robot 2 never measured (NaN, ignored).
    control_us = np.arange(1.0, 101.0).reshape(n_ticks, n_robots)
    control_us = np.concatenate([control_us, np.full((n_ticks, 1), np.nan)], axis=1)
    qp_status = np.full((n_ticks, 3), QpStatus.OK)
    qp_status[[3, 10, 40], [0, 1, 2]] = QpStatus.INFEASIBLE
    qp_status[5, 0] = QpStatus.NO_COMMAND
    min_h = np.full((n_ticks, 3), 0.5)
    min_h[20, 1] = -0.01
    min_h[21, 1] = np.nan
    s = summarize_run(
        tmp_path,
        scenario=make_scenario(goals_m=[(9.0, 0.0), (9.0, 5.0), (9.0, 10.0)]),
        t_s=np.arange(n_ticks) * 0.1,
        xy_m=static_xy([(0.0, 0.0), (0.0, 5.0), (0.0, 10.0)], n_ticks),
        control_us=control_us,
        qp_status=qp_status,
        min_h=min_h,
        counters={"fallbacks": 5, "watchdog_stops": 2, "decode_errors": 1, "dropped_messages": 7},
        wall_time_s=1.5,
    )
    assert s["scenario"] == "synthetic"
    assert s["mode"] == "state"
    assert s["transport"] == "inproc"
    assert s["robots"] == 3
    assert s["seed"] == 7
    assert s["wall_time_s"] == 1.5
    assert s["partial"] is False
    # 1 … 100 with linear interpolation: p50 = 50.5, p99 = 1 + 0.99 · 99 = 99.01.
    assert s["control_step_us"] == {
        "p50": pytest.approx(50.5),
        "p99": pytest.approx(99.01),
        "max": 100.0,
    }
    assert s["qp_solve_us"] == {"p50": None, "p99": None}
    assert s["qp_failures"] == 3
    assert s["fallbacks"] == 5
    assert s["watchdog_stops"] == 2
    assert s["decode_errors"] == 1
    assert s["dropped_messages"] == 7
    assert s["min_barrier_h"] == pytest.approx(-0.01)


def test_unmeasured_timing_is_ignored(tmp_path: Path) -> None:
    qp_us = np.array([[10.0, np.nan], [np.nan, 30.0], [20.0, np.nan]])
    s = summarize_run(
        tmp_path,
        scenario=make_scenario(goals_m=[(9.0, 0.0), (9.0, 5.0)]),
        t_s=np.arange(3) * 0.1,
        xy_m=static_xy([(0.0, 0.0), (0.0, 5.0)], 3),
        qp_us=qp_us,
    )
    assert s["qp_solve_us"]["p50"] == pytest.approx(20.0)
    assert s["qp_solve_us"]["p99"] == pytest.approx(20.0 + 0.98 * 10.0)
    assert s["control_step_us"] == {"p50": None, "p99": None, "max": None}
    assert s["min_barrier_h"] is None


def test_missing_scenario_field_is_named(tmp_path: Path) -> None:
    scenario = make_scenario(goals_m=[(1.0, 0.0)])
    del scenario["goal"]["deadlock_window_s"]
    write_run(tmp_path, scenario=scenario, t_s=np.zeros(1), xy_m=static_xy([(0.0, 0.0)], 1))
    with pytest.raises(ValueError, match=r"goal\.deadlock_window_s"):
        summarize(read_record(tmp_path))


# --- chunked distances against a brute-force oracle ----------------------------------------------


def test_chunked_distances_match_brute_force(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(geometry, "_CHUNK_VALUES", 7)  # force many small chunks
    rng = np.random.default_rng(3)
    n_ticks, n_robots, n_obstacles = 23, 6, 2
    p = rng.uniform(-2.0, 2.0, size=(n_ticks, n_robots, 2))
    c = rng.uniform(-2.0, 2.0, size=(n_ticks, n_obstacles, 2))
    radii = np.array([0.1, 0.4])
    lo, hi = np.array([-2.5, -2.0]), np.array([2.0, 3.0])

    per_tick, per_pair = pairwise_min_distance_m(p)
    pairs = [(i, j) for i in range(n_robots) for j in range(i + 1, n_robots)]
    oracle = np.array([[math.dist(p[t, i], p[t, j]) for i, j in pairs] for t in range(n_ticks)])
    np.testing.assert_allclose(per_tick, oracle.min(axis=1), rtol=1e-14)
    np.testing.assert_allclose(per_pair, oracle.min(axis=0), rtol=1e-14)

    per_tick_c, per_pair_c = obstacle_clearance_m(
        p,
        robot_radius_m=RADIUS_M,
        obstacle_centers_m=c,
        obstacle_radii_m=radii,
        arena_min_m=lo,
        arena_max_m=hi,
    )
    oracle_c = np.empty((n_ticks, n_robots, n_obstacles + 4))
    for t in range(n_ticks):
        for i in range(n_robots):
            x, y = p[t, i]
            for m in range(n_obstacles):
                oracle_c[t, i, m] = math.dist(p[t, i], c[t, m]) - RADIUS_M - radii[m]
            walls = [x - lo[0], hi[0] - x, y - lo[1], hi[1] - y]
            oracle_c[t, i, n_obstacles:] = np.array(walls) - RADIUS_M
    np.testing.assert_allclose(per_tick_c, oracle_c.min(axis=(1, 2)), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(per_pair_c, oracle_c.min(axis=0), rtol=1e-12, atol=1e-15)


# --- JSON ----------------------------------------------------------------------------------------


def test_summary_json_round_trip(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    write_run(
        run_dir,
        scenario=make_scenario(goals_m=[(5.0, 0.0), (5.0, 5.0)]),
        t_s=np.arange(3) * 0.1,
        xy_m=static_xy([(0.0, 0.0), (0.0, 5.0)], 3),
    )
    s = summarize(read_record(run_dir))
    write_summary(s, run_dir / metrics.SUMMARY_FILE)
    text = (run_dir / metrics.SUMMARY_FILE).read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert metrics.load_summary(run_dir) == s
    assert metrics.load_summary(run_dir / metrics.SUMMARY_FILE) == s


def test_write_summary_never_writes_nan(tmp_path: Path) -> None:
    path = tmp_path / "s.json"
    write_summary(
        {"a": math.nan, "b": [np.float64(np.inf), np.int64(1)], "c": {"d": -math.inf}}, path
    )
    text = path.read_text()
    assert json.loads(text) == {"a": None, "b": [None, 1], "c": {"d": None}}
    assert text.startswith('{\n  "a": null')


def test_non_finite_positions_are_ignored() -> None:
    # Robot 2 has no position at tick 1: its pairs at that tick are skipped, not NaN.
    p = np.array(
        [
            [[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]],
            [[0.0, 0.0], [3.0, 0.0], [np.nan, np.nan]],
        ]
    )
    per_tick, per_pair = pairwise_min_distance_m(p)
    np.testing.assert_allclose(per_tick, [1.0, 3.0], rtol=1e-15)
    np.testing.assert_allclose(per_pair, [1.0, 2.0, math.sqrt(5.0)], rtol=1e-15)

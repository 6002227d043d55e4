"""Closed-loop runs of the shipped scenarios: the control core's acceptance criteria.

Each scenario runs in process through the real codecs, CasADi solves and the exact world, and
its summary is checked against the targets of the control-core issue.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.app.runner import run_inprocess
from swarm.metrics import summarize
from swarm.record import Record, read_record
from swarm.scenario import Scenario, load_scenario, parse_scenario, shipped_scenarios
from tests.budget import bounded

GOAL_TOL_M = 0.05
# The h ≥ 0 property is exact in continuous time; with 20 ms zero-order-hold ticks and
# neighbour data one tick old, the sampled barrier may dip below zero by the motion the model
# does not see within one tick: O(a·dt²) ≈ 1 m/s² · (0.02 s)² = 0.4 mm in distance, i.e.
# |Δh| ≈ 2·D·0.4 mm ≈ 3e-4 m². We allow 1e-3 m² (≈ 1.4 mm inside the 5 cm margin).
H_TOL_M2 = 1e-3


def _run(scenario: Scenario, tmp_path: Path) -> tuple[Record, dict]:
    run_inprocess(scenario, tmp_path)
    record = read_record(tmp_path)
    return record, summarize(record)


def _straight_line_bound_s(scenario: Scenario) -> float:
    return (
        max(math.hypot(p.goal_x_m - p.start.x_m, p.goal_y_m - p.start.y_m) for p in scenario.robots)
        / scenario.robot.v_max_mps
    )


def _pair_h(record: Record, scenario: Scenario) -> np.ndarray:
    """True pairwise barrier values h = ‖pᵢ − pⱼ‖² − (2r + margin)² over the whole run."""
    xy = record.pose[:, :, :2]
    n = xy.shape[1]
    iu, ju = np.triu_indices(n, 1)
    d2 = ((xy[:, iu] - xy[:, ju]) ** 2).sum(-1)
    dist = 2 * scenario.robot.radius_m + scenario.robot.safety_margin_m
    return d2 - dist**2


def test_tracking_meets_the_lab_targets(tmp_path: Path) -> None:
    scenario = load_scenario("tracking")
    record, summary = _run(scenario, tmp_path)
    goal = np.array(scenario.robots[0].goal_m)
    assert np.linalg.norm(record.pose[-1, 0, :2] - goal) <= 0.01  # ≤ 1 cm final error
    v, w = record.cmd[:, 0, 0], record.cmd[:, 0, 1]
    assert np.all(np.abs(v) <= scenario.robot.v_max_mps + 1e-12)
    assert np.all(np.abs(w) <= scenario.robot.omega_max_radps + 1e-12)
    assert abs(w[0]) <= scenario.robot.omega_max_radps  # the first tick included
    assert summary["limit_violations"] == 0 and summary["reached"] == 1


@pytest.mark.parametrize(
    ("name", "makespan_factor"), [("headon", 2.0), ("circle", 2.0), ("circle10", 2.5)]
)
def test_exact_symmetric_swaps_resolve(name: str, makespan_factor: float, tmp_path: Path) -> None:
    scenario = load_scenario(name)
    if name != "headon":
        assert scenario.layout.angle_offset_rad == 0.0  # exact symmetry, no lab offset trick
    record, s = _run(scenario, tmp_path)
    r = scenario.robot.radius_m
    assert s["collisions"] == 0
    assert s["min_separation_m"] >= 2 * r
    assert s["reached"] == len(scenario.robots)
    assert s["deadlocks"] == 0
    assert s["limit_violations"] == 0
    assert s["makespan_s"] is not None
    assert s["makespan_s"] <= makespan_factor * _straight_line_bound_s(scenario)
    assert _pair_h(record, scenario).min() >= -H_TOL_M2


@pytest.mark.parametrize("name", shipped_scenarios())
def test_every_shipped_scenario_runs_without_nan(name: str, tmp_path: Path) -> None:
    scenario = load_scenario(name)
    # Bounded: 15 s of each scenario is enough to exercise every code path without NaN.
    short = parse_scenario({**_as_table(scenario), "duration_s": min(15.0, scenario.duration_s)})
    record, _ = _run(short, tmp_path)
    assert len(record.t_s) > 0
    assert np.isfinite(record.pose).all()
    assert np.isfinite(record.cmd).all()  # every robot commanded every tick in process


def _as_table(scenario: Scenario) -> dict:
    from swarm.scenario import scenario_to_dict

    return scenario_to_dict(scenario)


@settings(max_examples=12)
@given(
    seed=st.integers(min_value=0, max_value=10_000),
    n=st.integers(min_value=2, max_value=6),
)
def test_random_configurations_keep_h_nonnegative(seed: int, n: int, tmp_path_factory) -> None:
    scenario = parse_scenario(
        {
            "name": "random",
            "mode": "state",
            "duration_s": 45.0,
            "seed": seed,
            "layout": {
                "kind": "random",
                "n": n,
                "area_min_m": [-1.5, -1.5],
                "area_max_m": [1.5, 1.5],
                "min_spacing_m": 0.5,
            },
        }
    )
    record, s = _run(scenario, tmp_path_factory.mktemp("run"))
    assert _pair_h(record, scenario).min() >= -H_TOL_M2
    assert s["collisions"] == 0
    assert s["limit_violations"] == 0


def test_brake_stops_short_of_a_static_obstacle(tmp_path: Path) -> None:
    scenario = load_scenario("brake")
    record, s = _run(scenario, tmp_path)
    obstacle = scenario.obstacles[0]
    surface_m = np.linalg.norm(record.pose[:, 0, :2] - record.obstacles[:, 0, :], axis=1) - (
        obstacle.radius_m
    )
    # Centre at least r + margin from the obstacle's surface, to within the scan's angular
    # resolution (1° at 0.2 m ≈ 3.5 mm would matter only off-axis; on the axis it is exact).
    assert surface_m.min() >= scenario.robot.radius_m + scenario.robot.safety_margin_m - 1e-3
    assert s["obstacle_contacts"] == 0
    # It has stopped and stays put: over the last 5 s its centre moves less than 2 cm. (With
    # σ = 1 cm range noise the active constraint makes v chatter by a few cm/s about zero.)
    last = record.pose[-250:, 0, :2]
    assert np.linalg.norm(last - last.mean(axis=0), axis=1).max() < 0.02


def test_brake_backs_away_from_an_approaching_obstacle_then_resumes(tmp_path: Path) -> None:
    scenario = load_scenario("brake_approach")
    record, s = _run(scenario, tmp_path)
    assert (record.cmd[:, 0, 0] < -0.05).any()  # it moved backwards while approached
    assert s["obstacle_contacts"] == 0
    assert s["reached"] == 1  # and reached its goal after the obstacle left
    assert s["time_to_goal_s"][0] > 30.0  # ... only after (the pedestrian leaves at ≈ 27 s)


@pytest.mark.slow
def test_brake_robots_keep_apart_when_each_sees_the_others_moving(tmp_path: Path) -> None:
    """Ten brake robots on a circle swap (they only brake, so they jam; nobody arrives). Each
    sees the others as moving tracks: a velocity-aware row alone let two of them drive head-on
    into each other (0.266 m, one collision) when their tracked velocities were off; the
    static rows of the same returns keep every pair apart (0.355 m measured, 0.30 m contact).
    The first 30 s of the 120 unless SWARM_TESTS_FULL=1: that collision came at 26.2 s, the
    jam has formed by 25 s (0.3567 m then, 0.3550 m over the whole run)."""
    scenario = bounded(load_scenario("circle10", mode="brake"), 30.0)
    _, s = _run(scenario, tmp_path)
    assert s["collisions"] == 0
    assert s["min_separation_m"] >= 2 * scenario.robot.radius_m


@pytest.mark.parametrize(("name", "min_reached"), [("vision", 5), ("vision8", 7)])
def test_vision_avoids_using_only_the_own_scan(name: str, min_reached: int, tmp_path: Path) -> None:
    scenario = load_scenario(name)
    assert scenario.lidar.noise_std_m == 0.01 and scenario.lidar.beams == 360
    assert scenario.timing.lidar_hz == 10.0 and scenario.timing.control_hz == 50.0
    _, s = _run(scenario, tmp_path)
    assert s["collisions"] == 0
    assert s["min_separation_m"] >= 2 * scenario.robot.radius_m
    assert s["reached"] >= min_reached
    assert s["limit_violations"] == 0


@pytest.mark.slow
def test_vision_robots_keep_clear_of_walkers_and_posts(tmp_path: Path) -> None:
    """Issue 21's vision case: six robots past two posts, two walkers crossing their paths
    (about 45 s of simulated time, 15–30 s of wall time)."""
    scenario = load_scenario("vision_walkers")
    assert {o.radius_m for o in scenario.obstacles} == {0.15, 0.2}
    assert scenario.arena is not None
    _, s = _run(scenario, tmp_path)
    assert s["collisions"] == 0
    assert s["obstacle_contacts"] == 0  # posts, walkers and the four walls
    assert s["reached"] == len(scenario.robots) == 6

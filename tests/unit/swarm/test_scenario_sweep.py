"""The checks across tables: a scenario a safe controller cannot carry out is refused, naming the
field (issue 24, item 4: a goal inside an obstacle was accepted and the run drove into it); every
shipped scenario and every scenario the benchmarks generate stays valid."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from swarm.app.bench.quality import quality_suite
from swarm.app.bench.scenarios import (
    circle_table,
    crossing_table,
    random_scenario_table,
    tiles_table,
)
from swarm.scenario import ScenarioError, load_scenario, parse_scenario, shipped_scenarios
from tests.unit.swarm.test_scenario import HEADER, TWO_ROBOTS, write

# Defaults: robot radius 0.15 m, safety margin 0.05 m, goal tolerance 0.05 m. The barrier keeps
# robots 0.35 m apart (centres); an obstacle of radius 0.2, 0.4 m from a robot's centre.
OBSTACLE = "[[obstacles]]\nradius_m = 0.2\n"
ONE_ROBOT = """
[layout]
kind = "explicit"

[[robots]]
start = { x_m = -2.0, y_m = 0.0, theta_rad = 0.0 }
goal = { x_m = 2.0, y_m = 0.0 }
"""

BAD: list[tuple[str, str, str]] = [
    # (case id, file text, the dotted field the message must name)
    (
        "goal_inside_a_static_obstacle",  # the case
        HEADER + ONE_ROBOT + OBSTACLE + "center_m = [2.0, 0.2]\n",
        "robots[0].goal",
    ),
    (
        "goal_touching_a_static_obstacle",  # 0.3 m < 0.2 + 0.15 = contact
        HEADER + ONE_ROBOT + OBSTACLE + "center_m = [2.0, 0.3]\n",
        "robots[0].goal",
    ),
    (
        "moving_obstacle_ends_on_a_goal",
        HEADER + TWO_ROBOTS + OBSTACLE + "waypoints_m = [[0.0, 1.5], [-2.0, 0.1]]\n"
        "speed_mps = 0.2\n",
        "robots[1].goal",
    ),
    (
        "start_within_the_margin_of_an_obstacle",  # 0.38 m: clear of contact, not of the barrier
        HEADER + TWO_ROBOTS + OBSTACLE + "center_m = [-2.0, 0.38]\n",
        "obstacles[0].center_m",
    ),
    (
        "starts_within_the_margin_of_each_other",  # 0.32 m: no overlap, inside the barrier
        HEADER + TWO_ROBOTS.replace("x_m = 2.0, y_m = 0.0, theta", "x_m = -2.0, y_m = 0.32, theta"),
        "robots[1].start",
    ),
    (
        "goals_closer_than_two_radii",
        HEADER + TWO_ROBOTS.replace("goal = { x_m = -2.0", "goal = { x_m = 1.75"),
        "robots[1].goal",
    ),
    (
        "goal_against_the_wall",  # 0.1 m from the wall < the robot's radius
        HEADER + TWO_ROBOTS + "[arena]\nmin_m = [-2.5, -1.0]\nmax_m = [2.1, 1.0]\n",
        "robots[0].goal",
    ),
    (
        "start_within_the_margin_of_the_wall",  # 0.17 m from it: clear of contact only
        HEADER + TWO_ROBOTS + "[arena]\nmin_m = [-2.17, -1.0]\nmax_m = [2.5, 1.0]\n",
        "robots[0].start",
    ),
    (
        "random_spacing_within_the_barrier",
        HEADER + '[layout]\nkind = "random"\nn = 3\narea_min_m = [-2.0, -2.0]\n'
        "area_max_m = [2.0, 2.0]\nmin_spacing_m = 0.32\n",
        "layout.min_spacing_m",
    ),
]

GOOD: list[tuple[str, str]] = [
    (
        "looping_obstacle_passes_over_a_goal",  # traffic: the robot waits for it
        HEADER + TWO_ROBOTS + OBSTACLE + "waypoints_m = [[0.0, 1.5], [-2.0, 0.1]]\n"
        "speed_mps = 0.2\nloop = true\n",
    ),
    (
        "moving_obstacle_crosses_a_goal_and_goes_on",
        HEADER + TWO_ROBOTS + OBSTACLE + "waypoints_m = [[0.0, 1.5], [2.0, 0.0], [2.0, -1.5]]\n"
        "speed_mps = 0.2\n",
    ),
    (
        "goal_within_tolerance_of_the_barrier",  # 0.36 m: reachable, 0.01 m short of 0.4 m
        HEADER + ONE_ROBOT + OBSTACLE + "center_m = [2.0, 0.36]\n",
    ),
    (
        "goals_two_radii_apart",  # both robots fit, each within its tolerance
        HEADER + TWO_ROBOTS.replace("goal = { x_m = -2.0", "goal = { x_m = 1.7"),
    ),
]


@pytest.mark.parametrize(("text", "field"), [c[1:] for c in BAD], ids=[c[0] for c in BAD])
def test_an_impossible_scenario_is_refused_naming_the_field(
    tmp_path: Path, text: str, field: str
) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path))
    assert info.value.field == field, str(info.value)
    assert str(info.value).startswith(f"{path}: {field}: ")
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("text", [c[1] for c in GOOD], ids=[c[0] for c in GOOD])
def test_a_possible_scenario_is_kept(tmp_path: Path, text: str) -> None:
    load_scenario(str(write(tmp_path, text)))


def _bench_tables() -> list[tuple[str, dict[str, Any] | str]]:
    """Every scenario the benchmarks run with their defaults (bench/cli.py) and the suites."""
    tables: list[tuple[str, dict[str, Any] | str]] = []
    for quick in (False, True):
        tables += [(label, source) for label, source, _ in quality_suite(quick=quick)]
    sizes = {5, 10, 20, 32, *range(8, 65, 8)}  # e2e, load, scale (24 … 64 in the issue)
    tables += [(f"circle{n}", circle_table(n=n, seconds=30.0)) for n in sorted(sizes)]
    tables += [(f"tiles{n}", tiles_table(n=n, seconds=30.0)) for n in sorted(sizes)]
    for mode in ("state", "robotarium"):  # makespan: 32 seeds of 8 robots
        tables += [
            (f"makespan-{mode}-{s}", random_scenario_table(n=8, seed=s, mode=mode))
            for s in range(32)
        ]
    return [*tables, ("crossing6", crossing_table())]


def test_every_shipped_and_benchmark_scenario_is_valid() -> None:
    for name in shipped_scenarios():
        load_scenario(name)
    checked = 0
    for label, source in _bench_tables():
        if isinstance(source, str):
            load_scenario(source)
        else:
            parse_scenario(source, source=label)
        checked += 1
    assert checked > 80  # 98 when written

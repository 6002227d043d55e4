"""Scenario loading: shipped files, defaults, layouts, overrides, round trip, bad files."""

from __future__ import annotations

import math
import pickle
import tomllib
from pathlib import Path

import numpy as np
import pytest

from swarm.config.control import ControlConfig
from swarm.modes import MODE_NAMES
from swarm.scenario import (
    CircleLayout,
    GoalSpec,
    LidarSpec,
    RobotSpec,
    Scenario,
    ScenarioError,
    StaticObstacle,
    Timing,
    load_scenario,
    parse_scenario,
    scenario_to_dict,
    shipped_scenarios,
)

HEADER = 'name = "t"\nmode = "state"\nduration_s = 60.0\n'
CIRCLE = '[layout]\nkind = "circle"\nn = 4\nradius_m = 2.0\n'
TWO_ROBOTS = """
[layout]
kind = "explicit"

[[robots]]
start = { x_m = -2.0, y_m = 0.0, theta_rad = 0.0 }
goal = { x_m = 2.0, y_m = 0.0 }

[[robots]]
start = { x_m = 2.0, y_m = 0.0, theta_rad = 3.14159 }
goal = { x_m = -2.0, y_m = 0.0 }
"""
RANDOM = """
[layout]
kind = "random"
n = 8
area_min_m = [-3.0, -2.0]
area_max_m = [3.0, 2.0]
min_spacing_m = 0.6
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def load_text(tmp_path: Path, text: str, **overrides: object) -> Scenario:
    return load_scenario(str(write(tmp_path, text)), **overrides)  # type: ignore[arg-type]


def positions(points: list[tuple[float, float]]) -> np.ndarray:
    return np.asarray(points, dtype=float)


def min_pairwise_distance(points: np.ndarray) -> float:
    d = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1)
    return float(np.min(d[np.triu_indices(len(points), k=1)]))


# --- shipped scenarios ------------------------------------------------------------------------


def test_the_four_shipped_scenarios_exist() -> None:
    assert {"tracking", "circle", "headon", "circle10"} <= set(shipped_scenarios())


@pytest.mark.parametrize("name", shipped_scenarios())
def test_every_shipped_scenario_loads_and_has_a_comment_header(name: str) -> None:
    scenario = load_scenario(name)
    assert scenario.name == name
    assert scenario.mode in MODE_NAMES
    path = Path(__file__).resolve().parents[3] / "scenarios" / f"{name}.toml"
    assert path.read_text().startswith("# ")
    assert load_scenario(str(path)) == scenario  # by path too


def test_shipped_scenarios_say_what_the_brief_says() -> None:
    tracking = load_scenario("tracking")
    assert (tracking.mode, tracking.duration_s, len(tracking.robots)) == ("tracking", 30.0, 1)
    (plan,) = tracking.robots
    assert (plan.start.x_m, plan.start.y_m, plan.start.theta_rad) == (0.0, 0.0, 0.0)
    assert plan.goal_m == (2.0, 1.0)

    headon = load_scenario("headon")
    assert (headon.mode, headon.duration_s) == ("state", 60.0)
    a, b = headon.robots
    assert (a.start.x_m, a.start.y_m, a.start.theta_rad) == (-2.0, 0.0, 0.0)
    assert (b.start.x_m, b.start.y_m) == (2.0, 0.0)
    assert b.start.theta_rad == pytest.approx(math.pi, abs=1e-12)
    assert a.goal_m == (b.start.x_m, b.start.y_m)
    assert b.goal_m == (a.start.x_m, a.start.y_m)

    for name, n, duration_s in (("circle", 5, 90.0), ("circle10", 10, 120.0)):
        scenario = load_scenario(name)
        assert scenario.mode == "state"
        assert scenario.duration_s == duration_s
        assert len(scenario.robots) == n
        assert scenario.layout.kind == "circle"
        assert scenario.layout.radius_m == 2.5
        assert scenario.layout.angle_offset_rad == 0.0  # exactly symmetric

    for name in shipped_scenarios():  # "everything else at defaults"
        scenario = load_scenario(name)
        assert scenario.timing == Timing()
        assert scenario.robot == RobotSpec()
        assert scenario.lidar == LidarSpec()
        assert scenario.goal == GoalSpec()
        assert scenario.control == ControlConfig()
        # Obstacles and walls only where the scenario is about them (brake*, vision_walkers).
        assert scenario.obstacles == () or name.startswith("brake") or name == "vision_walkers"
        assert scenario.arena is None or name == "vision_walkers"
        assert scenario.seed == 0


def test_unknown_shipped_name_lists_the_shipped_ones() -> None:
    with pytest.raises(ScenarioError, match="circle10"):
        load_scenario("no_such_scenario")


def test_missing_file_names_the_path(tmp_path: Path) -> None:
    path = tmp_path / "missing.toml"
    with pytest.raises(ScenarioError, match=str(path)):
        load_scenario(str(path))


def test_invalid_toml_names_the_path(tmp_path: Path) -> None:
    path = write(tmp_path, "name = \n")
    with pytest.raises(ScenarioError, match="invalid TOML") as info:
        load_scenario(str(path))
    assert str(path) in str(info.value)


# --- defaults -----------------------------------------------------------------------------------


def test_defaults_match_design_md() -> None:
    assert Timing() == Timing(control_hz=50.0, lidar_hz=10.0)
    assert RobotSpec() == RobotSpec(
        radius_m=0.15,
        safety_margin_m=0.05,
        v_max_mps=0.22,
        omega_max_radps=2.84,
        accel_max_mps2=1.0,
    )
    assert LidarSpec() == LidarSpec(
        beams=360, range_min_m=0.12, range_max_m=3.5, noise_std_m=0.01, dropout_prob=0.0
    )
    assert GoalSpec() == GoalSpec(tolerance_m=0.05, deadlock_window_s=10.0)


def test_omitted_tables_take_the_defaults(tmp_path: Path) -> None:
    scenario = load_text(tmp_path, HEADER + CIRCLE)
    assert scenario.seed == 0
    assert scenario.timing == Timing()
    assert scenario.robot == RobotSpec()
    assert scenario.lidar == LidarSpec()
    assert scenario.goal == GoalSpec()
    assert scenario.control == ControlConfig()
    assert scenario.obstacles == ()
    assert scenario.arena is None
    assert scenario.layout.center_m == (0.0, 0.0)
    assert scenario.layout.angle_offset_rad == 0.0


def test_integers_are_accepted_for_floats_and_stored_as_floats(tmp_path: Path) -> None:
    scenario = load_text(
        tmp_path, HEADER.replace("60.0", "60") + "[robot]\nv_max_mps = 1\n" + CIRCLE
    )
    assert isinstance(scenario.duration_s, float)
    assert isinstance(scenario.robot.v_max_mps, float)
    assert scenario.robot.v_max_mps == 1.0


def test_control_table_is_parsed_into_control_config(tmp_path: Path) -> None:
    text = HEADER + CIRCLE + "[control]\nk1_per_s = 3.0\nmax_neighbors = 4\n"
    scenario = load_text(tmp_path, text)
    assert scenario.control == ControlConfig(k1_per_s=3.0, max_neighbors=4)


def test_contact_guard_is_a_boolean_switch(tmp_path: Path) -> None:
    assert load_text(tmp_path, HEADER + CIRCLE).control.contact_guard is True
    off = load_text(tmp_path, HEADER + CIRCLE + "[control]\ncontact_guard = false\n")
    assert off.control.contact_guard is False
    with pytest.raises(ScenarioError, match=r"control\.contact_guard"):
        load_text(tmp_path, HEADER + CIRCLE + "[control]\ncontact_guard = 1\n")


def test_arena_known_is_a_boolean_switch_that_keeps_the_worlds_arena(tmp_path: Path) -> None:
    walled = HEADER + CIRCLE + "[arena]\nmin_m = [-4.0, -4.0]\nmax_m = [4.0, 4.0]\n"
    assert load_text(tmp_path, walled).control.arena_known is True
    off = load_text(tmp_path, walled + "[control]\narena_known = false\n")
    assert off.control.arena_known is False and off.arena is not None
    with pytest.raises(ScenarioError, match=r"control\.arena_known"):
        load_text(tmp_path, walled + '[control]\narena_known = "no"\n')
    with pytest.raises(ScenarioError, match=r"control\.k1_per_s"):  # a bool is still no number
        load_text(tmp_path, HEADER + CIRCLE + "[control]\nk1_per_s = true\n")


# --- layouts ------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 5, 10])
@pytest.mark.parametrize("offset_rad", [0.0, 0.17, -1.0])
@pytest.mark.parametrize("center_m", [(0.0, 0.0), (1.0, -0.5)])
def test_circle_geometry(n: int, offset_rad: float, center_m: tuple[float, float]) -> None:
    layout = CircleLayout(n=n, radius_m=2.5, center_m=center_m, angle_offset_rad=offset_rad)
    plans = layout.resolve(seed=0)
    assert len(plans) == n
    c = np.asarray(center_m)
    for i, plan in enumerate(plans):
        start = np.array([plan.start.x_m, plan.start.y_m])
        goal = np.array(plan.goal_m)
        phi = 2.0 * math.pi * i / n + offset_rad
        np.testing.assert_allclose(
            start - c, 2.5 * np.array([math.cos(phi), math.sin(phi)]), atol=1e-12
        )
        np.testing.assert_allclose(np.linalg.norm(start - c), 2.5)
        np.testing.assert_allclose(goal, 2.0 * c - start, atol=1e-12)  # diametrically opposite
        to_centre = (c - start) / np.linalg.norm(c - start)
        heading = np.array([math.cos(plan.start.theta_rad), math.sin(plan.start.theta_rad)])
        np.testing.assert_allclose(heading, to_centre, atol=1e-12)
        assert -math.pi < plan.start.theta_rad <= math.pi


def test_circle_robot_zero_sits_at_the_offset_angle(tmp_path: Path) -> None:
    scenario = load_text(tmp_path, HEADER + CIRCLE + "angle_offset_rad = 0.17\n")
    first = scenario.robots[0].start
    assert math.atan2(first.y_m, first.x_m) == pytest.approx(0.17)


def test_random_layout_is_reproducible_and_spaced(tmp_path: Path) -> None:
    a = load_text(tmp_path, HEADER + "seed = 7\n" + RANDOM)
    b = load_text(tmp_path, HEADER + "seed = 7\n" + RANDOM)
    c = load_text(tmp_path, HEADER + "seed = 8\n" + RANDOM)
    assert a.robots == b.robots
    assert a.robots != c.robots
    for scenario in (a, c):
        starts = positions([(p.start.x_m, p.start.y_m) for p in scenario.robots])
        goals = positions([p.goal_m for p in scenario.robots])
        assert len(starts) == 8
        for points in (starts, goals):
            assert min_pairwise_distance(points) >= 0.6
            assert np.all(points >= [-3.0, -2.0])
            assert np.all(points <= [3.0, 2.0])
        for plan in scenario.robots:  # heading towards its own goal
            direction = np.array(plan.goal_m) - [plan.start.x_m, plan.start.y_m]
            assert plan.start.theta_rad == pytest.approx(math.atan2(direction[1], direction[0]))


def test_random_layout_that_cannot_be_placed_is_an_error(tmp_path: Path) -> None:
    text = HEADER + RANDOM.replace("n = 8", "n = 60")
    with pytest.raises(ScenarioError, match=r"layout\.min_spacing_m: could not place 60"):
        load_text(tmp_path, text)


def test_explicit_layout(tmp_path: Path) -> None:
    scenario = load_text(tmp_path, HEADER + TWO_ROBOTS)
    assert scenario.layout.kind == "explicit"
    assert [p.goal_m for p in scenario.robots] == [(2.0, 0.0), (-2.0, 0.0)]
    assert scenario.robots[1].start.theta_rad == 3.14159
    with_n = load_text(tmp_path, HEADER + TWO_ROBOTS.replace('"explicit"', '"explicit"\nn = 2'))
    assert with_n == scenario


def test_obstacles_static_and_moving(tmp_path: Path) -> None:
    text = (
        HEADER
        + TWO_ROBOTS
        + """
[[obstacles]]
radius_m = 0.2
center_m = [0.0, 1.0]

[[obstacles]]
radius_m = 0.3
waypoints_m = [[3.0, 1.0], [3.0, -1.0]]
speed_mps = 0.3
loop = true

[arena]
min_m = [-4.0, -4.0]
max_m = [4.0, 4.0]
"""
    )
    scenario = load_text(tmp_path, text)
    static, moving = scenario.obstacles
    assert static == StaticObstacle(radius_m=0.2, center_m=(0.0, 1.0))
    assert static.start_m == (0.0, 1.0)
    assert moving.waypoints_m == ((3.0, 1.0), (3.0, -1.0))
    assert (moving.speed_mps, moving.loop, moving.start_m) == (0.3, True, (3.0, 1.0))
    assert scenario.arena is not None
    assert scenario.arena.min_m == (-4.0, -4.0)


# --- overrides ----------------------------------------------------------------------------------


def test_overrides_replace_n_mode_and_seed() -> None:
    scenario = load_scenario("circle", n=7, mode="vision", seed=3)
    assert len(scenario.robots) == 7
    assert scenario.layout.n == 7
    assert (scenario.mode, scenario.seed) == ("vision", 3)
    assert load_scenario("circle") == load_scenario("circle", n=5)


def test_seed_override_redraws_a_random_layout(tmp_path: Path) -> None:
    path = str(write(tmp_path, HEADER + RANDOM))
    assert load_scenario(path, seed=1).robots != load_scenario(path, seed=2).robots
    assert load_scenario(path, seed=1).robots == load_scenario(path, seed=1).robots


def test_n_override_is_refused_for_an_explicit_layout() -> None:
    with pytest.raises(ScenarioError, match=r"headon\.toml: layout\.n: cannot override n"):
        load_scenario("headon", n=3)


@pytest.mark.parametrize(
    ("overrides", "field"),
    [({"n": 0}, "layout.n"), ({"mode": "fly"}, "mode"), ({"seed": -1}, "seed")],
)
def test_bad_overrides_name_the_field(overrides: dict[str, object], field: str) -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario("circle", **overrides)  # type: ignore[arg-type]
    assert info.value.field == field
    assert "circle.toml" in str(info.value)


# --- round trip ---------------------------------------------------------------------------------


@pytest.mark.parametrize("name", shipped_scenarios())
def test_round_trip_of_shipped_scenarios(name: str) -> None:
    scenario = load_scenario(name)
    table = scenario_to_dict(scenario)
    assert table["layout"] == {"kind": "explicit", "n": len(scenario.robots)}
    again = parse_scenario(table)
    assert again == scenario
    assert again.layout.kind == "explicit"


def test_round_trip_with_everything(tmp_path: Path) -> None:
    text = (
        'name = "full"\nmode = "brake"\nduration_s = 20.0\nseed = 11\n'
        "[timing]\ncontrol_hz = 40.0\nlidar_hz = 20.0\n"
        "[robot]\nradius_m = 0.1\nv_max_mps = 0.5\n"
        "[lidar]\nbeams = 180\nnoise_std_m = 0.0\ndropout_prob = 0.1\n"
        "[goal]\ntolerance_m = 0.1\ndeadlock_window_s = 5.0\n"
        + RANDOM
        + "[[obstacles]]\nradius_m = 0.2\ncenter_m = [3.6, 0.0]\n"
        "[[obstacles]]\nradius_m = 0.2\nwaypoints_m = [[-3.7, 2.5], [3.7, 2.5]]\n"
        "speed_mps = 0.2\n"
        "[arena]\nmin_m = [-4.0, -4.0]\nmax_m = [4.0, 4.0]\n"
        "[control]\nq_normal = 2.0\n"
    )
    scenario = load_text(tmp_path, text)
    table = scenario_to_dict(scenario)
    assert parse_scenario(table, source="<round trip>") == scenario
    # the dict is TOML data: only tables, arrays, strings, numbers and bools
    allowed = (dict, list, str, int, float, bool)

    def check(value: object) -> None:
        assert isinstance(value, allowed), value
        if isinstance(value, dict):
            for item in value.values():
                check(item)
        elif isinstance(value, list):
            for item in value:
                check(item)

    check(table)


def test_round_trip_through_toml_text(tmp_path: Path) -> None:
    """Written out by hand (no TOML writer in the dependencies), the dict still reads back."""
    scenario = load_scenario("circle10")
    table = scenario_to_dict(scenario)
    lines = [
        f"{k} = {v!r}".replace("'", '"') for k, v in table.items() if not isinstance(v, list | dict)
    ]
    for key in ("timing", "robot", "lidar", "goal", "layout", "control"):
        lines.append(f"[{key}]")
        lines += [f"{k} = {v!r}".replace("'", '"') for k, v in table[key].items()]
    for plan in table["robots"]:
        start, goal = plan["start"], plan["goal"]
        lines.append("[[robots]]")
        lines.append(
            f"start = {{ x_m = {start['x_m']!r}, y_m = {start['y_m']!r}, "
            f"theta_rad = {start['theta_rad']!r} }}"
        )
        lines.append(f"goal = {{ x_m = {goal['x_m']!r}, y_m = {goal['y_m']!r} }}")
    text = "\n".join(lines).replace("True", "true").replace("False", "false")
    assert parse_scenario(tomllib.loads(text)) == scenario


# --- errors -------------------------------------------------------------------------------------


def test_error_message_format(tmp_path: Path) -> None:
    path = write(tmp_path, HEADER + "[robot]\nv_max_mps = -1\n" + CIRCLE)
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path))
    error = info.value
    assert isinstance(error, ValueError)
    assert str(error) == f"{path}: robot.v_max_mps: must be in (0, 5], got -1"
    assert (error.field, error.source) == ("robot.v_max_mps", str(path))
    assert str(pickle.loads(pickle.dumps(error))) == str(error)


def test_direct_construction_validates_too() -> None:
    with pytest.raises(ScenarioError, match=r"^v_max_mps: must be in \(0, 5\], got -1$"):
        RobotSpec(v_max_mps=-1)
    with pytest.raises(ScenarioError, match=r"^lidar_hz: must be ≤ control_hz = 50"):
        Timing(lidar_hz=100.0)
    with pytest.raises(ScenarioError, match=r"^range_max_m: must be > range_min_m = 2"):
        LidarSpec(range_min_m=2.0, range_max_m=1.0)


BAD_FILES: list[tuple[str, str, str]] = [
    # (case id, file text, the dotted field the message must name)
    ("wrong_type_string", HEADER + '[robot]\nv_max_mps = "fast"\n' + CIRCLE, "robot.v_max_mps"),
    (
        "bool_is_not_a_number",
        HEADER + "[timing]\ncontrol_hz = true\n" + CIRCLE,
        "timing.control_hz",
    ),
    ("float_for_integer", HEADER + "[lidar]\nbeams = 360.0\n" + CIRCLE, "lidar.beams"),
    ("nan", HEADER.replace("60.0", "nan") + CIRCLE, "duration_s"),
    ("duration_out_of_range", HEADER.replace("60.0", "7200.0") + CIRCLE, "duration_s"),
    ("radius_too_big", HEADER + "[robot]\nradius_m = 3.0\n" + CIRCLE, "robot.radius_m"),
    ("beams_too_few", HEADER + "[lidar]\nbeams = 4\n" + CIRCLE, "lidar.beams"),
    ("dropout_one", HEADER + "[lidar]\ndropout_prob = 1.0\n" + CIRCLE, "lidar.dropout_prob"),
    ("noise_negative", HEADER + "[lidar]\nnoise_std_m = -0.1\n" + CIRCLE, "lidar.noise_std_m"),
    (
        "range_min_not_below_max",
        HEADER + "[lidar]\nrange_min_m = 2.0\nrange_max_m = 1.0\n" + CIRCLE,
        "lidar.range_max_m",
    ),
    ("tolerance_zero", HEADER + "[goal]\ntolerance_m = 0.0\n" + CIRCLE, "goal.tolerance_m"),
    (
        "deadlock_window_longer_than_run",
        HEADER + "[goal]\ndeadlock_window_s = 100.0\n" + CIRCLE,
        "goal.deadlock_window_s",
    ),
    (
        "lidar_faster_than_control",
        HEADER + "[timing]\ncontrol_hz = 50.0\nlidar_hz = 60.0\n" + CIRCLE,
        "timing.lidar_hz",
    ),
    (
        "lidar_not_a_divisor",
        HEADER + "[timing]\ncontrol_hz = 50.0\nlidar_hz = 7.0\n" + CIRCLE,
        "timing.lidar_hz",
    ),
    (
        "control_hz_too_high",
        HEADER + "[timing]\ncontrol_hz = 5000.0\n" + CIRCLE,
        "timing.control_hz",
    ),
    ("bad_mode", HEADER.replace('"state"', '"fly"') + CIRCLE, "mode"),
    ("bad_name", HEADER.replace('"t"', '"has space"') + CIRCLE, "name"),
    ("negative_seed", HEADER + "seed = -1\n" + CIRCLE, "seed"),
    ("unknown_top_level", HEADER + "durration_s = 5.0\n" + CIRCLE, "durration_s"),
    ("unknown_in_table", HEADER + "[robot]\nv_max = 0.2\n" + CIRCLE, "robot.v_max"),
    ("unknown_table", HEADER + "[robots_spec]\nradius_m = 0.2\n" + CIRCLE, "robots_spec"),
    ("unknown_in_layout", HEADER + CIRCLE + "radius = 2.0\n", "layout.radius"),
    (
        "unknown_in_start",
        HEADER + TWO_ROBOTS.replace("theta_rad = 0.0", "theta_rad = 0.0, z_m = 1.0"),
        "robots[0].start.z_m",
    ),
    (
        "unknown_in_goal",
        HEADER + TWO_ROBOTS.replace("goal = { x_m = 2.0, y_m = 0.0 }", "goal = { x = 2.0 }"),
        "robots[0].goal.x",
    ),
    ("missing_duration", 'name = "t"\nmode = "state"\n' + CIRCLE, "duration_s"),
    ("missing_mode", 'name = "t"\nduration_s = 60.0\n' + CIRCLE, "mode"),
    ("missing_layout", HEADER, "layout"),
    ("missing_layout_kind", HEADER + "[layout]\nn = 3\n", "layout.kind"),
    ("missing_circle_radius", HEADER + '[layout]\nkind = "circle"\nn = 3\n', "layout.radius_m"),
    ("missing_random_area", HEADER + RANDOM.replace("area_max_m", "#"), "layout.area_max_m"),
    (
        "missing_robot_goal",
        HEADER + TWO_ROBOTS.replace("goal = { x_m = 2.0, y_m = 0.0 }", ""),
        "robots[0].goal",
    ),
    ("explicit_without_robots", HEADER + '[layout]\nkind = "explicit"\n', "robots"),
    (
        "robots_with_circle",
        HEADER + CIRCLE + TWO_ROBOTS.replace('[layout]\nkind = "explicit"', ""),
        "robots",
    ),
    ("bad_layout_kind", HEADER + '[layout]\nkind = "grid"\nn = 3\n', "layout.kind"),
    ("field_not_for_kind", HEADER + RANDOM + "radius_m = 2.0\n", "layout.radius_m"),
    ("n_zero", HEADER + CIRCLE.replace("n = 4", "n = 0"), "layout.n"),
    ("n_too_many", HEADER + CIRCLE.replace("n = 4", "n = 1001"), "layout.n"),
    (
        "explicit_n_mismatch",
        HEADER + TWO_ROBOTS.replace('"explicit"', '"explicit"\nn = 3'),
        "layout.n",
    ),
    (
        "center_not_a_point",
        HEADER + CIRCLE + "center_m = [1.0]\n",
        "layout.center_m",
    ),
    (
        "area_inverted",
        HEADER + RANDOM.replace("area_max_m = [3.0, 2.0]", "area_max_m = [3.0, -3.0]"),
        "layout.area_max_m[1]",
    ),
    (
        "spacing_below_diameter",
        HEADER + RANDOM.replace("min_spacing_m = 0.6", "min_spacing_m = 0.2"),
        "layout.min_spacing_m",
    ),
    (
        "overlapping_explicit_starts",
        HEADER + TWO_ROBOTS.replace("x_m = 2.0, y_m = 0.0, theta", "x_m = -1.8, y_m = 0.0, theta"),
        "robots[1].start",
    ),
    (
        "overlapping_goals",
        HEADER + TWO_ROBOTS.replace("goal = { x_m = -2.0", "goal = { x_m = 1.9"),
        "robots[1].goal",
    ),
    (
        "overlapping_circle_starts",
        HEADER + CIRCLE.replace("n = 4", "n = 50").replace("2.0", "0.5"),
        "robots[1].start",
    ),
    (
        "theta_out_of_range",
        HEADER + TWO_ROBOTS.replace("theta_rad = 0.0", "theta_rad = 10.0"),
        "robots[0].start.theta_rad",
    ),
    (
        "goal_wrong_type",
        HEADER + TWO_ROBOTS.replace("goal = { x_m = 2.0", 'goal = { x_m = "far"'),
        "robots[0].goal.x_m",
    ),
    ("robots_not_array", HEADER + '[layout]\nkind = "explicit"\n[robots]\nn = 1\n', "robots"),
    ("robot_not_a_table", HEADER + "robot = 5\n" + CIRCLE, "robot"),
    ("control_out_of_range", HEADER + CIRCLE + "[control]\nk1_per_s = -1.0\n", "control.k1_per_s"),
    ("control_unknown_key", HEADER + CIRCLE + "[control]\nk3 = 1.0\n", "control.k3"),
    (
        "control_bool",
        HEADER + CIRCLE + "[control]\nmax_neighbors = true\n",
        "control.max_neighbors",
    ),
    (
        "control_bad_profile",
        HEADER + CIRCLE + '[control]\ntrajectory = "x"\n',
        "control.trajectory",
    ),
    (
        "obstacle_both_kinds",
        HEADER + CIRCLE + "[[obstacles]]\nradius_m = 0.2\ncenter_m = [0.0, 0.0]\n"
        "waypoints_m = [[0.0, 0.0], [1.0, 0.0]]\nspeed_mps = 0.1\n",
        "obstacles[0].center_m",
    ),
    (
        "obstacle_neither",
        HEADER + CIRCLE + "[[obstacles]]\nradius_m = 0.2\n",
        "obstacles[0].center_m",
    ),
    (
        "obstacle_missing_radius",
        HEADER + CIRCLE + "[[obstacles]]\ncenter_m = [0.0, 0.0]\n",
        "obstacles[0].radius_m",
    ),
    (
        "obstacle_one_waypoint",
        HEADER + CIRCLE + "[[obstacles]]\nradius_m = 0.2\nwaypoints_m = [[0.0, 0.0]]\n"
        "speed_mps = 0.1\n",
        "obstacles[0].waypoints_m",
    ),
    (
        "obstacle_moving_without_speed",
        HEADER + CIRCLE + "[[obstacles]]\nradius_m = 0.2\nwaypoints_m = [[0.0, 0.0], [1.0, 0.0]]\n",
        "obstacles[0].speed_mps",
    ),
    (
        "obstacle_bad_waypoint",
        HEADER + CIRCLE + "[[obstacles]]\nradius_m = 0.2\nwaypoints_m = [[0.0, 0.0], [1.0]]\n"
        "speed_mps = 0.1\n",
        "obstacles[0].waypoints_m[1]",
    ),
    (
        "obstacle_static_with_speed",
        HEADER + CIRCLE + "[[obstacles]]\nradius_m = 0.2\ncenter_m = [0.0, 0.0]\nspeed_mps = 1.0\n",
        "obstacles[0].speed_mps",
    ),
    (
        "obstacle_loop_not_bool",
        HEADER + CIRCLE + "[[obstacles]]\nradius_m = 0.2\nwaypoints_m = [[0.0, 0.0], [1.0, 0.0]]\n"
        "speed_mps = 0.1\nloop = 1\n",
        "obstacles[0].loop",
    ),
    (
        "obstacle_on_a_robot",
        HEADER + CIRCLE + "[[obstacles]]\nradius_m = 0.2\ncenter_m = [2.0, 0.1]\n",
        "obstacles[0].center_m",
    ),
    (
        "moving_obstacle_starts_on_a_robot",
        HEADER + CIRCLE + "[[obstacles]]\nradius_m = 0.2\nwaypoints_m = [[0.0, 2.0], [1.0, 0.0]]\n"
        "speed_mps = 0.1\n",
        "obstacles[0].waypoints_m[0]",
    ),
    (
        "arena_inverted",
        HEADER + CIRCLE + "[arena]\nmin_m = [0.0, 0.0]\nmax_m = [-1.0, 1.0]\n",
        "arena.max_m[0]",
    ),
    ("arena_missing_max", HEADER + CIRCLE + "[arena]\nmin_m = [0.0, 0.0]\n", "arena.max_m"),
    (
        "robot_outside_arena",
        HEADER + CIRCLE + "[arena]\nmin_m = [-1.9, -3.0]\nmax_m = [3.0, 3.0]\n",
        "robots[0].goal",  # robot 0 starts at (2, 0): its goal (-2, 0) is outside
    ),
    (
        "obstacle_outside_arena",
        HEADER + CIRCLE + "[[obstacles]]\nradius_m = 0.2\ncenter_m = [0.0, 3.9]\n"
        "[arena]\nmin_m = [-4.0, -4.0]\nmax_m = [4.0, 4.0]\n",
        "obstacles[0].center_m",
    ),
    (
        "coordinate_absurd",
        HEADER
        + TWO_ROBOTS.replace("x_m = -2.0, y_m = 0.0, theta", "x_m = -2000.0, y_m = 0.0, theta"),
        "robots[0].start.x_m",
    ),
]


@pytest.mark.parametrize(
    ("text", "field"), [case[1:] for case in BAD_FILES], ids=[case[0] for case in BAD_FILES]
)
def test_bad_file_is_rejected_naming_the_field(tmp_path: Path, text: str, field: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path))
    message = str(info.value)
    assert message.startswith(f"{path}: {field}: "), message
    assert info.value.field == field


def test_bad_cases_are_bad_only_in_the_intended_way(tmp_path: Path) -> None:
    """The building blocks of BAD_FILES are themselves valid."""
    for text in (HEADER + CIRCLE, HEADER + TWO_ROBOTS, HEADER + RANDOM):
        load_text(tmp_path, text)


def test_unknown_key_suggests_the_close_match(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="did you mean 'v_max_mps'"):
        load_text(tmp_path, HEADER + "[robot]\nv_max_mp = 0.2\n" + CIRCLE)


def test_parse_scenario_names_its_source() -> None:
    table = scenario_to_dict(load_scenario("headon"))
    table["robot"]["radius_m"] = -0.1
    with pytest.raises(ScenarioError, match=r"^<mine>: robot\.radius_m: "):
        parse_scenario(table, source="<mine>")

"""The component config tables of a scenario: [perception], [robotarium], [orca] (and
[control]): defaults, fields set, unknown keys and derived fields rejected, round trip."""

from __future__ import annotations

from typing import Any

import pytest

from agent.build import build_controller
from swarm.config.baselines import OrcaConfig, RobotariumConfig
from swarm.config.perception import PerceptionConfig
from swarm.scenario import ScenarioError, parse_scenario, scenario_to_dict


def table(mode: str = "vision", **tables: dict[str, Any]) -> dict[str, Any]:
    return {
        "name": "t",
        "mode": mode,
        "duration_s": 10.0,
        "robot": {"radius_m": 0.12},
        "layout": {"kind": "circle", "n": 2, "radius_m": 1.0},
        **tables,
    }


def test_defaults_when_omitted() -> None:
    scenario = parse_scenario(table())
    assert scenario.perception == PerceptionConfig(robot_radius_m=0.12)
    assert scenario.robotarium == RobotariumConfig()
    assert scenario.orca == OrcaConfig()


@pytest.mark.parametrize(
    ("mode", "name", "key", "value"),
    [
        ("vision", "perception", "gate_m", 0.45),
        ("vision", "perception", "max_tracks", 5),
        ("robotarium", "robotarium", "barrier_gain_per_m4_s", 50.0),
        ("orca", "orca", "time_horizon_s", 3.5),
    ],
)
def test_a_field_reaches_the_controller(mode: str, name: str, key: str, value: object) -> None:
    scenario = parse_scenario(table(mode, **{name: {key: value}}))
    assert getattr(getattr(scenario, name), key) == value
    controller = build_controller(scenario, 0)
    assert getattr(getattr(controller.setup, name), key) == value
    if name == "perception":
        assert controller.setup.perception.robot_radius_m == 0.12  # from [robot]


@pytest.mark.parametrize("name", ["perception", "robotarium", "orca", "control"])
def test_unknown_key_rejected_by_name(name: str) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(table(**{name: {"foo": 1.0}}), source="s.toml")
    assert info.value.field == f"{name}.foo"
    assert str(info.value).startswith(f"s.toml: {name}.foo: unknown field")


def test_perception_robot_radius_comes_from_robot() -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(table(perception={"robot_radius_m": 0.2}))
    assert info.value.field == "perception.robot_radius_m"
    assert "robot.radius_m" in info.value.reason


def test_perception_checked_against_the_robot_radius() -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(table(perception={"edge_tolerance_m": 0.13}))
    assert info.value.field == "perception.edge_tolerance_m"


@pytest.mark.parametrize(
    ("name", "key", "value", "field"),
    [
        ("perception", "gate_m", -1.0, "perception.gate_m"),
        ("perception", "min_points", True, "perception.min_points"),
        ("robotarium", "projection_distance_m", 0.9, "robotarium.projection_distance_m"),
        ("orca", "goal_gain_per_s", "fast", "orca.goal_gain_per_s"),
    ],
)
def test_bad_values_name_the_field(name: str, key: str, value: object, field: str) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(table(**{name: {key: value}}))
    assert info.value.field == field


def test_round_trip_keeps_every_table() -> None:
    scenario = parse_scenario(
        table(
            perception={"gate_m": 0.45},
            robotarium={"goal_gain_per_s": 2.0},
            orca={"time_horizon_walls_s": 1.0},
        )
    )
    written = scenario_to_dict(scenario)
    assert "robot_radius_m" not in written["perception"]
    assert written["perception"]["gate_m"] == 0.45
    back = parse_scenario(written)
    assert back == scenario
    assert (back.perception, back.robotarium, back.orca) == (
        scenario.perception,
        scenario.robotarium,
        scenario.orca,
    )

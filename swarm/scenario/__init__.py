"""Scenario files: the typed, validated description of one run.

A scenario is a TOML file (``scenarios/<name>.toml`` ships with the project, any other path
works too) whose schema is the contract in DESIGN.md, section "Scenarios". Every table maps one
to one onto a frozen dataclass (:mod:`.specs` for the simple tables, :mod:`.layouts` with one
class per layout kind, :mod:`.obstacles` static or moving, :mod:`.schema` the whole
:class:`Scenario`, and the component configs of :mod:`swarm.config`); every field carries its
unit in its name and is range checked in ``__post_init__``. A bad file is rejected with a
:class:`ScenarioError` (:class:`swarm.config.validate.ConfigError`) whose ``field`` is the dotted
field and whose message names the file too, e.g. ``scenarios/x.toml: robot.v_max_mps: must be
in (0, 5], got -1``. Unknown keys are rejected at every level, so a typo never passes silently.

The ``[layout]`` table is resolved while loading (:mod:`.load`): :attr:`Scenario.robots` always
holds the concrete start pose and goal of every robot, whatever the layout kind.
:func:`scenario_to_dict` writes that resolved form back (layout kind ``"explicit"``), so a run
folder records exactly what ran and ``parse_scenario(scenario_to_dict(s)) == s``.
"""

from swarm.scenario.layouts import (
    LAYOUT_KINDS,
    LAYOUTS,
    RANDOM_TRIES_PER_ROBOT,
    CircleLayout,
    ExplicitLayout,
    Layout,
    RandomLayout,
    layout_fields,
)
from swarm.scenario.load import (
    CONFIG_TABLES,
    SCENARIO_DIR,
    TOP_LEVEL_KEYS,
    TOP_LEVEL_REQUIRED,
    build_config,
    build_control,
    load_scenario,
    parse_scenario,
    scenario_path,
    scenario_to_dict,
    shipped_scenarios,
)
from swarm.scenario.obstacles import MovingObstacle, Obstacle, StaticObstacle
from swarm.scenario.schema import Scenario
from swarm.scenario.specs import (
    ANGLE_LIMIT_RAD,
    COORD_LIMIT_M,
    MAX_ROBOTS,
    Arena,
    GoalSpec,
    LidarSpec,
    RobotPlan,
    RobotSpec,
    ScenarioError,
    StartPose,
    Timing,
)

__all__ = [
    "ANGLE_LIMIT_RAD",
    "CONFIG_TABLES",
    "COORD_LIMIT_M",
    "LAYOUTS",
    "LAYOUT_KINDS",
    "MAX_ROBOTS",
    "RANDOM_TRIES_PER_ROBOT",
    "SCENARIO_DIR",
    "TOP_LEVEL_KEYS",
    "TOP_LEVEL_REQUIRED",
    "Arena",
    "CircleLayout",
    "ExplicitLayout",
    "GoalSpec",
    "Layout",
    "LidarSpec",
    "MovingObstacle",
    "Obstacle",
    "RandomLayout",
    "RobotPlan",
    "RobotSpec",
    "Scenario",
    "ScenarioError",
    "StartPose",
    "StaticObstacle",
    "Timing",
    "build_config",
    "build_control",
    "layout_fields",
    "load_scenario",
    "parse_scenario",
    "scenario_path",
    "scenario_to_dict",
    "shipped_scenarios",
]

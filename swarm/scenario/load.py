"""Reading a scenario: TOML tables to the typed :class:`Scenario`, files and CLI overrides, and
the way back to a table (:func:`scenario_to_dict`)."""

from __future__ import annotations

import sys
import tomllib
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import MISSING, fields
from pathlib import Path
from typing import Any

from swarm.config.baselines import OrcaConfig, RobotariumConfig
from swarm.config.control import ControlConfig
from swarm.config.perception import PerceptionConfig
from swarm.config.realism import build_realism
from swarm.config.validate import ConfigError, check_integer, check_keys, check_real, type_name
from swarm.inputs import InputFileError, read_text
from swarm.scenario.layouts import ExplicitLayout, layout_from_table
from swarm.scenario.obstacles import StaticObstacle, obstacle_from_table
from swarm.scenario.schema import Scenario
from swarm.scenario.specs import (
    Arena,
    GoalSpec,
    LidarSpec,
    RobotPlan,
    RobotSpec,
    ScenarioError,
    StartPose,
    Timing,
)


def _shipped_dir() -> Path:
    """The shipped scenarios: the repository's ``scenarios/`` in a checkout (or an editable
    install), else where a wheel puts them (``[tool.setuptools.data-files]`` in pyproject.toml:
    ``<prefix>/share/safeswarm/scenarios``)."""
    checkout = Path(__file__).resolve().parents[2] / "scenarios"
    if checkout.is_dir():
        return checkout
    return Path(sys.prefix) / "share" / "safeswarm" / "scenarios"


SCENARIO_DIR = _shipped_dir()

# The component configs: each names its own fields (``control.k1_per_s``), so their errors are
# not prefixed again. ``perception.robot_radius_m`` is ``robot.radius_m``, never set here.
CONFIG_TABLES: dict[str, type[Any]] = {
    "control": ControlConfig,
    "perception": PerceptionConfig,
    "robotarium": RobotariumConfig,
    "orca": OrcaConfig,
}
DERIVED_FIELDS = {"perception": {"robot_radius_m": "robot.radius_m"}}

TOP_LEVEL_KEYS = [
    "name",
    "mode",
    "duration_s",
    "seed",
    "timing",
    "robot",
    "lidar",
    "goal",
    "layout",
    "robots",
    "obstacles",
    "arena",
    *CONFIG_TABLES,
    "realism",
]
TOP_LEVEL_REQUIRED = ["name", "mode", "duration_s", "layout"]


@contextmanager
def _within(prefix: str) -> Iterator[None]:
    """Prefix the field of any ConfigError raised inside with ``prefix``."""
    try:
        yield
    except ConfigError as error:
        raise error.within(prefix) from error


def _table(value: object, path: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ConfigError(path, f"must be a table, got {type_name(value)}")
    for key in value:
        if not isinstance(key, str):
            raise ConfigError(path, f"keys must be strings, got {key!r}")
    return value


def _array_of_tables(value: object, path: str) -> list[Mapping[str, Any]]:
    if not isinstance(value, (list, tuple)):
        raise ConfigError(path, f"must be an array of tables ([[{path}]]), got {value!r}")
    return [_table(item, f"{path}[{i}]") for i, item in enumerate(value)]


def _build_flat(cls: Any, table: object, path: str) -> Any:
    """A dataclass whose fields are exactly the keys of one TOML table."""
    table = _table(table, path)
    known = [f.name for f in fields(cls)]
    required = [
        f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING
    ]
    check_keys(table, known=known, required=required, path=path)
    with _within(path):
        return cls(**table)


def _build_robot_plan(table: Mapping[str, Any], path: str) -> RobotPlan:
    check_keys(table, known=["start", "goal"], required=["start", "goal"], path=path)
    start = _build_flat(StartPose, table["start"], f"{path}.start")
    goal = _table(table["goal"], f"{path}.goal")
    check_keys(goal, known=["x_m", "y_m"], required=["x_m", "y_m"], path=f"{path}.goal")
    with _within(path):
        return RobotPlan(start=start, goal_x_m=goal["x_m"], goal_y_m=goal["y_m"])


def build_config(name: str, value: object, **derived: Any) -> Any:
    """The scenario's ``[name]`` table (one of :data:`CONFIG_TABLES`) as its config; unknown
    keys and the fields that come from elsewhere (``DERIVED_FIELDS``) are rejected by name,
    ``derived`` gives those."""
    table = _table(value, name)
    for key, origin in DERIVED_FIELDS.get(name, {}).items():
        if key in table:
            raise ConfigError(f"{name}.{key}", f"is {origin}: set it there")
    cls = CONFIG_TABLES[name]
    known = [f.name for f in fields(cls) if f.name not in DERIVED_FIELDS.get(name, {})]
    check_keys(table, known=known, path=name)
    return cls(**table, **derived)


def build_control(value: object) -> ControlConfig:
    """A scenario's ``[control]`` table as a :class:`ControlConfig`; ConfigError naming the
    field when a value is wrong (also used for ``swarm bench --control``)."""
    config: ControlConfig = build_config("control", value)
    return config


def parse_scenario(table: Mapping[str, Any], *, source: str = "<table>") -> Scenario:
    """Validate an already-parsed TOML document and resolve its layout.

    ``source`` (the file path, usually) prefixes every error message.
    """
    try:
        return _parse(table)
    except ConfigError as error:
        raise error.located(source) from error


def _parse(table: Mapping[str, Any]) -> Scenario:
    table = _table(table, "")
    check_keys(table, known=TOP_LEVEL_KEYS, required=TOP_LEVEL_REQUIRED, path="")
    robot = _build_flat(RobotSpec, table.get("robot", {}), "robot")
    with _within("layout"):
        layout = layout_from_table(_table(table["layout"], "layout"))
    seed = table.get("seed", 0)
    if isinstance(layout, ExplicitLayout):
        if "robots" not in table:
            raise ConfigError("robots", "layout kind 'explicit' needs [[robots]] tables")
        robots = tuple(
            _build_robot_plan(item, f"robots[{i}]")
            for i, item in enumerate(_array_of_tables(table["robots"], "robots"))
        )
    else:
        if "robots" in table:
            raise ConfigError(
                "robots", f"[[robots]] only go with layout kind 'explicit', not {layout.kind!r}"
            )
        seed = check_integer("seed", seed, lo=0)  # needed before Scenario checks it
        with _within("layout"):
            robots = layout.resolve(seed=seed)
    obstacles = []
    for i, item in enumerate(_array_of_tables(table.get("obstacles", []), "obstacles")):
        with _within(f"obstacles[{i}]"):
            obstacles.append(obstacle_from_table(item))
    arena = _build_flat(Arena, table["arena"], "arena") if "arena" in table else None
    realism = build_realism(_table(table.get("realism", {}), "realism"))
    timing_table = _table(table.get("timing", {}), "timing")
    explicit_hz = timing_table.get("lidar_hz")
    disagree = explicit_hz is not None and check_real("timing.lidar_hz", explicit_hz) != (
        realism.lidar_hz
    )
    if realism.lidar_hz > 0 and disagree:
        raise ConfigError(
            "realism.lidar_hz",
            f"is the scan rate and disagrees with timing.lidar_hz = {explicit_hz!r}: "
            "set one of them",
        )
    return Scenario(
        name=table["name"],
        mode=table["mode"],
        duration_s=table["duration_s"],
        seed=seed,
        timing=_build_flat(Timing, table.get("timing", {}), "timing"),
        robot=robot,
        lidar=_build_flat(LidarSpec, table.get("lidar", {}), "lidar"),
        goal=_build_flat(GoalSpec, table.get("goal", {}), "goal"),
        layout=layout,
        robots=robots,
        obstacles=tuple(obstacles),
        arena=arena,
        control=build_control(table.get("control", {})),
        perception=build_config(
            "perception", table.get("perception", {}), robot_radius_m=robot.radius_m
        ),
        robotarium=build_config("robotarium", table.get("robotarium", {})),
        orca=build_config("orca", table.get("orca", {})),
        realism=realism,
    )


# --------------------------------------------------------------------------------------------
# Files, overrides, and the way back to a table
# --------------------------------------------------------------------------------------------


def shipped_scenarios() -> list[str]:
    """Names of the scenarios in the repository's ``scenarios/`` folder, sorted."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def scenario_path(name_or_path: str) -> Path:
    """A bare name (no ``/``, no ``.toml``) is a shipped scenario; anything else is a path."""
    if "/" in name_or_path or "\\" in name_or_path or name_or_path.endswith(".toml"):
        return Path(name_or_path)
    path = SCENARIO_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        raise ScenarioError(
            "",
            f"no shipped scenario named {name_or_path!r} (shipped: {shipped_scenarios()}; "
            f"give a path ending in .toml for any other file)",
        )
    return path


def load_scenario(
    name_or_path: str,
    *,
    n: int | None = None,
    mode: str | None = None,
    seed: int | None = None,
    realism: str | None = None,
) -> Scenario:
    """Read, override, validate and resolve a scenario.

    ``n``, ``mode``, ``seed`` and ``realism`` replace ``layout.n``, ``mode``, ``seed`` and
    ``realism.profile`` of the file before validation (the CLI's
    ``--n/--mode/--seed/--realism``); ``n`` is refused for an explicit layout.
    """
    path = scenario_path(name_or_path)
    source = str(path)
    try:
        table = tomllib.loads(read_text(path, what="scenario"))
    except InputFileError as error:
        raise ScenarioError("", error.reason, source=source) from None
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError("", f"invalid TOML: {error}", source=source) from error
    try:
        table = _apply_overrides(table, n=n, mode=mode, seed=seed, realism=realism)
    except ConfigError as error:
        raise error.located(source) from error
    return parse_scenario(table, source=source)


def _apply_overrides(
    table: dict[str, Any],
    *,
    n: int | None,
    mode: str | None,
    seed: int | None,
    realism: str | None = None,
) -> dict[str, Any]:
    table = dict(table)
    if realism is not None:
        table["realism"] = {**_table(table.get("realism", {}), "realism"), "profile": realism}
    if mode is not None:
        table["mode"] = mode
    if seed is not None:
        table["seed"] = seed
    if n is not None:
        layout = dict(_table(table.get("layout", {}), "layout"))
        if layout.get("kind") == "explicit":
            raise ScenarioError(
                "layout.n",
                "cannot override n for an explicit layout: its robots are the [[robots]] tables",
            )
        layout["n"] = n
        table["layout"] = layout
    return table


def _flat(obj: Any, *, skip: Mapping[str, str] | None = None) -> dict[str, Any]:
    out = {}
    for f in fields(obj):
        if skip is not None and f.name in skip:
            continue
        value = getattr(obj, f.name)
        out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    """The resolved scenario as a TOML-compatible table (layout kind ``"explicit"``)."""
    table: dict[str, Any] = {
        "name": scenario.name,
        "mode": scenario.mode,
        "duration_s": scenario.duration_s,
        "seed": scenario.seed,
        "timing": _flat(scenario.timing),
        "robot": _flat(scenario.robot),
        "lidar": _flat(scenario.lidar),
        "goal": _flat(scenario.goal),
        "layout": {"kind": "explicit", "n": len(scenario.robots)},
        "robots": [
            {"start": _flat(plan.start), "goal": {"x_m": plan.goal_x_m, "y_m": plan.goal_y_m}}
            for plan in scenario.robots
        ],
    }
    obstacles = []
    for obstacle in scenario.obstacles:
        if isinstance(obstacle, StaticObstacle):
            obstacles.append({"radius_m": obstacle.radius_m, "center_m": list(obstacle.center_m)})
        else:
            obstacles.append(
                {
                    "radius_m": obstacle.radius_m,
                    "waypoints_m": [list(p) for p in obstacle.waypoints_m],
                    "speed_mps": obstacle.speed_mps,
                    "loop": obstacle.loop,
                }
            )
    if obstacles:
        table["obstacles"] = obstacles
    if scenario.arena is not None:
        table["arena"] = _flat(scenario.arena)
    for name in CONFIG_TABLES:
        table[name] = _flat(getattr(scenario, name), skip=DERIVED_FIELDS.get(name))
    if not scenario.realism.is_ideal:  # an ideal run's table stays as it was before [realism]
        table["realism"] = _flat(scenario.realism)
    return table

"""Scenario files: the typed, validated description of one run.

A scenario is a TOML file (``scenarios/<name>.toml`` ships with the project, any other path
works too) whose schema is the contract in DESIGN.md, section "Scenarios". Every table maps one
to one onto a frozen dataclass below; every field carries its unit in its name and is range
checked in ``__post_init__``. A bad file is rejected with a :class:`ScenarioError` whose message
names the file and the dotted field, e.g. ``scenarios/x.toml: robot.v_max_mps: must be in
(0, 5], got -1``. Unknown keys are rejected at every level, so a typo never passes silently.

The ``[layout]`` table is resolved while loading: :attr:`Scenario.robots` always holds the
concrete start pose and goal of every robot, whatever the layout kind.
:func:`scenario_to_dict` writes that resolved form back (layout kind ``"explicit"``), so a run
folder records exactly what ran and ``parse_scenario(scenario_to_dict(s)) == s``.
"""

from __future__ import annotations

import difflib
import math
import re
import sys
import tomllib
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from swarm.config.control import ConfigError, ControlConfig
from swarm.geometry import pair_distances_m

# Controller modes an agent can run (agent.control.controller.CONTROLLER_MODES; the last two are
# baselines from the literature, for comparison only).
MODES = ("tracking", "state", "vision", "brake", "robotarium", "orca")
LAYOUT_KINDS = ("circle", "random", "explicit")


def _shipped_dir() -> Path:
    """The shipped scenarios: the repository's ``scenarios/`` in a checkout (or an editable
    install), else where a wheel puts them (``[tool.setuptools.data-files]`` in pyproject.toml:
    ``<prefix>/share/safeswarm/scenarios``)."""
    checkout = Path(__file__).resolve().parents[1] / "scenarios"
    if checkout.is_dir():
        return checkout
    return Path(sys.prefix) / "share" / "safeswarm" / "scenarios"


SCENARIO_DIR = _shipped_dir()
MAX_ROBOTS = 500
COORD_LIMIT_M = 1000.0  # |x|, |y| bound on every position: catches mm-for-m slips
ANGLE_LIMIT_RAD = 2.0 * math.pi  # |θ| bound on every angle given in a file
RANDOM_TRIES_PER_ROBOT = 1000  # rejection sampling budget of the random layout, per point
_NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")  # names become run-folder names


class ScenarioError(ValueError):
    """A scenario is invalid. ``field`` is the dotted path of the offending entry (``""`` when
    the whole file is at fault), ``source`` the file (or other origin) it came from."""

    def __init__(self, field: str, reason: str, *, source: str | None = None) -> None:
        self.field = field
        self.reason = reason
        self.source = source
        super().__init__(": ".join(part for part in (source, field, reason) if part))

    def __reduce__(self) -> tuple[Any, ...]:  # keep it picklable despite the custom __init__
        return (_rebuild_error, (self.field, self.reason, self.source))

    def within(self, prefix: str) -> ScenarioError:
        """The same error, one level further down: ``radius_m`` within ``obstacles[2]``."""
        if not self.field:
            path = prefix
        elif self.field.startswith("["):
            path = prefix + self.field
        else:
            path = f"{prefix}.{self.field}"
        return ScenarioError(path, self.reason, source=self.source)

    def located(self, source: str) -> ScenarioError:
        """The same error, tagged with where the scenario came from (kept if already set)."""
        return ScenarioError(self.field, self.reason, source=self.source or source)


def _rebuild_error(field: str, reason: str, source: str | None) -> ScenarioError:
    return ScenarioError(field, reason, source=source)


# --------------------------------------------------------------------------------------------
# Field validators. Each reads ``obj.<name>``, checks type and range, and stores the normalized
# value back (int -> float, list -> tuple), so that a frozen dataclass holds clean values no
# matter whether it was built from TOML or from Python.
# --------------------------------------------------------------------------------------------


def _fmt(x: float) -> str:
    return f"{x:g}"


def _type_name(value: object) -> str:
    return f"{type(value).__name__} {value!r}"


def _as_real(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(name, f"must be a number, got {_type_name(value)}")
    if not math.isfinite(value):
        raise ScenarioError(name, f"must be finite, got {value!r}")
    return float(value)


def _check_range(
    name: str,
    value: float,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
) -> None:
    too_low = lo is not None and (value <= lo if lo_open else value < lo)
    too_high = hi is not None and (value >= hi if hi_open else value > hi)
    if not (too_low or too_high):
        return
    if lo is not None and hi is not None:
        bounds = f"in {'(' if lo_open else '['}{_fmt(lo)}, {_fmt(hi)}{')' if hi_open else ']'}"
    elif lo is not None:
        bounds = f"{'>' if lo_open else '≥'} {_fmt(lo)}"
    else:
        assert hi is not None
        bounds = f"{'<' if hi_open else '≤'} {_fmt(hi)}"
    shown = int(value) if value.is_integer() and abs(value) < 1e15 else value
    raise ScenarioError(name, f"must be {bounds}, got {shown!r}")


def _real(
    obj: object,
    name: str,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    value = _as_real(name, getattr(obj, name))
    _check_range(name, value, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open)
    object.__setattr__(obj, name, value)
    return value


def _as_integer(name: str, value: object, *, lo: int, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(name, f"must be an integer, got {_type_name(value)}")
    too_low = value < lo
    if too_low or (hi is not None and value > hi):
        bounds = f"≥ {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ScenarioError(name, f"must be {bounds}, got {value!r}")
    return value


def _integer(obj: object, name: str, *, lo: int, hi: int | None = None) -> int:
    return _as_integer(name, getattr(obj, name), lo=lo, hi=hi)


def _boolean(obj: object, name: str) -> bool:
    value = getattr(obj, name)
    if not isinstance(value, bool):
        raise ScenarioError(name, f"must be true or false, got {_type_name(value)}")
    return value


def _string(obj: object, name: str, *, choices: tuple[str, ...] | None = None) -> str:
    value = getattr(obj, name)
    if not isinstance(value, str):
        raise ScenarioError(name, f"must be a string, got {_type_name(value)}")
    if choices is not None and value not in choices:
        raise ScenarioError(name, f"must be one of {list(choices)}, got {value!r}")
    return value


def _as_point(name: str, value: object) -> tuple[float, float]:
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ScenarioError(name, f"must be [x, y] (two numbers in m), got {value!r}")
    x = _as_real(f"{name}[0]", value[0])
    y = _as_real(f"{name}[1]", value[1])
    _check_range(f"{name}[0]", x, lo=-COORD_LIMIT_M, hi=COORD_LIMIT_M)
    _check_range(f"{name}[1]", y, lo=-COORD_LIMIT_M, hi=COORD_LIMIT_M)
    return (x, y)


def _point(obj: object, name: str) -> tuple[float, float]:
    point = _as_point(name, getattr(obj, name))
    object.__setattr__(obj, name, point)
    return point


def _coordinate(obj: object, name: str) -> float:
    return _real(obj, name, lo=-COORD_LIMIT_M, hi=COORD_LIMIT_M)


def _angle(obj: object, name: str) -> float:
    return _real(obj, name, lo=-ANGLE_LIMIT_RAD, hi=ANGLE_LIMIT_RAD)


# --------------------------------------------------------------------------------------------
# The schema: one frozen dataclass per TOML table, field names exactly as in the file.
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Timing:
    control_hz: float = 50.0  # world tick and agent control rate
    lidar_hz: float = 10.0  # scan rate; control_hz must be an integer multiple of it

    def __post_init__(self) -> None:
        control_hz = _real(self, "control_hz", lo=1.0, hi=1000.0)
        lidar_hz = _real(self, "lidar_hz", lo=0.0, hi=1000.0, lo_open=True)
        if lidar_hz > control_hz:
            raise ScenarioError(
                "lidar_hz",
                f"must be ≤ control_hz = {_fmt(control_hz)} (one scan per tick at most), "
                f"got {_fmt(lidar_hz)}",
            )
        ratio = control_hz / lidar_hz
        # The lockstep world emits a scan every k-th tick; a fractional k would jitter.
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ScenarioError(
                "lidar_hz",
                f"control_hz / lidar_hz must be a whole number of ticks, got "
                f"{_fmt(control_hz)} / {_fmt(lidar_hz)} = {ratio:.6g}",
            )


@dataclass(frozen=True)
class RobotSpec:
    """The same for every robot; defaults are a TurtleBot3 Burger."""

    radius_m: float = 0.15  # footprint radius: two robots collide below 2·radius_m
    safety_margin_m: float = 0.05  # extra clearance the barriers keep beyond contact
    v_max_mps: float = 0.22  # |v| limit
    omega_max_radps: float = 2.84  # |ω| limit
    accel_max_mps2: float = 1.0  # |dv/dt| limit

    def __post_init__(self) -> None:
        _real(self, "radius_m", lo=0.01, hi=2.0)
        _real(self, "safety_margin_m", lo=0.0, hi=2.0)
        _real(self, "v_max_mps", lo=0.0, hi=5.0, lo_open=True)
        _real(self, "omega_max_radps", lo=0.0, hi=20.0, lo_open=True)
        _real(self, "accel_max_mps2", lo=0.0, hi=20.0, lo_open=True)


@dataclass(frozen=True)
class LidarSpec:
    beams: int = 360  # beams per scan, evenly spread over 360°
    range_min_m: float = 0.12  # returns closer than this are dropped (inf)
    range_max_m: float = 3.5  # no return beyond this (inf)
    noise_std_m: float = 0.01  # Gaussian range noise, standard deviation
    dropout_prob: float = 0.0  # probability that a beam returns nothing

    def __post_init__(self) -> None:
        _integer(self, "beams", lo=8, hi=4096)
        range_min_m = _real(self, "range_min_m", lo=0.0, hi=10.0)
        range_max_m = _real(self, "range_max_m", lo=0.0, hi=100.0, lo_open=True)
        if not range_min_m < range_max_m:
            raise ScenarioError(
                "range_max_m",
                f"must be > range_min_m = {_fmt(range_min_m)}, got {_fmt(range_max_m)}",
            )
        _real(self, "noise_std_m", lo=0.0, hi=1.0)
        _real(self, "dropout_prob", lo=0.0, hi=1.0, hi_open=True)


@dataclass(frozen=True)
class GoalSpec:
    tolerance_m: float = 0.05  # a robot within this distance of its goal has reached it
    # A robot that has not reached and stayed stationary for this long at the end of the run
    # counts as a deadlock (our addition to the lab's schema).
    deadlock_window_s: float = 10.0

    def __post_init__(self) -> None:
        _real(self, "tolerance_m", lo=0.0, hi=10.0, lo_open=True)
        _real(self, "deadlock_window_s", lo=0.0, hi=3600.0, lo_open=True)


# Which optional layout fields each kind needs / allows (``kind`` itself is always required).
_LAYOUT_REQUIRED: dict[str, tuple[str, ...]] = {
    "circle": ("n", "radius_m"),
    "random": ("n", "area_min_m", "area_max_m", "min_spacing_m"),
    "explicit": (),
}
_LAYOUT_ALLOWED: dict[str, tuple[str, ...]] = {
    "circle": ("n", "radius_m", "center_m", "angle_offset_rad"),
    "random": ("n", "area_min_m", "area_max_m", "min_spacing_m"),
    "explicit": ("n",),
}


@dataclass(frozen=True)
class Layout:
    """How the starts and goals are generated. Fields a kind does not use must stay ``None``."""

    kind: str  # "circle" | "random" | "explicit"
    n: int | None = None  # number of robots (optional for explicit: must match [[robots]])
    # circle: robot i starts at angle 2πi/n + angle_offset_rad, its goal is directly across
    radius_m: float | None = None
    center_m: tuple[float, float] | None = None  # circle default (0, 0)
    angle_offset_rad: float | None = None  # circle default 0
    # random: starts and goals uniform in the box, each set pairwise ≥ min_spacing_m apart
    area_min_m: tuple[float, float] | None = None
    area_max_m: tuple[float, float] | None = None
    min_spacing_m: float | None = None

    def __post_init__(self) -> None:
        kind = _string(self, "kind", choices=LAYOUT_KINDS)
        for f in fields(self):
            if f.name == "kind":
                continue
            given = getattr(self, f.name) is not None
            if given and f.name not in _LAYOUT_ALLOWED[kind]:
                raise ScenarioError(f.name, f"is not used by layout kind {kind!r}; remove it")
            if not given and f.name in _LAYOUT_REQUIRED[kind]:
                raise ScenarioError(f.name, f"required for layout kind {kind!r}")
        if self.n is not None:
            _integer(self, "n", lo=1, hi=MAX_ROBOTS)
        if kind == "circle":
            if self.center_m is None:
                object.__setattr__(self, "center_m", (0.0, 0.0))
            if self.angle_offset_rad is None:
                object.__setattr__(self, "angle_offset_rad", 0.0)
            _real(self, "radius_m", lo=0.0, hi=100.0, lo_open=True)
            _point(self, "center_m")
            _angle(self, "angle_offset_rad")
        elif kind == "random":
            lo = _point(self, "area_min_m")
            hi = _point(self, "area_max_m")
            for axis in (0, 1):
                if not lo[axis] < hi[axis]:
                    raise ScenarioError(
                        f"area_max_m[{axis}]",
                        f"must be > area_min_m[{axis}] = {_fmt(lo[axis])}, got {_fmt(hi[axis])}",
                    )
            _real(self, "min_spacing_m", lo=0.0, hi=100.0, lo_open=True)

    def resolve(self, *, seed: int) -> tuple[RobotPlan, ...]:
        """Expand a circle or random layout into robot plans (random ones drawn from ``seed``).

        An explicit layout has nothing to expand: its plans are the file's ``[[robots]]``.
        """
        if self.kind == "circle":
            return _resolve_circle(self)
        if self.kind == "random":
            return _resolve_random(self, seed=seed)
        raise ScenarioError("kind", "an explicit layout lists its robots in [[robots]]")


@dataclass(frozen=True)
class Pose2:
    x_m: float
    y_m: float
    theta_rad: float  # heading, counter-clockwise from world x

    def __post_init__(self) -> None:
        _coordinate(self, "x_m")
        _coordinate(self, "y_m")
        _angle(self, "theta_rad")


@dataclass(frozen=True)
class RobotPlan:
    """One robot's start pose and goal position (``[[robots]]`` in the file)."""

    start: Pose2
    goal_x_m: float
    goal_y_m: float

    def __post_init__(self) -> None:
        if not isinstance(self.start, Pose2):
            raise ScenarioError("start", f"must be a Pose2, got {_type_name(self.start)}")
        # In the file these are goal = {x_m, y_m}; name the errors that way.
        with _within("goal"):
            object.__setattr__(self, "goal_x_m", _as_real("x_m", self.goal_x_m))
            object.__setattr__(self, "goal_y_m", _as_real("y_m", self.goal_y_m))
            _check_range("x_m", self.goal_x_m, lo=-COORD_LIMIT_M, hi=COORD_LIMIT_M)
            _check_range("y_m", self.goal_y_m, lo=-COORD_LIMIT_M, hi=COORD_LIMIT_M)

    @property
    def goal_m(self) -> tuple[float, float]:
        return (self.goal_x_m, self.goal_y_m)


@dataclass(frozen=True)
class ObstacleSpec:
    """A scripted disc: static at ``center_m``, or moving along ``waypoints_m``."""

    radius_m: float
    center_m: tuple[float, float] | None = None  # static obstacle
    waypoints_m: tuple[tuple[float, float], ...] | None = None  # moving obstacle, ≥ 2 points
    speed_mps: float = 0.0  # moving only: constant speed along the polyline, > 0
    loop: bool = False  # moving only: back to the first waypoint and again, else stop at the last

    def __post_init__(self) -> None:
        _real(self, "radius_m", lo=0.01, hi=10.0)
        if (self.center_m is None) == (self.waypoints_m is None):
            got = "neither" if self.center_m is None else "both"
            raise ScenarioError(
                "center_m",
                f"give exactly one of center_m (static) or waypoints_m (moving), got {got}",
            )
        if self.center_m is not None:
            _point(self, "center_m")
            if self.speed_mps != 0.0:
                raise ScenarioError("speed_mps", "only for a moving obstacle (waypoints_m)")
            if self.loop is not False:
                raise ScenarioError("loop", "only for a moving obstacle (waypoints_m)")
            return
        waypoints = self.waypoints_m
        if isinstance(waypoints, (str, bytes)) or not isinstance(waypoints, (list, tuple)):
            raise ScenarioError("waypoints_m", f"must be a list of [x, y], got {waypoints!r}")
        if len(waypoints) < 2:
            raise ScenarioError("waypoints_m", f"needs at least 2 points, got {len(waypoints)}")
        points = tuple(_as_point(f"waypoints_m[{i}]", p) for i, p in enumerate(waypoints))
        object.__setattr__(self, "waypoints_m", points)
        _real(self, "speed_mps", lo=0.0, hi=5.0, lo_open=True)
        _boolean(self, "loop")

    @property
    def start_m(self) -> tuple[float, float]:
        """Where the obstacle is at t = 0."""
        if self.center_m is not None:
            return self.center_m
        assert self.waypoints_m is not None
        return self.waypoints_m[0]

    def _start_field(self) -> str:
        return "center_m" if self.center_m is not None else "waypoints_m[0]"


@dataclass(frozen=True)
class Arena:
    """Optional rectangular walls."""

    min_m: tuple[float, float]
    max_m: tuple[float, float]

    def __post_init__(self) -> None:
        lo = _point(self, "min_m")
        hi = _point(self, "max_m")
        for axis in (0, 1):
            if not lo[axis] < hi[axis]:
                raise ScenarioError(
                    f"max_m[{axis}]",
                    f"must be > min_m[{axis}] = {_fmt(lo[axis])}, got {_fmt(hi[axis])}",
                )

    def contains(self, point_m: tuple[float, float], *, radius_m: float) -> bool:
        """Whether a disc of ``radius_m`` at ``point_m`` lies inside the walls."""
        return all(
            self.min_m[a] + radius_m <= point_m[a] <= self.max_m[a] - radius_m for a in (0, 1)
        )


@dataclass(frozen=True, kw_only=True)
class Scenario:
    name: str  # letters, digits, "_", "-", "."; names the run folder
    mode: str  # one of MODES
    duration_s: float  # simulated time of the run
    seed: int = 0  # random layout, lidar noise and dropout
    timing: Timing = field(default_factory=Timing)
    robot: RobotSpec = field(default_factory=RobotSpec)
    lidar: LidarSpec = field(default_factory=LidarSpec)
    goal: GoalSpec = field(default_factory=GoalSpec)
    # Provenance only: how ``robots`` were generated. Not compared, so a scenario equals its
    # resolved (explicit) form.
    layout: Layout = field(default_factory=lambda: Layout(kind="explicit"), compare=False)
    robots: tuple[RobotPlan, ...]  # resolved starts and goals, robot id = index
    obstacles: tuple[ObstacleSpec, ...] = ()
    arena: Arena | None = None
    control: ControlConfig = field(default_factory=ControlConfig)

    def __post_init__(self) -> None:
        name = _string(self, "name")
        if not _NAME_RE.fullmatch(name):
            raise ScenarioError(
                "name",
                f"must be 1-64 letters, digits, '_', '-', '.' (starting with a letter or digit), "
                f"got {name!r}",
            )
        _string(self, "mode", choices=MODES)
        duration_s = _real(self, "duration_s", lo=0.0, hi=3600.0, lo_open=True)
        _integer(self, "seed", lo=0)
        for name_, cls in (
            ("timing", Timing),
            ("robot", RobotSpec),
            ("lidar", LidarSpec),
            ("goal", GoalSpec),
            ("layout", Layout),
            ("control", ControlConfig),
        ):
            if not isinstance(getattr(self, name_), cls):
                raise ScenarioError(name_, f"must be a {cls.__name__}")
        if self.arena is not None and not isinstance(self.arena, Arena):
            raise ScenarioError("arena", "must be an Arena or None")
        window_s = self.goal.deadlock_window_s
        if window_s > duration_s:
            raise ScenarioError(
                "goal.deadlock_window_s",
                f"must be ≤ duration_s = {_fmt(duration_s)}, got {_fmt(window_s)}",
            )
        object.__setattr__(self, "robots", tuple(self.robots))
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        self._check_robots()
        self._check_obstacles()

    def _check_robots(self) -> None:
        robots = self.robots
        if not 1 <= len(robots) <= MAX_ROBOTS:
            raise ScenarioError("robots", f"need 1 to {MAX_ROBOTS} robots, got {len(robots)}")
        for i, plan in enumerate(robots):
            if not isinstance(plan, RobotPlan):
                raise ScenarioError(f"robots[{i}]", f"must be a RobotPlan, got {plan!r}")
        layout = self.layout
        if layout.n is not None and layout.n != len(robots):
            raise ScenarioError(
                "layout.n", f"is {layout.n} but there are {len(robots)} [[robots]] tables"
            )
        # Which file entry to blame for a bad start or goal of a generated layout.
        hint = (
            ""
            if layout.kind == "explicit"
            else f" (generated by layout kind {layout.kind!r}: change the layout)"
        )
        radius_m = self.robot.radius_m
        if layout.kind == "random":
            assert layout.min_spacing_m is not None
            if layout.min_spacing_m < 2.0 * radius_m:
                raise ScenarioError(
                    "layout.min_spacing_m",
                    f"must be ≥ 2·robot.radius_m = {_fmt(2.0 * radius_m)} so that robots do not "
                    f"start overlapping, got {_fmt(layout.min_spacing_m)}",
                )
        for what, points in (
            ("start", [(p.start.x_m, p.start.y_m) for p in robots]),
            ("goal", [p.goal_m for p in robots]),
        ):
            pair = _closest_pair_below(points, 2.0 * radius_m)
            if pair is not None:
                i, j, d = pair
                raise ScenarioError(
                    f"robots[{j}].{what}",
                    f"overlaps robots[{i}].{what}: centre distance {d:.4g} m < "
                    f"2·robot.radius_m = {_fmt(2.0 * radius_m)} m{hint}",
                )
        if self.arena is not None:
            for i, plan in enumerate(robots):
                for what, point in (
                    ("start", (plan.start.x_m, plan.start.y_m)),
                    ("goal", plan.goal_m),
                ):
                    if not self.arena.contains(point, radius_m=radius_m):
                        raise ScenarioError(
                            f"robots[{i}].{what}",
                            f"robot at ({_fmt(point[0])}, {_fmt(point[1])}) with radius "
                            f"{_fmt(radius_m)} m is not inside the arena "
                            f"{list(self.arena.min_m)}..{list(self.arena.max_m)}{hint}",
                        )

    def _check_obstacles(self) -> None:
        for k, obstacle in enumerate(self.obstacles):
            if not isinstance(obstacle, ObstacleSpec):
                raise ScenarioError(f"obstacles[{k}]", f"must be an ObstacleSpec, got {obstacle!r}")
            where = f"obstacles[{k}].{obstacle._start_field()}"
            ox, oy = obstacle.start_m
            reach_m = obstacle.radius_m + self.robot.radius_m
            for i, plan in enumerate(self.robots):
                d = math.hypot(plan.start.x_m - ox, plan.start.y_m - oy)
                if d < reach_m:
                    raise ScenarioError(
                        where,
                        f"starts overlapping robots[{i}]: centre distance {d:.4g} m < "
                        f"obstacle radius + robot.radius_m = {_fmt(reach_m)} m",
                    )
            if self.arena is not None:
                if obstacle.center_m is not None:
                    path = [("center_m", obstacle.center_m)]
                else:
                    assert obstacle.waypoints_m is not None
                    path = [(f"waypoints_m[{w}]", p) for w, p in enumerate(obstacle.waypoints_m)]
                for name, point in path:
                    if not self.arena.contains(point, radius_m=obstacle.radius_m):
                        raise ScenarioError(
                            f"obstacles[{k}].{name}",
                            f"obstacle of radius {_fmt(obstacle.radius_m)} m at "
                            f"({_fmt(point[0])}, {_fmt(point[1])}) is not inside the arena",
                        )


def _closest_pair_below(
    points: list[tuple[float, float]], min_distance_m: float
) -> tuple[int, int, float] | None:
    """The first pair (i < j, ordered by j then i) closer than ``min_distance_m``, or None."""
    if len(points) < 2:
        return None
    d = pair_distances_m(np.asarray(points, dtype=float))
    close = np.argwhere(np.tril(d < min_distance_m, k=-1))  # rows (j, i) with i < j, sorted
    if close.size == 0:
        return None
    j, i = (int(v) for v in close[0])
    return i, j, float(d[j, i])


# --------------------------------------------------------------------------------------------
# Layout resolution
# --------------------------------------------------------------------------------------------


def _resolve_circle(layout: Layout) -> tuple[RobotPlan, ...]:
    assert layout.n is not None and layout.radius_m is not None
    assert layout.center_m is not None and layout.angle_offset_rad is not None
    cx, cy = layout.center_m
    plans = []
    for i in range(layout.n):
        phi = 2.0 * math.pi * i / layout.n + layout.angle_offset_rad
        x = cx + layout.radius_m * math.cos(phi)
        y = cy + layout.radius_m * math.sin(phi)
        heading = math.atan2(cy - y, cx - x)  # towards the centre, in (-π, π]
        plans.append(
            RobotPlan(
                start=Pose2(x_m=x, y_m=y, theta_rad=heading),
                goal_x_m=2.0 * cx - x,  # diametrically opposite
                goal_y_m=2.0 * cy - y,
            )
        )
    return tuple(plans)


def _sample_spaced(
    rng: np.random.Generator, *, layout: Layout, what: str
) -> list[tuple[float, float]]:
    """n points uniform in the layout's box, pairwise ≥ min_spacing_m, by rejection sampling."""
    assert layout.n is not None and layout.min_spacing_m is not None
    assert layout.area_min_m is not None and layout.area_max_m is not None
    lo = np.asarray(layout.area_min_m)
    hi = np.asarray(layout.area_max_m)
    accepted = np.empty((layout.n, 2))
    count = 0
    for _ in range(RANDOM_TRIES_PER_ROBOT * layout.n):
        candidate = rng.uniform(lo, hi)
        if count == 0 or np.min(np.hypot(*(accepted[:count] - candidate).T)) >= (
            layout.min_spacing_m
        ):
            accepted[count] = candidate
            count += 1
            if count == layout.n:
                return [(float(x), float(y)) for x, y in accepted]
    raise ScenarioError(
        "min_spacing_m",
        f"could not place {layout.n} {what} pairwise ≥ {_fmt(layout.min_spacing_m)} m apart in "
        f"the area {list(layout.area_min_m)}..{list(layout.area_max_m)} "
        f"({RANDOM_TRIES_PER_ROBOT * layout.n} tries, {count} placed): enlarge the area, or "
        f"reduce n or min_spacing_m",
    )


def _resolve_random(layout: Layout, *, seed: int) -> tuple[RobotPlan, ...]:
    rng = np.random.default_rng(seed)
    starts = _sample_spaced(rng, layout=layout, what="starts")
    goals = _sample_spaced(rng, layout=layout, what="goals")
    return tuple(
        RobotPlan(
            start=Pose2(x_m=sx, y_m=sy, theta_rad=math.atan2(gy - sy, gx - sx)),
            goal_x_m=gx,
            goal_y_m=gy,
        )
        for (sx, sy), (gx, gy) in zip(starts, goals, strict=True)
    )


# --------------------------------------------------------------------------------------------
# Parsing TOML tables
# --------------------------------------------------------------------------------------------


@contextmanager
def _within(prefix: str) -> Iterator[None]:
    """Prefix the field of any ScenarioError raised inside with ``prefix``."""
    try:
        yield
    except ScenarioError as error:
        raise error.within(prefix) from error


def _table(value: object, path: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ScenarioError(path, f"must be a table, got {_type_name(value)}")
    for key in value:
        if not isinstance(key, str):
            raise ScenarioError(path, f"keys must be strings, got {key!r}")
    return value


def _array_of_tables(value: object, path: str) -> list[Mapping[str, Any]]:
    if not isinstance(value, (list, tuple)):
        raise ScenarioError(path, f"must be an array of tables ([[{path}]]), got {value!r}")
    return [_table(item, f"{path}[{i}]") for i, item in enumerate(value)]


def _check_keys(
    table: Mapping[str, Any], *, known: list[str], required: list[str], path: str
) -> None:
    def dotted(key: str) -> str:
        return f"{path}.{key}" if path else key

    for key in table:
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            advice = f"did you mean {close[0]!r}?" if close else f"known: {known}"
            raise ScenarioError(dotted(key), f"unknown field ({advice})")
    for key in required:
        if key not in table:
            raise ScenarioError(dotted(key), "required field is missing")


def _build_flat(cls: Any, table: object, path: str) -> Any:
    """A dataclass whose fields are exactly the keys of one TOML table."""
    table = _table(table, path)
    known = [f.name for f in fields(cls)]
    required = [
        f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING
    ]
    _check_keys(table, known=known, required=required, path=path)
    with _within(path):
        return cls(**table)


def _build_robot_plan(table: Mapping[str, Any], path: str) -> RobotPlan:
    _check_keys(table, known=["start", "goal"], required=["start", "goal"], path=path)
    start = _build_flat(Pose2, table["start"], f"{path}.start")
    goal = _table(table["goal"], f"{path}.goal")
    _check_keys(goal, known=["x_m", "y_m"], required=["x_m", "y_m"], path=f"{path}.goal")
    with _within(path):
        return RobotPlan(start=start, goal_x_m=goal["x_m"], goal_y_m=goal["y_m"])


def build_control(value: object) -> ControlConfig:
    """A scenario's ``[control]`` table as a :class:`ControlConfig`; ScenarioError naming the
    field when a value is wrong (also used for ``swarm bench --control``)."""
    table = _table(value, "control")
    defaults = ControlConfig()
    for key, item in table.items():
        # ControlConfig's own checks accept bool as an int; a bool is never a number here.
        default = getattr(defaults, key, None)
        number = isinstance(default, (int, float)) and not isinstance(default, bool)
        if isinstance(item, bool) and number:
            raise ScenarioError(f"control.{key}", f"must be a number, got {_type_name(item)}")
    try:
        return ControlConfig.from_mapping(dict(table))
    except ConfigError as error:
        dotted, _, reason = str(error).partition(": ")
        raise ScenarioError(dotted, reason or str(error)) from error


_TOP_LEVEL = [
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
    "control",
]
_TOP_REQUIRED = ["name", "mode", "duration_s", "layout"]


def parse_scenario(table: Mapping[str, Any], *, source: str = "<table>") -> Scenario:
    """Validate an already-parsed TOML document and resolve its layout.

    ``source`` (the file path, usually) prefixes every error message.
    """
    try:
        return _parse(table)
    except ScenarioError as error:
        raise error.located(source) from error


def _parse(table: Mapping[str, Any]) -> Scenario:
    table = _table(table, "")
    _check_keys(table, known=_TOP_LEVEL, required=_TOP_REQUIRED, path="")
    robot = _build_flat(RobotSpec, table.get("robot", {}), "robot")
    layout = _build_flat(Layout, table["layout"], "layout")
    seed = table.get("seed", 0)
    if layout.kind == "explicit":
        if "robots" not in table:
            raise ScenarioError("robots", "layout kind 'explicit' needs [[robots]] tables")
        robots = tuple(
            _build_robot_plan(item, f"robots[{i}]")
            for i, item in enumerate(_array_of_tables(table["robots"], "robots"))
        )
    else:
        if "robots" in table:
            raise ScenarioError(
                "robots", f"[[robots]] only go with layout kind 'explicit', not {layout.kind!r}"
            )
        seed = _as_integer("seed", seed, lo=0)  # needed before Scenario checks it
        with _within("layout"):
            robots = layout.resolve(seed=seed)
    obstacles = tuple(
        _build_flat(ObstacleSpec, item, f"obstacles[{i}]")
        for i, item in enumerate(_array_of_tables(table.get("obstacles", []), "obstacles"))
    )
    arena = _build_flat(Arena, table["arena"], "arena") if "arena" in table else None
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
        obstacles=obstacles,
        arena=arena,
        control=build_control(table.get("control", {})),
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
) -> Scenario:
    """Read, override, validate and resolve a scenario.

    ``n``, ``mode`` and ``seed`` replace ``layout.n``, ``mode`` and ``seed`` of the file before
    validation (the CLI's ``--n/--mode/--seed``); ``n`` is refused for an explicit layout.
    """
    path = scenario_path(name_or_path)
    source = str(path)
    try:
        with path.open("rb") as file:
            table = tomllib.load(file)
    except OSError as error:
        raise ScenarioError(
            "", f"cannot read scenario: {error.strerror or error}", source=source
        ) from error
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError("", f"invalid TOML: {error}", source=source) from error
    try:
        table = _apply_overrides(table, n=n, mode=mode, seed=seed)
    except ScenarioError as error:
        raise error.located(source) from error
    return parse_scenario(table, source=source)


def _apply_overrides(
    table: dict[str, Any], *, n: int | None, mode: str | None, seed: int | None
) -> dict[str, Any]:
    table = dict(table)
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


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    """The resolved scenario as a TOML-compatible table (layout kind ``"explicit"``)."""

    def flat(obj: Any) -> dict[str, Any]:
        out = {}
        for f in fields(obj):
            value = getattr(obj, f.name)
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    table: dict[str, Any] = {
        "name": scenario.name,
        "mode": scenario.mode,
        "duration_s": scenario.duration_s,
        "seed": scenario.seed,
        "timing": flat(scenario.timing),
        "robot": flat(scenario.robot),
        "lidar": flat(scenario.lidar),
        "goal": flat(scenario.goal),
        "layout": {"kind": "explicit", "n": len(scenario.robots)},
        "robots": [
            {
                "start": flat(plan.start),
                "goal": {"x_m": plan.goal_x_m, "y_m": plan.goal_y_m},
            }
            for plan in scenario.robots
        ],
    }
    obstacles = []
    for obstacle in scenario.obstacles:
        if obstacle.center_m is not None:
            obstacles.append({"radius_m": obstacle.radius_m, "center_m": list(obstacle.center_m)})
        else:
            assert obstacle.waypoints_m is not None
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
        table["arena"] = flat(scenario.arena)
    table["control"] = flat(scenario.control)
    return table

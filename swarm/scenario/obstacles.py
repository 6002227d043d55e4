"""The ``[[obstacles]]`` tables: scripted discs, static or moving, one class each.

:func:`obstacle_from_table` picks the class from the keys (``center_m`` → static,
``waypoints_m`` → moving). Both answer :attr:`path_m` (the points the disc visits, one for a
static disc), :attr:`speed_mps`, :attr:`loop` and :attr:`start_m`, which is what the simulator
and the dashboards read.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import MISSING, dataclass, fields
from typing import Any

from swarm.config.validate import (
    ConfigError,
    bool_field,
    check_keys,
    check_point,
    point_field,
    real_field,
)
from swarm.scenario.specs import COORD_LIMIT_M


@dataclass(frozen=True)
class StaticObstacle:
    """A disc standing at ``center_m``."""

    radius_m: float
    center_m: tuple[float, float]  # static obstacle: where it stands

    def __post_init__(self) -> None:
        real_field(self, "radius_m", lo=0.01, hi=10.0)
        point_field(self, "center_m", limit=COORD_LIMIT_M)

    @property
    def path_m(self) -> tuple[tuple[float, float], ...]:
        return (self.center_m,)

    @property
    def speed_mps(self) -> float:
        return 0.0

    @property
    def loop(self) -> bool:
        return False

    @property
    def start_m(self) -> tuple[float, float]:
        """Where the obstacle is at t = 0."""
        return self.center_m

    @property
    def start_field(self) -> str:
        """The file entry that places it at t = 0 (for error messages)."""
        return "center_m"

    @property
    def rest_m(self) -> tuple[float, float] | None:
        """Where it stands for good once it has stopped (None: it never stops)."""
        return self.center_m

    @property
    def rest_field(self) -> str:
        return "center_m"


@dataclass(frozen=True)
class MovingObstacle:
    """A disc moving along the polyline ``waypoints_m`` at a constant speed."""

    radius_m: float
    waypoints_m: tuple[tuple[float, float], ...]  # ≥ 2 points
    speed_mps: float  # constant speed along the polyline
    loop: bool = False  # back to the first waypoint and again, else stop at the last

    def __post_init__(self) -> None:
        real_field(self, "radius_m", lo=0.01, hi=10.0)
        waypoints = self.waypoints_m
        if isinstance(waypoints, (str, bytes)) or not isinstance(waypoints, (list, tuple)):
            raise ConfigError("waypoints_m", f"must be a list of [x, y], got {waypoints!r}")
        if len(waypoints) < 2:
            raise ConfigError("waypoints_m", f"needs at least 2 points, got {len(waypoints)}")
        points = tuple(
            check_point(f"waypoints_m[{i}]", p, limit=COORD_LIMIT_M)
            for i, p in enumerate(waypoints)
        )
        object.__setattr__(self, "waypoints_m", points)
        real_field(self, "speed_mps", lo=0.0, hi=5.0, lo_open=True)
        bool_field(self, "loop")

    @property
    def path_m(self) -> tuple[tuple[float, float], ...]:
        return self.waypoints_m

    @property
    def start_m(self) -> tuple[float, float]:
        """Where the obstacle is at t = 0."""
        return self.waypoints_m[0]

    @property
    def start_field(self) -> str:
        return "waypoints_m[0]"

    @property
    def rest_m(self) -> tuple[float, float] | None:
        """The last waypoint, where a non-looping obstacle stops for good; None for a loop."""
        return None if self.loop else self.waypoints_m[-1]

    @property
    def rest_field(self) -> str:
        return f"waypoints_m[{len(self.waypoints_m) - 1}]"


Obstacle = StaticObstacle | MovingObstacle
_MOVING_ONLY = ("waypoints_m", "speed_mps", "loop")


def obstacle_from_table(table: Mapping[str, Any]) -> Obstacle:
    """A static obstacle if the table has ``center_m``, a moving one if ``waypoints_m``."""
    static, moving = "center_m" in table, "waypoints_m" in table
    if static == moving:
        raise ConfigError(
            "center_m",
            "give exactly one of center_m (static) or waypoints_m (moving), "
            f"got {'both' if static else 'neither'}",
        )
    if static:
        for key in _MOVING_ONLY:
            if key in table:
                raise ConfigError(key, "only for a moving obstacle (waypoints_m)")
    cls: type[StaticObstacle] | type[MovingObstacle] = StaticObstacle if static else MovingObstacle
    check_keys(
        table,
        known=[f.name for f in fields(cls)],
        required=[f.name for f in fields(cls) if f.default is MISSING],
        path="",
    )
    return cls(**table)

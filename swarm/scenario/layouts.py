"""The ``[layout]`` table: how the starts and goals are generated, one class per ``kind``.

:func:`layout_from_table` picks the class from ``kind``; each class holds only its own fields,
so a field another kind uses is rejected by name as unknown. :meth:`resolve` expands a circle or
random layout into the robots' plans; an explicit layout's plans are the file's ``[[robots]]``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, ClassVar

import numpy as np

from swarm.config.validate import (
    ConfigError,
    check_keys,
    check_string,
    fmt,
    integer_field,
    point_field,
    real_field,
)
from swarm.scenario.specs import (
    ANGLE_LIMIT_RAD,
    COORD_LIMIT_M,
    MAX_ROBOTS,
    RobotPlan,
    StartPose,
    box_fields,
)

RANDOM_TRIES_PER_ROBOT = 1000  # rejection sampling budget of the random layout, per point


@dataclass(frozen=True, kw_only=True)
class CircleLayout:
    """Robot i starts at angle 2πi/n + angle_offset_rad on the circle, its goal directly across."""

    KIND: ClassVar[str] = "circle"
    kind: str = field(default="circle", init=False)  # "circle" | "random" | "explicit"
    n: int  # number of robots (optional for explicit: must match [[robots]])
    radius_m: float  # circle: radius of the circle the robots start on
    center_m: tuple[float, float] = (0.0, 0.0)  # circle: its centre, and the swarm's
    angle_offset_rad: float = 0.0  # circle: robot i starts at angle 2πi/n + angle_offset_rad

    def __post_init__(self) -> None:
        integer_field(self, "n", lo=1, hi=MAX_ROBOTS)
        real_field(self, "radius_m", lo=0.0, hi=100.0, lo_open=True)
        point_field(self, "center_m", limit=COORD_LIMIT_M)
        real_field(self, "angle_offset_rad", lo=-ANGLE_LIMIT_RAD, hi=ANGLE_LIMIT_RAD)

    def resolve(self, *, seed: int) -> tuple[RobotPlan, ...]:
        """The plans on the circle (``seed`` is unused: a circle is deterministic)."""
        cx, cy = self.center_m
        plans = []
        for i in range(self.n):
            phi = 2.0 * math.pi * i / self.n + self.angle_offset_rad
            x = cx + self.radius_m * math.cos(phi)
            y = cy + self.radius_m * math.sin(phi)
            heading = math.atan2(cy - y, cx - x)  # towards the centre, in (-π, π]
            plans.append(
                RobotPlan(
                    start=StartPose(x_m=x, y_m=y, theta_rad=heading),
                    goal_x_m=2.0 * cx - x,  # diametrically opposite
                    goal_y_m=2.0 * cy - y,
                )
            )
        return tuple(plans)


@dataclass(frozen=True, kw_only=True)
class RandomLayout:
    """Starts and goals uniform in the box, each set pairwise ≥ min_spacing_m apart."""

    KIND: ClassVar[str] = "random"
    kind: str = field(default="random", init=False)
    n: int
    area_min_m: tuple[float, float]
    area_max_m: tuple[float, float]
    min_spacing_m: float

    def __post_init__(self) -> None:
        integer_field(self, "n", lo=1, hi=MAX_ROBOTS)
        box_fields(self, "area_min_m", "area_max_m")
        real_field(self, "min_spacing_m", lo=0.0, hi=100.0, lo_open=True)

    def resolve(self, *, seed: int) -> tuple[RobotPlan, ...]:
        """Starts then goals drawn from ``seed``; each robot faces its goal."""
        rng = np.random.default_rng(seed)
        starts = self._sample_spaced(rng, what="starts")
        goals = self._sample_spaced(rng, what="goals")
        return tuple(
            RobotPlan(
                start=StartPose(x_m=sx, y_m=sy, theta_rad=math.atan2(gy - sy, gx - sx)),
                goal_x_m=gx,
                goal_y_m=gy,
            )
            for (sx, sy), (gx, gy) in zip(starts, goals, strict=True)
        )

    def _sample_spaced(self, rng: np.random.Generator, *, what: str) -> list[tuple[float, float]]:
        """n points uniform in the box, pairwise ≥ min_spacing_m, by rejection sampling."""
        lo = np.asarray(self.area_min_m)
        hi = np.asarray(self.area_max_m)
        accepted = np.empty((self.n, 2))
        count = 0
        for _ in range(RANDOM_TRIES_PER_ROBOT * self.n):
            candidate = rng.uniform(lo, hi)
            if count == 0 or np.min(np.hypot(*(accepted[:count] - candidate).T)) >= (
                self.min_spacing_m
            ):
                accepted[count] = candidate
                count += 1
                if count == self.n:
                    return [(float(x), float(y)) for x, y in accepted]
        raise ConfigError(
            "min_spacing_m",
            f"could not place {self.n} {what} pairwise ≥ {fmt(self.min_spacing_m)} m apart in "
            f"the area {list(self.area_min_m)}..{list(self.area_max_m)} "
            f"({RANDOM_TRIES_PER_ROBOT * self.n} tries, {count} placed): enlarge the area, or "
            f"reduce n or min_spacing_m",
        )


@dataclass(frozen=True, kw_only=True)
class ExplicitLayout:
    """The robots are the file's ``[[robots]]`` tables; ``n``, if given, must be their number."""

    KIND: ClassVar[str] = "explicit"
    kind: str = field(default="explicit", init=False)
    n: int | None = None

    def __post_init__(self) -> None:
        if self.n is not None:
            integer_field(self, "n", lo=1, hi=MAX_ROBOTS)

    def resolve(self, *, seed: int) -> tuple[RobotPlan, ...]:
        raise ConfigError("kind", "an explicit layout lists its robots in [[robots]]")


Layout = CircleLayout | RandomLayout | ExplicitLayout
LAYOUTS: dict[str, type[CircleLayout] | type[RandomLayout] | type[ExplicitLayout]] = {
    cls.KIND: cls for cls in (CircleLayout, RandomLayout, ExplicitLayout)
}
LAYOUT_KINDS = tuple(LAYOUTS)


def layout_fields(kind: str) -> tuple[list[str], list[str]]:
    """The keys a layout of ``kind`` takes besides ``kind``: (required, optional)."""
    required: list[str] = []
    optional: list[str] = []
    for f in fields(LAYOUTS[kind]):
        if f.init:
            (required if f.default is MISSING else optional).append(f.name)
    return required, optional


def layout_from_table(table: Mapping[str, Any]) -> Layout:
    """The layout class named by ``kind``, built from the other keys; errors name the key."""
    if "kind" not in table:
        raise ConfigError("kind", "required field is missing")
    kind = check_string("kind", table["kind"], choices=LAYOUT_KINDS)
    required, optional = layout_fields(kind)
    known = ["kind", *required, *optional]
    others = {k for other in LAYOUT_KINDS for part in layout_fields(other) for k in part}
    for key in table:
        if key not in known and key in others:
            raise ConfigError(key, f"is not used by layout kind {kind!r}; remove it")
    check_keys(table, known=known, path="")
    for key in required:
        if key not in table:
            raise ConfigError(key, f"required for layout kind {kind!r}")
    arguments = {k: v for k, v in table.items() if k != "kind"}
    return LAYOUTS[kind](**arguments)

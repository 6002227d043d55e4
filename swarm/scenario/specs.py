"""The scenario's simple tables (``[timing]``, ``[robot]``, ``[lidar]``, ``[goal]``, ``[arena]``,
one robot's start and goal) and the limits every table shares.

Every field carries its unit in its name and is range checked in ``__post_init__`` with the
validators of :mod:`swarm.config.validate`; an error names the field within its table
(``v_max_mps``) and the loader adds the table (``robot.v_max_mps``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from swarm.config.validate import (
    ConfigError,
    check_real,
    fmt,
    integer_field,
    point_field,
    real_field,
    type_name,
)

MAX_ROBOTS = 1000  # `swarm bench world` simulates a thousand (issue 23)
COORD_LIMIT_M = 1000.0  # |x|, |y| bound on every position: catches mm-for-m slips
ANGLE_LIMIT_RAD = 2.0 * math.pi  # |θ| bound on every angle given in a file

# A scenario's error is the one configuration error type: it names the dotted field and the
# reason as attributes, and the file in ``source``.
ScenarioError = ConfigError


def box_fields(obj: object, lo_name: str, hi_name: str) -> None:
    """Two corner fields of an axis-aligned box: points, the upper one above the lower on both
    axes."""
    lo = point_field(obj, lo_name, limit=COORD_LIMIT_M)
    hi = point_field(obj, hi_name, limit=COORD_LIMIT_M)
    for axis in (0, 1):
        if not lo[axis] < hi[axis]:
            raise ConfigError(
                f"{hi_name}[{axis}]",
                f"must be > {lo_name}[{axis}] = {fmt(lo[axis])}, got {fmt(hi[axis])}",
            )


@dataclass(frozen=True)
class Timing:
    control_hz: float = 50.0  # world tick and agent control rate
    lidar_hz: float = 10.0  # scan rate; control_hz must be an integer multiple of it

    def __post_init__(self) -> None:
        control_hz = real_field(self, "control_hz", lo=1.0, hi=1000.0)
        lidar_hz = real_field(self, "lidar_hz", lo=0.0, hi=1000.0, lo_open=True)
        if lidar_hz > control_hz:
            raise ConfigError(
                "lidar_hz",
                f"must be ≤ control_hz = {fmt(control_hz)} (one scan per tick at most), "
                f"got {fmt(lidar_hz)}",
            )
        ratio = control_hz / lidar_hz
        # The lockstep world emits a scan every k-th tick; a fractional k would jitter.
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ConfigError(
                "lidar_hz",
                f"control_hz / lidar_hz must be a whole number of ticks, got "
                f"{fmt(control_hz)} / {fmt(lidar_hz)} = {ratio:.6g}",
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
        real_field(self, "radius_m", lo=0.01, hi=2.0)
        real_field(self, "safety_margin_m", lo=0.0, hi=2.0)
        real_field(self, "v_max_mps", lo=0.0, hi=5.0, lo_open=True)
        real_field(self, "omega_max_radps", lo=0.0, hi=20.0, lo_open=True)
        real_field(self, "accel_max_mps2", lo=0.0, hi=20.0, lo_open=True)


@dataclass(frozen=True)
class LidarSpec:
    beams: int = 360  # beams per scan, evenly spread over 360°
    range_min_m: float = 0.12  # returns closer than this are dropped (inf)
    range_max_m: float = 3.5  # no return beyond this (inf)
    noise_std_m: float = 0.01  # Gaussian range noise, standard deviation
    dropout_prob: float = 0.0  # probability that a beam returns nothing

    def __post_init__(self) -> None:
        integer_field(self, "beams", lo=8, hi=4096)
        range_min_m = real_field(self, "range_min_m", lo=0.0, hi=10.0)
        range_max_m = real_field(self, "range_max_m", lo=0.0, hi=100.0, lo_open=True)
        if not range_min_m < range_max_m:
            raise ConfigError(
                "range_max_m",
                f"must be > range_min_m = {fmt(range_min_m)}, got {fmt(range_max_m)}",
            )
        real_field(self, "noise_std_m", lo=0.0, hi=1.0)
        real_field(self, "dropout_prob", lo=0.0, hi=1.0, hi_open=True)


@dataclass(frozen=True)
class GoalSpec:
    tolerance_m: float = 0.05  # a robot within this distance of its goal has reached it
    # A robot that has not reached and stayed stationary for this long at the end of the run
    # counts as a deadlock (our addition to the lab's schema).
    deadlock_window_s: float = 10.0

    def __post_init__(self) -> None:
        real_field(self, "tolerance_m", lo=0.0, hi=10.0, lo_open=True)
        real_field(self, "deadlock_window_s", lo=0.0, hi=3600.0, lo_open=True)


@dataclass(frozen=True)
class StartPose:
    """A robot's start pose as the scenario file gives it, validated; the frame transform
    itself is :class:`swarm.geometry.Pose2`."""

    x_m: float
    y_m: float
    theta_rad: float  # heading, counter-clockwise from world x

    def __post_init__(self) -> None:
        real_field(self, "x_m", lo=-COORD_LIMIT_M, hi=COORD_LIMIT_M)
        real_field(self, "y_m", lo=-COORD_LIMIT_M, hi=COORD_LIMIT_M)
        real_field(self, "theta_rad", lo=-ANGLE_LIMIT_RAD, hi=ANGLE_LIMIT_RAD)


@dataclass(frozen=True)
class RobotPlan:
    """One robot's start pose and goal position (``[[robots]]`` in the file)."""

    start: StartPose
    goal_x_m: float
    goal_y_m: float

    def __post_init__(self) -> None:
        if not isinstance(self.start, StartPose):
            raise ConfigError("start", f"must be a StartPose, got {type_name(self.start)}")
        # In the file these are goal = {x_m, y_m}; name the errors that way.
        for axis in ("x_m", "y_m"):
            value = check_real(
                f"goal.{axis}", getattr(self, f"goal_{axis}"), lo=-COORD_LIMIT_M, hi=COORD_LIMIT_M
            )
            object.__setattr__(self, f"goal_{axis}", value)

    @property
    def goal_m(self) -> tuple[float, float]:
        return (self.goal_x_m, self.goal_y_m)


@dataclass(frozen=True)
class Arena:
    """Optional rectangular walls."""

    min_m: tuple[float, float]
    max_m: tuple[float, float]

    def __post_init__(self) -> None:
        box_fields(self, "min_m", "max_m")

    def contains(self, point_m: tuple[float, float], *, radius_m: float) -> bool:
        """Whether a disc of ``radius_m`` at ``point_m`` lies inside the walls."""
        return all(
            self.min_m[a] + radius_m <= point_m[a] <= self.max_m[a] - radius_m for a in (0, 1)
        )

"""The whole scenario: :class:`Scenario`, its tables, and the checks that span tables.

The checks that span tables ask whether a safe controller can do the job at all. The barriers
keep a robot ``robot.radius_m + safety_margin_m`` beyond contact with every other robot,
obstacle and wall: a start inside that distance violates the barrier from tick 0, so starts
must keep it. A goal only needs to be reachable within ``goal.tolerance_m`` while the barrier
holds, so goals must keep that distance less the tolerance, and never less than contact: two
robots' goals, a goal and an obstacle that stands there for good (static, or a moving one that
stops on its last waypoint), a goal and the walls. A looping obstacle, or one that only
passes over a goal or a start later, is traffic the robots wait for, not an error.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field

import numpy as np

from swarm.config.baselines import OrcaConfig, RobotariumConfig
from swarm.config.control import ControlConfig
from swarm.config.perception import PerceptionConfig
from swarm.config.realism import RealismConfig
from swarm.config.validate import ConfigError, fmt, integer_field, real_field, string_field
from swarm.modes import MODE_NAMES
from swarm.scenario.layouts import ExplicitLayout, Layout, RandomLayout
from swarm.scenario.obstacles import MovingObstacle, Obstacle, StaticObstacle
from swarm.scenario.specs import (
    MAX_ROBOTS,
    Arena,
    GoalSpec,
    LidarSpec,
    RobotPlan,
    RobotSpec,
    Timing,
)

_NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")  # names become run-folder names


@dataclass(frozen=True, kw_only=True)
class Scenario:
    name: str  # letters, digits, "_", "-", "."; names the run folder
    mode: str  # one of swarm.modes.MODE_NAMES
    duration_s: float  # simulated time of the run
    seed: int = 0  # random layout, lidar noise and dropout
    timing: Timing = field(default_factory=Timing)
    robot: RobotSpec = field(default_factory=RobotSpec)
    lidar: LidarSpec = field(default_factory=LidarSpec)
    goal: GoalSpec = field(default_factory=GoalSpec)
    # Provenance only: how ``robots`` were generated. Not compared, so a scenario equals its
    # resolved (explicit) form.
    layout: Layout = field(default_factory=ExplicitLayout, compare=False)
    robots: tuple[RobotPlan, ...]  # resolved starts and goals, robot id = index
    obstacles: tuple[Obstacle, ...] = ()
    arena: Arena | None = None
    control: ControlConfig = field(default_factory=ControlConfig)
    # Mode vision's perception; its robot_radius_m is always robot.radius_m.
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    robotarium: RobotariumConfig = field(default_factory=RobotariumConfig)  # mode robotarium
    orca: OrcaConfig = field(default_factory=OrcaConfig)  # mode orca
    # Real-robot imperfections the world applies (off by default); its LIDAR rate, when set,
    # is the scan rate: ``timing.lidar_hz`` follows it.
    realism: RealismConfig = field(default_factory=RealismConfig)

    def __post_init__(self) -> None:
        name = string_field(self, "name")
        if not _NAME_RE.fullmatch(name):
            raise ConfigError(
                "name",
                f"must be 1-64 letters, digits, '_', '-', '.' (starting with a letter or digit), "
                f"got {name!r}",
            )
        string_field(self, "mode", choices=MODE_NAMES)
        duration_s = real_field(self, "duration_s", lo=0.0, hi=3600.0, lo_open=True)
        integer_field(self, "seed", lo=0)
        self._check_types()
        lidar_hz = self.realism.lidar_hz
        if lidar_hz > 0.0 and lidar_hz != self.timing.lidar_hz:
            try:
                timing = dataclasses.replace(self.timing, lidar_hz=lidar_hz)
            except ConfigError as error:
                raise ConfigError("realism.lidar_hz", error.reason) from None
            object.__setattr__(self, "timing", timing)
        if self.perception.robot_radius_m != self.robot.radius_m:
            with_radius = dataclasses.replace(self.perception, robot_radius_m=self.robot.radius_m)
            object.__setattr__(self, "perception", with_radius)
        window_s = self.goal.deadlock_window_s
        if window_s > duration_s:
            raise ConfigError(
                "goal.deadlock_window_s",
                f"must be ≤ duration_s = {fmt(duration_s)}, got {fmt(window_s)}",
            )
        hold_m = self.control.goal_hold_m
        if hold_m >= self.goal.tolerance_m:  # a robot holding short of its goal never reaches it
            raise ConfigError(
                "control.goal_hold_m",
                f"must be < goal.tolerance_m = {fmt(self.goal.tolerance_m)}, got {fmt(hold_m)}",
            )
        object.__setattr__(self, "robots", tuple(self.robots))
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        self._check_robots()
        self._check_obstacles()

    def _check_types(self) -> None:
        for name_, cls in (
            ("timing", Timing),
            ("robot", RobotSpec),
            ("lidar", LidarSpec),
            ("goal", GoalSpec),
            ("layout", Layout),
            ("control", ControlConfig),
            ("perception", PerceptionConfig),
            ("robotarium", RobotariumConfig),
            ("orca", OrcaConfig),
            ("realism", RealismConfig),
        ):
            if not isinstance(getattr(self, name_), cls):
                raise ConfigError(name_, f"must be a {getattr(cls, '__name__', cls)}")
        if self.arena is not None and not isinstance(self.arena, Arena):
            raise ConfigError("arena", "must be an Arena or None")

    def _check_robots(self) -> None:
        robots = self.robots
        if not 1 <= len(robots) <= MAX_ROBOTS:
            raise ConfigError("robots", f"need 1 to {MAX_ROBOTS} robots, got {len(robots)}")
        for i, plan in enumerate(robots):
            if not isinstance(plan, RobotPlan):
                raise ConfigError(f"robots[{i}]", f"must be a RobotPlan, got {plan!r}")
        layout = self.layout
        if layout.n is not None and layout.n != len(robots):
            raise ConfigError(
                "layout.n", f"is {layout.n} but there are {len(robots)} [[robots]] tables"
            )
        # Which file entry to blame for a bad start or goal of a generated layout.
        hint = (
            ""
            if isinstance(layout, ExplicitLayout)
            else f" (generated by layout kind {layout.kind!r}: change the layout)"
        )
        radius_m = self.robot.radius_m
        start_gap_m, goal_gap_m = self._gaps_m(2.0 * radius_m)
        if isinstance(layout, RandomLayout) and layout.min_spacing_m < start_gap_m:
            raise ConfigError(
                "layout.min_spacing_m",
                f"must be ≥ 2·robot.radius_m + robot.safety_margin_m = {fmt(start_gap_m)} so "
                f"that robots do not start within each other's barrier, "
                f"got {fmt(layout.min_spacing_m)}",
            )
        for what, points, gap_m, rule in (
            (
                "start",
                [(p.start.x_m, p.start.y_m) for p in robots],
                start_gap_m,
                "2·robot.radius_m + robot.safety_margin_m (the barrier's distance)",
            ),
            (
                "goal",
                [p.goal_m for p in robots],
                goal_gap_m,
                "what lets both robots sit at their goals",
            ),
        ):
            pair = _closest_pair_below(points, gap_m)
            if pair is not None:
                i, j, d = pair
                raise ConfigError(
                    f"robots[{j}].{what}",
                    f"too close to robots[{i}].{what}: centre distance {d:.4g} m < "
                    f"{rule} = {fmt(gap_m)} m{hint}",
                )
        if self.arena is not None:
            wall_start_m, wall_goal_m = self._gaps_m(radius_m)
            for i, plan in enumerate(robots):
                for what, point, clear_m in (
                    ("start", (plan.start.x_m, plan.start.y_m), wall_start_m),
                    ("goal", plan.goal_m, wall_goal_m),
                ):
                    if not self.arena.contains(point, radius_m=clear_m):
                        raise ConfigError(
                            f"robots[{i}].{what}",
                            f"robot at ({fmt(point[0])}, {fmt(point[1])}) is not {fmt(clear_m)} m "
                            f"inside the arena {list(self.arena.min_m)}..{list(self.arena.max_m)}"
                            f" (robot.radius_m {fmt(radius_m)} m, safety margin "
                            f"{fmt(self.robot.safety_margin_m)} m){hint}",
                        )

    def _gaps_m(self, contact_m: float) -> tuple[float, float]:
        """For a centre distance of ``contact_m`` at contact: the least distance at a start
        (contact + safety margin) and at a goal (less the goal tolerance, at least contact)."""
        margin_m = self.robot.safety_margin_m
        return contact_m + margin_m, max(contact_m, contact_m + margin_m - self.goal.tolerance_m)

    def _check_obstacles(self) -> None:
        for k, obstacle in enumerate(self.obstacles):
            if not isinstance(obstacle, (StaticObstacle, MovingObstacle)):
                raise ConfigError(
                    f"obstacles[{k}]",
                    f"must be a StaticObstacle or MovingObstacle, got {obstacle!r}",
                )
            where = f"obstacles[{k}].{obstacle.start_field}"
            ox, oy = obstacle.start_m
            start_gap_m, goal_gap_m = self._gaps_m(obstacle.radius_m + self.robot.radius_m)
            for i, plan in enumerate(self.robots):
                d = math.hypot(plan.start.x_m - ox, plan.start.y_m - oy)
                if d < start_gap_m:
                    raise ConfigError(
                        where,
                        f"starts within robots[{i}]'s barrier: centre distance {d:.4g} m < "
                        f"obstacle radius + robot.radius_m + robot.safety_margin_m = "
                        f"{fmt(start_gap_m)} m",
                    )
            rest = obstacle.rest_m
            for i, plan in enumerate(self.robots if rest is not None else ()):
                assert rest is not None
                d = math.hypot(plan.goal_x_m - rest[0], plan.goal_y_m - rest[1])
                if d < goal_gap_m:
                    raise ConfigError(
                        f"robots[{i}].goal",
                        f"unreachable: obstacles[{k}] stands for good at "
                        f"{obstacle.rest_field} ({fmt(rest[0])}, {fmt(rest[1])}), centre "
                        f"distance {d:.4g} m < obstacle radius + robot.radius_m + safety margin "
                        f"- goal tolerance = {fmt(goal_gap_m)} m",
                    )
            if self.arena is None:
                continue
            names = ["center_m"] if isinstance(obstacle, StaticObstacle) else None
            for w, point in enumerate(obstacle.path_m):
                name = names[w] if names else f"waypoints_m[{w}]"
                if not self.arena.contains(point, radius_m=obstacle.radius_m):
                    raise ConfigError(
                        f"obstacles[{k}].{name}",
                        f"obstacle of radius {fmt(obstacle.radius_m)} m at "
                        f"({fmt(point[0])}, {fmt(point[1])}) is not inside the arena",
                    )


def _closest_pair_below(
    points: list[tuple[float, float]], min_distance_m: float
) -> tuple[int, int, float] | None:
    """The first pair (i < j, ordered by j then i) closer than ``min_distance_m``, or None."""
    if len(points) < 2:
        return None
    p = np.asarray(points, dtype=float)
    d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
    close = np.argwhere(np.tril(d < min_distance_m, k=-1))  # rows (j, i) with i < j, sorted
    if close.size == 0:
        return None
    j, i = (int(v) for v in close[0])
    return i, j, float(d[j, i])

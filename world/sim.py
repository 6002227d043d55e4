"""The world simulator's pure step: ``step(state, commands) -> state``.

Built once from a scenario (:class:`WorldModel`), stepped over an explicit, immutable
:class:`WorldState`. Lockstep semantics (DESIGN.md, Time): at tick k the world's state is the
state at t_k; it reports every robot's odometry (and, on lidar ticks, scans) stamped k, takes the
commands stamped k and integrates them exactly over [t_k, t_k + dt). The commands are saturated
at the robot's limits first — a real base cannot exceed them either; the summary still counts
requests beyond the limits — and a robot without a command (NaN) is stopped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from swarm.geometry import integrate_unicycle
from swarm.messages import Odom, Scan, assemble
from swarm.scenario import Scenario
from world.lidar import LidarModel, cast_scans
from world.obstacles import ObstaclePath, obstacle_radii, obstacle_states
from world.realism import Base, BaseState


@dataclass(frozen=True)
class WorldState:
    tick: int
    t_s: float
    pose: np.ndarray  # (N, 3) x_m, y_m, theta_rad
    velocity: np.ndarray  # (N, 2) v_mps, omega_radps applied over (at the end of) the last tick
    base: BaseState | None = None  # the bases' commands in flight and wheel speeds ([realism])


class WorldModel:
    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.n_robots = len(scenario.robots)
        self.dt_s = 1.0 / scenario.timing.control_hz
        self.n_ticks = round(scenario.duration_s * scenario.timing.control_hz)
        self._lidar_ratio = scenario.timing.lidar_hz / scenario.timing.control_hz
        r = scenario.robot
        self.radius_m = r.radius_m
        self.v_max_mps = r.v_max_mps
        self.omega_max_radps = r.omega_max_radps
        li = scenario.lidar
        self.lidar = LidarModel(
            beams=li.beams,
            range_min_m=li.range_min_m,
            range_max_m=li.range_max_m,
            noise_std_m=li.noise_std_m,
            dropout_prob=li.dropout_prob,
        )
        self.obstacles = tuple(
            ObstaclePath(
                radius_m=o.radius_m,
                waypoints_m=np.array(o.path_m, dtype=float),
                speed_mps=o.speed_mps,
                loop=o.loop,
            )
            for o in scenario.obstacles
        )
        self._obstacle_radii = obstacle_radii(self.obstacles)
        self.arena_min_m = None if scenario.arena is None else np.array(scenario.arena.min_m)
        self.arena_max_m = None if scenario.arena is None else np.array(scenario.arena.max_m)
        n = self.n_robots
        self._owner = np.concatenate([np.arange(n), np.full(len(self.obstacles), -1)])
        self._radii = np.concatenate([np.full(n, self.radius_m), self._obstacle_radii])
        realism = scenario.realism
        self.base = (
            None
            if realism.actuation_ideal
            else Base(
                realism,
                dt_s=self.dt_s,
                v_max_mps=r.v_max_mps,
                omega_max_radps=r.omega_max_radps,
            )
        )

    def initial_state(self) -> WorldState:
        pose = np.array(
            [[p.start.x_m, p.start.y_m, p.start.theta_rad] for p in self.scenario.robots],
            dtype=np.float64,
        )
        base = None if self.base is None else self.base.initial(self.n_robots)
        return WorldState(
            tick=0, t_s=0.0, pose=pose, velocity=np.zeros((self.n_robots, 2)), base=base
        )

    def time_of(self, tick: int) -> float:
        """Sim time of a tick, computed from the tick (no accumulated rounding)."""
        return tick * self.dt_s

    def is_lidar_tick(self, tick: int) -> bool:
        """Scans are due on tick 0 and whenever ⌊k · lidar_hz / control_hz⌋ advances."""
        if tick == 0:
            return True
        return math.floor(tick * self._lidar_ratio + 1e-9) != math.floor(
            (tick - 1) * self._lidar_ratio + 1e-9
        )

    def obstacle_positions(self, t_s: float) -> np.ndarray:
        if not self.obstacles:
            return np.zeros((0, 2))
        return obstacle_states(self.obstacles, t_s)[0]

    def obstacles_at_rest_after(self) -> float:
        """Sim time after which no scripted obstacle moves again (inf if one loops)."""
        end = 0.0
        for o in self.obstacles:
            if o.speed_mps > 0:
                if o.loop:
                    return math.inf
                length = float(np.linalg.norm(np.diff(o.waypoints_m, axis=0), axis=1).sum())
                end = max(end, length / o.speed_mps)
        return end

    def saturate(self, commands: np.ndarray) -> np.ndarray:
        """(N, 2) requested (v, ω), NaN = none → what the base applies (stop when none)."""
        out = np.nan_to_num(commands, nan=0.0)
        out[:, 0] = np.clip(out[:, 0], -self.v_max_mps, self.v_max_mps)
        out[:, 1] = np.clip(out[:, 1], -self.omega_max_radps, self.omega_max_radps)
        return out

    def step(
        self, state: WorldState, commands: np.ndarray, *, lost: np.ndarray | None = None
    ) -> WorldState:
        """Integrate the tick's (N, 2) commands; ``lost`` (N,): those the network lost (only
        a [realism] base tells: it keeps the last command it received)."""
        applied = self.saturate(commands)
        tick = state.tick + 1
        if self.base is None or state.base is None:
            pose = integrate_unicycle(state.pose, applied[:, 0], applied[:, 1], self.dt_s)
            return WorldState(tick=tick, t_s=self.time_of(tick), pose=pose, velocity=applied)
        if lost is None:
            lost = np.zeros(self.n_robots, dtype=bool)
        pose, velocity, base = self.base.step(state.pose, state.base, applied, lost=lost)
        return WorldState(
            tick=tick, t_s=self.time_of(tick), pose=pose, velocity=velocity, base=base
        )

    def odom(self, state: WorldState, robot: int) -> Odom:
        values = {name: float(col[robot]) for name, col in _odom_columns(state, state.pose).items()}
        return Odom(t_s=state.t_s, tick=state.tick, **values)

    def odom_payloads(self, state: WorldState, *, pose: np.ndarray | None = None) -> list[bytes]:
        """Every robot's :meth:`odom`, encoded, in one batch (:meth:`Odom.encode_many`: the same
        bytes; building and encoding an Odom per robot was the largest cost of a tick at 100
        robots); ``pose``: the (N, 3) poses to report instead of the truth (a [realism]
        localization error)."""
        return Odom.encode_many(
            shared={"t_s": state.t_s, "tick": state.tick},
            columns=_odom_columns(state, state.pose if pose is None else pose),
        )

    def scans(
        self,
        state: WorldState,
        rng: np.random.Generator | None,
        *,
        beams: np.ndarray | None = None,
    ) -> list[Scan]:
        """One scan per robot at the state's pose (robots and obstacles as discs); ``beams``
        (N,): each robot's beam count this scan (None: the LIDAR's)."""
        out: list[Scan | None] = [None] * self.n_robots
        for model, robots, ranges_f32 in self._cast(state, rng, beams=beams):
            fields = _scan_fields(state, model)
            for row, i in enumerate(robots.tolist()):
                out[i] = assemble(Scan, {**fields, "ranges_m": ranges_f32[row]})
        return [scan for scan in out if scan is not None]

    def scan_payloads(
        self,
        state: WorldState,
        rng: np.random.Generator | None,
        *,
        beams: np.ndarray | None = None,
        stamps_s: np.ndarray | None = None,
    ) -> list[bytes]:
        """:meth:`scans`, encoded, in one batch per beam count (:meth:`Scan.encode_many`: the
        same bytes); ``stamps_s`` (N,): each scan's stamp instead of the state's time (a
        [realism] stamp error)."""
        out: list[bytes] = [b""] * self.n_robots
        for model, robots, ranges_f32 in self._cast(state, rng, beams=beams):
            shared = _scan_fields(state, model)
            columns = {"ranges_m": ranges_f32}
            if stamps_s is not None:
                del shared["t_s"]
                columns["t_s"] = stamps_s[robots]
            payloads = Scan.encode_many(shared=shared, columns=columns)
            for i, payload in zip(robots.tolist(), payloads, strict=True):
                out[i] = payload
        return out

    def _cast(
        self, state: WorldState, rng: np.random.Generator | None, *, beams: np.ndarray | None
    ) -> list[tuple[LidarModel, np.ndarray, np.ndarray]]:
        """Every robot's ranges as (model, robots, (len(robots), beams) float32 ranges), one
        group per beam count, the groups in increasing beam count (the noise draws' order)."""
        centers = np.vstack([state.pose[:, :2], self.obstacle_positions(state.t_s)])
        counts = np.full(self.n_robots, self.lidar.beams) if beams is None else beams
        groups = []
        for count in np.unique(counts).tolist():
            robots = np.flatnonzero(counts == count)
            model = self.lidar if count == self.lidar.beams else replace(self.lidar, beams=count)
            everyone = len(robots) == self.n_robots
            # Robots outside this group are bodies like obstacles: renumber the owners (an
            # obstacle's -1 indexes the extra last entry, which is -1 too).
            index = np.full(self.n_robots + 1, -1)
            index[robots] = np.arange(len(robots))
            ranges = cast_scans(
                model,
                poses=state.pose if everyone else state.pose[robots],
                circle_centers_m=centers,
                circle_radii_m=self._radii,
                owner=self._owner if everyone else index[self._owner],
                arena_min_m=self.arena_min_m,
                arena_max_m=self.arena_max_m,
                rng=rng,
            )
            # One conversion to the wire's float32; each row a contiguous view.
            groups.append((model, robots, ranges.astype(np.float32)))
        return groups


def _odom_columns(state: WorldState, pose: np.ndarray) -> dict[str, np.ndarray]:
    """Odom's fields but its stamp, one (N,) column each: the reported ``pose`` (N, 3) and the
    state's velocity."""
    return {
        "x_m": pose[:, 0],
        "y_m": pose[:, 1],
        "theta_rad": pose[:, 2],
        "v_mps": state.velocity[:, 0],
        "omega_radps": state.velocity[:, 1],
    }


def _scan_fields(state: WorldState, model: LidarModel) -> dict[str, float]:
    """Scan's fields but its ranges (``tick`` an int)."""
    return {
        "t_s": state.t_s,
        "tick": state.tick,
        "angle_min_rad": model.angle_min_rad,
        "angle_increment_rad": model.angle_increment_rad,
        "range_min_m": model.range_min_m,
        "range_max_m": model.range_max_m,
    }

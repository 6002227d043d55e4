"""One run of a scenario from the world's side, shared by every transport.

:class:`Episode` owns the world model, its state, the sensor noise generator, the record and the
end-of-run rule; a transport (the in-process runner, the Zenoh world node) only moves messages:

    for each tick:  odoms, scans = episode.sense()  →  deliver, collect commands
                    episode.advance(commands, telemetry)  →  False once the run is over
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarm.counters import Counters, ReportedCounts
from swarm.geometry import min_pair_distance_m
from swarm.messages import QpStatus, Telemetry, Truth
from swarm.metrics import commands_beyond
from swarm.record import RECORD_FILE, RecordWriter
from swarm.scenario import Scenario, scenario_to_dict
from world.realism import Sensors
from world.sim import WorldModel, WorldState

SETTLE_S = 1.0  # a run ends early once every robot has been at its goal and at rest this long
REST_MPS = 1e-3


@dataclass(frozen=True)
class Progress:
    tick: int
    n_ticks: int
    t_s: float
    reached: int
    min_separation_m: float


class Episode:
    def __init__(self, scenario: Scenario, out_dir: Path, *, transport: str) -> None:
        self.scenario = scenario
        self.world = WorldModel(scenario)
        self.n = self.world.n_robots
        self.rng = np.random.default_rng(scenario.seed)
        realism = scenario.realism
        self.sensors = (
            None
            if realism.is_ideal
            else Sensors(realism, n=self.n, dt_s=self.world.dt_s, seed=scenario.seed)
        )
        self.state: WorldState = self.world.initial_state()
        self.goals = np.array([p.goal_m for p in scenario.robots], dtype=np.float64)
        out_dir.mkdir(parents=True, exist_ok=True)
        self.out_dir = out_dir
        self.writer = RecordWriter(out_dir / RECORD_FILE)
        self.writer.header(
            scenario=scenario_to_dict(scenario),
            robots=self.n,
            obstacles=len(self.world.obstacles),
            dt_s=self.world.dt_s,
            transport=transport,
        )
        self.counters = Counters(logging.getLogger("world"))  # the world's own
        self.agent_counters = ReportedCounts()  # each robot's agent's, from its telemetry
        self._settled_ticks = 0
        self._min_sep = math.inf
        self._wall0 = time.perf_counter()
        self._closed = False
        self._obstacles_rest_s = self.world.obstacles_at_rest_after()
        robot = scenario.robot
        self._limits = {"v_max_mps": robot.v_max_mps, "omega_max_radps": robot.omega_max_radps}

    @property
    def tick(self) -> int:
        return self.state.tick

    @property
    def n_ticks(self) -> int:
        return self.world.n_ticks

    def sense(self, *, scans: bool = True) -> tuple[list[bytes], list[bytes | None] | None]:
        """Every robot's odometry at the current tick, encoded, and its scan when one is due
        (None for a robot whose scan [realism] loses). Call once per tick: the errors advance
        with it."""
        world, st, sensors = self.world, self.state, self.sensors
        pose = None if sensors is None else sensors.measured_pose(st.pose)
        odoms = world.odom_payloads(st, pose=pose)
        if not (scans and world.is_lidar_tick(st.tick)):
            return odoms, None
        if sensors is None:
            return odoms, list(world.scan_payloads(st, self.rng))
        beams = sensors.beams(world.lidar.beams)
        lost, stamps_s = sensors.scan_delivery(st.t_s)
        cast = world.scan_payloads(st, self.rng, beams=beams, stamps_s=stamps_s)
        return odoms, [None if gone else scan for scan, gone in zip(cast, lost, strict=True)]

    def truth(self) -> Truth:
        obstacles = self.world.obstacle_positions(self.state.t_s)
        radii = np.array([o.radius_m for o in self.world.obstacles]).reshape(-1, 1)
        return Truth(
            t_s=self.state.t_s,
            tick=self.state.tick,
            pose=self.state.pose,
            velocity=self.state.velocity,
            obstacles=np.hstack([obstacles, radii]),
        )

    def event(self, type: str, *, robot: int | None = None, detail: str = "") -> None:
        self.writer.event(
            tick=self.state.tick, t_s=self.state.t_s, type=type, robot=robot, detail=detail
        )

    def advance(self, commands: np.ndarray, telemetry: list[Telemetry | None]) -> bool:
        """Record tick k with its (N, 2) commands (NaN = none) and the agents' telemetry for
        it, integrate to k + 1; False once the run is over (duration, or everyone settled)."""
        n, st = self.n, self.state
        min_h = np.full(n, np.nan)
        status = np.full(n, int(QpStatus.NO_COMMAND), dtype=np.uint8)
        control_us = np.full(n, np.nan)
        qp_us = np.full(n, np.nan)
        for i, tel in enumerate(telemetry):
            if tel is not None:
                self.agent_counters.update(i, tel.counters)
            if tel is not None and tel.tick == st.tick:
                min_h[i] = np.nan if tel.min_h is None else tel.min_h
                status[i] = tel.qp_status
                control_us[i] = tel.control_us
                qp_us[i] = np.nan if tel.qp_us is None else tel.qp_us
        status[np.isnan(commands).any(axis=1)] = int(QpStatus.NO_COMMAND)
        lost = None if self.sensors is None else self.sensors.commands_lost()
        nxt = self.world.step(st, commands, lost=lost)
        self.writer.tick(
            tick=st.tick,
            t_s=st.t_s,
            pose=st.pose,
            applied=nxt.velocity,
            cmd=commands,
            obstacles=self.world.obstacle_positions(st.t_s),
            min_h=min_h,
            qp_status=status,
            control_us=control_us,
            qp_us=qp_us,
        )
        beyond = commands_beyond(commands, **self._limits)
        if beyond.any():  # the base clamps them (WorldModel.saturate); the agent asked for more
            for i in np.flatnonzero(beyond).tolist():
                v, w = commands[i]
                self.counters.count("commanded_excess", f"robot {i}", f"v {v:g} m/s, ω {w:g} rad/s")
        for bad in np.flatnonzero(status == QpStatus.INFEASIBLE).tolist():
            self.counters.count("fallbacks", f"robot {bad}", "QP infeasible: braking fallback")
            self.event("qp_infeasible", robot=bad)
        self._min_sep = min(self._min_sep, min_pair_distance_m(st.pose[:, :2]))
        at_goal = self.at_goal()
        at_rest = np.abs(st.velocity[:, 0]) < REST_MPS
        settled = (at_goal & at_rest).all() and st.t_s >= self._obstacles_rest_s
        self._settled_ticks = self._settled_ticks + 1 if settled else 0
        self.state = nxt
        return (
            self.state.tick < self.world.n_ticks
            and self._settled_ticks * self.world.dt_s < SETTLE_S
        )

    def at_goal(self) -> np.ndarray:
        d = np.linalg.norm(self.state.pose[:, :2] - self.goals, axis=1)
        return d <= self.scenario.goal.tolerance_m

    def progress(self) -> Progress:
        return Progress(
            self.state.tick,
            self.world.n_ticks,
            self.state.t_s,
            int(self.at_goal().sum()),
            self._min_sep,
        )

    def close(self, *, extra: dict[str, float] | None = None) -> None:
        """Write the end item (the world's and the agents' counters, wall time) and close the
        record; idempotent."""
        if self._closed:
            return
        self._closed = True
        self.writer.end(
            wall_time_s=time.perf_counter() - self._wall0,
            counters=self.counters.snapshot(),
            agent_counters=self.agent_counters.snapshot(),
            extra=extra or {},
        )

"""The in-process runner: the world and every robot's controller stepped in one process.

It uses the same pure step functions as the Zenoh nodes and passes every message through the
same codecs (float32 scans, the same fields), so a lockstep run over Zenoh reproduces it.
Peer information follows the lockstep rule of the nodes: at tick k an agent uses its
neighbours' ``Peer`` messages stamped k − 1 (predicted to t_k by the controller).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agent.build import build_controller
from agent.control.controller import Observation
from swarm.messages import Cmd, Odom, Peer, QpStatus, Scan
from swarm.scenario import Scenario, scenario_to_dict
from world.record import RECORD_FILE, RecordWriter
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


def goal_array(scenario: Scenario) -> np.ndarray:
    return np.array([p.goal_m for p in scenario.robots], dtype=np.float64)


def min_pair_distance(xy: np.ndarray) -> float:
    """Smallest centre distance among N points (inf for fewer than two)."""
    if len(xy) < 2:
        return math.inf
    d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=-1)
    return float(d[np.triu_indices(len(xy), 1)].min())


def run_inprocess(
    scenario: Scenario,
    out_dir: Path,
    *,
    on_progress: Callable[[Progress], None] | None = None,
) -> Path:
    """Run ``scenario`` to its end; writes ``out_dir/record.msgpack`` and returns its path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    world = WorldModel(scenario)
    n = world.n_robots
    controllers = [build_controller(scenario, i) for i in range(n)]
    agent_states = [c.initial_state() for c in controllers]
    rng = np.random.default_rng(scenario.seed)
    goals = goal_array(scenario)
    tol = scenario.goal.tolerance_m
    writer = RecordWriter(out_dir / RECORD_FILE)
    writer.header(
        scenario=scenario_to_dict(scenario),
        robots=n,
        obstacles=len(world.obstacles),
        dt_s=world.dt_s,
        transport="inprocess",
    )
    state: WorldState = world.initial_state()
    peers: list[bytes] = []
    settled_ticks = 0
    min_sep = math.inf
    wall0 = time.perf_counter()
    try:
        for k in range(world.n_ticks):
            odoms = [Odom.decode(world.odom(state, i).encode()) for i in range(n)]
            scans: list[Scan | None] = [None] * n
            if world.is_lidar_tick(k) and scenario.mode in ("vision", "brake"):
                scans = [Scan.decode(s.encode()) for s in world.scans(state, rng)]
            peer_msgs = [Peer.decode(b) for b in peers] if scenario.mode == "state" else []
            cmds = np.full((n, 2), np.nan)
            min_h = np.full(n, np.nan)
            status = np.zeros(n, dtype=np.uint8)
            control_us = np.full(n, np.nan)
            qp_us = np.full(n, np.nan)
            new_peers: list[bytes] = []
            for i, ctrl in enumerate(controllers):
                obs = Observation(
                    odom=odoms[i], scan=scans[i], peers=[q for q in peer_msgs if q.id != i]
                )
                t0 = time.perf_counter_ns()
                cmd, agent_states[i], diag = ctrl.step(agent_states[i], obs)
                control_us[i] = (time.perf_counter_ns() - t0) * 1e-3
                sent = Cmd.decode(cmd.encode())
                cmds[i] = (sent.v_mps, sent.omega_radps)
                min_h[i], status[i], qp_us[i] = diag.min_h, int(diag.qp_status), diag.qp_us
                if scenario.mode == "state":
                    new_peers.append(ctrl.peer_message(odoms[i], agent_states[i]).encode())
            peers = new_peers
            applied = world.saturate(cmds)
            writer.tick(
                tick=k,
                t_s=state.t_s,
                pose=state.pose,
                applied=applied,
                cmd=cmds,
                obstacles=world.obstacle_positions(state.t_s),
                min_h=min_h,
                qp_status=status,
                control_us=control_us,
                qp_us=qp_us,
            )
            for bad in np.flatnonzero(status == QpStatus.INFEASIBLE).tolist():
                writer.event(tick=k, t_s=state.t_s, type="qp_infeasible", robot=bad)
            min_sep = min(min_sep, min_pair_distance(state.pose[:, :2]))
            at_goal = np.linalg.norm(state.pose[:, :2] - goals, axis=1) <= tol
            if on_progress is not None and (k % 25 == 0 or k == world.n_ticks - 1):
                on_progress(Progress(k, world.n_ticks, state.t_s, int(at_goal.sum()), min_sep))
            at_rest = np.abs(state.velocity[:, 0]) < REST_MPS
            settled_ticks = settled_ticks + 1 if (at_goal & at_rest).all() else 0
            state = world.step(state, cmds)
            if settled_ticks * world.dt_s >= SETTLE_S:
                break
    finally:
        counters = {
            "fallbacks": int(sum(s.qp_failures for s in agent_states)),
            "watchdog_stops": 0,
            "decode_errors": 0,
            "dropped_messages": 0,
        }
        writer.end(wall_time_s=time.perf_counter() - wall0, counters=counters)
    return out_dir / RECORD_FILE

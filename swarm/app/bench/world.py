"""``swarm bench world``: one world tick (dynamics, odometry, 360-beam LIDAR) for N robots."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from swarm.app.bench.scenarios import random_scenario_table
from swarm.app.bench.timing import percentiles_us
from swarm.scenario import parse_scenario
from world.sim import WorldModel


def bench_world(
    *, sizes: tuple[int, ...] = (10, 50, 100, 200), ticks: int = 250
) -> list[dict[str, Any]]:
    """One world tick for N robots: dynamics, odometry encoded for every robot and, on LIDAR
    ticks (10 Hz of 50 Hz), a 360-beam scan per robot cast against every robot encoded too,
    the world node's calls (:meth:`WorldModel.odom_payloads`, :meth:`WorldModel.scan_payloads`).

    ``tick_us`` is the mean over ``ticks`` consecutive ticks (LIDAR cost amortized the way the
    world pays it); ``realtime_factor`` = control period / tick_us. ``tick_cpu_us`` and
    ``realtime_factor_cpu``: the same in this thread's CPU time, which a machine shared with
    other work inflates far less than the wall clock.
    """
    rows = []
    for n in sizes:
        scenario = parse_scenario(random_scenario_table(n=n), source=f"bench world N={n}")
        world = WorldModel(scenario)
        rng = np.random.default_rng(0)
        state = world.initial_state()
        # Every robot driving a gentle arc: poses change, so no tick repeats the previous one.
        commands = np.column_stack((np.full(n, 0.15), np.linspace(-0.5, 0.5, n)))
        per_tick: list[int] = []
        cpu: list[int] = []
        lidar: list[int] = []
        for _ in range(ticks + 10):
            t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
            state = world.step(state, commands)
            world.odom_payloads(state)
            t1 = time.perf_counter_ns()
            if world.is_lidar_tick(state.tick):
                world.scan_payloads(state, rng)
                lidar.append(time.perf_counter_ns() - t1)
            cpu.append(time.thread_time_ns() - c0)
            per_tick.append(time.perf_counter_ns() - t0)
        per_tick, cpu, lidar = per_tick[10:], cpu[10:], lidar[2:]
        tick_us = float(np.mean(per_tick)) * 1e-3
        tick_cpu_us = float(np.mean(cpu)) * 1e-3
        period_us = 1e6 / scenario.timing.control_hz
        rows.append(
            {
                "robots": n,
                "tick_us": round(tick_us, 1),
                "tick_p50_us": percentiles_us(per_tick)["p50"],
                "lidar_tick_us": round(float(np.mean(lidar)) * 1e-3, 1),
                "realtime_factor": round(period_us / tick_us, 2),
                "tick_cpu_us": round(tick_cpu_us, 1),
                "realtime_factor_cpu": round(period_us / tick_cpu_us, 2),
                "beams": scenario.lidar.beams,
            }
        )
    return rows

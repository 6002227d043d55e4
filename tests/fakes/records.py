"""Run records written by hand: a run folder whose every tick is known, without simulating it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from swarm.record import RECORD_FILE, QpStatus, Record, RecordWriter, read_record
from swarm.scenario import load_scenario, scenario_to_dict


def write_busy_record(run_dir: Path, *, n_robots: int, duration_s: float) -> Record:
    """``n_robots`` driving circles of 0.6 m at v_max for the whole ``duration_s``: every frame
    changes everywhere, a worst case for the GIF's size (a real run settles and stops)."""
    scenario = scenario_to_dict(load_scenario("circle10", n=n_robots))
    scenario["duration_s"] = duration_s
    scenario["goal"]["deadlock_window_s"] = min(duration_s, scenario["goal"]["deadlock_window_s"])
    dt_s = 1.0 / float(scenario["timing"]["control_hz"])
    v_mps = float(scenario["robot"]["v_max_mps"])
    orbit_m = 0.6
    omega_radps = v_mps / orbit_m
    phase = 2 * math.pi * np.arange(n_robots) / n_robots
    centres = 2.5 * np.column_stack([np.cos(phase), np.sin(phase)])
    writer = RecordWriter(run_dir / RECORD_FILE)
    writer.header(scenario=scenario, robots=n_robots, obstacles=0, dt_s=dt_s, transport="test")
    applied = np.tile([v_mps, omega_radps], (n_robots, 1))
    for k in range(round(duration_s / dt_s)):
        angle = phase + omega_radps * k * dt_s
        pose = np.column_stack(
            [
                centres[:, 0] + orbit_m * np.cos(angle),
                centres[:, 1] + orbit_m * np.sin(angle),
                angle + math.pi / 2,
            ]
        )
        writer.tick(
            tick=k,
            t_s=k * dt_s,
            pose=pose,
            applied=applied,
            cmd=applied,
            obstacles=np.zeros((0, 2)),
            min_h=np.full(n_robots, 1.0),
            qp_status=np.full(n_robots, QpStatus.OK),
            control_us=np.full(n_robots, 50.0),
            qp_us=np.full(n_robots, 10.0),
        )
    writer.end(wall_time_s=1.0, counters={})
    return read_record(run_dir)

"""``swarm bench perception``: scan-to-command time of mode vision."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from agent.build import build_controller
from agent.control.controller import Observation
from swarm.app.bench.timing import percentiles_us
from swarm.scenario import load_scenario
from world.sim import WorldModel, WorldState


def bench_perception(*, samples: int = 2000, robots_in_view: int = 10) -> dict[str, Any]:
    """Scan-to-command: one vision-mode control step that folds in a fresh 360-beam scan with
    ``robots_in_view`` other robots around the sensor (perception update + prediction + QP)."""
    scenario = load_scenario("vision", n=robots_in_view + 1)
    world = WorldModel(scenario)
    st0 = world.initial_state()
    # Robot 0 at the centre of a 1.5 m ring of the others: every one of them in view.
    pose = st0.pose.copy()
    ang = np.linspace(0.0, 2.0 * np.pi, robots_in_view, endpoint=False)
    pose[1:, 0], pose[1:, 1] = 1.5 * np.cos(ang), 1.5 * np.sin(ang)
    pose[0] = (0.0, 0.0, 0.0)
    vel = np.zeros((len(pose), 2))  # the ring stands; robot 0 drives at 0.15 m/s
    vel[0, 0] = 0.15
    rng = np.random.default_rng(0)
    controller = build_controller(scenario, 0)
    state = controller.initial_state()
    timings: list[int] = []
    statuses: dict[str, int] = {}
    for k in range(samples + 50):
        st = WorldState(tick=k, t_s=k * 0.1, pose=pose, velocity=vel)
        scan = world.scans(st, rng)[0]
        obs = Observation(odom=world.odom(st, 0), scan=scan)
        t0 = time.perf_counter_ns()
        _, state, diag = controller.step(state, obs)
        if k >= 50:
            timings.append(time.perf_counter_ns() - t0)
            statuses[diag.qp_status.name] = statuses.get(diag.qp_status.name, 0) + 1
    tracks = len(state.perception.tracks)
    step = percentiles_us(timings)
    return {
        "benchmark": "perception",
        "robots_in_view": robots_in_view,
        "tracks": tracks,
        "beams": scenario.lidar.beams,
        "samples": samples,
        "scan_to_command_us": step,
        "qp_status": statuses,
    }

"""A compensated step places its scan with the pose the scan was taken at (agent/control/
controller.py, ``Observation.scan_odom``), not with the pose predicted over the latency: the
predicted heading of a turning robot is off the measured one by ω·L, which moves every return
sideways by its range times that angle."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from agent.build import build_controller
from agent.control.controller import Controller
from agent.control.pipeline import Observation
from swarm.messages import Odom, Scan
from swarm.scenario import parse_scenario

LATENCY_S = 0.04
OMEGA_RADPS = 2.0  # turning: the predicted heading leads the measured one by ≈ ω L = 0.08 rad
WALL_X_M = 1.0


def _controller(mode: str) -> Controller:
    table = {
        "name": "placement",
        "mode": mode,
        "duration_s": 20.0,
        "layout": {"kind": "explicit"},
        "robots": [
            {"start": {"x_m": 0.0, "y_m": 0.0, "theta_rad": 0.0}, "goal": {"x_m": 0.0, "y_m": 2.0}}
        ],
        "realism": {"cmd_latency_s": LATENCY_S},
    }
    return build_controller(parse_scenario(table), 0)


def _wall_scan(t_s: float) -> Scan:
    """A straight wall x = 1 m seen over ±40° from the origin, heading 0 (a static thing)."""
    n = 360
    inc = 2 * math.pi / n
    angles = np.arange(n) * inc - math.pi
    ranges = np.full(n, np.inf, dtype=np.float32)
    front = np.abs(angles) <= math.radians(40.0)
    ranges[front] = WALL_X_M / np.cos(angles[front])
    scan = Scan(
        t_s=t_s,
        tick=0,
        angle_min_rad=-math.pi,
        angle_increment_rad=inc,
        range_min_m=0.12,
        range_max_m=3.5,
        ranges_m=ranges,
    )
    return Scan.decode(scan.encode())


@pytest.mark.parametrize("mode", ["brake", "vision"])
def test_a_compensated_step_places_the_scan_with_the_measured_pose(mode: str) -> None:
    """Every static point lies on the wall x = 1 m within 1 mm (the synthetic returns are exact;
    the tolerance is rounding and the float32 ranges). Placed with the predicted pose (heading
    ahead by ≈ 0.08 rad, position ahead by ≤ v L = 4 mm) the points would lie on a line turned
    by that angle: up to 1.3 m · sin 40° · 0.08 ≈ 7 cm off x = 1 m at the ends."""
    ctl = _controller(mode)
    assert ctl.actuation is not None  # the step is compensated
    state = ctl.initial_state()
    # Commands in flight that turn the robot: the predicted pose differs from the measured one.
    state = dataclasses.replace(state, in_flight=((0.1, OMEGA_RADPS),) * ctl.actuation.history)
    odom = Odom(t_s=1.0, tick=50, x_m=0.0, y_m=0.0, theta_rad=0.0, v_mps=0.1, omega_radps=2.0)
    ahead = ctl.actuation.predict(odom, state.in_flight)
    assert abs(ahead.theta_rad) > 0.05  # the two poses differ enough for the check to see it
    _, new_state, _ = ctl.step(state, Observation(odom=odom, scan=_wall_scan(1.0)))
    pts = new_state.obstacles.static_points_world
    assert len(pts) > 10
    np.testing.assert_allclose(pts[:, 0], WALL_X_M, atol=1e-3)

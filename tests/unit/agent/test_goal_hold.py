"""A robot at its goal holds still in every mode, under noisy odometry (issue 20, item 2).

The harness: the scenario `tracking` (one robot, (0, 0) → (2, 1)) in each mode, on an ideal
unicycle whose odometry carries Gaussian pose noise of a real base's size (σ 5 mm in x and y,
0.5° in heading, fresh every tick, seeded). Before the hold, the turn-in-place rule aimed at
the homing vector until it was below 1e-6: with noise its direction is redrawn every tick and
the robot spun at ±ω_max at its goal.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.build import build_controller
from agent.control.controller import Observation
from swarm.messages import Odom, Scan
from swarm.scenario import load_scenario

DT = 0.02
POS_NOISE_M = 0.005
HEADING_NOISE_RAD = math.radians(0.5)
GOAL = (2.0, 1.0)
TOLERANCE_M = 0.05  # the scenario's goal tolerance
SETTLE_S = 1.0  # |ω| = 0 within this of arrival ...
HOLD_S = 30.0  # ... and for this long after


def _empty_scan(t: float, tick: int) -> Scan:
    return Scan(
        t_s=t,
        tick=tick,
        angle_min_rad=0.0,
        angle_increment_rad=2 * math.pi / 360,
        range_min_m=0.12,
        range_max_m=3.5,
        ranges_m=np.full(360, np.inf, dtype=np.float32),
    )


def _run(mode: str, seed: int) -> tuple[float, list[tuple[float, float, float, float]]]:
    """(arrival time, [(t, v, ω, distance to goal)] from arrival on) of one noisy run."""
    ctrl = build_controller(load_scenario("tracking", mode=mode), 0)
    rng = np.random.default_rng(seed)
    x = y = th = v = w = 0.0
    state = ctrl.initial_state()
    arrival = math.nan
    after: list[tuple[float, float, float, float]] = []
    for k in range(round(60.0 / DT)):
        t = k * DT
        odom = Odom(
            t_s=t,
            tick=k,
            x_m=x + rng.normal(0.0, POS_NOISE_M),
            y_m=y + rng.normal(0.0, POS_NOISE_M),
            theta_rad=th + rng.normal(0.0, HEADING_NOISE_RAD),
            v_mps=v,
            omega_radps=w,
        )
        scan = _empty_scan(t, k) if ctrl.spec.reads_scan and k % 5 == 0 else None
        cmd, state, _ = ctrl.step(state, Observation(odom=odom, scan=scan))
        v, w = cmd.v_mps, cmd.omega_radps
        d = math.hypot(x - GOAL[0], y - GOAL[1])
        if math.isnan(arrival) and d < TOLERANCE_M:
            arrival = t
        if not math.isnan(arrival):
            after.append((t - arrival, v, w, d))
            if t - arrival > SETTLE_S + HOLD_S:
                break
        # exact unicycle over the tick (truth)
        if abs(w) < 1e-12:
            x, y = x + v * DT * math.cos(th), y + v * DT * math.sin(th)
        else:
            x += v / w * (math.sin(th + w * DT) - math.sin(th))
            y -= v / w * (math.cos(th + w * DT) - math.cos(th))
        th += w * DT
    return arrival, after


@pytest.mark.parametrize("mode", ["tracking", "state", "vision", "brake", "robotarium", "orca"])
@pytest.mark.parametrize("seed", [0, 1])
def test_a_robot_at_its_goal_holds_still_under_odometry_noise(mode: str, seed: int) -> None:
    """After arrival (the true position within the 5 cm tolerance) the command's ω is exactly 0
    from 1 s on and for the next 30 s, v is 0 there too, and the robot stays within the
    tolerance. Exact zeros, not a tolerance: holding, a mode never turns (pipeline.goal_hold)."""
    arrival, after = _run(mode, seed)
    assert not math.isnan(arrival), f"{mode}: never arrived"
    held = [(t, v, w, d) for t, v, w, d in after if t >= SETTLE_S]
    assert held and held[-1][0] >= SETTLE_S + HOLD_S - DT, f"{mode}: run too short"
    spins = [(round(t, 2), w) for t, _, w, _ in held if w != 0.0]
    assert not spins, f"{mode}: turning at the goal (t after arrival, ω): {spins[:5]}"
    moves = [(round(t, 2), v) for t, v, _, _ in held if v != 0.0]
    assert not moves, f"{mode}: moving at the goal: {moves[:5]}"
    assert max(d for _, _, _, d in after) < TOLERANCE_M

"""The robust margins (agent.control.pipeline.robust_margin_m, docs/theory/robust.md): zero for
an ideal scenario, the stated bounds otherwise, and the bounds checked against the world's own
error processes (world/realism.py) by sampling."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from agent.build import build_controller
from agent.control.pipeline import robust_margin_m
from agent.control.tracking import Limits
from swarm.config.realism import ERROR_TAIL_PROB, RealismConfig, build_realism
from swarm.scenario import load_scenario
from world.realism import Sensors

LIMITS = Limits(v_max_mps=0.22, omega_max_radps=2.84, accel_max_mps2=1.0)
DT_S = 0.02


@pytest.mark.parametrize("mode", ["state", "vision", "brake", "robotarium", "orca"])
def test_an_ideal_scenario_adds_nothing(mode: str) -> None:
    scenario = load_scenario("circle", mode=mode)
    robot = build_controller(scenario, 0).robot
    assert robot.robust_margin_m == 0.0
    assert robot.safety_margin_m == scenario.robot.safety_margin_m  # the same float, exactly


def test_the_burger_profile_by_hand() -> None:
    """The theory page's table: b = 1 cm, σ = hypot(0.5, 1) cm, k = √(−2 ln 1e-4) = 4.292;
    2 commands lost in a row at 1 % within the tail, each 1.0 · 0.02² m."""
    cfg = build_realism({"profile": "turtlebot3"})
    k, sigma = 4.291932, math.hypot(0.005, 0.01)
    loss = 2 * 1.0 * DT_S**2
    pair = 2 * 0.01 + k * math.sqrt(2) * sigma
    own = 0.01 + k * sigma

    def margin(*, peers: bool, compensated: bool) -> float:
        return robust_margin_m(
            cfg, reads_peers=peers, compensated=compensated, limits=LIMITS, dt_s=DT_S
        )

    assert margin(peers=True, compensated=True) == pytest.approx(pair + loss, abs=1e-6)
    # The scan is placed with the pose it was taken at (nothing for the robot's own travel);
    # a track, up to a 5 Hz scan period old, predicted over the latency as well moves by its
    # own acceleration at most 1.0 · 0.04 · (0.2 + 0.02) = 8.8 mm more.
    track = 1.0 * 0.04 * (0.2 + 0.5 * 0.04)
    scan = robust_margin_m(
        cfg, reads_peers=False, compensated=True, limits=LIMITS, dt_s=DT_S, scan_period_s=0.2
    )
    assert scan == pytest.approx(own + loss + track, abs=1e-6)
    assert margin(peers=True, compensated=True) == pytest.approx(  # Peers: no scan term
        robust_margin_m(
            cfg, reads_peers=True, compensated=True, limits=LIMITS, dt_s=DT_S, scan_period_s=0.2
        ),
        abs=1e-12,
    )
    # A scan period of 0 leaves the latency's own share, ½ · 1.0 · 0.04².
    assert margin(peers=False, compensated=True) == pytest.approx(
        own + loss + 0.5 * 0.04**2, abs=1e-6
    )
    assert margin(peers=True, compensated=False) == pytest.approx(
        pair + 2 * 0.22 * (0.04 + 0.1), abs=1e-6
    )
    assert margin(peers=False, compensated=False) == pytest.approx(
        own + 0.22 * (0.04 + 0.1), abs=1e-6
    )


def test_the_controller_takes_it_unless_switched_off() -> None:
    scenario = load_scenario("circle", realism="turtlebot3")
    controller = build_controller(scenario, 0)
    robot = controller.robot
    assert controller.odom_filter is not None  # its white part is the filtered one
    expected = robust_margin_m(
        scenario.realism,
        reads_peers=True,
        compensated=True,
        limits=LIMITS,
        dt_s=DT_S,
        white_std_m=controller.odom_filter.residual_std_m,
    )
    assert robot.robust_margin_m == pytest.approx(expected)
    assert robot.safety_margin_m == pytest.approx(scenario.robot.safety_margin_m + expected)
    off = dataclasses.replace(
        scenario, control=dataclasses.replace(scenario.control, robust_margins=False)
    )
    assert build_controller(off, 0).robot.robust_margin_m == 0.0


def test_the_bounds_hold_on_the_worlds_own_errors() -> None:
    """Sampled from world.realism.Sensors (bias, drift, noise as the world draws them): the
    one-robot and the pair error exceed their bounds at most at the stated tail. 400 robots ×
    250 ticks; the drift's samples are correlated over 10 s, so the count is over robots'
    independent draws as much as ticks: the tolerance is 5× the tail (expected ≤ 10 of 1e5)."""
    cfg = RealismConfig(pose_noise_std_m=0.005, pose_bias_m=0.01, pose_drift_std_m=0.01)
    n, ticks = 400, 250
    sensors = Sensors(cfg, n=n, dt_s=DT_S, seed=3)
    truth = np.zeros((n, 3))
    own_over = pair_over = 0
    for _ in range(ticks):
        err = sensors.measured_pose(truth)[:, :2]
        own_over += int(np.sum(np.hypot(err[:, 0], err[:, 1]) > cfg.pose_error_bound_m))
        diff = err[0::2] - err[1::2]
        pair_over += int(np.sum(np.hypot(diff[:, 0], diff[:, 1]) > cfg.pair_error_bound_m))
    assert own_over <= 5 * ERROR_TAIL_PROB * n * ticks
    assert pair_over <= 5 * ERROR_TAIL_PROB * (n // 2) * ticks
    # ... and they are not loose by much: at 0.6 of the bound, errors beyond it are common.
    err = sensors.measured_pose(truth)[:, :2]
    assert np.mean(np.hypot(err[:, 0], err[:, 1]) > 0.6 * cfg.pose_error_bound_m) > 0.01

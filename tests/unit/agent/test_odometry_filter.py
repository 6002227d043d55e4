"""The odometry position filter (agent.control.odometry, docs/theory/robust.md "An odometry
filter"): its gain is the Kalman filter's steady state, it leaves of the white noise the derived
share on a synthetic track, it takes a jump or a restarted clock as it is, it is not built for
an ideal scenario, and the Peer carries what it filtered."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from agent.build import build_controller
from agent.control.odometry import (
    PoseEstimate,
    PoseFilter,
    pose_filter,
    residual_white_std_m,
    steady_state_gain,
)
from agent.control.pipeline import Observation
from swarm.config.realism import ERROR_TAIL_PROB, RealismConfig, build_realism
from swarm.geometry import integrate_pose, wrap_angle
from swarm.messages import Odom
from swarm.scenario import load_scenario
from world.realism import Sensors

DT_S = 0.02
BURGER = build_realism({"profile": "turtlebot3"})


def _filter(cfg: RealismConfig) -> PoseFilter:
    f = pose_filter(cfg, dt_s=DT_S, v_max_mps=0.22, accel_max_mps2=1.0)
    assert f is not None
    return f


def _odom(tick: int, pose: tuple[float, float, float], v: float, w: float) -> Odom:
    x, y, th = pose
    return Odom(t_s=tick * DT_S, tick=tick, x_m=x, y_m=y, theta_rad=th, v_mps=v, omega_radps=w)


@pytest.mark.parametrize(("q", "r"), [(0.00065, 0.005), (0.001, 0.03), (0.01, 0.001)])
def test_the_gain_is_the_kalman_filters_steady_state(q: float, r: float) -> None:
    """An independent oracle: the Kalman recursion P⁻ = P + q², K = P⁻/(P⁻ + r²),
    P = (1 − K) P⁻ iterated to its fixed point."""
    p = r * r
    for _ in range(20000):
        prior = p + q * q
        k = prior / (prior + r * r)
        p = (1.0 - k) * prior
    assert steady_state_gain(process_std_m=q, noise_std_m=r) == pytest.approx(k, rel=1e-9)


def _track(ticks: int, *, substeps: int) -> tuple[np.ndarray, np.ndarray]:
    """A unicycle whose speeds vary smoothly (a lagging base: the speeds of the messages are
    those at the tick) — truth poses (ticks, 3) and speeds (ticks, 2)."""
    poses, speeds = [], []
    pose = (0.0, 0.0, 0.0)
    h = DT_S / substeps
    for k in range(ticks):
        for j in range(substeps):
            t = (k * substeps + j + 0.5) * h
            pose = integrate_pose(pose, 0.15 + 0.05 * math.sin(t), 0.8 * math.sin(0.7 * t), h)
        t = (k + 1) * DT_S
        poses.append(pose)
        speeds.append((0.15 + 0.05 * math.sin(t), 0.8 * math.sin(0.7 * t)))
    return np.array(poses), np.array(speeds)


def _filtered_errors(
    f: PoseFilter, poses: np.ndarray, speeds: np.ndarray, noise: np.ndarray
) -> np.ndarray:
    """(ticks, 3): the filtered pose's x, y and heading error; ``noise`` (ticks, 3) per message."""
    est: PoseEstimate | None = None
    out = []
    for k, ((x, y, th), (v, w), (nx, ny, nth)) in enumerate(zip(poses, speeds, noise, strict=True)):
        odom, est = f.update(est, _odom(k + 1, (x + nx, y + ny, wrap_angle(th + nth)), v, w))
        out.append((odom.x_m - x, odom.y_m - y, wrap_angle(odom.theta_rad - th)))
    return np.array(out)


def test_the_white_noise_is_reduced_by_the_derived_factor() -> None:
    """The Burger profile's white part alone (σ_n = 5 mm) on a moving, turning track: the
    filtered error's σ per axis is σ_n √(K/(2 − K)) (≈ 0.26 σ_n) within 10 %. 20 000 ticks of an
    AR(1) error with correlation 1 − K ≈ 0.88 are ≈ 1 200 independent samples per axis, so the
    sample σ is good to ≈ 2 % (1σ); the prediction's own error on this smooth track is ≪ 0.1 mm."""
    f = _filter(BURGER)
    assert f.mean_velocity  # the profile's base lags: the speeds are those at the ticks
    ticks = 20000
    poses, speeds = _track(ticks, substeps=4)
    std = [BURGER.pose_noise_std_m] * 2 + [BURGER.heading_noise_std_rad]
    noise = np.array(std) * np.random.default_rng(7).standard_normal((ticks, 3))
    err = _filtered_errors(f, poses, speeds, noise)[200:]  # past the start (K⁻¹ ≈ 8 ticks)
    derived = BURGER.pose_noise_std_m * math.sqrt(f.gain / (2.0 - f.gain))
    assert np.std(err[:, :2], axis=0) == pytest.approx([derived, derived], rel=0.10)
    assert np.abs(np.mean(err[:, :2], axis=0)).max() < 0.2 * derived  # no lag while turning
    # The stated residual (which adds the assumed prediction error) covers it.
    assert np.std(err[:, :2], axis=0).max() < 1.05 * f.residual_std_m
    assert f.residual_std_m < 0.3 * BURGER.pose_noise_std_m
    # The heading by its own gain: σ_θ √(K_θ/(2 − K_θ)) ≈ 0.35 σ_θ, within 10 % likewise.
    k = f.heading_gain
    assert 0.1 < k < 0.5
    heading = BURGER.heading_noise_std_rad * math.sqrt(k / (2.0 - k))
    assert np.std(err[:, 2]) == pytest.approx(heading, rel=0.10)


def test_with_an_exact_base_the_filter_is_bounded_by_its_time_constant() -> None:
    """σ_n = 3 cm with an ideal base (the robustness sweep's point): no drift and an exact
    prediction would give K → 0; the floor 1 − e^(−dt/0.5 s) keeps it, and the error is
    σ_n √(K/(2 − K)) ≈ 0.14 σ_n (within 10 %; ≈ 500 independent samples, 3 % at 1σ)."""
    cfg = RealismConfig(pose_noise_std_m=0.03)
    f = _filter(cfg)
    assert not f.mean_velocity
    assert f.gain == pytest.approx(1.0 - math.exp(-DT_S / 0.5))
    ticks = 20000
    t = DT_S * np.arange(ticks)
    speeds = np.stack([0.15 + 0.05 * np.sin(t), 0.8 * np.sin(0.7 * t)], axis=1)
    poses = np.empty((ticks, 3))
    pose = (0.0, 0.0, 0.0)
    for k, (v, w) in enumerate(speeds):  # each message's speeds held over the tick before it
        pose = integrate_pose(pose, float(v), float(w), DT_S)
        poses[k] = pose
    noise = cfg.pose_noise_std_m * np.random.default_rng(8).standard_normal((ticks, 3))
    noise[:, 2] = 0.0  # no heading noise: the heading passes exactly
    assert f.heading_gain == 1.0
    err = _filtered_errors(f, poses, speeds, noise)[500:]
    derived = cfg.pose_noise_std_m * math.sqrt(f.gain / (2.0 - f.gain))
    assert np.std(err[:, :2], axis=0) == pytest.approx([derived, derived], rel=0.10)
    assert np.abs(err[:, 2]).max() < 1e-9  # integrate_pose is the world's own closed form
    assert f.residual_std_m == pytest.approx(derived)


def test_the_bounds_on_the_filtered_pose_hold_on_the_worlds_own_errors() -> None:
    """The world's bias, drift and noise (world.realism.Sensors, the Burger profile's), filtered:
    the filtered error exceeds the bound with the filtered white part at most at 5× the tail
    (as the unfiltered bound's own test), and that bound is below the unfiltered one."""
    n, ticks = 200, 250
    f = _filter(BURGER)
    sensors = Sensors(BURGER, n=n, dt_s=DT_S, seed=3)
    truth = np.zeros((n, 3))
    estimates: list[PoseEstimate | None] = [None] * n
    own_bound = BURGER.pose_error_bound(white_std_m=f.residual_std_m)
    pair_bound = BURGER.pair_error_bound(white_std_m=f.residual_std_m)
    assert own_bound < BURGER.pose_error_bound_m and pair_bound < BURGER.pair_error_bound_m
    own_over = pair_over = 0
    for k in range(ticks):
        measured = sensors.measured_pose(truth)
        err = np.empty((n, 2))
        for i in range(n):
            x, y, th = measured[i]
            odom, estimates[i] = f.update(estimates[i], _odom(k + 1, (x, y, th), 0.0, 0.0))
            err[i] = (odom.x_m, odom.y_m)
        own_over += int(np.sum(np.hypot(err[:, 0], err[:, 1]) > own_bound))
        diff = err[0::2] - err[1::2]
        pair_over += int(np.sum(np.hypot(diff[:, 0], diff[:, 1]) > pair_bound))
    assert own_over <= 5 * ERROR_TAIL_PROB * n * ticks
    assert pair_over <= 5 * ERROR_TAIL_PROB * (n // 2) * ticks


def test_a_jump_or_a_restarted_clock_takes_the_measurement() -> None:
    f = _filter(BURGER)
    est: PoseEstimate | None = None
    rng = np.random.default_rng(1)
    for k in range(1, 100):
        nx, ny = 0.005 * rng.standard_normal(2)
        odom, est = f.update(est, _odom(k, (1.0 + nx, 2.0 + ny, 0.3), 0.0, 0.0))
    assert odom.x_m != 1.0 + nx  # filtering
    jumped = _odom(100, (1.5, 2.0, 0.3), 0.0, 0.0)  # 0.5 m: a relocalization
    assert 0.5 > f.gate_m
    odom, est = f.update(est, jumped)
    assert (odom.x_m, odom.y_m) == (1.5, 2.0)
    turned = _odom(101, (1.5, 2.0, 0.8), 0.0, 0.0)  # the heading jumps by 0.5 rad: restart
    assert 0.5 > f.gate_rad
    odom, est = f.update(est, turned)
    assert (odom.x_m, odom.y_m, odom.theta_rad) == (1.5, 2.0, 0.8)
    restarted = _odom(3, (1.51, 2.0, 0.3), 0.0, 0.0)  # the clock ran back: a restarted source
    odom, est = f.update(est, restarted)
    assert (odom.x_m, odom.y_m) == (1.51, 2.0)
    late = _odom(3 + round(0.3 / DT_S), (1.52, 2.0, 0.3), 0.0, 0.0)  # a 0.3 s gap
    odom, _ = f.update(est, late)
    assert (odom.x_m, odom.y_m) == (1.52, 2.0)
    # A small step within the gate is filtered, not taken: the second sample since the restart
    # is averaged with the first (gain ½), and from the (2/K − 1)-th on the steady gain holds.
    odom, est = f.update(est, _odom(4, (1.52, 2.0, 0.3), 0.0, 0.0))
    assert odom.x_m == pytest.approx(1.515)
    for tick in range(5, 5 + math.ceil(1.0 / f.gain)):
        odom, est = f.update(est, _odom(tick, (1.52, 2.0, 0.3), 0.0, 0.0))
    before = odom.x_m
    odom, est = f.update(est, _odom(tick + 1, (1.53, 2.0, 0.3), 0.0, 0.0))
    assert odom.x_m == pytest.approx(before + f.gain * (1.53 - before))


def test_an_ideal_scenario_passes_odometry_unchanged() -> None:
    assert pose_filter(RealismConfig(), dt_s=DT_S, v_max_mps=0.22, accel_max_mps2=1.0) is None
    # No white position noise, only bias and drift: nothing to average either.
    quiet = dataclasses.replace(BURGER, pose_noise_std_m=0.0)
    assert pose_filter(quiet, dt_s=DT_S, v_max_mps=0.22, accel_max_mps2=1.0) is None
    assert build_controller(load_scenario("circle"), 0).odom_filter is None
    scenario = load_scenario("circle", realism="turtlebot3")
    off = dataclasses.replace(
        scenario, control=dataclasses.replace(scenario.control, filter_odometry=False)
    )
    controller = build_controller(off, 0)
    assert controller.odom_filter is None
    assert controller.robot.robust_margin_m > build_controller(scenario, 0).robot.robust_margin_m


def test_the_peer_carries_the_filtered_position() -> None:
    scenario = load_scenario("circle", realism="turtlebot3")
    ctrl = build_controller(scenario, 0)
    start = scenario.robots[0].start
    state = ctrl.initial_state()
    odom = _odom(1, (start.x_m, start.y_m, start.theta_rad), 0.0, 0.0)
    _, state, _ = ctrl.step(state, Observation(odom=odom))
    odom = _odom(2, (start.x_m + 0.004, start.y_m - 0.003, start.theta_rad), 0.0, 0.0)
    _, state, _ = ctrl.step(state, Observation(odom=odom))
    peer = ctrl.peer_message(odom, state)
    assert state.pose_estimate is not None
    est = state.pose_estimate.odom
    assert (peer.x_m, peer.y_m) == (est.x_m, est.y_m)
    assert peer.x_m == pytest.approx(start.x_m + 0.002)  # the mean of the two so far
    assert odom.x_m == start.x_m + 0.004


def test_the_residual_formula_matches_a_simulated_recursion() -> None:
    """e_k = (1 − K)(e_{k−1} + m_k) + K n_k with white m and n: its sample σ against the closed
    form (200 000 steps, ≈ 2 % at K = 0.2; tolerance 5 %)."""
    k, sn, sm = 0.2, 0.005, 0.001
    rng = np.random.default_rng(2)
    n, m = sn * rng.standard_normal(200000), sm * rng.standard_normal(200000)
    e, out = 0.0, np.empty(200000)
    for i in range(200000):
        e = (1.0 - k) * (e + m[i]) + k * n[i]
        out[i] = e
    expected = residual_white_std_m(gain=k, noise_std_m=sn, model_std_m=sm)
    assert np.std(out[100:]) == pytest.approx(expected, rel=0.05)

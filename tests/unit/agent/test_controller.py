"""The controller end to end, built from shipped scenarios: scripted odometry, peers and scans
in, commands and diagnostics out (STYLE.md point 8).

Tolerances. The QP (daqp) returns exact active-set solutions, except that a row missed by less
than its primal tolerance 1e-6 may be treated as satisfied (see test_qp.py), so a z from the QP
agrees with a closed-form z to QP_TOL = 2e-6 (the limit rows have unit normals). A command
inherits that through v = v₀ + z_t·dt and ω = z_n / v.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.build import build_controller
from agent.control.barriers import Disc, pair_row
from agent.control.controller import Controller, Observation
from agent.control.modes import CbfMode
from agent.control.pipeline import stale_peer_margin_m
from agent.control.tracking import homing_accel, turn_in_place_rate, z_bounds
from swarm.geometry import vector_to_body
from swarm.messages import Odom, Peer, QpStatus, Scan
from swarm.scenario import load_scenario

QP_TOL = 2e-6
DT = 0.02  # 50 Hz in every shipped scenario


def _controller(name: str, robot_id: int = 0, *, mode: str | None = None) -> Controller:
    return build_controller(load_scenario(name, mode=mode), robot_id)


@pytest.fixture(scope="module")
def tracking() -> Controller:
    return _controller("tracking")


@pytest.fixture(scope="module")
def headon() -> Controller:
    return _controller("headon")


def _odom(*, t: float, x: float, y: float, theta: float, v: float) -> Odom:
    return Odom(t_s=t, tick=round(t / DT), x_m=x, y_m=y, theta_rad=theta, v_mps=v, omega_radps=0.0)


def _peer(  # noqa: PLR0917 - the positional order is (x, y, vx, vy) as in the message
    pid: int, t: float, x: float, y: float, vx: float, vy: float, ax: float = 0.0, ay: float = 0.0
) -> Peer:
    return Peer(
        t_s=t,
        tick=round(t / DT),
        id=pid,
        x_m=x,
        y_m=y,
        vx_mps=vx,
        vy_mps=vy,
        ax_mps2=ax,
        ay_mps2=ay,
        radius_m=0.15,
    )


def _within_limits(ctrl: Controller, v: float, omega: float) -> None:
    lim = ctrl.robot.limits
    assert math.isfinite(v) and math.isfinite(omega)
    assert abs(v) <= lim.v_max_mps
    assert abs(omega) <= lim.omega_max_radps


# --- mode tracking ------------------------------------------------------------------------------


def test_tracking_at_rest_does_not_spike(tracking: Controller) -> None:
    """The lab solution divides z_n by v ≈ 0 on the first tick (23 rad/s). Here: |ω| ≤ ω_max,
    turning left towards the goal (2, 1) from heading 0, and not backing up."""
    state = tracking.initial_state()
    for t in (0.0, DT, 2 * DT):
        cmd, _, diag = tracking.step(state, Observation(odom=_odom(t=t, x=0, y=0, theta=0, v=0)))
        _within_limits(tracking, cmd.v_mps, cmd.omega_radps)
        assert diag.qp_status == QpStatus.NO_QP
        assert cmd.v_mps >= 0.0
        if t > 0:
            assert cmd.omega_radps > 0.0
    # The exact law would ask for z_n / v: at v = 1e-6 that is ~10⁴ rad/s.
    cmd, _, diag = tracking.step(state, Observation(odom=_odom(t=DT, x=0, y=0, theta=0, v=1e-6)))
    assert (
        abs(vector_to_body(diag.z_track, 0.0)[1] / 1e-6)
        > 100 * tracking.robot.limits.omega_max_radps
    )
    _within_limits(tracking, cmd.v_mps, cmd.omega_radps)


def _unicycle(odom: Odom, v: float, omega: float) -> Odom:
    """Exact integration over one tick of ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω (constant v, ω)."""
    th = odom.theta_rad
    if abs(omega) < 1e-9:
        x, y = odom.x_m + v * DT * math.cos(th), odom.y_m + v * DT * math.sin(th)
    else:
        x = odom.x_m + v / omega * (math.sin(th + omega * DT) - math.sin(th))
        y = odom.y_m - v / omega * (math.cos(th + omega * DT) - math.cos(th))
    return Odom(
        t_s=odom.t_s + DT,
        tick=odom.tick + 1,
        x_m=x,
        y_m=y,
        theta_rad=th + omega * DT,
        v_mps=v,
        omega_radps=omega,
    )


def test_tracking_closed_loop_reaches_the_goal_within_limits(tracking: Controller) -> None:
    """The lab's run_fb_lin example on an ideal unicycle: every command within limits, and the
    robot ends within the scenario's goal tolerance (5 cm) of (2, 1)."""
    odom, state = _odom(t=0.0, x=0.0, y=0.0, theta=0.0, v=0.0), tracking.initial_state()
    for _ in range(round(30.0 / DT)):
        cmd, state, _ = tracking.step(state, Observation(odom=odom))
        _within_limits(tracking, cmd.v_mps, cmd.omega_radps)
        # |Δv| per tick is bounded by accel_max·dt (z_t is clipped to ±accel_max).
        assert abs(cmd.v_mps - odom.v_mps) <= tracking.robot.limits.accel_max_mps2 * DT + 1e-12
        odom = _unicycle(odom, cmd.v_mps, cmd.omega_radps)
    assert math.hypot(odom.x_m - 2.0, odom.y_m - 1.0) < 0.05
    assert abs(odom.v_mps) < 0.01


def test_a_robot_late_at_the_end_of_its_reference_goes_home_at_speed(
    tracking: Controller,
) -> None:
    """Once the reference has ended the nominal input is the homing law (tracking.homing_accel),
    not the PD on the goal: 1 m short of (2, 1) and facing it, the robot is within the 5 cm
    tolerance in 1 m / v_max + 0.5 s (the PD with ω_n = 0.8 rad/s would crawl the last 0.4 m
    in ~4 s), every command within limits, and stops there: it holds still from within
    goal_hold_m (pipeline.goal_hold), where it brakes from the homing law's λ·d."""
    traj, cfg, lim = tracking.trajectory, tracking.config, tracking.robot.limits
    heading = math.atan2(1.0, 2.0)
    t0 = traj.end_s + 1.0
    x, y = 2.0 - math.cos(heading), 1.0 - math.sin(heading)
    odom, state = _odom(t=t0, x=x, y=y, theta=heading, v=0.0), tracking.initial_state()
    _, _, diag = tracking.step(state, Observation(odom=odom))
    want = homing_accel(
        p=(x, y),
        v_world=(0.0, 0.0),
        goal=traj.goal_m,
        speed_mps=lim.v_max_mps,
        gain_per_s=cfg.homing_gain_per_s,
        dt_s=DT,
        feedback_max_mps2=cfg.tracking_feedback_max_mps2,
    )
    assert diag.z_track == want
    arrival = None
    for _ in range(round(15.0 / DT)):
        cmd, state, _ = tracking.step(state, Observation(odom=odom))
        _within_limits(tracking, cmd.v_mps, cmd.omega_radps)
        odom = _unicycle(odom, cmd.v_mps, cmd.omega_radps)
        if arrival is None and math.hypot(odom.x_m - 2.0, odom.y_m - 1.0) <= 0.05:
            arrival = odom.t_s - t0
    assert arrival is not None and arrival <= 1.0 / lim.v_max_mps + 0.5
    assert math.hypot(odom.x_m - 2.0, odom.y_m - 1.0) < cfg.goal_hold_m
    assert odom.v_mps == 0.0 and odom.omega_radps == 0.0


# --- mode state -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def circle_pair() -> tuple[Controller, Controller]:
    """Robot 0 of the circle scenario in mode state and, with the same trajectory, mode tracking."""
    return _controller("circle"), _controller("circle", mode="tracking")


@settings(max_examples=200, deadline=None)
@given(
    t=st.floats(min_value=0.0, max_value=30.0),
    dx=st.floats(min_value=-0.5, max_value=0.5),
    dy=st.floats(min_value=-0.5, max_value=0.5),
    theta=st.floats(min_value=-math.pi, max_value=math.pi),
    speed=st.floats(min_value=0.05, max_value=0.22),
    backwards=st.booleans(),
)
def test_state_without_peers_is_tracking(
    *,
    circle_pair: tuple[Controller, Controller],
    t: float,
    dx: float,
    dy: float,
    theta: float,
    speed: float,
    backwards: bool,
) -> None:
    """No neighbours, no arena: the QP only holds the actuator box, which is aligned with Q's
    eigenvectors (both in the body frame), so its Q-projection is the per-axis clip of mode
    tracking — whether or not z_track is inside the box."""
    state_ctrl, track_ctrl = circle_pair
    v = -speed if backwards else speed
    p_d = state_ctrl.trajectory.sample(t)[0]
    odom = _odom(t=t, x=p_d[0] + dx, y=p_d[1] + dy, theta=theta, v=v)
    cmd_s, st_s, diag_s = state_ctrl.step(state_ctrl.initial_state(), Observation(odom=odom))
    cmd_t, _, diag_t = track_ctrl.step(track_ctrl.initial_state(), Observation(odom=odom))
    assert diag_s.qp_status == QpStatus.OK
    assert diag_s.bias == (0.0, 0.0)
    assert diag_s.n_constraints == 0 and diag_s.n_active == 0
    assert st_s.qp_failures == 0
    np.testing.assert_allclose(diag_s.z_track, diag_t.z_track, rtol=0, atol=0)
    np.testing.assert_allclose(diag_s.z_safe, diag_t.z_safe, rtol=0, atol=QP_TOL)
    assert cmd_s.v_mps == pytest.approx(cmd_t.v_mps, abs=QP_TOL * DT)
    assert cmd_s.omega_radps == pytest.approx(cmd_t.omega_radps, abs=QP_TOL / speed)
    # Strictly inside the box the QP is inactive: z_safe = z_track.
    lo, hi, zn_max = z_bounds(v_mps=v, dt_s=DT, limits=state_ctrl.robot.limits)
    zt, zn = vector_to_body(diag_s.z_track, theta)
    if lo + 1e-4 < zt < hi - 1e-4 and abs(zn) < zn_max - 1e-4:
        np.testing.assert_allclose(diag_s.z_safe, diag_s.z_track, rtol=0, atol=1e-9)


def _head_on(headon: Controller, *, gap_m: float, v: float, v_peer: float):
    t = 8.0
    x = headon.trajectory.sample(t)[0][0]  # on the reference, moving at about its speed
    odom = _odom(t=t, x=x, y=0.0, theta=0.0, v=v)
    peer = _peer(1, t, x + gap_m, 0.0, -v_peer, 0.0)
    return odom, peer


def test_head_on_peer_makes_the_qp_brake_and_steer_right(headon: Controller) -> None:
    odom, peer = _head_on(headon, gap_m=1.0, v=0.2, v_peer=0.2)
    state = headon.initial_state()
    free, _, diag_free = headon.step(state, Observation(odom=odom))
    cmd, new_state, diag = headon.step(state, Observation(odom=odom, peers=[peer]))
    assert diag_free.n_active == 0
    assert diag.qp_status == QpStatus.OK
    assert diag.n_constraints == 1
    assert diag.n_active >= 1
    assert new_state.qp_failures == 0
    assert cmd.v_mps < free.v_mps  # brakes harder than without the peer
    assert cmd.omega_radps < 0.0  # keeps right (clockwise from heading +x)
    assert diag.bias[1] < 0.0
    _within_limits(headon, cmd.v_mps, cmd.omega_radps)
    # The applied z satisfies the (half-share) pair row, on its boundary.
    cfg = headon.config
    disc = Disc(peer.x_m, peer.y_m, peer.vx_mps, peer.vy_mps, 0.0, 0.0, 0.35, 0.5)
    row = pair_row((odom.x_m, odom.y_m), (0.2, 0.0), disc, cfg.k1_per_s, cfg.k2_per_s2)
    assert row.h == pytest.approx(diag.min_h, abs=1e-12)
    slack = row.ax * diag.z_safe[0] + row.ay * diag.z_safe[1] - row.b
    assert slack == pytest.approx(0.0, abs=QP_TOL)


def _assert_braking_fallback(ctrl: Controller, odom: Odom, peers: list[Peer]) -> None:
    state = ctrl.initial_state()
    cmd, new_state, diag = ctrl.step(state, Observation(odom=odom, peers=peers))
    assert diag.qp_status == QpStatus.INFEASIBLE
    assert new_state.qp_failures == state.qp_failures + 1
    assert abs(cmd.v_mps) < abs(odom.v_mps)  # decelerates
    _within_limits(ctrl, cmd.v_mps, cmd.omega_radps)
    # ... as hard as the limits allow (here: to a stop or by accel_max·dt).
    a = ctrl.robot.limits.accel_max_mps2
    expected = math.copysign(max(abs(odom.v_mps) - a * DT, 0.0), odom.v_mps)
    assert cmd.v_mps == pytest.approx(expected, abs=1e-12)
    # Counted on every failing tick.
    _, newer, _ = ctrl.step(new_state, Observation(odom=odom, peers=peers))
    assert newer.qp_failures == state.qp_failures + 2


def test_overlapping_peer_beyond_the_turn_rate_limit_is_infeasible(headon: Controller) -> None:
    """Peer overlapping on the left (h < 0), closing sideways at 0.3 m/s, the ego crawling at
    0.04 m/s: the pair row needs z_y ≤ −0.147 m/s² but |z_n| ≤ |v| ω_max = 0.114 m/s²."""
    t = 8.0
    odom = _odom(t=t, x=0.0, y=0.0, theta=0.0, v=0.04)
    _assert_braking_fallback(headon, odom, [_peer(1, t, 0.0, 0.3, 0.0, -0.3)])


def test_pinched_between_two_closing_peers_is_infeasible(headon: Controller) -> None:
    """Two overlapping peers closing from both sides at 0.5 m/s: the two rows want z_y of
    opposite signs, infeasible whatever the limits."""
    t = 8.0
    odom = _odom(t=t, x=0.0, y=0.0, theta=0.0, v=0.2)
    peers = [_peer(1, t, 0.0, 0.3, 0.0, -0.5), _peer(2, t, 0.0, -0.3, 0.0, 0.5)]
    _assert_braking_fallback(headon, odom, peers)


def test_own_and_far_peers_are_ignored(headon: Controller) -> None:
    odom, _ = _head_on(headon, gap_m=1.0, v=0.2, v_peer=0.2)
    t = odom.t_s
    peers = [
        _peer(0, t, odom.x_m + 0.5, 0.0, -0.2, 0.0),  # our own message echoed back
        _peer(1, t, odom.x_m + 3.5, 0.0, -0.2, 0.0),  # beyond the 3 m sensing radius
    ]
    _, _, diag = headon.step(headon.initial_state(), Observation(odom=odom, peers=peers))
    assert diag.n_constraints == 0


def test_silent_peer_is_predicted_no_further_than_the_timeout(headon: Controller) -> None:
    """A Peer 10 s old, last seen moving: a standing disc where it would be after
    ``peer_timeout_s`` (its robot's watchdog stops it), not 10 s further along — widened by
    the stale-Peer margin, since it may have stopped anywhere on the way."""
    odom, _ = _head_on(headon, gap_m=1.0, v=0.2, v_peer=0.2)
    t, timeout = odom.t_s, headon.config.peer_timeout_s
    old = _peer(1, t - 10.0, odom.x_m + 2.0, 0.0, -0.1, 0.0)
    _, _, diag = headon.step(headon.initial_state(), Observation(odom=odom, peers=[old]))
    gap = 2.0 - 0.1 * timeout
    margin = stale_peer_margin_m(age_s=timeout, period_s=DT, speed_mps=0.1, accel_max_mps2=1.0)
    assert margin == pytest.approx(0.5 * (timeout - DT) ** 2)  # the swerve bound dominates
    assert diag.n_constraints == 1
    assert diag.min_h == pytest.approx(gap**2 - (0.35 + margin) ** 2, abs=1e-12)


coord = st.floats(min_value=-3.0, max_value=3.0)
vel = st.floats(min_value=-0.4, max_value=0.4)
acc = st.floats(min_value=-1.0, max_value=1.0)


@st.composite
def observations(draw: st.DrawFn) -> Observation:
    t = draw(st.floats(min_value=0.0, max_value=40.0))
    odom = _odom(
        t=t,
        x=draw(coord),
        y=draw(coord),
        theta=draw(st.floats(min_value=-2 * math.pi, max_value=2 * math.pi)),
        v=draw(st.floats(min_value=-0.3, max_value=0.3)),  # also beyond ±v_max (after a stop)
    )
    n = draw(st.integers(min_value=0, max_value=6))
    peers = [
        _peer(
            draw(st.integers(min_value=0, max_value=9)),
            t - draw(st.sampled_from([0.0, DT, 0.1, 2.0])),  # 2 s: a silent neighbour
            draw(coord),
            draw(coord),
            draw(vel),
            draw(vel),
            draw(acc),
            draw(acc),
        )
        for _ in range(n)
    ]
    return Observation(odom=odom, peers=peers)


@pytest.fixture(scope="module")
def every_mode() -> list[Controller]:
    return [_controller("circle", 2), _controller("headon", 1), _controller("tracking")]


@settings(max_examples=300, deadline=None)
@given(obs=observations())
def test_every_command_is_within_limits(every_mode: list[Controller], obs: Observation) -> None:
    for ctrl in every_mode:
        state = ctrl.initial_state()
        cmd, new_state, diag = ctrl.step(state, obs)
        _within_limits(ctrl, cmd.v_mps, cmd.omega_radps)
        assert np.all(np.isfinite(diag.z_safe)) and np.all(np.isfinite(diag.bias))
        assert new_state.steps == state.steps + 1
        assert cmd.t_s == obs.odom.t_s and cmd.tick == obs.odom.tick
        if diag.qp_status == QpStatus.OK:
            # The QP's z respects the actuator bounds (to the feasibility tolerance).
            lo, hi, zn_max = z_bounds(v_mps=obs.odom.v_mps, dt_s=DT, limits=ctrl.robot.limits)
            zt, zn = vector_to_body(diag.z_safe, obs.odom.theta_rad)
            assert lo - 1e-5 <= zt <= hi + 1e-5
            assert abs(zn) <= zn_max + 1e-5


# --- mode brake ---------------------------------------------------------------------------------

BEAMS = 360


def _wall_scan(*, t: float, x_wall_m: float | None, half_width_m: float = 1.0) -> Scan:
    """A scan (body frame) of a wall x = x_wall_m across the robot's path, or of nothing."""
    ang = -math.pi + 2 * math.pi / BEAMS * np.arange(BEAMS)
    ranges = np.full(BEAMS, np.inf)
    if x_wall_m is not None:
        cos_to_wall = np.cos(ang) * math.copysign(1.0, x_wall_m)
        facing = cos_to_wall > 1e-6
        r = abs(x_wall_m) / np.where(facing, cos_to_wall, 1.0)
        hit = facing & (np.abs(r * np.sin(ang)) <= half_width_m)
        ranges = np.where(hit, r, np.inf)
    return Scan(
        t_s=t,
        tick=round(t / DT),
        angle_min_rad=-math.pi,
        angle_increment_rad=2 * math.pi / BEAMS,
        range_min_m=0.12,
        range_max_m=3.5,
        ranges_m=ranges.astype(np.float32),
    )


@pytest.fixture(scope="module")
def brake() -> Controller:
    return _controller("tracking", mode="brake")


def _brake_bound(ctrl: Controller, gap_m: float) -> float:
    """Largest v with ḣ ≥ −γh for the wall's closest point straight ahead: h = gap² − D²,
    ḣ = −2·gap·v, D = radius + margin (a scan point has no radius)."""
    D = ctrl.robot.radius_m + ctrl.robot.safety_margin_m
    return ctrl.config.brake_gamma_per_s * (gap_m**2 - D**2) / (2 * gap_m)


@pytest.mark.parametrize("gap_m", [0.25, 0.5])
def test_brake_limits_the_speed_towards_a_wall(brake: Controller, gap_m: float) -> None:
    t = 5.0
    odom = _odom(t=t, x=0.0, y=0.0, theta=0.0, v=0.2)
    cmd, state, diag = brake.step(
        brake.initial_state(), Observation(odom=odom, scan=_wall_scan(t=t, x_wall_m=gap_m))
    )
    bound = _brake_bound(brake, gap_m)  # 0.045 m/s at 0.25 m, 0.21 at 0.5 m
    assert diag.qp_status == QpStatus.OK
    if bound < 0.2:
        assert diag.n_active >= 1
        assert cmd.v_mps == pytest.approx(bound, abs=QP_TOL)  # minimally invasive
        assert cmd.v_mps < odom.v_mps
    assert cmd.v_mps <= bound + QP_TOL
    _within_limits(brake, cmd.v_mps, cmd.omega_radps)
    # The scan is kept in the state: the next tick without a scan is still constrained.
    cmd2, _, _ = brake.step(state, Observation(odom=odom))
    assert cmd2.v_mps <= bound + QP_TOL


def test_brake_backs_off_a_wall_inside_the_barrier(brake: Controller) -> None:
    """A wall 0.18 m ahead is inside D = 0.2 m (h < 0): the row needs v ≤ −0.021 m/s."""
    t = 5.0
    odom = _odom(t=t, x=0.0, y=0.0, theta=0.0, v=0.2)
    cmd, _, diag = brake.step(
        brake.initial_state(), Observation(odom=odom, scan=_wall_scan(t=t, x_wall_m=0.18))
    )
    assert diag.qp_status == QpStatus.OK
    assert diag.min_h < 0.0
    assert cmd.v_mps <= 0.0
    assert cmd.v_mps == pytest.approx(_brake_bound(brake, 0.18), abs=QP_TOL)


@pytest.mark.parametrize("x_wall_m", [None, -0.25])
def test_brake_without_obstacles_ahead_is_tracking(
    brake: Controller, tracking: Controller, x_wall_m: float | None
) -> None:
    """Nothing in range, or a wall behind while driving forward: the nominal command."""
    for t, v, theta in ((5.0, 0.2, 0.0), (2.0, 0.1, 0.3), (0.5, 0.0, 0.0)):
        odom = _odom(t=t, x=0.1 * t, y=0.05 * t, theta=theta, v=v)
        scan = _wall_scan(t=t, x_wall_m=x_wall_m)
        cmd_b, _, diag = brake.step(brake.initial_state(), Observation(odom=odom, scan=scan))
        cmd_t, _, _ = tracking.step(tracking.initial_state(), Observation(odom=odom))
        assert diag.qp_status == QpStatus.OK
        assert diag.n_active == 0
        assert cmd_b.v_mps == pytest.approx(cmd_t.v_mps, abs=1e-9)
        assert cmd_b.omega_radps == pytest.approx(cmd_t.omega_radps, abs=1e-9)


def test_stale_peer_margin_is_zero_for_one_period_and_bounds_a_stop_or_a_swerve() -> None:
    kw = {"period_s": DT, "speed_mps": 0.2, "accel_max_mps2": 1.0}
    assert stale_peer_margin_m(age_s=DT, **kw) == 0.0  # lockstep: the nominal case
    assert stale_peer_margin_m(age_s=DT * (1 + 1e-12), **kw) == 0.0  # tick-time rounding
    # 0.4 s stale: stopped at once it is 0.2 · 0.38 = 7.6 cm behind the prediction; a full
    # swerve at the acceleration limit moves it ½ · 1 · 0.38² = 7.2 cm: the larger one.
    assert stale_peer_margin_m(age_s=0.4, **kw) == pytest.approx(0.2 * (0.4 - DT))
    # standing still, only the acceleration term remains
    assert stale_peer_margin_m(age_s=1.0, **{**kw, "speed_mps": 0.0}) == pytest.approx(
        0.5 * (1.0 - DT) ** 2
    )


def test_an_old_peer_message_widens_the_pair_distance(headon: Controller) -> None:
    """The same neighbour, predicted to the same place, seen through a fresh and a 0.4 s old
    Peer: the old one counts as closer (smaller h) by the stale margin."""
    odom, fresh = _head_on(headon, gap_m=1.2, v=0.2, v_peer=0.2)
    fresh = _peer(1, odom.t_s - DT, fresh.x_m + 0.2 * DT, 0.0, -0.2, 0.0)
    old = _peer(1, odom.t_s - 0.4, fresh.x_m + 0.2 * (0.4 - DT), 0.0, -0.2, 0.0)
    state = headon.initial_state()
    _, _, d_fresh = headon.step(state, Observation(odom=odom, peers=[fresh]))
    _, _, d_old = headon.step(state, Observation(odom=odom, peers=[old]))
    gap = 1.2
    margin = 0.2 * (0.4 - DT)
    assert d_fresh.min_h == pytest.approx(gap**2 - 0.35**2, abs=1e-9)
    assert d_old.min_h == pytest.approx(gap**2 - (0.35 + margin) ** 2, abs=1e-9)


def test_inside_the_margin_the_robot_never_drives_towards_its_neighbour(headon: Controller) -> None:
    """A neighbour 0.32 m ahead (inside the 0.35 m barrier distance: h < 0), standing, the ego
    driving at it at 0.12 m/s: whatever the recovery rows allow, the forward speed is braked
    by accel_max·dt a tick and never grows, and the reported acceleration (the Peer's) is the
    braking one."""
    t = 8.0
    peer = _peer(1, t, 0.32, 0.0, 0.0, 0.0)
    odom = _odom(t=t, x=0.0, y=0.0, theta=0.0, v=0.12)
    state = headon.initial_state()
    dv = headon.robot.limits.accel_max_mps2 * DT
    cmd, new_state, diag = headon.step(state, Observation(odom=odom, peers=[peer]))
    assert diag.min_h < 0.0
    assert cmd.v_mps <= 0.12 - dv + 1e-12
    assert new_state.z_applied[0] == pytest.approx((cmd.v_mps - 0.12) / DT, abs=1e-9)
    _within_limits(headon, cmd.v_mps, cmd.omega_radps)


def test_at_rest_facing_away_from_a_blocked_way_the_robot_turns_to_the_free_side(
    headon: Controller,
) -> None:
    """At rest a robot turns in place towards its nominal input or away from it (it may back
    up). Facing exactly away from it, with a neighbour standing in the way back, that turn is
    zero and backing up is barred by the barrier: the robot would stand there for good (a
    deadlock seen on random layouts). It aims instead at the QP's answer as a robot with
    lateral freedom would have it — along the neighbour's barrier, to the side — and turns."""
    t = 8.0
    x = headon.trajectory.sample(t)[0][0]
    peer = _peer(1, t, x + 0.37, 0.0, 0.0, 0.0)  # standing just outside D = 0.35 m, ahead
    at_rest = _odom(t=t, x=x, y=0.0, theta=0.0, v=0.0)
    probe = headon.step(headon.initial_state(), Observation(odom=at_rest, peers=[peer]))[2]
    z_nom = np.add(probe.z_track, probe.bias)  # independent of the heading at rest
    assert z_nom[0] > 0.0  # the way on is towards the neighbour
    away = _odom(t=t, x=x, y=0.0, theta=math.atan2(z_nom[1], z_nom[0]) + math.pi, v=0.0)
    cmd, _, diag = headon.step(headon.initial_state(), Observation(odom=away, peers=[peer]))
    assert diag.qp_status == QpStatus.OK
    assert abs(cmd.omega_radps) > 0.1  # turning (the old rule: exactly 0)
    _within_limits(headon, cmd.v_mps, cmd.omega_radps)


def _counting_solves(ctrl: Controller) -> list[int]:
    """Wrap the controller's QP so that each solve is counted (``count[0]``)."""
    count = [0]
    impl = ctrl.impl
    assert isinstance(impl, CbfMode)
    qp = impl.qp
    solve = qp.solve

    def counted() -> Any:
        count[0] += 1
        return solve()

    qp.solve = counted  # type: ignore[method-assign]
    return count


def test_at_rest_the_turn_is_solved_for_only_when_the_nominal_input_is_barred() -> None:
    """The at-rest aim needs a second QP only when z_nom breaks a row: parked at its goal with
    neighbours well clear (z_nom meets every row, so it is the free answer), one solve per tick;
    at rest facing a neighbour standing in the way, two. The command is the same either way:
    with z_nom free, the skipped solve would have returned z_nom, on its own line."""
    ctrl = _controller("headon")
    count = _counting_solves(ctrl)
    goal = ctrl.trajectory.goal_m
    t = ctrl.trajectory.end_s + 5.0
    parked = _odom(t=t, x=goal[0] + 0.003, y=goal[1] - 0.002, theta=0.3, v=0.0)
    clear = [_peer(1, t - DT, goal[0] + 1.0, goal[1] + 0.5, 0.0, 0.0)]
    cmd, _, diag = ctrl.step(ctrl.initial_state(), Observation(odom=parked, peers=clear))
    assert diag.qp_status == QpStatus.OK and count[0] == 1
    z_nom = np.add(diag.z_track, diag.bias)
    want = turn_in_place_rate(
        heading_hint=(float(z_nom[0]), float(z_nom[1])),
        theta_rad=0.3,
        heading_gain_per_s=ctrl.config.heading_gain_per_s,
        omega_max_radps=ctrl.robot.limits.omega_max_radps,
    )
    assert cmd.omega_radps == pytest.approx(want, abs=1e-9)
    t = 8.0
    x = ctrl.trajectory.sample(t)[0][0]
    blocked = [_peer(1, t - DT, x + 0.37, 0.0, 0.0, 0.0)]
    ctrl.step(
        ctrl.initial_state(),
        Observation(odom=_odom(t=t, x=x, y=0.0, theta=math.pi, v=0.0), peers=blocked),
    )
    assert count[0] == 3


def test_only_mode_brake_keeps_the_scan_as_world_points(brake: Controller) -> None:
    """Mode brake constrains the closest scan point of each sector, so it keeps the scan in
    world coordinates; mode vision folds the scan into its own tracks and must not pay for
    the conversion as well (a cost found in ``swarm bench perception``)."""
    t = 5.0
    odom = _odom(t=t, x=1.0, y=-0.5, theta=0.3, v=0.1)
    scan = _wall_scan(t=t, x_wall_m=1.0)
    _, braked, _ = brake.step(brake.initial_state(), Observation(odom=odom, scan=scan))
    assert braked.scan_points_world.shape[0] == np.isfinite(scan.ranges_m).sum() > 0
    vision = _controller("vision", mode="vision")
    _, seen, _ = vision.step(vision.initial_state(), Observation(odom=odom, scan=scan))
    assert not hasattr(seen, "scan_points_world")  # its state has no room for them at all

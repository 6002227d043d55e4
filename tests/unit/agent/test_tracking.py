"""Feedback linearization and tracking: pole placement against np.roots, frame changes, the
exact A(q̃)⁻¹ z of the lab against np.linalg.solve, the singularity rule, and the actuator
bounds on z.

Tolerances. A(q̃) = [[cos θ, −v sin θ], [sin θ, v cos θ]] has singular values 1 and |v|, so its
condition number is max(1, |v|)/min(1, |v|) ≤ 10³ for the |v| ∈ [10⁻³, 1] drawn here: the two
solutions of A w = z agree to ≈ 10³ ε_mach relative, and 1e-9 relative is a wide margin.
Frame rotations are orthogonal, so a round trip is exact to a few ε_mach·|z|.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.control.tracking import (
    Limits,
    TrackingGains,
    clip_to_limits,
    homing_accel,
    tracking_accel,
    z_bounds,
    z_to_command,
)
from swarm.geometry import vector_to_body, vector_to_world, wrap_angle

LIMITS = Limits(v_max_mps=0.22, omega_max_radps=2.84, accel_max_mps2=1.0)
HUGE = Limits(v_max_mps=1e9, omega_max_radps=1e9, accel_max_mps2=1e9)
DT = 0.02

angles = st.floats(min_value=-10.0, max_value=10.0)
zs = st.tuples(st.floats(min_value=-5.0, max_value=5.0), st.floats(min_value=-5.0, max_value=5.0))


def _lab_command(
    z: tuple[float, float], *, theta: float, v: float, dt: float, limits: Limits
) -> tuple[float, float]:
    """The lab's w = A(q̃)⁻¹ z (eq. 6/23), v integrated from w₁, ω = w₂, then saturated."""
    A = np.array([[math.cos(theta), -v * math.sin(theta)], [math.sin(theta), v * math.cos(theta)]])
    w1, w2 = np.linalg.solve(A, np.array(z))
    v_next = float(np.clip(v + w1 * dt, -limits.v_max_mps, limits.v_max_mps))
    omega = float(np.clip(w2, -limits.omega_max_radps, limits.omega_max_radps))
    return v_next, omega


def _close_normwise(got: tuple[float, float], want: tuple[float, float]) -> None:
    """‖got − want‖ ≤ 1e-9 ‖want‖: the error bound of a backward-stable 2×2 solve is normwise
    (cond(A)·ε_mach·‖w‖), so a tiny component is only accurate relative to the larger one."""
    err = math.hypot(got[0] - want[0], got[1] - want[1])
    assert err <= 1e-9 * math.hypot(*want) + 1e-300


# --- pole placement ---------------------------------------------------------------------------


@pytest.mark.parametrize("zeta", [0.2, 0.7, 1.0, 1.5, 4.0])
@pytest.mark.parametrize("omega_n", [0.1, 0.8, 3.0])
def test_from_poles_places_the_requested_poles(omega_n: float, zeta: float) -> None:
    g = TrackingGains.from_poles(omega_n_radps=omega_n, zeta=zeta)
    wanted = np.array(
        [-zeta * omega_n + omega_n * np.sqrt(complex(zeta**2 - 1)) * sign for sign in (1, -1)]
    )
    # The polynomial with these roots is s² + K_d s + K_p (coefficients to rounding).
    np.testing.assert_allclose(np.real(np.poly(wanted)), [1.0, g.kd_per_s, g.kp_per_s2], rtol=1e-12)
    roots = np.roots([1.0, g.kd_per_s, g.kp_per_s2])
    # A double root (ζ = 1) is only determined to ≈ √ε_mach·ω_n ≈ 1.5e-8·ω_n by np.roots.
    tol = 1e-6 * omega_n if zeta == 1.0 else 1e-10 * omega_n
    key = lambda r: (round(r.real, 6), r.imag)  # noqa: E731
    np.testing.assert_allclose(sorted(roots, key=key), sorted(wanted, key=key), atol=tol)
    assert np.all(np.real(roots) < 0)


def test_from_poles_rejects_nonpositive() -> None:
    with pytest.raises(ValueError):
        TrackingGains.from_poles(omega_n_radps=0.0, zeta=1.0)
    with pytest.raises(ValueError):
        TrackingGains.from_poles(omega_n_radps=1.0, zeta=-0.5)


def test_tracking_accel_is_the_pd_law() -> None:
    g = TrackingGains(kp_per_s2=0.64, kd_per_s=1.6)
    z = tracking_accel(
        p=(1.0, 2.0), v_world=(0.1, -0.2), p_d=(1.5, 1.0), v_d=(0.2, 0.0), a_d=(0.05, -0.1), gains=g
    )
    expected = np.array([0.05, -0.1]) + 1.6 * np.array([0.1, 0.2]) + 0.64 * np.array([0.5, -1.0])
    np.testing.assert_allclose(z, expected, rtol=0, atol=1e-15)


@settings(max_examples=200)
@given(
    e=st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)),
    de=st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)),
    cap=st.floats(min_value=0.05, max_value=2.0),
)
def test_tracking_accel_saturates_the_feedback_only(
    e: tuple[float, float], de: tuple[float, float], cap: float
) -> None:
    """sat(K_d ė + K_p e) in norm: the feed-forward p̈_d passes unchanged, the feedback keeps its
    direction, and below the cap the law is the linear one exactly."""
    g = TrackingGains(kp_per_s2=0.64, kd_per_s=1.6)
    a_d = (0.05, -0.1)
    kw = dict(p=(0.0, 0.0), v_world=(0.0, 0.0), p_d=e, v_d=de, a_d=a_d, gains=g)
    free = np.array(tracking_accel(**kw)) - a_d
    capped = np.array(tracking_accel(**kw, feedback_max_mps2=cap)) - a_d
    norm = np.linalg.norm(free)
    if norm <= cap:
        np.testing.assert_allclose(capped, free, rtol=0, atol=1e-15)
    else:
        assert np.linalg.norm(capped) == pytest.approx(cap, rel=1e-12)
        np.testing.assert_allclose(capped, free * cap / norm, rtol=0, atol=1e-12)


# --- the homing law (after the reference has ended) -----------------------------------------

HOME = dict(speed_mps=0.22, gain_per_s=2.0, dt_s=DT)


def test_homing_near_the_goal_is_a_critically_damped_pd() -> None:
    """Within speed/λ of the goal and below the cap: z = K_v λ e − K_v ṗ with K_v = 4λ."""
    lam = 2.0
    z = homing_accel(p=(1.0, 1.0), v_world=(0.01, 0.02), goal=(1.03, 0.98), **HOME)
    want = (4 * lam * lam * 0.03 - 4 * lam * 0.01, 4 * lam * lam * -0.02 - 4 * lam * 0.02)
    np.testing.assert_allclose(z, want, rtol=0, atol=1e-12)
    kp, kd = 4 * lam * lam, 4 * lam  # a double pole at −2λ: critically damped
    np.testing.assert_allclose(np.roots([1.0, kd, kp]), [-2 * lam, -2 * lam], atol=1e-6)


def test_homing_far_from_the_goal_holds_the_speed() -> None:
    """Far away it asks for ``speed_mps`` straight at the goal: nothing more once the robot
    moves so, the capped acceleration towards it from rest, and braking when faster."""
    z = homing_accel(p=(0.0, 0.0), v_world=(0.22, 0.0), goal=(2.0, 0.0), **HOME)
    np.testing.assert_allclose(z, (0.0, 0.0), rtol=0, atol=1e-15)
    z = homing_accel(
        p=(0.0, 0.0), v_world=(0.0, 0.0), goal=(0.0, -2.0), feedback_max_mps2=0.35, **HOME
    )
    np.testing.assert_allclose(z, (0.0, -0.35), rtol=0, atol=1e-15)
    z = homing_accel(p=(0.0, 0.0), v_world=(0.3, 0.0), goal=(2.0, 0.0), **HOME)
    assert z[0] < 0.0


def test_homing_gain_drops_with_a_long_period() -> None:
    """A 0.25 s period (an agent answering every 12th tick) lowers λ to 1 / (4 dt) = 1 s⁻¹, so
    K_v dt = 1: the same law as λ = 1 at any period."""
    kw = dict(p=(0.0, 0.0), v_world=(0.05, -0.01), goal=(0.04, 0.03), speed_mps=0.22)
    slow = homing_accel(**kw, gain_per_s=2.0, dt_s=0.25)
    np.testing.assert_allclose(slow, homing_accel(**kw, gain_per_s=1.0, dt_s=DT), atol=1e-15)


@settings(max_examples=60, deadline=None)
@given(d0=st.floats(0.06, 3.0), v0=st.floats(0.0, 0.22), lateral=st.floats(-0.05, 0.05))
def test_homing_brings_a_late_robot_home_at_speed(d0: float, v0: float, lateral: float) -> None:
    """On the double integrator as the world integrates it (the speed for the next tick held
    over the tick), from d0 along x with speed v0 towards the goal and some sideways drift: it
    is within the 5 cm tolerance by d0 / v_max + 0.3 s (accelerating to v_max at the 0.35 m/s²
    cap takes ≤ 0.63 s and costs ≤ 0.14 s over cruising there, the slow-down inside 11 cm
    ≈ 0.15 s), passes the goal by at most 1 cm (the capped deceleration 0.35 m/s² is below
    λ·v_max = 0.44 m/s², so at the corner of min(λ d, v_max) it lags the linear law by a few
    mm) and then stays, ending at the goal to 1e-6 m."""
    p = np.array([0.0, 0.0])
    v = np.array([v0, lateral])
    goal = (d0, 0.0)
    arrival = None
    overshoot = 0.0
    for k in range(int((d0 / 0.22 + 10.0) / DT)):
        z = homing_accel(p=tuple(p), v_world=tuple(v), goal=goal, feedback_max_mps2=0.35, **HOME)
        v = v + np.asarray(z) * DT
        p = p + v * DT
        overshoot = max(overshoot, p[0] - d0)
        inside = math.hypot(p[0] - d0, p[1]) <= 0.05
        if arrival is None and inside:
            arrival = (k + 1) * DT
        elif arrival is not None:
            assert inside
    assert arrival is not None and arrival <= d0 / 0.22 + 0.3
    assert overshoot <= 0.01
    np.testing.assert_allclose(p, goal, rtol=0, atol=1e-6)


# --- frames -----------------------------------------------------------------------------------


@settings(max_examples=200)
@given(z=zs, theta=angles)
def test_body_world_round_trip(z: tuple[float, float], theta: float) -> None:
    tol = 4 * np.finfo(float).eps * (1 + np.hypot(*z))
    np.testing.assert_allclose(
        vector_to_world(vector_to_body(z, theta), theta), z, rtol=0, atol=tol
    )
    np.testing.assert_allclose(
        vector_to_body(vector_to_world(z, theta), theta), z, rtol=0, atol=tol
    )


def test_body_frame_axes() -> None:
    # Heading +y: a world +y acceleration is along-track, world −x is to the left.
    np.testing.assert_allclose(vector_to_body((0.0, 1.0), math.pi / 2), (1.0, 0.0), atol=1e-15)
    np.testing.assert_allclose(vector_to_body((-1.0, 0.0), math.pi / 2), (0.0, 1.0), atol=1e-15)


# --- A(q̃)⁻¹ z ---------------------------------------------------------------------------------


@settings(max_examples=300)
@given(
    z=zs,
    theta=angles,
    speed=st.floats(min_value=1e-3, max_value=1.0),
    backwards=st.booleans(),
)
def test_z_to_command_is_the_exact_inverse(
    z: tuple[float, float], theta: float, speed: float, backwards: bool
) -> None:
    v = -speed if backwards else speed
    got = z_to_command(
        z,
        theta_rad=theta,
        v_mps=v,
        dt_s=DT,
        limits=HUGE,
        heading_hint=z,
        v_singular_mps=1e-12,
        heading_gain_per_s=4.0,
    )
    _close_normwise(got, _lab_command(z, theta=theta, v=v, dt=DT, limits=HUGE))


@settings(max_examples=300)
@given(z=zs, theta=angles, speed=st.floats(min_value=0.02, max_value=0.3), backwards=st.booleans())
def test_z_to_command_saturates_like_the_lab_inverse(
    z: tuple[float, float], theta: float, speed: float, backwards: bool
) -> None:
    """Above the default threshold (0.02 m/s) with the TurtleBot's limits: the saturated exact
    inverse."""
    v = -speed if backwards else speed
    got = z_to_command(
        z,
        theta_rad=theta,
        v_mps=v,
        dt_s=DT,
        limits=LIMITS,
        heading_hint=(1.0, 0.0),
        v_singular_mps=0.02,
        heading_gain_per_s=4.0,
    )
    _close_normwise(got, _lab_command(z, theta=theta, v=v, dt=DT, limits=LIMITS))


# --- the singularity rule ---------------------------------------------------------------------


def _singular(
    hint: tuple[float, float], *, theta: float, v: float = 0.0, z: tuple[float, float] | None = None
) -> tuple[float, float]:
    return z_to_command(
        hint if z is None else z,
        theta_rad=theta,
        v_mps=v,
        dt_s=DT,
        limits=LIMITS,
        heading_hint=hint,
        v_singular_mps=0.02,
        heading_gain_per_s=4.0,
    )


@settings(max_examples=300)
@given(
    theta=angles,
    bearing=st.floats(min_value=-math.pi, max_value=math.pi),
    mag=st.floats(min_value=1e-3, max_value=10.0),
    v=st.floats(min_value=-0.0199, max_value=0.0199),
)
def test_singular_rule_turns_towards_the_hint_within_limits(
    theta: float, bearing: float, mag: float, v: float
) -> None:
    """|v| below the threshold: |ω| ≤ ω_max; ω turns the nose towards the hint when it is
    ahead (|Δψ| < π/2) and the tail towards it when it is behind, by the smaller turn."""
    hint = (mag * math.cos(theta + bearing), mag * math.sin(theta + bearing))
    v_cmd, omega = _singular(hint, theta=theta, v=v)
    assert abs(omega) <= LIMITS.omega_max_radps
    assert abs(v_cmd) <= LIMITS.v_max_mps
    rel = wrap_angle(bearing)  # hint bearing relative to the heading
    if abs(abs(rel) - math.pi / 2) < 1e-6 or abs(rel) < 1e-9 or abs(abs(rel) - math.pi) < 1e-9:
        return  # ties and already aligned: no sign to check
    turn = rel if abs(rel) < math.pi / 2 else wrap_angle(rel - math.pi)
    assert abs(turn) <= math.pi / 2
    assert math.copysign(1.0, omega) == math.copysign(1.0, turn)
    assert abs(omega) == pytest.approx(min(4.0 * abs(turn), LIMITS.omega_max_radps), rel=1e-9)


def test_singular_rule_backs_up_when_the_hint_is_behind() -> None:
    # Heading +x, desired acceleration behind and slightly to the left.
    v_cmd, omega = _singular((-1.0, 0.1), theta=0.0)
    assert v_cmd < 0.0  # v integrates z_t < 0: reverse
    assert omega < 0.0  # clockwise: the tail (at π) swings towards the hint (at π − 0.0997)
    assert omega == pytest.approx(-4.0 * math.atan2(0.1, 1.0), rel=1e-12)
    # Ahead and to the left: forward and counter-clockwise.
    v_cmd, omega = _singular((1.0, 0.1), theta=0.0)
    assert v_cmd > 0.0
    assert omega > 0.0


def test_singular_rule_at_rest_never_spikes() -> None:
    """The lab solution divides by v ≈ 0 and asks for 23 rad/s at start; here the turn is
    capped at ω_max whatever the lateral demand."""
    for lateral in (1e-3, 0.1, 1.0, 100.0):
        _, omega = _singular((0.0, lateral), theta=0.0, v=1e-6)
        assert 0.0 < omega <= LIMITS.omega_max_radps
    assert _singular((0.0, 0.0), theta=1.0) == (0.0, 0.0)


# --- actuator bounds on z -----------------------------------------------------------------------


@settings(max_examples=300)
@given(v=st.floats(min_value=-0.22, max_value=0.22), dt=st.floats(min_value=1e-3, max_value=0.5))
def test_z_bounds_keep_the_next_speed_within_limits(v: float, dt: float) -> None:
    lo, hi, zn_max = z_bounds(v_mps=v, dt_s=dt, limits=LIMITS)
    a = LIMITS.accel_max_mps2
    assert -a <= lo <= hi <= a
    tol = 1e-12
    for zt in (lo, hi):
        assert abs(v + zt * dt) <= LIMITS.v_max_mps + tol
    # The tightest such bounds: one of the two limits is active at each end.
    assert lo == pytest.approx(max(-a, (-LIMITS.v_max_mps - v) / dt), rel=1e-12, abs=1e-15)
    assert hi == pytest.approx(min(a, (LIMITS.v_max_mps - v) / dt), rel=1e-12, abs=1e-15)
    assert zn_max == pytest.approx(abs(v) * LIMITS.omega_max_radps, rel=1e-15)


@pytest.mark.parametrize("v", [0.3, -0.3, 1.0])
def test_z_bounds_outside_the_speed_range_decelerate(v: float) -> None:
    lo, hi, _ = z_bounds(v_mps=v, dt_s=DT, limits=LIMITS)
    assert lo <= hi
    assert abs(v + hi * DT) < abs(v) and abs(v + lo * DT) < abs(v)
    assert max(abs(lo), abs(hi)) <= LIMITS.accel_max_mps2


@settings(max_examples=300)
@given(
    z=zs,
    theta=angles,
    v=st.floats(min_value=-0.22, max_value=0.22),
)
def test_clip_to_limits_respects_the_bounds(z: tuple[float, float], theta: float, v: float) -> None:
    out = clip_to_limits(z, theta_rad=theta, v_mps=v, dt_s=DT, limits=LIMITS)
    lo, hi, zn_max = z_bounds(v_mps=v, dt_s=DT, limits=LIMITS)
    zt, zn = vector_to_body(out, theta)
    tol = 1e-12
    assert lo - tol <= zt <= hi + tol
    assert abs(zn) <= zn_max + tol
    # Per axis: unchanged where inside, at the bound where outside.
    zt0, zn0 = vector_to_body(z, theta)
    assert zt == pytest.approx(min(max(zt0, lo), hi), abs=tol)
    assert zn == pytest.approx(min(max(zn0, -zn_max), zn_max), abs=tol)


@settings(max_examples=200)
@given(
    theta=angles,
    v=st.floats(min_value=0.05, max_value=0.2),
    ft=st.floats(min_value=-0.99, max_value=0.99),
    fn=st.floats(min_value=-0.99, max_value=0.99),
)
def test_clip_to_limits_is_the_identity_inside(
    theta: float, v: float, ft: float, fn: float
) -> None:
    lo, hi, zn_max = z_bounds(v_mps=v, dt_s=DT, limits=LIMITS)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    z = vector_to_world((mid + ft * half, fn * zn_max), theta)
    out = clip_to_limits(z, theta_rad=theta, v_mps=v, dt_s=DT, limits=LIMITS)
    np.testing.assert_allclose(out, z, rtol=0, atol=1e-14)

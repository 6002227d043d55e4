"""Feedback linearization of the unicycle by dynamic extension (lab section 1.1).

The unicycle ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω has no invertible decoupling matrix from
u = (v, ω) to p̈ = (ẍ, ÿ). Appending v to the state (q̃ = [x, y, θ, v], w = [v̇, ω]) gives

    p̈ = A(q̃) w,   A(q̃) = [[cos θ, −v sin θ], [sin θ, v cos θ]],   det A = v,

so for v ≠ 0 the input w = A⁻¹ z turns the robot into the double integrator p̈ = z. In the body
frame this is simply ``w₁ = z_t`` (the along-track part of z) and ``w₂ = z_n / v`` (the lateral
part divided by speed); v is integrated from w₁ and ω = w₂.

Tracking law on the double integrator: ``z = p̈_d + K_d ė + K_p e`` with e = p_d − p. The error
obeys ë + K_d ė + K_p e = 0; gains come from pole placement, ``K_p = ω_n²``, ``K_d = 2 ζ ω_n``.
The defaults (ω_n = 0.8 rad/s, ζ = 1: a double pole at −0.8, no overshoot) keep the feedback part
of z at ≈ 0.1 m/s² for a 0.15 m error, well inside the lateral authority |z_n| ≤ v ω_max
(≈ 0.62 m/s² at cruise) that the turn-rate limit leaves, so the loop does not saturate in normal
tracking.

Actuator limits become linear bounds on z in the body frame (see :func:`z_bounds`):
``v + z_t dt`` within ±v_max, |z_t| ≤ accel_max and |z_n| ≤ |v| ω_max.

**Singularity rule (v → 0).** When |v| < ``v_singular_mps`` the lateral authority vanishes
(|z_n| ≤ |v| ω_max ≈ 0), so z_n / v carries no information and dividing by v is what makes the
official lab solution spike to 23 rad/s at start. In that region we turn in place towards the
desired acceleration direction instead: ω = sat(k_h · Δψ, ω_max), where Δψ is the heading error
to the direction of z (or of −z, whichever needs the smaller turn, so the robot may back up), and
v still integrates z_t. Turning in place does not move the robot's centre, so it is safe for every
barrier. Once |v| grows past the threshold the exact law takes over.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from swarm.geometry import Vec2, vector_to_body, vector_to_world, wrap_angle


@dataclass(frozen=True)
class TrackingGains:
    kp_per_s2: float
    kd_per_s: float

    @classmethod
    def from_poles(cls, *, omega_n_radps: float, zeta: float) -> TrackingGains:
        """Pole placement for ë + K_d ė + K_p e = 0: poles at −ζω_n ± ω_n√(ζ² − 1)."""
        if omega_n_radps <= 0 or zeta <= 0:
            raise ValueError("omega_n_radps and zeta must be > 0")
        return cls(kp_per_s2=omega_n_radps**2, kd_per_s=2.0 * zeta * omega_n_radps)


@dataclass(frozen=True)
class Limits:
    v_max_mps: float
    omega_max_radps: float
    accel_max_mps2: float


def tracking_accel(
    *,
    p: Vec2,
    v_world: Vec2,
    p_d: Vec2,
    v_d: Vec2,
    a_d: Vec2,
    gains: TrackingGains,
    feedback_max_mps2: float = math.inf,
) -> Vec2:
    """z_track = p̈_d + sat(K_d (ṗ_d − ṗ) + K_p (p_d − p)).

    The feedback part is saturated in norm at ``feedback_max_mps2``: a robot far behind its
    reference (held up by others) then heads for it at a bounded acceleration instead of a pull
    that grows with the error and overrides everything else in the nominal input. A saturated
    PD on the double integrator stays globally asymptotically stable, and within the bound
    (|e| ≲ 0.3 m with the default gains) it is exactly the linear law.
    """
    fx, fy = _saturated(
        gains.kd_per_s * (v_d[0] - v_world[0]) + gains.kp_per_s2 * (p_d[0] - p[0]),
        gains.kd_per_s * (v_d[1] - v_world[1]) + gains.kp_per_s2 * (p_d[1] - p[1]),
        feedback_max_mps2,
    )
    return a_d[0] + fx, a_d[1] + fy


def _saturated(fx: float, fy: float, norm_max: float) -> Vec2:
    """(fx, fy) scaled down to norm ``norm_max`` when it is longer (direction kept)."""
    norm = math.hypot(fx, fy)
    if norm > norm_max:
        return fx * norm_max / norm, fy * norm_max / norm
    return fx, fy


def homing_accel(
    *,
    p: Vec2,
    v_world: Vec2,
    goal: Vec2,
    speed_mps: float,
    gain_per_s: float,
    dt_s: float,
    feedback_max_mps2: float = math.inf,
) -> Vec2:
    """z_home = sat(K_v (v_home − ṗ)) with v_home = ê · min(λ d, speed): the nominal input
    once the reference has ended (d the distance to the goal, ê its direction).

    A robot that was held up reaches the end of its reference still short of the goal, and the
    tracking PD then brings it home as (1 + ω_n t) e^(−ω_n t): 4 s from 0.4 m to the 5 cm
    tolerance with the default ω_n = 0.8 rad/s. This law heads for the goal at ``speed_mps``
    and slows down only within ``speed_mps / λ`` of it (11 cm at 0.22 m/s with λ = 2 s⁻¹).
    K_v = 4λ makes the linear region critically damped (z = K_v λ e − K_v ṗ: a PD with a double
    pole at −2λ), and λ is lowered to 1 / (4 dt) when the period is long (an agent answering
    only every few ticks) so that K_v dt ≤ 1 and the velocity loop cannot overshoot. A robot on
    schedule arrives with e ≈ 0 and ṗ ≈ 0, where both laws ask for nothing: switching at the
    end of the reference is continuous for it.
    """
    ex, ey = goal[0] - p[0], goal[1] - p[1]
    d = math.hypot(ex, ey)
    lam = min(gain_per_s, 0.25 / dt_s)
    k = min(lam, speed_mps / d) if d > 1e-12 else lam  # v_home = k e
    kv = 4.0 * lam
    return _saturated(kv * (k * ex - v_world[0]), kv * (k * ey - v_world[1]), feedback_max_mps2)


def z_bounds(*, v_mps: float, dt_s: float, limits: Limits) -> tuple[float, float, float]:
    """Bounds on z in the body frame: (z_t_min, z_t_max, z_n_max) with |z_n| ≤ z_n_max.

    z_t is the along-track and z_n the lateral (left-positive) component of z. The speed bound
    applies to the speed commanded for the next tick, v + z_t·dt.
    """
    a = limits.accel_max_mps2
    lo = max(-a, (-limits.v_max_mps - v_mps) / dt_s)
    hi = min(a, (limits.v_max_mps - v_mps) / dt_s)
    if lo > hi:  # v outside ±v_max already (e.g. after a watchdog): decelerate towards the range
        lo = hi = -a if v_mps > 0 else a
    return lo, hi, abs(v_mps) * limits.omega_max_radps


def clip_to_limits(z: Vec2, *, theta_rad: float, v_mps: float, dt_s: float, limits: Limits) -> Vec2:
    """The closest z within the actuator bounds in the body-frame box (tracking mode, fallback)."""
    zt, zn = vector_to_body(z, theta_rad)
    lo, hi, zn_max = z_bounds(v_mps=v_mps, dt_s=dt_s, limits=limits)
    return vector_to_world((min(max(zt, lo), hi), min(max(zn, -zn_max), zn_max)), theta_rad)


def turn_in_place_rate(
    *, heading_hint: Vec2, theta_rad: float, heading_gain_per_s: float, omega_max_radps: float
) -> float:
    """ω of the singularity rule: turn towards ``heading_hint`` (or away from it, whichever is
    the smaller turn, so that the robot may back up), saturated at ±ω_max."""
    hx, hy = heading_hint
    if hx * hx + hy * hy < 1e-12:
        return 0.0
    dpsi = wrap_angle(math.atan2(hy, hx) - theta_rad)
    if abs(dpsi) > 0.5 * math.pi:  # backing up needs the smaller turn
        dpsi = wrap_angle(dpsi - math.pi)
    return min(max(heading_gain_per_s * dpsi, -omega_max_radps), omega_max_radps)


def z_to_command(
    z: Vec2,
    *,
    theta_rad: float,
    v_mps: float,
    dt_s: float,
    limits: Limits,
    heading_hint: Vec2,
    v_singular_mps: float,
    heading_gain_per_s: float,
) -> tuple[float, float]:
    """w = A(q̃)⁻¹ z, v integrated from w₁, ω = w₂, with the singularity rule; → (v, ω).

    ``heading_hint`` is the direction the robot would like to move in when it is too slow to
    steer (the nominal z); it decides the in-place turn and is ignored above ``v_singular_mps``.
    Below it the lateral acceleration actually produced is v·ω_turn, not z_n: a safety filter
    must pin z_n to that value (see :func:`singular_zn`) for its prediction to hold.
    """
    zt, zn = vector_to_body(z, theta_rad)
    v_next = v_mps + zt * dt_s
    if abs(v_mps) >= v_singular_mps:
        omega = zn / v_mps
    else:
        omega = turn_in_place_rate(
            heading_hint=heading_hint,
            theta_rad=theta_rad,
            heading_gain_per_s=heading_gain_per_s,
            omega_max_radps=limits.omega_max_radps,
        )
    w_max = limits.omega_max_radps
    v_max = limits.v_max_mps
    return min(max(v_next, -v_max), v_max), min(max(omega, -w_max), w_max)

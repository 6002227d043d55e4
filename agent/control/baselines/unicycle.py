"""What the baselines share: the unicycle seen as a single integrator at a point ahead of it.

**Near-identity diffeomorphism.** For the unicycle ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω take the
point a projection distance l ahead of the centre, ``p_l = p + l e`` with e = (cos θ, sin θ)
and e⊥ = (−sin θ, cos θ). Its velocity is ``ṗ_l = v e + l ω e⊥``: the map (v, ω) ↦ ṗ_l is
invertible for every l > 0, so p_l is a single integrator ``ṗ_l = u`` under

    v = eᵀ u,      ω = e⊥ᵀ u / l.

**Realizable velocities.** Over one tick the robot can give p_l exactly the velocities u with

    eᵀ u  ∈ [max(−v_max, v₀ − a_max dt), min(v_max, v₀ + a_max dt)]
    |e⊥ᵀ u| ≤ l ω_max

(v₀ the current speed): the image of the actuator limits, acceleration included. Both baselines
choose u inside this set, so the map above never saturates and the unicycle moves p_l with the u
the method chose (up to the O(dt²) arc of one zero-order-hold tick). The Robotarium instead
bounds ‖u‖ and saturates (v, ω) after the map; that can break the certificate, this cannot.
With l = 5 cm and a Burger's 2.84 rad/s the lateral bound is 0.142 m/s.

**Goal.** The nominal velocity is the Robotarium's single-integrator position controller,
``u_nom = k (goal − p)``, saturated in norm at the cruise speed. It is applied to p_l but its
error is the centre's: with ``k (goal − p_l)`` the centre would come to rest exactly l = 5 cm from
the goal — the goal tolerance — so "reached" would be decided by rounding. The two differ by at
most k·l = 0.05 m/s, which the saturation hides until the last 0.2 m.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from agent.control.tracking import Limits
from swarm.geometry import Vec2

Arena = tuple[Vec2, Vec2]  # (min corner, max corner) of an axis-aligned arena, m


class Neighbour(NamedTuple):
    """Another robot as a baseline sees it (world frame, from its ``Peer`` message)."""

    x_m: float  # centre, predicted to the current time
    y_m: float
    vx_mps: float  # centre velocity
    vy_mps: float
    distance_m: float  # centre separation to keep: r_i + r_j + safety margin
    cooperative: bool  # runs the same method and takes its share (False: silent, stopped robot)


class VelocityBox(NamedTuple):
    """The realizable p_l velocities of one tick, in the body frame (see module docstring)."""

    forward_min_mps: float  # bounds on eᵀ u
    forward_max_mps: float
    lateral_max_mps: float  # bound on |e⊥ᵀ u|


def projected_point(*, x_m: float, y_m: float, theta_rad: float, distance_m: float) -> Vec2:
    """p_l = p + l e."""
    return x_m + distance_m * math.cos(theta_rad), y_m + distance_m * math.sin(theta_rad)


def unicycle_to_si(
    *, v_mps: float, omega_radps: float, theta_rad: float, distance_m: float
) -> Vec2:
    """ṗ_l = v e + l ω e⊥."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    lw = distance_m * omega_radps
    return v_mps * c - lw * s, v_mps * s + lw * c


def si_to_unicycle(u: Vec2, *, theta_rad: float, distance_m: float) -> tuple[float, float]:
    """(v, ω) = (eᵀ u, e⊥ᵀ u / l), the inverse of :func:`unicycle_to_si`."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return c * u[0] + s * u[1], (-s * u[0] + c * u[1]) / distance_m


def saturate(v_mps: float, omega_radps: float, limits: Limits) -> tuple[float, float]:
    """Clip (v, ω) to the actuator limits (a no-op for u inside the :class:`VelocityBox`, up to
    rounding; kept so that no command ever leaves the limits)."""
    v_max, w_max = limits.v_max_mps, limits.omega_max_radps
    return min(max(v_mps, -v_max), v_max), min(max(omega_radps, -w_max), w_max)


def velocity_box(*, v_mps: float, dt_s: float, limits: Limits, distance_m: float) -> VelocityBox:
    """The p_l velocities the unicycle realizes over the next tick from speed ``v_mps``."""
    dv = limits.accel_max_mps2 * dt_s
    lo = max(-limits.v_max_mps, v_mps - dv)
    hi = min(limits.v_max_mps, v_mps + dv)
    if lo > hi:  # faster than v_max already (cannot happen in the world): slow down
        lo = hi = v_mps - dv if v_mps > 0 else v_mps + dv
    return VelocityBox(lo, hi, distance_m * limits.omega_max_radps)


def braking_command(*, v_mps: float, dt_s: float, limits: Limits) -> tuple[float, float]:
    """The fallback of an infeasible step: no turning, and the speed brought towards zero as
    fast as the acceleration limit allows — from at most the speed limit (odometry beyond it is
    a glitch the base could not have followed: the command stays within the limits)."""
    dv = limits.accel_max_mps2 * dt_s
    v_mps = min(max(v_mps, -limits.v_max_mps), limits.v_max_mps)
    v = max(v_mps - dv, 0.0) if v_mps > 0 else min(v_mps + dv, 0.0)
    return v, 0.0


def go_to_goal(*, p: Vec2, goal: Vec2, gain_per_s: float, speed_max_mps: float) -> Vec2:
    """u_nom = k (goal − p), saturated in norm at ``speed_max_mps``."""
    ux, uy = gain_per_s * (goal[0] - p[0]), gain_per_s * (goal[1] - p[1])
    norm = math.hypot(ux, uy)
    if norm > speed_max_mps:
        ux, uy = ux * speed_max_mps / norm, uy * speed_max_mps / norm
    return ux, uy


WALL_NORMALS: tuple[Vec2, ...] = ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0))


def wall_distances(p: Vec2, arena: Arena) -> list[tuple[Vec2, float]]:
    """(inward unit normal, signed distance of p from the wall) for the x_min, x_max, y_min,
    y_max walls of an axis-aligned arena."""
    (x0, y0), (x1, y1) = arena
    dists = (p[0] - x0, x1 - p[0], p[1] - y0, y1 - p[1])
    return list(zip(WALL_NORMALS, dists, strict=True))

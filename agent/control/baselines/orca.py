"""Baseline ``orca``: optimal reciprocal collision avoidance.

van den Berg, Guy, Lin & Manocha, "Reciprocal n-body collision avoidance", Robotics Research
(ISRR 2009), Springer STAR 70, 2011; implemented from the paper's geometry, no code is taken
from RVO2. Each robot treats its projected point p_l (see
:mod:`~agent.control.baselines.unicycle`) as a holonomic agent with velocity u and maps the
chosen u to (v, ω) by the near-identity map, which is exact for the velocities it is allowed to
choose (the realizable box).

**Velocity obstacle.** For neighbour j at relative position p = p_j − p_l with combined radius
R = r_i + r_j + margin + l (l paid on the ego side, as in the robotarium baseline: separation of
p_l from p_j by R keeps the centres r_i + r_j + margin apart), the velocity obstacle truncated at
the time horizon τ is the set of relative velocities that collide within τ::

    VO^τ = { w : ∃ t ∈ (0, τ], ‖t w − p‖ < R }

— the cone from the origin tangent to the disc D(p, R), cut off by the disc D(p/τ, R/τ).

**ORCA half-plane.** With the current relative velocity w₀ = u⁰ − v_j (u⁰ the robot's own p_l
velocity from odometry, v_j the neighbour's centre velocity from its Peer message), u is the
smallest change that puts w₀ on the boundary of VO^τ and n the boundary's outward normal there::

    u = argmin_{w ∈ ∂VO^τ} ‖w − w₀‖ − w₀,     ORCA_j = { x : (x − (u⁰ + ½ u)) · n ≥ 0 }.

The closest boundary point is on the cut-off arc when w − p/τ points back towards the origin
within the arc's angular sector — ``(w − p/τ)·p < 0`` and ``((w − p/τ)·p)² > R²‖w − p/τ‖²``
(the sector's half-angle φ has cos φ = R/‖p‖) — and otherwise on the leg on w's side of p (left
leg: p rotated by +asin(R/‖p‖)). Each robot takes half of u (reciprocity); a silent neighbour
(stopped by the world's watchdog) gets the full u. Robots already overlapping use the time step
dt instead of τ: w must leave D(p/dt, R/dt) within one tick.

**Walls** (hard): a static half-plane obstacle at distance d − c (c = r + margin + l) is
reached within τ_w exactly by the velocities with n·x < −(d − c)/τ_w (n the inward normal), so
its constraint is n·x ≥ −max(d − c, 0)/τ_w (at or past the clearance: do not go further).

**Linear programs** (as in the paper). The new velocity is the point of
``D(0, v_max) ∩ box ∩ walls ∩ ⋂_j ORCA_j`` closest to the preferred velocity — a 2-D problem
solved incrementally: add one half-plane at a time; the current optimum either satisfies it, or
the new optimum lies on its boundary line, a 1-D problem over the line's chord of the disc cut by
the half-planes already added. When the half-planes of other robots leave no feasible point, the
paper's 3-D linear program minimizes the largest penetration δ = max_j (b_j − n_j·x) instead
(x ∈ D(0, v_max), box and walls kept hard). It is solved incrementally too: when half-plane i is
penetrated more than the current δ, the new optimum makes i the worst, δ = b_i − n_i·x, and the
other added half-planes j become (n_j − n_i)·x ≥ b_j − b_i (penetrating j no more than i): a
2-D problem with objective "maximise n_i·x". The paper permutes the half-planes at random (the
expected O(n) time bound); with at most ``max_neighbors`` half-planes the O(n²) worst case is a
few hundred line operations, so the order stays fixed (closest neighbour first) and a run stays
deterministic.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from agent.control.baselines.unicycle import (
    Arena,
    Neighbour,
    Vec2,
    VelocityBox,
    wall_distances,
)
from swarm.config.baselines import OrcaConfig

EPS = 1e-12  # slack of the LPs' comparisons (m/s; the half-plane normals are unit vectors)
ACTIVE_EDGE_MPS = 1e-6  # a half-plane is active when the velocity is within this of its edge (m/s)


class HalfPlane(NamedTuple):
    """The velocities x with ``n · x ≥ b`` (n a unit vector)."""

    nx: float
    ny: float
    b: float  # m/s


# --- the ORCA half-plane -------------------------------------------------------------------------
def vo_boundary_change(
    *,
    rel_position: Vec2,
    rel_velocity: Vec2,
    radius_m: float,
    time_horizon_s: float,
    dt_s: float,
) -> tuple[Vec2, Vec2]:
    """(u, n): the smallest change of the relative velocity ``rel_velocity`` (ego − other)
    onto the boundary of the truncated velocity obstacle, and the outward normal there.
    ``rel_position`` is other − ego."""
    px, py = rel_position
    vx, vy = rel_velocity
    dist2 = px * px + py * py
    r = radius_m
    if dist2 > r * r:
        inv_tau = 1.0 / time_horizon_s
        wx, wy = vx - px * inv_tau, vy - py * inv_tau  # from the cut-off centre p/τ
        w2 = wx * wx + wy * wy
        dot = wx * px + wy * py
        if dot < 0.0 and dot * dot > r * r * w2:  # closest on the cut-off arc
            wl = math.sqrt(w2)
            nx, ny = wx / wl, wy / wl
            k = r * inv_tau - wl
            return (k * nx, k * ny), (nx, ny)
        leg = math.sqrt(dist2 - r * r)
        if px * vy - py * vx > 0.0:  # left of p (counter-clockwise): the left leg
            dx, dy = (px * leg - py * r) / dist2, (px * r + py * leg) / dist2
            nx, ny = -dy, dx
        else:
            dx, dy = (px * leg + py * r) / dist2, (-px * r + py * leg) / dist2
            nx, ny = dy, -dx
        proj = vx * dx + vy * dy
        return (proj * dx - vx, proj * dy - vy), (nx, ny)
    # Overlapping already: leave the disc D(p/dt, R/dt) within one tick.
    inv_dt = 1.0 / dt_s
    wx, wy = vx - px * inv_dt, vy - py * inv_dt
    wl = math.hypot(wx, wy)
    if wl < EPS:  # exactly at the centre: any direction; away from the neighbour
        pl = math.sqrt(dist2)
        nx, ny = (-px / pl, -py / pl) if pl > 0.0 else (1.0, 0.0)
    else:
        nx, ny = wx / wl, wy / wl
    k = r * inv_dt - wl
    return (k * nx, k * ny), (nx, ny)


def neighbour_lines(
    *,
    p_l: Vec2,
    u_now: Vec2,
    neighbours: Sequence[Neighbour],
    projection_distance_m: float,
    time_horizon_s: float,
    dt_s: float,
) -> tuple[list[HalfPlane], float]:
    """The ORCA half-plane of each neighbour (in the given order) and the smallest pair barrier
    value ‖p_l − p_j‖² − R² among them (NaN when none), for diagnostics comparable with the
    certificate modes."""
    lines = []
    hs = []
    for q in neighbours:
        px, py = q.x_m - p_l[0], q.y_m - p_l[1]
        radius = q.distance_m + projection_distance_m
        (ux, uy), (nx, ny) = vo_boundary_change(
            rel_position=(px, py),
            rel_velocity=(u_now[0] - q.vx_mps, u_now[1] - q.vy_mps),
            radius_m=radius,
            time_horizon_s=time_horizon_s,
            dt_s=dt_s,
        )
        share = 0.5 if q.cooperative else 1.0
        b = nx * (u_now[0] + share * ux) + ny * (u_now[1] + share * uy)
        lines.append(HalfPlane(nx, ny, b))
        hs.append(px * px + py * py - radius * radius)
    return lines, min(hs, default=math.nan)


def wall_lines(
    *, p_l: Vec2, arena: Arena, clearance_m: float, time_horizon_s: float
) -> tuple[list[HalfPlane], float]:
    """Hard half-planes of the four arena walls and the smallest wall barrier value d² − c²."""
    lines = []
    hs = []
    for (nx, ny), d in wall_distances(p_l, arena):
        lines.append(HalfPlane(nx, ny, -max(d - clearance_m, 0.0) / time_horizon_s))
        hs.append(d * d - clearance_m * clearance_m)
    return lines, min(hs, default=math.nan)


def box_lines(theta_rad: float, box: VelocityBox) -> list[HalfPlane]:
    """The realizable box as four hard half-planes."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return [
        HalfPlane(c, s, box.forward_min_mps),
        HalfPlane(-c, -s, -box.forward_max_mps),
        HalfPlane(-s, c, -box.lateral_max_mps),
        HalfPlane(s, -c, -box.lateral_max_mps),
    ]


# --- the linear programs ----------------------------------------------------------------------
def _on_line(
    lines: Sequence[HalfPlane], i: int, *, radius: float, target: Vec2, direction: bool
) -> Vec2 | None:
    """The optimum on the edge of half-plane ``i`` within the disc and half-planes 0..i−1, or
    None when that chord is empty. Objective: closest to ``target``, or (``direction``) farthest
    along the unit vector ``target``."""
    nx, ny, b = lines[i]
    qx, qy = b * nx, b * ny  # the edge's point closest to the origin
    dx, dy = -ny, nx  # the edge's direction
    disc = radius * radius - b * b
    if disc < 0.0:
        return None
    t_hi = math.sqrt(disc)
    t_lo = -t_hi
    for j in range(i):
        mx, my, c = lines[j]
        den = mx * dx + my * dy
        num = c - (mx * qx + my * qy)  # need den · t ≥ num
        if abs(den) <= EPS:
            if num > EPS:  # parallel and entirely outside half-plane j
                return None
            continue
        t = num / den
        if den > 0.0:
            t_lo = max(t_lo, t)
        else:
            t_hi = min(t_hi, t)
        if t_lo > t_hi:
            return None
    along = dx * target[0] + dy * target[1]  # = dᵀ(target − q), since q ⟂ d
    if direction:
        return (qx + t_hi * dx, qy + t_hi * dy) if along > 0.0 else (qx + t_lo * dx, qy + t_lo * dy)
    t = min(max(along, t_lo), t_hi)
    return qx + t * dx, qy + t * dy


def solve_lp2(
    lines: Sequence[HalfPlane], *, radius: float, target: Vec2, direction: bool = False
) -> tuple[int, Vec2]:
    """The 2-D program: the point of D(0, radius) ∩ lines closest to ``target`` (or, with
    ``direction``, farthest along the unit vector ``target``).

    Returns (k, x): k = len(lines) when feasible; otherwise the first half-plane k that could
    not be added, and x the optimum over half-planes 0..k−1.
    """
    tx, ty = target
    if direction:
        x = (tx * radius, ty * radius)
    else:
        norm = math.hypot(tx, ty)
        x = (tx * radius / norm, ty * radius / norm) if norm > radius else (tx, ty)
    for i, (nx, ny, b) in enumerate(lines):
        if nx * x[0] + ny * x[1] < b - EPS:
            on = _on_line(lines, i, radius=radius, target=target, direction=direction)
            if on is None:
                return i, x
            x = on
    return len(lines), x


def solve_lp3(
    lines: Sequence[HalfPlane], *, n_hard: int, start: int, radius: float, x: Vec2
) -> tuple[Vec2, float]:
    """The 3-D program: minimize the largest penetration of the soft half-planes (index ≥
    ``n_hard``) keeping the disc and the hard ones, starting from ``x``, the 2-D optimum over
    half-planes 0..start−1. Returns (x, δ)."""
    delta = 0.0
    for i in range(start, len(lines)):
        ni_x, ni_y, bi = lines[i]
        if bi - (ni_x * x[0] + ni_y * x[1]) <= delta + EPS:
            continue
        projected = list(lines[:n_hard])
        for j in range(n_hard, i):
            mx, my, c = lines[j]
            ax, ay = mx - ni_x, my - ni_y
            norm = math.hypot(ax, ay)
            if norm <= EPS:  # parallel and the same way: j is never the worse of the two
                continue
            projected.append(HalfPlane(ax / norm, ay / norm, (c - bi) / norm))
        k, cand = solve_lp2(projected, radius=radius, target=(ni_x, ni_y), direction=True)
        if k == len(projected):  # else a rounding failure: keep the previous optimum
            x = cand
        delta = bi - (ni_x * x[0] + ni_y * x[1])
    return x, delta


class OrcaResult(NamedTuple):
    u: Vec2  # the new velocity of p_l (meaningless when not feasible)
    feasible: bool  # False: the hard half-planes alone (box, walls) admit no velocity
    relaxed: bool  # the other robots' half-planes conflicted: the 3-D program chose u
    penetration_mps: float  # the largest penetration of a robot half-plane (0 unless relaxed)
    n_active: int  # robot and wall half-planes whose edge u lies on


def orca_velocity(
    *,
    hard: Sequence[HalfPlane],
    soft: Sequence[HalfPlane],
    speed_max_mps: float,
    preferred: Vec2,
    n_walls: int = 0,
) -> OrcaResult:
    """The ORCA velocity: the 2-D program over hard + soft half-planes, the 3-D program when
    the soft ones conflict. The last ``n_walls`` hard half-planes are the walls (counted in
    ``n_active``; the others are the box)."""
    lines = [*hard, *soft]
    n_hard = len(hard)
    k, x = solve_lp2(lines, radius=speed_max_mps, target=preferred)
    if k < n_hard:
        return OrcaResult(x, False, False, math.nan, 0)
    relaxed = k < len(lines)
    delta = 0.0
    if relaxed:
        x, delta = solve_lp3(lines, n_hard=n_hard, start=k, radius=speed_max_mps, x=x)
    counted = lines[n_hard - n_walls :]  # penetrated half-planes count as active too
    n_active = sum(1 for nx, ny, b in counted if nx * x[0] + ny * x[1] - b < ACTIVE_EDGE_MPS)
    return OrcaResult(x, True, relaxed, delta, n_active)


class OrcaStep(NamedTuple):
    u: Vec2  # the new velocity of p_l (meaningless when not feasible)
    feasible: bool
    relaxed: bool
    min_h: float  # smallest ‖p_l − p_j‖² − R² (and wall d² − c²) this tick, NaN when none
    n_rows: int  # robot and wall half-planes
    n_active: int


def orca_step(
    *,
    config: OrcaConfig,
    theta_rad: float,
    p_l: Vec2,
    u_now: Vec2,
    u_pref: Vec2,
    box: VelocityBox,
    neighbours: Sequence[Neighbour],
    arena: Arena | None,
    wall_clearance_m: float,
    speed_max_mps: float,
    dt_s: float,
) -> OrcaStep:
    """One robot's ORCA velocity: a half-plane per neighbour (given closest first), the box and
    the walls hard, the 2-D program towards ``u_pref``, the 3-D one if the robots conflict."""
    soft, min_h = neighbour_lines(
        p_l=p_l,
        u_now=u_now,
        neighbours=neighbours,
        projection_distance_m=config.projection_distance_m,
        time_horizon_s=config.time_horizon_s,
        dt_s=dt_s,
    )
    hard = box_lines(theta_rad, box)
    walls: list[HalfPlane] = []
    if arena is not None:
        walls, min_h_walls = wall_lines(
            p_l=p_l,
            arena=arena,
            clearance_m=wall_clearance_m,
            time_horizon_s=config.time_horizon_walls_s,
        )
        min_h = min_h_walls if math.isnan(min_h) else min(min_h, min_h_walls)
    res = orca_velocity(
        hard=[*hard, *walls],
        soft=soft,
        speed_max_mps=speed_max_mps,
        preferred=u_pref,
        n_walls=len(walls),
    )
    return OrcaStep(res.u, res.feasible, res.relaxed, min_h, len(soft) + len(walls), res.n_active)

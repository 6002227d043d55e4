"""Control barrier functions between circular robots, and the conditions on their gains.

Pairwise barrier (lab section 1.2) between the ego robot at p and a disc at p_o::

    h   = ‖p − p_o‖² − D²,           D = r + r_o + margin   (2r + margin for two robots)
    ḣ   = 2 dᵀ ḋ,                    d = p − p_o, ḋ = ṗ − ṗ_o
    ḧ   = 2 ḋᵀ ḋ + 2 dᵀ (z − a_o)    along p̈ = z, the neighbour accelerating at a_o

Second-order condition ḧ + k₁ ḣ + k₂ h ≥ 0 (lab section 1.3) is linear in z::

    2 dᵀ z ≥ 2 dᵀ a_o − 2 ‖ḋ‖² − k₁ ḣ − k₂ h.

**Conditions on k₁, k₂.** Factor s² + k₁ s + k₂ = (s + λ₁)(s + λ₂). With ψ = ḣ + λ₂ h the
condition reads ψ̇ + λ₁ ψ ≥ 0, so ψ(t) ≥ ψ(0) e^{−λ₁ t}; and ḣ + λ₂ h = ψ ≥ 0 gives h(t) ≥
h(0) e^{−λ₂ t}. Hence h stays ≥ 0 for all t if λ₁, λ₂ are real and positive — k₁ > 0, k₂ > 0,
k₁² ≥ 4 k₂ (complex roots make the boundary solution oscillate through zero) — and the
**initial condition** holds: h(0) ≥ 0 and ḣ(0) + λ h(0) ≥ 0 for one of the roots λ; the larger
root λ_max = (k₁ + √(k₁² − 4k₂))/2 gives the weakest requirement (the factors commute).
Robots that start at rest and apart (ḣ(0) = 0, h(0) > 0) always satisfy it.

**Reciprocal split.** Between two robots that both run this controller each takes half of the
condition: robot i enforces ``2 dᵀ z_i ≥ −½ (2‖ḋ‖² + k₁ḣ + k₂h)`` and robot j the mirror
image; added up they give the full condition without either robot knowing the other's
acceleration (which is one tick stale on the wire and made full-responsibility CBFs violate
the barrier by millimetres). Scripted obstacles and walls do not cooperate: the ego robot takes
full responsibility, with their known (or estimated) acceleration.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from swarm.geometry import Vec2

RECIPROCAL_SHARE = 0.5  # the ego robot's share of a pairwise condition with a cooperating robot
SLOW_GAP_MPS = 0.005  # extra gap between the "slow" thresholds for self and for peers


def responsibility_share(*, ego_slow: bool, other_slow: bool) -> float:
    """The ego robot's share of the pairwise condition with a cooperating robot.

    A robot at (nearly) rest has no lateral authority (|z_n| ≤ |v| ω_max), so a condition it
    cannot help with must be carried by the moving robot:

    ========== ============ =====
    ego        other        share
    ========== ============ =====
    moving     moving       ½   (reciprocal split, no accelerations needed)
    moving     slow         1   (full responsibility, the other's reported acceleration used)
    slow       moving       0   (the row only forbids accelerating towards the other)
    slow       slow         ½
    ========== ============ =====

    The shares of a pair always add up to at least 1, so the pair condition holds, provided
    "slow" is judged with a wider threshold for the other robot (whose speed is one tick old)
    than for oneself: ``other_slow`` uses ``slow_mps + accel_max·dt + SLOW_GAP_MPS``, so a robot
    that calls itself slow now is certainly called slow by its neighbour, and one the neighbour
    calls moving certainly calls itself moving.
    """
    if ego_slow:
        return RECIPROCAL_SHARE if other_slow else 0.0
    return 1.0 if other_slow else RECIPROCAL_SHARE


def pair_barrier(
    *, p: np.ndarray, v: np.ndarray, p_o: np.ndarray, v_o: np.ndarray, distance_m: float
) -> tuple[float, float]:
    """(h, ḣ) for one pair; p, v, p_o, v_o are (2,) world-frame arrays."""
    d = p - p_o
    dd = v - v_o
    return float(d @ d - distance_m**2), float(2.0 * d @ dd)


def pair_barrier_hddot(
    *,
    p: np.ndarray,
    v: np.ndarray,
    z: np.ndarray,
    p_o: np.ndarray,
    v_o: np.ndarray,
    a_o: np.ndarray,
) -> float:
    """ḧ along p̈ = z with the neighbour accelerating at a_o."""
    d = p - p_o
    dd = v - v_o
    return float(2.0 * dd @ dd + 2.0 * d @ (z - a_o))


def gain_roots(k1_per_s: float, k2_per_s2: float) -> tuple[float, float]:
    """The roots −λ of s² + k₁ s + k₂, returned as (λ_min, λ_max); ValueError if not real > 0."""
    if k1_per_s <= 0 or k2_per_s2 <= 0:
        raise ValueError(f"need k1 > 0 and k2 > 0 (got {k1_per_s}, {k2_per_s2})")
    disc = k1_per_s**2 - 4.0 * k2_per_s2
    if disc < 0:
        raise ValueError(
            f"k1² < 4 k2 ({k1_per_s}² < 4·{k2_per_s2}): complex roots, h(t) can oscillate below 0"
        )
    r = math.sqrt(disc)
    return 0.5 * (k1_per_s - r), 0.5 * (k1_per_s + r)


def initial_condition_ok(h: float, hdot: float, *, k1_per_s: float, k2_per_s2: float) -> bool:
    """True when h(0) ≥ 0 and ḣ(0) + λ_max h(0) ≥ 0: the second-order condition then keeps
    h(t) ≥ 0 for all t."""
    _, lam_max = gain_roots(k1_per_s, k2_per_s2)
    return h >= 0.0 and hdot + lam_max * h >= 0.0


class Disc(NamedTuple):
    """A circular neighbour or obstacle as the ego robot's barrier sees it (world frame)."""

    x_m: float
    y_m: float
    vx_mps: float
    vy_mps: float
    ax_mps2: float  # used only with full responsibility (share = 1)
    ay_mps2: float
    distance_m: float  # barrier distance D = r + r_o + margin
    share: float  # this robot's share of the condition (responsibility_share; 1 = obstacle)


class Row(NamedTuple):
    """One barrier condition ``a · z ≥ b`` (a in the world frame) and its barrier value."""

    ax: float
    ay: float
    b: float  # the exact condition ḧ + k₁ḣ + k₂h ≥ 0 (share applied)
    h: float
    b_floor: float  # outside the safe set: the weakest acceptable demand (see recovery_bound)


def pair_row(p: Vec2, v: Vec2, disc: Disc, k1_per_s: float, k2_per_s2: float) -> Row:
    """The second-order condition for one disc as a row ``a · z ≥ b``.

    Scalar on purpose: with ≤ a dozen neighbours per tick, plain floats are several times faster
    than numpy's per-call overhead, and this runs every tick for every neighbour.
    """
    ox, oy, ovx, ovy, oax, oay, dist, share = disc
    dx, dy = p[0] - ox, p[1] - oy
    ddx, ddy = v[0] - ovx, v[1] - ovy
    h = dx * dx + dy * dy - dist * dist
    hdot = 2.0 * (dx * ddx + dy * ddy)
    if share <= 0.0:
        # The other robot carries the whole condition; only keep this one from accelerating
        # towards it once close (h small), so its reported acceleration stays a fair estimate.
        b = -0.5 * k2_per_s2 * max(h, 0.0)
        return Row(2.0 * dx, 2.0 * dy, b, h, b)
    common = 2.0 * (ddx * ddx + ddy * ddy) + k1_per_s * hdot
    b = -share * (common + k2_per_s2 * h)
    b_floor = -share * (common + k2_per_s2 * max(h, 0.0))  # = b inside the safe set
    if share >= 1.0:
        acc = 2.0 * (dx * oax + dy * oay)
        b += acc
        b_floor += acc
    return Row(2.0 * dx, 2.0 * dy, b, h, b_floor)


RECOVERY_FRACTION = 0.9  # share of the available authority a recovery row may demand


def recovery_bound(row: Row, achievable: float) -> float:
    """The right-hand side to enforce for ``row`` given the largest a · z the actuator bounds
    allow (``achievable``).

    Inside the safe set (h ≥ 0) this is the exact condition — the guarantee of the module
    docstring. Outside it (h < 0: discretization, late commands or stale data got the robot
    there) the exact condition demands an exponential recovery that may exceed what the robot
    can do (a robot at rest has no lateral authority at all), which would make the QP
    infeasible and freeze it. There we demand the recovery, but at most
    ``RECOVERY_FRACTION`` of the achievable, and never less than ``b_floor`` (ḧ + k₁ḣ ≥ 0:
    the intrusion must at least stop deepening). If even that is out of reach the QP is
    infeasible and the braking fallback applies.
    """
    if row.h >= 0.0:
        return row.b
    return max(row.b_floor, min(row.b, RECOVERY_FRACTION * achievable))


def contact_guard(
    v_cmd: float, *, heading: Vec2, v_mps: float, rows: list[Row], dv: float
) -> float:
    """The forward speed command, limited so that the robot never drives towards a disc whose
    margin it is inside (``h < 0``); it brakes by at most ``dv`` a tick to get there.

    The QP's guarantee holds inside the safe set. Outside it the recovery rows only ask the
    intrusion to stop deepening (:func:`recovery_bound`), through the double-integrator model
    and the responsibility split — and a split relies on both robots judging "slow" alike,
    which stale neighbour data (realtime, a loaded machine) can break: a 20-robot realtime jam
    crept 1 mm a tick deeper into contact for a second, both QPs reporting OK. This guard
    needs no model: the ego's own motion changes a distance at the rate
    ``v · (heading · (p − disc)/|p − disc|)``, so inside a margin it keeps that rate ≥ 0 —
    forward motion is braked to rest if it closes, reversing likewise — while turning in
    place, and any motion away, stay free. Two guarded robots can then only close by the
    distance it takes them to brake, at most v²/(2·a) (7 mm from 0.12 m/s at 1 m/s²).
    """
    forward_closes = backward_closes = False
    for row in rows:
        if row.h < 0.0:
            along = heading[0] * row.ax + heading[1] * row.ay  # ∝ d(distance)/d(forward motion)
            if along < 0.0:
                forward_closes = True
            elif along > 0.0:
                backward_closes = True
    if forward_closes:
        v_cmd = min(v_cmd, max(0.0, v_mps - dv))
    if backward_closes:
        v_cmd = max(v_cmd, min(0.0, v_mps + dv))
    return v_cmd


WALL_NORMALS: tuple[Vec2, ...] = ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0))


def wall_rows(
    p: Vec2,
    v: Vec2,
    *,
    arena_min_m: Vec2,
    arena_max_m: Vec2,
    clearance_m: float,
    k1_per_s: float,
    k2_per_s2: float,
) -> list[Row]:
    """Rows for the four walls of an axis-aligned arena, h = signed distance − clearance.

    Linear barriers (h in metres): for the wall x ≤ x_max, h = x_max − x − c, ḣ = −ẋ, ḧ = −z_x,
    so the condition is −z_x ≥ k₁ ẋ − k₂ h. Returns rows for x_min, x_max, y_min, y_max.
    """
    hs = (
        p[0] - arena_min_m[0] - clearance_m,
        arena_max_m[0] - p[0] - clearance_m,
        p[1] - arena_min_m[1] - clearance_m,
        arena_max_m[1] - p[1] - clearance_m,
    )
    rows = []
    for (nx, ny), h in zip(WALL_NORMALS, hs, strict=True):
        hdot = nx * v[0] + ny * v[1]
        rows.append(
            Row(
                nx,
                ny,
                -k1_per_s * hdot - k2_per_s2 * h,
                h,
                -k1_per_s * hdot - k2_per_s2 * max(h, 0.0),
            )
        )
    return rows


def moving_point_row(
    p: Vec2,
    heading: Vec2,
    q: Vec2,
    *,
    v_o: Vec2,
    v_cov: tuple[float, float, float],
    distance_m: float,
    gamma_per_s: float,
    sigmas: float,
    v_max_mps: float,
) -> tuple[float, float, float]:
    """Mode brake's relative-degree-one row for a point ``q`` moving at ``v_o``, for a unicycle
    at ``p`` that moves along ``heading`` at speed v ∈ [−v_max, v_max]: (a, b, h) of
    ``a · v ≥ b``.

    h = ‖p − q‖² − D², ḣ = 2 dᵀ (heading v − v_o) with d = p − q; ḣ ≥ −γ h for every obstacle
    velocity in the ellipse ``sigmas`` standard deviations around ``v_o`` (covariance ``v_cov`` =
    [σxx, σxy, σyy]): the worst of them adds ``2 · sigmas · √(dᵀ Σ d)`` to the demand, so

        2 dᵀ heading · v ≥ −γ h + 2 dᵀ v_o + 2 · sigmas · √(dᵀ Σ d).

    With v_o = 0 and Σ = 0 it is the static row mode brake has always used. Outside the safe
    set (h < 0) the demand without the uncertainty term is capped as :func:`recovery_bound`
    caps it: at most ``RECOVERY_FRACTION`` of what the speed limit allows, never less than
    ḣ ≥ 0 (the intrusion stops deepening). The uncertainty term is then added as far as the
    speed limit allows: it never makes a row infeasible that the estimated velocity alone
    leaves feasible. A row infeasible even so is an obstacle that, as estimated, the robot
    cannot escape along its heading; the QP reports it.
    """
    dx, dy = p[0] - q[0], p[1] - q[1]
    h = dx * dx + dy * dy - distance_m * distance_m
    sxx, sxy, syy = v_cov
    spread = math.sqrt(max(dx * dx * sxx + 2.0 * dx * dy * sxy + dy * dy * syy, 0.0))
    a = 2.0 * (dx * heading[0] + dy * heading[1])
    achievable = abs(a) * v_max_mps
    b_floor = 2.0 * (dx * v_o[0] + dy * v_o[1])
    b = b_floor - gamma_per_s * h
    if h < 0.0:
        b = max(b_floor, min(b, RECOVERY_FRACTION * achievable))
    b = max(b, min(b + 2.0 * sigmas * spread, achievable))
    return a, b, h


def least_violating(rows: list[tuple[float, float]], lo: float, hi: float) -> float:
    """The x in [lo, hi] that maximizes the smallest slack a·x − b of the rows (a, b): where no
    x satisfies them all, the one that violates them least. The slack's minimum is concave
    and piecewise linear in x: its maximum is at an end of the interval or where two rows
    cross."""
    candidates = [lo, hi]
    for i, (a_i, b_i) in enumerate(rows):
        for a_j, b_j in rows[i + 1 :]:
            if a_i != a_j:
                x = (b_i - b_j) / (a_i - a_j)
                if lo < x < hi:
                    candidates.append(x)
    return max(candidates, key=lambda x: min((a * x - b for a, b in rows), default=0.0))

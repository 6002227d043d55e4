"""The symmetry breaker: a handed keep-right rule in the nominal input.

Why a rule is needed: in an exact face-off each robot's problem is mirror-symmetric about its
own line to the goal, so the CBF-QP's answer stays on that line — it brakes, it never steers.
A weighted Q alone does not help once two mirror-image constraints are active (the optimum is
then their intersection whatever Q is). The asymmetry has to enter the problem, and it has to
enter *well before contact*, while the constraints are still inactive.

The rule: for every neighbour on a collision course — closing, with a predicted miss distance
(closest approach under constant relative velocity) below ``D + c``, reached within the horizon
T — add an acceleration to the nominal z that points to the **right of the line of sight** to
that neighbour, weighted by urgency::

    w_k  = (1 − τ_k / T) · min(1, (D_k + c − m_k) / c)
    bias = a_kr · max_k w_k · unit(Σ_k w_k R₋₉₀ r̂_k)

τ_k is the time until the predicted distance drops to D_k + c, m_k the miss distance, r̂_k the
unit line of sight and R₋₉₀ a clockwise quarter turn. The ego's side of the relative velocity is
its *preferred* velocity (towards its reference), not its actual one: robots that have already
stopped in a face-off still see the conflict and turn out of it.

Two robots applying the rule to each other turn to opposite sides in the world (each one's line
of sight is the other's reversed), so they pass left side to left side; N robots heading for a
common point all turn right and form a counter-clockwise roundabout. The rule is deterministic
and exact — it needs no noise and no start offset — and because it only shapes the nominal
input, the CBF constraints still decide what is safe.

Two refinements for crossings, where keeping right is often the long way round (random layouts,
docs/theory/deadlock.md, "Crossings"):

* **A conflict that already has a side keeps it.** A neighbour ahead — within ``side_cone_rad``
  of the preferred heading — whose predicted miss is already wider than ``side_miss_m`` will pass
  on a definite side; if moving right would narrow that miss (the ego would swerve across the
  neighbour's path), the bias for it points left instead, widening the miss on the side it has.
  Both robots of the pair compute the same closest approach (r and u both change sign), so they
  agree on the side. A near head-on (a miss below ``side_miss_m``), a neighbour off to the side
  or behind, and the mirror-symmetric circle (every miss exactly 0) still keep right; so does a
  robot whose kept sides cancel (mirror-image neighbours passing on either side of it: their
  sideways sum drops below half of keeping right's), which would otherwise choose no side.
* **The bias steers, it never brakes.** Its component against the preferred velocity is dropped:
  with a neighbour standing abeam, "right of the line of sight" points backwards and cancelled
  the tracking term, leaving a robot stopped next to its neighbour for good. Slowing down is the
  barrier rows' business.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from agent.control.barriers import Disc
from swarm.geometry import Vec2


def keep_right_bias(
    *,
    p: Vec2,
    v_pref: Vec2,
    discs: Sequence[Disc],
    accel_mps2: float,
    horizon_s: float,
    clearance_m: float,
    urgency: float = 1.0,
    side_miss_m: float = math.inf,
    side_cone_rad: float = 0.0,
) -> Vec2:
    """Rightward nominal acceleration (world frame) for conflicts with the given discs.

    ``v_pref`` is the velocity the ego *wants* (towards its reference), so that a robot stopped
    in a face-off still sees the conflict. ``urgency`` ∈ [0, 1] scales the bias down as the
    robot nears its goal (|v_pref| / cruise speed), so two robots with nearby goals settle
    instead of orbiting each other. ``side_miss_m`` and ``side_cone_rad``: a conflict ahead
    that already has a side keeps it (module docstring; the defaults turn that off). Scalar
    loop: a dozen discs at most, every tick.
    """
    bx = by = 0.0  # the sum with sides kept
    kx = ky = 0.0  # the sum keeping right throughout
    w_max = 0.0
    px, py = p
    sp = math.hypot(v_pref[0], v_pref[1])
    cone_cos = math.cos(side_cone_rad)
    for ox, oy, ovx, ovy, _, _, distance_m, _ in discs:  # unpacked: cheaper than attributes
        rx, ry = ox - px, oy - py  # ego → neighbour
        ux, uy = ovx - v_pref[0], ovy - v_pref[1]  # relative to preferred
        ru = rx * ux + ry * uy
        if ru >= 0.0:  # not closing
            continue
        rr = rx * rx + ry * ry
        uu = ux * ux + uy * uy
        if uu < 1e-12:
            uu = 1e-12
        reach = distance_m + clearance_m  # conflict radius
        miss2 = rr - ru * ru / uu
        miss = math.sqrt(miss2) if miss2 > 0.0 else 0.0  # closest approach distance
        if miss >= reach:
            continue
        # Time until the predicted distance first drops to the conflict radius (0 if inside).
        if rr <= reach * reach:
            tau = 0.0
        else:
            tau = (-ru - math.sqrt(max(ru * ru - uu * (rr - reach * reach), 0.0))) / uu
        w = (1.0 - tau / horizon_s) * min(1.0, (reach - miss) / clearance_m)
        if w <= 0.0:
            continue
        norm = math.sqrt(rr) if rr > 1e-12 else 1e-6
        nx, ny = ry / norm, -rx / norm  # R₋₉₀ (x, y) = (y, −x): right-hand normal of the sight
        kx += w * nx
        ky += w * ny
        if miss > side_miss_m and rx * v_pref[0] + ry * v_pref[1] > cone_cos * sp * norm:
            k = ru / uu  # closest approach r_c = r − (r·u / u·u) u
            if (rx - k * ux) * nx + (ry - k * uy) * ny > 0.0:  # moving along n narrows it
                nx, ny = -nx, -ny
        bx += w * nx
        by += w * ny
        if w > w_max:
            w_max = w
    if sp > 1e-12:
        # Kept sides that cancel sideways (mirror-image neighbours, one passing on each side)
        # choose no side at all: keep right after all.
        ex, ey = v_pref[0] / sp, v_pref[1] / sp
        if abs(ey * bx - ex * by) < 0.5 * abs(ey * kx - ex * ky):
            bx, by = kx, ky
    n = math.hypot(bx, by)
    if w_max <= 0.0 or n < 1e-12:
        return 0.0, 0.0
    scale = accel_mps2 * w_max * urgency / n
    bx, by = bx * scale, by * scale
    if sp > 1e-12:  # steer, never brake: drop the component against the preferred velocity
        back = (bx * v_pref[0] + by * v_pref[1]) / sp
        if back < 0.0:
            bx -= back * v_pref[0] / sp
            by -= back * v_pref[1] / sp
    return bx, by


def still_ring(
    *, p: Vec2, v_mps: float, discs: Sequence[Disc], slow_mps: float, near_m: float
) -> bool:
    """Whether the ego stands in a still ring this tick: at rest (|v| < ``slow_mps``), with a
    neighbour within ``near_m`` of its barrier distance, and every such neighbour at rest too.

    The keep-right bias acts through the nominal input; once two mirror-image barrier rows are
    active the QP's answer is their vertex whatever the nominal is (docs/theory/deadlock.md),
    and a ring of robots each pulled towards the common centre stands still for good. Read
    from the robot's own odometry and its neighbours' discs (Peers in mode state, tracks in
    mode vision): no coordinator, no randomness.
    """
    if abs(v_mps) >= slow_mps:
        return False
    px, py = p
    blocked = False
    for ox, oy, ovx, ovy, _, _, distance_m, _ in discs:
        reach = distance_m + near_m
        if (ox - px) ** 2 + (oy - py) ** 2 <= reach * reach:
            if ovx * ovx + ovy * ovy >= slow_mps * slow_mps:
                return False  # a neighbour is moving: the jam may clear by itself
            blocked = True
    return blocked


def escape_input(*, p: Vec2, goal: Vec2, accel_mps2: float) -> Vec2:
    """The nominal input of a robot escaping a still ring: keep right of the line to its goal,
    without the goal pull (which held the ring closed). Every robot of a symmetric ring turns
    the same way round, so the ring rotates and opens instead of pushing against itself; once
    turned, no robot's line to its goal runs through the common centre any more, and the
    mirror symmetry that held the QP on the line is gone."""
    ex, ey = goal[0] - p[0], goal[1] - p[1]
    d = math.hypot(ex, ey)
    if d < 1e-9:
        return 0.0, 0.0
    return accel_mps2 * ey / d, -accel_mps2 * ex / d

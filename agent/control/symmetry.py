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
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from agent.control.barriers import Disc

Vec2 = tuple[float, float]


def keep_right_bias(
    *,
    p: Vec2,
    v_pref: Vec2,
    discs: Sequence[Disc],
    accel_mps2: float,
    horizon_s: float,
    clearance_m: float,
    urgency: float = 1.0,
) -> Vec2:
    """Rightward nominal acceleration (world frame) for conflicts with the given discs.

    ``v_pref`` is the velocity the ego *wants* (towards its reference), so that a robot stopped
    in a face-off still sees the conflict. ``urgency`` ∈ [0, 1] scales the bias down as the
    robot nears its goal (|v_pref| / cruise speed), so two robots with nearby goals settle
    instead of orbiting each other. Scalar loop: a dozen discs at most, every tick.
    """
    bx = by = 0.0
    w_max = 0.0
    px, py = p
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
        bx += w * ry / norm  # R₋₉₀ (x, y) = (y, −x): right-hand normal of the line of sight
        by -= w * rx / norm
        if w > w_max:
            w_max = w
    n = math.hypot(bx, by)
    if w_max <= 0.0 or n < 1e-12:
        return 0.0, 0.0
    scale = accel_mps2 * w_max * urgency / n
    return bx * scale, by * scale

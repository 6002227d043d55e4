"""Planar geometry shared by every floor: angles, unicycle kinematics, frames, scans, distances.

Pure code: no I/O, no clock.

- Angles: :func:`wrap_angle`, the one convention (−π, π].
- Frames: a pose (x_m, y_m, theta_rad) of the body in the world *is* the transform
  ``world_from_body`` (:func:`world_from_body`, a 3×3 homogeneous matrix):
  p_world = R(θ)·p_body + (x_m, y_m). :func:`body_to_world` applies it to points.
- Scans: :func:`is_return` is the one "no return" rule; :func:`scan_points_body` and
  :func:`scan_points_world` turn the returns of a scan into points; :func:`recentre_ranges`
  moves a scan taken at a sensor's mount to the body origin (or back).
- Distances: :func:`min_pair_distance_m` (one snapshot of N points) and
  :func:`pairwise_min_distance_m` (a time series), both on squared distances dx² + dy².

The world simulator calls :func:`integrate_unicycle` once per tick with every robot's commanded
(and already limited) velocities; an agent predicts its own pose with :func:`integrate_pose`.

Model, for each robot, with the command held constant over the step (zero-order hold)::

    ẋ = v cos θ,   ẏ = v sin θ,   θ̇ = ω

For constant v, ω the solution is an arc of a circle. Writing Δθ = ω·dt, the textbook form

    Δx = v/ω (sin(θ + Δθ) − sin θ),   Δy = −v/ω (cos(θ + Δθ) − cos θ)

divides by ω and cancels catastrophically as ω → 0. With the sum-to-product identities it is
exactly equal to

    Δx = v·dt · sinc(Δθ/2) · cos(θ + Δθ/2),   Δy = v·dt · sinc(Δθ/2) · sin(θ + Δθ/2)

with sinc(u) = sin(u)/u: the robot moves along the chord of the arc, whose direction is the mean
heading θ + Δθ/2 and whose length is v·dt·sinc(Δθ/2). This form never divides by ω, and
sinc is evaluated with a Taylor series near 0 (see :func:`_sinc`), so both branches agree to
rounding at the switch-over and the result is smooth in ω.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Protocol, overload

import numpy as np

TWO_PI = 2.0 * math.pi

Vec2 = tuple[float, float]  # a plane vector or point (x, y); its frame is in the name using it

# |u| below which sinc(u) = sin(u)/u is replaced by its Taylor series 1 − u²/6 + u⁴/120.
# The first omitted term is u⁶/5040 ≈ 2e-22 here, far below double precision (1.1e-16), and for
# |u| ≥ this threshold sin(u)/u is accurate to ~1 ulp, so the two branches agree to rounding.
_SINC_SERIES_BELOW = 1.0e-3


@overload
def wrap_angle(a: float) -> float: ...


@overload
def wrap_angle(a: np.ndarray) -> np.ndarray: ...


def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Wrap angle(s) in radians to the half-open interval (−π, π].

    A scalar gives a ``float``; an ``np.ndarray`` gives a float64 array of the same shape.
    The input must be finite (an infinite angle has no wrapped value).
    """
    if isinstance(a, float | int):  # one angle: plain math, a twentieth of numpy's cost
        w = math.remainder(a, TWO_PI)  # exact, and a itself when already in range
        return math.pi if w == -math.pi else w
    angle = np.asarray(a, dtype=np.float64)
    wrapped = math.pi - np.mod(math.pi - angle, TWO_PI)
    # np.mod can round a tiny negative remainder up to exactly 2π, which would give −π.
    wrapped = np.where(wrapped <= -math.pi, wrapped + TWO_PI, wrapped)
    # Angles already in range are returned bit for bit (the shift by π would round them).
    wrapped = np.where((angle > -math.pi) & (angle <= math.pi), angle, wrapped)
    if isinstance(a, np.ndarray):
        return wrapped
    return float(wrapped)


def _sinc(u: np.ndarray) -> np.ndarray:
    """Unnormalized sinc, sin(u)/u, elementwise; 1 at u = 0, no division by a value near 0."""
    u_sq = u * u
    series = 1.0 - u_sq / 6.0 * (1.0 - u_sq / 20.0)  # 1 − u²/6 + u⁴/120
    small = np.abs(u) < _SINC_SERIES_BELOW
    exact = np.divide(np.sin(u), u, out=np.ones_like(u), where=~small)
    return np.where(small, series, exact)


def integrate_pose(
    pose: tuple[float, float, float], v_mps: float, omega_radps: float, dt_s: float
) -> tuple[float, float, float]:
    """One unicycle's (x_m, y_m, theta_rad) advanced by ``dt_s``: :func:`integrate_unicycle`'s
    closed form in scalar math (an agent predicts its own pose every step; numpy on one row
    costs ~40 µs there). Theta is wrapped to (−π, π]; inputs must be finite."""
    x_m, y_m, theta_rad = pose
    half_turn_rad = 0.5 * omega_radps * dt_s
    if abs(half_turn_rad) < _SINC_SERIES_BELOW:
        u_sq = half_turn_rad * half_turn_rad
        sinc = 1.0 - u_sq / 6.0 * (1.0 - u_sq / 20.0)
    else:
        sinc = math.sin(half_turn_rad) / half_turn_rad
    chord_m = v_mps * dt_s * sinc
    heading_mid_rad = theta_rad + half_turn_rad
    return (
        x_m + chord_m * math.cos(heading_mid_rad),
        y_m + chord_m * math.sin(heading_mid_rad),
        wrap_angle(theta_rad + omega_radps * dt_s),
    )


def integrate_unicycle(
    pose: np.ndarray, v_mps: np.ndarray, omega_radps: np.ndarray, dt_s: float
) -> np.ndarray:
    """Advance N unicycles by ``dt_s`` seconds with constant commands, exactly (closed-form arc).

    Args:
        pose: (N, 3) array of rows [x_m, y_m, theta_rad] in the world frame.
        v_mps: (N,) forward speed of each robot, m/s (negative drives backwards).
        omega_radps: (N,) turn rate of each robot, rad/s (counter-clockwise positive).
        dt_s: step length in seconds, finite and ≥ 0.

    Returns:
        A new (N, 3) float64 array [x_m, y_m, theta_rad]; theta wrapped to (−π, π].
        The inputs are not modified.

    Raises:
        ValueError: on a shape mismatch, a non-finite input or a negative ``dt_s``.
    """
    pose_arr = np.asarray(pose, dtype=np.float64)
    v = np.asarray(v_mps, dtype=np.float64)
    omega = np.asarray(omega_radps, dtype=np.float64)
    if pose_arr.ndim != 2 or pose_arr.shape[1] != 3:
        raise ValueError(f"pose: expected shape (N, 3), got {pose_arr.shape}")
    n = pose_arr.shape[0]
    if v.shape != (n,):
        raise ValueError(f"v_mps: expected shape ({n},), got {v.shape}")
    if omega.shape != (n,):
        raise ValueError(f"omega_radps: expected shape ({n},), got {omega.shape}")
    if not (math.isfinite(dt_s) and dt_s >= 0.0):
        raise ValueError(f"dt_s: must be finite and ≥ 0, got {dt_s!r}")
    for name, arr in (("pose", pose_arr), ("v_mps", v), ("omega_radps", omega)):
        if not np.isfinite(arr).all():
            raise ValueError(f"{name}: must be finite")

    theta = pose_arr[:, 2]
    half_turn_rad = 0.5 * omega * dt_s
    chord_m = v * dt_s * _sinc(half_turn_rad)
    heading_mid_rad = theta + half_turn_rad

    out = np.empty_like(pose_arr)
    out[:, 0] = pose_arr[:, 0] + chord_m * np.cos(heading_mid_rad)
    out[:, 1] = pose_arr[:, 1] + chord_m * np.sin(heading_mid_rad)
    out[:, 2] = wrap_angle(theta + omega * dt_s)
    return out


# ------------------------------------------------------------------------------------------------
# Frames


def world_from_body(pose: Sequence[float] | np.ndarray) -> np.ndarray:
    """The (3, 3) homogeneous transform ``world_from_body`` of a planar pose (x_m, y_m, theta_rad):
    [[cos θ, −sin θ, x], [sin θ, cos θ, y], [0, 0, 1]]. Only the first three entries are read."""
    x_m, y_m, theta_rad = (float(v) for v in pose[:3])
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return np.array([[c, -s, x_m], [s, c, y_m], [0.0, 0.0, 1.0]])


def body_to_world(points_body: np.ndarray, pose: Sequence[float] | np.ndarray) -> np.ndarray:
    """(K, 2) body-frame points [x_m, y_m] → (K, 2) float64 world-frame points through
    ``world_from_body(pose)``: p_world = R(θ)·p_body + (x_m, y_m).

    Raises:
        ValueError: ``points_body`` is not (K, 2) or ``pose`` has not three entries.
    """
    pts = np.asarray(points_body, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points_body: expected shape (K, 2), got {pts.shape}")
    if np.shape(pose) != (3,):
        raise ValueError(f"pose: expected (x_m, y_m, theta_rad), got shape {np.shape(pose)}")
    transform = world_from_body(pose)
    return pts @ transform[:2, :2].T + transform[:2, 2]


# ------------------------------------------------------------------------------------------------
# Scans


class BeamGeometry(Protocol):
    """What turns a scan's ranges into points: a :class:`~swarm.messages.Scan` header, or the
    simulator's LIDAR model. Beam i points at ``angle_min_rad + i·angle_increment_rad`` (body
    frame, counter-clockwise from straight ahead)."""

    @property
    def angle_min_rad(self) -> float: ...
    @property
    def angle_increment_rad(self) -> float: ...
    @property
    def range_min_m(self) -> float: ...
    @property
    def range_max_m(self) -> float: ...


@overload
def is_return(range_m: float, range_min_m: float, range_max_m: float) -> bool: ...


@overload
def is_return(range_m: np.ndarray, range_min_m: float, range_max_m: float) -> np.ndarray: ...


def is_return(
    range_m: float | np.ndarray, range_min_m: float, range_max_m: float
) -> bool | np.ndarray:
    """The one "no return" rule: a range is a return when it is finite, within
    [range_min_m, range_max_m] and not 0; everything else (NaN, ±inf, out of the band, and 0,
    which real LIDARs report for nothing even when range_min_m is 0) is no return.

    Elementwise on arrays; on floats it is plain Python, so numba can compile it too (the
    perception kernels do). NaN fails every comparison, so it needs no test of its own.
    """
    return (range_m >= range_min_m) & (range_m <= range_max_m) & (range_m > 0.0)


def beam_angles_rad(
    n_beams: int, *, angle_min_rad: float, angle_increment_rad: float
) -> np.ndarray:
    """(n_beams,) body-frame angle of every beam, ``angle_min_rad + i·angle_increment_rad``."""
    angles = np.arange(n_beams) * float(angle_increment_rad)
    angles += float(angle_min_rad)
    return angles


def scan_points_body(ranges_m: np.ndarray, beams: BeamGeometry) -> np.ndarray:
    """The returns (:func:`is_return`) of one scan as (K, 2) float64 body-frame points [x_m, y_m]
    (x forward, y left), in beam order. ``ranges_m`` (n,) holds one range per beam."""
    r = np.asarray(ranges_m, dtype=np.float64)
    if r.ndim != 1:
        raise ValueError(f"ranges_m: expected 1-D, got shape {r.shape}")
    hit = is_return(r, float(beams.range_min_m), float(beams.range_max_m))
    angles = beam_angles_rad(
        r.size, angle_min_rad=beams.angle_min_rad, angle_increment_rad=beams.angle_increment_rad
    )[hit]
    r = r[hit]
    return np.column_stack([r * np.cos(angles), r * np.sin(angles)])


def scan_points_world(
    ranges_m: np.ndarray, beams: BeamGeometry, *, pose: Sequence[float] | np.ndarray
) -> np.ndarray:
    """The returns of one scan as (K, 2) world-frame points, the sensor at ``pose``
    (x_m, y_m, theta_rad): :func:`body_to_world` of :func:`scan_points_body`."""
    return body_to_world(scan_points_body(ranges_m, beams), pose)


# A TurtleBot3 Burger's laser (base_scan) sits this far along x from base_link
# (turtlebot3_description): its default mount, for the hardware adapter and the simulator
# served as ROS 2 robots alike.
BURGER_SCAN_X_M = -0.032


def recentre_ranges(
    ranges_m: np.ndarray,
    *,
    angle_min_rad: float,
    angle_increment_rad: float,
    origin_m: tuple[float, float],
) -> np.ndarray:
    """A scan taken from ``origin_m`` (the sensor's position in the body frame, its beams
    already in body-frame angles) as the scan seen from the body origin, on the same beams.

    Each return becomes the body-frame point origin + r·(cos a, sin a); its range from the
    origin is exact and it goes to the beam nearest its bearing (within half an increment;
    the nearest return wins a beam that two reach, a beam that none reaches is no return).
    A return whose bearing falls outside a partial scan's beams is left out. Returns in, float64
    ranges out (``inf`` = no return); an ``origin_m`` of (0, 0) returns the ranges unchanged.
    The inverse, a body-origin scan as a sensor would see it, is ``origin_m`` negated."""
    r = np.asarray(ranges_m, dtype=np.float64)
    if origin_m == (0.0, 0.0):
        return r.copy()
    n = r.size
    inc = float(angle_increment_rad)
    hit = np.isfinite(r)
    angles = beam_angles_rad(n, angle_min_rad=angle_min_rad, angle_increment_rad=inc)[hit]
    px = origin_m[0] + r[hit] * np.cos(angles)
    py = origin_m[1] + r[hit] * np.sin(angles)
    # bearing past angle_min in [−inc/2, 2π − inc/2): beam 0 takes half a beam either side
    offset = np.mod(np.arctan2(py, px) - angle_min_rad + inc / 2, 2.0 * math.pi) - inc / 2
    beam = np.rint(offset / inc).astype(np.int64)
    full_turn = n * inc >= 2.0 * math.pi - 1e-6
    beam = np.mod(beam, n) if full_turn else beam
    inside = (beam >= 0) & (beam < n)
    out = np.full(n, np.inf)
    np.minimum.at(out, beam[inside], np.hypot(px, py)[inside])
    return out


# ------------------------------------------------------------------------------------------------
# Pair distances

# Work size of the chunked distance computations, in float64 values per temporary (1.6 MB: fits
# in cache, which is faster than bigger chunks). Memory stays bounded whatever T is.
_CHUNK_VALUES = 200_000


def tick_chunks(n_ticks: int, values_per_tick: int) -> Iterator[slice]:
    """Slices of ``range(n_ticks)`` with about 200 000 values per chunk of a time series whose
    ticks hold ``values_per_tick`` values each (bounded memory for any length)."""
    step = max(1, _CHUNK_VALUES // max(1, values_per_tick))
    for start in range(0, n_ticks, step):
        yield slice(start, min(start + step, n_ticks))


def pairwise_min_distance_m(p_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre distances between every pair of N points, reduced two ways, over T ticks.

    ``p_world`` is (T, N, 2) positions. Returns ``(per_tick, per_pair)``: ``per_tick`` (T,) is
    the smallest distance over all pairs at each tick, ``per_pair`` (P,) the smallest distance
    over all ticks for each pair ``(i, j), i < j`` in ``np.triu_indices(N, 1)`` order.
    Non-finite positions are ignored (their distances count as +inf); with fewer than two
    points ``per_tick`` is all +inf and ``per_pair`` is empty.
    """
    n_ticks, n_robots = p_world.shape[0], p_world.shape[1]
    per_tick_sq = np.full(n_ticks, np.inf)
    per_pair_sq = np.full(n_robots * (n_robots - 1) // 2, np.inf)
    # Per chunk of ticks, point a against points a+1 … N-1 at a time: contiguous slices of a
    # (N, C) block instead of fancy-indexed (C, P) gathers, and squared distances throughout
    # (one square root per result at the end). np.fmin skips NaN (non-finite positions).
    for chunk in tick_chunks(n_ticks, n_robots):
        x = np.ascontiguousarray(p_world[chunk, :, 0].T)  # (N, C)
        y = np.ascontiguousarray(p_world[chunk, :, 1].T)
        tick_min_sq = per_tick_sq[chunk]  # a view: updated in place
        first_pair = 0
        for a in range(n_robots - 1):
            d_sq = x[a + 1 :] - x[a]  # (N-a-1, C)
            dy = y[a + 1 :] - y[a]
            d_sq *= d_sq
            dy *= dy
            d_sq += dy
            np.fmin(tick_min_sq, np.fmin.reduce(d_sq, axis=0), out=tick_min_sq)
            pairs = per_pair_sq[first_pair : first_pair + n_robots - a - 1]  # a view
            np.fmin(pairs, np.fmin.reduce(d_sq, axis=1), out=pairs)
            first_pair += n_robots - a - 1
    per_tick = np.sqrt(np.where(np.isnan(per_tick_sq), np.inf, per_tick_sq))
    per_pair = np.sqrt(np.where(np.isnan(per_pair_sq), np.inf, per_pair_sq))
    return per_tick, per_pair


def pair_distances_m(p: np.ndarray) -> np.ndarray:
    """(N, N) centre distances √(dx² + dy²) between the (N, 2) points ``p`` (0 on the diagonal;
    NaN where a point is not finite)."""
    pts = np.asarray(p, dtype=np.float64)
    dx = pts[:, None, 0] - pts[None, :, 0]
    dy = pts[:, None, 1] - pts[None, :, 1]
    d_sq = dx * dx
    d_sq += dy * dy
    return np.sqrt(d_sq)


def min_pair_distance_m(p: np.ndarray) -> float:
    """Smallest centre distance among the (N, 2) points ``p``; +inf for fewer than two.
    Non-finite points are ignored, as in :func:`pairwise_min_distance_m`."""
    n = len(p)
    if n < 2:
        return math.inf
    d = np.fmin.reduce(pair_distances_m(p)[np.triu_indices(n, 1)])
    return math.inf if math.isnan(d) else float(d)


def vector_to_body(v_world: Vec2, theta_rad: float) -> Vec2:
    """A world-frame vector (not a point) in the body frame of heading ``theta_rad``: its
    components along the heading and to its left."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return c * v_world[0] + s * v_world[1], -s * v_world[0] + c * v_world[1]


def vector_to_world(v_body: Vec2, theta_rad: float) -> Vec2:
    """A body-frame vector (not a point) in the world frame: the rotation of ``world_from_body``
    without its translation."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return c * v_body[0] - s * v_body[1], s * v_body[0] + c * v_body[1]


@dataclass(frozen=True)
class Pose2:
    """A planar pose (x_m, y_m, theta_rad) of a frame in its parent: the transform
    ``parent_from_frame``."""

    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0

    def compose(self, other: Pose2) -> Pose2:
        """``self ∘ other``: the pose ``other`` given in this frame, expressed in this frame's
        parent."""
        c, s = math.cos(self.theta_rad), math.sin(self.theta_rad)
        return Pose2(
            x_m=self.x_m + c * other.x_m - s * other.y_m,
            y_m=self.y_m + s * other.x_m + c * other.y_m,
            theta_rad=wrap_angle(self.theta_rad + other.theta_rad),
        )

    def inverse(self) -> Pose2:
        """The parent's pose in this frame (``frame_from_parent``)."""
        c, s = math.cos(self.theta_rad), math.sin(self.theta_rad)
        return Pose2(
            x_m=-(c * self.x_m + s * self.y_m),
            y_m=s * self.x_m - c * self.y_m,
            theta_rad=wrap_angle(-self.theta_rad),
        )

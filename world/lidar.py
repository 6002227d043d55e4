"""Simulated 2-D LIDAR: ray casting against discs and a rectangular arena.

Pure code: no I/O, no clock; randomness only through the ``rng`` that the caller passes in.

Conventions (those of a TurtleBot3 LDS and of sensor_msgs/LaserScan):

- The sensor sits at the robot's centre. Beam i has the body-frame angle
  ``angle_min_rad + i * angle_increment_rad`` with ``angle_min_rad = 0`` (straight ahead) and
  ``angle_increment_rad = 2π / beams``, counter-clockwise; its world angle adds the heading θ.
- A range is the distance in metres from the sensor to the first surface along the beam;
  ``np.inf`` means "no return".

Sensor model, per beam, in this order:

1. True range: the nearest intersection with any disc other than the robot's own body, or with
   the inside of the arena walls. A sensor inside a disc (or outside/on the arena boundary) is
   blind: that disc (wall) returns 0, and a range of 0 is never a return.
2. A true range outside [range_min_m, range_max_m] is no return. Max range is applied to the true
   distance (a surface beyond it gives no echo, whatever the noise), which is also what makes the
   spatial culling below exact.
3. With an ``rng``: Gaussian noise N(0, noise_std_m²) is added to every return, and each beam is
   dropped independently with probability dropout_prob. The draws cover the full (N, beams)
   array whatever the scene, so the random stream depends only on N and the model.
4. A noisy range outside [range_min_m, range_max_m] is no return.

Performance: one compiled kernel (numba) casts every robot's scan against the discs. For each
robot, only the discs of the uniform-grid cells around it are looked at, and only those whose
surface is within range_max_m are candidates; each candidate disc is intersected only with the
beams of the angular sector it subtends (plus one beam of slack on each side). The work is
therefore close to the number of (robot, beam, disc in range) triples instead of N · beams · C,
and the result is exactly the brute-force one (tests/unit/world/test_lidar.py, bit for bit,
against numpy evaluating every triple).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from swarm.geometry import is_return

# Slack (m) of the range cull. A computed range may undercut the disc's surface distance by a
# few ulps, so a disc is dropped only when its surface is farther than range_max_m by more than
# this: culled == brute force exactly.
_CULL_SLACK_M = 1.0e-6


@dataclass(frozen=True)
class LidarModel:
    beams: int  # number of beams over the full circle, ≥ 1
    range_min_m: float  # shortest valid range (m), ≥ 0; closer returns are dropped
    range_max_m: float  # longest valid range (m), > range_min_m
    noise_std_m: float  # standard deviation of the additive Gaussian range noise (m), ≥ 0
    dropout_prob: float  # probability that a beam returns nothing, in [0, 1]

    def __post_init__(self) -> None:
        if isinstance(self.beams, bool) or not isinstance(self.beams, (int, np.integer)):
            raise ValueError(f"beams: must be an integer, got {self.beams!r}")
        if self.beams < 1:
            raise ValueError(f"beams: must be ≥ 1, got {self.beams}")
        for name in ("range_min_m", "range_max_m", "noise_std_m", "dropout_prob"):
            value = getattr(self, name)
            if not (_is_real(value) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: must be a finite number ≥ 0, got {value!r}")
        if not self.range_max_m > self.range_min_m:
            raise ValueError(
                f"range_max_m: must be > range_min_m ({self.range_min_m}), got {self.range_max_m}"
            )
        if self.dropout_prob > 1.0:
            raise ValueError(f"dropout_prob: must be ≤ 1, got {self.dropout_prob}")

    @property
    def angle_min_rad(self) -> float:
        """Body-frame angle of beam 0: straight ahead."""
        return 0.0

    @property
    def angle_increment_rad(self) -> float:
        """Angle between consecutive beams, counter-clockwise (rad)."""
        return 2.0 * math.pi / self.beams

    @property
    def beam_angles_rad(self) -> np.ndarray:
        """(beams,) body-frame angle of every beam, ``angle_min + i * angle_increment``."""
        return self.angle_min_rad + np.arange(self.beams) * self.angle_increment_rad


def _is_real(value: object) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


# ------------------------------------------------------------------------------------------------
# Beam directions and walls (numpy, (N, beams) at once).


def _beam_unit_vectors(model: LidarModel) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame unit direction (cos, sin) of every beam, each (beams,)."""
    beam_rad = model.beam_angles_rad
    return np.cos(beam_rad), np.sin(beam_rad)


def _beam_directions_world(poses: np.ndarray, model: LidarModel) -> tuple[np.ndarray, np.ndarray]:
    """World-frame unit direction (cos, sin) of every beam of every robot, each (N, beams)."""
    cos_beam, sin_beam = _beam_unit_vectors(model)
    # cos(θ + α) = cos θ cos α − sin θ sin α: 2(N + beams) trig calls instead of 2·N·beams.
    cos_heading = np.cos(poses[:, 2:3])
    sin_heading = np.sin(poses[:, 2:3])
    # In place, to keep the number of (N, beams) temporaries small.
    cos_world = cos_heading * cos_beam
    product = sin_heading * sin_beam
    cos_world -= product
    sin_world = sin_heading * cos_beam
    np.multiply(cos_heading, sin_beam, out=product)
    sin_world += product
    return cos_world, sin_world


def _wall_ranges(
    *,
    poses: np.ndarray,
    dir_x: np.ndarray,
    dir_y: np.ndarray,
    arena_min_m: np.ndarray,
    arena_max_m: np.ndarray,
) -> np.ndarray:
    """(N, beams) distance to the inside of the arena walls along world-frame beam directions;
    0 for a sensor that is not strictly inside the arena."""
    # For a sensor strictly inside, one wall of each axis is ahead of the beam (positive
    # quotient) and one behind it (negative), so the larger quotient is the wall ahead; a beam
    # parallel to the axis (direction ±0) gets +inf and −inf, so +inf, and a denormal direction
    # overflows to ±inf the same way. No branch, no mask; the flags are silenced on purpose.
    # (In place, to keep the number of (N, beams) temporaries small.)
    px = poses[:, 0:1]
    py = poses[:, 1:2]
    other = np.empty(dir_x.shape)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # ±inf intended
        ahead_x = np.divide(arena_max_m[0] - px, dir_x)
        np.maximum(ahead_x, np.divide(arena_min_m[0] - px, dir_x, out=other), out=ahead_x)
        ranges = np.divide(arena_max_m[1] - py, dir_y)
        np.maximum(ranges, np.divide(arena_min_m[1] - py, dir_y, out=other), out=ranges)
        np.minimum(ranges, ahead_x, out=ranges)
    inside = (
        (poses[:, 0] > arena_min_m[0])
        & (poses[:, 0] < arena_max_m[0])
        & (poses[:, 1] > arena_min_m[1])
        & (poses[:, 1] < arena_max_m[1])
    )
    ranges[~inside] = 0.0
    return ranges


def _in_band(ranges_m: np.ndarray, model: LidarModel) -> np.ndarray:
    """What is no return (swarm.geometry.is_return: out of [range_min_m, range_max_m], or 0,
    a blind sensor) becomes inf."""
    return np.where(is_return(ranges_m, model.range_min_m, model.range_max_m), ranges_m, np.inf)


# The disc caster is one numba kernel (compiled once, cached on disk next to this module): per
# robot, the discs of the grid cells around it, each intersected with the beams of its sector.
# error_model="numpy": a division by zero is inf, as in numpy, which the range formula relies on.
_JIT = njit(cache=True, error_model="numpy")


@_JIT
def _disc_ranges_kernel(  # noqa: PLR0917 (a kernel: positional by necessity)
    robot_xy: np.ndarray,
    heading_cs: np.ndarray,
    disc_xy: np.ndarray,
    radii_m: np.ndarray,
    owner: np.ndarray,
    grid: tuple[float, float, float, int, int],
    cell_start: np.ndarray,
    cell_discs: np.ndarray,
    beam_cs: np.ndarray,
    inv_increment: float,
    reach_m: float,
    nearest: np.ndarray,
    blind: np.ndarray,
) -> None:
    """Fold every (robot, disc, beam of the disc's sector) range into ``nearest`` (N, beams,
    inf at entry) with a minimum; ``blind[i]`` where robot i's sensor is inside a disc.

    ``grid`` = (x0, y0, cell_m, nx, ny): the discs by cell (``cell_start``/``cell_discs``, CSR),
    cells at least ``reach_m`` + the largest radius wide, so that every disc whose surface is
    within ``reach_m`` of a robot lies in the 3 × 3 cells around it. ``heading_cs`` (N, 2) is
    (cos θ, sin θ) and ``beam_cs`` (2·beams, 2) the body-frame beam directions
    (``inv_increment`` beams per radian), the doubled index b and b + beams being one beam
    (a sector past the last beam stays contiguous).

    The range along a unit ray d to a disc at rel (body frame), the sensor outside it: with
    b = d·rel (distance to the closest approach) and e = d × rel (miss distance), the entry
    point is at t = b − √(R² − e²) = (|rel|² − R²) / (b + √(R² − e²)); the second form has no
    cancellation, and |rel|² − R² is computed as (|rel| − R)(|rel| + R) for the same reason.
    Outside the disc b² > R² − e², so the denominator has the sign of b: it is positive exactly
    when the disc is ahead and the ray meets it. Otherwise it is negative (behind) or NaN (a
    miss, R² < e²), and is replaced by 0, so that the quotient is +inf: no return. Every
    operation is IEEE (no fast-math), so the ranges equal numpy's evaluation of the same formula
    bit for bit."""
    x0, y0, cell_m, nx, ny = grid
    beams = nearest.shape[1]
    for i in range(robot_xy.shape[0]):
        px, py = robot_xy[i, 0], robot_xy[i, 1]
        ch, sh = heading_cs[i, 0], heading_cs[i, 1]
        gx = math.floor((px - x0) / cell_m)
        gy = math.floor((py - y0) / cell_m)
        for ix in range(max(gx - 1, 0), min(gx + 2, nx)):
            for iy in range(max(gy - 1, 0), min(gy + 2, ny)):
                cell = ix * ny + iy
                for k in range(cell_start[cell], cell_start[cell + 1]):
                    j = cell_discs[k]
                    if owner[j] == i:
                        continue
                    world_x = disc_xy[j, 0] - px
                    world_y = disc_xy[j, 1] - py
                    dist_m = math.hypot(world_x, world_y)
                    radius_m = radii_m[j]
                    if not dist_m - radius_m <= reach_m:
                        continue
                    clearance_sq = (dist_m - radius_m) * (dist_m + radius_m)
                    if clearance_sq <= 0.0:
                        blind[i] = True
                        continue
                    rel_x = ch * world_x + sh * world_y
                    rel_y = ch * world_y - sh * world_x
                    radius_sq = radius_m * radius_m
                    half_width_rad = math.asin(min(radius_m / dist_m, 1.0))
                    bearing_rad = math.atan2(rel_y, rel_x)
                    first = math.floor((bearing_rad - half_width_rad) * inv_increment) - 1
                    last = math.floor((bearing_rad + half_width_rad) * inv_increment) + 2
                    count = min(last - first + 1, beams)
                    first %= beams
                    for b in range(first, first + count):
                        dir_x, dir_y = beam_cs[b, 0], beam_cs[b, 1]
                        along = dir_x * rel_x + dir_y * rel_y
                        across = dir_x * rel_y - dir_y * rel_x
                        den = along + math.sqrt(radius_sq - across * across)
                        # np.fmax(den, 0.0): den where den ≥ 0, else (negative or NaN) 0.0.
                        range_m = clearance_sq / (den if den >= 0.0 else 0.0)
                        beam = b - beams if b >= beams else b
                        if range_m < nearest[i, beam]:
                            nearest[i, beam] = range_m


def _disc_grid(
    centers_m: np.ndarray, radii_m: np.ndarray, reach_m: float
) -> tuple[tuple[float, float, float, int, int], np.ndarray, np.ndarray]:
    """The discs by grid cell for :func:`_disc_ranges_kernel`: (x0, y0, cell_m, nx, ny) and the
    CSR arrays (cell_start (nx·ny + 1,), cell_discs (C,)). Cells are reach_m + the largest
    radius wide, wider where the discs are spread so far that the grid would exceed 4 cells per
    disc (a few obstacles far away)."""
    lo = centers_m.min(axis=0)
    extent = centers_m.max(axis=0) - lo
    cell_m = reach_m + float(radii_m.max())
    budget = 4 * centers_m.shape[0] + 64
    while (int(extent[0] / cell_m) + 1) * (int(extent[1] / cell_m) + 1) > budget:
        cell_m *= 2.0
    nx, ny = int(extent[0] / cell_m) + 1, int(extent[1] / cell_m) + 1
    cx = np.minimum(np.floor((centers_m[:, 0] - lo[0]) / cell_m).astype(np.int64), nx - 1)
    cy = np.minimum(np.floor((centers_m[:, 1] - lo[1]) / cell_m).astype(np.int64), ny - 1)
    cell = cx * ny + cy
    order = np.argsort(cell, kind="stable")
    cell_start = np.searchsorted(cell[order], np.arange(nx * ny + 1)).astype(np.int64)
    return (float(lo[0]), float(lo[1]), cell_m, nx, ny), cell_start, order.astype(np.int64)


def _circle_ranges_culled(
    *,
    poses: np.ndarray,
    centers_m: np.ndarray,
    radii_m: np.ndarray,
    owner: np.ndarray,
    model: LidarModel,
    other_m: np.ndarray,
) -> np.ndarray:
    """(N, beams) nearest return per beam: discs (0 where the sensor is inside one) or
    ``other_m`` (N, beams), the ranges of every other surface (walls; inf where none).

    Exact, in-band: wherever the brute-force minimum over every disc and ``other_m`` lies in
    [range_min_m, range_max_m] this returns it bit for bit, and elsewhere a value outside it.
    Two cullings keep the work near the number of (robot, disc in range, sector beam) triples:

    1. range: discs whose surface is beyond range_max_m are dropped, found through a uniform
       grid (only the discs of the cells around a robot are looked at);
    2. sector: a disc is intersected only with the beams of the angular sector it subtends,
       widened by one beam on each side (rounding never drops a grazing hit).
    """
    n = poses.shape[0]
    beams = model.beams
    if n == 0 or centers_m.shape[0] == 0:
        return other_m.copy()
    reach_m = model.range_max_m + _CULL_SLACK_M
    grid, cell_start, cell_discs = _disc_grid(centers_m, radii_m, reach_m)
    cos_beam, sin_beam = _beam_unit_vectors(model)
    beam_cs = np.column_stack(
        [np.concatenate([cos_beam, cos_beam]), np.concatenate([sin_beam, sin_beam])]
    )
    heading_cs = np.column_stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])])
    nearest = np.full((n, beams), np.inf)
    blind = np.zeros(n, dtype=np.bool_)
    _disc_ranges_kernel(
        np.ascontiguousarray(poses[:, :2]),
        heading_cs,
        np.ascontiguousarray(centers_m),
        np.ascontiguousarray(radii_m),
        owner,
        grid,
        cell_start,
        cell_discs,
        beam_cs,
        1.0 / model.angle_increment_rad,
        reach_m,
        nearest,
        blind,
    )
    return np.where(blind[:, None], 0.0, np.minimum(nearest, other_m))


def _as_float_array(value: object, *, name: str, shape: tuple[int | None, ...]) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name}: not an array of numbers ({err})") from None
    if arr.ndim != len(shape) or any(
        want is not None and got != want for got, want in zip(arr.shape, shape, strict=True)
    ):
        expected = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{name}: expected shape {expected}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: must be finite")
    return arr


def cast_scans(
    model: LidarModel,
    *,
    poses: np.ndarray,
    circle_centers_m: np.ndarray,
    circle_radii_m: np.ndarray,
    owner: np.ndarray,
    arena_min_m: np.ndarray | None = None,
    arena_max_m: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Simulate one LIDAR scan for each of N robots (see the module docstring for the model).

    Args:
        model: the sensor.
        poses: (N, 3) world-frame [x_m, y_m, theta_rad] of each sensor (robot centre).
        circle_centers_m: (C, 2) world-frame centres of every disc (robot bodies and obstacles).
        circle_radii_m: (C,) disc radii (m), > 0.
        owner: (C,) integer; the index in ``poses`` of the robot a disc is the body of, or −1 for
            an obstacle. A robot never sees its own body.
        arena_min_m, arena_max_m: (2,) lower-left and upper-right corners of the axis-aligned
            arena walls, both or neither (None: no walls).
        rng: source of noise and dropout; None gives the noise-free, dropout-free scan.

    Returns:
        (N, beams) float64 ranges in metres, body frame (beam i at angle_min + i·increment);
        ``np.inf`` where there is no return. Never NaN.

    Raises:
        ValueError: on a bad shape, a non-finite value, a non-positive radius, an owner index
            outside [−1, N), or an empty or half-specified arena.
    """
    poses_arr = _as_float_array(poses, name="poses", shape=(None, 3))
    centers = _as_float_array(circle_centers_m, name="circle_centers_m", shape=(None, 2))
    n_discs = centers.shape[0]
    radii = _as_float_array(circle_radii_m, name="circle_radii_m", shape=(n_discs,))
    if (radii <= 0.0).any():
        raise ValueError("circle_radii_m: every radius must be > 0")
    owner_arr = np.asarray(owner)
    if owner_arr.shape != (n_discs,):
        raise ValueError(f"owner: expected shape ({n_discs},), got {owner_arr.shape}")
    if n_discs > 0 and not np.issubdtype(owner_arr.dtype, np.integer):
        raise ValueError(f"owner: must be integers, got dtype {owner_arr.dtype}")
    owner_arr = owner_arr.astype(np.int64)
    n = poses_arr.shape[0]
    if ((owner_arr < -1) | (owner_arr >= n)).any():
        raise ValueError(f"owner: every entry must be −1 (obstacle) or a robot index in [0, {n})")
    if (arena_min_m is None) != (arena_max_m is None):
        raise ValueError("arena_min_m, arena_max_m: give both or neither")

    other_m = np.full((n, model.beams), np.inf)
    if arena_min_m is not None and arena_max_m is not None:
        lo = _as_float_array(arena_min_m, name="arena_min_m", shape=(2,))
        hi = _as_float_array(arena_max_m, name="arena_max_m", shape=(2,))
        if not (hi > lo).all():
            raise ValueError(f"arena_max_m: must exceed arena_min_m on both axes ({lo}, {hi})")
        dir_x, dir_y = _beam_directions_world(poses_arr, model)
        other_m = _wall_ranges(
            poses=poses_arr, dir_x=dir_x, dir_y=dir_y, arena_min_m=lo, arena_max_m=hi
        )
    true_m = _circle_ranges_culled(
        poses=poses_arr,
        centers_m=centers,
        radii_m=radii,
        owner=owner_arr,
        model=model,
        other_m=other_m,
    )
    ranges_m = _in_band(true_m, model)
    if rng is None:
        return ranges_m
    if model.noise_std_m > 0.0:
        ranges_m = ranges_m + rng.normal(0.0, model.noise_std_m, size=ranges_m.shape)
    if model.dropout_prob > 0.0:
        ranges_m = np.where(rng.random(ranges_m.shape) < model.dropout_prob, np.inf, ranges_m)
    return _in_band(ranges_m, model)

"""Simulated 2-D LIDAR: vectorized ray casting against discs and a rectangular arena.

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

Performance: for each robot, only the discs whose surface is within range_max_m are candidates;
each candidate disc is intersected only with the beams of the angular sector it subtends (plus
one beam of slack on each side); and in crowds, a far disc whose whole sector is already hidden
behind nearer returns is skipped. The work is therefore close to the number of (robot, beam,
visible disc) triples instead of N · beams · C, and the result is exactly the brute-force one.
The (robot, disc) distance test is dense, N × C; beyond a few thousand discs a uniform grid
would be the next step.

One module over 500 lines on purpose: the sensor model and its culled ray caster are one
algorithm, whose private stages share one pair layout (``_Pairs``) and sit behind ``cast_scan``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarm.geometry import is_return

# Slack (m) of the range and occlusion culls. A computed range may undercut the disc's surface
# distance by a few ulps, so a disc is dropped only when its surface is farther than the bound
# (range_max_m, or the returns already found) by more than this: culled == brute force exactly.
_CULL_SLACK_M = 1.0e-6

# Entries (pair × beam) intersected per numpy call: large enough that the per-call overhead does
# not matter, small enough that the temporaries stay in the CPU cache and below the allocator's
# mmap threshold (128 KiB by default in glibc; above it every temporary costs page faults).
_BLOCK_ENTRIES = 8192

# Occlusion passes: each robot's discs by rank of surface distance, [0, 8), [8, 32), [32, …).
# The first pass is intersected outright; each later one is tested against the hits so far.
# Only worth it when the sectors overlap: more than _OCCLUSION_MIN_OVERLAP sector beams per beam.
_PASS_RANKS = (8, 32)
_OCCLUSION_MIN_OVERLAP = 2.0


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
# Geometry kernels. They broadcast, so the culled caster below and a brute-force reference (in the
# tests) evaluate exactly the same floating-point operations on every (robot, beam, disc) triple.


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
    # In place, to keep the number of (N, beams) temporaries small (see _BLOCK_ENTRIES).
    cos_world = cos_heading * cos_beam
    product = sin_heading * sin_beam
    cos_world -= product
    sin_world = sin_heading * cos_beam
    np.multiply(cos_heading, sin_beam, out=product)
    sin_world += product
    return cos_world, sin_world


def _circle_geometry(
    *, poses: np.ndarray, centers_m: np.ndarray, radii_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every (robot, disc) pair, each (N, C): the disc centre in the robot's body frame
    (rel_x, rel_y), its distance |rel|, R², and |rel|² − R² (≤ 0: the sensor is inside)."""
    world_x = centers_m[None, :, 0] - poses[:, 0:1]
    world_y = centers_m[None, :, 1] - poses[:, 1:2]
    cos_heading = np.cos(poses[:, 2:3])
    sin_heading = np.sin(poses[:, 2:3])
    rel_x = cos_heading * world_x + sin_heading * world_y  # body_from_world rotation R(−θ)
    rel_y = cos_heading * world_y - sin_heading * world_x
    dist_m = np.hypot(world_x, world_y)
    radius_m = radii_m[None, :]
    # (|rel| − R)(|rel| + R) rather than |rel|² − R²: no cancellation near the surface.
    clearance_sq = (dist_m - radius_m) * (dist_m + radius_m)
    return rel_x, rel_y, dist_m, radius_m * radius_m, clearance_sq


def _ray_circle_ranges(
    *,
    dir_x: np.ndarray,
    dir_y: np.ndarray,
    rel_x: np.ndarray,
    rel_y: np.ndarray,
    radius_sq: np.ndarray,
    clearance_sq: np.ndarray,
) -> np.ndarray:
    """Distance along unit rays from the origin to the entry point of discs centred at rel; inf
    on a miss. Only for a sensor outside the disc (clearance_sq = |rel|² − R² > 0).

    With b = d·rel (distance to the closest approach) and e = d × rel (miss distance), the entry
    point is at t = b − √(R² − e²) = (|rel|² − R²) / (b + √(R² − e²)); the second form has no
    cancellation. Outside the disc b² > R² − e², so the denominator has the sign of b: it is
    positive exactly when the disc is ahead and the ray meets it. Otherwise it is negative (the
    disc is behind) or NaN (the ray misses, R² < e²), and fmax(·, 0) turns both into 0, so the
    quotient is +inf: no branch, no mask. (A quotient that overflows is +inf as well: far
    beyond any range_max_m.) The floating-point flags these raise are silenced on purpose.
    """
    along = dir_x * rel_x + dir_y * rel_y
    across = dir_x * rel_y - dir_y * rel_x
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # see above
        return clearance_sq / np.fmax(along + np.sqrt(radius_sq - across * across), 0.0)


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
    # (In place, to keep the number of (N, beams) temporaries small; see _BLOCK_ENTRIES.)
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


@dataclass(frozen=True, eq=False)
class _Pairs:
    """Candidate (robot, disc) pairs of one scan, the sensor outside the disc; each array (P,)."""

    robot: np.ndarray  # robot index
    rel_x: np.ndarray  # disc centre in the robot's body frame (m)
    rel_y: np.ndarray
    radius_sq: np.ndarray  # R² (m²)
    clearance_sq: np.ndarray  # |rel|² − R² > 0 (m²)
    surface_m: np.ndarray  # |rel| − R, a lower bound on every range to this disc
    first: np.ndarray  # first beam of the sector the disc subtends, in [0, beams)
    counts: np.ndarray  # beams in that sector (at most beams after padding)


def _merge_pairs(
    *,
    nearest: np.ndarray,
    pairs: _Pairs,
    select: np.ndarray,
    beam_dirs: tuple[np.ndarray, np.ndarray],
    bound: np.ndarray | None,
) -> None:
    """Intersect the selected pairs with the beams of their sectors and fold the ranges into
    ``nearest`` (flat, N × 2·beams, doubled beam index) with a minimum.

    ``beam_dirs`` are the body-frame (cos, sin) of the doubled beam index, each (2·beams,).
    With ``bound`` (same layout as ``nearest``): a pair is skipped when every beam of its sector
    already has a return nearer than the disc's surface, so none of its ranges could be the
    minimum.
    """
    cos_beam, sin_beam = beam_dirs
    beams = cos_beam.size // 2
    if bound is not None:
        kept = []
        for chunk in _chunks(pairs=pairs, select=select):
            _, flat = _expand(pairs=pairs, chunk=chunk, beams=beams)
            counts = pairs.counts[chunk]
            # Slack: a computed range may undercut the surface distance by a few ulps.
            visible = bound[flat] > np.repeat(pairs.surface_m[chunk] - _CULL_SLACK_M, counts)
            kept.append(chunk[np.logical_or.reduceat(visible, np.cumsum(counts) - counts)])
        select = np.concatenate(kept)
    for chunk in _chunks(pairs=pairs, select=select):
        beam_idx, flat = _expand(pairs=pairs, chunk=chunk, beams=beams)
        counts = pairs.counts[chunk]
        ranges = _ray_circle_ranges(
            dir_x=cos_beam[beam_idx],
            dir_y=sin_beam[beam_idx],
            rel_x=np.repeat(pairs.rel_x[chunk], counts),
            rel_y=np.repeat(pairs.rel_y[chunk], counts),
            radius_sq=np.repeat(pairs.radius_sq[chunk], counts),
            clearance_sq=np.repeat(pairs.clearance_sq[chunk], counts),
        )
        np.minimum.at(nearest, flat, ranges)


def _chunks(*, pairs: _Pairs, select: np.ndarray) -> list[np.ndarray]:
    """Split the selected pairs (whole) into runs of about _BLOCK_ENTRIES entries; no empties."""
    if select.size == 0:
        return []
    ends = np.cumsum(pairs.counts[select])
    if ends[-1] <= _BLOCK_ENTRIES:
        return [select]
    cuts = np.searchsorted(ends, np.arange(_BLOCK_ENTRIES, int(ends[-1]), _BLOCK_ENTRIES))
    return [chunk for chunk in np.split(select, np.unique(cuts)) if chunk.size > 0]


def _expand(*, pairs: _Pairs, chunk: np.ndarray, beams: int) -> tuple[np.ndarray, np.ndarray]:
    """One entry per (pair, beam of its sector): the doubled beam index and the flat index
    robot · 2·beams + beam, each (sum of counts,)."""
    counts = pairs.counts[chunk]
    starts = np.cumsum(counts) - counts
    beam_idx = np.arange(int(starts[-1] + counts[-1])) + np.repeat(
        pairs.first[chunk] - starts, counts
    )
    return beam_idx, beam_idx + np.repeat(pairs.robot[chunk] * (2 * beams), counts)


def _fold(doubled: np.ndarray, beams: int) -> np.ndarray:
    """(N·2·beams,) doubled-index minima → (N, beams)."""
    doubled = doubled.reshape(-1, 2 * beams)
    return np.minimum(doubled[:, :beams], doubled[:, beams:])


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
    Three cullings keep the work near the number of (robot, beam, visible disc) triples:

    1. range: discs whose surface is beyond range_max_m are dropped;
    2. sector: a disc is intersected only with the beams of the angular sector it subtends,
       widened by one beam on each side (rounding never drops a grazing hit);
    3. occlusion (only where sectors overlap a lot): each robot's discs are taken in passes by
       rank of surface distance (see _PASS_RANKS); in a later pass a disc is skipped when every
       beam of its sector already has a return nearer than its surface.
    """
    n = poses.shape[0]
    beams = model.beams
    if n == 0 or centers_m.shape[0] == 0:
        return other_m.copy()
    rel_x, rel_y, dist_m, radius_sq, clearance_sq = _circle_geometry(
        poses=poses, centers_m=centers_m, radii_m=radii_m
    )
    surface_m = dist_m - radii_m[None, :]
    candidate = (surface_m <= model.range_max_m + _CULL_SLACK_M) & (
        owner[None, :] != np.arange(n)[:, None]
    )
    # A sensor inside a disc is blind: that disc is at range 0 along every beam.
    blind = (candidate & (clearance_sq <= 0.0)).any(axis=1)
    candidate &= ~blind[:, None]
    robot_idx, disc_idx = np.nonzero(candidate)
    pairs = _sector_pairs(
        robot_idx=robot_idx,
        disc_idx=disc_idx,
        rel_x=rel_x,
        rel_y=rel_y,
        dist_m=dist_m,
        radii_m=radii_m,
        radius_sq=radius_sq,
        clearance_sq=clearance_sq,
        surface_m=surface_m,
        model=model,
    )
    passes = _occlusion_passes(
        pairs=pairs, candidate=candidate, surface_m=surface_m, disc_idx=disc_idx, beams=beams
    )
    nearest = _nearest_by_passes(pairs=pairs, passes=passes, model=model, other_m=other_m)
    return np.where(blind[:, None], 0.0, np.minimum(_fold(nearest, beams), other_m))


def _sector_pairs(
    *,
    robot_idx: np.ndarray,
    disc_idx: np.ndarray,
    rel_x: np.ndarray,
    rel_y: np.ndarray,
    dist_m: np.ndarray,
    radii_m: np.ndarray,
    radius_sq: np.ndarray,
    clearance_sq: np.ndarray,
    surface_m: np.ndarray,
    model: LidarModel,
) -> _Pairs:
    """The candidate (robot, disc) pairs with the sector [bearing − half_width, bearing +
    half_width] each disc covers, in beam units, widened by one beam on each side. The (N, M)
    grids are indexed by ``robot_idx``, ``disc_idx``."""
    beams = model.beams
    rel_x = rel_x[robot_idx, disc_idx]
    rel_y = rel_y[robot_idx, disc_idx]
    dist_m = dist_m[robot_idx, disc_idx]
    inv_increment = 1.0 / model.angle_increment_rad
    half_width_rad = np.arcsin(np.minimum(radii_m[disc_idx] / dist_m, 1.0))
    bearing_rad = np.arctan2(rel_y, rel_x) - model.angle_min_rad
    first = np.floor((bearing_rad - half_width_rad) * inv_increment).astype(np.int64) - 1
    last = np.floor((bearing_rad + half_width_rad) * inv_increment).astype(np.int64) + 2
    return _Pairs(
        robot=robot_idx,
        rel_x=rel_x,
        rel_y=rel_y,
        radius_sq=radius_sq[0, disc_idx],
        clearance_sq=clearance_sq[robot_idx, disc_idx],
        surface_m=surface_m[robot_idx, disc_idx],
        first=np.mod(first, beams),
        counts=np.minimum(last - first + 1, beams),
    )


def _occlusion_passes(
    *,
    pairs: _Pairs,
    candidate: np.ndarray,
    surface_m: np.ndarray,
    disc_idx: np.ndarray,
    beams: int,
) -> list[np.ndarray]:
    """The pairs split into passes by the rank of their surface distance among the robot's
    candidates (see _PASS_RANKS); one pass of all pairs where sectors overlap little."""
    n = candidate.shape[0]
    if int(pairs.counts.sum()) <= _OCCLUSION_MIN_OVERLAP * n * beams:
        return [np.arange(pairs.robot.size)]  # little overlap: occlusion tests would not pay
    ranked = np.where(candidate, surface_m, np.inf)
    pass_grid = np.zeros(candidate.shape, dtype=np.int8)
    for rank in _PASS_RANKS:
        if rank < candidate.shape[1]:
            kth_m = np.partition(ranked, rank - 1, axis=1)[:, rank - 1]
            pass_grid += surface_m > kth_m[:, None]
    pass_of = pass_grid[pairs.robot, disc_idx]
    return [np.flatnonzero(pass_of == k) for k in range(len(_PASS_RANKS) + 1)]


def _nearest_by_passes(
    *, pairs: _Pairs, passes: list[np.ndarray], model: LidarModel, other_m: np.ndarray
) -> np.ndarray:
    """(N·2·beams,) nearest disc return per doubled beam index, pass by pass; from the second
    pass on, a disc is skipped where every beam of its sector already has a nearer return."""
    n = other_m.shape[0]
    beams = model.beams
    # Beam index b and b + beams are the same beam, so a sector wrapping past the last beam stays
    # contiguous: first + j < 2·beams for j < count ≤ beams.
    cos_beam, sin_beam = _beam_unit_vectors(model)
    beam_dirs = (np.concatenate([cos_beam, cos_beam]), np.concatenate([sin_beam, sin_beam]))
    nearest = np.full(n * 2 * beams, np.inf)
    for pass_idx, select in enumerate(passes):
        if select.size == 0:
            continue
        bound = None
        if pass_idx > 0:
            # Anything beyond range_max_m is no return, so it bounds the search like a hit.
            folded = np.minimum(_fold(nearest, beams), other_m)
            folded = np.minimum(folded, model.range_max_m + _CULL_SLACK_M)
            bound = np.concatenate([folded, folded], axis=1).reshape(-1)
        _merge_pairs(nearest=nearest, pairs=pairs, select=select, beam_dirs=beam_dirs, bound=bound)
    return nearest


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

"""LIDAR ray casting (world/lidar.py) against analytic distances and a brute-force reference.

Tolerances: noise-free ranges are compared with closed-form ray–circle and ray–wall distances
to 1e-9 m. The caster computes each range in a few floating-point operations on coordinates of
a few metres, so its rounding error is ~1e-15 m; 1e-9 m leaves room for the (equally exact but
differently rounded) oracle formulas while still catching any geometric mistake. The culling
is checked bit for bit against a brute-force evaluation of the same kernels over every
(robot, beam, disc) triple.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.geometry import body_to_world, scan_points_body
from world import lidar
from world.lidar import LidarModel, cast_scans

TOL_M = 1e-9


def model(
    beams: int = 360,
    *,
    range_min_m: float = 0.12,
    range_max_m: float = 3.5,
    noise_std_m: float = 0.0,
    dropout_prob: float = 0.0,
) -> LidarModel:
    return LidarModel(
        beams=beams,
        range_min_m=range_min_m,
        range_max_m=range_max_m,
        noise_std_m=noise_std_m,
        dropout_prob=dropout_prob,
    )


def scan(
    m: LidarModel, poses, centers=(), radii=(), owner=(), *, arena=None, rng=None
) -> np.ndarray:
    return cast_scans(
        m,
        poses=np.asarray(poses, dtype=float).reshape(-1, 3),
        circle_centers_m=np.asarray(centers, dtype=float).reshape(-1, 2),
        circle_radii_m=np.asarray(radii, dtype=float).reshape(-1),
        owner=np.asarray(owner, dtype=int).reshape(-1),
        arena_min_m=None if arena is None else np.asarray(arena[0], dtype=float),
        arena_max_m=None if arena is None else np.asarray(arena[1], dtype=float),
        rng=rng,
    )


def ray_circle_oracle(origin, angle_rad: float, center, radius_m: float) -> float:
    """Independent oracle: smallest t ≥ 0 with |origin + t·u − center| = R, inf if none."""
    u = np.array([math.cos(angle_rad), math.sin(angle_rad)])
    m = np.asarray(center, dtype=float) - np.asarray(origin, dtype=float)
    b = float(u @ m)
    c = float(m @ m) - radius_m**2
    disc = b * b - c
    if disc < 0:
        return math.inf
    roots = [b - math.sqrt(disc), b + math.sqrt(disc)]
    ahead = [r for r in roots if r >= 0]
    return min(ahead) if ahead else math.inf


# --- the model -----------------------------------------------------------------------------


def test_beam_geometry() -> None:
    m = model(360)
    assert m.angle_min_rad == 0.0
    assert m.angle_increment_rad == pytest.approx(2 * math.pi / 360, rel=1e-15)
    angles = m.beam_angles_rad
    assert angles.shape == (360,)
    assert angles[0] == 0.0
    np.testing.assert_allclose(np.diff(angles), m.angle_increment_rad, rtol=1e-12)
    assert angles[-1] < 2 * math.pi


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"beams": 0}, "beams"),
        ({"beams": 2.5}, "beams"),
        ({"beams": True}, "beams"),
        ({"range_min_m": -0.1}, "range_min_m"),
        ({"range_max_m": math.inf}, "range_max_m"),
        ({"range_min_m": 1.0, "range_max_m": 1.0}, "range_max_m"),
        ({"noise_std_m": -0.01}, "noise_std_m"),
        ({"noise_std_m": math.nan}, "noise_std_m"),
        ({"dropout_prob": 1.5}, "dropout_prob"),
        ({"dropout_prob": -0.1}, "dropout_prob"),
    ],
)
def test_model_validation_names_the_field(kwargs: dict, field: str) -> None:
    args = {
        "beams": 360,
        "range_min_m": 0.12,
        "range_max_m": 3.5,
        "noise_std_m": 0.01,
        "dropout_prob": 0.0,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=field):
        LidarModel(**args)


# --- analytic distances --------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(
    x=st.floats(-5, 5),
    y=st.floats(-5, 5),
    theta=st.floats(-math.pi, math.pi),
    beam=st.integers(0, 359),
    distance_m=st.floats(0.6, 3.0),
    radius_m=st.floats(0.05, 0.4),
)
def test_beam_at_the_centre_returns_distance_minus_radius(
    *, x, y, theta, beam, distance_m, radius_m
) -> None:
    m = model(360)
    world_angle = theta + m.beam_angles_rad[beam]
    center = [x + distance_m * math.cos(world_angle), y + distance_m * math.sin(world_angle)]
    ranges = scan(m, [x, y, theta], [center], [radius_m], [-1])
    assert ranges.shape == (1, 360)
    assert abs(ranges[0, beam] - (distance_m - radius_m)) <= TOL_M


@settings(max_examples=200, deadline=None)
@given(
    theta=st.floats(-math.pi, math.pi),
    beam=st.integers(0, 89),
    along_m=st.floats(0.5, 3.0),
    offset_fraction=st.floats(-0.99, 0.99),
    radius_m=st.floats(0.05, 0.4),
)
def test_off_centre_hit_matches_chord_formula(
    *, theta, beam, along_m, offset_fraction, radius_m
) -> None:
    """A disc whose centre is ``offset`` to the side of the beam: t = b − √(R² − e²)."""
    m = model(90, range_min_m=0.0)  # the hit may be as close as 0.1 m
    world_angle = theta + m.beam_angles_rad[beam]
    u = np.array([math.cos(world_angle), math.sin(world_angle)])
    normal = np.array([-u[1], u[0]])
    offset_m = offset_fraction * radius_m
    origin = np.array([0.3, -0.2])
    center = origin + along_m * u + offset_m * normal
    ranges = scan(m, [*origin, theta], [center], [radius_m], [-1])
    expected = along_m - math.sqrt(radius_m**2 - offset_m**2)
    assert abs(ranges[0, beam] - expected) <= TOL_M


def test_every_beam_against_the_oracle() -> None:
    """All beams of a small random scene, hits and misses, against the per-beam oracle."""
    rng = np.random.default_rng(3)
    m = model(72, range_min_m=0.0, range_max_m=100.0)
    pose = np.array([0.1, -0.3, 0.8])
    centers = rng.uniform(-3, 3, size=(6, 2))
    radii = rng.uniform(0.1, 0.5, size=6)
    keep = np.hypot(*(centers - pose[:2]).T) > radii + 0.05  # sensor outside every disc
    centers, radii = centers[keep], radii[keep]
    ranges = scan(m, pose, centers, radii, -np.ones(len(radii)))
    for i, alpha in enumerate(m.beam_angles_rad):
        hits = [
            ray_circle_oracle(pose[:2], pose[2] + alpha, c, r)
            for c, r in zip(centers, radii, strict=True)
        ]
        expected = min(hits, default=math.inf)
        if math.isinf(expected):
            assert math.isinf(ranges[0, i])
        else:
            assert abs(ranges[0, i] - expected) <= TOL_M


def test_wall_distances() -> None:
    m = model(360, range_max_m=20.0)
    arena = ([-2.0, -1.0], [3.0, 4.0])
    x, y = 0.5, 1.5
    ranges = scan(m, [x, y, 0.0], arena=arena)[0]
    assert abs(ranges[0] - (3.0 - x)) <= TOL_M  # east
    assert abs(ranges[90] - (4.0 - y)) <= TOL_M  # north
    assert abs(ranges[180] - (x + 2.0)) <= TOL_M  # west
    assert abs(ranges[270] - (y + 1.0)) <= TOL_M  # south
    # Heading north: beam 0 looks north, beam 90 west.
    turned = scan(m, [x, y, math.pi / 2], arena=arena)[0]
    assert abs(turned[0] - (4.0 - y)) <= TOL_M
    assert abs(turned[90] - (x + 2.0)) <= TOL_M
    # Every beam against the first wall crossing along the ray.
    theta = 0.37
    ranges = scan(m, [x, y, theta], arena=arena)[0]
    for i, alpha in enumerate(m.beam_angles_rad):
        c, s = math.cos(theta + alpha), math.sin(theta + alpha)
        tx = (3.0 - x) / c if c > 0 else (-2.0 - x) / c if c < 0 else math.inf
        ty = (4.0 - y) / s if s > 0 else (-1.0 - y) / s if s < 0 else math.inf
        assert abs(ranges[i] - min(tx, ty)) <= TOL_M


def test_a_beam_exactly_parallel_to_a_wall() -> None:
    """With θ = 0, beam 0's world direction is (1, +0) exactly: parallel to two walls."""
    m = model(4, range_max_m=10.0)
    ranges = scan(m, [0.0, 0.0, 0.0], arena=([-1.0, -2.0], [3.0, 4.0]))[0]
    assert abs(ranges[0] - 3.0) <= TOL_M
    assert abs(ranges[2] - 1.0) <= TOL_M
    assert not np.isnan(ranges).any()
    # Both signed zeros, on both axes, straight through the wall kernel.
    dir_x = np.array([[1.0, 1.0, 0.0, -0.0, -1.0]])
    dir_y = np.array([[0.0, -0.0, 1.0, -1.0, -0.0]])
    walls = lidar._wall_ranges(
        poses=np.array([[0.5, 0.5, 0.0]]),
        dir_x=dir_x,
        dir_y=dir_y,
        arena_min_m=np.array([-1.0, -2.0]),
        arena_max_m=np.array([3.0, 4.0]),
    )
    np.testing.assert_array_equal(walls, [[2.5, 2.5, 3.5, 2.5, 1.5]])


def test_discs_and_walls_together() -> None:
    m = model(360, range_max_m=10.0)
    ranges = scan(m, [0.0, 0.0, 0.0], [[1.0, 0.0]], [0.25], [-1], arena=([-4, -4], [4, 4]))[0]
    assert abs(ranges[0] - 0.75) <= TOL_M  # the disc is in front of the wall
    assert abs(ranges[180] - 4.0) <= TOL_M  # the wall behind


# --- occlusion, own body, overlap ----------------------------------------------------------


def test_nearer_disc_hides_farther_one() -> None:
    m = model(360)
    near_far = scan(m, [0, 0, 0], [[1.0, 0.0], [2.0, 0.0]], [0.2, 0.2], [-1, -1])[0]
    assert abs(near_far[0] - 0.8) <= TOL_M
    far_only = scan(m, [0, 0, 0], [[2.0, 0.0]], [0.2], [-1])[0]
    assert abs(far_only[0] - 1.8) <= TOL_M
    # A big far disc is still seen around the edges of a small near one.
    partial = scan(m, [0, 0, 0], [[1.0, 0.0], [3.0, 0.0]], [0.05, 0.45], [-1, -1])[0]
    assert abs(partial[0] - 0.95) <= TOL_M
    edge = 5  # 5°: beyond the near disc (half-width asin(0.05) ≈ 2.9°), within the far one
    expected = ray_circle_oracle([0, 0], math.radians(edge), [3.0, 0.0], 0.45)
    assert math.isfinite(expected)
    assert abs(partial[edge] - expected) <= TOL_M


def test_own_body_is_invisible_but_others_see_it() -> None:
    m = model(360)
    poses = [[0.0, 0.0, 0.0], [1.0, 0.0, math.pi]]
    bodies = [[0.0, 0.0], [1.0, 0.0]]
    ranges = scan(m, poses, bodies, [0.15, 0.15], [0, 1])
    assert abs(ranges[0, 0] - 0.85) <= TOL_M  # robot 0 sees robot 1 ahead
    assert abs(ranges[1, 0] - 0.85) <= TOL_M  # and robot 1 (facing west) sees robot 0
    assert np.isinf(ranges[0, 20:340]).all()  # nothing else, and not its own body


def test_sensor_inside_a_disc_sees_nothing() -> None:
    m = model(360)
    # Robot 0's centre is inside obstacle 0 (overlap): that disc is at range 0 on every beam,
    # below range_min, so the whole scan is "no return" — even the wall and the other disc.
    ranges = scan(
        m,
        [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]],
        [[0.05, 0.0], [1.0, 1.0]],
        [0.3, 0.2],
        [-1, -1],
        arena=([-3, -3], [3, 3]),
    )
    assert np.isinf(ranges[0]).all()
    assert np.isfinite(ranges[1]).any()  # robot 1 is unaffected
    # Exactly at the centre of a disc, and with range_min_m = 0: still no NaN, still no return.
    at_centre = scan(model(360, range_min_m=0.0), [0, 0, 0], [[0.0, 0.0]], [0.2], [-1])
    assert np.isinf(at_centre).all()


def test_range_limits_become_inf() -> None:
    m = model(360, range_min_m=0.12, range_max_m=3.5)
    too_close = scan(m, [0, 0, 0], [[0.3, 0.0]], [0.25], [-1])[0]  # surface at 0.05 m
    assert np.isinf(too_close[0])
    too_far = scan(m, [0, 0, 0], [[4.0, 0.0]], [0.2], [-1])[0]  # surface at 3.8 m
    assert np.isinf(too_far).all()
    in_range = scan(m, [0, 0, 0], [[3.6, 0.0]], [0.2], [-1])[0]  # surface at 3.4 m
    assert abs(in_range[0] - 3.4) <= TOL_M
    nothing = scan(m, [0, 0, 0])
    assert nothing.shape == (1, 360) and np.isinf(nothing).all()
    far_walls = scan(m, [0, 0, 0], arena=([-10, -10], [10, 10]))
    assert np.isinf(far_walls).all()


# --- noise and dropout ---------------------------------------------------------------------


def open_arena_scene(n: int = 100) -> tuple[np.ndarray, tuple]:
    """n robots in a 4 m × 4 m arena, no discs: every beam hits a wall within 0.3–5.4 m."""
    rng = np.random.default_rng(11)
    poses = np.column_stack([rng.uniform(-1.7, 1.7, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
    return poses, ([-2.0, -2.0], [2.0, 2.0])


def test_noise_statistics() -> None:
    sigma = 0.02
    poses, arena = open_arena_scene()
    clean = scan(model(360, range_min_m=0.0, range_max_m=10.0), poses, arena=arena)
    noisy_model = model(360, range_min_m=0.0, range_max_m=10.0, noise_std_m=sigma)
    noisy = scan(noisy_model, poses, arena=arena, rng=np.random.default_rng(7))
    assert np.isfinite(clean).all() and np.isfinite(noisy).all()  # walls ≥ 0.3 m = 15σ away
    residual = (noisy - clean).ravel()
    n = residual.size  # 36 000
    # Sample std has relative standard error 1/√(2n) ≈ 0.37 %: 3 % is ~8 standard errors.
    assert residual.std() == pytest.approx(sigma, rel=0.03)
    # The mean has standard error σ/√n ≈ 1e-4 m: 5 standard errors.
    assert abs(residual.mean()) <= 5 * sigma / math.sqrt(n)
    # Independent beams: neighbouring residuals are uncorrelated (|r| ≲ 5/√n ≈ 0.026).
    assert abs(np.corrcoef(residual[:-1], residual[1:])[0, 1]) <= 0.03


def test_dropout_fraction() -> None:
    p = 0.25
    poses, arena = open_arena_scene()
    clean = scan(model(360, range_max_m=10.0), poses, arena=arena)
    dropped = scan(
        model(360, range_max_m=10.0, dropout_prob=p),
        poses,
        arena=arena,
        rng=np.random.default_rng(5),
    )
    lost = np.isinf(dropped)
    # Standard error √(p(1−p)/n) ≈ 0.0023 for n = 36 000: 0.012 is ~5 standard errors.
    assert lost.mean() == pytest.approx(p, abs=0.012)
    # Without noise the beams that survive are the clean ranges, bit for bit.
    np.testing.assert_array_equal(dropped[~lost], clean[~lost])


def test_rng_none_is_noise_free_and_seeds_reproduce() -> None:
    poses, arena = open_arena_scene(20)
    m = model(360, range_max_m=10.0, noise_std_m=0.01, dropout_prob=0.1)
    clean = scan(m, poses, arena=arena)
    np.testing.assert_array_equal(clean, scan(model(360, range_max_m=10.0), poses, arena=arena))
    a = scan(m, poses, arena=arena, rng=np.random.default_rng(42))
    b = scan(m, poses, arena=arena, rng=np.random.default_rng(42))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, clean)


def test_noise_never_pushes_a_return_out_of_band() -> None:
    m = model(360, range_min_m=0.12, range_max_m=3.5, noise_std_m=0.5)
    poses, arena = open_arena_scene(30)
    ranges = scan(m, poses, [[0.0, 0.0]], [0.3], [-1], arena=arena, rng=np.random.default_rng(1))
    finite = ranges[np.isfinite(ranges)]
    assert finite.size > 0
    assert finite.min() >= 0.12 and finite.max() <= 3.5
    assert not np.isnan(ranges).any()


# --- culling equals brute force ------------------------------------------------------------


def circle_geometry(
    *, poses: np.ndarray, centers_m: np.ndarray, radii_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The oracle's geometry, numpy over every (robot, disc) pair, each (N, C): the disc centre
    in the robot's body frame (rel_x, rel_y), its distance |rel|, R², and |rel|² − R² (≤ 0:
    the sensor is inside)."""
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


def ray_circle_ranges(
    *,
    dir_x: np.ndarray,
    dir_y: np.ndarray,
    rel_x: np.ndarray,
    rel_y: np.ndarray,
    radius_sq: np.ndarray,
    clearance_sq: np.ndarray,
) -> np.ndarray:
    """The oracle's ranges, numpy: distance along unit rays from the origin to the entry point
    of discs centred at rel, inf on a miss, for a sensor outside the disc — the formula that
    world/lidar.py's kernel evaluates (derived in its docstring), fmax(·, 0) mapping a disc
    behind or a miss to +inf. The floating-point flags these raise are silenced on purpose."""
    along = dir_x * rel_x + dir_y * rel_y
    across = dir_x * rel_y - dir_y * rel_x
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # see above
        return clearance_sq / np.fmax(along + np.sqrt(radius_sq - across * across), 0.0)


def brute_force_true_ranges(
    m: LidarModel, poses, centers, radii, owner, *, arena=None
) -> np.ndarray:
    """Every (robot, beam, disc) triple through the numpy formulas above, no culling at all,
    then the same in-band rule: must equal cast_scans (a compiled kernel over a grid) bit for
    bit."""
    n = poses.shape[0]
    rel_x, rel_y, _, radius_sq, clearance_sq = circle_geometry(
        poses=poses, centers_m=centers, radii_m=radii
    )
    cos_beam, sin_beam = lidar._beam_unit_vectors(m)
    t = ray_circle_ranges(
        dir_x=cos_beam[None, :, None],
        dir_y=sin_beam[None, :, None],
        rel_x=rel_x[:, None, :],
        rel_y=rel_y[:, None, :],
        radius_sq=radius_sq[:, None, :],
        clearance_sq=clearance_sq[:, None, :],
    )  # (N, beams, C)
    t = np.where(clearance_sq[:, None, :] <= 0.0, 0.0, t)  # sensor inside: range 0
    t = np.where(owner[None, None, :] == np.arange(n)[:, None, None], np.inf, t)
    nearest = t.min(axis=2) if t.shape[2] else np.full((n, m.beams), np.inf)
    if arena is not None:
        dir_x, dir_y = lidar._beam_directions_world(poses, m)
        walls = lidar._wall_ranges(
            poses=poses,
            dir_x=dir_x,
            dir_y=dir_y,
            arena_min_m=np.asarray(arena[0], float),
            arena_max_m=np.asarray(arena[1], float),
        )
        nearest = np.minimum(nearest, walls)
    return lidar._in_band(nearest, m)


def random_swarm(seed: int, *, n: int, n_obstacles: int, half_m: float):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-half_m + 0.2, half_m - 0.2, size=(n, 2))
    poses = np.column_stack([xy, rng.uniform(-math.pi, math.pi, n)])
    centers = np.vstack([xy, rng.uniform(-half_m, half_m, size=(n_obstacles, 2))])
    radii = np.concatenate([np.full(n, 0.15), rng.uniform(0.1, 0.5, n_obstacles)])
    owner = np.concatenate([np.arange(n), -np.ones(n_obstacles, dtype=int)])
    return poses, centers, radii, owner


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("with_arena", [False, True])
def test_culling_equals_brute_force(seed: int, with_arena: bool) -> None:
    """~50 robots and a few obstacles over a 12 m square: many discs out of range, sectors
    that wrap past beam 0, robots overlapping robots (blind sensors)."""
    poses, centers, radii, owner = random_swarm(seed, n=50, n_obstacles=8, half_m=6.0)
    m = model(360)
    arena = ([-6.0, -6.0], [6.0, 6.0]) if with_arena else None
    got = scan(m, poses, centers, radii, owner, arena=arena)
    np.testing.assert_array_equal(
        got, brute_force_true_ranges(m, poses, centers, radii, owner, arena=arena)
    )


def crowd(seed: int):
    """60 robots and 4 obstacles on a jittered 0.4 m grid in a 3.2 m square: nobody is inside
    anybody, and every robot has dozens of discs in range."""
    rng = np.random.default_rng(seed)
    grid = np.linspace(-1.4, 1.4, 8)
    xy = np.stack(np.meshgrid(grid, grid), axis=-1).reshape(-1, 2)[rng.permutation(64)]
    xy += rng.uniform(-0.04, 0.04, size=xy.shape)
    poses = np.column_stack([xy[:60], rng.uniform(-math.pi, math.pi, 60)])
    radii = np.concatenate([np.full(60, 0.15), rng.uniform(0.1, 0.16, 4)])
    owner = np.concatenate([np.arange(60), -np.ones(4, dtype=int)])
    return poses, xy, radii, owner


@pytest.mark.parametrize("seed", range(4))
def test_culling_equals_brute_force_in_a_crowd(seed: int) -> None:
    """Sectors overlap many times over: the nearest disc of every beam among dozens."""
    poses, centers, radii, owner = crowd(seed)
    m = model(360)
    arena = ([-1.6, -1.6], [1.6, 1.6])
    got = scan(m, poses, centers, radii, owner, arena=arena)
    np.testing.assert_array_equal(
        got, brute_force_true_ranges(m, poses, centers, radii, owner, arena=arena)
    )
    # And with the sensor model on top: the same draws on the same true ranges.
    noisy = model(360, noise_std_m=0.01, dropout_prob=0.05)
    a = scan(noisy, poses, centers, radii, owner, arena=arena, rng=np.random.default_rng(seed))
    rng = np.random.default_rng(seed)
    b = brute_force_true_ranges(noisy, poses, centers, radii, owner, arena=arena)
    b = b + rng.normal(0.0, 0.01, size=b.shape)
    b = np.where(rng.random(b.shape) < 0.05, np.inf, b)
    np.testing.assert_array_equal(a, lidar._in_band(b, noisy))


@pytest.mark.parametrize("beams", [1, 3, 7, 1000])
def test_culling_equals_brute_force_for_odd_beam_counts(beams: int) -> None:
    poses, centers, radii, owner = random_swarm(9, n=20, n_obstacles=4, half_m=2.0)
    m = model(beams)
    got = scan(m, poses, centers, radii, owner)
    np.testing.assert_array_equal(got, brute_force_true_ranges(m, poses, centers, radii, owner))


def test_brute_force_reference_agrees_with_the_oracle() -> None:
    """The reference itself against the independent per-beam oracle (so 'exact' means right)."""
    poses, centers, radii, owner = random_swarm(2, n=6, n_obstacles=3, half_m=2.0)
    m = model(60, range_min_m=0.0, range_max_m=50.0)
    got = scan(m, poses, centers, radii, owner)
    for i, pose in enumerate(poses):
        for k, alpha in enumerate(m.beam_angles_rad):
            others = [j for j in range(len(radii)) if owner[j] != i]
            inside = any(np.hypot(*(centers[j] - pose[:2])) <= radii[j] for j in others)
            expected = (
                math.inf
                if inside
                else min(
                    (
                        ray_circle_oracle(pose[:2], pose[2] + alpha, centers[j], radii[j])
                        for j in others
                    ),
                    default=math.inf,
                )
            )
            if math.isinf(expected):
                assert math.isinf(got[i, k])
            else:
                assert abs(got[i, k] - expected) <= TOL_M


# --- never NaN, always in band -------------------------------------------------------------

small = st.floats(-3.0, 3.0)


@settings(max_examples=150, deadline=None)
@given(
    robots=st.lists(st.tuples(small, small, st.floats(-4.0, 4.0)), min_size=1, max_size=8),
    obstacles=st.lists(st.tuples(small, small, st.floats(1e-3, 2.0)), max_size=6),
    beams=st.integers(1, 400),
    with_arena=st.booleans(),
    range_min_m=st.sampled_from([0.0, 0.12]),
    seed=st.integers(0, 2**32 - 1),
)
def test_never_nan_and_always_in_band(
    *, robots, obstacles, beams, with_arena, range_min_m, seed
) -> None:
    """Degenerate scenes included: robots on obstacle centres, on the arena boundary, outside
    it, coincident robots, tiny and huge discs."""
    poses = np.array(robots, dtype=float)
    n = len(robots)
    centers = np.array([r[:2] for r in robots] + [o[:2] for o in obstacles]).reshape(-1, 2)
    radii = np.array([0.15] * n + [o[2] for o in obstacles])
    owner = np.array(list(range(n)) + [-1] * len(obstacles))
    m = model(beams, range_min_m=range_min_m, noise_std_m=0.05, dropout_prob=0.1)
    arena = ([-3.0, -3.0], [3.0, 3.0]) if with_arena else None
    for rng in (None, np.random.default_rng(seed)):
        ranges = scan(m, poses, centers, radii, owner, arena=arena, rng=rng)
        assert ranges.shape == (n, beams) and ranges.dtype == np.float64
        assert not np.isnan(ranges).any()
        finite = ranges[np.isfinite(ranges)]
        assert np.all(finite >= m.range_min_m) and np.all(finite > 0.0)
        assert np.all(finite <= m.range_max_m)
    clean = scan(m, poses, centers, radii, owner, arena=arena)
    np.testing.assert_array_equal(
        clean, brute_force_true_ranges(m, poses, centers, radii, owner, arena=arena)
    )


# --- shapes and validation -----------------------------------------------------------------


def test_no_robots_and_no_discs() -> None:
    m = model(8)
    assert scan(m, np.zeros((0, 3)), [[0.0, 0.0]], [0.2], [-1]).shape == (0, 8)
    walls_only = scan(m, [0.0, 0.0, 0.0], arena=([-1, -1], [1, 1]))
    assert walls_only.shape == (1, 8) and np.isfinite(walls_only).all()


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ({"poses": np.zeros((2, 2))}, "poses"),
        ({"poses": np.array([[0.0, math.nan, 0.0]])}, "poses"),
        ({"circle_centers_m": np.zeros((1, 3))}, "circle_centers_m"),
        ({"circle_radii_m": np.array([0.0])}, "circle_radii_m"),
        ({"circle_radii_m": np.array([0.1, 0.2])}, "circle_radii_m"),
        ({"owner": np.array([1])}, "owner"),
        ({"owner": np.array([-2])}, "owner"),
        ({"owner": np.array([0.0])}, "owner"),
        ({"owner": np.array([0, 0])}, "owner"),
        ({"arena_min_m": np.array([-1.0, -1.0])}, "arena_min_m"),
        ({"arena_min_m": np.zeros(2), "arena_max_m": np.array([1.0, 0.0])}, "arena_max_m"),
        ({"arena_min_m": np.zeros(3), "arena_max_m": np.ones(2)}, "arena_min_m"),
    ],
)
def test_cast_scans_validation_names_the_argument(override: dict, field: str) -> None:
    args = {
        "poses": np.zeros((1, 3)),
        "circle_centers_m": np.array([[1.0, 0.0]]),
        "circle_radii_m": np.array([0.2]),
        "owner": np.array([-1]),
    }
    args.update(override)
    with pytest.raises(ValueError, match=field):
        cast_scans(model(8), **args)


# --- scan points in the world (swarm.geometry's transforms, tested in tests/unit/swarm) ------


def test_scan_points_land_on_the_surfaces() -> None:
    """End to end: every return, mapped to the world, lies on the surface of some disc."""
    poses, centers, radii, owner = random_swarm(4, n=10, n_obstacles=4, half_m=2.0)
    m = model(360)
    ranges = scan(m, poses, centers, radii, owner)
    checked = 0
    for i in range(len(poses)):
        points_world = body_to_world(scan_points_body(ranges[i], m), poses[i])
        others = owner != i
        gaps = np.abs(
            np.hypot(*(points_world[:, None, :] - centers[None, others, :]).transpose(2, 0, 1))
            - radii[None, others]
        )
        assert np.all(gaps.min(axis=1) <= TOL_M)
        checked += len(points_world)
    assert checked > 100


@pytest.mark.parametrize("seed", range(3))
def test_grid_equals_brute_force_at_bench_density_with_far_obstacles(seed: int) -> None:
    """`swarm bench world`'s density (2.25 m² per robot) over many grid cells, robots on cell
    borders and beyond the discs' extent, and obstacles far out (the grid's cells widen)."""
    rng = np.random.default_rng(seed)
    n, half_m = 150, 0.5 * math.sqrt(150 * 2.25)
    xy = rng.uniform(-half_m, half_m, size=(n, 2))
    xy[:5, 0] = np.round(xy[:5, 0] / 3.65) * 3.65  # on cell borders (cell = 3.5 m + R_max)
    poses = np.column_stack([xy, rng.uniform(-math.pi, math.pi, n)])
    far = np.array([[400.0, -300.0], [half_m + 3.0, 0.0]])
    centers = np.vstack([xy, rng.uniform(-half_m, half_m, size=(10, 2)), far])
    radii = np.concatenate([np.full(n, 0.15), rng.uniform(0.1, 0.5, 12)])
    owner = np.concatenate([np.arange(n), -np.ones(12, dtype=int)])
    outside = np.array([[half_m + 4.0, 0.5, 3.0], [401.0, -300.0, 0.0]])  # sensors off the grid
    poses = np.vstack([poses, outside])
    m = model(360)
    got = scan(m, poses, centers, radii, owner)
    np.testing.assert_array_equal(got, brute_force_true_ranges(m, poses, centers, radii, owner))
    assert np.isfinite(got[-1]).sum() > 0  # the far sensor sees the far obstacle

"""Scripted obstacles (world/obstacles.py): positions and velocities along their paths.

Expected values are worked out by hand on paths with round lengths; tolerances are a few ulps of
the coordinates (1e-12 m), since every step is a handful of additions and one division.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from world.obstacles import ObstaclePath, obstacle_radii, obstacle_states

ATOL_M = 1e-12


def state_at(path: ObstaclePath, t_s: float) -> tuple[np.ndarray, np.ndarray]:
    positions, velocities = obstacle_states([path], t_s)
    return positions[0], velocities[0]


def test_static_obstacle_never_moves() -> None:
    path = ObstaclePath(
        radius_m=0.2, waypoints_m=np.array([[1.0, -2.0]]), speed_mps=0.0, loop=False
    )
    for t in (0.0, 0.5, 1e6):
        p, v = state_at(path, t)
        np.testing.assert_array_equal(p, [1.0, -2.0])
        np.testing.assert_array_equal(v, [0.0, 0.0])


def test_zero_speed_with_waypoints_stays_at_the_first() -> None:
    path = ObstaclePath(
        radius_m=0.2, waypoints_m=np.array([[0.0, 0.0], [1.0, 0.0]]), speed_mps=0.0, loop=True
    )
    p, v = state_at(path, 10.0)
    np.testing.assert_array_equal(p, [0.0, 0.0])
    np.testing.assert_array_equal(v, [0.0, 0.0])


def test_walks_a_segment_then_stops_at_its_end() -> None:
    path = ObstaclePath(
        radius_m=0.2, waypoints_m=np.array([[3.0, 1.0], [3.0, -1.0]]), speed_mps=0.5, loop=False
    )
    p, v = state_at(path, 0.0)
    np.testing.assert_allclose(p, [3.0, 1.0], atol=ATOL_M)
    np.testing.assert_allclose(v, [0.0, -0.5], atol=ATOL_M)
    p, v = state_at(path, 1.0)
    np.testing.assert_allclose(p, [3.0, 0.5], atol=ATOL_M)
    np.testing.assert_allclose(v, [0.0, -0.5], atol=ATOL_M)
    for t in (4.0, 4.5, 100.0):  # length 2 m at 0.5 m/s: arrives at t = 4 s and stays
        p, v = state_at(path, t)
        np.testing.assert_array_equal(p, [3.0, -1.0])
        np.testing.assert_array_equal(v, [0.0, 0.0])


def test_polyline_turns_the_corner() -> None:
    path = ObstaclePath(
        radius_m=0.1,
        waypoints_m=np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]]),
        speed_mps=1.0,
        loop=False,
    )
    p, v = state_at(path, 0.25)
    np.testing.assert_allclose(p, [0.25, 0.0], atol=ATOL_M)
    np.testing.assert_allclose(v, [1.0, 0.0], atol=ATOL_M)
    p, v = state_at(path, 1.0)  # exactly at the corner: already on the next segment
    np.testing.assert_allclose(p, [1.0, 0.0], atol=ATOL_M)
    np.testing.assert_allclose(v, [0.0, 1.0], atol=ATOL_M)
    p, v = state_at(path, 2.5)
    np.testing.assert_allclose(p, [1.0, 1.5], atol=ATOL_M)
    np.testing.assert_allclose(v, [0.0, 1.0], atol=ATOL_M)


def test_loop_walks_the_closed_polygon_forever() -> None:
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    path = ObstaclePath(radius_m=0.1, waypoints_m=square, speed_mps=2.0, loop=True)
    # Perimeter 4 m at 2 m/s: one lap every 2 s, the closing edge (0,1) → (0,0) included.
    cases = {
        0.25: ([0.5, 0.0], [2.0, 0.0]),
        0.75: ([1.0, 0.5], [0.0, 2.0]),
        1.75: ([0.0, 0.5], [0.0, -2.0]),
        2.0: ([0.0, 0.0], [2.0, 0.0]),
        2.25: ([0.5, 0.0], [2.0, 0.0]),
        1000.0 + 1.25: ([0.5, 1.0], [-2.0, 0.0]),
    }
    for t, (p_expected, v_expected) in cases.items():
        p, v = state_at(path, t)
        # Arc length s = speed·t is reduced mod 4 m; at t ≈ 1000 s, s carries ulp(2000) ≈ 2e-13.
        np.testing.assert_allclose(p, p_expected, atol=1e-11)
        np.testing.assert_allclose(v, v_expected, atol=ATOL_M)


def test_two_waypoint_loop_goes_back_and_forth() -> None:
    path = ObstaclePath(
        radius_m=0.1, waypoints_m=np.array([[0.0, 0.0], [2.0, 0.0]]), speed_mps=1.0, loop=True
    )
    p, v = state_at(path, 3.0)  # out in 2 s, 1 s on the way back
    np.testing.assert_allclose(p, [1.0, 0.0], atol=ATOL_M)
    np.testing.assert_allclose(v, [-1.0, 0.0], atol=ATOL_M)


def test_repeated_waypoints_are_skipped() -> None:
    path = ObstaclePath(
        radius_m=0.1,
        waypoints_m=np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0]]),
        speed_mps=1.0,
        loop=False,
    )
    p, v = state_at(path, 1.5)
    np.testing.assert_allclose(p, [1.0, 0.5], atol=ATOL_M)
    np.testing.assert_allclose(v, [0.0, 1.0], atol=ATOL_M)
    degenerate = ObstaclePath(
        radius_m=0.1, waypoints_m=np.array([[2.0, 2.0], [2.0, 2.0]]), speed_mps=1.0, loop=True
    )
    p, v = state_at(degenerate, 3.0)
    np.testing.assert_array_equal(p, [2.0, 2.0])
    np.testing.assert_array_equal(v, [0.0, 0.0])


def test_before_the_start_sits_at_the_first_waypoint() -> None:
    path = ObstaclePath(
        radius_m=0.1, waypoints_m=np.array([[0.0, 0.0], [1.0, 0.0]]), speed_mps=1.0, loop=True
    )
    p, v = state_at(path, -3.0)
    np.testing.assert_array_equal(p, [0.0, 0.0])
    np.testing.assert_array_equal(v, [0.0, 0.0])


def test_several_paths_in_order_and_radii() -> None:
    paths = [
        ObstaclePath(radius_m=0.2, waypoints_m=np.array([[1.0, 0.0]]), speed_mps=0.0, loop=False),
        ObstaclePath(
            radius_m=0.35,
            waypoints_m=np.array([[0.0, 0.0], [0.0, 4.0]]),
            speed_mps=0.5,
            loop=False,
        ),
    ]
    positions, velocities = obstacle_states(paths, 2.0)
    assert positions.shape == (2, 2) and velocities.shape == (2, 2)
    np.testing.assert_allclose(positions, [[1.0, 0.0], [0.0, 1.0]], atol=ATOL_M)
    np.testing.assert_allclose(velocities, [[0.0, 0.0], [0.0, 0.5]], atol=ATOL_M)
    radii = obstacle_radii(paths)
    assert radii.shape == (2,) and radii.dtype == np.float64
    np.testing.assert_array_equal(radii, [0.2, 0.35])


def test_no_obstacles() -> None:
    positions, velocities = obstacle_states([], 1.0)
    assert positions.shape == (0, 2) and velocities.shape == (0, 2)
    assert obstacle_radii([]).shape == (0,)


def test_waypoints_are_a_private_read_only_copy() -> None:
    waypoints = np.array([[0.0, 0.0], [1.0, 0.0]])
    path = ObstaclePath(radius_m=0.1, waypoints_m=waypoints, speed_mps=1.0, loop=False)
    waypoints[1] = [50.0, 50.0]
    np.testing.assert_array_equal(path.waypoints_m, [[0.0, 0.0], [1.0, 0.0]])
    with pytest.raises(ValueError):
        path.waypoints_m[0, 0] = 3.0


def test_accepts_nested_lists_like_a_toml_table() -> None:
    path = ObstaclePath(
        radius_m=0.2, waypoints_m=[[3.0, 1.0], [3.0, -1.0]], speed_mps=0.3, loop=False
    )
    assert path.waypoints_m.shape == (2, 2) and path.waypoints_m.dtype == np.float64


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"radius_m": 0.0}, "radius_m"),
        ({"radius_m": -0.1}, "radius_m"),
        ({"radius_m": math.nan}, "radius_m"),
        ({"radius_m": "0.2"}, "radius_m"),
        ({"waypoints_m": np.array([1.0, 2.0])}, "waypoints_m"),
        ({"waypoints_m": np.zeros((0, 2))}, "waypoints_m"),
        ({"waypoints_m": np.zeros((2, 3))}, "waypoints_m"),
        ({"waypoints_m": np.array([[0.0, math.inf], [1.0, 1.0]])}, "waypoints_m"),
        ({"waypoints_m": [[0.0, 1.0], [2.0]]}, "waypoints_m"),
        ({"speed_mps": -0.1}, "speed_mps"),
        ({"speed_mps": math.inf}, "speed_mps"),
        ({"speed_mps": 0.5, "waypoints_m": np.array([[0.0, 0.0]])}, "speed_mps"),
        ({"loop": "yes"}, "loop"),
    ],
)
def test_validation_names_the_field(kwargs: dict, field: str) -> None:
    args = {
        "radius_m": 0.2,
        "waypoints_m": np.array([[0.0, 0.0], [1.0, 0.0]]),
        "speed_mps": 0.3,
        "loop": False,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=field):
        ObstaclePath(**args)


def test_rejects_non_finite_time() -> None:
    with pytest.raises(ValueError, match="t_s"):
        obstacle_states([], math.nan)


# --- properties over random paths ----------------------------------------------------------

coordinate = st.floats(-10.0, 10.0)
waypoint_lists = st.lists(st.tuples(coordinate, coordinate), min_size=2, max_size=6)


def distance_to_polyline(p: np.ndarray, vertices: np.ndarray) -> float:
    """Independent oracle: distance from p to the polyline through ``vertices``."""
    best = math.inf
    for a, b in itertools.pairwise(vertices):
        ab = b - a
        denom = float(ab @ ab)
        u = 0.0 if denom == 0.0 else min(max(float((p - a) @ ab) / denom, 0.0), 1.0)
        best = min(best, float(np.linalg.norm(p - (a + u * ab))))
    return best


@settings(max_examples=200, deadline=None)
@given(
    waypoints=waypoint_lists,
    speed=st.floats(0.05, 2.0),
    loop=st.booleans(),
    t=st.floats(0.0, 200.0),
    dt=st.floats(1e-3, 1.0),
)
def test_moves_on_the_path_at_constant_speed(*, waypoints, speed, loop, t, dt) -> None:
    vertices = np.array(waypoints)
    path = ObstaclePath(radius_m=0.2, waypoints_m=vertices, speed_mps=speed, loop=loop)
    closed = np.vstack([vertices, vertices[:1]]) if loop else vertices
    length = float(np.sum(np.hypot(*np.diff(closed, axis=0).T)))
    p, v = state_at(path, t)
    p_later, _ = state_at(path, t + dt)
    # On the polyline (rounding of a few additions of ≤ 10 m coordinates).
    assert distance_to_polyline(p, closed) <= 1e-9
    # Lipschitz in time: never faster than the speed (chord ≤ arc).
    assert np.linalg.norm(p_later - p) <= speed * dt + 1e-9
    moving = length > 0.0 and (loop or speed * t < length)
    if moving:
        assert np.linalg.norm(v) == pytest.approx(speed, rel=1e-12)
    else:
        np.testing.assert_array_equal(v, [0.0, 0.0])

"""The keep-right symmetry breaker: handedness, opposite biases in a face-off, the cases that
must give no bias, mirror symmetry and the magnitude bound.

"To the right" of a direction u is checked with the sign of the planar cross product
u × b = u_x b_y − u_y b_x, negative for b on the right-hand side.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.control.barriers import Disc
from agent.control.symmetry import escape_input, keep_right_bias, still_ring

ACCEL = 0.35
HORIZON = 5.0
CLEARANCE = 0.35
D = 0.35  # 2·radius + margin for two TurtleBots


def _disc(x: float, y: float, vx: float = 0.0, vy: float = 0.0, dist: float = D) -> Disc:
    return Disc(x, y, vx, vy, 0.0, 0.0, dist, 0.5)


def _bias(p, v_pref, discs, *, urgency: float = 1.0, **side: float) -> np.ndarray:
    """The bias at the test's constants; ``side``: side_miss_m, side_cone_rad (default off)."""
    return np.array(
        keep_right_bias(
            p=p,
            v_pref=v_pref,
            discs=discs,
            accel_mps2=ACCEL,
            horizon_s=HORIZON,
            clearance_m=CLEARANCE,
            urgency=urgency,
            **side,
        )
    )


def _cross(u, b) -> float:
    return u[0] * b[1] - u[1] * b[0]


@pytest.mark.parametrize("heading", [0.0, 0.3, math.pi / 2, 2.0, math.pi, -2.5])
@pytest.mark.parametrize("gap_m", [0.5, 1.0, 2.0])
def test_head_on_pair_turns_to_opposite_sides(heading: float, gap_m: float) -> None:
    u = np.array([math.cos(heading), math.sin(heading)])
    speed = 0.176
    p_a, p_b = -0.5 * gap_m * u, 0.5 * gap_m * u
    v_a, v_b = speed * u, -speed * u
    b_a = _bias(tuple(p_a), tuple(v_a), [_disc(*p_b, *v_b)])
    b_b = _bias(tuple(p_b), tuple(v_b), [_disc(*p_a, *v_a)])
    assert np.linalg.norm(b_a) > 0.0
    np.testing.assert_allclose(b_a, -b_b, rtol=0, atol=1e-12)  # opposite in the world
    assert _cross(v_a, b_a) < 0.0  # each to its own right
    assert _cross(v_b, b_b) < 0.0
    # Perpendicular to the line of travel, full strength inside the conflict radius and horizon.
    assert abs(b_a @ u) <= 1e-12
    if gap_m <= D + CLEARANCE:
        assert np.linalg.norm(b_a) == pytest.approx(ACCEL, rel=1e-12)


def test_stopped_robots_in_a_face_off_still_see_the_conflict() -> None:
    """The ego's side of the relative velocity is its preferred velocity: a stopped neighbour
    straight ahead of a robot that wants to go forward is a conflict."""
    b = _bias((0.0, 0.0), (0.176, 0.0), [_disc(1.0, 0.0)])
    assert _cross((1.0, 0.0), b) < 0.0


@pytest.mark.parametrize(
    "discs",
    [
        [],  # nobody around
        [_disc(1.0, 0.0, vx=0.5)],  # ahead, moving away faster than the ego wants to go
        [_disc(-1.0, 0.0, vx=-0.3)],  # behind, diverging
        [_disc(100.0, 0.0, vx=-0.2)],  # head-on but ~250 s away: far outside the horizon
        [_disc(3.0, 2.0)],  # static, passing 2 m to the side: miss distance ≫ D + clearance
        [_disc(2.0, 0.0, vx=0.176)],  # same velocity as the ego: never closer
    ],
)
def test_no_conflict_gives_no_bias(discs: list[Disc]) -> None:
    b = _bias((0.0, 0.0), (0.176, 0.0), discs)
    assert b[0] == 0.0
    assert b[1] == 0.0


def test_horizon_boundary() -> None:
    """τ = time until the predicted distance drops to D + c: just inside the horizon the bias is
    tiny but nonzero, just outside it is zero."""
    v = 0.2
    reach = D + CLEARANCE
    for tau, expect_zero in ((HORIZON * 0.99, False), (HORIZON * 1.01, True)):
        x = reach + v * tau  # closing at v: distance reaches `reach` after tau
        b = _bias((0.0, 0.0), (v, 0.0), [_disc(x, 0.0)])
        if expect_zero:
            assert np.all(b == 0.0)
        else:
            assert np.linalg.norm(b) == pytest.approx(ACCEL * (1 - tau / HORIZON), rel=1e-9)


@pytest.mark.parametrize("offset_m", [0.05, 0.3, 0.6])
@pytest.mark.parametrize("ahead_m", [0.5, 1.5, 2.0])
def test_mirror_symmetric_neighbours_give_a_perpendicular_bias(
    offset_m: float, ahead_m: float
) -> None:
    """Two neighbours mirror images of each other about the line of travel (+x): the bias is
    exactly perpendicular to it (x component 0.0, not merely small) and to the right (−y)."""
    discs = [_disc(ahead_m, offset_m, vx=-0.2), _disc(ahead_m, -offset_m, vx=-0.2)]
    b = _bias((0.0, 0.0), (0.176, 0.0), discs)
    assert b[0] == 0.0
    assert b[1] < 0.0
    # Rotated copy of the same scene: perpendicular and to the right up to rounding.
    th = 0.7
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    rot = [_disc(*(R @ (d.x_m, d.y_m)), *(R @ (d.vx_mps, d.vy_mps))) for d in discs]
    u = R @ (1.0, 0.0)
    b_rot = _bias((0.0, 0.0), tuple(0.176 * u), rot)
    np.testing.assert_allclose(b_rot, R @ b, rtol=0, atol=1e-12)
    assert _cross(u, b_rot) < 0.0


def test_urgency_scales_the_bias() -> None:
    discs = [_disc(1.0, 0.0)]
    full = _bias((0.0, 0.0), (0.176, 0.0), discs)
    half = _bias((0.0, 0.0), (0.176, 0.0), discs, urgency=0.5)
    np.testing.assert_allclose(half, 0.5 * full, rtol=1e-12)
    assert np.all(_bias((0.0, 0.0), (0.176, 0.0), discs, urgency=0.0) == 0.0)


coord = st.floats(min_value=-4.0, max_value=4.0)
speed = st.floats(min_value=-0.5, max_value=0.5)
discs_strategy = st.lists(
    st.builds(
        _disc,
        coord,
        coord,
        speed,
        speed,
        st.floats(min_value=0.05, max_value=1.0),
    ),
    max_size=8,
)


@settings(max_examples=500)
@given(
    p=st.tuples(coord, coord),
    v_pref=st.tuples(speed, speed),
    discs=discs_strategy,
    urgency=st.floats(min_value=0.0, max_value=1.0),
)
def test_magnitude_never_exceeds_the_accel(
    p: tuple[float, float], v_pref: tuple[float, float], discs: list[Disc], urgency: float
) -> None:
    b = _bias(p, v_pref, discs, urgency=urgency)
    assert np.all(np.isfinite(b))
    assert np.linalg.norm(b) <= ACCEL * urgency * (1 + 1e-12)


# --- crossings: a conflict that already has a side keeps it; the bias never brakes ---------------
SIDE_MISS = 0.05
SIDE_CONE = math.radians(45.0)  # the defaults (tests/integration/test_docs.py checks them)


def _side_bias(v_pref, discs) -> np.ndarray:
    return _bias((0.0, 0.0), v_pref, discs, side_miss_m=SIDE_MISS, side_cone_rad=SIDE_CONE)


def test_a_neighbour_already_passing_on_the_right_is_passed_on_the_right() -> None:
    """Standing 0.2 m right of the ego's path, 1 m ahead: the ego will pass it on its left
    side. Keeping right would swerve across its path (narrowing the 0.2 m miss); the rule
    widens the miss instead — to the left — and the old rule (side rule off) keeps right."""
    v = (0.176, 0.0)
    disc = [_disc(1.0, -0.2)]
    assert _cross(v, _side_bias(v, disc)) > 0.0  # to the left
    assert _cross(v, _bias((0.0, 0.0), v, disc)) < 0.0  # off: to the right


@pytest.mark.parametrize(
    "disc",
    [
        _disc(1.0, -0.03),  # a near head-on: the miss (0.03 m) is below side_miss_m
        _disc(1.0, 0.2),  # passing on the ego's left already: keeping right widens it
        _disc(0.45, -0.55),  # 51° off the heading, outside the 45° cone
    ],
)
def test_near_head_on_agreeing_or_off_to_the_side_keeps_right(disc: Disc) -> None:
    v = (0.176, 0.0)
    assert _cross(v, _side_bias(v, [disc])) < 0.0


def test_both_robots_of_an_offset_face_off_widen_the_same_miss() -> None:
    """Nearly head-on, 0.23 m apart at closest approach: each robot sees the other's closest
    approach r_c reversed, so both widen the same miss — opposite biases in the world, each
    away from r_c as seen by itself. Keeping right (the side rule off) swerves both across
    the other's path instead: each narrows the miss it had."""
    v_a, p_b, v_b = np.array((0.176, 0.0)), np.array((1.2, -0.3)), np.array((-0.17, 0.02))
    u = v_b - v_a
    r_c = p_b - (p_b @ u) / (u @ u) * u  # b's closest approach, seen from a
    assert np.linalg.norm(r_c) == pytest.approx(0.23, abs=0.005)

    def both(**side: float) -> tuple[np.ndarray, np.ndarray]:
        b_a = _bias((0.0, 0.0), tuple(v_a), [_disc(*p_b, *v_b)], **side)
        b_b = _bias(tuple(p_b), tuple(v_b), [_disc(0, 0, *v_a)], **side)
        return b_a, b_b

    b_a, b_b = both(side_miss_m=SIDE_MISS, side_cone_rad=SIDE_CONE)
    assert b_a @ r_c < 0.0 < b_b @ r_c
    np.testing.assert_allclose(b_a, -b_b, rtol=0, atol=1e-12)
    k_a, k_b = both()
    assert k_a @ r_c > 0.0 > k_b @ r_c


@pytest.mark.parametrize("offset_m", [0.2, 0.5])
def test_mirror_image_neighbours_passing_on_both_sides_keep_right(offset_m: float) -> None:
    """Two oncoming neighbours mirror images about the line of travel, each with a miss of its
    own: kept, their sides cancel sideways, which chooses no side — the rule keeps right."""
    v = (0.176, 0.0)
    discs = [_disc(1.2, offset_m, vx=-0.2), _disc(1.2, -offset_m, vx=-0.2)]
    b = _side_bias(v, discs)
    assert b[1] < 0.0
    np.testing.assert_allclose(b, _bias((0.0, 0.0), v, discs), rtol=0, atol=1e-15)


def test_a_neighbour_abeam_does_not_push_the_ego_back() -> None:
    """A robot standing abeam on the right: right of the line of sight points backwards, which
    once cancelled the tracking term and left a robot parked beside its neighbour. The bias
    keeps only its sideways part: no component against the preferred velocity."""
    v = (0.176, 0.0)
    b = _bias((0.0, 0.0), v, [_disc(0.05, -0.45)])
    assert np.linalg.norm(b) > 0.0
    assert b @ np.array(v) >= 0.0
    assert b[0] == pytest.approx(0.0, abs=1e-15)


@settings(max_examples=500)
@given(
    p=st.tuples(coord, coord),
    v_pref=st.tuples(speed, speed),
    discs=discs_strategy,
    side=st.booleans(),
)
def test_the_bias_never_brakes(
    p: tuple[float, float], v_pref: tuple[float, float], discs: list[Disc], side: bool
) -> None:
    b = _bias(
        p, v_pref, discs, side_miss_m=SIDE_MISS if side else math.inf, side_cone_rad=SIDE_CONE
    )
    assert np.all(np.isfinite(b))
    assert np.linalg.norm(b) <= ACCEL * (1 + 1e-12)
    assert b @ np.array(v_pref) >= -1e-12 * max(1.0, float(np.linalg.norm(v_pref)))


# --- the still ring and its escape ----------------------------------------------------------


def _ring(n: int) -> list[tuple[float, float]]:
    """n positions on the circle where neighbours are exactly D apart (a closed still ring)."""
    r = 0.5 * D / math.sin(math.pi / n)
    angles = [2 * math.pi * i / n for i in range(n)]
    return [(r * math.cos(a), r * math.sin(a)) for a in angles]


def test_a_closed_ring_of_standing_robots_is_a_still_ring() -> None:
    ring = _ring(5)
    discs = [_disc(x, y) for x, y in ring[1:]]
    assert still_ring(p=ring[0], v_mps=0.0, discs=discs, slow_mps=0.03, near_m=0.05)


@pytest.mark.parametrize(
    ("v_ego", "v_neighbour", "gap_m"),
    [(0.05, 0.0, 0.0), (0.0, 0.05, 0.0), (0.0, 0.0, 0.06)],
    ids=["ego moving", "neighbour moving", "nobody near"],
)
def test_no_still_ring_while_anyone_near_moves_or_nobody_is_near(
    v_ego: float, v_neighbour: float, gap_m: float
) -> None:
    discs = [_disc(D + gap_m, 0.0, vx=v_neighbour)]
    assert not still_ring(p=(0.0, 0.0), v_mps=v_ego, discs=discs, slow_mps=0.03, near_m=0.05)
    assert not still_ring(p=(0.0, 0.0), v_mps=0.0, discs=[], slow_mps=0.03, near_m=0.05)


def test_the_escape_keeps_right_of_the_goal_and_turns_a_ring_one_way_round() -> None:
    """Right of the line to the goal, at the bias's peak; for a ring each robot heading across,
    every escape points the same way round the centre (counter-clockwise)."""
    for x, y in _ring(6):
        e = np.array(escape_input(p=(x, y), goal=(-3 * x, -3 * y), accel_mps2=ACCEL))
        assert np.linalg.norm(e) == pytest.approx(ACCEL)
        assert _cross((-x, -y), e) < 0.0  # right of the heading to the goal
        assert _cross((x, y), e) > 0.0  # counter-clockwise about the centre
    assert escape_input(p=(1.0, 1.0), goal=(1.0, 1.0), accel_mps2=ACCEL) == (0.0, 0.0)

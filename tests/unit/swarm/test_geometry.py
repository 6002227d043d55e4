"""swarm/geometry.py against independent oracles: unicycle integration, frames, scans, distances.

Oracles: a fine forward-Euler integration (error bound derived below), the textbook arc formula
evaluated in 50-digit decimal arithmetic, and the special cases v = 0 and ω = 0 in closed form;
hand-computed points for the frames and scans; brute force over all pairs for the distances.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from decimal import Decimal, localcontext

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.geometry import (
    _SINC_SERIES_BELOW,
    body_to_world,
    integrate_pose,
    integrate_unicycle,
    is_return,
    min_pair_distance_m,
    pair_distances_m,
    pairwise_min_distance_m,
    scan_points_body,
    scan_points_world,
    world_from_body,
    wrap_angle,
)

EPS = np.finfo(np.float64).eps


def angle_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a − b| as angles (mod 2π), in [0, π]."""
    return np.abs(np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b)))))


def euler_reference(
    pose: np.ndarray, v_mps: float, omega_radps: float, dt_s: float, *, substeps: int
) -> np.ndarray:
    """Forward Euler with ``substeps`` steps of h = dt/substeps, evaluated without a Python loop.

    With ω constant, Euler's heading after k steps is exactly θ₀ + k·ω·h, so the position is the
    left Riemann sum x₀ + Σₖ v·h·cos(θ₀ + k·ω·h) (and likewise for y).
    """
    h = dt_s / substeps
    theta_k = pose[2] + np.arange(substeps) * (omega_radps * h)
    x = pose[0] + v_mps * h * np.sum(np.cos(theta_k))
    y = pose[1] + v_mps * h * np.sum(np.sin(theta_k))
    return np.array([x, y, pose[2] + omega_radps * dt_s])


# --- Decimal oracle of the textbook closed form (no cancellation at 50 digits) ----------------


def _dec_sin_cos(x: Decimal) -> tuple[Decimal, Decimal]:
    """sin and cos by Taylor series; fine for |x| ≲ 20 at 50 digits."""
    term_s, term_c = x, Decimal(1)
    sin_sum, cos_sum = term_s, term_c
    x_sq = x * x
    for k in range(1, 120):
        term_s = -term_s * x_sq / ((2 * k) * (2 * k + 1))
        term_c = -term_c * x_sq / ((2 * k - 1) * (2 * k))
        sin_sum += term_s
        cos_sum += term_c
    return sin_sum, cos_sum


def arc_oracle(
    *, x: float, y: float, theta: float, v: float, omega: float, dt: float
) -> tuple[float, float]:
    """x, y after the step from Δx = v/ω (sin(θ+ωdt) − sin θ), Δy = −v/ω (cos(θ+ωdt) − cos θ)."""
    with localcontext() as ctx:
        ctx.prec = 50
        th, w, vv, t = Decimal(theta), Decimal(omega), Decimal(v), Decimal(dt)
        s0, c0 = _dec_sin_cos(th)
        s1, c1 = _dec_sin_cos(th + w * t)
        return (
            float(Decimal(x) + vv / w * (s1 - s0)),
            float(Decimal(y) - vv / w * (c1 - c0)),
        )


# --- special cases -------------------------------------------------------------------------


def test_straight_line_when_omega_is_zero() -> None:
    pose = np.array([[1.0, -2.0, 0.3], [0.0, 0.0, -2.5], [5.0, 5.0, math.pi]])
    v = np.array([0.22, -0.1, 1.0])
    dt = 0.7
    out = integrate_unicycle(pose, v, np.zeros(3), dt)
    expected_x = pose[:, 0] + v * dt * np.cos(pose[:, 2])
    expected_y = pose[:, 1] + v * dt * np.sin(pose[:, 2])
    # Same formula up to the order of two roundings: a few ulps of the coordinates (≤ 5 m).
    np.testing.assert_allclose(out[:, 0], expected_x, rtol=0, atol=1e-14)
    np.testing.assert_allclose(out[:, 1], expected_y, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(out[:, 2], wrap_angle(pose[:, 2]))


def test_pure_rotation_when_v_is_zero() -> None:
    pose = np.array([[1.0, 2.0, 0.0], [-3.0, 0.5, 3.0], [0.0, 0.0, -3.0]])
    omega = np.array([2.84, 1.0, -2.84])
    dt = 1.5
    out = integrate_unicycle(pose, np.zeros(3), omega, dt)
    np.testing.assert_array_equal(out[:, :2], pose[:, :2])  # 0 · anything = 0: exact
    np.testing.assert_allclose(out[:, 2], wrap_angle(pose[:, 2] + omega * dt), rtol=0, atol=1e-15)
    assert np.all(out[:, 2] > -math.pi) and np.all(out[:, 2] <= math.pi)


# --- against a fine Euler reference --------------------------------------------------------


@pytest.mark.parametrize(
    ("theta0", "v", "omega", "dt"),
    [
        (0.0, 0.22, 2.84, 0.02),  # TurtleBot3 limits, one control tick
        (0.4, 0.22, 2.84, 1.0),  # most of a revolution in one step
        (-2.0, -0.15, 1.3, 2.0),  # reversing while turning
        (3.0, 1.0, -7.0, 3.0),  # several revolutions, clockwise
        (1.0, 0.5, 1e-6, 1.0),  # nearly straight (series branch)
    ],
)
def test_matches_fine_euler(theta0: float, v: float, omega: float, dt: float) -> None:
    substeps = 100_000
    pose = np.array([0.3, -0.7, theta0])
    exact = integrate_unicycle(pose[None, :], np.array([v]), np.array([omega]), dt)[0]
    euler = euler_reference(pose, v, omega, dt, substeps=substeps)
    # Euler's position is a left Riemann sum of ∫ v cos θ(s) ds. Its error is ≤ (h/2)·dt·max|f'|
    # with f' = v ω sin θ, i.e. ≤ h·dt·|v ω| / 2; we allow twice that (the O(h²) remainder is
    # far smaller), plus 1e-12 m for the rounding of 10⁵ summands.
    h = dt / substeps
    tol_m = h * dt * abs(v * omega) + 1e-12
    assert abs(exact[0] - euler[0]) <= tol_m
    assert abs(exact[1] - euler[1]) <= tol_m
    assert angle_error(exact[2], euler[2]) <= 1e-12


# --- against the closed form at high precision, across the series branch -------------------


@pytest.mark.parametrize(
    "omega_dt",
    [1e-12, 1e-8, 1e-5, 1.9e-3, 2.1e-3, 0.01, 0.5, 3.0, -1e-7, -2.0e-3 * (1 - 1e-9)],
)
def test_matches_decimal_arc_formula(omega_dt: float) -> None:
    dt = 0.5
    x0, y0, theta0, v = 1.25, -0.5, 0.9, 0.8
    omega = omega_dt / dt
    out = integrate_unicycle(np.array([[x0, y0, theta0]]), np.array([v]), np.array([omega]), dt)
    ref_x, ref_y = arc_oracle(x=x0, y=y0, theta=theta0, v=v, omega=omega, dt=dt)
    # The chord form is accurate to a few ulps of the coordinates (|x|, |y| ≤ 2 m) on both
    # branches; 1e-15 m ≈ 4.5 ulp(1 m).
    assert abs(out[0, 0] - ref_x) <= 1e-15 * 2
    assert abs(out[0, 1] - ref_y) <= 1e-15 * 2


def test_continuous_across_series_branch() -> None:
    """The half-turn ω·dt/2 crosses the series threshold: no jump, no kink."""
    dt = 1.0
    threshold = _SINC_SERIES_BELOW
    half_turns = threshold * np.linspace(1 - 1e-6, 1 + 1e-6, 2001)
    omega = 2.0 * half_turns / dt
    n = omega.size
    pose = np.tile([0.0, 0.0, 0.7], (n, 1))
    out = integrate_unicycle(pose, np.full(n, 1.0), omega, dt)
    for k in (0, 1):
        # Over this tiny ω interval the true motion is linear in ω to ~1e-18 m, so the second
        # difference is rounding only: a few ulps of ~1 m. A branch mismatch would show as one
        # outlier of the size of the mismatch.
        second_diff = np.diff(out[:, k], n=2)
        assert np.max(np.abs(second_diff)) <= 8 * EPS
    # And the two evaluations straddling the threshold by one ulp agree to rounding.
    below = np.nextafter(threshold, 0.0)
    above = np.nextafter(threshold, 1.0)
    pair = integrate_unicycle(
        np.zeros((2, 3)), np.ones(2), np.array([2 * below, 2 * above]) / dt, dt
    )
    assert np.max(np.abs(pair[0] - pair[1])) <= 4 * EPS


# --- properties ----------------------------------------------------------------------------

finite_pose = st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-math.pi, math.pi)).map(
    np.array
)


@settings(max_examples=200, deadline=None)
@given(
    pose=finite_pose,
    v=st.floats(-1.0, 1.0),
    omega=st.floats(-10.0, 10.0),
    dt1=st.floats(0.0, 2.0),
    dt2=st.floats(0.0, 2.0),
)
def test_two_steps_equal_one(*, pose, v, omega, dt1, dt2) -> None:
    """Exact integration is a flow: stepping dt1 then dt2 lands where dt1 + dt2 does."""
    v_arr, w_arr = np.array([v]), np.array([omega])
    two = integrate_unicycle(integrate_unicycle(pose[None], v_arr, w_arr, dt1), v_arr, w_arr, dt2)
    one = integrate_unicycle(pose[None], v_arr, w_arr, dt1 + dt2)
    # Rounding only: coordinates ≤ ~54 m carry ulps of ~7e-15 m, a few operations each.
    np.testing.assert_allclose(two[0, :2], one[0, :2], rtol=0, atol=1e-12)
    assert angle_error(two[0, 2], one[0, 2]) <= 1e-12


@settings(max_examples=200, deadline=None)
@given(pose=finite_pose, v=st.floats(-1.0, 1.0), omega=st.floats(-10.0, 10.0), dt=st.floats(0, 5))
def test_chord_length(*, pose, v, omega, dt) -> None:
    """The robot moves along the chord of its arc: |Δp| = |v·dt·sinc(ω·dt/2)| ≤ |v|·dt."""
    out = integrate_unicycle(pose[None], np.array([v]), np.array([omega]), dt)[0]
    moved = math.hypot(out[0] - pose[0], out[1] - pose[1])
    half = 0.5 * omega * dt
    chord = abs(v * dt * (math.sin(half) / half if half != 0 else 1.0))
    assert moved == pytest.approx(chord, abs=1e-12)
    assert moved <= abs(v) * dt + 1e-12
    assert -math.pi < out[2] <= math.pi


# --- shapes and validation -----------------------------------------------------------------


@pytest.mark.parametrize("n", [0, 1, 7])
def test_vectorized_shapes_and_inputs_untouched(n: int) -> None:
    rng = np.random.default_rng(n)
    pose = rng.normal(size=(n, 3))
    v = rng.normal(size=n)
    omega = rng.normal(size=n)
    copies = (pose.copy(), v.copy(), omega.copy())
    out = integrate_unicycle(pose, v, omega, 0.1)
    assert out.shape == (n, 3)
    assert out.dtype == np.float64
    for before, after in zip(copies, (pose, v, omega), strict=True):
        np.testing.assert_array_equal(before, after)
    # Row i depends only on robot i.
    for i in range(n):
        single = integrate_unicycle(pose[i : i + 1], v[i : i + 1], omega[i : i + 1], 0.1)
        np.testing.assert_array_equal(single[0], out[i])


@pytest.mark.parametrize(
    ("pose", "v", "omega", "dt", "field"),
    [
        (np.zeros((2, 2)), np.zeros(2), np.zeros(2), 0.1, "pose"),
        (np.zeros(3), np.zeros(1), np.zeros(1), 0.1, "pose"),
        (np.zeros((2, 3)), np.zeros(3), np.zeros(2), 0.1, "v_mps"),
        (np.zeros((2, 3)), np.zeros(2), np.zeros((2, 1)), 0.1, "omega_radps"),
        (np.zeros((2, 3)), np.zeros(2), np.zeros(2), -0.1, "dt_s"),
        (np.zeros((2, 3)), np.zeros(2), np.zeros(2), math.nan, "dt_s"),
        (np.full((2, 3), math.nan), np.zeros(2), np.zeros(2), 0.1, "pose"),
        (np.zeros((2, 3)), np.array([0.0, math.inf]), np.zeros(2), 0.1, "v_mps"),
        (np.zeros((2, 3)), np.zeros(2), np.array([math.nan, 0.0]), 0.1, "omega_radps"),
    ],
)
def test_rejects_bad_input_naming_the_argument(pose, v, omega, dt, field) -> None:
    with pytest.raises(ValueError, match=field):
        integrate_unicycle(pose, v, omega, dt)


# --- wrap_angle ----------------------------------------------------------------------------


def test_wrap_angle_boundaries_and_types() -> None:
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi  # the interval is (−π, π]
    assert wrap_angle(3 * math.pi) == pytest.approx(math.pi, abs=1e-15)
    assert wrap_angle(-1e-300) == -1e-300  # in range: returned bit for bit
    assert isinstance(wrap_angle(7.0), float)
    out = wrap_angle(np.array([0.0, 2 * math.pi, -2 * math.pi, 7.0]))
    assert isinstance(out, np.ndarray) and out.shape == (4,)
    np.testing.assert_allclose(out, [0.0, 0.0, 0.0, 7.0 - 2 * math.pi], atol=1e-15)


@settings(max_examples=500)
@given(a=st.floats(-1e4, 1e4))
def test_wrap_angle_is_in_range_and_same_direction(a: float) -> None:
    w = wrap_angle(a)
    assert -math.pi < w <= math.pi
    # Same direction: w − a is a multiple of 2π up to the rounding of a (ulp(1e4) ≈ 1.8e-12).
    turns = (w - a) / (2 * math.pi)
    assert abs(turns - round(turns)) <= 1e-12


# --- the scalar paths (an agent's own prediction) ------------------------------------------


@settings(max_examples=500)
@given(
    pose=st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-10, 10)),
    v=st.floats(-1, 1),
    # ω near 0 exercises the sinc series: |ω·dt/2| below the switch-over at dt = 0.02 s
    omega=st.one_of(st.floats(-5, 5), st.floats(-0.05, 0.05)),
    dt=st.floats(0.0, 0.5),
)
def test_integrate_pose_is_integrate_unicycle_for_one_robot(
    pose: tuple[float, float, float], v: float, omega: float, dt: float
) -> None:
    ref = integrate_unicycle(np.array([pose]), np.array([v]), np.array([omega]), dt)[0]
    got = integrate_pose(pose, v, omega, dt)
    # The same closed form; only libm vs numpy sin/cos rounding differ (a few ulp of ~50 m).
    assert abs(got[0] - ref[0]) <= 1e-13 and abs(got[1] - ref[1]) <= 1e-13
    assert float(angle_error(got[2], ref[2])) <= 1e-14
    assert -math.pi < got[2] <= math.pi


@settings(max_examples=500)
@given(a=st.floats(-1e4, 1e4))
def test_scalar_wrap_angle_is_the_array_one(a: float) -> None:
    scalar = wrap_angle(a)
    array = float(wrap_angle(np.array([a]))[0])
    assert isinstance(scalar, float)
    # Both in (−π, π] and the same direction; they may differ by rounding (~ulp of a).
    assert float(angle_error(scalar, array)) <= 4e-12


# --- frames, scans and pair distances -------------------------------------------------------


@dataclass(frozen=True)
class Beams:
    """A scan header (swarm.geometry.BeamGeometry) without the rest of a Scan."""

    angle_min_rad: float = 0.0
    angle_increment_rad: float = math.pi / 2
    range_min_m: float = 0.12
    range_max_m: float = 3.5


def test_world_from_body_hand_computed() -> None:
    t = world_from_body((1.0, 2.0, math.pi / 2))  # facing north at (1, 2)
    np.testing.assert_allclose(t, [[0.0, -1.0, 1.0], [1.0, 0.0, 2.0], [0.0, 0.0, 1.0]], atol=1e-15)
    c, s = math.cos(0.3), math.sin(0.3)
    t = world_from_body(np.array([-1.0, 0.5, 0.3, 99.0]))  # extra entries are not read
    np.testing.assert_allclose(t, [[c, -s, -1.0], [s, c, 0.5], [0.0, 0.0, 1.0]], atol=0)


def test_body_to_world() -> None:
    pose = np.array([1.0, 2.0, math.pi / 2])  # world_from_body: facing north at (1, 2)
    world = body_to_world(np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]), pose)
    # Forward is north, left is west.
    np.testing.assert_allclose(world, [[1.0, 3.0], [0.0, 2.0], [1.0, 2.0]], atol=1e-15)
    assert body_to_world(np.zeros((0, 2)), pose).shape == (0, 2)
    with pytest.raises(ValueError, match="points_body"):
        body_to_world(np.zeros(2), pose)
    with pytest.raises(ValueError, match="pose"):
        body_to_world(np.zeros((1, 2)), np.zeros(2))
    c, s = math.cos(0.3), math.sin(0.3)  # a point 2 m ahead and 1 m left of (1, 2, 0.3)
    np.testing.assert_allclose(
        body_to_world(np.array([[2.0, 1.0]]), (1.0, 2.0, 0.3)),
        [[1.0 + 2 * c - s, 2.0 + 2 * s + c]],
        atol=1e-15,
    )


@pytest.mark.parametrize(
    ("range_m", "range_min_m", "expected"),
    [
        (1.0, 0.12, True),
        (0.12, 0.12, True),  # both ends of the band are returns
        (3.5, 0.12, True),
        (0.05, 0.12, False),
        (3.6, 0.12, False),
        (math.nan, 0.12, False),
        (math.inf, 0.12, False),
        (-math.inf, 0.12, False),
        (-1.0, 0.0, False),
        (0.0, 0.0, False),  # a LIDAR's "nothing", even with a band from 0
        (1e-300, 0.0, True),
    ],
)
def test_is_return_one_rule(range_m: float, range_min_m: float, expected: bool) -> None:
    assert bool(is_return(range_m, range_min_m, 3.5)) is expected
    assert is_return(np.array([range_m]), range_min_m, 3.5).tolist() == [expected]


def test_scan_points_body_hand_computed() -> None:
    # Beams at 0, 90, 180, 270 degrees: ahead, none, behind, below range_min; then past max.
    points = scan_points_body(np.array([1.0, np.inf, 2.0, 0.05]), Beams())
    np.testing.assert_allclose(points, [[1.0, 0.0], [-2.0, 0.0]], atol=1e-15)
    beams = Beams(angle_min_rad=-math.pi / 2, range_min_m=0.0)
    ranges = np.array([0.5, 0.0, 4.0, np.nan, 3.0], dtype=np.float32)  # the wire's dtype
    np.testing.assert_allclose(
        scan_points_body(ranges, beams), [[0.0, -0.5], [0.0, -3.0]], atol=1e-7
    )
    assert scan_points_body(np.full(4, np.inf), Beams()).shape == (0, 2)
    assert scan_points_body(np.zeros(0), Beams()).shape == (0, 2)
    with pytest.raises(ValueError, match="ranges"):
        scan_points_body(np.ones((2, 2)), Beams())


def test_scan_points_world_hand_computed() -> None:
    points = scan_points_world(
        np.array([1.0, np.inf, 2.0, 0.05]), Beams(), pose=(1.0, 2.0, math.pi / 2)
    )
    np.testing.assert_allclose(points, [[1.0, 3.0], [1.0, 0.0]], atol=1e-15)


def brute_min_pair(points: np.ndarray) -> float:
    """The smallest math.dist over all pairs of finite points (inf for none)."""
    finite = [p for p in points.tolist() if all(math.isfinite(v) for v in p)]
    return min((math.dist(a, b) for a, b in itertools.combinations(finite, 2)), default=math.inf)


_coords = st.floats(min_value=-100.0, max_value=100.0) | st.just(math.nan)


@settings(max_examples=100, deadline=None)
@given(
    p=st.lists(st.tuples(_coords, _coords), min_size=0, max_size=9).map(
        lambda rows: np.array(rows, dtype=np.float64).reshape(-1, 2)
    )
)
def test_min_pair_distance_against_brute_force(p: np.ndarray) -> None:
    expected = brute_min_pair(p)
    got = min_pair_distance_m(p)
    assert got == pytest.approx(expected, rel=1e-12, abs=1e-12) or got == expected == math.inf
    d = pair_distances_m(p)
    assert d.shape == (len(p), len(p))
    np.testing.assert_array_equal(d, d.T)


@settings(max_examples=50, deadline=None)
@given(
    t=st.integers(min_value=1, max_value=4),
    n=st.integers(min_value=0, max_value=6),
    seed=st.integers(min_value=0, max_value=2**32 - 1),
)
def test_pairwise_min_distance_against_brute_force(t: int, n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    p = rng.uniform(-5.0, 5.0, size=(t, n, 2))
    p[rng.random((t, n)) < 0.2] = np.nan  # a few robots without a position
    per_tick, per_pair = pairwise_min_distance_m(p)
    np.testing.assert_allclose(per_tick, [brute_min_pair(p[k]) for k in range(t)], rtol=1e-12)
    pairs = list(itertools.combinations(range(n), 2))
    expected = [
        min(
            (math.dist(p[k, i], p[k, j]) for k in range(t) if np.isfinite(p[k, [i, j]]).all()),
            default=math.inf,
        )
        for i, j in pairs
    ]
    np.testing.assert_allclose(per_pair, expected, rtol=1e-12)
    for k in range(t):  # the snapshot function agrees bit for bit with the time series
        assert min_pair_distance_m(p[k]) == per_tick[k]

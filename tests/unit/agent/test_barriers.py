"""Control barrier functions: derivatives against finite differences, the QP rows against the
second-order condition they encode, the reciprocal split, the walls, and the gain conditions
against a closed-loop integration of the boundary ODE ḧ + k₁ḣ + k₂h = 0.

Finite-difference tolerances (central difference, step ε):

* Along straight-line motion of both discs d(t) = d + ḋ t, so h(t) = ‖d(t)‖² − D² is a
  quadratic in t and its central difference is *exact*; only rounding is left,
  ≈ ε_mach·|h|/ε.
* Along constant-acceleration motion d(t) = d + ḋ t + Δa t²/2 (Δa = z − a_o), ḣ(t) is a cubic
  with ḣ''' = 6‖Δa‖², so the central difference of ḣ is off by exactly ε²/6 · 6‖Δa‖² =
  ε²‖Δa‖² — the O(ε²) truncation term — plus rounding.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from agent.control.barriers import (
    RECIPROCAL_SHARE,
    RECOVERY_FRACTION,
    Disc,
    Row,
    contact_guard,
    gain_roots,
    initial_condition_ok,
    pair_barrier,
    pair_barrier_hddot,
    pair_row,
    recovery_bound,
    responsibility_share,
    wall_rows,
)

MACH = np.finfo(float).eps
EPS = 1e-3

pos = st.floats(min_value=-5.0, max_value=5.0)
vel = st.floats(min_value=-1.0, max_value=1.0)
acc = st.floats(min_value=-2.0, max_value=2.0)
vec_p = st.tuples(pos, pos).map(np.array)
vec_v = st.tuples(vel, vel).map(np.array)
vec_a = st.tuples(acc, acc).map(np.array)
dist = st.floats(min_value=0.05, max_value=1.0)
gains = st.sampled_from([(2.0, 0.75), (1.0, 0.25), (3.0, 1.0), (5.0, 4.0)])


def _condition(
    *,
    p: np.ndarray,
    v: np.ndarray,
    z: np.ndarray,
    o: tuple[np.ndarray, ...],
    D: float,
    k: tuple,
    floor: bool = False,
) -> tuple[float, float]:
    """(ḧ + k₁ḣ + k₂h, magnitude of its terms) for the ego at p, v, p̈ = z and a disc
    o = (p_o, v_o, a_o): the lab's condition. With ``floor``, h is replaced by max(h, 0): the
    weakest demand barriers.py accepts outside the safe set (ḧ + k₁ḣ ≥ 0, "stop deepening")."""
    p_o, v_o, a_o = o
    h, hd = pair_barrier(p=p, v=v, p_o=p_o, v_o=v_o, distance_m=D)
    hdd = pair_barrier_hddot(p=p, v=v, z=z, p_o=p_o, v_o=v_o, a_o=a_o)
    k1, k2 = k
    h_used = max(h, 0.0) if floor else h
    return hdd + k1 * hd + k2 * h_used, abs(hdd) + abs(k1 * hd) + abs(k2 * h) + 1.0


# --- derivatives ------------------------------------------------------------------------------


@settings(max_examples=300)
@given(p=vec_p, v=vec_v, p_o=vec_p, v_o=vec_v, D=dist)
def test_hdot_is_the_derivative_of_h_along_straight_lines(
    *, p: np.ndarray, v: np.ndarray, p_o: np.ndarray, v_o: np.ndarray, D: float
) -> None:
    def h_at(t: float) -> float:
        return pair_barrier(p=p + v * t, v=v, p_o=p_o + v_o * t, v_o=v_o, distance_m=D)[0]

    h0, hdot = pair_barrier(p=p, v=v, p_o=p_o, v_o=v_o, distance_m=D)
    assert h0 == pytest.approx(float(np.sum((p - p_o) ** 2)) - D * D, abs=1e-12)
    fd = (h_at(EPS) - h_at(-EPS)) / (2 * EPS)
    tol = 8 * MACH * (abs(h0) + 4 * EPS + 1.0) / EPS  # exact for a quadratic: rounding only
    assert fd == pytest.approx(hdot, abs=tol)


@settings(max_examples=300)
@given(p=vec_p, v=vec_v, z=vec_a, p_o=vec_p, v_o=vec_v, a_o=vec_a)
def test_hddot_is_the_derivative_of_hdot_under_constant_acceleration(
    *,
    p: np.ndarray,
    v: np.ndarray,
    z: np.ndarray,
    p_o: np.ndarray,
    v_o: np.ndarray,
    a_o: np.ndarray,
) -> None:
    def hdot_at(t: float) -> float:
        return pair_barrier(
            p=p + v * t + 0.5 * z * t * t,
            v=v + z * t,
            p_o=p_o + v_o * t + 0.5 * a_o * t * t,
            v_o=v_o + a_o * t,
            distance_m=0.35,
        )[1]

    hdd = pair_barrier_hddot(p=p, v=v, z=z, p_o=p_o, v_o=v_o, a_o=a_o)
    fd = (hdot_at(EPS) - hdot_at(-EPS)) / (2 * EPS)
    truncation = EPS**2 * float(np.sum((z - a_o) ** 2))  # exactly ε²‖Δa‖² (ḣ is a cubic)
    rounding = 8 * MACH * (abs(hdot_at(0.0)) + 50.0) / EPS
    assert abs(fd - hdd) <= truncation * (1 + 1e-6) + rounding


# --- rows ---------------------------------------------------------------------------------------


def _on_boundary(a: np.ndarray, b: float, z0: np.ndarray) -> np.ndarray:
    """z0 projected onto the line a·z = b."""
    return z0 + (b - a @ z0) / (a @ a) * a


@settings(max_examples=300)
@given(p=vec_p, v=vec_v, p_o=vec_p, v_o=vec_v, a_o=vec_a, z0=vec_a, D=dist, k=gains)
def test_pair_row_full_share_is_the_second_order_condition(
    *,
    p: np.ndarray,
    v: np.ndarray,
    p_o: np.ndarray,
    v_o: np.ndarray,
    a_o: np.ndarray,
    z0: np.ndarray,
    D: float,
    k: tuple[float, float],
) -> None:
    disc = Disc(*p_o, *v_o, *a_o, D, 1.0)
    row = pair_row(tuple(p), tuple(v), disc, *k)
    a = np.array([row.ax, row.ay])
    assert row.h == pytest.approx(float(np.sum((p - p_o) ** 2)) - D * D, abs=1e-12)
    assume(a @ a >= 1e-6)  # coincident centres: the row has no direction
    o = (p_o, v_o, a_o)
    z = _on_boundary(a, row.b, z0)
    value, scale = _condition(p=p, v=v, z=z, o=o, D=D, k=k)
    assert abs(value) <= 1e-12 * scale
    # b_floor is the same row with h replaced by max(h, 0) (= b inside the safe set).
    z = _on_boundary(a, row.b_floor, z0)
    value, scale = _condition(p=p, v=v, z=z, o=o, D=D, k=k, floor=True)
    assert abs(value) <= 1e-12 * scale
    if row.h >= 0:
        assert row.b_floor == row.b
    z = _on_boundary(a, row.b, z0)
    # Off the boundary the row and the condition agree in sign (both are affine in z, with the
    # same gradient 2d).
    for step in (0.1, -0.1):
        value, scale = _condition(p=p, v=v, z=z + step * a, o=o, D=D, k=k)
        assert value == pytest.approx(step * (a @ a), abs=1e-12 * scale)


@settings(max_examples=300)
@given(p_i=vec_p, v_i=vec_v, p_j=vec_p, v_j=vec_v, zi0=vec_a, zj0=vec_a, D=dist, k=gains)
def test_reciprocal_halves_add_up_to_the_full_condition(
    *,
    p_i: np.ndarray,
    v_i: np.ndarray,
    p_j: np.ndarray,
    v_j: np.ndarray,
    zi0: np.ndarray,
    zj0: np.ndarray,
    D: float,
    k: tuple[float, float],
) -> None:
    """Robots i and j each on the boundary of their half row → the pair condition, with the
    other robot's true acceleration, holds with equality. The advertised a_o must not enter."""
    junk = (123.0, -45.0)  # a stale/unknown acceleration in the Peer message
    ri = pair_row(tuple(p_i), tuple(v_i), Disc(*p_j, *v_j, *junk, D, 0.5), *k)
    rj = pair_row(tuple(p_j), tuple(v_j), Disc(*p_i, *v_i, *junk, D, 0.5), *k)
    row_i, row_j, bi, bj = np.array([ri.ax, ri.ay]), np.array([rj.ax, rj.ay]), ri.b, rj.b
    assume(row_i @ row_i >= 1e-6)
    np.testing.assert_allclose(row_j, -row_i, rtol=0, atol=1e-12)  # mirror image
    assert bi == pytest.approx(bj, abs=1e-12)
    z_i = _on_boundary(row_i, bi, zi0)
    z_j = _on_boundary(row_j, bj, zj0)
    value, scale = _condition(p=p_i, v=v_i, z=z_i, o=(p_j, v_j, z_j), D=D, k=k)
    assert abs(value) <= 1e-12 * scale
    # Each robot inside its half → the full condition holds strictly.
    value, _ = _condition(
        p=p_i, v=v_i, z=z_i + 0.1 * row_i, o=(p_j, v_j, z_j + 0.1 * row_j), D=D, k=k
    )
    assert value > 0
    assert RECIPROCAL_SHARE == 0.5
    # The same split holds for the floors.
    z_i = _on_boundary(row_i, ri.b_floor, zi0)
    z_j = _on_boundary(row_j, rj.b_floor, zj0)
    value, scale = _condition(p=p_i, v=v_i, z=z_i, o=(p_j, v_j, z_j), D=D, k=k, floor=True)
    assert abs(value) <= 1e-12 * scale


@settings(max_examples=300)
@given(p_i=vec_p, v_i=vec_v, p_j=vec_p, v_j=vec_v, z_i=vec_a, zj0=vec_a, D=dist, k=gains)
def test_zero_share_is_covered_by_a_full_share_partner(
    *,
    p_i: np.ndarray,
    v_i: np.ndarray,
    p_j: np.ndarray,
    v_j: np.ndarray,
    z_i: np.ndarray,
    zj0: np.ndarray,
    D: float,
    k: tuple[float, float],
) -> None:
    """A slow robot i (share 0) and a moving robot j (share 1, using i's reported acceleration):
    j on its boundary gives the pair condition with equality whatever i does; i's own row only
    forbids accelerating towards j, 2dᵀz ≥ −½k₂·max(h, 0)."""
    r0 = pair_row(tuple(p_i), tuple(v_i), Disc(*p_j, *v_j, 0.0, 0.0, D, 0.0), *k)
    d = p_i - p_j
    assume(d @ d >= 1e-6)
    np.testing.assert_allclose((r0.ax, r0.ay), 2 * d, rtol=0, atol=1e-12)
    assert r0.b == pytest.approx(-0.5 * k[1] * max(r0.h, 0.0), abs=1e-12)
    assert r0.b_floor == r0.b
    rj = pair_row(tuple(p_j), tuple(v_j), Disc(*p_i, *v_i, *z_i, D, 1.0), *k)
    z_j = _on_boundary(np.array([rj.ax, rj.ay]), rj.b, zj0)
    value, scale = _condition(p=p_i, v=v_i, z=z_i, o=(p_j, v_j, z_j), D=D, k=k)
    assert abs(value) <= 1e-12 * scale


@pytest.mark.parametrize(
    ("ego_slow", "other_slow", "share"),
    [(False, False, 0.5), (False, True, 1.0), (True, False, 0.0), (True, True, 0.5)],
)
def test_responsibility_shares_of_a_pair_add_up_to_one_or_more(
    ego_slow: bool, other_slow: bool, share: float
) -> None:
    assert responsibility_share(ego_slow=ego_slow, other_slow=other_slow) == share
    mirror = responsibility_share(ego_slow=other_slow, other_slow=ego_slow)
    assert share + mirror >= 1.0


ARENA_MIN, ARENA_MAX = (-3.0, -2.0), (4.0, 2.5)
CLEARANCE = 0.2


@settings(max_examples=300)
@given(
    p=st.tuples(st.floats(-2.5, 3.5), st.floats(-1.5, 2.0)).map(np.array),
    v=vec_v,
    z0=vec_a,
    k=gains,
)
def test_wall_rows_are_the_second_order_condition(
    p: np.ndarray, v: np.ndarray, z0: np.ndarray, k: tuple[float, float]
) -> None:
    rows = wall_rows(
        tuple(p),
        tuple(v),
        arena_min_m=ARENA_MIN,
        arena_max_m=ARENA_MAX,
        clearance_m=CLEARANCE,
        k1_per_s=k[0],
        k2_per_s2=k[1],
    )
    # Independent oracle: h = distance to each wall − clearance, in the order
    # x_min, x_max, y_min, y_max; ḣ and ḧ are its first two derivatives along p̈ = z.
    walls = [
        (lambda q: q[0] - ARENA_MIN[0] - CLEARANCE),
        (lambda q: ARENA_MAX[0] - q[0] - CLEARANCE),
        (lambda q: q[1] - ARENA_MIN[1] - CLEARANCE),
        (lambda q: ARENA_MAX[1] - q[1] - CLEARANCE),
    ]
    assert len(rows) == 4
    for row, wall in zip(rows, walls, strict=True):
        a, b, h = np.array([row.ax, row.ay]), row.b, row.h
        assert row.b_floor == pytest.approx(b + k[1] * (h - max(h, 0.0)), abs=1e-12)
        z = _on_boundary(a, b, z0)
        assert h == pytest.approx(wall(p), abs=1e-12)
        # h(t) along p(t) = p + v t + z t²/2 is a quadratic: second differences are exact.
        eps = 0.1
        hs = [wall(p + v * t + 0.5 * z * t * t) for t in (-eps, 0.0, eps)]
        hdot = (hs[2] - hs[0]) / (2 * eps)
        hddot = (hs[2] - 2 * hs[1] + hs[0]) / eps**2
        value = hddot + k[0] * hdot + k[1] * h
        assert abs(value) <= 1e-11  # rounding of a second difference: ≈ 4 ε_mach·|h|/ε²
        # The row's own reading of the same quantities, to 1e-12.
        assert (a @ z - b) == pytest.approx(0.0, abs=1e-12)
        assert a @ z + k[0] * (a @ v) + k[1] * h == pytest.approx(0.0, abs=1e-12)


@settings(max_examples=300)
@given(
    b=st.floats(-5.0, 5.0),
    extra=st.floats(0.0, 5.0),
    h=st.floats(-0.1, 0.1),
    achievable=st.floats(-5.0, 5.0),
)
def test_recovery_bound(b: float, extra: float, h: float, achievable: float) -> None:
    """Inside the safe set: the exact condition. Outside: the recovery demand capped at
    RECOVERY_FRACTION of what the actuators allow, never below the stop-deepening floor."""
    row = Row(1.0, 0.0, b, h, b - extra if h < 0 else b)  # outside, b_floor ≤ b
    got = recovery_bound(row, achievable)
    if h >= 0:
        assert got == b
        return
    assert row.b_floor <= got <= max(row.b_floor, b)
    assert got == max(row.b_floor, min(b, RECOVERY_FRACTION * achievable))
    if RECOVERY_FRACTION * achievable >= b:
        assert got == b  # the full recovery is within reach: demand it


# --- gains ------------------------------------------------------------------------------------


@pytest.mark.parametrize(("k1", "k2"), [(2.0, 0.75), (2.0, 1.0), (5.0, 4.0), (0.3, 0.01)])
def test_gain_roots_are_the_negated_polynomial_roots(k1: float, k2: float) -> None:
    lam_min, lam_max = gain_roots(k1, k2)
    roots = np.sort(-np.roots([1.0, k1, k2]).real)
    tol = 1e-7 * k1 if k1 * k1 == 4 * k2 else 1e-12 * k1  # a double root is ill-conditioned
    assert lam_min == pytest.approx(roots[0], abs=tol)
    assert lam_max == pytest.approx(roots[1], abs=tol)
    assert 0 < lam_min <= lam_max


@pytest.mark.parametrize(
    ("k1", "k2", "match"),
    [
        (1.0, 1.0, "complex"),
        (2.0, 1.0000001, "complex"),
        (0.0, 1.0, "k1"),
        (2.0, 0.0, "k2"),
        (-2.0, 0.75, "k1"),
    ],
)
def test_gain_roots_rejects_bad_gains(k1: float, k2: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        gain_roots(k1, k2)
    with pytest.raises(ValueError):
        initial_condition_ok(1.0, 0.0, k1_per_s=k1, k2_per_s2=k2)


def _rk4(*, h0: float, hd0: float, k1: float, k2: float, t_end: float, dt: float) -> np.ndarray:
    """h(t) on a grid for the boundary ODE ḧ = −k₁ḣ − k₂h (classic RK4)."""
    n = round(t_end / dt)
    out = np.empty(n + 1)
    h, hd = h0, hd0
    out[0] = h
    for i in range(n):

        def f(x: float, xd: float) -> tuple[float, float]:
            return xd, -k1 * xd - k2 * x

        a1, b1 = f(h, hd)
        a2, b2 = f(h + 0.5 * dt * a1, hd + 0.5 * dt * b1)
        a3, b3 = f(h + 0.5 * dt * a2, hd + 0.5 * dt * b2)
        a4, b4 = f(h + dt * a3, hd + dt * b3)
        h += dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        hd += dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
        out[i + 1] = h
    return out


@pytest.mark.parametrize(("k1", "k2"), [(2.0, 0.75), (2.0, 1.0), (3.0, 0.5)])
@pytest.mark.parametrize("h0", [0.1, 2.0])
def test_initial_condition_decides_closed_loop_safety(k1: float, k2: float, h0: float) -> None:
    """On the boundary of the condition, h = A e^{−λ_min t} + B e^{−λ_max t} with
    A = (ḣ(0) + λ_max h(0)) / (λ_max − λ_min): ḣ(0) just above −λ_max h(0) keeps h > 0 for all
    t, just below makes the slow mode negative and h crosses zero. With δ = 0.1·h(0) the
    crossing happens at t* = ln(B/|A|)/(λ_max − λ_min) ≤ ≈ 11 s (or h(0)/|δ| = 10 s for a
    double root), well inside the 40 s integrated. RK4 at dt = 10 ms is accurate to ≈ 1e-10·h(0),
    far below the margins min h > 0 / min h < 0 asserted."""
    lam_min, lam_max = gain_roots(k1, k2)
    delta = 0.1 * h0
    dt = 0.01
    for sign in (1.0, -1.0):
        hd0 = -lam_max * h0 + sign * delta
        hs = _rk4(h0=h0, hd0=hd0, k1=k1, k2=k2, t_end=40.0, dt=dt)
        ok = initial_condition_ok(h0, hd0, k1_per_s=k1, k2_per_s2=k2)
        if sign > 0:
            assert ok
            assert hs.min() > 0.0
            continue
        assert not ok
        assert hs.min() < 0.0
        # ... and it crosses zero when the closed form says so.
        if lam_max > lam_min:
            A = -delta / (lam_max - lam_min)
            t_cross = math.log((h0 - A) / -A) / (lam_max - lam_min)
        else:
            t_cross = h0 / delta
        first_negative = int(np.argmax(hs < 0.0)) * dt
        assert abs(first_negative - t_cross) <= 2 * dt
    # Exactly on the edge: h = h(0) e^{−λ_max t} > 0.
    assert initial_condition_ok(h0, -lam_max * h0, k1_per_s=k1, k2_per_s2=k2)


def test_initial_condition_rejects_unsafe_starts() -> None:
    assert initial_condition_ok(0.5, 0.0, k1_per_s=2.0, k2_per_s2=0.75)  # at rest, apart
    assert initial_condition_ok(0.0, 0.0, k1_per_s=2.0, k2_per_s2=0.75)
    assert not initial_condition_ok(-0.01, 10.0, k1_per_s=2.0, k2_per_s2=0.75)  # overlapping


def test_complex_roots_let_h_go_negative() -> None:
    """k₁² < 4k₂: the boundary solution from rest (ḣ(0) = 0) oscillates through zero, which is
    why gain_roots refuses these gains."""
    for k1, k2 in ((1.0, 1.0), (2.0, 1.5), (0.5, 4.0)):
        assert k1 * k1 < 4 * k2
        with pytest.raises(ValueError):
            gain_roots(k1, k2)
        hs = _rk4(h0=1.0, hd0=0.0, k1=k1, k2=k2, t_end=20.0, dt=0.01)
        # First trough of e^{−ζω t}cos(ω_d t)-like motion is at least e^{−ζωπ/ω_d} deep.
        zeta_w, w_d = k1 / 2, math.sqrt(k2 - k1 * k1 / 4)
        assert hs.min() < -0.5 * math.exp(-zeta_w * math.pi / w_d)
    # With real roots the same start stays positive.
    assert _rk4(h0=1.0, hd0=0.0, k1=2.0, k2=0.75, t_end=20.0, dt=0.01).min() > 0.0


# --- the contact guard ---------------------------------------------------------------------


def _row_from(p: tuple[float, float], disc_xy: tuple[float, float], h: float) -> Row:
    """A row as pair_row builds it: a = 2 (p − disc), with the barrier value ``h``."""
    return Row(2 * (p[0] - disc_xy[0]), 2 * (p[1] - disc_xy[1]), 0.0, h, 0.0)


DV = 0.02  # accel_max · dt at 1 m/s² and 50 Hz


@pytest.mark.parametrize(
    ("disc", "h", "v_cmd", "v", "expected"),
    [
        ((0.3, 0.0), -0.01, 0.15, 0.12, 0.10),  # ahead, inside: forward braked by dv
        ((0.3, 0.0), -0.01, 0.15, 0.01, 0.0),  # ... and not below rest
        ((0.3, 0.0), -0.01, -0.05, 0.12, -0.05),  # backing away stays free
        ((0.3, 0.0), 0.01, 0.15, 0.12, 0.15),  # ahead but outside the margin: untouched
        ((-0.3, 0.0), -0.01, -0.15, -0.12, -0.10),  # behind, inside: reversing braked
        ((-0.3, 0.0), -0.01, 0.15, 0.12, 0.15),  # ... driving away from it stays free
        ((0.0, 0.3), -0.01, 0.15, 0.12, 0.15),  # beside: forward motion is tangential
    ],
)
def test_contact_guard(
    disc: tuple[float, float], h: float, v_cmd: float, v: float, expected: float
) -> None:
    row = _row_from((0.0, 0.0), disc, h)
    got = contact_guard(v_cmd, heading=(1.0, 0.0), v_mps=v, rows=[row], dv=DV)
    assert got == pytest.approx(expected, abs=1e-15)


def test_contact_guard_between_two_intruded_discs_brings_the_robot_to_rest() -> None:
    rows = [_row_from((0.0, 0.0), (0.3, 0.05), -0.01), _row_from((0.0, 0.0), (-0.3, 0.0), -0.01)]
    v = 0.1
    for _ in range(10):  # ten ticks: 0.1 → 0 by 0.02 a tick, then at rest
        v = contact_guard(0.2, heading=(1.0, 0.0), v_mps=v, rows=rows, dv=DV)
    assert v == 0.0
    assert contact_guard(-0.2, heading=(1.0, 0.0), v_mps=0.0, rows=rows, dv=DV) == 0.0


@settings(max_examples=300)
@given(
    theta=st.floats(-math.pi, math.pi),
    v=st.floats(-0.22, 0.22),
    v_cmd=st.floats(-0.22, 0.22),
    disc=st.tuples(st.floats(-0.4, 0.4), st.floats(-0.4, 0.4)),
)
def test_contact_guard_never_lets_the_own_motion_close_an_intruded_pair(
    theta: float, v: float, v_cmd: float, disc: tuple[float, float]
) -> None:
    """The distance rate due to the ego's motion, v · heading · (p − disc)/|p − disc|, is ≥ 0
    after the guard — or the robot is braking towards rest by at least the full dv."""
    assume(math.hypot(*disc) > 1e-3)
    heading = (math.cos(theta), math.sin(theta))
    row = _row_from((0.0, 0.0), disc, -0.01)
    got = contact_guard(v_cmd, heading=heading, v_mps=v, rows=[row], dv=DV)
    rate = got * (heading[0] * row.ax + heading[1] * row.ay)
    assert rate >= 0.0 or abs(got) <= max(abs(v) - DV, 0.0) + 1e-15
    assert abs(got) <= max(abs(v_cmd), abs(v))  # never speeds up

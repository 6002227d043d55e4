"""Reference trajectories: derivatives against finite differences, bounds, rest at both ends,
the lab's sinusoid, the triangle case, the zero-length segment and the t0 offset.

Finite-difference tolerances. With step ε the central difference of a C³ function f obeys
``|(f(t+ε) − f(t−ε)) / 2ε − f'(t)| ≤ ε²/6 · max|f'''|`` plus a rounding term
``≈ ε_mach · max|f| / ε``. Inside one piece of the trapezoid s(t) is a quadratic, so the
truncation term vanishes and only rounding is left; for the sinusoid s''' and s'''' are bounded
by L(π/T)³/2 and L(π/T)⁴/2. The rounding term has two parts: the sampled values themselves
(|p| up to the coordinates, |ṗ| up to the peak speed) and the time argument, which is rounded to
ε_mach·|t| and so moves f by up to |f'|·ε_mach·|t|. Samples closer than 2ε to a knot (where s̈
jumps) are skipped for the derivative checks; continuity at the knots is checked separately with
a Lipschitz bound.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.control.trajectory import Trajectory, plan_point_to_point

EPS_S = 1e-4  # finite-difference step
MACH = np.finfo(float).eps
PROFILES = ("trapezoid", "sinusoid")

coords = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False)
v_maxes = st.floats(min_value=0.05, max_value=2.0)
a_maxes = st.floats(min_value=0.1, max_value=5.0)
fractions = st.floats(min_value=0.05, max_value=1.0)


def _plan(
    *,
    start: tuple[float, float],
    goal: tuple[float, float],
    profile: str,
    v_max: float = 0.22,
    a_max: float = 1.0,
    sf: float = 0.8,
    af: float = 0.25,
    t0: float = 0.0,
) -> Trajectory:
    return plan_point_to_point(
        start_m=start,
        goal_m=goal,
        v_max_mps=v_max,
        accel_max_mps2=a_max,
        profile=profile,
        speed_fraction=sf,
        accel_fraction=af,
        t0_s=t0,
    )


def _knots(traj: Trajectory) -> list[float]:
    """Times (sim time) at which s̈ may jump."""
    t0, T = traj.t0_s, traj.duration_s
    knots = [t0, t0 + T]
    if traj.profile == "trapezoid" and traj.accel_mps2 > 0:
        t_acc = traj.cruise_mps / traj.accel_mps2
        knots += [t0 + t_acc, t0 + T - t_acc]
    return knots


def _sample_times(traj: Trajectory, n: int = 241) -> np.ndarray:
    return np.linspace(traj.t0_s - 1.0, traj.t0_s + traj.duration_s + 1.0, n)


def _arr(traj: Trajectory, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p, v, a = traj.sample(float(t))
    return np.array(p), np.array(v), np.array(a)


def _check_derivatives(traj: Trajectory) -> None:
    L, T = traj.length_m, traj.duration_s
    scale = 1.0 + max(abs(c) for c in (*traj.start_m, *traj.goal_m))
    if T < 100 * EPS_S:
        return  # the step does not resolve the motion (a segment of a few microns)
    if traj.profile == "sinusoid":
        w = math.pi / T
        d3, d4 = 0.5 * L * w**3, 0.5 * L * w**4
    else:
        d3 = d4 = 0.0  # a quadratic (or linear) s inside each piece
    t_scale = 1.0 + abs(traj.t0_s) + T
    v_pk, a_pk = traj.cruise_mps, traj.accel_mps2
    tol_v = EPS_S**2 / 6.0 * d3 + 8.0 * MACH * (scale + v_pk * t_scale) / EPS_S
    tol_a = EPS_S**2 / 6.0 * d4 + 8.0 * MACH * (1.0 + v_pk + a_pk * t_scale) / EPS_S
    knots = _knots(traj)
    for t in _sample_times(traj):
        if min(abs(t - k) for k in knots) < 2.0 * EPS_S:
            continue
        p_plus, v_plus, _ = _arr(traj, t + EPS_S)
        p_minus, v_minus, _ = _arr(traj, t - EPS_S)
        _, v, a = _arr(traj, t)
        np.testing.assert_allclose((p_plus - p_minus) / (2 * EPS_S), v, rtol=0, atol=tol_v)
        np.testing.assert_allclose((v_plus - v_minus) / (2 * EPS_S), a, rtol=0, atol=tol_a)


def _check_continuity(traj: Trajectory) -> None:
    """|p(k+δ) − p(k−δ)| ≤ 2δ·v_peak and |ṗ(k+δ) − ṗ(k−δ)| ≤ 2δ·a_peak at every knot:
    no jump in position or velocity (the acceleration may jump)."""
    delta = 1e-7
    for k in _knots(traj):
        p_plus, v_plus, _ = _arr(traj, k + delta)
        p_minus, v_minus, _ = _arr(traj, k - delta)
        slack = 1e-12 * (1.0 + np.abs(p_plus).max())
        assert np.linalg.norm(p_plus - p_minus) <= 2 * delta * traj.cruise_mps * (1 + 1e-6) + slack
        assert np.linalg.norm(v_plus - v_minus) <= 2 * delta * traj.accel_mps2 * (1 + 1e-6) + 1e-12


def _check_bounds(traj: Trajectory, *, v_bound: float, a_bound: float, v_max: float) -> None:
    assert traj.cruise_mps <= v_bound * (1 + 1e-12)
    assert traj.accel_mps2 <= a_bound * (1 + 1e-12)
    for t in np.linspace(traj.t0_s - 0.5, traj.t0_s + traj.duration_s + 0.5, 801):
        _, v, a = _arr(traj, t)
        assert np.linalg.norm(v) <= v_bound * (1 + 1e-12)
        # Never above v_max, up to the rounding of the unit direction (|u| = 1 ± 2 ε_mach).
        assert np.linalg.norm(v) <= v_max * (1 + 4 * MACH)
        assert np.linalg.norm(a) <= a_bound * (1 + 1e-12)


def _check_rest(traj: Trajectory) -> None:
    tol = 1e-12 * (1.0 + max(abs(c) for c in (*traj.start_m, *traj.goal_m)))
    for t in (traj.t0_s - 3.0, traj.t0_s - 1e-9, traj.t0_s):
        p, v, a = _arr(traj, t)
        if traj.length_m > 0:
            np.testing.assert_allclose(p, traj.start_m, rtol=0, atol=tol)
        assert np.all(v == 0.0)
        assert np.all(a == 0.0)
    end = traj.t0_s + traj.duration_s
    # Exactly at the end, (t0 + T) − t0 may round to just below T: at rest to rounding.
    p, v, _ = _arr(traj, end)
    np.testing.assert_allclose(p, traj.goal_m, rtol=0, atol=tol)
    assert np.linalg.norm(v) <= 1e-9 * (1.0 + traj.cruise_mps)
    for t in (end + 1e-6, end + 1.0, end + 1e6):
        p, v, a = _arr(traj, t)
        np.testing.assert_allclose(p, traj.goal_m, rtol=0, atol=tol)
        assert np.all(v == 0.0)
        assert np.all(a == 0.0)


@settings(max_examples=60, deadline=None)
@given(
    start=st.tuples(coords, coords),
    goal=st.tuples(coords, coords),
    profile=st.sampled_from(PROFILES),
    v_max=v_maxes,
    a_max=a_maxes,
    sf=fractions,
    af=fractions,
    t0=st.floats(min_value=-5.0, max_value=50.0),
)
def test_random_segments_satisfy_every_property(
    *,
    start: tuple[float, float],
    goal: tuple[float, float],
    profile: str,
    v_max: float,
    a_max: float,
    sf: float,
    af: float,
    t0: float,
) -> None:
    traj = _plan(
        start=start, goal=goal, profile=profile, v_max=v_max, a_max=a_max, sf=sf, af=af, t0=t0
    )
    _check_derivatives(traj)
    _check_continuity(traj)
    _check_bounds(traj, v_bound=sf * v_max, a_bound=af * a_max, v_max=v_max)
    _check_rest(traj)


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize(
    ("goal", "sf", "af"),
    [((2.0, 1.0), 0.8, 0.25), ((4.0, 0.0), 1.0, 1.0), ((0.01, -0.02), 0.8, 0.25)],
)
def test_shipped_limits(profile: str, goal: tuple[float, float], sf: float, af: float) -> None:
    traj = _plan(start=(0.0, 0.0), goal=goal, profile=profile, sf=sf, af=af)
    _check_derivatives(traj)
    _check_continuity(traj)
    _check_bounds(traj, v_bound=sf * 0.22, a_bound=af * 1.0, v_max=0.22)
    _check_rest(traj)


@pytest.mark.parametrize("profile", PROFILES)
def test_peaks_are_reached(profile: str) -> None:
    """Time-optimal within its family: the reported peaks are the sampled maxima, and for the
    trapezoid on a long segment the speed bound is reached exactly."""
    traj = _plan(start=(0.0, 0.0), goal=(3.0, 4.0), profile=profile)
    ts = np.linspace(0.0, traj.duration_s, 20001)
    speeds = [np.linalg.norm(_arr(traj, t)[1]) for t in ts]
    assert max(speeds) == pytest.approx(traj.cruise_mps, rel=1e-6)
    if profile == "trapezoid":
        assert traj.cruise_mps == pytest.approx(0.8 * 0.22, rel=1e-12)
    else:  # sinusoid: one of the two bounds is tight
        tight_v = math.isclose(traj.cruise_mps, 0.8 * 0.22, rel_tol=1e-12)
        tight_a = math.isclose(traj.accel_mps2, 0.25 * 1.0, rel_tol=1e-12)
        assert tight_v or tight_a


@pytest.mark.parametrize(
    ("goal", "v_max", "a_max"),
    [((2.0, 1.0), 0.22, 1.0), ((0.05, 0.0), 0.22, 1.0), ((10.0, -3.0), 1.0, 0.2)],
)
def test_sinusoid_is_the_lab_formula(goal: tuple[float, float], v_max: float, a_max: float) -> None:
    start = (0.5, -0.25)
    traj = _plan(start=start, goal=goal, profile="sinusoid", v_max=v_max, a_max=a_max)
    L = math.hypot(goal[0] - start[0], goal[1] - start[1])
    v, a = 0.8 * v_max, 0.25 * a_max
    T = max(L * math.pi / (2 * v), math.pi * math.sqrt(L / (2 * a)))
    assert traj.duration_s == pytest.approx(T, rel=1e-12)
    u = np.array([goal[0] - start[0], goal[1] - start[1]]) / L
    for tau in np.linspace(0.0, T, 97):
        s = L * (1 - math.cos(math.pi * tau / T)) / 2
        sd = L * math.pi / (2 * T) * math.sin(math.pi * tau / T)
        sdd = L * math.pi**2 / (2 * T**2) * math.cos(math.pi * tau / T)
        p, vel, acc = _arr(traj, tau)
        np.testing.assert_allclose(p, np.array(start) + s * u, rtol=0, atol=1e-12)
        np.testing.assert_allclose(vel, sd * u, rtol=0, atol=1e-12)
        if 0 < tau < T:  # s̈ jumps to 0 at both ends (the reference rests outside (0, T))
            np.testing.assert_allclose(acc, sdd * u, rtol=0, atol=1e-12)


def test_trapezoid_triangle_case_for_short_segments() -> None:
    # v²/a = 0.176²/0.25 = 0.124 m: a 0.1 m segment never reaches cruise.
    L = 0.1
    traj = _plan(start=(1.0, 1.0), goal=(1.0 + L, 1.0), profile="trapezoid")
    a = 0.25
    peak = math.sqrt(L * a)
    assert peak < 0.8 * 0.22
    assert traj.cruise_mps == pytest.approx(peak, rel=1e-12)
    assert traj.duration_s == pytest.approx(2 * math.sqrt(L / a), rel=1e-12)
    mid = traj.duration_s / 2
    p, v, _ = _arr(traj, mid)
    np.testing.assert_allclose(p, (1.0 + L / 2, 1.0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(v, (peak, 0.0), rtol=0, atol=1e-12)
    # Accelerate at +a for the first half, decelerate at −a for the second; no cruise phase.
    assert _arr(traj, 0.3 * mid)[2][0] == pytest.approx(a)
    assert _arr(traj, 1.7 * mid)[2][0] == pytest.approx(-a)
    _check_derivatives(traj)
    _check_continuity(traj)


@pytest.mark.parametrize("profile", PROFILES)
def test_zero_length_segment_holds_the_goal(profile: str) -> None:
    traj = _plan(start=(1.5, -2.0), goal=(1.5, -2.0), profile=profile)
    assert traj.duration_s == 0.0
    for t in (-1.0, 0.0, 1e-9, 5.0):
        p, v, a = traj.sample(t)
        assert p == (1.5, -2.0)
        assert v == (0.0, 0.0)
        assert a == (0.0, 0.0)


@pytest.mark.parametrize("profile", PROFILES)
def test_t0_offset_shifts_time_only(profile: str) -> None:
    base = _plan(start=(0.0, 0.0), goal=(2.0, 1.0), profile=profile)
    shifted = _plan(start=(0.0, 0.0), goal=(2.0, 1.0), profile=profile, t0=7.25)
    assert shifted.duration_s == base.duration_s
    for tau in np.linspace(-1.0, base.duration_s + 1.0, 53):
        for x, y in zip(base.sample(tau), shifted.sample(tau + 7.25), strict=True):
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)
    # At rest at the start until t0.
    assert shifted.sample(7.0) == ((0.0, 0.0), (0.0, 0.0), (0.0, 0.0))


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="fraction"):
        _plan(start=(0.0, 0.0), goal=(1.0, 0.0), profile="trapezoid", sf=1.5)
    with pytest.raises(ValueError, match="profile"):
        _plan(start=(0.0, 0.0), goal=(1.0, 0.0), profile="cubic")

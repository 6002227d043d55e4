"""The baseline controllers (modes robotarium and orca) against independent oracles, then in
closed loop through the in-process runner.

Oracles: the certificate QP against the closed-form projection onto one half-plane; the two
halves of a pair condition against the full condition; ORCA half-planes computed by hand and
checked against the velocity obstacle's definition; the 2-D program against an enumeration of
every candidate optimum (the unconstrained one, projections onto each edge, edge-edge and
edge-circle intersections); the 3-D program against a grid; the near-identity map against its
inverse. Tolerances: the QP (daqp) agrees with a closed form to 2e-6 (see test_controller.py);
the LPs are exact up to rounding (1e-9); the grid oracle is within its half-diagonal.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from agent.build import build_controller
from agent.control.baselines.orca import (
    HalfPlane,
    box_lines,
    neighbour_lines,
    orca_velocity,
    solve_lp2,
    solve_lp3,
    vo_boundary_change,
)
from agent.control.baselines.robotarium import (
    BarrierCertificate,
    BarrierRow,
    pair_rows,
)
from agent.control.baselines.unicycle import (
    Neighbour,
    VelocityBox,
    projected_point,
    si_to_unicycle,
    unicycle_to_si,
    velocity_box,
)
from agent.control.controller import Controller, Observation
from agent.control.modes import REGISTRY
from agent.control.modes.baseline import baseline_neighbours
from agent.control.tracking import Limits
from swarm.app.runner import run_inprocess
from swarm.config.baselines import OrcaConfig, RobotariumConfig
from swarm.config.validate import ConfigError
from swarm.messages import Odom, Peer, QpStatus
from swarm.metrics import summarize
from swarm.modes import MODE_NAMES, MODES, mode_spec
from swarm.record import Record, read_record
from swarm.scenario import Scenario, load_scenario, parse_scenario, scenario_to_dict

QP_TOL = 2e-6
LP_TOL = 1e-9
DT = 0.02
BURGER = Limits(v_max_mps=0.22, omega_max_radps=2.84, accel_max_mps2=1.0)
WIDE = VelocityBox(-10.0, 10.0, 10.0)  # a box that never binds
H_TOL_M2 = 1e-3  # sampled-data slack of h ≥ 0 in closed loop (test_closed_loop.py)


# --- modes and wiring ---------------------------------------------------------------------------


def test_the_baselines_are_modes_everywhere() -> None:
    assert tuple(REGISTRY) == MODE_NAMES
    assert {"robotarium", "orca"} <= set(MODE_NAMES)
    assert [m.name for m in MODES if m.reads_peers] == ["state", "robotarium", "orca"]
    with pytest.raises(ValueError, match="fly"):
        mode_spec("fly")


@pytest.mark.parametrize(
    ("cls", "name", "value"),
    [
        (RobotariumConfig, "barrier_gain_per_m4_s", 0.0),
        (RobotariumConfig, "projection_distance_m", 0.6),
        (RobotariumConfig, "goal_gain_per_s", math.nan),
        (OrcaConfig, "time_horizon_s", -1.0),
        (OrcaConfig, "projection_distance_m", 0.0),
        (OrcaConfig, "time_horizon_walls_s", True),
    ],
)
def test_configs_reject_bad_values_by_name(cls: type, name: str, value: object) -> None:
    with pytest.raises(ConfigError, match=name):
        cls(**{name: value})


# --- the near-identity map ---------------------------------------------------------------------


@given(
    v=st.floats(-0.3, 0.3),
    omega=st.floats(-3.0, 3.0),
    theta=st.floats(-math.pi, math.pi),
    proj=st.floats(0.01, 0.3),
)
def test_unicycle_map_round_trip(v: float, omega: float, theta: float, proj: float) -> None:
    u = unicycle_to_si(v_mps=v, omega_radps=omega, theta_rad=theta, distance_m=proj)
    assert math.hypot(*u) == pytest.approx(math.hypot(v, proj * omega), abs=1e-12)
    v2, w2 = si_to_unicycle(u, theta_rad=theta, distance_m=proj)
    assert v2 == pytest.approx(v, abs=1e-12)
    assert w2 == pytest.approx(omega, abs=1e-10)


def test_projected_point_moves_with_the_mapped_velocity() -> None:
    """ṗ_l = u: finite difference of p_l along the exact unicycle motion under (v, ω) = map(u)."""
    theta, proj, u = 0.7, 0.05, (0.1, -0.05)
    v, w = si_to_unicycle(u, theta_rad=theta, distance_m=proj)
    h = 1e-6
    x1, y1 = v * h * math.cos(theta + 0.5 * w * h), v * h * math.sin(theta + 0.5 * w * h)
    p0 = projected_point(x_m=0.0, y_m=0.0, theta_rad=theta, distance_m=proj)
    p1 = projected_point(x_m=x1, y_m=y1, theta_rad=theta + w * h, distance_m=proj)
    np.testing.assert_allclose(np.subtract(p1, p0) / h, u, atol=1e-7)


def test_every_velocity_in_the_box_is_realized_within_the_limits() -> None:
    rng = np.random.default_rng(0)
    for _ in range(500):
        theta, v0 = rng.uniform(-math.pi, math.pi), rng.uniform(-0.22, 0.22)
        box = velocity_box(v_mps=v0, dt_s=DT, limits=BURGER, distance_m=0.05)
        fwd = rng.uniform(box.forward_min_mps, box.forward_max_mps)
        lat = rng.uniform(-box.lateral_max_mps, box.lateral_max_mps)
        c, s = math.cos(theta), math.sin(theta)
        v, w = si_to_unicycle(
            (fwd * c - lat * s, fwd * s + lat * c), theta_rad=theta, distance_m=0.05
        )
        assert abs(v) <= BURGER.v_max_mps + 1e-12
        assert abs(w) <= BURGER.omega_max_radps + 1e-12
        assert abs(v - v0) <= BURGER.accel_max_mps2 * DT + 1e-12


# --- robotarium: the certificate ------------------------------------------------------------------


@given(
    dx=st.floats(-1.0, 1.0),
    dy=st.floats(-1.0, 1.0),
    proj=st.floats(0.0, 0.3),
    dist=st.floats(0.1, 0.5),
)
def test_separating_the_projected_point_protects_the_centres(
    dx: float, dy: float, proj: float, dist: float
) -> None:
    """h_ij ≥ 0 with D = r_i + r_j + margin + l ⇒ ‖p − p_j‖ ≥ r_i + r_j + margin, any heading."""
    for theta in np.linspace(-math.pi, math.pi, 9):
        p_l = projected_point(x_m=dx, y_m=dy, theta_rad=float(theta), distance_m=proj)
        if math.hypot(*p_l) ** 2 - (dist + proj) ** 2 >= 0.0:
            assert math.hypot(dx, dy) >= dist - 1e-12


@pytest.fixture(scope="module")
def certificate() -> BarrierCertificate:
    return BarrierCertificate(config=RobotariumConfig(), max_neighbors=12)


@given(
    x=st.floats(0.3, 1.0),
    y=st.floats(-0.5, 0.5),
    vx=st.floats(-0.2, 0.2),
    vy=st.floats(-0.2, 0.2),
    ux=st.floats(-0.2, 0.2),
    uy=st.floats(-0.2, 0.2),
    cooperative=st.booleans(),
)
def test_certificate_is_the_projection_onto_its_half_plane(  # noqa: PLR0917 - hypothesis
    certificate: BarrierCertificate,
    x: float,
    y: float,
    vx: float,
    vy: float,
    ux: float,
    uy: float,
    cooperative: bool,
) -> None:
    """One neighbour, a box that does not bind: the QP's u is u_nom projected onto a·u ≥ b,
    u = u_nom + max(0, b − a·u_nom) a / ‖a‖², with (a, b) from the formula of the docstring."""
    proj, gamma = 0.05, 100.0
    p_l, u_now, u_nom = (0.05, 0.0), (0.1, 0.02), (ux, uy)
    q = Neighbour(x, y, vx, vy, 0.35, cooperative)
    delta = np.subtract(p_l, (x, y))
    h = delta @ delta - (0.35 + proj) ** 2
    if cooperative:  # −2Δᵀu ≤ (γ/2) h³ − Δᵀ(u⁰ + v_j)
        b = -0.5 * gamma * h**3 + delta @ np.add(u_now, (vx, vy))
    else:  # −2Δᵀu ≤ γ h³ − 2Δᵀ v_j
        b = -gamma * h**3 + 2.0 * delta @ np.array([vx, vy])
    a = 2.0 * delta
    expected = np.array(u_nom) + max(0.0, b - a @ u_nom) / (a @ a) * a
    res = certificate.solve(
        theta_rad=0.0,
        p_l=p_l,
        u_now=u_now,
        u_nom=u_nom,
        box=WIDE,
        neighbours=[q],
        arena=None,
        wall_clearance_m=0.25,
    )
    assert res.ok
    np.testing.assert_allclose(res.u, expected, atol=QP_TOL)
    assert res.min_h == pytest.approx(h)
    assert res.n_rows == 1
    if abs(b - a @ u_nom) > 1e-5:  # clearly active or clearly not
        assert res.n_active == int(b - a @ u_nom > 0.0)


@given(
    gap=st.floats(0.45, 2.0),
    v_i=st.floats(-0.22, 0.22),
    v_j=st.floats(-0.22, 0.22),
)
def test_the_two_halves_add_up_to_the_full_pair_condition(
    gap: float, v_i: float, v_j: float
) -> None:
    """Head-on (h_ij = h_ji) at any speeds, not turning: robot i's row and robot j's mirror row,
    both at equality, give exactly ḣ = −γ h³."""
    proj, gamma, dist = 0.05, 100.0, 0.35
    p_i, p_j = (-gap / 2, 0.0), (gap / 2, 0.0)  # i heads +x, j heads −x
    pl_i, pl_j = (p_i[0] + proj, 0.0), (p_j[0] - proj, 0.0)
    vel_i, vel_j = (v_i, 0.0), (-v_j, 0.0)  # centre velocities = p_l velocities at ω = 0

    Vec = tuple[float, float]

    def row(pl: Vec, own: Vec, other_centre: Vec, other_velocity: Vec) -> BarrierRow:
        (r,) = pair_rows(
            p_l=pl,
            u_now=own,
            neighbours=[Neighbour(*other_centre, *other_velocity, dist, True)],
            projection_distance_m=proj,
            gain_per_m4_s=gamma,
        )
        return r

    r_i, r_j = row(pl_i, vel_i, p_j, vel_j), row(pl_j, vel_j, p_i, vel_i)
    assert r_i.h == pytest.approx(r_j.h)
    # ḣ_ij = 2Δᵀ(u_i − u_j) with 2Δᵀu_i = b_i and 2Δ_jiᵀu_j = −2Δᵀu_j = b_j:
    assert r_i.b + r_j.b == pytest.approx(-gamma * r_i.h**3, abs=1e-12)


# --- orca: half-planes --------------------------------------------------------------------------


def test_orca_half_plane_head_on_by_hand() -> None:
    """Both at 0.2 m/s towards each other, 1 m apart, R = 0.40 m, τ = 2 s: colliding within τ
    needs a closing speed ≥ (1 − 0.4)/2 = 0.3 m/s; they close at 0.4, so each gives up half of
    the 0.1 m/s excess: u_A,x ≤ 0.15. (The closest VO point is on the cut-off arc.)"""
    lines, min_h = neighbour_lines(
        p_l=(0.0, 0.0),
        u_now=(0.2, 0.0),
        neighbours=[Neighbour(1.0, 0.0, -0.2, 0.0, 0.35, True)],
        projection_distance_m=0.05,
        time_horizon_s=2.0,
        dt_s=DT,
    )
    (line,) = lines
    np.testing.assert_allclose(line, (-1.0, 0.0, -0.15), atol=1e-12)
    assert min_h == pytest.approx(1.0 - 0.4**2)
    # A silent neighbour (not cooperating) gets the whole change: u_A,x ≤ 0.1.
    lines, _ = neighbour_lines(
        p_l=(0.0, 0.0),
        u_now=(0.2, 0.0),
        neighbours=[Neighbour(1.0, 0.0, -0.2, 0.0, 0.35, False)],
        projection_distance_m=0.05,
        time_horizon_s=2.0,
        dt_s=DT,
    )
    np.testing.assert_allclose(lines[0], (-1.0, 0.0, -0.1), atol=1e-12)


def test_orca_leg_projection_by_hand() -> None:
    """p = (1, 0), R = 0.6 (a 3-4-5 cone: the left leg is (0.8, 0.6)), w = (1, 0.2) inside it,
    left of p: the closest boundary point is its projection on the left leg, 0.92·(0.8, 0.6);
    u = (−0.264, 0.352) = 0.44·(−0.6, 0.8), the leg's outward normal."""
    u, n = vo_boundary_change(
        rel_position=(1.0, 0.0), rel_velocity=(1.0, 0.2), radius_m=0.6, time_horizon_s=1.0, dt_s=DT
    )
    np.testing.assert_allclose(u, (-0.264, 0.352), atol=1e-12)
    np.testing.assert_allclose(n, (-0.6, 0.8), atol=1e-12)


def _vo_margin(w: np.ndarray, p: np.ndarray, radius: float, tau: float) -> float:
    """min over t ∈ [0, τ] of ‖t w − p‖ − R: < 0 exactly inside the truncated VO."""
    ww = float(w @ w)
    t = 0.0 if ww == 0.0 else min(max(float(w @ p) / ww, 0.0), tau)
    return float(np.linalg.norm(t * w - p)) - radius


def test_vo_boundary_change_against_the_definition() -> None:
    """For random non-overlapping pairs: w + u is on ∂VO^τ, n points out of it, and no
    boundary point is closer to w (a ball of radius ‖u‖ around w stays on w's side)."""
    rng = np.random.default_rng(1)
    for _ in range(300):
        radius, tau = rng.uniform(0.2, 0.6), rng.uniform(0.5, 5.0)
        p = rng.uniform(-2.0, 2.0, 2)
        if np.linalg.norm(p) < radius * 1.05:
            continue
        w = rng.uniform(-0.6, 0.6, 2)
        u_change, normal = vo_boundary_change(
            rel_position=(float(p[0]), float(p[1])),
            rel_velocity=(float(w[0]), float(w[1])),
            radius_m=radius,
            time_horizon_s=tau,
            dt_s=DT,
        )
        u, n = np.array(u_change), np.array(normal)
        on = w + u
        assert abs(_vo_margin(on, p, radius, tau)) < 1e-9
        assert _vo_margin(on + 1e-5 * n, p, radius, tau) > 0.0
        assert _vo_margin(on - 1e-5 * n, p, radius, tau) < 0.0
        inside = _vo_margin(w, p, radius, tau) < 0.0
        r = np.linalg.norm(u) * (1.0 - 1e-6)
        for phi in np.linspace(0.0, 2.0 * math.pi, 64, endpoint=False):
            probe = w + r * np.array([math.cos(phi), math.sin(phi)])
            assert (_vo_margin(probe, p, radius, tau) < 0.0) == inside


def test_vo_of_overlapping_robots_leaves_within_one_tick() -> None:
    u, n = vo_boundary_change(
        rel_position=(0.2, 0.0), rel_velocity=(0.0, 0.0), radius_m=0.4, time_horizon_s=2.0, dt_s=DT
    )
    # w₀ − p/dt = (−10, 0): the disc D(p/dt, R/dt) = D((10, 0), 20) is left at (−10, 0).
    np.testing.assert_allclose(n, (-1.0, 0.0))
    np.testing.assert_allclose(u, (-10.0, 0.0))


# --- orca: the linear programs ----------------------------------------------------------------


def _random_lines(rng: np.random.Generator, n: int, b_max: float) -> list[HalfPlane]:
    phi = rng.uniform(-math.pi, math.pi, n)
    b = rng.uniform(-0.3, b_max, n)
    return [HalfPlane(math.cos(a), math.sin(a), float(c)) for a, c in zip(phi, b, strict=True)]


def _feasible(x: np.ndarray, lines: list[HalfPlane], radius: float, tol: float) -> bool:
    return float(np.linalg.norm(x)) <= radius + tol and all(
        nx * x[0] + ny * x[1] >= b - tol for nx, ny, b in lines
    )


def _candidates(lines: list[HalfPlane], radius: float, target: np.ndarray) -> list[np.ndarray]:
    """The feasible points among every candidate optimum over a disc and half-planes — of the
    closest point to ``target`` (strictly convex: the target or its radial projection onto the
    circle, its projection onto each edge clipped to the edge's chord) and of a linear
    objective along ``target`` (the circle's point along it) — plus every vertex: edge-edge and
    edge-circle intersections."""
    norm = float(np.linalg.norm(target))
    cands = [target, target * radius / norm] if norm > 0 else [target]
    for i, (nx, ny, b) in enumerate(lines):
        n = np.array([nx, ny])
        d = np.array([-ny, nx])
        if radius**2 >= b * b:
            half = math.sqrt(radius**2 - b * b)
            t = min(max(float(d @ target), -half), half)
            cands += [b * n + t * d, b * n + half * d, b * n - half * d]
        for mx, my, c in lines[i + 1 :]:
            m = np.array([[nx, ny], [mx, my]])
            if abs(np.linalg.det(m)) > 1e-12:
                cands.append(np.linalg.solve(m, [b, c]))
    return [x for x in cands if _feasible(x, lines, radius, 1e-9)]


def _lp2_by_enumeration(
    lines: list[HalfPlane], radius: float, target: np.ndarray
) -> np.ndarray | None:
    ok = _candidates(lines, radius, target)
    return min(ok, key=lambda x: float(np.linalg.norm(x - target))) if ok else None


def test_lp2_against_enumeration() -> None:
    rng = np.random.default_rng(2)
    radius, n_infeasible = 0.22, 0
    for _ in range(600):
        lines = _random_lines(rng, int(rng.integers(1, 9)), b_max=0.2)
        target = rng.uniform(-0.35, 0.35, 2)
        k, x = solve_lp2(lines, radius=radius, target=(float(target[0]), float(target[1])))
        expected = _lp2_by_enumeration(lines, radius, target)
        if expected is None:
            n_infeasible += 1
            assert k < len(lines)
            # ... and the point returned is the optimum of the half-planes before k.
            prefix = _lp2_by_enumeration(lines[:k], radius, target)
            assert prefix is not None
            np.testing.assert_allclose(x, prefix, atol=LP_TOL)
        else:
            assert k == len(lines)
            np.testing.assert_allclose(x, expected, atol=LP_TOL)
    assert 50 < n_infeasible < 550  # both outcomes well exercised


def test_lp2_direction_mode_is_the_farthest_feasible_point() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        lines = _random_lines(rng, int(rng.integers(1, 6)), b_max=0.0)  # 0 feasible: never empty
        phi = rng.uniform(-math.pi, math.pi)
        direction = np.array([math.cos(phi), math.sin(phi)])
        k, x = solve_lp2(lines, radius=0.22, target=tuple(direction), direction=True)
        assert k == len(lines)
        # Oracle: a linear objective attains its maximum at a vertex or at the circle's point
        # along the direction.
        best = max(float(direction @ c) for c in _candidates(lines, 0.22, direction))
        assert float(direction @ np.array(x)) == pytest.approx(best, abs=LP_TOL)
        assert _feasible(np.array(x), lines, 0.22, LP_TOL)


def test_lp3_minimises_the_largest_penetration() -> None:
    """Conflicting robot half-planes inside a hard box: the 3-D program's δ equals the grid
    minimum of max_j (b_j − n_j·x) over the disc ∩ box, to within the grid's resolution."""
    rng = np.random.default_rng(4)
    radius, step = 0.22, 0.002
    g = np.arange(-radius, radius + step, step)
    gx, gy = np.meshgrid(g, g)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    pts = pts[np.einsum("ij,ij->i", pts, pts) <= radius**2]
    checked = 0
    while checked < 40:
        theta = rng.uniform(-math.pi, math.pi)
        hard = box_lines(theta, VelocityBox(-0.1, 0.2, 0.142))
        soft = _random_lines(rng, int(rng.integers(2, 8)), b_max=0.25)
        lines = [*hard, *soft]
        k, x = solve_lp2(lines, radius=radius, target=(0.1, 0.0))
        if k == len(lines):
            continue  # feasible: no 3-D program
        assert k >= len(hard)
        x, delta = solve_lp3(lines, n_hard=len(hard), start=k, radius=radius, x=x)
        xa = np.array(x)
        assert _feasible(xa, hard, radius, LP_TOL)
        pen = max(b - (nx * xa[0] + ny * xa[1]) for nx, ny, b in soft)
        assert pen == pytest.approx(delta, abs=LP_TOL)
        in_box = np.all([pts @ (h.nx, h.ny) >= h.b for h in hard], axis=0)
        grid = np.max([c - pts[in_box] @ (nx, ny) for nx, ny, c in soft], axis=0).min()
        assert delta <= grid + LP_TOL
        assert delta >= grid - 2 * step  # a feasible grid point lies within ~step of x
        checked += 1


def test_orca_velocity_reports_relaxation_and_infeasible_hard_set() -> None:
    hard = box_lines(0.0, VelocityBox(-0.22, 0.22, 0.142))
    # Two robots' half-planes that exclude each other: x ≥ 0.1 and x ≤ −0.1.
    soft = [HalfPlane(1.0, 0.0, 0.1), HalfPlane(-1.0, 0.0, 0.1)]
    res = orca_velocity(hard=hard, soft=soft, speed_max_mps=0.22, preferred=(0.1, 0.05))
    assert res.feasible and res.relaxed
    assert res.penetration_mps == pytest.approx(0.1)
    assert res.u[0] == pytest.approx(0.0, abs=LP_TOL)
    assert res.n_active == 2
    res = orca_velocity(hard=hard, soft=[], speed_max_mps=0.22, preferred=(0.1, 0.05))
    assert res.feasible and not res.relaxed
    np.testing.assert_allclose(res.u, (0.1, 0.05), atol=LP_TOL)
    # A hard set with no room (a box that does not meet the disc) is infeasible, not relaxed.
    far = box_lines(0.0, VelocityBox(0.3, 0.4, 0.1))
    assert not orca_velocity(hard=far, soft=[], speed_max_mps=0.22, preferred=(0.0, 0.0)).feasible


# --- through the Controller ---------------------------------------------------------------------


def _odom(*, t: float, x: float, y: float, theta: float, v: float, omega: float = 0.0) -> Odom:
    return Odom(
        t_s=t, tick=round(t / DT), x_m=x, y_m=y, theta_rad=theta, v_mps=v, omega_radps=omega
    )


def _peer(pid: int, *, t: float, x: float, y: float, vx: float = 0.0, vy: float = 0.0) -> Peer:
    return Peer(
        t_s=t,
        tick=round(t / DT),
        id=pid,
        x_m=x,
        y_m=y,
        vx_mps=vx,
        vy_mps=vy,
        ax_mps2=0.0,
        ay_mps2=0.0,
        radius_m=0.15,
    )


@pytest.fixture(scope="module", params=["robotarium", "orca"])
def baseline(request: pytest.FixtureRequest) -> Controller:
    return build_controller(load_scenario("headon", mode=request.param), 0)


def test_step_contract_and_diagnostics(baseline: Controller) -> None:
    """Robot 0 of the head-on pair at cruise towards robot 1, 0.615 m ahead: a command within
    the limits and the acceleration limit, slowing down or steering away, and diagnostics that
    describe the one neighbour row."""
    state = baseline.initial_state()
    odom = _odom(t=5.0, x=-0.4, y=0.0, theta=0.0, v=0.176)
    obs = Observation(odom=odom, peers=[_peer(1, t=5.0 - DT, x=0.215, y=0.0, vx=-0.176)])
    cmd, new_state, diag = baseline.step(state, obs)
    lim = baseline.robot.limits
    assert abs(cmd.v_mps) <= lim.v_max_mps and abs(cmd.omega_radps) <= lim.omega_max_radps
    assert abs(cmd.v_mps - odom.v_mps) <= lim.accel_max_mps2 * DT + 1e-9
    assert cmd.v_mps < odom.v_mps - 1e-3 or abs(cmd.omega_radps) > 1e-3
    assert diag.qp_status == QpStatus.OK and new_state.qp_failures == 0
    assert diag.n_constraints == 1 and diag.n_active == 1
    assert math.isfinite(diag.qp_us) and diag.qp_us > 0.0
    # h of p_l = (−0.35, 0) and the neighbour's centre predicted one tick: x = 0.215 − 0.176·dt.
    d = 0.215 - 0.176 * DT + 0.35
    assert diag.min_h == pytest.approx(d * d - 0.40**2)
    assert new_state.steps == 1 and new_state.last_t_s == 5.0
    peer = baseline.peer_message(odom, new_state)
    assert (peer.vx_mps, peer.vy_mps) == pytest.approx((0.176, 0.0))


def test_alone_it_heads_for_the_goal_at_cruise(baseline: Controller) -> None:
    # The cruise speed is the reference's, speed_fraction · v_max (v_max since issue 22).
    cruise = baseline.config.speed_fraction * 0.22
    state, odom = baseline.initial_state(), _odom(t=1.0, x=-2.0, y=0.0, theta=0.0, v=cruise)
    cmd, _, diag = baseline.step(state, Observation(odom=odom))
    assert cmd.v_mps == pytest.approx(cruise, abs=QP_TOL)
    assert cmd.omega_radps == pytest.approx(0.0, abs=1e-4)
    assert diag.n_constraints == 0 and math.isnan(diag.min_h)


def test_robotarium_infeasible_qp_brakes_and_is_counted() -> None:
    """Overlapping neighbours in front and behind: one row demands moving back, the other
    forward. The QP has no solution; the robot brakes (no turning) and the failure counts."""
    ctrl = build_controller(load_scenario("headon", mode="robotarium"), 0)
    odom = _odom(t=5.0, x=0.0, y=0.0, theta=0.0, v=0.1)
    peers = [_peer(1, t=5.0 - DT, x=0.3, y=0.0), _peer(2, t=5.0 - DT, x=-0.3, y=0.0)]
    cmd, state, diag = ctrl.step(ctrl.initial_state(), Observation(odom=odom, peers=peers))
    assert diag.qp_status == QpStatus.INFEASIBLE
    assert state.qp_failures == 1
    assert cmd.v_mps == pytest.approx(0.1 - 1.0 * DT) and cmd.omega_radps == 0.0


def test_orca_relaxation_is_counted_not_braked() -> None:
    """Three overlapping neighbours around the robot: their half-planes conflict, the 3-D
    program chooses the velocity, the step is OK and the relaxation is counted."""
    ctrl = build_controller(load_scenario("headon", mode="orca"), 0)
    odom = _odom(t=5.0, x=0.0, y=0.0, theta=0.0, v=0.0)
    peers = [
        _peer(i, t=5.0 - DT, x=0.33 * math.cos(a), y=0.33 * math.sin(a))
        for i, a in enumerate((0.0, 2.1, -2.1), start=1)
    ]
    _, state, diag = ctrl.step(ctrl.initial_state(), Observation(odom=odom, peers=peers))
    assert diag.qp_status == QpStatus.OK
    assert state.lp_relaxations == 1 and state.qp_failures == 0


def test_a_silent_neighbour_stands_and_does_not_cooperate(baseline: Controller) -> None:
    odom = _odom(t=5.0, x=0.0, y=0.0, theta=0.0, v=0.0)
    fresh = _peer(1, t=5.0 - DT, x=1.0, y=0.0, vx=-0.1)
    silent = _peer(2, t=3.0, x=0.0, y=1.0, vy=-0.1)  # 2 s old > peer_timeout_s
    near = baseline_neighbours(baseline.setup, odom, [fresh, silent])
    by_x = sorted(near)
    assert by_x[0].cooperative is False and (by_x[0].vx_mps, by_x[0].vy_mps) == (0.0, 0.0)
    assert by_x[0].y_m == pytest.approx(1.0 - 0.1 * baseline.config.peer_timeout_s)
    assert by_x[1].cooperative is True and by_x[1].x_m == pytest.approx(1.0 - 0.1 * DT)


# --- closed loop --------------------------------------------------------------------------------


def _run(scenario: Scenario, out: Path) -> tuple[Record, dict]:
    run_inprocess(scenario, out)
    record = read_record(out)
    return record, summarize(record)


def _assert_safe(record: Record, s: dict, scenario: Scenario) -> None:
    """No collision, the centres never closer than 2r, the pair barrier of the scenario
    (h = d² − (2r + margin)²) never below the sampled-data slack, commands within limits."""
    r = scenario.robot.radius_m
    assert s["collisions"] == 0
    assert s["min_separation_m"] >= 2 * r
    assert s["limit_violations"] == 0
    xy = record.pose[:, :, :2]
    iu, ju = np.triu_indices(xy.shape[1], 1)
    d2 = ((xy[:, iu] - xy[:, ju]) ** 2).sum(-1)
    assert (d2 - (2 * r + scenario.robot.safety_margin_m) ** 2).min() >= -H_TOL_M2


def _offset_headon(mode: str) -> Scenario:
    table = scenario_to_dict(load_scenario("headon", mode=mode))
    table["robots"][1]["start"]["y_m"] = table["robots"][1]["goal"]["y_m"] = 0.05
    return parse_scenario(table)


@pytest.mark.parametrize("mode", ["robotarium", "orca"])
def test_offset_headon_passes(mode: str, tmp_path: Path) -> None:
    """Head-on with a 5 cm lateral offset: both baselines pass each other and reach."""
    scenario = _offset_headon(mode)
    record, s = _run(scenario, tmp_path)
    _assert_safe(record, s, scenario)
    assert s["reached"] == 2 and s["deadlocks"] == 0


@pytest.mark.parametrize(
    ("mode", "seed"), [(m, seed) for m in ("robotarium", "orca") for seed in (1, 3)]
)
def test_random_layouts_are_safe(mode: str, seed: int, tmp_path: Path) -> None:
    scenario = parse_scenario(
        {
            "name": "random",
            "mode": mode,
            "duration_s": 45.0,
            "seed": seed,
            "layout": {
                "kind": "random",
                "n": 5,
                "area_min_m": [-1.5, -1.5],
                "area_max_m": [1.5, 1.5],
                "min_spacing_m": 0.5,
            },
        }
    )
    record, s = _run(scenario, tmp_path)
    _assert_safe(record, s, scenario)
    assert s["reached"] == 5  # measured: both baselines resolve these layouts


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "mode"), [(n, m) for n in ("headon", "circle") for m in ("robotarium", "orca")]
)
def test_exact_symmetry_freezes_the_baselines(name: str, mode: str, tmp_path: Path) -> None:
    """DESIGN.md's measured facts, checked on our implementations: with exact symmetry the
    robotarium certificate deadlocks for every N (here 2 and 5) and ORCA freezes for N ≥ 3 —
    but passes an exact head-on pair (its tie-break picks the same-handed leg for both). A
    deadlock is the baseline's result; a collision would be a bug."""
    scenario = load_scenario(name, mode=mode)
    record, s = _run(scenario, tmp_path)
    _assert_safe(record, s, scenario)
    n = len(scenario.robots)
    if mode == "orca" and n == 2:
        assert s["reached"] == 2
    else:
        assert s["reached"] == 0 and s["deadlocks"] == n

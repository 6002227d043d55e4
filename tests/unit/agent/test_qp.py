"""The dense two-variable QP against closed-form and brute-force oracles.

Oracles:

* One half-plane aᵀz ≥ b, cost (z − z_nom)ᵀ Q (z − z_nom): the Q-metric projection
  z* = z_nom + max(0, b − aᵀz_nom) · Q⁻¹a / (aᵀQ⁻¹a) (the KKT point: Q(z* − z_nom) = μa,
  μ ≥ 0, complementary slackness).
* Several half-planes: a strictly convex QP in two variables has at most two linearly
  independent active rows at its optimum, so the optimum is the cheapest *feasible* point among
  z_nom, the projections onto each row's line and the intersections of each pair of lines.
* A second solver: each problem solved again by a *fresh* CasADi qpOASES conic. DenseQp itself
  refuses qpOASES (reused through the buffer interface it returned stale or non-optimal answers;
  the regression tests at the end pin the fixes), so the cross-check runs outside DenseQp.

Tolerance 1e-6: daqp and qpOASES are active-set solvers that finish on an exact KKT system; the
random problems keep cond(Q) ≤ 100, ‖a‖ ≥ 0.1 and pairs of rows at least ~3° apart, so the
oracle itself is accurate to ~1e-12 and the solvers to well under 1e-6. One exception is
excluded by ``assume``: daqp's primal tolerance is 1e-6, so a row that z_nom (or the optimum)
misses by less than that may be treated as satisfied, and the answer can then be off by up to
1e-6·‖Q⁻¹a‖/(aᵀQ⁻¹a) ≤ 1e-3 here. Problems with a row within DEGENERATE = 1e-4 of its
boundary without being active are not drawn; that behaviour has its own test below.
"""

from __future__ import annotations

import itertools
import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from agent.control.qp import SUPPORTED_PLUGINS, DenseQp

PLUGINS = SUPPORTED_PLUGINS
N_ROWS = 6
DEGENERATE = 1e-4
_SHARED: dict[str, DenseQp] = {}


def _solver(plugin: str) -> DenseQp:
    """One instance per plugin, reused across all problems as the controller reuses its own."""
    if plugin not in _SHARED:
        _SHARED[plugin] = DenseQp(n_rows=N_ROWS, plugin=plugin)
    return _SHARED[plugin]


def _qpoases_fresh(Q: np.ndarray, rows: list[tuple[np.ndarray, float]], z_nom: np.ndarray):
    """The same problem through a new CasADi qpOASES conic (no state carried over)."""
    m = len(rows)
    solver = ca.conic(
        "check",
        "qpoases",
        {"h": ca.Sparsity.dense(2, 2), "a": ca.Sparsity.dense(m, 2)},
        {"printLevel": "none", "error_on_fail": True},
    )
    sol = solver(
        h=2 * Q,
        g=-2 * Q @ z_nom,
        a=np.array([a for a, _ in rows]),
        lba=[b for _, b in rows],
        uba=[math.inf] * m,
    )
    return np.array(sol["x"]).ravel()


def _set_cost(qp: DenseQp, Q: np.ndarray, z_nom: np.ndarray) -> None:
    """(z − z_nom)ᵀQ(z − z_nom) = ½zᵀ(2Q)z − (2Qz_nom)ᵀz + const."""
    g = -2.0 * Q @ z_nom
    qp.set_cost(2 * Q[0, 0], 2 * Q[0, 1], 2 * Q[1, 1], g[0], g[1])


def _projection(Q: np.ndarray, a: np.ndarray, b: float, z_nom: np.ndarray) -> np.ndarray:
    Qa = np.linalg.solve(Q, a)
    return z_nom + max(0.0, b - a @ z_nom) * Qa / (a @ Qa)


def _brute_force(Q: np.ndarray, rows: list[tuple[np.ndarray, float]], z_nom: np.ndarray):
    def feasible(z: np.ndarray) -> bool:
        return all(a @ z >= b - 1e-9 * (1 + abs(b)) for a, b in rows)

    candidates = [z_nom] + [_projection(Q, a, b, z_nom) for a, b in rows]
    # Minimiser on the intersection of two lines is the intersection point itself.
    candidates += [
        np.linalg.solve(np.array([ai, aj]), np.array([bi, bj]))
        for (ai, bi), (aj, bj) in itertools.combinations(rows, 2)
    ]
    best = min(
        (z for z in candidates if feasible(z)),
        key=lambda z: (z - z_nom) @ Q @ (z - z_nom),
    )
    return best


@st.composite
def spd(draw: st.DrawFn) -> np.ndarray:
    angle = draw(st.floats(min_value=0.0, max_value=math.pi))
    e1 = draw(st.floats(min_value=0.1, max_value=10.0))
    e2 = draw(st.floats(min_value=0.1, max_value=10.0))
    R = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    return _snap(R @ np.diag([e1, e2]) @ R.T)


def _snap(x: np.ndarray) -> np.ndarray:
    """Zero entries below 1e-9 of the largest: qpOASES (the cross-check solver) fails outright on
    a coefficient such as 1e-16 next to 1; the perturbation is ~1e-9 relative, far below every
    tolerance here, and keeps Q positive definite."""
    x = x.copy()
    x[np.abs(x) < 1e-9 * np.abs(x).max()] = 0.0
    return x


@st.composite
def row_vec(draw: st.DrawFn) -> np.ndarray:
    angle = draw(st.floats(min_value=-math.pi, max_value=math.pi))
    mag = draw(st.floats(min_value=0.1, max_value=10.0))
    return _snap(mag * np.array([math.cos(angle), math.sin(angle)]))


vec = st.tuples(st.floats(-5.0, 5.0), st.floats(-5.0, 5.0)).map(np.array)


@st.composite
def feasible_rows(draw: st.DrawFn) -> list[tuple[np.ndarray, float]]:
    """1–4 rows aᵀz ≥ b all satisfied by a drawn point (so the problem is feasible)."""
    z_feas = draw(vec)
    n = draw(st.integers(min_value=1, max_value=4))
    rows = []
    for _ in range(n):
        a = draw(row_vec())
        slack = draw(st.floats(min_value=0.0, max_value=3.0))
        rows.append((a, float(a @ z_feas) - slack))
    for (ai, _), (aj, _) in itertools.combinations(rows, 2):
        cross = ai[0] * aj[1] - ai[1] * aj[0]
        assume(abs(cross) >= 0.05 * np.linalg.norm(ai) * np.linalg.norm(aj))
    return rows


def _nondegenerate(Q: np.ndarray, rows: list[tuple[np.ndarray, float]], z_nom: np.ndarray) -> None:
    """Every row is either clearly slack or active, at z_nom and at the optimum."""
    z_opt = _brute_force(Q, rows, z_nom)
    for a, b in rows:
        assume(abs(a @ z_nom - b) >= DEGENERATE)
        slack = a @ z_opt - b
        assume(abs(slack) <= 1e-9 * (1 + abs(b)) or slack >= DEGENERATE)


def _one_sided(rows: list[tuple[np.ndarray, float]]) -> list[tuple[float, float, float, float]]:
    return [(float(a[0]), float(a[1]), b, math.inf) for a, b in rows]


@pytest.mark.parametrize("plugin", PLUGINS)
@settings(max_examples=300, deadline=None)
@given(Q=spd(), a=row_vec(), b=st.floats(-10.0, 10.0), z_nom=vec)
def test_one_half_plane_is_the_q_metric_projection(
    plugin: str, Q: np.ndarray, a: np.ndarray, b: float, z_nom: np.ndarray
) -> None:
    assume(abs(b - a @ z_nom) >= DEGENERATE)
    qp = _solver(plugin)
    _set_cost(qp, Q, z_nom)
    qp.set_rows([(a[0], a[1], b, math.inf)])
    res = qp.solve()
    assert res.ok
    np.testing.assert_allclose(res.x, _projection(Q, a, b, z_nom), rtol=0, atol=1e-6)
    if a @ z_nom > b:  # inactive: the nominal input itself, to the solver's rounding
        np.testing.assert_allclose(res.x, z_nom, rtol=0, atol=1e-9)


@pytest.mark.parametrize("plugin", PLUGINS)
@settings(max_examples=200, deadline=None)
@given(Q=spd(), a=row_vec(), z_nom=vec, margin=st.floats(1e-3, 5.0))
def test_an_inactive_row_returns_z_nom(
    plugin: str, Q: np.ndarray, a: np.ndarray, z_nom: np.ndarray, margin: float
) -> None:
    qp = _solver(plugin)
    _set_cost(qp, Q, z_nom)
    qp.set_rows([(a[0], a[1], float(a @ z_nom) - margin, math.inf)])
    res = qp.solve()
    assert res.ok
    np.testing.assert_allclose(res.x, z_nom, rtol=0, atol=1e-9)


@pytest.mark.parametrize("plugin", PLUGINS)
@settings(max_examples=300, deadline=None)
@given(Q=spd(), rows=feasible_rows(), z_nom=vec)
def test_several_rows_match_the_brute_force_optimum(
    plugin: str, Q: np.ndarray, rows: list[tuple[np.ndarray, float]], z_nom: np.ndarray
) -> None:
    _nondegenerate(Q, rows, z_nom)
    qp = _solver(plugin)
    _set_cost(qp, Q, z_nom)
    qp.set_rows(_one_sided(rows))
    res = qp.solve()
    assert res.ok
    assert res.residual >= -qp.feasibility_tol
    np.testing.assert_allclose(res.x, _brute_force(Q, rows, z_nom), rtol=0, atol=1e-6)


@pytest.mark.parametrize("plugin", PLUGINS)
@settings(max_examples=100, deadline=None)
@given(Q=spd(), rows=feasible_rows(), z_nom=vec)
def test_agrees_with_qpoases_on_feasible_problems(
    plugin: str, Q: np.ndarray, rows: list[tuple[np.ndarray, float]], z_nom: np.ndarray
) -> None:
    _nondegenerate(Q, rows, z_nom)
    qp = _solver(plugin)
    _set_cost(qp, Q, z_nom)
    qp.set_rows(_one_sided(rows))
    res = qp.solve()
    assert res.ok
    np.testing.assert_allclose(res.x, _qpoases_fresh(Q, rows, z_nom), rtol=0, atol=1e-6)


@pytest.mark.parametrize("plugin", PLUGINS)
def test_infeasible_problem_is_not_ok(plugin: str) -> None:
    qp = DenseQp(n_rows=N_ROWS, plugin=plugin)
    _set_cost(qp, np.eye(2), np.array([5.0, 7.0]))
    qp.set_rows([(1.0, 0.0, -10.0, 10.0)])
    res = qp.solve()  # a feasible problem first: its answer must not leak into the next
    assert res.ok
    np.testing.assert_allclose(res.x, (5.0, 7.0), atol=1e-9)
    qp.set_rows([(1.0, 0.0, 1.0, math.inf), (1.0, 0.0, -math.inf, 0.0)])  # x ≥ 1 and x ≤ 0
    res = qp.solve()
    assert not res.ok
    # A later feasible problem on the same instance solves again.
    qp.set_rows([(1.0, 0.0, 1.0, math.inf)])
    res = qp.solve()
    assert res.ok
    np.testing.assert_allclose(res.x, (5.0, 7.0), atol=1e-9)


@pytest.mark.parametrize("plugin", PLUGINS)
def test_infeasible_first_problem_is_not_ok(plugin: str) -> None:
    qp = DenseQp(n_rows=2, plugin=plugin)
    _set_cost(qp, np.eye(2), np.zeros(2))
    qp.set_rows([(1.0, 0.0, 1.0, math.inf), (1.0, 0.0, -math.inf, 0.0)])
    assert not qp.solve().ok


@pytest.mark.parametrize("plugin", PLUGINS)
def test_a_solve_that_writes_nothing_is_not_ok(plugin: str) -> None:
    """Regression: qpOASES, on failing, did not write CasADi's output buffer, and solve()
    handed back the previous problem's x and residual with ok=True (the zeros of a fresh buffer
    on a first call). Simulated here by a call that does nothing."""
    qp = DenseQp(n_rows=2, plugin=plugin)
    _set_cost(qp, np.eye(2), np.array([5.0, 7.0]))
    assert qp.solve().ok
    qp._trigger = lambda: None  # the CasADi call "fails" silently
    assert not qp.solve().ok


@pytest.mark.parametrize("plugin", ["qpoases", "osqp", "no-such-plugin"])
def test_unverified_plugins_are_refused(plugin: str) -> None:
    with pytest.raises(ValueError, match="not supported"):
        DenseQp(n_rows=2, plugin=plugin)


@pytest.mark.parametrize("plugin", PLUGINS)
def test_near_boundary_rows_are_within_the_feasibility_tolerance(plugin: str) -> None:
    """z_nom violating a row by less than daqp's primal tolerance may come back unchanged;
    the reported residual says so, and it is within ``feasibility_tol``."""
    qp = _solver(plugin)
    _set_cost(qp, np.eye(2), np.zeros(2))
    a = np.array([0.0675, 0.105])
    qp.set_rows([(a[0], a[1], 6.75e-7, math.inf)])
    res = qp.solve()
    assert res.ok
    assert a @ np.array(res.x) - 6.75e-7 == pytest.approx(res.residual, abs=1e-15)
    assert res.residual >= -1e-6
    np.testing.assert_allclose(res.x, 6.75e-7 * a / (a @ a), atol=1e-5)


@pytest.mark.parametrize("plugin", PLUGINS)
def test_two_sided_and_equality_rows(plugin: str) -> None:
    qp = _solver(plugin)
    _set_cost(qp, np.diag([10.0, 1.0]), np.array([3.0, -2.0]))
    qp.set_rows([(1.0, 0.0, -1.0, 1.0), (0.0, 1.0, 0.25, 0.25)])
    res = qp.solve()
    assert res.ok
    np.testing.assert_allclose(res.x, (1.0, 0.25), atol=1e-9)


@pytest.mark.parametrize("plugin", PLUGINS)
def test_unused_rows_do_not_constrain(plugin: str) -> None:
    qp = _solver(plugin)
    _set_cost(qp, np.eye(2), np.zeros(2))
    qp.set_rows(
        [
            (1.0, 0.0, 1.0, math.inf),
            (0.0, 1.0, 1.0, math.inf),
            (1.0, 1.0, 3.0, math.inf),
            (1.0, -1.0, -0.5, 0.5),
        ]
    )
    res = qp.solve()
    assert res.ok
    np.testing.assert_allclose(res.x, (1.5, 1.5), atol=1e-9)
    qp.set_rows([(1.0, 0.0, -10.0, 10.0)])  # the three rows left over become inactive
    res = qp.solve()
    assert res.ok
    np.testing.assert_allclose(res.x, (0.0, 0.0), atol=1e-9)
    qp.set_rows([])
    assert qp.solve().ok
    qp.set_rows([(1.0, 0.0, 1.0, math.inf)] * N_ROWS)  # all rows used, then cleared
    qp.clear_rows()
    np.testing.assert_allclose(qp.solve().x, (0.0, 0.0), atol=1e-9)


@pytest.mark.parametrize("plugin", PLUGINS)
def test_row_count_is_checked(plugin: str) -> None:
    qp = _solver(plugin)
    with pytest.raises(ValueError, match="exceed"):
        qp.set_rows([(1.0, 0.0, 0.0, 1.0)] * (N_ROWS + 1))
    with pytest.raises(ValueError):
        DenseQp(n_rows=0, plugin=plugin)


@pytest.mark.parametrize("plugin", PLUGINS)
def test_reuse_after_fewer_rows(plugin: str) -> None:
    """Regression (a reused qpOASES instance answered (1.5, −0.5) to the third problem):
    min ‖z‖² under x ≥ 1, y ≥ 1; then under x ≥ 1 alone; then under x + y ≥ 1, x − y ≥ 1,
    whose optimum is (1, 0) (both rows active, KKT multipliers ½, ½ ≥ 0)."""
    qp = DenseQp(n_rows=2, plugin=plugin)
    problems = [
        ([(1.0, 0.0, 1.0, math.inf), (0.0, 1.0, 1.0, math.inf)], (1.0, 1.0)),
        ([(1.0, 0.0, 1.0, math.inf)], (1.0, 0.0)),
        ([(1.0, 1.0, 1.0, math.inf), (1.0, -1.0, 1.0, math.inf)], (1.0, 0.0)),
    ]
    _set_cost(qp, np.eye(2), np.zeros(2))
    for rows, want in problems:
        qp.set_rows(rows)
        res = qp.solve()
        assert res.ok
        np.testing.assert_allclose(res.x, want, atol=1e-9)

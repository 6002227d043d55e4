"""One small dense QP, built once with CasADi and called every tick.

    minimise  ½ xᵀ H x + gᵀ x   subject to   lba ≤ A x ≤ uba

CasADi's per-argument conversion dominates a problem this small (a keyword call costs more than
the solve itself), so the solver is wrapped in a :class:`casadi.Function` of ONE packed parameter
vector and evaluated through CasADi's buffer interface: the packed vector and the output vector
are numpy arrays whose memory CasADi reads and writes in place. A call is then a few µs.

The solver's own status is not trusted (several conic plugins return garbage silently on an
infeasible problem): the wrapped function also returns the worst row residual
``min(A x − lba, uba − A x)`` of the returned point, and :meth:`DenseQp.solve` accepts the
solution only if it is finite and feasible to ``feasibility_tol``.

Packed layout: ``[H11, H12, H22 (n = 2 only) | g (n) | A column-major (m·n) | lba (m) | uba (m)]``.
Unused rows are left with A = 0, lba = −inf, uba = +inf.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

DEFAULT_PLUGIN = "daqp"
# Conic plugins this wrapper is verified with. qpOASES is not among them: reused through the
# buffer interface it returned the previous problem's answer after a failed solve, and a
# feasible but non-optimal point after a problem with fewer active rows
# (tests/unit/agent/test_qp.py).
SUPPORTED_PLUGINS = ("daqp",)
# A returned point may violate a row by this much and still count as feasible. daqp's own primal
# tolerance is 1e-6, and its answers on the narrow |z_n| ≤ |v| ω_max band near rest come back
# violating it by up to ~1e-6; 1e-5 (m/s² for the limit rows, m²/s² for the barrier rows) is
# negligible over a 20 ms tick and still rejects the garbage of a failed solve.
FEASIBILITY_TOL = 1e-5


@dataclass(frozen=True)
class QpResult:
    x: tuple[float, float]  # the solution; meaningless when not ok
    ok: bool  # finite and feasible to the tolerance
    residual: float  # worst row residual (≥ −tol when ok)
    solve_us: float  # wall time of the CasADi call


class DenseQp:
    """A two-variable QP with ``n_rows`` general constraints (built once)."""

    N_VARS = 2

    def __init__(
        self, *, n_rows: int, plugin: str = DEFAULT_PLUGIN, feasibility_tol: float = FEASIBILITY_TOL
    ) -> None:
        if n_rows < 1:
            raise ValueError(f"n_rows must be ≥ 1, got {n_rows}")
        if plugin not in SUPPORTED_PLUGINS:
            raise ValueError(
                f"QP plugin {plugin!r} is not supported (use one of {SUPPORTED_PLUGINS})"
            )
        n, m = self.N_VARS, n_rows
        self.n_rows = m
        self.feasibility_tol = feasibility_tol
        options: dict[str, Any] = {"error_on_fail": False}
        solver = ca.conic(
            "cbf_qp", plugin, {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(m, n)}, options
        )
        self._o_g = 3
        self._o_a = self._o_g + n
        self._o_lba = self._o_a + m * n
        self._o_uba = self._o_lba + m
        size = self._o_uba + m
        P = ca.MX.sym("p", size)
        H = ca.vertcat(ca.horzcat(P[0], P[1]), ca.horzcat(P[1], P[2]))
        g = P[self._o_g : self._o_a]
        A = ca.reshape(P[self._o_a : self._o_lba], m, n)
        lba = P[self._o_lba : self._o_uba]
        uba = P[self._o_uba :]
        sol = solver(h=H, g=g, a=A, lba=lba, uba=uba, lbx=-ca.inf, ubx=ca.inf)
        Ax = ca.mtimes(A, sol["x"])
        residual = ca.fmin(ca.mmin(Ax - lba), ca.mmin(uba - Ax))
        self._function = ca.Function("packed_qp", [P], [ca.vertcat(sol["x"], residual)])
        # Buffers CasADi reads and writes in place (kept alive as attributes).
        self.params = np.zeros(size)
        self._out = np.zeros(n + 1)
        # CasADi's stubs disagree with its typemap (which takes a memoryview alone): Any here.
        buffer: Any
        buffer, self._trigger = self._function.buffer()
        params: Any = self.params
        out: Any = self._out
        self._buffer = buffer
        buffer.set_arg(0, memoryview(params))
        buffer.set_res(0, memoryview(out))
        self._used = 0
        self.clear_rows()

    # --- write the problem into the packed vector, then call solve -------------------------
    def clear_rows(self) -> None:
        """Make every row inactive (A = 0, −inf ≤ · ≤ inf)."""
        self.params[self._o_a : self._o_lba] = 0.0
        self.params[self._o_lba : self._o_uba] = -np.inf
        self.params[self._o_uba :] = np.inf
        self._used = 0

    def set_rows(self, rows: list[tuple[float, float, float, float]]) -> None:
        """Write rows ``lo ≤ a₀ x₀ + a₁ x₁ ≤ hi`` given as (a₀, a₁, lo, hi); the rows left
        over from the previous problem become inactive."""
        if len(rows) > self.n_rows:
            raise ValueError(f"{len(rows)} rows exceed the {self.n_rows} the QP was built for")
        prm, m, oa, ol, ou = self.params, self.n_rows, self._o_a, self._o_lba, self._o_uba
        for i, (a0, a1, lo, hi) in enumerate(rows):
            prm[oa + i] = a0
            prm[oa + m + i] = a1
            prm[ol + i] = lo
            prm[ou + i] = hi
        for i in range(len(rows), self._used):
            prm[oa + i] = 0.0
            prm[oa + m + i] = 0.0
            prm[ol + i] = -math.inf
            prm[ou + i] = math.inf
        self._used = len(rows)

    def set_cost(self, h11: float, h12: float, h22: float, g0: float, g1: float) -> None:
        """½ xᵀ H x + gᵀ x with H = [[h11, h12], [h12, h22]]."""
        prm, og = self.params, self._o_g
        prm[0] = h11
        prm[1] = h12
        prm[2] = h22
        prm[og] = g0
        prm[og + 1] = g1

    def solve(self) -> QpResult:
        self._out.fill(math.nan)  # a solver that fails without writing leaves NaN: not ok
        t0 = time.perf_counter_ns()
        self._trigger()
        solve_us = (time.perf_counter_ns() - t0) * 1e-3
        out = self._out.tolist()
        x0, x1, residual = out[0], out[1], out[2]
        ok = math.isfinite(x0) and math.isfinite(x1) and residual >= -self.feasibility_tol
        return QpResult(x=(x0, x1), ok=ok, residual=residual, solve_us=solve_us)

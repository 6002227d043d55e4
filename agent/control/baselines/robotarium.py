"""Baseline ``robotarium``: decentralized safety barrier certificates for single integrators.

Wang, Ames & Egerstedt, "Safety barrier certificates for collision-free multirobot systems",
IEEE T-RO 33(3), 2017, in the per-robot (decentralized) form the Robotarium runs: each robot
solves its own QP over the velocity u of its projected point p_l = p + l e (see
:mod:`~agent.control.baselines.unicycle`), then maps u to (v, ω). Implemented from the paper's
math; no code is taken from the Robotarium's simulator.

**Barrier.** For robot i and neighbour j (centre p_j, from its ``Peer`` message)::

    Δ = p_l − p_j,      h_ij = ‖Δ‖² − D²,      D = r_i + r_j + margin + l.

D includes l so that the certificate protects the centres: by the triangle inequality
‖p − p_j‖ ≥ ‖p_l − p_j‖ − ‖p_l − p‖ = ‖Δ‖ − l, so h_ij ≥ 0 gives ‖p − p_j‖ ≥ r_i + r_j + margin.
(The neighbour's projected point is not on the wire — a Peer carries its centre and centre
velocity — so the neighbour enters by its centre; l is paid once, on the ego side.)

**Pair condition.** The certificate is the extended class-K condition with the Robotarium's cubic
α(h) = γ h³ (γ = 100, its published default):

    ḣ_ij = 2 Δᵀ (u_i − ṗ_j) ≥ −γ h_ij³.

**Reciprocal half split, relative to the current velocities.** Write u_i = u_i⁰ + δ_i and
ṗ_j = v_j + δ_j, where u_i⁰ = ṗ_l now (from the robot's own odometry: v e + l ω e⊥) and v_j is
the neighbour's centre velocity from its Peer message; δ_i, δ_j are the changes the two robots
make this tick. The condition reads 2Δᵀ(δ_i − δ_j) ≥ −γh³ − 2Δᵀ(u_i⁰ − v_j). Each robot takes
half of it, 2Δᵀδ_i ≥ −½ (γh³ + 2Δᵀ(u_i⁰ − v_j)); substituting δ_i = u_i − u_i⁰ gives the row
this module enforces::

    −2 Δᵀ u  ≤  (γ/2) h_ij³  −  Δᵀ (u_i⁰ + v_j).                                   (R)

Robot j enforces the mirror image (Δ → −Δ, i ↔ j); the two add up to the full pair condition
exactly, whatever the current velocities. With everyone at rest (R) is the Robotarium's own
decentralized row −2Δᵀu ≤ (γ/2) h³; the velocity term only makes the split relative to the
current motion (a follower may keep pace with a leader that moves away, as in ORCA's reciprocity)
instead of relative to standing still.

The halves add up exactly when the two robots certify the same function. Here robot j certifies
h_ji (its projected point, our centre), which equals h_ij head-on and differs by O(l) otherwise.
What covers the difference — and a neighbour that does not take its half at all — is that u_i⁰
is measured: with a = −Δᵀu/‖Δ‖ the approach speeds and c = γh³/(2‖Δ‖), (R) is
a_i ≤ c/2 + (a_i⁰ − a_j)/2, so against a neighbour holding a_j the allowed a_i converges
geometrically (by half each tick) to the full-responsibility value c − a_j.

**Full responsibility** for what does not cooperate: a neighbour whose messages stopped (its
robot was stopped by the world's watchdog) and the arena walls (a wall is the static point at the
foot of the perpendicular from p_l, h = d² − (r + margin + l)²)::

    −2 Δᵀ u  ≤  γ h³ − 2 Δᵀ v_j.

**QP.** ``min ‖u − u_nom‖²`` subject to the rows above and the realizable box (eᵀu within the
speed and acceleration limits, |e⊥ᵀu| ≤ l ω_max), solved by :class:`~agent.control.qp.DenseQp`
(CasADi + daqp, built once). The box replaces the Robotarium's magnitude limit ‖u‖ ≤ u_max,
which it enforces by scaling u after the QP and then saturating (v, ω): scaling breaks a row
whose right-hand side is negative, saturating breaks any row. Inside the box the map to the
unicycle is exact. An infeasible QP is not repaired: the robot brakes and the failure is counted.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from agent.control.baselines.unicycle import (
    Arena,
    Neighbour,
    Vec2,
    VelocityBox,
    wall_distances,
)
from agent.control.qp import DenseQp
from swarm.config.baselines import RobotariumConfig

ACTIVE_SLACK_M2PS = 1e-6  # a row counts as active when its slack is below this (m²/s)
N_WALLS = 4


class BarrierRow(NamedTuple):
    """One certificate row ``a · u ≥ b`` (world frame) and its barrier value."""

    ax: float
    ay: float
    b: float
    h: float  # m²


def pair_rows(
    *,
    p_l: Vec2,
    u_now: Vec2,
    neighbours: Sequence[Neighbour],
    projection_distance_m: float,
    gain_per_m4_s: float,
) -> list[BarrierRow]:
    """Row (R) of the module docstring for each cooperating neighbour, the full-responsibility
    row for each silent one, as ``2Δᵀu ≥ b``."""
    rows = []
    for q in neighbours:
        dx, dy = p_l[0] - q.x_m, p_l[1] - q.y_m
        dist = q.distance_m + projection_distance_m
        h = dx * dx + dy * dy - dist * dist
        if q.cooperative:
            b = (
                -0.5 * gain_per_m4_s * h**3
                + dx * (u_now[0] + q.vx_mps)
                + dy * (u_now[1] + q.vy_mps)
            )
        else:
            b = -gain_per_m4_s * h**3 + 2.0 * (dx * q.vx_mps + dy * q.vy_mps)
        rows.append(BarrierRow(2.0 * dx, 2.0 * dy, b, h))
    return rows


def wall_rows(
    *, p_l: Vec2, arena: Arena, clearance_m: float, gain_per_m4_s: float
) -> list[BarrierRow]:
    """Full-responsibility rows for the four arena walls; ``clearance_m`` = r + margin + l.

    The wall point closest to p_l is p_l − d n (n the inward normal), so Δ = d n and the row
    2 d nᵀ u ≥ −γ h³ with h = d² − clearance².
    """
    rows = []
    for (nx, ny), d in wall_distances(p_l, arena):
        h = d * d - clearance_m * clearance_m
        rows.append(BarrierRow(2.0 * d * nx, 2.0 * d * ny, -gain_per_m4_s * h**3, h))
    return rows


class CertificateResult(NamedTuple):
    u: Vec2  # the certified velocity of p_l (meaningless when not ok)
    ok: bool  # the QP solved and its answer passed the feasibility check
    min_h: float  # smallest barrier value among the rows (NaN when none)
    n_rows: int  # barrier rows (neighbours + walls)
    n_active: int  # barrier rows holding with equality at the solution
    solve_us: float


class BarrierCertificate:
    """One robot's certificate QP, built once (2 box rows + neighbours + 4 walls)."""

    def __init__(self, *, config: RobotariumConfig, max_neighbors: int, plugin: str = "daqp"):
        self.config = config
        self.max_neighbors = max_neighbors
        self._qp = DenseQp(n_rows=2 + max_neighbors + N_WALLS, plugin=plugin)

    def solve(
        self,
        *,
        theta_rad: float,
        p_l: Vec2,
        u_now: Vec2,
        u_nom: Vec2,
        box: VelocityBox,
        neighbours: Sequence[Neighbour],
        arena: Arena | None,
        wall_clearance_m: float,
    ) -> CertificateResult:
        """``min ‖u − u_nom‖²`` over the box and the rows; ``neighbours`` beyond
        ``max_neighbors`` are ignored (pass them closest first)."""
        cfg, qp = self.config, self._qp
        gamma = cfg.barrier_gain_per_m4_s
        barrier = pair_rows(
            p_l=p_l,
            u_now=u_now,
            neighbours=neighbours[: self.max_neighbors],
            projection_distance_m=cfg.projection_distance_m,
            gain_per_m4_s=gamma,
        )
        if arena is not None:
            barrier += wall_rows(
                p_l=p_l, arena=arena, clearance_m=wall_clearance_m, gain_per_m4_s=gamma
            )
        c, s = math.cos(theta_rad), math.sin(theta_rad)
        rows = [
            (c, s, box.forward_min_mps, box.forward_max_mps),
            (-s, c, -box.lateral_max_mps, box.lateral_max_mps),
        ]
        rows += [(r.ax, r.ay, r.b, math.inf) for r in barrier]
        qp.set_cost(2.0, 0.0, 2.0, -2.0 * u_nom[0], -2.0 * u_nom[1])  # ‖u − u_nom‖² + const
        qp.set_rows(rows)
        res = qp.solve()
        u = res.x
        n_active = (
            sum(1 for r in barrier if r.ax * u[0] + r.ay * u[1] - r.b < ACTIVE_SLACK_M2PS)
            if res.ok
            else 0
        )
        min_h = min((r.h for r in barrier), default=math.nan)
        return CertificateResult(u, res.ok, min_h, len(barrier), n_active, res.solve_us)

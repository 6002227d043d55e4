"""Mode ``brake``: the relative-degree-one CBF-QP over u = (v, ω) (lab 2.1) on the closest
static scan point of each angular sector: ḣ ≥ −γ h along the unicycle, h = ‖p − o‖² − D².

Every cluster of the scan that is not wall is tracked (agent.control.perception.obstacles); a
moving one gets the velocity-aware row ḣ = 2 (p − o)·(ṗ − ȯ) ≥ −γ h on its closest point,
moved on with the tracked ȯ between scans, the velocity's uncertainty in the demand
(agent.control.barriers.moving_point_row; docs/theory/brake.md).

An infeasible solve (an obstacle closing faster than the robot can retreat) gives the speed that
violates the rows least, without turning — backing away rather than stopping in its path — and
is counted in the state and flagged in the diagnostics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from agent.control.barriers import least_violating, moving_point_row
from agent.control.perception.obstacles import (
    OBSTACLE_PARAMS,
    MovingObstacle,
    ObstacleState,
    update_obstacles,
)
from agent.control.pipeline import (
    NO_TURN,
    ROW_ACTIVE_SLACK,
    ControlSetup,
    Diagnostics,
    ModeState,
    Observation,
    applied_along_track,
    command_from_z,
    goal_hold,
    held_input,
    make_cmd,
    nominal_input,
    period,
)
from agent.control.qp import DenseQp
from agent.control.tracking import clip_to_limits
from swarm.messages import Cmd, Odom, QpStatus

# Moving obstacles that get a row, the closest first (more are left to their static points'
# absence: beyond the closest few, a walker is far from being the binding row).
MOVING_ROWS_MAX = 6
# A moving obstacle is kept clear of together with where it will be this far ahead: its
# segment swept along its velocity (docs/theory/brake.md, "Moving obstacles").
SWEEP_S = 1.5

_EMPTY2 = np.zeros((0, 2))


@dataclass(frozen=True)
class BrakeState(ModeState):
    """Mode brake's state: the common part and the obstacle tracks of the scans so far."""

    obstacles: ObstacleState = field(default_factory=ObstacleState)

    @property
    def scan_points_world(self) -> np.ndarray:
        """(K, 2) the last scan's returns in the world frame, static ones first."""
        moving = [m.points_world for m in self.obstacles.moving]
        if not moving:
            return self.obstacles.static_points_world
        return np.concatenate([self.obstacles.static_points_world, *moving])


def least_violating_speed(rows: list[tuple[float, float]], v_max_mps: float) -> float:
    """The speed in [−v_max, v_max] that maximizes the smallest slack a·v − b of the rows
    (a, b): where no speed satisfies every ḣ ≥ −γh (an obstacle closing faster than the robot
    can retreat), the one that violates them least — backing away, not stopping in its path
    (:func:`~agent.control.barriers.least_violating`)."""
    return least_violating(rows, -v_max_mps, v_max_mps)


def moving_rows(
    moving: tuple[MovingObstacle, ...],
    odom: Odom,
    *,
    distance_m: float,
    gamma_per_s: float,
    v_max_mps: float,
    sweep_s: float = SWEEP_S,
    rows_max: int = MOVING_ROWS_MAX,
) -> list[tuple[float, float, float]]:
    """(a, b, h) of ``a · v ≥ b`` for the closest ``rows_max`` moving obstacles: each one's
    segment moved on at its tracked velocity from its scan to ``odom``'s time and swept along
    it for ``sweep_s``; the swept set's point closest to the robot (which translates at the
    obstacle's velocity) gets the row of :func:`~agent.control.barriers.moving_point_row`."""
    p = np.array([odom.x_m, odom.y_m])
    p_xy = (odom.x_m, odom.y_m)
    heading = (math.cos(odom.theta_rad), math.sin(odom.theta_rad))
    found = []
    for m in moving:
        v_o = np.array(m.v_mps)
        pts = m.points_world + v_o * max(odom.t_s - m.t_s, 0.0)
        speed2 = float(v_o @ v_o)
        # Each point's sweep is the segment [q, q + v_o·sweep_s]: its point closest to p.
        ahead = np.clip((p - pts) @ v_o / speed2, 0.0, sweep_s) if speed2 > 0.0 else 0.0
        swept = pts + np.multiply.outer(ahead, v_o) if speed2 > 0.0 else pts
        rel = swept - p
        d2 = np.einsum("ki,ki->k", rel, rel)
        i = int(np.argmin(d2))
        found.append((float(d2[i]), (float(swept[i, 0]), float(swept[i, 1])), m))
    found.sort(key=lambda item: item[0])
    return [
        moving_point_row(
            p_xy,
            heading,
            q,
            v_o=m.v_mps,
            v_cov=m.v_cov,
            distance_m=distance_m,
            gamma_per_s=gamma_per_s,
            sigmas=OBSTACLE_PARAMS.moving_sigmas,
            v_max_mps=v_max_mps,
        )
        for _, q, m in found[:rows_max]
    ]


def sector_closest(pts_world: np.ndarray, odom: Odom, n_sectors: int) -> np.ndarray:
    """The closest point of the last scan in each of ``n_sectors`` equal sectors."""
    if len(pts_world) == 0:
        return _EMPTY2
    rel = pts_world - np.array([odom.x_m, odom.y_m])
    d2 = np.einsum("ki,ki->k", rel, rel)
    n = n_sectors
    sector = ((np.arctan2(rel[:, 1], rel[:, 0]) + math.pi) * (n / (2 * math.pi))).astype(int)
    sector = np.minimum(sector, n - 1)
    order = np.lexsort((d2, sector))
    first = np.ones(len(order), dtype=bool)
    first[1:] = sector[order][1:] != sector[order][:-1]
    return pts_world[order[first]]


class BrakeMode:
    def __init__(self, setup: ControlSetup) -> None:
        self.setup = setup
        self.qp = DenseQp(
            n_rows=2 + setup.config.brake_sectors + MOVING_ROWS_MAX, plugin=setup.qp_plugin
        )

    def initial_state(self) -> BrakeState:
        return BrakeState()

    def step(self, state: BrakeState, obs: Observation) -> tuple[Cmd, BrakeState, Diagnostics]:
        setup, odom, qp = self.setup, obs.odom, self.qp
        cfg, rob = setup.config, setup.robot
        dt = period(setup, state, odom)
        holding = goal_hold(setup, state, odom)
        z_track = held_input(setup, odom, dt) if holding else nominal_input(setup, odom, dt)
        obstacles = state.obstacles
        if obs.scan is not None:
            obstacles = update_obstacles(obstacles, obs.scan, obs.scan_pose, setup.perception)
        theta, v = odom.theta_rad, odom.v_mps
        z = clip_to_limits(z_track, theta_rad=theta, v_mps=v, dt_s=dt, limits=rob.limits)
        hint = NO_TURN if holding else z_track
        v_nom, w_nom = command_from_z(setup, z, odom, dt, heading_hint=hint)
        qp.set_cost(2.0, 0.0, 2.0, -2.0 * v_nom, -2.0 * w_nom)  # ‖u − u_nom‖²
        v_max, w_max = rob.limits.v_max_mps, rob.limits.omega_max_radps
        c, s = math.cos(theta), math.sin(theta)
        dist2 = (rob.radius_m + rob.safety_margin_m) ** 2
        barrier = []
        # A moving obstacle's own returns stay static rows too: its velocity-aware row guards
        # against what it will do, these against its tracked velocity being wrong (another
        # brake robot, seen as moving, is then braked against as the mutual rows of two brake
        # robots keep apart; circle10 in mode brake: a collision without them).
        static = obstacles.static_points_world
        if obstacles.moving:
            static = np.concatenate([static, *(m.points_world for m in obstacles.moving)])
        for ox, oy in sector_closest(static, odom, cfg.brake_sectors).tolist():
            dx, dy = odom.x_m - ox, odom.y_m - oy
            h = dx * dx + dy * dy - dist2
            # ḣ = 2 dᵀ (cos θ, sin θ) v for a static point: the row is linear in v only.
            barrier.append((2.0 * (dx * c + dy * s), 0.0, -cfg.brake_gamma_per_s * h, h))
        for a_v, b, h in moving_rows(
            obstacles.moving,
            odom,
            distance_m=rob.radius_m + rob.safety_margin_m,
            gamma_per_s=cfg.brake_gamma_per_s,
            v_max_mps=v_max,
        ):
            barrier.append((a_v, 0.0, b, h))
        qp.set_rows(
            [(1.0, 0.0, -v_max, v_max), (0.0, 1.0, -w_max, w_max)]
            + [(a0, a1, b, math.inf) for a0, a1, b, _ in barrier]
        )
        res = qp.solve()
        failures = state.qp_failures
        if res.ok:
            v_cmd, w_cmd = res.x
            n_active = sum(1 for a0, _, b, _ in barrier if a0 * v_cmd - b < ROW_ACTIVE_SLACK)
            status = QpStatus.OK
        else:  # counted as a fallback; the least-violating speed, no turn
            v_cmd = least_violating_speed([(a0, b) for a0, _, b, _ in barrier], v_max)
            w_cmd, n_active = 0.0, 0
            status = QpStatus.INFEASIBLE
            failures += 1
        z_applied = applied_along_track(odom, v_cmd, dt)
        min_h = min((row[3] for row in barrier), default=math.nan)
        diag = Diagnostics(
            status, res.solve_us, min_h, len(barrier), n_active, z_track, z_applied, (0.0, 0.0)
        )
        new_state = state.advanced(
            z_applied=z_applied,
            qp_failures=failures,
            t_s=odom.t_s,
            obstacles=obstacles,
            holding=holding,
        )
        return make_cmd(odom, v_cmd, w_cmd), new_state, diag

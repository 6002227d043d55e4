"""Modes ``state`` and ``vision``: the deadlock-resolving CBF-QP over z (lab 1.3).

Cost (z − z_nom)ᵀ Q (z − z_nom) with Q diagonal in the body frame (steering cheaper than
braking), z_nom = z_track + the keep-right bias (symmetry.py); one second-order row per
obstacle disc, four rows per arena wall, and the actuator bounds as rows. The two modes differ
only in where the discs come from (an :class:`ObstacleSource`):

* ``state``   :class:`PeerObstacles`: one disc per neighbour from its ``Peer`` message
              (reciprocal half share).
* ``vision``  :class:`ScanObstacles`: only the robot's own scan, through perception: every
              tracked robot predicted to now, the closest moving obstacles (every other
              cluster that moves: agent.control.perception.obstacles) and the closest static
              points.

An infeasible solve is never silent: it brakes, is counted in the state and flagged in the
diagnostics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from agent.control.barriers import (
    SLOW_GAP_MPS,
    Disc,
    Row,
    contact_guard,
    least_violating,
    pair_row,
    recovery_bound,
    responsibility_share,
    wall_rows,
)
from agent.control.perception import (
    PerceptionState,
    ScanRejected,
    predict_discs,
)
from agent.control.perception import initial_state as perception_initial_state
from agent.control.perception import update as perception_update
from agent.control.perception.obstacles import (
    ObstacleState,
    predict_moving_discs,
    update_obstacles,
)
from agent.control.pipeline import (
    NO_TURN,
    ROW_ACTIVE_SLACK,
    ControlSetup,
    Diagnostics,
    ModeState,
    Observation,
    Vec2,
    brake_z,
    command_from_z,
    goal_hold,
    held_input,
    make_cmd,
    nominal_input,
    period,
    predicted_peers,
)
from agent.control.qp import DenseQp, QpResult
from agent.control.symmetry import escape_input, keep_right_bias, still_ring
from agent.control.tracking import turn_in_place_rate, z_bounds
from swarm.geometry import vector_to_body, vector_to_world
from swarm.messages import Cmd, Odom, QpStatus, Scan

# The free answer replaces z_nom as the turn's aim only when it leaves z_nom's line by more than
# this (sine of the angle): along the line it changes nothing but rounding, and an exactly
# symmetric face-off must stay exactly symmetric (docs/theory/deadlock.md).
HINT_SIN = 1e-3
N_WALL_ROWS = 4
# Mode vision: moving obstacles that get a row, the closest first (as mode brake's
# MOVING_ROWS_MAX: beyond the closest few, a walker is far from being the binding row).
VISION_MOVING_ROWS = 4
QpRow = tuple[float, float, float, float]  # lo ≤ (a0, a1) · z ≤ hi


@dataclass(frozen=True)
class VisionState(ModeState):
    """Mode vision's state: the common part and what perception keeps between scans."""

    perception: PerceptionState = field(default_factory=perception_initial_state)
    rejected_scans: int = 0  # scans perception refused (counted, never acted on)
    obstacles: ObstacleState = field(default_factory=ObstacleState)  # what is not a robot


# What a source finds each tick: (discs, points, changes). Discs are other robots (the
# keep-right rule and a barrier row each), points obstacles that are not robots, static or
# moving (a barrier row each), changes the source's part of the next state. A plain tuple:
# built every step.
Obstacles = tuple[list[Disc], list[Disc], dict[str, Any]]


class ObstacleSource(Protocol):
    extra_rows: int  # QP rows beyond the neighbours, the walls and the box

    def initial_state(self) -> ModeState: ...

    def obstacles(self, state: Any, obs: Observation) -> Obstacles: ...


_NO_CHANGES: dict[str, Any] = {}  # read only (unpacked into ModeState.advanced)


class PeerObstacles:
    """Mode state: the neighbours' ``Peer`` messages."""

    extra_rows = 0

    def __init__(self, setup: ControlSetup) -> None:
        self.setup = setup

    def initial_state(self) -> ModeState:
        return ModeState()

    def obstacles(self, state: ModeState, obs: Observation) -> Obstacles:
        """Neighbour discs (:func:`~agent.control.pipeline.predicted_peers`), each with its
        responsibility share (:func:`agent.control.barriers.responsibility_share`)."""
        setup, odom = self.setup, obs.odom
        slow_self = setup.config.slow_mps
        slow_peer = slow_self + setup.robot.limits.accel_max_mps2 * setup.dt_s + SLOW_GAP_MPS
        ego_speed = abs(odom.v_mps)
        discs = []
        for p in predicted_peers(setup, odom, obs.peers):
            q = p.peer
            vx, vy, ax, ay = (0.0,) * 4 if p.silent else (q.vx_mps, q.vy_mps, q.ax_mps2, q.ay_mps2)
            share = responsibility_share(
                ego_slow=ego_speed < slow_self, other_slow=math.hypot(vx, vy) < slow_peer
            )
            discs.append(Disc(p.x_m, p.y_m, vx, vy, ax, ay, p.distance_m, share))
        return discs, [], _NO_CHANGES


class ScanObstacles:
    """Mode vision: only this robot's own scan and odometry, through perception."""

    def __init__(self, setup: ControlSetup) -> None:
        self.setup = setup
        self.extra_rows = setup.config.vision_static_points + VISION_MOVING_ROWS
        self._warm_up()

    def _warm_up(self) -> None:
        """Run perception once on an empty scan: its compiled kernels load (or compile, the
        first time on a machine) here, at start-up, not inside the first control tick. The scan
        is a decoded one, as the wire delivers it: numba specialises a kernel on its arguments'
        types, and a read-only array is another type (one compilation more, in the first tick)."""
        empty = Scan(
            t_s=0.0,
            tick=0,
            angle_min_rad=0.0,
            angle_increment_rad=2 * math.pi / 360,
            range_min_m=0.12,
            range_max_m=3.5,
            ranges_m=np.full(360, np.inf, dtype=np.float32),
        )
        empty = Scan.decode(empty.encode())
        odom = Odom(t_s=0.0, tick=0, x_m=0.0, y_m=0.0, theta_rad=0.0, v_mps=0.0, omega_radps=0.0)
        warm, _ = perception_update(perception_initial_state(), empty, odom, self.setup.perception)
        update_obstacles(
            ObstacleState(), empty, odom, self.setup.perception, claimed=warm.robot_segments
        )
        rob = self.setup.robot
        predict_discs(
            warm,
            0.0,
            ego_radius_m=rob.radius_m,
            safety_margin_m=rob.safety_margin_m,
            config=self.setup.perception,
        )

    def initial_state(self) -> VisionState:
        return VisionState()

    def obstacles(self, state: VisionState, obs: Observation) -> Obstacles:
        """Fold a new scan into the robot tracks and into the obstacle tracks (which leave the
        robots to the robot tracks); then the discs the QP must respect — every tracked robot
        predicted to now (full responsibility, margin inflated by its uncertainty), the closest
        moving obstacles likewise (with their own radius, and their velocity's uncertainty in
        the margin) and the closest static points (walls, posts, anything standing) as
        standing discs of radius 0."""
        setup, odom = self.setup, obs.odom
        rob, cfg = setup.robot, setup.config
        perception, rejected = state.perception, state.rejected_scans
        obstacles = state.obstacles
        if obs.scan is not None:
            try:
                perception, _ = perception_update(
                    perception, obs.scan, obs.scan_pose, setup.perception
                )
            except ScanRejected:
                rejected += 1
            else:
                obstacles = update_obstacles(
                    obstacles,
                    obs.scan,
                    obs.scan_pose,
                    setup.perception,
                    claimed=perception.robot_segments,
                    arena=setup.arena,
                )
        r, margin, pcfg = rob.radius_m, rob.safety_margin_m, setup.perception
        p = (odom.x_m, odom.y_m)
        discs = nearest_discs(
            predict_discs(
                perception, odom.t_s, ego_radius_m=r, safety_margin_m=margin, config=pcfg
            ),
            p,
            cfg.max_neighbors,
        )
        moving = predict_moving_discs(
            obstacles, odom.t_s, ego_radius_m=r, safety_margin_m=margin, config=pcfg
        )
        points = sorted(moving, key=lambda d: surface_gap(d, p))[:VISION_MOVING_ROWS]
        pts = obstacles.static_points_world
        if len(pts):
            d2 = (pts[:, 0] - p[0]) ** 2 + (pts[:, 1] - p[1]) ** 2
            near = np.argsort(d2, kind="stable")[: cfg.vision_static_points]
            points += [
                Disc(float(x), float(y), 0.0, 0.0, 0.0, 0.0, r + margin, 1.0)
                for x, y in pts[near].tolist()
            ]
        changes = {"perception": perception, "rejected_scans": rejected, "obstacles": obstacles}
        return discs, points, changes


def surface_gap(d: Disc, p: Vec2) -> float:
    """How far ``p`` is from the edge of disc ``d``: centre distance less the barrier distance."""
    return math.hypot(d.x_m - p[0], d.y_m - p[1]) - d.distance_m


def nearest_discs(discs: list[Disc], p: Vec2, n: int) -> list[Disc]:
    """The ``n`` discs whose surfaces are nearest ``p`` (:func:`surface_gap`), in their own
    order: a crowd has more robot tracks than the QP has rows, and the ones that matter are the
    near ones (18 robots on 4.30 m: a neighbour 0.35 m away was left out for tracks a metre
    off, and the robots collided). When all fit nothing changes, not even the rows' order
    (which the solver's rounding can see)."""
    if len(discs) <= n:
        return discs
    gap = [surface_gap(d, p) for d in discs]
    keep = sorted(sorted(range(len(discs)), key=gap.__getitem__)[:n])
    return [discs[k] for k in keep]


def _meets(rows: list[QpRow], z: Vec2) -> bool:
    """Whether ``z`` satisfies every row lo ≤ a·z ≤ hi exactly."""
    z0, z1 = z
    return all(lo <= ax * z0 + ay * z1 <= hi for ax, ay, lo, hi in rows)


def qp_rows(
    barrier: list[Row], *, heading: Vec2, box: tuple[float, float, float, float]
) -> list[QpRow]:
    """The QP's rows: the box (z_t from lo to hi, z_n from zn_lo to zn_hi) in the body
    frame of ``heading`` = (cos θ, sin θ), then one row per barrier."""
    (c, s), (lo, hi, zn_lo, zn_hi) = heading, box
    rows = [(c, s, lo, hi), (-s, c, zn_lo, zn_hi)]
    for row in barrier:
        ax, ay, b, h, _ = row
        if h < 0.0:  # outside the safe set: bound the demand by the box's best a · z
            at, an = ax * c + ay * s, -ax * s + ay * c
            b = recovery_bound(row, at * (hi if at > 0 else lo) + an * (zn_hi if an > 0 else zn_lo))
        rows.append((ax, ay, b, math.inf))
    return rows


class CbfMode:
    """The CBF-QP over z against the discs of ``source``; the QP is built once here."""

    def __init__(self, setup: ControlSetup, source: ObstacleSource) -> None:
        self.setup = setup
        self.source = source
        n_rows = 2 + setup.config.max_neighbors + source.extra_rows + N_WALL_ROWS
        self.qp = DenseQp(n_rows=n_rows, plugin=setup.qp_plugin)
        self._side_cone_rad = math.radians(setup.config.keep_right_side_cone_deg)

    def initial_state(self) -> ModeState:
        return self.source.initial_state()

    def step(self, state: ModeState, obs: Observation) -> tuple[Cmd, ModeState, Diagnostics]:
        setup, odom = self.setup, obs.odom
        dt = period(setup, state, odom)
        holding = goal_hold(setup, state, odom)
        z_track = held_input(setup, odom, dt) if holding else nominal_input(setup, odom, dt)
        discs, points, changes = self.source.obstacles(state, obs)
        cfg, rob = setup.config, setup.robot
        theta, v = odom.theta_rad, odom.v_mps
        c, s = math.cos(theta), math.sin(theta)
        p = (odom.x_m, odom.y_m)
        bias = (0.0, 0.0) if holding else self._bias(p, odom.t_s, discs)
        z_nom = (z_track[0] + bias[0], z_track[1] + bias[1])
        still_s, escape_until_s = self._still_ring(state, odom, discs, holding, dt)
        if odom.t_s < escape_until_s:
            z_nom = escape_input(
                p=p, goal=setup.trajectory.goal_m, accel_mps2=cfg.keep_right_accel_mps2
            )
        self._set_cost(z_nom, heading=(c, s))
        lo, hi, zn_max = z_bounds(v_mps=v, dt_s=dt, limits=rob.limits)
        barrier = self._barrier(p, (v * c, v * s), discs, points)
        min_h = min((row.h for row in barrier), default=math.nan)
        hint, zn_lo, zn_hi = z_nom, -zn_max, zn_max
        if abs(v) < cfg.v_singular_mps:
            hint = self._turn_aim(barrier, z_nom, heading=(c, s), box=(lo, hi))
            if holding and hint == z_nom:  # no neighbour to make way for: no turn at all
                hint = NO_TURN
            # Below the singular speed the robot turns in place (tracking.py) and the lateral
            # acceleration it really produces is v·ω_turn: pin z_n to it, so the QP predicts
            # exactly the motion that will be commanded.
            zn_lo = zn_hi = v * turn_in_place_rate(
                heading_hint=hint,
                theta_rad=theta,
                heading_gain_per_s=cfg.heading_gain_per_s,
                omega_max_radps=rob.limits.omega_max_radps,
            )
        rows = qp_rows(barrier, heading=(c, s), box=(lo, hi, zn_lo, zn_hi))
        self.qp.set_rows(rows)
        res = self.qp.solve()
        if not res.ok and min_h < 0.0:
            res = self._recover(rows, barrier)
        if res.ok:
            z = res.x
            z0, z1 = z
            n_active = sum(
                1 for ax, ay, b, _ in rows[2:] if ax * z0 + ay * z1 - b < ROW_ACTIVE_SLACK
            )
            status, failures = QpStatus.OK, state.qp_failures
        else:
            z, n_active = self._fallback(rows, len(discs), points, odom, dt, box=(lo, hi)), 0
            status, failures = QpStatus.INFEASIBLE, state.qp_failures + 1
        v_cmd, w_cmd = command_from_z(setup, z, odom, dt, heading_hint=hint)
        if min_h < 0.0 and cfg.contact_guard:  # inside a margin
            z, v_cmd = self._guarded(z, v_cmd, odom, barrier, dt)
        diag = Diagnostics(status, res.solve_us, min_h, len(barrier), n_active, z_track, z, bias)
        new_state = state.advanced(
            z_applied=z,
            qp_failures=failures,
            t_s=odom.t_s,
            holding=holding,
            still_s=still_s,
            escape_until_s=escape_until_s,
            **changes,
        )
        return make_cmd(odom, v_cmd, w_cmd), new_state, diag

    def _fallback(
        self,
        rows: list[QpRow],
        n_robots: int,
        points: list[Disc],
        odom: Odom,
        dt: float,
        *,
        box: Vec2,
    ) -> Vec2:
        """An infeasible QP's input. Against robots and standing things: brake (brake_z).
        With something moving among the obstacles: the acceleration along the heading that
        violates the rows least (:func:`~agent.control.barriers.least_violating`) — braking
        in a walker's path is what lets it walk into the robot; backing or driving away is
        what a unicycle can do (docs/theory/vision.md, section 6) — among the accelerations
        that leave every robot's row (the first ``n_robots`` barrier rows) no worse than
        braking would: in a crowd the unrestricted maximum drove robots into each other
        (18 robots on 2.55 m). Other rows stay free: held to braking's slack too, a robot
        between a post and a walker could no longer get out of the walker's way."""
        brake = brake_z(self.setup, odom, dt)
        if not any(d.vx_mps or d.vy_mps for d in points):
            return brake
        c, s = math.cos(odom.theta_rad), math.sin(odom.theta_rad)
        # Each row scaled by 1/|a|: its slack in m/s² along its own normal, so that no row
        # counts more for being farther away (|a| = 2 |p − o|).
        along = [
            ((ax * c + ay * s) / n, b / n, k < n_robots)
            for k, (ax, ay, b, _) in enumerate(rows[2:])
            if (n := math.hypot(ax, ay)) > 0.0
        ]
        lo, hi = box
        zb = brake[0] * c + brake[1] * s  # braking's z_t (z is along the heading)
        for a, b, robot in along:  # a robot's row: a·x − b ≥ min(a·zb − b, 0), holding zb
            floor = b + min(a * zb - b, 0.0)
            if robot and a > 0.0:
                lo = max(lo, floor / a)
            elif robot and a < 0.0:
                hi = min(hi, floor / a)
        lo, hi = min(lo, zb), max(hi, zb)  # rounding: braking itself always qualifies
        zt = least_violating([(a, b) for a, b, _ in along], lo, hi)
        return (zt * c, zt * s)

    def _still_ring(
        self, state: ModeState, odom: Odom, discs: list[Disc], holding: bool, dt: float
    ) -> tuple[float, float]:
        """(time stood in a still ring, end of the escape): a robot that has stood in one
        (symmetry.still_ring) for ``escape_after_s`` escapes for ``escape_for_s``."""
        cfg, t = self.setup.config, odom.t_s
        escape_until_s = state.escape_until_s
        if holding or t < escape_until_s:
            return 0.0, escape_until_s
        p = (odom.x_m, odom.y_m)
        if not still_ring(
            p=p, v_mps=odom.v_mps, discs=discs, slow_mps=cfg.slow_mps, near_m=cfg.escape_near_m
        ):
            return 0.0, escape_until_s
        still_s = state.still_s + dt
        if still_s >= cfg.escape_after_s:
            return 0.0, t + cfg.escape_for_s
        return still_s, escape_until_s

    def _bias(self, p: Vec2, t_s: float, discs: list[Disc]) -> Vec2:
        """The keep-right bias (symmetry.py) towards the preferred velocity."""
        cfg, cruise = self.setup.config, self.setup.trajectory.cruise_mps
        v_pref = self._preferred_velocity(p, t_s)
        return keep_right_bias(
            p=p,
            v_pref=v_pref,
            urgency=min(1.0, math.hypot(*v_pref) / cruise) if cruise > 0 else 0.0,
            discs=discs,
            accel_mps2=cfg.keep_right_accel_mps2,
            horizon_s=cfg.keep_right_horizon_s,
            clearance_m=cfg.keep_right_clearance_m,
            side_miss_m=cfg.keep_right_side_miss_m,
            side_cone_rad=self._side_cone_rad,
        )

    def _preferred_velocity(self, p: Vec2, t_s: float) -> Vec2:
        """Where the robot wants to go: at cruise speed towards its reference point one horizon
        ahead (the goal once the reference has ended), slowing down within a metre of it."""
        traj = self.setup.trajectory
        target = traj.sample(t_s + self.setup.config.keep_right_horizon_s)[0]
        dx, dy = target[0] - p[0], target[1] - p[1]
        dist = math.hypot(dx, dy)
        if dist < 1e-9:
            return 0.0, 0.0
        k = min(traj.cruise_mps, traj.cruise_mps * dist) / dist
        return dx * k, dy * k

    def _set_cost(self, z_nom: Vec2, *, heading: Vec2) -> None:
        """Cost (z − z_nom)ᵀ Q (z − z_nom) = ½ zᵀ(2Q)z − (2Q z_nom)ᵀ z + const."""
        c, s = heading
        qt, qn = self.setup.config.q_tangent, self.setup.config.q_normal
        q11, q12, q22 = qt * c * c + qn * s * s, (qt - qn) * c * s, qt * s * s + qn * c * c
        self.qp.set_cost(
            2 * q11,
            2 * q12,
            2 * q22,
            -2 * (q11 * z_nom[0] + q12 * z_nom[1]),
            -2 * (q12 * z_nom[0] + q22 * z_nom[1]),
        )

    def _barrier(self, p: Vec2, vw: Vec2, discs: list[Disc], points: list[Disc]) -> list[Row]:
        """One row per disc and point, then the arena walls."""
        cfg, rob, arena = self.setup.config, self.setup.robot, self.setup.arena
        barrier = [pair_row(p, vw, d, cfg.k1_per_s, cfg.k2_per_s2) for d in (*discs, *points)]
        if arena is not None:
            barrier += wall_rows(
                p,
                vw,
                arena_min_m=arena[0],
                arena_max_m=arena[1],
                clearance_m=rob.radius_m + rob.safety_margin_m,
                k1_per_s=cfg.k1_per_s,
                k2_per_s2=cfg.k2_per_s2,
            )
        return barrier

    def _turn_aim(
        self, barrier: list[Row], z_nom: Vec2, *, heading: Vec2, box: tuple[float, float]
    ) -> Vec2:
        """What a robot below the singular speed turns towards. It turns towards z_nom or away
        from it (to back up) — which, already facing along z_nom's line with a neighbour in
        the way, is no turn at all, for good (a deadlock on random layouts). So it aims at
        what the QP would answer a robot free to accelerate sideways: along the barrier."""
        a = self.setup.robot.limits.accel_max_mps2
        free_rows = qp_rows(barrier, heading=heading, box=(box[0], box[1], -a, a))
        # z_nom is the cost's minimum: when it meets every row it is the free answer, on
        # its own line, and there is nothing to solve (a robot parked at its goal).
        if _meets(free_rows, z_nom):
            return z_nom
        self.qp.set_rows(free_rows)
        free = self.qp.solve()
        if free.ok:
            fx, fy = float(free.x[0]), float(free.x[1])
            off_line = abs(z_nom[0] * fy - z_nom[1] * fx)  # |z_nom × free|
            if off_line > HINT_SIN * math.hypot(fx, fy) * math.hypot(*z_nom):
                return (fx, fy)
        return z_nom

    def _recover(self, rows: list[QpRow], barrier: list[Row]) -> QpResult:
        """Jointly infeasible inside a margin (a robot pressed from several sides): solve again
        with the weakest acceptable demand on the intruded rows — the intrusions stop deepening
        — before giving up and braking. Everyone at rest satisfies it with z = 0, so a jam of
        stopped robots can still turn and creep out of it instead of freezing."""
        for i, row in enumerate(barrier, start=2):
            if row.h < 0.0:
                rows[i] = (row.ax, row.ay, row.b_floor, math.inf)
        self.qp.set_rows(rows)
        return self.qp.solve()

    def _guarded(
        self, z: Vec2, v_cmd: float, odom: Odom, barrier: list[Row], dt: float
    ) -> tuple[Vec2, float]:
        """The contact guard on v inside a margin; when it changes v, the z that will really
        be applied (for the Peer) changes with it."""
        theta, v = odom.theta_rad, odom.v_mps
        heading = (math.cos(theta), math.sin(theta))
        dv = self.setup.robot.limits.accel_max_mps2 * dt
        v_guarded = contact_guard(v_cmd, heading=heading, v_mps=v, rows=barrier, dv=dv)
        if v_guarded == v_cmd:
            return z, v_cmd
        return vector_to_world(
            ((v_guarded - v) / dt, vector_to_body(z, theta)[1]), theta
        ), v_guarded

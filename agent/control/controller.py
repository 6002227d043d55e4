"""One robot's controller: ``step(state, obs) -> (cmd, state, diagnostics)``, pure.

Pipeline in every mode (DESIGN.md): reference (p_d, ṗ_d, p̈_d) → z_track → z_safe (CBF-QP) →
w = A(q̃)⁻¹ z → v integrated from w₁, ω = w₂ → actuator limits → Cmd.

* ``tracking``  z_safe = z_track projected onto the actuator bounds; no safety filter.
* ``state``     the deadlock-resolving CBF-QP over z (lab 1.3): cost (z − z_nom)ᵀ Q (z − z_nom)
                with Q diagonal in the body frame (steering cheaper than braking), z_nom =
                z_track + the keep-right bias (symmetry.py), one second-order row per neighbour
                from its ``Peer`` message (reciprocal half share), four rows per arena wall, and
                the actuator bounds as rows.
* ``brake``     the relative-degree-one CBF-QP over u = (v, ω) (lab 2.1) on the closest scan
                point of each angular sector: ḣ ≥ −γ h along the unicycle, h = ‖p − o‖² − D².
* ``robotarium``, ``orca``  baselines from the literature, for comparison only
                (agent/control/baselines/): no trajectory and no z; a single-integrator velocity
                of the point ahead of the robot, from its neighbours' ``Peer`` messages, mapped
                to (v, ω) by the near-identity diffeomorphism.

The CasADi QP is built once in ``__init__`` and called every tick. An infeasible or failed solve
is never silent: it returns the braking fallback, is counted in the state and flagged in the
diagnostics. Nothing here reads a clock except the solve-time diagnostics (the QP's; ORCA's
linear programs').
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from agent.control.barriers import (
    SLOW_GAP_MPS,
    Disc,
    Row,
    contact_guard,
    pair_row,
    recovery_bound,
    responsibility_share,
    wall_rows,
)
from agent.control.baselines.orca import orca_step
from agent.control.baselines.robotarium import BarrierCertificate
from agent.control.baselines.unicycle import (
    Neighbour,
    braking_command,
    go_to_goal,
    projected_point,
    saturate,
    si_to_unicycle,
    unicycle_to_si,
    velocity_box,
)
from agent.control.perception import (
    PerceptionState,
    ScanRejected,
    predict_discs,
    static_points,
)
from agent.control.perception import initial_state as perception_initial_state
from agent.control.perception import update as perception_update
from agent.control.qp import DenseQp
from agent.control.symmetry import keep_right_bias
from agent.control.tracking import (
    Limits,
    TrackingGains,
    clip_to_limits,
    homing_accel,
    to_body,
    to_world,
    tracking_accel,
    turn_in_place_rate,
    z_bounds,
    z_to_command,
)
from agent.control.trajectory import Trajectory
from swarm.config.baselines import OrcaConfig, RobotariumConfig
from swarm.config.control import ControlConfig
from swarm.config.perception import PerceptionConfig
from swarm.messages import Cmd, Odom, Peer, QpStatus, Scan, assemble

Vec2 = tuple[float, float]
CONTROLLER_MODES = ("tracking", "state", "vision", "brake", "robotarium", "orca")
BASELINE_MODES = ("robotarium", "orca")  # from the literature, for comparison only
SCAN_MODES = ("vision", "brake")  # modes that read the robot's own scan
PEER_MODES = ("state", "robotarium", "orca")  # read the neighbours' Peer messages
MAX_PERIOD_S = 0.25  # longest interval one command is integrated over (see Controller.period)
ACTIVE_TOL = 1e-6  # a row counts as active when its slack is below this (units of the row)
# The free answer replaces z_nom as the turn's aim only when it leaves z_nom's line by more than
# this (sine of the angle): along the line it changes nothing but rounding, and an exactly
# symmetric face-off must stay exactly symmetric (docs/theory/deadlock.md).
HINT_SIN = 1e-3
_EMPTY2 = np.zeros((0, 2))


def uses_peers(mode: str) -> bool:
    """Whether an agent in ``mode`` reads its neighbours' ``Peer`` messages — and so must
    subscribe to them and publish its own (:meth:`Controller.peer_message`) every tick."""
    if mode not in CONTROLLER_MODES:
        raise ValueError(f"mode {mode!r} has no controller (available: {CONTROLLER_MODES})")
    return mode in PEER_MODES


STALE_AFTER_S = 1e-9  # a Peer older than one period by more than this is stale (rounding)


def stale_peer_margin_m(
    *, age_s: float, period_s: float, speed_mps: float, accel_max_mps2: float
) -> float:
    """How far a neighbour may be from where its Peer message, predicted at constant velocity,
    puts it — added to the pair distance.

    A Peer one control period old (lockstep, a swarm keeping up) needs nothing: the pairwise
    condition is split half-and-half for exactly that. An older one (an overloaded or stalled
    neighbour, answering only every few ticks) may have been stopped by the world meanwhile
    (``hold_max_s``, the watchdog: off by at most speed · s) or have accelerated or turned
    (at most ½ a_max s²), s = age − period.
    """
    s = age_s - period_s
    if s <= STALE_AFTER_S:  # one period (up to rounding of the tick times): the nominal case
        return 0.0
    return max(speed_mps * s, 0.5 * accel_max_mps2 * s * s)


def uses_scan(mode: str) -> bool:
    """Whether an agent in ``mode`` reads its own LIDAR scan (vision, brake). The others do not
    subscribe to it: a scan nobody subscribes to is never forwarded to them."""
    if mode not in CONTROLLER_MODES:
        raise ValueError(f"mode {mode!r} has no controller (available: {CONTROLLER_MODES})")
    return mode in SCAN_MODES


def _meets(rows: list[tuple[float, float, float, float]], z: Vec2) -> bool:
    """Whether ``z`` satisfies every row lo ≤ a·z ≤ hi of :meth:`Controller._rows` exactly."""
    z0, z1 = z
    return all(lo <= ax * z0 + ay * z1 <= hi for ax, ay, lo, hi in rows)


class _PredictedPeer(NamedTuple):
    """A neighbour's Peer predicted to now (:meth:`Controller._predicted_peers`)."""

    d2: float  # squared distance from the ego, m²
    x_m: float
    y_m: float
    distance_m: float  # the pair distance, stale-Peer margin included
    silent: bool  # older than peer_timeout_s: its robot stands
    peer: Peer


@dataclass(frozen=True)
class Observation:
    """What the robot knows at one tick: its own odometry, its own latest scan (if one arrived
    this tick) and, in the modes of :func:`uses_peers`, its neighbours' ``Peer`` messages."""

    odom: Odom
    scan: Scan | None = None
    peers: Sequence[Peer] = ()


@dataclass(frozen=True)
class AgentState:
    """The controller's explicit state between ticks."""

    def advanced(self, *, z_applied: Vec2, qp_failures: int, t_s: float) -> AgentState:
        """The state after one step. Hot path: a copy of this state's fields with four of them
        changed, without the frozen ``__init__`` (0.8 µs against 2.9: swarm.messages.assemble)."""
        fields_ = dict(self.__dict__)
        fields_.update(
            z_applied=z_applied, qp_failures=qp_failures, steps=self.steps + 1, last_t_s=t_s
        )
        return assemble(AgentState, fields_)

    scan_points_world: np.ndarray = field(default_factory=lambda: _EMPTY2)  # (K, 2) brake's scan
    z_applied: Vec2 = (0.0, 0.0)  # the z the last step applied (Peer accel)
    qp_failures: int = 0  # infeasible or failed solves (each applied the braking fallback)
    steps: int = 0
    last_t_s: float | None = None  # sim time of the previous step (its odometry stamp)
    perception: PerceptionState = field(default_factory=perception_initial_state)  # vision
    rejected_scans: int = 0  # scans perception refused (counted, never acted on)
    lp_relaxations: int = 0  # mode orca: ticks the 3-D program chose u (half-planes conflicted)


class Diagnostics(NamedTuple):  # a NamedTuple: built every step, 0.3 µs against a dataclass's 2.6
    qp_status: QpStatus
    qp_us: float  # NaN when no QP ran
    min_h: float  # smallest barrier value among the rows (NaN when none)
    n_constraints: int  # barrier rows in the QP
    n_active: int  # barrier rows holding with equality at the solution
    z_track: Vec2
    z_safe: Vec2
    bias: Vec2


@dataclass(frozen=True)
class RobotModel:
    """What the controller knows about its own robot."""

    robot_id: int
    radius_m: float
    safety_margin_m: float
    limits: Limits


class Controller:
    def __init__(
        self,
        *,
        mode: str,
        robot: RobotModel,
        trajectory: Trajectory,
        dt_s: float,
        config: ControlConfig | None = None,
        arena_min_m: Sequence[float] | None = None,
        arena_max_m: Sequence[float] | None = None,
        qp_plugin: str = "daqp",
        robotarium: RobotariumConfig | None = None,
        orca: OrcaConfig | None = None,
        perception: PerceptionConfig | None = None,
    ) -> None:
        if mode not in CONTROLLER_MODES:
            raise ValueError(f"mode {mode!r} has no controller (available: {CONTROLLER_MODES})")
        self.mode = mode
        self.robot = robot
        self.trajectory = trajectory
        self.dt_s = dt_s
        self.config = config or ControlConfig()
        self.gains = TrackingGains.from_poles(
            omega_n_radps=self.config.tracking_omega_n_radps, zeta=self.config.tracking_zeta
        )
        self.arena: tuple[Vec2, Vec2] | None = None
        if arena_min_m is not None and arena_max_m is not None:
            self.arena = (
                (float(arena_min_m[0]), float(arena_min_m[1])),
                (float(arena_max_m[0]), float(arena_max_m[1])),
            )
        self._qp: DenseQp | None = None
        self.perception = perception or PerceptionConfig(robot_radius_m=robot.radius_m)
        if mode == "state":
            self._qp = DenseQp(n_rows=2 + self.config.max_neighbors + 4, plugin=qp_plugin)
        elif mode == "vision":
            rows = 2 + self.config.max_neighbors + self.config.vision_static_points + 4
            self._qp = DenseQp(n_rows=rows, plugin=qp_plugin)
            self._warm_up_perception()
        elif mode == "brake":
            self._qp = DenseQp(n_rows=2 + self.config.brake_sectors, plugin=qp_plugin)
        self.robotarium = robotarium or RobotariumConfig()
        self.orca = orca or OrcaConfig()
        self._certificate: BarrierCertificate | None = None
        self._is_baseline = mode in BASELINE_MODES
        baseline = self.orca if mode == "orca" else self.robotarium
        self._projection_m = baseline.projection_distance_m
        self._goal_gain_per_s = baseline.goal_gain_per_s
        if mode == "robotarium":
            self._certificate = BarrierCertificate(
                config=self.robotarium, max_neighbors=self.config.max_neighbors, plugin=qp_plugin
            )

    def _warm_up_perception(self) -> None:
        """Run perception once on an empty scan: its compiled kernels load (or compile, the
        first time on a machine) here, at start-up, not inside the first control tick."""
        empty = Scan(
            t_s=0.0,
            tick=0,
            angle_min_rad=0.0,
            angle_increment_rad=2 * math.pi / 360,
            range_min_m=0.12,
            range_max_m=3.5,
            ranges_m=np.full(360, np.inf, dtype=np.float32),
        )
        odom = Odom(t_s=0.0, tick=0, x_m=0.0, y_m=0.0, theta_rad=0.0, v_mps=0.0, omega_radps=0.0)
        warm, _ = perception_update(perception_initial_state(), empty, odom, self.perception)
        predict_discs(
            warm,
            0.0,
            ego_radius_m=self.robot.radius_m,
            safety_margin_m=self.robot.safety_margin_m,
            config=self.perception,
        )

    def initial_state(self) -> AgentState:
        return AgentState()

    # ------------------------------------------------------------------------------------------
    def period(self, state: AgentState, odom: Odom) -> float:
        """The integration step of the dynamic extension: the time since the previous command.

        In lockstep every tick is answered and this is the control period. In realtime an agent
        that falls behind (a loaded machine) answers only every few ticks and each command then
        stands for longer; integrating v over the real interval keeps the acceleration the QP
        chose — braking included — instead of dividing it by the number of missed ticks.
        """
        if state.last_t_s is None:
            return self.dt_s
        elapsed = odom.t_s - state.last_t_s
        return min(max(elapsed, self.dt_s), MAX_PERIOD_S) if elapsed > 0 else self.dt_s

    def step(self, state: AgentState, obs: Observation) -> tuple[Cmd, AgentState, Diagnostics]:
        if self._is_baseline:
            return self._step_baseline(state, obs.odom, obs.peers)
        odom = obs.odom
        dt = self.period(state, odom)
        theta, v = odom.theta_rad, odom.v_mps
        c, s = math.cos(theta), math.sin(theta)
        p = (odom.x_m, odom.y_m)
        v_world = (v * c, v * s)
        z_track = self._nominal(p, v_world, odom.t_s, dt)
        if self.mode == "brake":
            # Only brake reads the scan as world points; vision folds it into its own tracks
            # (converting it here as well cost mode vision ~30 µs a scan for nothing).
            if obs.scan is not None:
                state = replace(state, scan_points_world=self._scan_to_world(obs.scan, odom))
            return self._step_brake(state, odom, z_track=z_track, dt=dt)
        if self.mode == "tracking":
            z = clip_to_limits(z_track, theta_rad=theta, v_mps=v, dt_s=dt, limits=self.robot.limits)
            diag = Diagnostics(QpStatus.NO_QP, math.nan, math.nan, 0, 0, z_track, z, (0.0, 0.0))
            return self._finish(state, odom, z=z, hint=z_track, diag=diag, dt=dt)
        points: list[Disc] = []
        if self.mode == "vision":
            state, discs, points = self._perceive(state, odom, obs.scan)
        else:
            discs = self._neighbours(odom, obs.peers)
        return self._step_state(state, odom, discs=discs, points=points, z_track=z_track, dt=dt)

    def _nominal(self, p: Vec2, v_world: Vec2, t_s: float, dt: float) -> Vec2:
        """z_track: the tracking law along the reference, the homing law once it has ended
        (tracking.homing_accel: a robot held up goes home at speed, not on the PD's tail)."""
        traj, cfg = self.trajectory, self.config
        if t_s >= traj.end_s:
            return homing_accel(
                p=p,
                v_world=v_world,
                goal=traj.goal_m,
                speed_mps=cfg.homing_speed_fraction * self.robot.limits.v_max_mps,
                gain_per_s=cfg.homing_gain_per_s,
                dt_s=dt,
                feedback_max_mps2=cfg.tracking_feedback_max_mps2,
            )
        p_d, v_d, a_d = traj.sample(t_s)
        return tracking_accel(
            p=p,
            v_world=v_world,
            p_d=p_d,
            v_d=v_d,
            a_d=a_d,
            gains=self.gains,
            feedback_max_mps2=cfg.tracking_feedback_max_mps2,
        )

    # --- mode state: second-order CBF-QP over z ----------------------------------------------
    def _step_state(
        self,
        state: AgentState,
        odom: Odom,
        *,
        discs: list[Disc],
        points: list[Disc],
        z_track: Vec2,
        dt: float,
    ) -> tuple[Cmd, AgentState, Diagnostics]:
        """``discs``: other robots (the keep-right rule and a barrier row each); ``points``:
        static obstacles (a barrier row each)."""
        cfg, rob, qp = self.config, self.robot, self._qp
        assert qp is not None
        theta, v = odom.theta_rad, odom.v_mps
        c, s = math.cos(theta), math.sin(theta)
        p = (odom.x_m, odom.y_m)
        vw = (v * c, v * s)
        v_pref = self._preferred_velocity(p, odom.t_s)
        cruise = self.trajectory.cruise_mps
        bias = keep_right_bias(
            p=p,
            v_pref=v_pref,
            urgency=min(1.0, math.hypot(*v_pref) / cruise) if cruise > 0 else 0.0,
            discs=discs,
            accel_mps2=cfg.keep_right_accel_mps2,
            horizon_s=cfg.keep_right_horizon_s,
            clearance_m=cfg.keep_right_clearance_m,
            side_miss_m=cfg.keep_right_side_miss_m,
            side_cone_rad=math.radians(cfg.keep_right_side_cone_deg),
        )
        z_nom = (z_track[0] + bias[0], z_track[1] + bias[1])
        # Cost (z − z_nom)ᵀ Q (z − z_nom) = ½ zᵀ(2Q)z − (2Q z_nom)ᵀ z + const.
        qt, qn = cfg.q_tangent, cfg.q_normal
        q11, q12, q22 = qt * c * c + qn * s * s, (qt - qn) * c * s, qt * s * s + qn * c * c
        qp.set_cost(
            2 * q11,
            2 * q12,
            2 * q22,
            -2 * (q11 * z_nom[0] + q12 * z_nom[1]),
            -2 * (q12 * z_nom[0] + q22 * z_nom[1]),
        )
        lo, hi, zn_max = z_bounds(v_mps=v, dt_s=dt, limits=rob.limits)
        barrier = [pair_row(p, vw, d, cfg.k1_per_s, cfg.k2_per_s2) for d in (*discs, *points)]
        if self.arena is not None:
            barrier += wall_rows(
                p,
                vw,
                arena_min_m=self.arena[0],
                arena_max_m=self.arena[1],
                clearance_m=rob.radius_m + rob.safety_margin_m,
                k1_per_s=cfg.k1_per_s,
                k2_per_s2=cfg.k2_per_s2,
            )
        min_h = min((row.h for row in barrier), default=math.nan)
        hint = z_nom
        if abs(v) < cfg.v_singular_mps:
            # Below the singular speed the robot turns in place (tracking.py) and the lateral
            # acceleration it really produces is v·ω_turn: pin z_n to it, so the QP predicts
            # exactly the motion that will be commanded. It turns towards z_nom or away from
            # it (to back up) — which, already facing along z_nom's line with a neighbour in
            # the way, is no turn at all, for good (a deadlock on random layouts). So it aims
            # at what the QP would answer a robot free to accelerate sideways: along the
            # barrier.
            a = rob.limits.accel_max_mps2
            free_rows = self._rows(barrier, heading=(c, s), box=(lo, hi, -a, a))
            # z_nom is the cost's minimum: when it meets every row it is the free answer, on
            # its own line, and there is nothing to solve (a robot parked at its goal).
            if not _meets(free_rows, z_nom):
                qp.set_rows(free_rows)
                free = qp.solve()
                if free.ok:
                    fx, fy = float(free.x[0]), float(free.x[1])
                    off_line = abs(z_nom[0] * fy - z_nom[1] * fx)  # |z_nom × free|
                    if off_line > HINT_SIN * math.hypot(fx, fy) * math.hypot(*z_nom):
                        hint = (fx, fy)
            zn_lo = zn_hi = v * turn_in_place_rate(
                heading_hint=hint,
                theta_rad=theta,
                heading_gain_per_s=cfg.heading_gain_per_s,
                omega_max_radps=rob.limits.omega_max_radps,
            )
        else:
            zn_lo, zn_hi = -zn_max, zn_max
        rows = self._rows(barrier, heading=(c, s), box=(lo, hi, zn_lo, zn_hi))
        qp.set_rows(rows)
        res = qp.solve()
        if not res.ok and min_h < 0.0:
            # Jointly infeasible recovery (a robot pressed from several sides): fall back to the
            # weakest acceptable demand on the intruded rows — the intrusions stop deepening —
            # before giving up and braking. Everyone at rest satisfies it with z = 0, so a jam
            # of stopped robots can still turn and creep out of it instead of freezing.
            for i, row in enumerate(barrier, start=2):
                if row.h < 0.0:
                    rows[i] = (row.ax, row.ay, row.b_floor, math.inf)
            qp.set_rows(rows)
            res = qp.solve()
        if res.ok:
            z = res.x
            z0, z1 = z
            n_active = sum(1 for ax, ay, b, _ in rows[2:] if ax * z0 + ay * z1 - b < ACTIVE_TOL)
            status = QpStatus.OK
            failures = state.qp_failures
        else:
            z = self._brake_z(odom, dt)
            n_active = 0
            status = QpStatus.INFEASIBLE
            failures = state.qp_failures + 1
        v_cmd, w_cmd = self._command(z, odom, dt, heading_hint=hint)
        v_guarded = v_cmd
        if min_h < 0.0 and cfg.contact_guard:  # inside a margin
            v_guarded = contact_guard(
                v_cmd, heading=(c, s), v_mps=v, rows=barrier, dv=rob.limits.accel_max_mps2 * dt
            )
        if v_guarded != v_cmd:  # the acceleration that will really be applied, for the Peer
            z = to_world(((v_guarded - v) / dt, to_body(z, theta)[1]), theta)
            v_cmd = v_guarded
        diag = Diagnostics(status, res.solve_us, min_h, len(barrier), n_active, z_track, z, bias)
        new_state = state.advanced(z_applied=z, qp_failures=failures, t_s=odom.t_s)
        values = {"t_s": odom.t_s, "tick": odom.tick, "v_mps": v_cmd, "omega_radps": w_cmd}
        return assemble(Cmd, values), new_state, diag

    @staticmethod
    def _rows(
        barrier: list[Row], *, heading: Vec2, box: tuple[float, float, float, float]
    ) -> list[tuple[float, float, float, float]]:
        """The QP's rows: the box (z_t from lo to hi, z_n from zn_lo to zn_hi) in the body
        frame of ``heading`` = (cos θ, sin θ), then one row per barrier."""
        (c, s), (lo, hi, zn_lo, zn_hi) = heading, box
        rows = [(c, s, lo, hi), (-s, c, zn_lo, zn_hi)]
        for row in barrier:
            ax, ay, b, h, _ = row
            if h < 0.0:  # outside the safe set: bound the demand by the box's best a · z
                at, an = ax * c + ay * s, -ax * s + ay * c
                b = recovery_bound(
                    row, at * (hi if at > 0 else lo) + an * (zn_hi if an > 0 else zn_lo)
                )
            rows.append((ax, ay, b, math.inf))
        return rows

    def _perceive(
        self, state: AgentState, odom: Odom, scan: Scan | None
    ) -> tuple[AgentState, list[Disc], list[Disc]]:
        """Mode vision: fold a new scan into the tracks, then the discs the QP must respect —
        every tracked robot predicted to now (full responsibility, margin inflated by its
        uncertainty) and the closest static points (walls, other obstacles) as standing discs
        of radius 0. Only this robot's own scan and odometry are used."""
        rob, cfg = self.robot, self.config
        if scan is not None:
            try:
                perception, _ = perception_update(state.perception, scan, odom, self.perception)
                state = replace(state, perception=perception)
            except ScanRejected:
                state = replace(state, rejected_scans=state.rejected_scans + 1)
        discs = predict_discs(
            state.perception,
            odom.t_s,
            ego_radius_m=rob.radius_m,
            safety_margin_m=rob.safety_margin_m,
            config=self.perception,
        )
        discs = discs[: cfg.max_neighbors]
        pts = static_points(state.perception)
        points: list[Disc] = []
        if len(pts):
            d2 = (pts[:, 0] - odom.x_m) ** 2 + (pts[:, 1] - odom.y_m) ** 2
            near = np.argsort(d2, kind="stable")[: cfg.vision_static_points]
            point_dist = rob.radius_m + rob.safety_margin_m
            points = [
                Disc(float(x), float(y), 0.0, 0.0, 0.0, 0.0, point_dist, 1.0)
                for x, y in pts[near].tolist()
            ]
        return state, discs, points

    def _preferred_velocity(self, p: Vec2, t_s: float) -> Vec2:
        """Where the robot wants to go: at cruise speed towards its reference point one horizon
        ahead (the goal once the reference has ended), slowing down within a metre of it."""
        traj = self.trajectory
        target = traj.sample(t_s + self.config.keep_right_horizon_s)[0]
        dx, dy = target[0] - p[0], target[1] - p[1]
        dist = math.hypot(dx, dy)
        if dist < 1e-9:
            return 0.0, 0.0
        k = min(traj.cruise_mps, traj.cruise_mps * dist) / dist
        return dx * k, dy * k

    def _predicted_peers(self, odom: Odom, peers: Sequence[Peer]) -> list[_PredictedPeer]:
        """Every neighbour within the sensing radius, predicted to now at constant velocity,
        closest first, at most ``max_neighbors``, with its pair distance (the stale-Peer
        margin included). A silent one (older than ``peer_timeout_s``: the world's watchdog
        has stopped its robot) is predicted no further than the timeout and stands."""
        me, t, cfg = self.robot, odom.t_s, self.config
        r2_max = cfg.sensing_radius_m**2
        near: list[_PredictedPeer] = []
        for q in peers:
            if q.id == me.robot_id:
                continue
            age = t - q.t_s
            silent = age > cfg.peer_timeout_s
            if silent:
                age = cfg.peer_timeout_s
            x, y = q.x_m + q.vx_mps * age, q.y_m + q.vy_mps * age
            d2 = (x - odom.x_m) ** 2 + (y - odom.y_m) ** 2
            if d2 <= r2_max:
                dist = me.radius_m + q.radius_m + me.safety_margin_m
                if age - self.dt_s > STALE_AFTER_S:  # else the margin is 0: skip the call
                    dist += stale_peer_margin_m(
                        age_s=age,
                        period_s=self.dt_s,
                        speed_mps=math.hypot(q.vx_mps, q.vy_mps),
                        accel_max_mps2=me.limits.accel_max_mps2,
                    )
                near.append(_PredictedPeer(d2, x, y, dist, silent, q))
        near.sort(key=lambda item: item.d2)
        return near[: cfg.max_neighbors]

    def _neighbours(self, odom: Odom, peers: Sequence[Peer]) -> list[Disc]:
        """Neighbour discs (:meth:`_predicted_peers`), each with its responsibility share
        (:func:`agent.control.barriers.responsibility_share`)."""
        slow_self = self.config.slow_mps
        slow_peer = slow_self + self.robot.limits.accel_max_mps2 * self.dt_s + SLOW_GAP_MPS
        ego_speed = abs(odom.v_mps)
        discs = []
        for p in self._predicted_peers(odom, peers):
            q = p.peer
            vx, vy, ax, ay = (0.0,) * 4 if p.silent else (q.vx_mps, q.vy_mps, q.ax_mps2, q.ay_mps2)
            share = responsibility_share(
                ego_slow=ego_speed < slow_self, other_slow=math.hypot(vx, vy) < slow_peer
            )
            discs.append(Disc(p.x_m, p.y_m, vx, vy, ax, ay, p.distance_m, share))
        return discs

    # --- modes robotarium and orca: the baselines ----------------------------------------------
    def _step_baseline(
        self, state: AgentState, odom: Odom, peers: Sequence[Peer]
    ) -> tuple[Cmd, AgentState, Diagnostics]:
        """One step of a baseline: the velocity u of p_l = p + l e from the method (the
        certificate QP, or ORCA's linear programs) within the realizable box, then (v, ω) by the
        near-identity map. An infeasible step brakes and is counted."""
        rob, lim = self.robot, self.robot.limits
        dt = self.period(state, odom)
        theta, v = odom.theta_rad, odom.v_mps
        proj_m, traj = self._projection_m, self.trajectory
        p = (odom.x_m, odom.y_m)
        p_l = projected_point(x_m=p[0], y_m=p[1], theta_rad=theta, distance_m=proj_m)
        u_now = unicycle_to_si(
            v_mps=v, omega_radps=odom.omega_radps, theta_rad=theta, distance_m=proj_m
        )
        u_nom: Vec2 = (0.0, 0.0)
        if odom.t_s >= traj.t0_s:  # the same start time and cruise speed as the trajectory's
            u_nom = go_to_goal(
                p=p,
                goal=traj.goal_m,
                gain_per_s=self._goal_gain_per_s,
                speed_max_mps=self.config.speed_fraction * lim.v_max_mps,
            )
        box = velocity_box(v_mps=v, dt_s=dt, limits=lim, distance_m=proj_m)
        neighbours = self._baseline_neighbours(odom, peers)
        clearance = rob.radius_m + rob.safety_margin_m + proj_m
        relaxations = state.lp_relaxations
        if self._certificate is not None:
            cert = self._certificate.solve(
                theta_rad=theta,
                p_l=p_l,
                u_now=u_now,
                u_nom=u_nom,
                box=box,
                neighbours=neighbours,
                arena=self.arena,
                wall_clearance_m=clearance,
            )
            ok, u, min_h = cert.ok, cert.u, cert.min_h
            n_rows, n_active, solve_us = cert.n_rows, cert.n_active, cert.solve_us
        else:
            t0 = time.perf_counter_ns()
            orca = orca_step(
                config=self.orca,
                theta_rad=theta,
                p_l=p_l,
                u_now=u_now,
                u_pref=u_nom,
                box=box,
                neighbours=neighbours,
                arena=self.arena,
                wall_clearance_m=clearance,
                speed_max_mps=lim.v_max_mps,
                dt_s=dt,
            )
            solve_us = (time.perf_counter_ns() - t0) * 1e-3
            ok, u, min_h = orca.feasible, orca.u, orca.min_h
            n_rows, n_active = orca.n_rows, orca.n_active
            relaxations += int(orca.relaxed)
        failures = state.qp_failures
        if ok:
            v_cmd, w_cmd = saturate(*si_to_unicycle(u, theta_rad=theta, distance_m=proj_m), lim)
            status = QpStatus.OK
        else:
            v_cmd, w_cmd = braking_command(v_mps=v, dt_s=dt, limits=lim)
            status, n_active = QpStatus.INFEASIBLE, 0
            failures += 1
        # Telemetry's z: the along-track accelerations the nominal and the command stand for.
        c, s = math.cos(theta), math.sin(theta)
        a_nom = (c * u_nom[0] + s * u_nom[1] - v) / dt
        a_cmd = (v_cmd - v) / dt
        z_applied = (a_cmd * c, a_cmd * s)
        diag = Diagnostics(
            status, solve_us, min_h, n_rows, n_active, (a_nom * c, a_nom * s), z_applied, (0.0, 0.0)
        )
        new_state = replace(
            state.advanced(z_applied=z_applied, qp_failures=failures, t_s=odom.t_s),
            lp_relaxations=relaxations,
        )
        return Cmd(t_s=odom.t_s, tick=odom.tick, v_mps=v_cmd, omega_radps=w_cmd), new_state, diag

    def _baseline_neighbours(self, odom: Odom, peers: Sequence[Peer]) -> list[Neighbour]:
        """The neighbours a baseline respects (:meth:`_predicted_peers`), a silent one
        standing and not cooperating."""
        out = []
        for p in self._predicted_peers(odom, peers):
            vx, vy = (0.0, 0.0) if p.silent else (p.peer.vx_mps, p.peer.vy_mps)
            out.append(Neighbour(p.x_m, p.y_m, vx, vy, p.distance_m, not p.silent))
        return out

    # --- mode brake: first-order CBF-QP over u = (v, ω) --------------------------------------
    def _step_brake(
        self, state: AgentState, odom: Odom, *, z_track: Vec2, dt: float
    ) -> tuple[Cmd, AgentState, Diagnostics]:
        cfg, rob, qp = self.config, self.robot, self._qp
        assert qp is not None
        theta, v = odom.theta_rad, odom.v_mps
        z = clip_to_limits(z_track, theta_rad=theta, v_mps=v, dt_s=dt, limits=rob.limits)
        v_nom, w_nom = self._command(z, odom, dt, heading_hint=z_track)
        qp.set_cost(2.0, 0.0, 2.0, -2.0 * v_nom, -2.0 * w_nom)  # ‖u − u_nom‖²
        v_max, w_max = rob.limits.v_max_mps, rob.limits.omega_max_radps
        pts = self._sector_closest(state.scan_points_world, odom)
        c, s = math.cos(theta), math.sin(theta)
        dist2 = (rob.radius_m + rob.safety_margin_m) ** 2
        barrier = []
        for ox, oy in pts.tolist():
            dx, dy = odom.x_m - ox, odom.y_m - oy
            h = dx * dx + dy * dy - dist2
            # ḣ = 2 dᵀ (cos θ, sin θ) v for a static point: the row is linear in v only.
            barrier.append((2.0 * (dx * c + dy * s), 0.0, -cfg.brake_gamma_per_s * h, h))
        qp.set_rows(
            [(1.0, 0.0, -v_max, v_max), (0.0, 1.0, -w_max, w_max)]
            + [(a0, a1, b, math.inf) for a0, a1, b, _ in barrier]
        )
        res = qp.solve()
        failures = state.qp_failures
        if res.ok:
            v_cmd, w_cmd = res.x
            n_active = sum(1 for a0, _, b, _ in barrier if a0 * v_cmd - b < ACTIVE_TOL)
            status = QpStatus.OK
        else:
            v_cmd, w_cmd, n_active = 0.0, 0.0, 0
            status = QpStatus.INFEASIBLE
            failures += 1
        # The z actually applied, for telemetry: the along-track change of speed over the tick.
        a = (v_cmd - v) / dt
        z_applied = (a * c, a * s)
        min_h = min((row[3] for row in barrier), default=math.nan)
        diag = Diagnostics(
            status, res.solve_us, min_h, len(barrier), n_active, z_track, z_applied, (0.0, 0.0)
        )
        new_state = replace(
            state,
            z_applied=z_applied,
            qp_failures=failures,
            steps=state.steps + 1,
            last_t_s=odom.t_s,
        )
        cmd = Cmd(t_s=odom.t_s, tick=odom.tick, v_mps=v_cmd, omega_radps=w_cmd)
        return cmd, new_state, diag

    def _sector_closest(self, pts_world: np.ndarray, odom: Odom) -> np.ndarray:
        """The closest point of the last scan in each of ``brake_sectors`` equal sectors."""
        if len(pts_world) == 0:
            return _EMPTY2
        rel = pts_world - np.array([odom.x_m, odom.y_m])
        d2 = np.einsum("ki,ki->k", rel, rel)
        n = self.config.brake_sectors
        sector = ((np.arctan2(rel[:, 1], rel[:, 0]) + math.pi) * (n / (2 * math.pi))).astype(int)
        sector = np.minimum(sector, n - 1)
        order = np.lexsort((d2, sector))
        first = np.ones(len(order), dtype=bool)
        first[1:] = sector[order][1:] != sector[order][:-1]
        return pts_world[order[first]]

    # --- shared pieces ------------------------------------------------------------------------
    @staticmethod
    def _scan_to_world(scan: Scan, odom: Odom) -> np.ndarray:
        """Finite returns of ``scan`` as world points, through world_from_body at the scan's
        pose (the odometry of the same tick)."""
        r = np.asarray(scan.ranges_m, dtype=np.float64)
        i = np.flatnonzero(np.isfinite(r))
        ang = odom.theta_rad + scan.angle_min_rad + scan.angle_increment_rad * i
        return np.column_stack((odom.x_m + r[i] * np.cos(ang), odom.y_m + r[i] * np.sin(ang)))

    def _brake_z(self, odom: Odom, dt: float) -> Vec2:
        """Braking fallback: decelerate along the heading as hard as the limits allow."""
        lo, hi, _ = z_bounds(v_mps=odom.v_mps, dt_s=dt, limits=self.robot.limits)
        zt = min(max(-odom.v_mps / dt, lo), hi)
        return (zt * math.cos(odom.theta_rad), zt * math.sin(odom.theta_rad))

    def _command(self, z: Vec2, odom: Odom, dt: float, *, heading_hint: Vec2) -> Vec2:
        return z_to_command(
            z,
            theta_rad=odom.theta_rad,
            v_mps=odom.v_mps,
            dt_s=dt,
            limits=self.robot.limits,
            heading_hint=heading_hint,
            v_singular_mps=self.config.v_singular_mps,
            heading_gain_per_s=self.config.heading_gain_per_s,
        )

    def _finish(
        self, state: AgentState, odom: Odom, *, z: Vec2, hint: Vec2, diag: Diagnostics, dt: float
    ) -> tuple[Cmd, AgentState, Diagnostics]:
        v_cmd, w_cmd = self._command(z, odom, dt, heading_hint=hint)
        cmd = Cmd(t_s=odom.t_s, tick=odom.tick, v_mps=v_cmd, omega_radps=w_cmd)
        return cmd, state.advanced(z_applied=z, qp_failures=state.qp_failures, t_s=odom.t_s), diag

    def peer_message(self, odom: Odom, state: AgentState) -> Peer:
        """What this robot publishes for its neighbours (the modes of :func:`uses_peers`)."""
        c, s = math.cos(odom.theta_rad), math.sin(odom.theta_rad)
        return Peer(
            t_s=odom.t_s,
            tick=odom.tick,
            id=self.robot.robot_id,
            x_m=odom.x_m,
            y_m=odom.y_m,
            vx_mps=odom.v_mps * c,
            vy_mps=odom.v_mps * s,
            ax_mps2=state.z_applied[0],
            ay_mps2=state.z_applied[1],
            radius_m=self.robot.radius_m,
        )

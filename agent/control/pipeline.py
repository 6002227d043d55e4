"""The pieces every controller mode shares (DESIGN.md's pipeline):

reference (p_d, ṗ_d, p̈_d) → z_track (:func:`nominal_input`) → the mode's safety filter →
w = A(q̃)⁻¹ z, v integrated from w₁, ω = w₂, actuator limits (:func:`command_from_z`) → Cmd
(:func:`make_cmd`); the braking fallback (:func:`brake_z`); what a robot tells its neighbours
(:func:`peer_message`) and what it makes of theirs (:func:`predicted_peers`).

Also the types a mode is written against: what it is built from (:class:`ControlSetup`), what
it observes each tick (:class:`Observation`), its state's common part (:class:`ModeState`, whose
:meth:`~ModeState.advanced` is the one way to build the next state) and its
:class:`Diagnostics`. Pure: nothing here reads a clock or does I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol, Self, TypeVar

from agent.control.odometry import PoseEstimate
from agent.control.tracking import (
    Limits,
    TrackingGains,
    homing_accel,
    tracking_accel,
    z_bounds,
    z_to_command,
)
from agent.control.trajectory import Trajectory
from swarm.config.baselines import OrcaConfig, RobotariumConfig
from swarm.config.control import ControlConfig
from swarm.config.perception import PerceptionConfig
from swarm.config.realism import ERROR_TAIL_PROB, RealismConfig
from swarm.geometry import Vec2
from swarm.messages import Cmd, Odom, Peer, QpStatus, Scan, assemble

Arena = tuple[Vec2, Vec2]  # (min corner, max corner), world frame, m
MAX_PERIOD_S = 0.25  # longest interval one command is integrated over (see :func:`period`)
ROW_ACTIVE_SLACK = 1e-6  # a row counts as active when its slack is below this (units of the row)
STALE_AFTER_S = 1e-9  # a Peer older than one period by more than this is stale (rounding)


@dataclass(frozen=True)
class RobotModel:
    """What the controller knows about its own robot."""

    robot_id: int
    radius_m: float
    safety_margin_m: float  # every barrier's margin beyond contact, robust_margin_m included
    limits: Limits
    robust_margin_m: float = 0.0  # the part of it the stated error bounds add (robust_margin_m)


@dataclass(frozen=True)
class ControlSetup:
    """Everything a mode is built from; each mode reads the parts it needs."""

    robot: RobotModel
    trajectory: Trajectory
    dt_s: float
    config: ControlConfig
    gains: TrackingGains
    arena: Arena | None
    qp_plugin: str
    perception: PerceptionConfig
    robotarium: RobotariumConfig
    orca: OrcaConfig


@dataclass(frozen=True)
class Observation:
    """What the robot knows at one tick: its own odometry, its own latest scan (if one arrived
    this tick) and, in the modes that read peers (swarm.modes), its neighbours' ``Peer``
    messages."""

    odom: Odom
    scan: Scan | None = None
    peers: Sequence[Peer] = ()
    # The odometry the scan was taken with, when the step runs on another one: a compensated
    # step (agent/control/actuation.py) runs on the pose predicted over the latency, but the
    # scan is placed in the world with the pose it was measured at. None: ``odom``.
    scan_odom: Odom | None = None

    @property
    def scan_pose(self) -> Odom:
        """The odometry to place this tick's scan with (perception's "odometry at the scan's
        time")."""
        return self.odom if self.scan_odom is None else self.scan_odom


@dataclass(frozen=True)
class ModeState:
    """The part of a controller's state between ticks that every mode has; a mode's own
    state is a subclass with its fields."""

    z_applied: Vec2 = (0.0, 0.0)  # the z the last step applied (Peer accel)
    qp_failures: int = 0  # infeasible or failed solves (each applied the braking fallback)
    steps: int = 0
    last_t_s: float | None = None  # sim time of the previous step (its odometry stamp)
    faulted: bool = False  # the previous step faulted (:func:`fault_step`)
    # The last commands sent, oldest first, while a known base latency keeps them in flight
    # (agent/control/actuation.py); empty for an ideal base.
    in_flight: tuple[Vec2, ...] = ()
    holding: bool = False  # holding still at the goal (:func:`goal_hold`)
    still_s: float = 0.0  # how long the robot has stood in a still ring (symmetry.still_ring)
    escape_until_s: float = -math.inf  # escaping a still ring until this sim time
    # The odometry filter's last estimate (agent/control/odometry.py); None without a filter.
    pose_estimate: PoseEstimate | None = None

    def advanced(self, *, z_applied: Vec2, qp_failures: int, t_s: float, **changes: Any) -> Self:
        """The state after one step, with the mode's own ``changes``. Hot path: a copy of this
        state's fields without the frozen ``__init__`` (swarm.messages.assemble)."""
        fields_ = dict(self.__dict__)
        fields_.update(
            z_applied=z_applied,
            qp_failures=qp_failures,
            steps=self.steps + 1,
            last_t_s=t_s,
            faulted=False,
        )
        if changes:
            fields_.update(changes)
        return assemble(type(self), fields_)


class Diagnostics(NamedTuple):  # a NamedTuple: built every step, cheaper than a dataclass
    qp_status: QpStatus
    qp_us: float  # NaN when no QP ran
    min_h: float  # smallest barrier value among the rows (NaN when none)
    n_constraints: int  # barrier rows in the QP
    n_active: int  # barrier rows holding with equality at the solution
    z_track: Vec2
    z_safe: Vec2
    bias: Vec2
    # Why the step faulted (a non-finite value or a numeric exception; the braking command was
    # sent instead: :func:`fault_step`), "" when it did not.
    step_fault: str = ""


S = TypeVar("S", bound=ModeState)


class Mode(Protocol[S]):
    """One controller mode: ``step(state, obs) -> (cmd, state, diagnostics)`` over its own
    state, built once from a :class:`ControlSetup` (agent.control.modes registers them)."""

    def initial_state(self) -> S: ...

    def step(self, state: S, obs: Observation) -> tuple[Cmd, S, Diagnostics]: ...


def period(setup: ControlSetup, state: ModeState, odom: Odom) -> float:
    """The integration step of the dynamic extension: the time since the previous command.

    In lockstep every tick is answered and this is the control period. In realtime an agent
    that falls behind (a loaded machine) answers only every few ticks and each command then
    stands for longer; integrating v over the real interval keeps the acceleration the QP
    chose — braking included — instead of dividing it by the number of missed ticks.
    """
    if state.last_t_s is None:
        return setup.dt_s
    elapsed = odom.t_s - state.last_t_s
    return min(max(elapsed, setup.dt_s), MAX_PERIOD_S) if elapsed > 0 else setup.dt_s


def goal_hold(setup: ControlSetup, state: ModeState, odom: Odom) -> bool:
    """Whether the robot holds still at its goal this tick: once its reference has ended and it
    is within ``goal_hold_m`` of the goal, until it is pushed beyond ``goal_release_m``.

    Homing towards a goal it has reached, a robot at rest would turn in place towards a vector
    of millimetres, whose direction odometry noise redraws every tick: it spun at ±ω_max at
    the goal. Holding, its nominal input brakes and it never turns (:func:`held_input`); a
    safety filter may still move it out of a neighbour's way. The hysteresis (2 cm in, 5 cm
    out by default) is ten times the odometry noise of a real base, so noise never toggles it.
    """
    gx, gy = setup.trajectory.goal_m
    d = math.hypot(gx - odom.x_m, gy - odom.y_m)
    if state.holding:
        return d <= setup.config.goal_release_m
    return odom.t_s >= setup.trajectory.end_s and d < setup.config.goal_hold_m


NO_TURN: Vec2 = (0.0, 0.0)  # a heading hint that asks for no turn in place


def held_input(setup: ControlSetup, odom: Odom, dt: float) -> Vec2:
    """z of a robot holding at its goal: brake along the heading to rest (never sideways, so
    it never turns). Its heading hint is :data:`NO_TURN`."""
    return brake_z(setup, odom, dt)


def nominal_input(setup: ControlSetup, odom: Odom, dt: float) -> Vec2:
    """z_track: the tracking law along the reference, the homing law once it has ended
    (tracking.homing_accel: a robot held up goes home at speed, not on the PD's tail)."""
    theta, v = odom.theta_rad, odom.v_mps
    p = (odom.x_m, odom.y_m)
    v_world = (v * math.cos(theta), v * math.sin(theta))
    traj, cfg = setup.trajectory, setup.config
    if odom.t_s >= traj.end_s:
        return homing_accel(
            p=p,
            v_world=v_world,
            goal=traj.goal_m,
            speed_mps=cfg.homing_speed_fraction * setup.robot.limits.v_max_mps,
            gain_per_s=cfg.homing_gain_per_s,
            dt_s=dt,
            feedback_max_mps2=cfg.tracking_feedback_max_mps2,
        )
    p_d, v_d, a_d = traj.sample(odom.t_s)
    return tracking_accel(
        p=p,
        v_world=v_world,
        p_d=p_d,
        v_d=v_d,
        a_d=a_d,
        gains=setup.gains,
        feedback_max_mps2=cfg.tracking_feedback_max_mps2,
    )


def command_from_z(
    setup: ControlSetup, z: Vec2, odom: Odom, dt: float, *, heading_hint: Vec2
) -> Vec2:
    """(v, ω) from z: w = A⁻¹ z, v integrated from w₁, the actuator limits (tracking.py)."""
    return z_to_command(
        z,
        theta_rad=odom.theta_rad,
        v_mps=odom.v_mps,
        dt_s=dt,
        limits=setup.robot.limits,
        heading_hint=heading_hint,
        v_singular_mps=setup.config.v_singular_mps,
        heading_gain_per_s=setup.config.heading_gain_per_s,
    )


def make_cmd(odom: Odom, v_mps: float, omega_radps: float) -> Cmd:
    """The command of the tick of ``odom``. Hot path: no frozen ``__init__`` (assemble)."""
    values = {"t_s": odom.t_s, "tick": odom.tick, "v_mps": v_mps, "omega_radps": omega_radps}
    return assemble(Cmd, values)


def brake_z(setup: ControlSetup, odom: Odom, dt: float) -> Vec2:
    """Braking fallback: decelerate along the heading as hard as the limits allow."""
    zt = _brake_along_track(setup, odom.v_mps, dt)
    return (zt * math.cos(odom.theta_rad), zt * math.sin(odom.theta_rad))


def _brake_along_track(setup: ControlSetup, v_mps: float, dt: float) -> float:
    lo, hi, _ = z_bounds(v_mps=v_mps, dt_s=dt, limits=setup.robot.limits)
    return min(max(-v_mps / dt, lo), hi)


def fault_step(
    setup: ControlSetup, state: S, obs: Observation, why: str, *, initial: S
) -> tuple[Cmd, S, Diagnostics]:
    """The step that replaces a faulted one: the braking command (brake_z's deceleration, no
    turn), the input state advanced — ``initial`` advanced after a second fault in a row, since
    a state that faults twice may itself hold the bad value — and ``why`` in the diagnostics.

    Safe by construction for any odometry: the speed it brakes from is taken within ±v_max
    (a base cannot move faster; a non-finite one counts as 0) and a period that is not a
    positive finite number is the control period; if anything still fails, it stops."""
    odom, lim = obs.odom, setup.robot.limits
    try:
        v = odom.v_mps if odom.v_mps - odom.v_mps == 0.0 else 0.0
        v = min(max(v, -lim.v_max_mps), lim.v_max_mps)
        dt = period(setup, state, odom)
        dt = dt if 0.0 < dt <= MAX_PERIOD_S else setup.dt_s
        zt = _brake_along_track(setup, v, dt)
        v_cmd = v + zt * dt
        c, s = math.cos(odom.theta_rad), math.sin(odom.theta_rad)
        z = (zt * c, zt * s)
        if (v_cmd - v_cmd) + (z[0] - z[0]) + (z[1] - z[1]) != 0.0:
            raise ArithmeticError("non-finite braking command")
    except (ArithmeticError, ValueError, TypeError):
        v_cmd, z = 0.0, (0.0, 0.0)
    t_s = odom.t_s if odom.t_s - odom.t_s == 0.0 else (state.last_t_s or 0.0)
    base = initial if state.faulted else state
    new_state = base.advanced(z_applied=z, qp_failures=state.qp_failures, t_s=t_s, faulted=True)
    diag = Diagnostics(QpStatus.NO_QP, math.nan, math.nan, 0, 0, z, z, (0.0, 0.0), why)
    return make_cmd(odom, v_cmd, 0.0), new_state, diag


def applied_along_track(odom: Odom, v_cmd: float, dt: float) -> Vec2:
    """The z a command (v, ω) stands for when no z was solved for (modes over (v, ω) or
    velocities): the along-track change of speed over the tick, for telemetry and the Peer."""
    a = (v_cmd - odom.v_mps) / dt
    return (a * math.cos(odom.theta_rad), a * math.sin(odom.theta_rad))


def peer_message(robot: RobotModel, odom: Odom, state: ModeState) -> Peer:
    """What this robot publishes for its neighbours (the modes that publish one)."""
    c, s = math.cos(odom.theta_rad), math.sin(odom.theta_rad)
    return Peer(
        t_s=odom.t_s,
        tick=odom.tick,
        id=robot.robot_id,
        x_m=odom.x_m,
        y_m=odom.y_m,
        vx_mps=odom.v_mps * c,
        vy_mps=odom.v_mps * s,
        ax_mps2=state.z_applied[0],
        ay_mps2=state.z_applied[1],
        radius_m=robot.radius_m,
    )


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


class PredictedPeer(NamedTuple):
    """A neighbour's Peer predicted to now (:func:`predicted_peers`)."""

    d2: float  # squared distance from the ego, m²
    x_m: float
    y_m: float
    distance_m: float  # the pair distance, stale-Peer margin included
    silent: bool  # older than peer_timeout_s: its robot stands
    peer: Peer


def predicted_peers(setup: ControlSetup, odom: Odom, peers: Sequence[Peer]) -> list[PredictedPeer]:
    """Every neighbour within the sensing radius, predicted to now at constant velocity,
    closest first, at most ``max_neighbors``, with its pair distance (the stale-Peer
    margin included). A silent one (older than ``peer_timeout_s``: the world's watchdog
    has stopped its robot) is predicted no further than the timeout and stands."""
    me, t, cfg, dt_s = setup.robot, odom.t_s, setup.config, setup.dt_s
    r2_max = cfg.sensing_radius_m**2
    near: list[PredictedPeer] = []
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
            if age - dt_s > STALE_AFTER_S:  # else the margin is 0: skip the call
                dist += stale_peer_margin_m(
                    age_s=age,
                    period_s=dt_s,
                    speed_mps=math.hypot(q.vx_mps, q.vy_mps),
                    accel_max_mps2=me.limits.accel_max_mps2,
                )
            near.append(PredictedPeer(d2, x, y, dist, silent, q))
    near.sort(key=lambda item: item.d2)
    return near[: cfg.max_neighbors]


def robust_margin_m(
    realism: RealismConfig,
    *,
    reads_peers: bool,
    compensated: bool,
    limits: Limits,
    dt_s: float,
    white_std_m: float | None = None,
    scan_period_s: float = 0.0,
) -> float:
    """What a robust barrier adds to the margin for the scenario's stated imperfections
    (docs/theory/robust.md): 0 for an ideal one.

    * Localization: a mode that reads Peers compares two estimated positions, off together by
      at most ``pair_error_bound_m``; a mode that sees by its scan compares its own estimate
      with the world (walls, scan points placed in the world frame): ``pose_error_bound_m``.
    * Latency and wheel lag, ``compensated`` (agent/control/actuation.py predicts over them):
      the lost commands the predictor does not know of (each off by at most a_max·dt² of
      travel, as many in a row as happen but with ERROR_TAIL_PROB). Nothing for the scan's
      placement: it is placed with the pose it was taken at (``Observation.scan_odom``). A
      neighbour's Peer is predicted over the latency with the stale-Peer margin
      (:func:`stale_peer_margin_m`). A scan mode's tracks are predicted from their scan, at
      most ``scan_period_s`` old, over the latency as well: the thing's own acceleration then
      moves it by at most a_max·L·(T + L/2) more than over the scan's age T alone.
      Not compensated: the robot's travel over the latency and one wheel time constant, and
      its neighbour's too in a mode that reads Peers.

    ``scan_period_s``: the time between two scans (a scan mode's tracks are that old at most).
    ``white_std_m``: the white part of the position error per axis when the odometry is
    filtered (agent/control/odometry.py; every robot publishes its filtered pose, so a pair's
    two errors both have it); None: the odometry's own.
    """
    white = realism.pose_noise_std_m if white_std_m is None else white_std_m
    if reads_peers:
        localization = realism.pair_error_bound(white_std_m=white)
    else:
        localization = realism.pose_error_bound(white_std_m=white)
    latency_s, lag_s = realism.cmd_latency_s, realism.wheel_time_constant_s
    v_max = limits.v_max_mps
    a_max = limits.accel_max_mps2
    if compensated:
        reach = a_max * dt_s**2 * _losses_in_a_row(realism.cmd_loss_prob)
        if not reads_peers:
            reach += a_max * latency_s * (scan_period_s + 0.5 * latency_s)
    else:
        reach = (2.0 if reads_peers else 1.0) * v_max * (latency_s + lag_s)
    return localization + reach


def _losses_in_a_row(p: float) -> int:
    """The longest run of lost commands that happens with probability above ERROR_TAIL_PROB."""
    if p <= 0.0:
        return 0
    return math.ceil(math.log(ERROR_TAIL_PROB) / math.log(p))

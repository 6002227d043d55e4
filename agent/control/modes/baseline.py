"""What the two baselines from the literature (modes ``robotarium``, ``orca``; comparison only)
share: no trajectory and no z; a single-integrator velocity u of the point p_l = p + l e ahead
of the robot, from its neighbours' ``Peer`` messages, within the realizable box, mapped to
(v, ω) by the near-identity diffeomorphism (agent/control/baselines/unicycle.py). An infeasible
step brakes and is counted."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

from agent.control.baselines.unicycle import (
    Neighbour,
    VelocityBox,
    braking_command,
    go_to_goal,
    projected_point,
    saturate,
    si_to_unicycle,
    unicycle_to_si,
    velocity_box,
)
from agent.control.pipeline import (
    Arena,
    ControlSetup,
    Diagnostics,
    ModeState,
    Observation,
    Vec2,
    applied_along_track,
    goal_hold,
    make_cmd,
    period,
    predicted_peers,
)
from swarm.messages import Cmd, Odom, Peer, QpStatus


class VelocityProblem(NamedTuple):
    """One tick's problem for a baseline's method: a velocity u of p_l."""

    theta_rad: float
    p_l: Vec2
    u_now: Vec2  # the velocity of p_l now
    u_nom: Vec2  # the velocity it would like
    box: VelocityBox
    neighbours: list[Neighbour]
    arena: Arena | None
    wall_clearance_m: float
    dt_s: float


class VelocityAnswer(NamedTuple):
    ok: bool  # False: the step brakes
    u: Vec2  # meaningless when not ok
    min_h: float  # smallest barrier value among the rows (NaN when none)
    n_rows: int
    n_active: int
    solve_us: float
    relaxed: bool  # ORCA's 3-D program chose u (the half-planes conflicted)


def baseline_neighbours(setup: ControlSetup, odom: Odom, peers: Sequence[Peer]) -> list[Neighbour]:
    """The neighbours a baseline respects (:func:`~agent.control.pipeline.predicted_peers`),
    a silent one standing and not cooperating."""
    out = []
    for p in predicted_peers(setup, odom, peers):
        vx, vy = (0.0, 0.0) if p.silent else (p.peer.vx_mps, p.peer.vy_mps)
        out.append(Neighbour(p.x_m, p.y_m, vx, vy, p.distance_m, not p.silent))
    return out


class BaselineMode:
    """The step of a baseline around its method (:meth:`solve`)."""

    def __init__(self, setup: ControlSetup, *, projection_m: float, goal_gain_per_s: float) -> None:
        self.setup = setup
        self.projection_m = projection_m
        self.goal_gain_per_s = goal_gain_per_s

    def solve(self, problem: VelocityProblem) -> VelocityAnswer:
        raise NotImplementedError

    def changes(self, state: Any, answer: VelocityAnswer) -> dict[str, Any]:
        """The mode's own part of the next state."""
        return {}

    def initial_state(self) -> ModeState:
        return ModeState()

    def problem(
        self, odom: Odom, peers: Sequence[Peer], dt: float, *, holding: bool = False
    ) -> VelocityProblem:
        setup, lim, rob = self.setup, self.setup.robot.limits, self.setup.robot
        theta, v = odom.theta_rad, odom.v_mps
        proj_m, traj = self.projection_m, setup.trajectory
        p = (odom.x_m, odom.y_m)
        p_l = projected_point(x_m=p[0], y_m=p[1], theta_rad=theta, distance_m=proj_m)
        u_now = unicycle_to_si(
            v_mps=v, omega_radps=odom.omega_radps, theta_rad=theta, distance_m=proj_m
        )
        # The same start time and cruise speed as the trajectory's; nothing before the start
        # nor while holding at the goal (goal_hold).
        u_nom: Vec2 = (0.0, 0.0)
        if odom.t_s >= traj.t0_s and not holding:
            u_nom = go_to_goal(
                p=p,
                goal=traj.goal_m,
                gain_per_s=self.goal_gain_per_s,
                speed_max_mps=setup.config.speed_fraction * lim.v_max_mps,
            )
        return VelocityProblem(
            theta_rad=theta,
            p_l=p_l,
            u_now=u_now,
            u_nom=u_nom,
            box=velocity_box(v_mps=v, dt_s=dt, limits=lim, distance_m=proj_m),
            neighbours=baseline_neighbours(setup, odom, peers),
            arena=setup.arena,
            wall_clearance_m=rob.radius_m + rob.safety_margin_m + proj_m,
            dt_s=dt,
        )

    def step(self, state: ModeState, obs: Observation) -> tuple[Cmd, ModeState, Diagnostics]:
        odom, lim = obs.odom, self.setup.robot.limits
        dt = period(self.setup, state, odom)
        theta, v = odom.theta_rad, odom.v_mps
        holding = goal_hold(self.setup, state, odom)
        problem = self.problem(odom, obs.peers, dt, holding=holding)
        answer = self.solve(problem)
        failures, n_active = state.qp_failures, answer.n_active
        if answer.ok:
            v_cmd, w_cmd = saturate(
                *si_to_unicycle(answer.u, theta_rad=theta, distance_m=self.projection_m), lim
            )
            status = QpStatus.OK
        else:
            v_cmd, w_cmd = braking_command(v_mps=v, dt_s=dt, limits=lim)
            status, n_active = QpStatus.INFEASIBLE, 0
            failures += 1
        # Telemetry's z: the along-track accelerations the nominal and the command stand for.
        c, s = math.cos(theta), math.sin(theta)
        u_nom = problem.u_nom
        a_nom = (c * u_nom[0] + s * u_nom[1] - v) / dt
        z_applied = applied_along_track(odom, v_cmd, dt)
        diag = Diagnostics(
            status,
            answer.solve_us,
            answer.min_h,
            answer.n_rows,
            n_active,
            (a_nom * c, a_nom * s),
            z_applied,
            (0.0, 0.0),
        )
        new_state = state.advanced(
            z_applied=z_applied,
            qp_failures=failures,
            t_s=odom.t_s,
            holding=holding,
            **self.changes(state, answer),
        )
        return make_cmd(odom, v_cmd, w_cmd), new_state, diag

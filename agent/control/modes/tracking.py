"""Mode ``tracking``: z_safe = z_track projected onto the actuator bounds; no safety filter."""

from __future__ import annotations

import math

from agent.control.pipeline import (
    NO_TURN,
    ControlSetup,
    Diagnostics,
    ModeState,
    Observation,
    command_from_z,
    goal_hold,
    held_input,
    make_cmd,
    nominal_input,
    period,
)
from agent.control.tracking import clip_to_limits
from swarm.messages import Cmd, QpStatus


class TrackingMode:
    def __init__(self, setup: ControlSetup) -> None:
        self.setup = setup

    def initial_state(self) -> ModeState:
        return ModeState()

    def step(self, state: ModeState, obs: Observation) -> tuple[Cmd, ModeState, Diagnostics]:
        setup, odom = self.setup, obs.odom
        dt = period(setup, state, odom)
        holding = goal_hold(setup, state, odom)
        z_track = held_input(setup, odom, dt) if holding else nominal_input(setup, odom, dt)
        z = clip_to_limits(
            z_track, theta_rad=odom.theta_rad, v_mps=odom.v_mps, dt_s=dt, limits=setup.robot.limits
        )
        diag = Diagnostics(QpStatus.NO_QP, math.nan, math.nan, 0, 0, z_track, z, (0.0, 0.0))
        hint = NO_TURN if holding else z_track
        v_cmd, w_cmd = command_from_z(setup, z, odom, dt, heading_hint=hint)
        new_state = state.advanced(
            z_applied=z, qp_failures=state.qp_failures, t_s=odom.t_s, holding=holding
        )
        return make_cmd(odom, v_cmd, w_cmd), new_state, diag

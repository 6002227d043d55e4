"""One robot's controller: ``step(state, obs) -> (cmd, state, diagnostics)``, pure.

A thin facade over the registered mode (agent/control/modes/; the table of modes is
swarm/modes.py): it builds the :class:`~agent.control.pipeline.ControlSetup` from its arguments
once, the mode's solvers with it, and delegates every step. The pipeline every mode shares
(nominal input, command from z, the Peer message, the braking fallback) is
agent/control/pipeline.py.

The CasADi QPs are built once in ``__init__`` and called every tick. An infeasible or failed
solve is never silent: it returns the braking fallback, is counted in the state and flagged in
the diagnostics. Nothing here reads a clock except the solve-time diagnostics.

Safe by construction: a step that raises a numeric exception, or whose command, applied z or
diagnostic z is not finite, gives the braking command instead
(:func:`~agent.control.pipeline.fault_step`) with the reason in ``Diagnostics.step_fault``;
no numeric exception leaves :meth:`Controller.step`. (Other exceptions are bugs: they propagate,
and the agent node brakes on them too.)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from agent.control.actuation import ActuationModel
from agent.control.modes import build_mode
from agent.control.odometry import PoseFilter, at_pose
from agent.control.pipeline import (
    ControlSetup,
    Diagnostics,
    ModeState,
    Observation,
    RobotModel,
    fault_step,
    make_cmd,
    peer_message,
    period,
)
from agent.control.tracking import TrackingGains
from agent.control.trajectory import Trajectory
from swarm.config.baselines import OrcaConfig, RobotariumConfig
from swarm.config.control import ControlConfig
from swarm.config.perception import PerceptionConfig
from swarm.messages import Cmd, Odom, Peer, assemble
from swarm.modes import mode_spec

__all__ = [
    "COMMAND_LIMIT_REL_TOL",
    "NUMERIC_ERRORS",
    "Controller",
    "Diagnostics",
    "ModeState",
    "Observation",
    "RobotModel",
]

# What arithmetic on a hostile or degenerate value raises: OverflowError (x ** 2 of 1e200),
# ZeroDivisionError, FloatingPointError (ArithmeticError covers the three), math's domain
# errors and numpy.linalg.LinAlgError (both ValueError), and CasADi's RuntimeError on a QP
# with non-finite data ("Ill-posed problem detected").
NUMERIC_ERRORS = (ArithmeticError, ValueError, RuntimeError)
# A command beyond the limits by more than this (relative: a value clipped to the limit and
# rounded stays within) is a fault too: no mode commands past them on plausible input.
COMMAND_LIMIT_REL_TOL = 1e-6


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
        actuation: ActuationModel | None = None,
        odom_filter: PoseFilter | None = None,
    ) -> None:
        self.spec = mode_spec(mode)  # a ValueError naming the modes if there is none
        self.mode = mode
        config = config or ControlConfig()
        arena = None
        if arena_min_m is not None and arena_max_m is not None:
            arena = (
                (float(arena_min_m[0]), float(arena_min_m[1])),
                (float(arena_max_m[0]), float(arena_max_m[1])),
            )
        self.setup = ControlSetup(
            robot=robot,
            trajectory=trajectory,
            dt_s=dt_s,
            config=config,
            gains=TrackingGains.from_poles(
                omega_n_radps=config.tracking_omega_n_radps, zeta=config.tracking_zeta
            ),
            arena=arena,
            qp_plugin=qp_plugin,
            perception=perception or PerceptionConfig(robot_radius_m=robot.radius_m),
            robotarium=robotarium or RobotariumConfig(),
            orca=orca or OrcaConfig(),
        )
        self.impl = build_mode(mode, self.setup)
        self._v_limit = robot.limits.v_max_mps * (1.0 + COMMAND_LIMIT_REL_TOL)
        self._w_limit = robot.limits.omega_max_radps * (1.0 + COMMAND_LIMIT_REL_TOL)
        self._mode_step: Callable[[Any, Observation], tuple[Cmd, Any, Diagnostics]] = self.impl.step
        # A base with latency or lag that the controller compensates (agent/control/actuation).
        self.actuation = actuation
        if actuation is not None:
            self._mode_step = self._compensated_step
        # Odometry's position filtered before anything reads it (agent/control/odometry.py).
        self.odom_filter = odom_filter
        self._guarded_step: Callable[[Any, Observation], tuple[Cmd, Any, Diagnostics]] = (
            self._checked_step if odom_filter is None else self._filtered_step
        )
        # The fields callers read, under their old names.
        self.robot, self.trajectory, self.dt_s = robot, trajectory, dt_s
        self.config, self.gains, self.arena = config, self.setup.gains, arena

    def step(self, state: Any, obs: Observation) -> tuple[Cmd, Any, Diagnostics]:
        """One tick of the mode over its own state (from :meth:`initial_state`): (command, next
        state, diagnostics); the braking command on a fault (see the module docstring)."""
        return self._guarded_step(state, obs)

    def _filtered_step(self, state: Any, obs: Observation) -> tuple[Cmd, Any, Diagnostics]:
        """:meth:`_checked_step` on the filtered odometry; the estimate goes into the state."""
        assert self.odom_filter is not None
        odom, estimate = self.odom_filter.update(state.pose_estimate, obs.odom)
        seen = Observation(odom=odom, scan=obs.scan, peers=obs.peers)
        cmd, new_state, diag = self._checked_step(state, seen)
        fields_ = dict(new_state.__dict__)
        fields_["pose_estimate"] = estimate
        return cmd, assemble(type(new_state), fields_), diag

    def _checked_step(self, state: Any, obs: Observation) -> tuple[Cmd, Any, Diagnostics]:
        try:
            out = self._mode_step(state, obs)
        except NUMERIC_ERRORS as exc:
            return self.fault(state, obs, f"{type(exc).__name__}: {exc}")
        cmd, new_state, diag = out
        v, w = cmd.v_mps, cmd.omega_radps
        a0, a1 = new_state.z_applied
        t0, t1 = diag[5]  # z_track
        s0, s1 = diag[6]  # z_safe
        # One sum: x − x is 0.0 for every finite x and NaN for ±inf and NaN (cheaper than eight
        # isfinite calls; a sum of finite values that overflows is no plausible command either).
        total = v + w + a0 + a1 + t0 + t1 + s0 + s1
        v_max, w_max = self._v_limit, self._w_limit
        if total - total == 0.0 and -v_max <= v <= v_max and -w_max <= w <= w_max:
            return out
        if total - total != 0.0:
            return self.fault(state, obs, f"non-finite value (command {v}, {w}; z {(a0, a1)})")
        return self.fault(state, obs, f"command ({v}, {w}) beyond the limits")

    def fault(self, state: Any, obs: Observation, why: str) -> tuple[Cmd, Any, Diagnostics]:
        """The braking step that replaces a faulted one (never raises for finite odometry)."""
        cmd, new_state, diag = fault_step(
            self.setup, state, obs, why, initial=self.impl.initial_state()
        )
        if self.actuation is not None:
            new_state = self._sent(new_state, cmd)
        return cmd, new_state, diag

    def _compensated_step(self, state: Any, obs: Observation) -> tuple[Cmd, Any, Diagnostics]:
        """The mode's step on the state the robot will be in when this command arrives, its
        command led through the wheel lag (agent/control/actuation.py)."""
        act = self.actuation
        assert act is not None
        ahead = act.predict(obs.odom, state.in_flight)
        cmd, new_state, diag = self.impl.step(
            state, Observation(odom=ahead, scan=obs.scan, peers=obs.peers, scan_odom=obs.odom)
        )
        v, w = act.lead(cmd.v_mps, cmd.omega_radps, now=ahead)
        cmd = make_cmd(obs.odom, v, w)  # it answers the measured tick
        return cmd, self._sent(new_state, cmd), diag

    def _sent(self, state: Any, cmd: Cmd) -> Any:
        assert self.actuation is not None
        keep = self.actuation.history
        fields_ = dict(state.__dict__)
        fields_["in_flight"] = (*state.in_flight, (cmd.v_mps, cmd.omega_radps))[-keep:]
        return assemble(type(state), fields_)

    def initial_state(self) -> Any:
        """The mode's own state (a :class:`ModeState` subclass: vision's carries perception,
        orca's its relaxation count), typed Any so that callers read the mode's fields."""
        return self.impl.initial_state()

    def period(self, state: ModeState, odom: Odom) -> float:
        """The integration step of this tick (:func:`agent.control.pipeline.period`)."""
        return period(self.setup, state, odom)

    def peer_message(self, odom: Odom, state: ModeState) -> Peer:
        """What this robot publishes for its neighbours (modes whose spec publishes_peer): with
        a filter, the filtered pose of the tick the state answered (the neighbours then see
        the smaller error that the pair bound states)."""
        est = state.pose_estimate
        if est is not None and est.odom.tick == odom.tick:
            odom = at_pose(odom, est.odom.x_m, est.odom.y_m, est.odom.theta_rad)
        return peer_message(self.robot, odom, state)

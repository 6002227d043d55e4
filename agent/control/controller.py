"""One robot's controller: ``step(state, obs) -> (cmd, state, diagnostics)``, pure.

A thin facade over the registered mode (agent/control/modes/; the table of modes is
swarm/modes.py): it builds the :class:`~agent.control.pipeline.ControlSetup` from its arguments
once, the mode's solvers with it, and delegates every step. The pipeline every mode shares
(nominal input, command from z, the Peer message, the braking fallback) is
agent/control/pipeline.py.

The CasADi QPs are built once in ``__init__`` and called every tick. An infeasible or failed
solve is never silent: it returns the braking fallback, is counted in the state and flagged in
the diagnostics. Nothing here reads a clock except the solve-time diagnostics.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from agent.control.modes import build_mode
from agent.control.pipeline import (
    ControlSetup,
    Diagnostics,
    ModeState,
    Observation,
    RobotModel,
    peer_message,
    period,
)
from agent.control.tracking import TrackingGains
from agent.control.trajectory import Trajectory
from swarm.config.baselines import OrcaConfig, RobotariumConfig
from swarm.config.control import ControlConfig
from swarm.config.perception import PerceptionConfig
from swarm.messages import Cmd, Odom, Peer
from swarm.modes import mode_spec

__all__ = ["Controller", "Diagnostics", "ModeState", "Observation", "RobotModel"]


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
        # step(state, obs) -> (cmd, state, diagnostics): one tick of the mode, over the mode's
        # own state (from initial_state). The mode's bound method itself: no call in between.
        self.step: Callable[[Any, Observation], tuple[Cmd, Any, Diagnostics]] = self.impl.step
        # The fields callers read, under their old names.
        self.robot, self.trajectory, self.dt_s = robot, trajectory, dt_s
        self.config, self.gains, self.arena = config, self.setup.gains, arena

    def initial_state(self) -> Any:
        """The mode's own state (a :class:`ModeState` subclass: vision's carries perception,
        orca's its relaxation count), typed Any so that callers read the mode's fields."""
        return self.impl.initial_state()

    def period(self, state: ModeState, odom: Odom) -> float:
        """The integration step of this tick (:func:`agent.control.pipeline.period`)."""
        return period(self.setup, state, odom)

    def peer_message(self, odom: Odom, state: ModeState) -> Peer:
        """What this robot publishes for its neighbours (modes whose spec publishes_peer)."""
        return peer_message(self.robot, odom, state)

"""Mode ``orca`` (a baseline, for comparison only): ORCA's half-planes and linear programs
(agent/control/baselines/orca.py) on the point ahead of the robot."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from agent.control.baselines.orca import orca_step
from agent.control.modes.baseline import BaselineMode, VelocityAnswer, VelocityProblem
from agent.control.pipeline import ControlSetup, ModeState


@dataclass(frozen=True)
class OrcaState(ModeState):
    """Mode orca's state: the common part and a count of relaxed ticks."""

    lp_relaxations: int = 0  # ticks the 3-D program chose u (half-planes conflicted)


class OrcaMode(BaselineMode):
    def __init__(self, setup: ControlSetup) -> None:
        cfg = setup.orca
        super().__init__(
            setup, projection_m=cfg.projection_distance_m, goal_gain_per_s=cfg.goal_gain_per_s
        )

    def initial_state(self) -> OrcaState:
        return OrcaState()

    def solve(self, problem: VelocityProblem) -> VelocityAnswer:
        setup = self.setup
        t0 = time.perf_counter_ns()  # the solve-time diagnostic: ORCA's linear programs
        orca = orca_step(
            config=setup.orca,
            theta_rad=problem.theta_rad,
            p_l=problem.p_l,
            u_now=problem.u_now,
            u_pref=problem.u_nom,
            box=problem.box,
            neighbours=problem.neighbours,
            arena=problem.arena,
            wall_clearance_m=problem.wall_clearance_m,
            speed_max_mps=setup.robot.limits.v_max_mps,
            dt_s=problem.dt_s,
        )
        solve_us = (time.perf_counter_ns() - t0) * 1e-3
        return VelocityAnswer(
            orca.feasible, orca.u, orca.min_h, orca.n_rows, orca.n_active, solve_us, orca.relaxed
        )

    def changes(self, state: Any, answer: VelocityAnswer) -> dict[str, Any]:
        return {"lp_relaxations": state.lp_relaxations + int(answer.relaxed)}

"""Mode ``robotarium`` (a baseline, for comparison only): the Robotarium's barrier certificate
(agent/control/baselines/robotarium.py) on the point ahead of the robot."""

from __future__ import annotations

from agent.control.baselines.robotarium import BarrierCertificate
from agent.control.modes.baseline import BaselineMode, VelocityAnswer, VelocityProblem
from agent.control.pipeline import ControlSetup


class RobotariumMode(BaselineMode):
    def __init__(self, setup: ControlSetup) -> None:
        cfg = setup.robotarium
        super().__init__(
            setup,
            projection_m=cfg.projection_distance_m,
            goal_gain_per_s=cfg.goal_gain_per_s,
        )
        self.certificate = BarrierCertificate(
            config=cfg, max_neighbors=setup.config.max_neighbors, plugin=setup.qp_plugin
        )

    def solve(self, problem: VelocityProblem) -> VelocityAnswer:
        cert = self.certificate.solve(
            theta_rad=problem.theta_rad,
            p_l=problem.p_l,
            u_now=problem.u_now,
            u_nom=problem.u_nom,
            box=problem.box,
            neighbours=problem.neighbours,
            arena=problem.arena,
            wall_clearance_m=problem.wall_clearance_m,
        )
        return VelocityAnswer(
            cert.ok, cert.u, cert.min_h, cert.n_rows, cert.n_active, cert.solve_us, False
        )

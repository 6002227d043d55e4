"""Build one robot's controller from a scenario (used by every transport)."""

from __future__ import annotations

from agent.control.actuation import ActuationModel
from agent.control.controller import Controller, RobotModel
from agent.control.odometry import pose_filter
from agent.control.pipeline import robust_margin_m
from agent.control.tracking import Limits
from agent.control.trajectory import plan_point_to_point
from swarm.actuation import wheel_model
from swarm.modes import mode_spec
from swarm.scenario import Scenario


def build_controller(
    scenario: Scenario, robot_id: int, *, t0_s: float = 0.0, qp_plugin: str = "daqp"
) -> Controller:
    if not 0 <= robot_id < len(scenario.robots):
        raise ValueError(f"robot id {robot_id} not in 0..{len(scenario.robots) - 1}")
    plan = scenario.robots[robot_id]
    r, cfg = scenario.robot, scenario.control
    trajectory = plan_point_to_point(
        start_m=(plan.start.x_m, plan.start.y_m),
        goal_m=plan.goal_m,
        v_max_mps=r.v_max_mps,
        accel_max_mps2=r.accel_max_mps2,
        profile=cfg.trajectory,
        speed_fraction=cfg.speed_fraction,
        accel_fraction=cfg.accel_fraction,
        t0_s=t0_s,
    )
    limits = Limits(
        v_max_mps=r.v_max_mps,
        omega_max_radps=r.omega_max_radps,
        accel_max_mps2=r.accel_max_mps2,
    )
    arena = scenario.arena if cfg.arena_known else None
    realism, dt_s = scenario.realism, 1.0 / scenario.timing.control_hz
    actuation = None
    if cfg.compensate_actuation and not realism.actuation_ideal:
        wheels = wheel_model(realism, v_max_mps=r.v_max_mps, omega_max_radps=r.omega_max_radps)
        actuation = ActuationModel(latency_s=realism.cmd_latency_s, dt_s=dt_s, wheels=wheels)
    odom_filter = None
    if cfg.filter_odometry:
        odom_filter = pose_filter(
            realism, dt_s=dt_s, v_max_mps=r.v_max_mps, accel_max_mps2=r.accel_max_mps2
        )
    robust = 0.0
    if cfg.robust_margins and not realism.is_ideal:
        robust = robust_margin_m(
            realism,
            reads_peers=mode_spec(scenario.mode).reads_peers,
            compensated=actuation is not None,
            limits=limits,
            dt_s=dt_s,
            white_std_m=None if odom_filter is None else odom_filter.residual_std_m,
            scan_period_s=1.0 / scenario.timing.lidar_hz,
        )
    robot = RobotModel(
        robot_id=robot_id,
        radius_m=r.radius_m,
        safety_margin_m=r.safety_margin_m + robust,
        limits=limits,
        robust_margin_m=robust,
    )
    return Controller(
        mode=scenario.mode,
        robot=robot,
        trajectory=trajectory,
        dt_s=dt_s,
        config=cfg,
        arena_min_m=None if arena is None else arena.min_m,
        arena_max_m=None if arena is None else arena.max_m,
        qp_plugin=qp_plugin,
        perception=scenario.perception,
        robotarium=scenario.robotarium,
        orca=scenario.orca,
        actuation=actuation,
        odom_filter=odom_filter,
    )

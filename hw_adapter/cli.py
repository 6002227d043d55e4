"""The hardware adapter's command line (``swarm hw [SCENARIO] --id K``, ``python -m hw_adapter``):
flags → :class:`hw_adapter.node.HwNodeConfig`, then :class:`hw_adapter.node.HwNode` runs."""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Sequence

from hw_adapter import node
from hw_adapter.mapping import CMD_TYPES, TIME_SOURCES, CommandLimits, MappingConfig
from hw_adapter.node import HwNode, HwNodeConfig
from hw_adapter.transports import (
    BACKENDS,
    RCLPY_MISSING,
    BackendUnavailableError,
    rclpy_available,
)
from swarm.acl import run_grants
from swarm.args import (
    Number,
    add_id_argument,
    add_scenario_argument,
    angle_rad,
    non_negative_float,
    non_negative_int,
    positive_float,
    scenario_name,
)
from swarm.config.flags import add_config_flags, config_values
from swarm.geometry import Pose2
from swarm.keys import DEFAULT_ENDPOINT, Keys
from swarm.proc import Exit, add_log_arguments, setup_logging, stop_on_signals
from swarm.scenario import Scenario, ScenarioError, load_scenario
from swarm.session import (
    SessionConfig,
    SessionError,
    add_session_arguments,
    connect_endpoint,
    secure_listener,
    session_from_args,
)

log = logging.getLogger("hw")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarm hw", description=(node.__doc__ or "").splitlines()[0])
    add_hw_arguments(p)
    return p


# ROS 2 domain ids: 0 to 232 (the DDS port mapping leaves no room above).
DOMAIN_ID = Number(int, lo=0, hi=232)
MOUNT_M = Number(float, lo=-1.0, hi=1.0)  # a laser within a metre of base_link

# MappingConfig fields set by a flag of the same name (its type and default from the class).
MAPPING_FLAGS = (
    "cmd_type",
    "cmd_frame_id",
    "time_source",
    "min_range_floor_m",
    "scan_x_m",
    "scan_y_m",
    "scan_yaw_offset_rad",
)


def add_hw_arguments(p: argparse.ArgumentParser) -> None:
    add_log_arguments(p)
    # K, not auto: the adapter bridges one physical robot, whose id is the operator's choice.
    add_id_argument(p, auto=False, help="robot id K (keys robot/K/...)")
    p.add_argument("--backend", choices=BACKENDS, default=HwNodeConfig.backend)
    # The swarm's router (--connect, credentials, TLS), or the adapter listens as one itself on
    # the robot (--listen: with access control unless --insecure-open).
    add_session_arguments(p, listen=True)
    _add_ros_arguments(p)
    _add_limit_arguments(p)
    _add_stand_in_arguments(p)


def _add_ros_arguments(p: argparse.ArgumentParser) -> None:
    """The robot's side: its ROS graph and how its messages map to ours."""
    p.add_argument(
        "--ros-connect",
        action="append",
        type=connect_endpoint,
        default=None,
        metavar="ENDPOINT",
        help=f"rmw_zenoh backend: the robot's rmw_zenohd router (default {DEFAULT_ENDPOINT})",
    )
    p.add_argument(
        "--ros-mode",
        choices=["client", "peer"],
        default=None,
        help="rmw_zenoh backend: Zenoh mode towards the robot (default client: all through its "
        "router)",
    )
    p.add_argument(
        "--ros-namespace", default=HwNodeConfig.ros_namespace, help="ROS namespace NS: /NS/scan"
    )
    p.add_argument(
        "--domain-id",
        type=DOMAIN_ID,
        default=None,
        help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else 0)",
    )
    p.add_argument(
        "--node-name",
        default=HwNodeConfig.node_name,
        help="the ROS node's name (default safeswarm_hw_K: unique per robot)",
    )
    p.add_argument(
        "--use-sim-time",
        action="store_true",
        help="rclpy backend: the node's clock follows /clock (a simulated robot)",
    )
    add_config_flags(
        p,
        MappingConfig,
        names=MAPPING_FLAGS,
        helps={
            "cmd_type": "ROS type of cmd_vel: TwistStamped (Jazzy) or Twist",
            "cmd_frame_id": "header.frame_id of cmd_vel",
            "time_source": "t_s from the messages' header.stamp, or from their receive time",
            "min_range_floor_m": "returns below max(range_min, this) are no return",
            "scan_yaw_offset_rad": "lidar mount yaw in the body frame",
            "scan_x_m": "lidar mount x in base_link (a Burger's base_scan: -0.032)",
            "scan_y_m": "lidar mount y in base_link",
        },
        choices={"cmd_type": CMD_TYPES, "time_source": TIME_SOURCES},
        types={
            "min_range_floor_m": non_negative_float,
            "scan_yaw_offset_rad": angle_rad,
            "scan_x_m": MOUNT_M,
            "scan_y_m": MOUNT_M,
        },
    )


def _add_limit_arguments(p: argparse.ArgumentParser) -> None:
    """The actuator limits and the command watchdog."""
    burger = CommandLimits()
    p.add_argument(
        "--v-max-mps",
        type=positive_float,
        default=None,
        help=f"|v| limit (default: scenario, else {burger.v_max_mps})",
    )
    p.add_argument(
        "--omega-max-radps",
        type=positive_float,
        default=None,
        help=f"|ω| limit (default: scenario, else {burger.omega_max_radps})",
    )
    p.add_argument(
        "--watchdog-s",
        type=positive_float,
        default=HwNodeConfig.watchdog_s,
        help="stale cmd_vel → zero command",
    )
    p.add_argument(
        "--control-hz",
        type=positive_float,
        default=None,
        help="the swarm's control rate: a message's tick is its stamp's period of it (default: "
        f"scenario, else {MappingConfig.control_hz:g})",
    )


def _add_stand_in_arguments(p: argparse.ArgumentParser) -> None:
    """The stand-in world (a scenario given) and where the robot starts in it."""
    add_scenario_argument(
        p,
        alias=True,
        help="serve world/join for robot K with this scenario (the adapter takes the world's "
        "place) and declare alive/world/0",
    )
    p.add_argument(
        "--robot-index",
        type=non_negative_int,
        default=None,
        help="which scenario robot this is (default K)",
    )
    p.add_argument(
        "--start-delay-s",
        type=non_negative_float,
        default=HwNodeConfig.start_delay_s,
        help="trajectory start after join",
    )
    p.add_argument(
        "--start-at-s",
        type=non_negative_float,
        default=None,
        help="the trajectory starts at this t_s on the robot's clock instead (every robot of a "
        "rehearsal at once: swarm run --via-ros2)",
    )
    p.add_argument(
        "--absolute-pose",
        action="store_true",
        help="use the odometry frame as the world frame (default: pose relative to the start, "
        "placed at the scenario's start pose)",
    )


# Flags that mean something to one backend only: given to the other, they are refused, since a
# silently ignored --ros-connect leaves an operator looking for a robot where none is asked.
BACKEND_FLAGS = {
    "rmw_zenoh": {"ros_connect": "--ros-connect", "ros_mode": "--ros-mode"},
    "rclpy": {"use_sim_time": "--use-sim-time"},
}


def refused_flags(args: argparse.Namespace) -> str | None:
    """The error for flags given that do not apply to ``args.backend``, or None."""
    for backend, flags in BACKEND_FLAGS.items():
        if backend == args.backend:
            continue
        given = [flag for name, flag in flags.items() if getattr(args, name) not in (None, False)]
        if given:
            return (
                f"error: {', '.join(given)} applies to --backend {backend} only, not "
                f"{args.backend}"
                + (
                    " (rclpy finds the robot by its RMW's discovery: --domain-id, --ros-namespace)"
                    if args.backend == "rclpy"
                    else ""
                )
            )
    return None


def run_from_args(args: argparse.Namespace) -> int:
    setup_logging("hw", args.log_level)
    refused = refused_flags(args)
    if refused is not None:
        print(refused, file=sys.stderr)
        return Exit.BAD_INPUT
    if args.backend == "rclpy" and not rclpy_available():
        print(RCLPY_MISSING, file=sys.stderr)
        return Exit.BAD_INPUT
    try:
        config = _config_from_args(args)
    except (ScenarioError, FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return Exit.BAD_INPUT
    stop = stop_on_signals()
    try:
        return HwNode(config).run(stop)
    except SessionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return Exit.NO_ROUTER
    except BackendUnavailableError as exc:
        print(str(exc), file=sys.stderr)
        return Exit.BAD_INPUT


def _config_from_args(args: argparse.Namespace) -> HwNodeConfig:
    name = scenario_name(args)
    scenario = load_scenario(name) if name is not None else None
    robot_index = args.robot_index if args.robot_index is not None else args.id
    domain_id = args.domain_id
    if domain_id is None:
        domain_id = int(os.environ.get("ROS_DOMAIN_ID") or 0)
    keys = Keys(args.namespace)
    n_robots = max(args.id + 1, len(scenario.robots) if scenario is not None else 0)
    swarm_session = secure_listener(
        session_from_args(args),
        lambda: run_grants(keys, n_robots, hardware=True),
        acl_dir=args.acl_dir,
        insecure_open=args.insecure_open,
        log=log,
    )
    return HwNodeConfig(
        robot_id=args.id,
        swarm_session=swarm_session,
        ros_session=SessionConfig(
            mode=args.ros_mode or "client",
            connect=tuple(args.ros_connect or [DEFAULT_ENDPOINT]),
            connect_timeout_ms=args.connect_timeout_ms,
        ),
        keys=keys,
        backend=args.backend,
        ros_namespace=args.ros_namespace,
        domain_id=domain_id,
        node_name=args.node_name,
        use_sim_time=args.use_sim_time,
        mapping=MappingConfig(
            limits=_limits(args, scenario),
            relative_pose=not args.absolute_pose,
            start=_start_pose(scenario, robot_index),
            control_hz=_control_hz(args, scenario),
            **config_values(args, MAPPING_FLAGS),
        ),
        watchdog_s=args.watchdog_s,
        scenario=scenario,
        robot_index=robot_index,
        start_delay_s=args.start_delay_s,
        start_at_s=args.start_at_s,
    )


def _limits(args: argparse.Namespace, scenario: Scenario | None) -> CommandLimits:
    """The flags' limits, else the scenario's robot's, else the Burger's."""
    robot = scenario.robot if scenario is not None else None
    default = (
        CommandLimits() if robot is None else CommandLimits(robot.v_max_mps, robot.omega_max_radps)
    )
    return CommandLimits(
        v_max_mps=default.v_max_mps if args.v_max_mps is None else args.v_max_mps,
        omega_max_radps=(
            default.omega_max_radps if args.omega_max_radps is None else args.omega_max_radps
        ),
    )


def _control_hz(args: argparse.Namespace, scenario: Scenario | None) -> float:
    """The flag's control rate, else the scenario's, else DESIGN.md's default."""
    if args.control_hz is not None:
        return float(args.control_hz)
    return scenario.timing.control_hz if scenario is not None else MappingConfig.control_hz


def _start_pose(scenario: Scenario | None, robot_index: int) -> Pose2:
    """Where the scenario starts robot ``robot_index`` (the origin without a scenario)."""
    if scenario is None or not 0 <= robot_index < len(scenario.robots):
        return Pose2()
    s = scenario.robots[robot_index].start
    return Pose2(x_m=s.x_m, y_m=s.y_m, theta_rad=s.theta_rad)


def main(argv: Sequence[str] | None = None) -> int:
    return run_from_args(build_parser().parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

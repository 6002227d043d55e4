"""The hardware adapter (``swarm hw --id K``, ``python -m hw_adapter``): one real TurtleBot.

ROS 2 ``/scan`` (sensor_msgs/LaserScan) and ``/odom`` (nav_msgs/Odometry) become the swarm's
``robot/K/scan`` and ``robot/K/odom``; the swarm's ``robot/K/cmd_vel`` becomes ROS 2
``/cmd_vel`` (geometry_msgs/TwistStamped on Jazzy, or Twist with ``--cmd-type twist``). All
mapping is in :mod:`hw_adapter.mapping`; this module only decodes → maps → publishes.

Two backends, one mapping:

* ``rmw_zenoh`` (default): speaks the rmw_zenoh wire itself (:mod:`hw_adapter.rmw_zenoh`) over
  a second Zenoh session connected to the robot's ``rmw_zenohd`` router (``--ros-connect``).
  Needs no ROS 2 installation; the robot must run ``RMW_IMPLEMENTATION=rmw_zenoh_cpp``. The
  adapter appears in ``ros2 node list`` / ``ros2 topic list`` through its liveliness tokens.
* ``rclpy``: a ROS 2 node (any RMW); scan with the sensor-data QoS (best effort), odometry and
  cmd_vel reliable keep-last-10. rclpy is imported only by this backend.

Safety lives at the actuator: every command is clamped to the limits, and when no ``cmd_vel``
has arrived for ``--watchdog-s`` (0.5 s) the adapter publishes a zero command itself (once per
silence, counted and logged) — whatever happened to the agent or the network. It sends the stop
``STOP_LEAD_S`` early so that, with thread wake-up and transport latency, the robot never keeps
a command for longer than ``--watchdog-s``. It also sends a zero command when it exits.

Standing in for the world: an agent gets its robot and scenario from ``world/join`` and only
commands while a ``alive/world/*`` token is present. On a real robot there is no world, so with
``--scenario NAME_OR_PATH`` (and ``--robot-index``, default K) the adapter takes the world's
place for its own robot: it answers ``world/join`` requests for robot K (and ``--id auto`` ones
while K is free) with an Assignment (clock ``realtime``; the robot's plan is the scenario's
robot ``--robot-index``; the trajectory starts ``--start-delay-s`` after the join) and declares
``alive/world/0``. Without ``--scenario`` it declares neither, and a world (or another adapter)
must serve the join. Its own token ``alive/hw/K`` is always declared. The odometry is mapped
relative to where the robot started and placed at the scenario's start pose of that robot, so
the agent's world frame is the scenario's.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Protocol

import zenoh

from hw_adapter import mapping
from hw_adapter.mapping import (
    CMD_TYPES,
    LASER_SCAN,
    ODOMETRY,
    Limits,
    MappingConfig,
    MappingError,
    MappingState,
    Pose2D,
)
from hw_adapter.rmw_zenoh import (
    RELIABLE_QOS,
    SENSOR_DATA_QOS,
    Attachment,
    RosZenohNode,
    normalize_namespace,
    validate_node_name,
)
from swarm.config.flags import add_config_flags, config_values
from swarm.keys import Keys
from swarm.messages import Assignment, Cmd, DecodeError, JoinRequest, Odom, Scan
from swarm.proc import RateLimitedLog
from swarm.scenario import Scenario, ScenarioError, load_scenario, scenario_to_dict
from swarm.session import (
    EXIT_NO_ROUTER,
    SessionConfig,
    SessionError,
    add_session_arguments,
    open_session,
    session_from_args,
)

log = logging.getLogger("hw_adapter")
EXIT_BAD_INPUT = 2
BACKENDS = ("rmw_zenoh", "rclpy")
STOP_LEAD_S = 0.05  # the watchdog stop leaves this early (wake-up + transport latency)
CLAIM_TIMEOUT_S = 10.0  # a join answered for an agent that never shows its token is freed
ZERO_CMD = Cmd(t_s=0.0, tick=0, v_mps=0.0, omega_radps=0.0)
RCLPY_MISSING = (
    "error: the rclpy backend needs ROS 2 Jazzy's Python packages (rclpy, sensor_msgs, "
    "nav_msgs, geometry_msgs): source /opt/ros/jazzy/setup.bash first, or use "
    "--backend rmw_zenoh, which needs no ROS installation"
)


class BackendUnavailableError(RuntimeError):
    pass


@dataclass(frozen=True)
class HwNodeConfig:
    robot_id: int  # K: the swarm's robot/K/... keys
    swarm_session: SessionConfig
    ros_session: SessionConfig  # rmw_zenoh backend: the session to the robot's rmw_zenohd
    keys: Keys = field(default_factory=Keys)
    backend: str = "rmw_zenoh"
    ros_namespace: str = "/"  # topics /NS/scan, /NS/odom, /NS/cmd_vel
    domain_id: int = 0  # ROS_DOMAIN_ID
    node_name: str = "safeswarm_hw_adapter"
    mapping: MappingConfig = field(default_factory=MappingConfig)
    watchdog_s: float = 0.5  # stale cmd_vel → zero command
    scenario: Scenario | None = None  # serve world/join for robot K with this scenario
    robot_index: int = 0  # which of the scenario's robots this one is
    start_delay_s: float = 1.0  # the trajectory starts this long after the join

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ValueError(f"backend {self.backend!r} is not one of {BACKENDS}")
        if self.robot_id < 0:
            raise ValueError(f"robot id: must be ≥ 0, got {self.robot_id}")
        object.__setattr__(self, "ros_namespace", normalize_namespace(self.ros_namespace))
        validate_node_name(self.node_name)
        if self.domain_id < 0:
            raise ValueError(f"domain id: must be ≥ 0, got {self.domain_id}")
        if not (math.isfinite(self.watchdog_s) and self.watchdog_s > 2 * STOP_LEAD_S):
            raise ValueError(f"watchdog_s: must be > {2 * STOP_LEAD_S} s, got {self.watchdog_s}")
        if self.scenario is not None:
            n = len(self.scenario.robots)
            if not 0 <= self.robot_index < n:
                raise ValueError(f"robot index {self.robot_index} not in 0..{n - 1}")
            if self.robot_id >= n:
                raise ValueError(
                    f"robot id {self.robot_id}: the scenario has {n} robot(s), and the agent "
                    f"drives the scenario's robot with its own id; use an id < {n}"
                )


class RosTransport(Protocol):
    """What a backend provides: a way to send a command to the robot (its inputs call
    :meth:`HwNode.on_ros_scan` / :meth:`HwNode.on_ros_odom`)."""

    def send_cmd(self, cmd: Cmd) -> None: ...

    def describe(self) -> dict[str, Any]: ...


class HwNode:
    def __init__(self, config: HwNodeConfig) -> None:
        self.cfg = config
        self.keys = config.keys
        self.counters = {
            "scans": 0,
            "odoms": 0,
            "cmds": 0,
            "watchdog_stops": 0,
            "decode_errors": 0,
            "mapping_errors": 0,
            "joins": 0,
        }
        self._cond = threading.Condition()
        self._state = MappingState()
        self._last_t_s: float | None = None  # t_s of the latest Odom
        self._transport: RosTransport | None = None
        self._cmd_active = False  # a command is applied and not yet stopped
        self._last_cmd_mono = -math.inf
        self._agent_alive = False
        self._claimed_mono = -math.inf
        self._pub_scan: Any = None
        self._pub_odom: Any = None
        self._bad = RateLimitedLog(log)

    # --- ROS → swarm (backend threads) --------------------------------------------------------
    def on_ros_scan(self, msg: Any, *, receive_ns: int) -> None:
        with self._cond:
            try:
                scan, self._state = mapping.scan_from_ros(
                    msg, self._state, self.cfg.mapping, receive_ns=receive_ns
                )
            except MappingError as exc:
                self.counters["mapping_errors"] += 1
                self._bad.warn("/scan", str(exc))
                return
            self.counters["scans"] += 1
        self._publish(self._pub_scan, scan)

    def on_ros_odom(self, msg: Any, *, receive_ns: int) -> None:
        with self._cond:
            try:
                odom, self._state = mapping.odom_from_ros(
                    msg, self._state, self.cfg.mapping, receive_ns=receive_ns
                )
            except MappingError as exc:
                self.counters["mapping_errors"] += 1
                self._bad.warn("/odom", str(exc))
                return
            self.counters["odoms"] += 1
            self._last_t_s = odom.t_s
        self._publish(self._pub_odom, odom)

    def on_scan_cdr(self, cdr: bytes, attachment: Attachment | None) -> None:
        receive_ns = time.time_ns()
        try:
            msg = mapping.decode_cdr(cdr, LASER_SCAN)
        except MappingError as exc:
            self._count_bad("/scan", str(exc))
            return
        self.on_ros_scan(msg, receive_ns=receive_ns)

    def on_odom_cdr(self, cdr: bytes, attachment: Attachment | None) -> None:
        receive_ns = time.time_ns()
        try:
            msg = mapping.decode_cdr(cdr, ODOMETRY)
        except MappingError as exc:
            self._count_bad("/odom", str(exc))
            return
        self.on_ros_odom(msg, receive_ns=receive_ns)

    def _publish(self, pub: Any, msg: Scan | Odom) -> None:
        if pub is not None:
            pub.put(msg.encode())

    def _count_bad(self, key: str, why: str) -> None:
        with self._cond:
            self.counters["decode_errors"] += 1
        self._bad.warn(key, why)

    # --- swarm → ROS (Zenoh threads) ----------------------------------------------------------
    def _on_cmd(self, sample: zenoh.Sample) -> None:
        try:
            cmd = Cmd.decode(sample.payload.to_bytes())
        except DecodeError as exc:
            self._count_bad(str(sample.key_expr), str(exc))
            return
        with self._cond:
            self._send_locked(cmd)
            self.counters["cmds"] += 1
            self._last_cmd_mono = time.monotonic()
            self._cmd_active = True
            self._cond.notify_all()

    def _send_locked(self, cmd: Cmd) -> None:
        """Send a command to the robot; under ``_cond`` so that commands and stops stay
        ordered."""
        if self._transport is not None:
            self._transport.send_cmd(cmd)

    def _watchdog(self, stop: threading.Event) -> None:
        """Until ``stop``: a command older than the watchdog is replaced by a zero command."""
        stop_after_s = self.cfg.watchdog_s - STOP_LEAD_S
        while not stop.is_set():
            with self._cond:
                if not self._cmd_active:
                    self._cond.wait(0.1)
                    continue
                age_s = time.monotonic() - self._last_cmd_mono
                if age_s < stop_after_s:
                    self._cond.wait(min(stop_after_s - age_s, 0.1))
                    continue
                self._send_locked(ZERO_CMD)
                self._cmd_active = False
                self.counters["watchdog_stops"] += 1
            log.warning(
                "%s",
                json.dumps(
                    {
                        "event": "watchdog_stop",
                        "robot": self.cfg.robot_id,
                        "cmd_age_s": round(age_s, 4),
                    }
                ),
            )

    # --- standing in for the world ------------------------------------------------------------
    def _on_agent_token(self, sample: zenoh.Sample) -> None:
        with self._cond:
            self._agent_alive = sample.kind == zenoh.SampleKind.PUT
            if self._agent_alive:
                self._claimed_mono = -math.inf
        log.info("agent of robot %d %s", self.cfg.robot_id, "up" if self._agent_alive else "gone")

    def _on_join(self, query: zenoh.Query) -> None:
        k = self.cfg.robot_id
        try:
            req = JoinRequest.decode(query.payload.to_bytes() if query.payload else b"")
        except DecodeError as exc:
            self._count_bad(self.keys.join, str(exc))
            query.reply(query.key_expr, self._assignment(ok=False, error=f"bad request: {exc}"))
            return
        with self._cond:
            now = time.monotonic()
            taken = self._agent_alive or now - self._claimed_mono < CLAIM_TIMEOUT_S
            if req.want_id is None:
                if taken:
                    return  # silent: another robot's adapter (or a world) may have a free one
            elif req.want_id != k:
                return  # another robot's adapter (or a world) answers for that one
            elif taken and not (req.rejoin and self._agent_alive):
                error = f"robot {k} is driven by another agent"
                query.reply(query.key_expr, self._assignment(ok=False, error=error))
                return
            self._claimed_mono = now
            self.counters["joins"] += 1
            t0_s = (self._last_t_s or 0.0) + self.cfg.start_delay_s
        log.info("join: %s drives robot %d (trajectory from t = %.2f s)", req.name, k, t0_s)
        query.reply(query.key_expr, self._assignment(ok=True, error="", t0_s=t0_s))

    def _assignment(self, *, ok: bool, error: str, t0_s: float = 0.0) -> bytes:
        scenario = self.cfg.scenario
        assert scenario is not None
        table = scenario_to_dict(scenario)
        robots = list(table["robots"])  # the agent drives entry K: make it our robot's plan
        k, i = self.cfg.robot_id, self.cfg.robot_index
        robots[k], robots[i] = robots[i], robots[k]
        table["robots"] = robots
        return Assignment(
            ok=ok,
            id=self.cfg.robot_id,
            error=error,
            scenario=table,
            clock="realtime",
            t0_s=t0_s,
        ).encode()

    # --- main loop ----------------------------------------------------------------------------
    def run(self, stop: threading.Event | None = None) -> int:
        stop = stop or threading.Event()
        cfg, k = self.cfg, self.keys
        rid = cfg.robot_id
        with open_session(cfg.swarm_session) as session:
            opts: dict[str, Any] = {
                "congestion_control": zenoh.CongestionControl.DROP,  # latest wins
                "reliability": zenoh.Reliability.RELIABLE,
            }
            self._pub_scan = session.declare_publisher(k.scan(rid), **opts)
            self._pub_odom = session.declare_publisher(k.odom(rid), **opts)
            with _open_backend(self) as transport:
                with self._cond:
                    self._transport = transport
                session.declare_subscriber(k.cmd_vel(rid), self._on_cmd)
                tokens = [session.liveliness().declare_token(k.alive("hw", rid))]
                if cfg.scenario is not None:
                    session.liveliness().declare_subscriber(
                        k.alive("agent", rid), self._on_agent_token, history=True
                    )
                    session.declare_queryable(k.join, self._on_join)
                    tokens.append(session.liveliness().declare_token(k.alive("world", 0)))
                log.info(
                    "%s",
                    json.dumps(
                        {
                            "event": "ready",
                            "robot": rid,
                            "backend": cfg.backend,
                            "swarm": {
                                "scan": k.scan(rid),
                                "odom": k.odom(rid),
                                "cmd_vel": k.cmd_vel(rid),
                                "serves_join": cfg.scenario is not None,
                            },
                            "ros": transport.describe(),
                        }
                    ),
                )
                try:
                    self._watchdog(stop)
                finally:
                    with self._cond:
                        if self._cmd_active:
                            self._send_locked(ZERO_CMD)  # leaving: stop the robot
                        self._transport = None
                    for token in tokens:
                        token.undeclare()
                    log.info("%s", json.dumps({"event": "stopped", **self.counters}))
        return 0


# --- backends ----------------------------------------------------------------------------------


class _RmwZenohTransport:
    def __init__(self, node: HwNode, session: zenoh.Session) -> None:
        cfg = node.cfg
        self._mapping = cfg.mapping
        self.ros = RosZenohNode(
            session, name=cfg.node_name, namespace=cfg.ros_namespace, domain_id=cfg.domain_id
        )
        self._cmd = self.ros.create_publisher(
            "cmd_vel", CMD_TYPES[cfg.mapping.cmd_type], RELIABLE_QOS
        )
        self._scan = self.ros.create_subscription(
            "scan", LASER_SCAN, SENSOR_DATA_QOS, node.on_scan_cdr
        )
        self._odom = self.ros.create_subscription("odom", ODOMETRY, RELIABLE_QOS, node.on_odom_cdr)

    def send_cmd(self, cmd: Cmd) -> None:
        now_ns = time.time_ns()
        self._cmd.publish(
            mapping.cmd_to_cdr(cmd, self._mapping, stamp_ns=now_ns), timestamp_ns=now_ns
        )

    def close(self) -> None:
        missing = {"scan": self._scan.bad_attachments, "odom": self._odom.bad_attachments}
        if any(missing.values()):  # delivered anyway; worth knowing (not rmw_zenoh publishers?)
            log.warning("samples without a valid rmw_zenoh attachment: %s", missing)
        self.ros.close()

    def describe(self) -> dict[str, Any]:
        return {
            "node": self.ros.token,
            "cmd_vel": self._cmd.key,
            "scan": self._scan.key,
            "odom": self._odom.key,
        }


class _RclpyTransport:
    """The same mapping through rclpy (only the transport differs). Not runnable without ROS 2;
    see RCLPY_MISSING."""

    def __init__(self, node: HwNode) -> None:
        try:
            import rclpy
            from builtin_interfaces.msg import Time
            from geometry_msgs.msg import Twist, TwistStamped, Vector3
            from nav_msgs.msg import Odometry
            from rclpy.executors import SingleThreadedExecutor
            from rclpy.qos import (
                DurabilityPolicy,
                HistoryPolicy,
                QoSProfile,
                ReliabilityPolicy,
                qos_profile_sensor_data,
            )
            from rclpy.signals import SignalHandlerOptions
            from sensor_msgs.msg import LaserScan
            from std_msgs.msg import Header
        except ImportError as exc:
            raise BackendUnavailableError(f"{RCLPY_MISSING} ({exc})") from None
        cfg = node.cfg
        self._mapping = cfg.mapping
        self._types = mapping.RosTypes(
            time=Time, header=Header, vector3=Vector3, twist=Twist, twist_stamped=TwistStamped
        )
        self._rclpy = rclpy
        rclpy.init(domain_id=cfg.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self._node = rclpy.create_node(cfg.node_name, namespace=cfg.ros_namespace)
        reliable = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=10,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )
        cmd_type = TwistStamped if cfg.mapping.cmd_type == "twist_stamped" else Twist
        self._cmd = self._node.create_publisher(cmd_type, "cmd_vel", reliable)
        self._node.create_subscription(
            LaserScan,
            "scan",
            lambda m: node.on_ros_scan(m, receive_ns=time.time_ns()),
            qos_profile_sensor_data,
        )
        self._node.create_subscription(
            Odometry, "odom", lambda m: node.on_ros_odom(m, receive_ns=time.time_ns()), reliable
        )
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self._node)
        self._spin = threading.Thread(target=self._executor.spin, name="rclpy", daemon=True)
        self._spin.start()

    def send_cmd(self, cmd: Cmd) -> None:
        stamp_ns = self._node.get_clock().now().nanoseconds
        self._cmd.publish(
            mapping.cmd_to_ros(cmd, self._mapping, stamp_ns=stamp_ns, types=self._types)
        )

    def describe(self) -> dict[str, Any]:
        ns = self._node.get_namespace()
        return {"node": f"{ns.rstrip('/')}/{self._node.get_name()}", "rmw": "rclpy"}

    def close(self) -> None:
        self._executor.shutdown()
        self._node.destroy_node()
        self._rclpy.try_shutdown()


@contextmanager
def _open_backend(node: HwNode) -> Iterator[RosTransport]:
    if node.cfg.backend == "rclpy":
        rclpy_transport = _RclpyTransport(node)
        try:
            yield rclpy_transport
        finally:
            rclpy_transport.close()
        return
    with open_session(node.cfg.ros_session) as ros_session:
        transport = _RmwZenohTransport(node, ros_session)
        try:
            yield transport
        finally:
            transport.close()


def rclpy_available() -> bool:
    try:
        import rclpy  # noqa: F401
    except ImportError:
        return False
    return True


# --- command line ------------------------------------------------------------------------------


# MappingConfig fields set by a flag of the same name (its type and default from the class).
MAPPING_FLAGS = (
    "cmd_type",
    "cmd_frame_id",
    "time_source",
    "min_range_floor_m",
    "scan_yaw_offset_rad",
)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarm hw", description=__doc__.splitlines()[0])
    add_hw_arguments(p)
    return p


def add_hw_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--id", type=int, required=True, help="robot id K (keys robot/K/...)")
    p.add_argument("--backend", choices=BACKENDS, default="rmw_zenoh")
    add_session_arguments(p)  # the swarm's router: --connect, credentials, TLS
    p.add_argument(
        "--ros-connect",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help="rmw_zenoh backend: the robot's rmw_zenohd router (default tcp/127.0.0.1:7447)",
    )
    p.add_argument(
        "--ros-mode",
        choices=["client", "peer"],
        default="client",
        help="rmw_zenoh backend: Zenoh mode towards the robot (client: all through its router)",
    )
    p.add_argument("--ros-namespace", default="/", help="ROS namespace NS: /NS/scan, ...")
    p.add_argument(
        "--domain-id",
        type=int,
        default=None,
        help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else 0)",
    )
    p.add_argument("--node-name", default="safeswarm_hw_adapter", help="the ROS node's name")
    p.add_argument(
        "--v-max-mps", type=float, default=None, help="|v| limit (default: scenario, else 0.22)"
    )
    p.add_argument(
        "--omega-max-radps",
        type=float,
        default=None,
        help="|ω| limit (default: scenario, else 2.84)",
    )
    p.add_argument("--watchdog-s", type=float, default=0.5, help="stale cmd_vel → zero command")
    p.add_argument(
        "--scenario",
        default=None,
        metavar="NAME_OR_PATH",
        help="serve world/join for robot K with this scenario (the adapter takes the world's "
        "place) and declare alive/world/0",
    )
    p.add_argument(
        "--robot-index", type=int, default=None, help="which scenario robot this is (default K)"
    )
    p.add_argument("--start-delay-s", type=float, default=1.0, help="trajectory start after join")
    p.add_argument(
        "--absolute-pose",
        action="store_true",
        help="use the odometry frame as the world frame (default: pose relative to the start, "
        "placed at the scenario's start pose)",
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
        },
        choices={"cmd_type": CMD_TYPES, "time_source": mapping.TIME_SOURCES},
    )


def run_from_args(args: argparse.Namespace) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s hw %(levelname)s %(message)s")
    if args.backend == "rclpy" and not rclpy_available():
        print(RCLPY_MISSING, file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        config = _config_from_args(args)
    except (ScenarioError, FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        return HwNode(config).run(stop)
    except SessionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_NO_ROUTER
    except BackendUnavailableError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT


def _config_from_args(args: argparse.Namespace) -> HwNodeConfig:
    scenario = load_scenario(args.scenario) if args.scenario else None
    robot_index = args.robot_index if args.robot_index is not None else args.id
    robot = scenario.robot if scenario is not None else None
    default = Limits() if robot is None else Limits(robot.v_max_mps, robot.omega_max_radps)
    limits = Limits(
        v_max_mps=default.v_max_mps if args.v_max_mps is None else args.v_max_mps,
        omega_max_radps=(
            default.omega_max_radps if args.omega_max_radps is None else args.omega_max_radps
        ),
    )
    start = Pose2D()
    if scenario is not None and 0 <= robot_index < len(scenario.robots):
        s = scenario.robots[robot_index].start
        start = Pose2D(x_m=s.x_m, y_m=s.y_m, theta_rad=s.theta_rad)
    domain_id = args.domain_id
    if domain_id is None:
        domain_id = int(os.environ.get("ROS_DOMAIN_ID") or 0)
    timeout = args.connect_timeout_ms
    return HwNodeConfig(
        robot_id=args.id,
        swarm_session=session_from_args(args),
        ros_session=SessionConfig(
            mode=args.ros_mode,
            connect=tuple(args.ros_connect or ["tcp/127.0.0.1:7447"]),
            connect_timeout_ms=timeout,
        ),
        keys=Keys(args.namespace),
        backend=args.backend,
        ros_namespace=args.ros_namespace,
        domain_id=domain_id,
        node_name=args.node_name,
        mapping=MappingConfig(
            limits=limits,
            relative_pose=not args.absolute_pose,
            start=start,
            **config_values(args, MAPPING_FLAGS),
        ),
        watchdog_s=args.watchdog_s,
        scenario=scenario,
        robot_index=robot_index,
        start_delay_s=args.start_delay_s,
    )


def main(argv: Sequence[str] | None = None) -> int:
    return run_from_args(build_parser().parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""The hardware adapter's two transports to the robot, behind one interface (:class:`RosTransport`).

* ``rmw_zenoh`` (default): speaks the rmw_zenoh wire itself (:mod:`hw_adapter.rmw_zenoh`) over
  a second Zenoh session connected to the robot's ``rmw_zenohd`` router. Needs no ROS 2
  installation; the adapter appears in ``ros2 node list`` through its liveliness tokens.
* ``rclpy``: a ROS 2 node (any RMW); scan with the sensor-data QoS (best effort), odometry and
  cmd_vel reliable keep-last-10. rclpy is imported only by this backend.

Both use the same mapping (:mod:`hw_adapter.mapping`); only the transport differs.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Protocol

import zenoh

from hw_adapter import mapping
from hw_adapter.mapping import CMD_TYPES, LASER_SCAN, ODOMETRY, MappingConfig
from hw_adapter.rmw_zenoh import (
    RELIABLE_QOS,
    SENSOR_DATA_QOS,
    Attachment,
    RosZenohNode,
)
from swarm.messages import Cmd
from swarm.session import SessionConfig, open_session

log = logging.getLogger("hw_adapter")
BACKENDS = ("rmw_zenoh", "rclpy")
RCLPY_MISSING = (
    "error: the rclpy backend needs ROS 2 Jazzy's Python packages (rclpy, sensor_msgs, "
    "nav_msgs, geometry_msgs): pip install 'safeswarm[ros2]' (Python 3.11, nothing to "
    "source), or use --backend rmw_zenoh, which needs no ROS installation"
)


class BackendUnavailableError(RuntimeError):
    pass


class RosTransport(Protocol):
    """What a backend provides: a way to send a command to the robot."""

    def send_cmd(self, cmd: Cmd) -> None: ...

    def describe(self) -> dict[str, Any]: ...

    def diagnose(self, stream: str) -> str: ...


class RobotInputs(Protocol):
    """Where a backend delivers the robot's messages (the adapter, :class:`HwNode`): decoded
    ROS messages (rclpy) or their CDR bytes (rmw_zenoh)."""

    def on_ros_scan(self, msg: Any, *, receive_ns: int) -> None: ...

    def on_ros_odom(self, msg: Any, *, receive_ns: int) -> None: ...

    def on_scan_cdr(self, cdr: bytes, attachment: Attachment | None) -> None: ...

    def on_odom_cdr(self, cdr: bytes, attachment: Attachment | None) -> None: ...


@dataclass(frozen=True)
class RosSide:
    """The ROS 2 side of the adapter: the node it appears as and how it maps messages."""

    session: SessionConfig  # rmw_zenoh backend: the session to the robot's rmw_zenohd
    node_name: str
    namespace: str  # topics /NS/scan, /NS/odom, /NS/cmd_vel
    domain_id: int  # ROS_DOMAIN_ID
    mapping: MappingConfig
    use_sim_time: bool = False  # rclpy: the node's clock follows /clock (a simulated robot)


class _RmwZenohTransport:
    def __init__(self, node: RobotInputs, session: zenoh.Session, ros: RosSide) -> None:
        self._mapping = ros.mapping
        self.ros = RosZenohNode(
            session, name=ros.node_name, namespace=ros.namespace, domain_id=ros.domain_id
        )
        self._cmd = self.ros.create_publisher(
            "cmd_vel", CMD_TYPES[ros.mapping.cmd_type], RELIABLE_QOS
        )
        self._scan = self.ros.create_subscription(
            "scan", LASER_SCAN, SENSOR_DATA_QOS, node.on_scan_cdr
        )
        self._odom = self.ros.create_subscription("odom", ODOMETRY, RELIABLE_QOS, node.on_odom_cdr)
        self._domain_id = ros.domain_id
        self._session_connect = ros.session.connect
        self._qos = {"scan": "best_effort", "odom": "reliable", "cmd_vel": "reliable"}

    def send_cmd(self, cmd: Cmd) -> None:
        now_ns = time.time_ns()
        stamp_ns = mapping.cmd_stamp_ns(cmd, self._mapping, now_ns=now_ns)
        self._cmd.publish(
            mapping.cmd_to_cdr(cmd, self._mapping, stamp_ns=stamp_ns), timestamp_ns=now_ns
        )

    def close(self) -> None:
        missing = {"scan": self._scan.bad_attachments, "odom": self._odom.bad_attachments}
        if any(missing.values()):  # delivered anyway; worth knowing (not rmw_zenoh publishers?)
            log.warning("samples without a valid rmw_zenoh attachment: %s", missing)
        self.ros.close()

    def describe(self) -> dict[str, Any]:
        return {
            "node": self.ros.token,
            "rmw": "rmw_zenoh (this process speaks its wire)",
            "domain": self._domain_id,
            "topics": {"cmd_vel": self._cmd.key, "scan": self._scan.key, "odom": self._odom.key},
            "qos": self._qos,
        }

    def diagnose(self, stream: str) -> str:
        """Why nothing may arrive on ``stream`` ("scan" | "odom"), as far as this side knows."""
        sub = {"scan": self._scan, "odom": self._odom}[stream]
        return (
            f"{sub.key} (domain {self._domain_id}, subscribed {self._qos[stream]}) through "
            f"{list(self._session_connect)}: is rmw_zenohd reachable, and the robot's domain "
            "and namespace these?"
        )


class _RclpyTransport:
    """The same mapping through rclpy (only the transport differs); needs the ``ros2`` extra
    (see RCLPY_MISSING). Odometry is subscribed best effort, which matches reliable and
    best-effort publishers alike (a reliable subscription never matches a best-effort
    publisher, and some odometry sources publish best effort)."""

    def __init__(self, node: RobotInputs, ros: RosSide) -> None:
        try:  # ROS 2 is an optional dependency: only this backend needs it
            import rclpy
            from builtin_interfaces.msg import Time
            from geometry_msgs.msg import Twist, TwistStamped, Vector3
            from nav_msgs.msg import Odometry
            from rclpy.executors import SingleThreadedExecutor
            from rclpy.parameter import Parameter
            from rclpy.qos import (
                DurabilityPolicy,
                HistoryPolicy,
                QoSProfile,
                ReliabilityPolicy,
            )
            from rclpy.signals import SignalHandlerOptions
            from rclpy.utilities import get_rmw_implementation_identifier
            from sensor_msgs.msg import LaserScan
            from std_msgs.msg import Header
        except ImportError as exc:
            raise BackendUnavailableError(f"{RCLPY_MISSING} ({exc})") from None
        self._mapping = ros.mapping
        self._types = mapping.RosTypes(
            time=Time, header=Header, vector3=Vector3, twist=Twist, twist_stamped=TwistStamped
        )
        self._rclpy = rclpy
        self._domain_id = ros.domain_id
        rclpy.init(domain_id=ros.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self._rmw = get_rmw_implementation_identifier()
        overrides = [Parameter("use_sim_time", value=True)] if ros.use_sim_time else []
        self._node = rclpy.create_node(
            ros.node_name, namespace=ros.namespace, parameter_overrides=overrides
        )
        reliable = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=10,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )
        # The robot's streams keep only their latest message: the agent acts on its latest
        # odometry and scan anyway, and a deeper queue behind a starved executor stays full,
        # which delays every message by the whole queue (docs/decisions.md, "The circle
        # through ROS 2": ten ticks per queue on a loaded machine).
        latest = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=1,
            reliability=ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.VOLATILE,
        )
        clock = self._node.get_clock()
        cmd_type = TwistStamped if ros.mapping.cmd_type == "twist_stamped" else Twist
        self._cmd = self._node.create_publisher(cmd_type, "cmd_vel", reliable)
        self._scan = self._node.create_subscription(
            LaserScan,
            "scan",
            lambda m: node.on_ros_scan(m, receive_ns=clock.now().nanoseconds),
            latest,
        )
        self._odom = self._node.create_subscription(
            Odometry,
            "odom",
            lambda m: node.on_ros_odom(m, receive_ns=clock.now().nanoseconds),
            latest,
        )
        self._qos = {
            "scan": "best_effort keep_last 1 (the latest)",
            "odom": "best_effort keep_last 1 (the latest; matches reliable and best-effort "
            "publishers)",
            "cmd_vel": "reliable keep_last 10",
        }
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self._node)
        self._spin = threading.Thread(target=self._executor.spin, name="rclpy", daemon=True)
        self._spin.start()
        log.info(
            "rclpy node %s on %s, domain %d: waiting for %s",
            self.describe()["node"],
            self._rmw,
            self._domain_id,
            ", ".join(self._topics().values()),
        )

    def send_cmd(self, cmd: Cmd) -> None:
        now_ns = self._node.get_clock().now().nanoseconds
        stamp_ns = mapping.cmd_stamp_ns(cmd, self._mapping, now_ns=now_ns)
        self._cmd.publish(
            mapping.cmd_to_ros(cmd, self._mapping, stamp_ns=stamp_ns, types=self._types)
        )

    def _topics(self) -> dict[str, str]:
        return {
            "scan": self._scan.topic_name,
            "odom": self._odom.topic_name,
            "cmd_vel": self._cmd.topic_name,
        }

    def describe(self) -> dict[str, Any]:
        ns = self._node.get_namespace()
        return {
            "node": f"{ns.rstrip('/')}/{self._node.get_name()}",
            "rmw": self._rmw,
            "domain": self._domain_id,
            "namespace": ns,
            "topics": self._topics(),
            "qos": self._qos,
        }

    def diagnose(self, stream: str) -> str:
        """Why nothing may arrive on ``stream`` ("scan" | "odom"): what the ROS graph shows."""
        topic = self._topics()[stream]
        pubs = self._node.get_publishers_info_by_topic(topic)
        seen = sorted(
            name
            for name, types in self._node.get_topic_names_and_types()
            if name.rsplit("/", 1)[-1] == stream and name != topic  # not our own subscription
        )
        where = (
            f"{topic} on {self._rmw}, domain {self._domain_id}, namespace "
            f"{self._node.get_namespace()}, subscribed {self._qos[stream]}"
        )
        if pubs:
            qos = ", ".join(
                f"{p.node_namespace.rstrip('/')}/{p.node_name} "
                f"{p.qos_profile.reliability.name.lower()}"
                for p in pubs
            )
            return f"{where}: {len(pubs)} publisher(s) ({qos}) but no message mapped"
        others = f"; the graph has {seen} (another namespace?)" if seen else ""
        return f"{where}: no publisher (wrong domain, namespace or RMW?){others}"

    def close(self) -> None:
        self._executor.shutdown()
        self._node.destroy_node()
        self._rclpy.try_shutdown()


@contextmanager
def open_transport(node: RobotInputs, *, backend: str, ros: RosSide) -> Iterator[RosTransport]:
    """The robot's transport of ``backend`` (one of :data:`BACKENDS`), closed on exit."""
    if backend == "rclpy":
        rclpy_transport = _RclpyTransport(node, ros)
        try:
            yield rclpy_transport
        finally:
            rclpy_transport.close()
        return
    with open_session(ros.session) as ros_session:
        transport = _RmwZenohTransport(node, ros_session, ros)
        try:
            yield transport
        finally:
            transport.close()


def rclpy_available() -> bool:
    try:  # optional dependency (ROS 2), probed without starting it
        import rclpy  # noqa: F401
    except ImportError:
        return False
    return True

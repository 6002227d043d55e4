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

    def __init__(self, node: RobotInputs, ros: RosSide) -> None:
        try:  # ROS 2 is an optional dependency: only this backend needs it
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
        self._mapping = ros.mapping
        self._types = mapping.RosTypes(
            time=Time, header=Header, vector3=Vector3, twist=Twist, twist_stamped=TwistStamped
        )
        self._rclpy = rclpy
        rclpy.init(domain_id=ros.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self._node = rclpy.create_node(ros.node_name, namespace=ros.namespace)
        reliable = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=10,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )
        cmd_type = TwistStamped if ros.mapping.cmd_type == "twist_stamped" else Twist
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

"""The simulator as ROS 2 robots (``python -m world.ros2 SCENARIO``): what a ROS user would
otherwise need Gazebo for, to rehearse a hardware deployment in simulation.

For each simulated robot K of a realtime world (on its own Zenoh namespace), this bridge
claims robot K at the world's ``world/join`` as its agent would, and serves it as a TurtleBot3
Burger on Jazzy would be seen, in namespace ``/tbK``:

``/tbK/odom``    nav_msgs/Odometry (frame ``odom`` = the world frame, child ``base_footprint``)
``/tbK/scan``    sensor_msgs/LaserScan, best effort, frame ``base_scan``: the world's scan moved
                 to where a Burger's laser sits, 3.2 cm behind ``base_link``
``/tbK/cmd_vel`` geometry_msgs/TwistStamped in (reliable) → the world's ``robot/K/cmd_vel``
``/clock``       rosgraph_msgs/Clock: every stamp is on the simulator's clock (``use_sim_time``)

The hardware adapters (``swarm hw --backend rclpy --id K --ros-namespace tbK``) then bridge
these to the swarm's namespace, where unchanged agents drive them: ``swarm run --via-ros2``.
The world's truth, metrics and record are those of any realtime run. Needs the ``ros2`` extra.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import zenoh

from swarm.args import add_scenario_argument, scenario_name
from swarm.counters import Counters
from swarm.geometry import BURGER_SCAN_X_M, recentre_ranges
from swarm.join import token_attachment
from swarm.keys import Keys
from swarm.messages import Assignment, Cmd, DecodeError, JoinRequest, Odom, Scan, Telemetry
from swarm.proc import Exit, add_log_arguments, setup_logging, stop_on_signals
from swarm.scenario import load_scenario
from swarm.session import (
    SessionError,
    add_session_arguments,
    open_session,
    publisher_options,
    session_from_args,
)

log = logging.getLogger("world.ros2")
JOIN_TIMEOUT_S = 30.0


def ros_namespace(robot_id: int, prefix: str = "tb") -> str:
    """The ROS namespace robot K is served in: ``/tbK``."""
    return f"/{prefix}{robot_id}"


class _Robot:
    """One simulated robot as ROS 2 topics: the world's Zenoh keys ↔ its ROS node's topics."""

    def __init__(self, bridge: Ros2Bridge, rid: int, node: Any, claim: bytes) -> None:
        from geometry_msgs.msg import TwistStamped
        from nav_msgs.msg import Odometry
        from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
        from sensor_msgs.msg import LaserScan

        self.bridge, self.rid, self.claim = bridge, rid, claim
        self._odom_cls, self._scan_cls = Odometry, LaserScan
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_odom = node.create_publisher(Odometry, "odom", reliable)
        self.pub_scan = node.create_publisher(LaserScan, "scan", qos_profile_sensor_data)
        # The latest command wins (the world's rule): a deeper queue behind a starved executor
        # stays full and delays every command by it.
        latest = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(TwistStamped, "cmd_vel", self.on_ros_cmd, latest)
        self.latest: Odom | None = None  # the world's latest odometry: stamps the commands
        self.lock = threading.Lock()
        self.pub_cmd: Any = None

    def on_odom(self, sample: zenoh.Sample) -> None:
        odom = self.bridge.decode(Odom, sample)
        if odom is None or odom.t_s <= 0.0:  # tick 0 is stamped 0: "unstamped" to ROS
            return
        with self.lock:
            self.latest = odom
        msg = self._odom_cls()
        msg.header.stamp = _stamp(odom.t_s)
        msg.header.frame_id, msg.child_frame_id = "odom", "base_footprint"
        msg.pose.pose.position.x, msg.pose.pose.position.y = odom.x_m, odom.y_m
        msg.pose.pose.orientation.z = math.sin(odom.theta_rad / 2)
        msg.pose.pose.orientation.w = math.cos(odom.theta_rad / 2)
        msg.twist.twist.linear.x, msg.twist.twist.angular.z = odom.v_mps, odom.omega_radps
        self.pub_odom.publish(msg)
        if self.rid == 0:
            self.bridge.publish_clock(odom.t_s)

    def on_scan(self, sample: zenoh.Sample) -> None:
        scan = self.bridge.decode(Scan, sample)
        if scan is None or scan.t_s <= 0.0:
            return
        # The world casts from the robot's centre; a Burger's laser sees from 3.2 cm behind it:
        # the centre is +3.2 cm ahead of the laser.
        mount_m = -self.bridge.scan_x_m
        ranges = recentre_ranges(
            scan.ranges_m,
            angle_min_rad=scan.angle_min_rad,
            angle_increment_rad=scan.angle_increment_rad,
            origin_m=(mount_m, 0.0),
        )
        msg = self._scan_cls()
        msg.header.stamp = _stamp(scan.t_s)
        msg.header.frame_id = "base_scan"
        n = ranges.size
        msg.angle_min = float(scan.angle_min_rad)
        msg.angle_increment = float(scan.angle_increment_rad)
        msg.angle_max = float(scan.angle_min_rad + (n - 1) * scan.angle_increment_rad)
        msg.range_min = float(scan.range_min_m)
        msg.range_max = float(scan.range_max_m)
        msg.ranges = ranges.astype(np.float32).tolist()
        self.pub_scan.publish(msg)

    def on_ros_cmd(self, msg: Any) -> None:
        with self.lock:
            latest = self.latest
        if latest is None or self.pub_cmd is None:
            return
        # Stamped with the tick it answers (hw_adapter.mapping.cmd_stamp_ns), so the world's
        # staleness rule measures the whole loop, ROS hops included; one stamped later than the
        # latest odometry (an adapter's own stop, stamped now), or not stamped at all (a hand
        # driven topic), is the latest's.
        stamp = msg.header.stamp
        stamp_s = stamp.sec + stamp.nanosec * 1e-9
        hz = self.bridge.control_hz
        tick = latest.tick if stamp_s <= 0.0 else min(round(stamp_s * hz), latest.tick)
        cmd = Cmd(
            t_s=tick / hz,
            tick=tick,
            v_mps=float(msg.twist.linear.x),
            omega_radps=float(msg.twist.angular.z),
        )
        self.pub_cmd.put(cmd.encode(), attachment=self.claim)


def _stamp(t_s: float) -> Any:
    from builtin_interfaces.msg import Time

    ns = round(t_s * 1e9)
    sec, nanosec = divmod(ns, 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


class Ros2Bridge:
    def __init__(
        self,
        *,
        n_robots: int,
        keys: Keys,
        prefix: str,
        scan_x_m: float,
        control_hz: float,
        agents_keys: Keys | None = None,
    ) -> None:
        self.control_hz = control_hz
        self.n_robots, self.keys, self.prefix, self.scan_x_m = n_robots, keys, prefix, scan_x_m
        # The agents' namespace (the hardware adapters'): their telemetry is relayed to the
        # world's, so that its record and summary hold it as in any run.
        self.agents_keys = agents_keys
        self.counters = Counters(log)
        self._clock_pub: Any = None
        self._clock_cls: Any = None

    def decode(self, cls: Any, sample: zenoh.Sample) -> Any:
        try:
            return cls.decode(sample.payload.to_bytes())
        except DecodeError as exc:
            self.counters.count("decode_errors", str(sample.key_expr), str(exc))
            return None

    def publish_clock(self, t_s: float) -> None:
        msg = self._clock_cls()
        msg.clock = _stamp(t_s)
        self._clock_pub.publish(msg)

    def _relay_telemetry(self, session: zenoh.Session, agents: Keys) -> None:
        """The agents' telemetry onto the world's keys of the same robot, with the tick of its
        stamp: an agent stamps it with the time its command takes effect (its odometry's, one
        period on), and through this chain most commands reach the world a tick after their
        odometry's, so the world records it with the tick whose command it explains."""
        pubs = {
            rid: session.declare_publisher(self.keys.telemetry(rid)) for rid in range(self.n_robots)
        }

        def relay(sample: zenoh.Sample) -> None:
            rid = agents.robot_id_of(str(sample.key_expr))
            tel = self.decode(Telemetry, sample)
            if rid in pubs and tel is not None:
                tick = round(tel.t_s * self.control_hz)
                pubs[rid].put(replace(tel, tick=tick).encode())

        session.declare_subscriber(agents.telemetry("*"), relay)

    def _claim(self, session: zenoh.Session, rid: int, stop: threading.Event) -> bytes | None:
        """Join the world as robot ``rid``'s driver; its claim token (None if stopped)."""
        req = JoinRequest(want_id=rid, name=f"ros2-bridge-{rid}").encode()
        deadline = time.monotonic() + JOIN_TIMEOUT_S
        while not stop.is_set():
            for reply in session.get(self.keys.join, payload=req, timeout=2.0):
                if reply.ok is None:
                    continue
                a = Assignment.decode(reply.ok.payload.to_bytes())
                if not a.ok:
                    raise SessionError(f"the world refused robot {rid}: {a.error}")
                return token_attachment(a.token)
            if time.monotonic() > deadline:
                raise SessionError(f"no world answered on {self.keys.join}")
            stop.wait(0.2)
        return None

    def run(self, session_config: Any, stop: threading.Event) -> int:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock

        k = self.keys
        with open_session(session_config) as session:
            claims = []
            for rid in range(self.n_robots):
                claim = self._claim(session, rid, stop)
                if claim is None:
                    return Exit.INTERRUPTED
                claims.append(claim)
            rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
            try:
                root = rclpy.create_node("safeswarm_sim")
                self._clock_cls = Clock
                self._clock_pub = root.create_publisher(Clock, "/clock", 10)
                executor = SingleThreadedExecutor()  # its callbacks only put to Zenoh
                executor.add_node(root)
                robots = []
                for rid, claim in enumerate(claims):
                    node = rclpy.create_node(
                        "turtlebot3_sim", namespace=ros_namespace(rid, self.prefix)
                    )
                    executor.add_node(node)
                    robot = _Robot(self, rid, node, claim)
                    robot.pub_cmd = session.declare_publisher(
                        k.cmd_vel(rid), **publisher_options(lockstep=False)
                    )
                    session.declare_subscriber(k.odom(rid), robot.on_odom)
                    session.declare_subscriber(k.scan(rid), robot.on_scan)
                    robots.append(robot)
                if self.agents_keys is not None:
                    self._relay_telemetry(session, self.agents_keys)
                spin = threading.Thread(target=executor.spin, name="rclpy", daemon=True)
                spin.start()
                # The world starts once every robot's driver is alive: we are.
                tokens = [
                    session.liveliness().declare_token(k.alive("agent", rid))
                    for rid in range(self.n_robots)
                ]
                log.info(
                    "serving %d simulated robots as ROS 2 %s (sim clock on /clock)",
                    self.n_robots,
                    ", ".join(ros_namespace(r, self.prefix) for r in range(self.n_robots)),
                )
                stop.wait()
                for token in tokens:
                    token.undeclare()
                executor.shutdown()
            finally:
                rclpy.try_shutdown()
        return Exit.OK


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m world.ros2", description=__doc__.splitlines()[0])
    add_log_arguments(p)
    add_session_arguments(p)
    add_scenario_argument(p, alias=True, help="the world's scenario (its robots are served)")
    p.add_argument("--ros-prefix", default="tb", help="robot K's ROS namespace: /PREFIX K")
    p.add_argument("--scan-x-m", type=float, default=BURGER_SCAN_X_M, help="laser mount x")
    p.add_argument(
        "--agents-namespace",
        default=None,
        help="relay the agents' telemetry from this namespace to the world's (--namespace)",
    )
    args = p.parse_args(argv)
    setup_logging("world.ros2", args.log_level)
    name = scenario_name(args)
    if name is None:
        print("error: a scenario is required", file=sys.stderr)
        return Exit.BAD_INPUT
    scenario = load_scenario(name)
    bridge = Ros2Bridge(
        n_robots=len(scenario.robots),
        keys=Keys(args.namespace),
        prefix=args.ros_prefix,
        scan_x_m=args.scan_x_m,
        control_hz=scenario.timing.control_hz,
        agents_keys=None if args.agents_namespace is None else Keys(args.agents_namespace),
    )
    try:
        return bridge.run(session_from_args(args), stop_on_signals())
    except SessionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return Exit.NO_ROUTER


if __name__ == "__main__":
    sys.exit(main())

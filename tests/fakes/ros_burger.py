"""A TurtleBot3 Burger stand-in as a real ROS 2 node (``python -m tests.fakes.ros_burger``; rclpy
over whatever RMW is installed, FastDDS from the ``ros2`` extra): nothing from ``hw_adapter``.

Like a Burger on Jazzy: ``odom`` (nav_msgs/Odometry) at 50 Hz, ``scan`` (sensor_msgs/LaserScan,
360 beams, best effort) at 5 Hz ray-cast from the laser's mount (``base_scan``, 3.2 cm behind
``base_link`` by default), ``cmd_vel`` geometry_msgs/TwistStamped in (reliable); a unicycle
integrated from the latest command, within 0.22 m/s and 2.84 rad/s (held: the robot has no
watchdog of its own). Every command received is logged (monotonic time) to ``--out``, and the
pose with every scan.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import LaserScan

from swarm.geometry import BURGER_SCAN_X_M, integrate_unicycle
from world.lidar import LidarModel, cast_scans

V_MAX_MPS, OMEGA_MAX_RADPS = 0.22, 2.84


def main(argv: Sequence[str]) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--namespace", default="/")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--start", type=float, nargs=3, default=(0.0, 0.0, 0.0))
    p.add_argument("--obstacle", type=float, nargs=3, action="append", default=[])
    # A person: a disc (x, y, radius) that walks at (vx, vy) for a while, from the robot's
    # first moving command on.
    p.add_argument("--walker", type=float, nargs=3, default=None)
    p.add_argument("--walk", type=float, nargs=3, default=(0.0, 0.0, 0.0))  # vx, vy, duration_s
    p.add_argument("--laser-x-m", type=float, default=BURGER_SCAN_X_M)
    p.add_argument("--odom-qos", choices=["reliable", "best_effort"], default="reliable")
    p.add_argument("--odom-hz", type=float, default=50.0)
    p.add_argument("--scan-every", type=int, default=10)  # odometry periods: 5 Hz
    args = p.parse_args(argv)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    out = args.out.open("w", buffering=1)
    lock = threading.Lock()
    cmd = [0.0, 0.0]
    moving_since: list[float] = []  # monotonic time of the first non-zero command

    def log(**record: Any) -> None:
        with lock:
            out.write(json.dumps(record) + "\n")

    def on_cmd(msg: TwistStamped) -> None:
        now = time.monotonic()
        v = min(max(msg.twist.linear.x, -V_MAX_MPS), V_MAX_MPS)
        w = min(max(msg.twist.angular.z, -OMEGA_MAX_RADPS), OMEGA_MAX_RADPS)
        with lock:
            cmd[:] = [v, w]
            if (v, w) != (0.0, 0.0) and not moving_since:
                moving_since.append(now)
        log(kind="cmd", t=now, v=v, w=w, frame=msg.header.frame_id)

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)  # domain from $ROS_DOMAIN_ID
    node = rclpy.create_node("turtlebot3_burger", namespace=args.namespace)
    reliability = (
        ReliabilityPolicy.RELIABLE if args.odom_qos == "reliable" else ReliabilityPolicy.BEST_EFFORT
    )
    pub_odom = node.create_publisher(
        Odometry, "odom", QoSProfile(depth=10, reliability=reliability)
    )
    pub_scan = node.create_publisher(LaserScan, "scan", qos_profile_sensor_data)
    node.create_subscription(TwistStamped, "cmd_vel", on_cmd, 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    threading.Thread(target=executor.spin, daemon=True).start()
    obstacles = np.array([o[:2] for o in args.obstacle], dtype=np.float64).reshape(-1, 2)
    radii = np.array([o[2] for o in args.obstacle], dtype=np.float64)
    model = LidarModel(
        beams=360, range_min_m=0.12, range_max_m=3.5, noise_std_m=0.0, dropout_prob=0.0
    )
    pose = np.array([args.start], dtype=np.float64)
    dt = 1.0 / args.odom_hz
    next_t, tick = time.monotonic(), 0
    try:
        while not stop.is_set():
            with lock:
                v, w = cmd
            pose = integrate_unicycle(pose, np.array([v]), np.array([w]), dt)
            x, y, th = (float(c) for c in pose[0])
            discs, disc_r = obstacles, radii
            if args.walker is not None:
                vx, vy, walk_s = args.walk
                with lock:
                    since = moving_since[0] if moving_since else None
                walked_s = 0.0 if since is None else min(time.monotonic() - since, walk_s)
                person = (args.walker[0] + vx * walked_s, args.walker[1] + vy * walked_s)
                discs = np.vstack([obstacles, [person]])
                disc_r = np.append(radii, args.walker[2])
            stamp = node.get_clock().now().to_msg()
            odom = Odometry()
            odom.header.stamp, odom.header.frame_id = stamp, "odom"
            odom.child_frame_id = "base_footprint"
            odom.pose.pose.position.x, odom.pose.pose.position.y = x, y
            odom.pose.pose.orientation.z = math.sin(th / 2)
            odom.pose.pose.orientation.w = math.cos(th / 2)
            odom.twist.twist.linear.x, odom.twist.twist.angular.z = v, w
            pub_odom.publish(odom)
            if tick % args.scan_every == 0:
                laser = np.array(
                    [[x + args.laser_x_m * math.cos(th), y + args.laser_x_m * math.sin(th), th]]
                )
                ranges = cast_scans(
                    model,
                    poses=laser,
                    circle_centers_m=discs,
                    circle_radii_m=disc_r,
                    owner=np.full(len(disc_r), -1),
                )[0].astype(np.float32)
                scan = LaserScan()
                scan.header.stamp, scan.header.frame_id = stamp, "base_scan"
                inc = float(np.float32(model.angle_increment_rad))
                scan.angle_min, scan.angle_increment = 0.0, inc
                scan.angle_max = inc * (model.beams - 1)
                scan.scan_time, scan.range_min, scan.range_max = 0.2, 0.12, 3.5
                scan.ranges = ranges.tolist()
                pub_scan.publish(scan)
                log(kind="pose", t=time.monotonic(), x=x, y=y, th=th, v=v, w=w)
            if args.walker is not None:
                log(kind="walker", t=time.monotonic(), x=x, y=y, px=person[0], py=person[1])
            tick += 1
            next_t += dt
            time.sleep(max(0.0, next_t - time.monotonic()))
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        out.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

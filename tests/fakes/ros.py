"""ROS 2 message factories: sensor_msgs/LaserScan and nav_msgs/Odometry objects as a TurtleBot
sends them (rosbags' Jazzy typestore), for the hw_adapter mapping tests and the CDR fuzzers."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hw_adapter import mapping

TS = mapping.jazzy_typestore()
T = TS.types
STAMP_NS = 1_700_000_000_250_000_000


def _header(stamp_ns: int = STAMP_NS, frame_id: str = "base_scan") -> Any:
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame_id
    )


def laser_scan(
    ranges: list[float] | np.ndarray,
    *,
    angle_min: float = 0.0,
    angle_increment: float | None = None,
    range_min: float = 0.0,
    range_max: float = 3.5,
    stamp_ns: int = STAMP_NS,
) -> Any:
    r = np.asarray(ranges, dtype=np.float32)
    inc = 2 * math.pi / r.size if angle_increment is None else angle_increment
    return T[mapping.LASER_SCAN](
        header=_header(stamp_ns),
        angle_min=angle_min,
        angle_max=angle_min + inc * (r.size - 1),
        angle_increment=inc,
        time_increment=0.0,
        scan_time=0.2,
        range_min=range_min,
        range_max=range_max,
        ranges=r,
        intensities=np.zeros(r.size, dtype=np.float32),
    )


def odometry(
    *,
    x: float = 0.0,
    y: float = 0.0,
    yaw: float = 0.0,
    v: float = 0.0,
    omega: float = 0.0,
    stamp_ns: int = STAMP_NS,
    quaternion: tuple[float, float, float, float] | None = None,
) -> Any:
    qx, qy, qz, qw = quaternion or (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
    g = "geometry_msgs/msg/"
    return T[mapping.ODOMETRY](
        header=_header(stamp_ns, "odom"),
        child_frame_id="base_footprint",
        pose=T[g + "PoseWithCovariance"](
            pose=T[g + "Pose"](
                position=T[g + "Point"](x=x, y=y, z=0.0),
                orientation=T[g + "Quaternion"](x=qx, y=qy, z=qz, w=qw),
            ),
            covariance=np.arange(36, dtype=np.float64),
        ),
        twist=T[g + "TwistWithCovariance"](
            twist=T[g + "Twist"](
                linear=T[g + "Vector3"](x=v, y=0.3, z=0.0),  # y: ignored (planar, unicycle)
                angular=T[g + "Vector3"](x=0.0, y=0.0, z=omega),
            ),
            covariance=np.zeros(36, dtype=np.float64),
        ),
    )

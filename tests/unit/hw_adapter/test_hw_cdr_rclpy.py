"""An independent check of the rmw_zenoh wire: ROS 2's own serializer (rclpy's
``serialize_message``, FastCDR underneath) against the bytes the rmw_zenoh backend writes
(rosbags, :mod:`hw_adapter.mapping`), and each side decoding the other's, for the four message
types that cross to the robot.

Byte-identical except alignment padding: CDR leaves the value of the bytes that align a field
after a string unspecified, and FastCDR leaves them uninitialised (they differ from one call to
the next), rosbags writes zeros. Those bytes — after each string's terminator, up to the
alignment of the field that follows it (4 for a string or float32, 8 for a float64) — are the
only ones allowed to differ.
"""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np
import pytest

from hw_adapter import mapping
from hw_adapter.mapping import MappingConfig, MappingState
from swarm.messages import Cmd
from tests.fakes.ros import STAMP_NS, laser_scan, odometry

pytest.importorskip("rclpy", reason="the ros2 extra (pip install 'safeswarm[ros2]') is absent")
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import LaserScan

RCLPY = {
    mapping.ODOMETRY: Odometry,
    mapping.LASER_SCAN: LaserScan,
    mapping.TWIST: Twist,
    mapping.TWIST_STAMPED: TwistStamped,
}
CDR_HEADER = 4  # the encapsulation header; alignment counts from after it

# The scans of these tests come from a laser at base_link (the mount is tested on its own).
AT_BASE = MappingConfig(scan_x_m=0.0)


def to_rclpy(msg: Any, cls: type) -> Any:
    """A rosbags message as the rclpy class ``cls``, field by field (nested messages too)."""
    out = cls()
    for name, ros_type in cls.get_fields_and_field_types().items():  # type: ignore[attr-defined]
        value, current = getattr(msg, name), getattr(out, name)
        if hasattr(type(current), "get_fields_and_field_types"):
            value = to_rclpy(value, type(current))
        elif isinstance(value, np.ndarray) and ros_type.startswith("sequence"):
            value = value.tolist()
        setattr(out, name, value)
    return out


def padding_after_strings(cdr: bytes, strings: list[tuple[str, int]]) -> set[int]:
    """The positions of the alignment bytes after each string of ``strings`` in ``cdr`` (a
    uint32 length with the terminator, the bytes, NUL), up to the alignment that follows it."""
    pad: set[int] = set()
    for text, align in strings:
        encoded = struct.pack("<I", len(text) + 1) + text.encode() + b"\0"
        at = cdr.index(encoded) + len(encoded)
        end = CDR_HEADER + -(-(at - CDR_HEADER) // align) * align
        pad.update(range(at, end))
    return pad


def assert_same_bytes(ours: bytes, theirs: bytes, strings: list[tuple[str, int]]) -> None:
    assert len(ours) == len(theirs)
    pad = padding_after_strings(ours, strings)
    assert all(ours[i] == 0 for i in pad)  # what we write there
    differ = {i for i in range(len(ours)) if ours[i] != theirs[i]}
    assert differ <= pad, f"bytes {sorted(differ - pad)} differ outside the padding"


CMD = Cmd(t_s=0.0, tick=0, v_mps=0.125, omega_radps=-1.5)


@pytest.mark.parametrize("ros_type", [mapping.TWIST_STAMPED, mapping.TWIST])
def test_cmd_vel_bytes_equal_rclpys_and_decode_both_ways(ros_type: str) -> None:
    cmd_type = next(k for k, v in mapping.CMD_TYPES.items() if v == ros_type)
    config = MappingConfig(cmd_type=cmd_type)
    ours = mapping.cmd_to_cdr(CMD, config, stamp_ns=STAMP_NS)  # what the backend publishes
    msg = mapping.cmd_to_ros(CMD, config, stamp_ns=STAMP_NS, types=mapping.rosbags_types())
    for _ in range(5):  # FastCDR's padding is whatever was in memory: several draws
        theirs = serialize_message(to_rclpy(msg, RCLPY[ros_type]))
        strings = [(config.cmd_frame_id, 8)] if ros_type == mapping.TWIST_STAMPED else []
        assert_same_bytes(ours, theirs, strings)
        assert mapping.velocity_from_cdr(theirs, cmd_type) == (0.125, -1.5)
    back = deserialize_message(ours, RCLPY[ros_type])
    twist = back.twist if ros_type == mapping.TWIST_STAMPED else back
    assert (twist.linear.x, twist.angular.z) == (0.125, -1.5)
    if ros_type == mapping.TWIST_STAMPED:
        assert (back.header.stamp.sec, back.header.stamp.nanosec) == divmod(STAMP_NS, 10**9)
        assert back.header.frame_id == "base_link"


def test_odometry_bytes_equal_rclpys_and_decode_both_ways() -> None:
    ros = odometry(x=1.25, y=-0.5, yaw=0.7, v=0.1, omega=0.3)
    ours = mapping.encode_cdr(ros, mapping.ODOMETRY)
    for _ in range(5):
        theirs = serialize_message(to_rclpy(ros, Odometry))
        assert_same_bytes(ours, theirs, [("odom", 4), ("base_footprint", 8)])
        odom, _ = mapping.odom_from_cdr(theirs, MappingState(), MappingConfig(relative_pose=False))
        assert (odom.x_m, odom.y_m, odom.v_mps, odom.omega_radps) == (1.25, -0.5, 0.1, 0.3)
        assert odom.theta_rad == pytest.approx(0.7, abs=1e-12)
        assert odom.t_s == STAMP_NS / 10**9
    back = deserialize_message(ours, Odometry)
    assert back.pose.pose.position.x == 1.25 and back.child_frame_id == "base_footprint"
    np.testing.assert_array_equal(back.pose.covariance, np.arange(36.0))


def test_laser_scan_bytes_equal_rclpys_and_decode_both_ways() -> None:
    ranges = np.float32([0.5, math.inf, math.nan, 0.0, 3.4, 2.0, 1e-3, 3.6])
    ros = laser_scan(ranges, angle_min=-0.5, angle_increment=0.1, range_min=0.12)
    ours = mapping.encode_cdr(ros, mapping.LASER_SCAN)
    for _ in range(5):
        theirs = serialize_message(to_rclpy(ros, LaserScan))
        assert_same_bytes(ours, theirs, [("base_scan", 4)])
        scan, _ = mapping.scan_from_cdr(theirs, MappingState(), AT_BASE)
        np.testing.assert_array_equal(
            scan.ranges_m, np.float32([0.5, np.inf, np.inf, np.inf, 3.4, 2.0, np.inf, np.inf])
        )
        assert scan.angle_increment_rad == pytest.approx(0.1)
    back = deserialize_message(ours, LaserScan)
    np.testing.assert_array_equal(np.float32(back.ranges), ranges)  # NaN where NaN
    assert back.header.frame_id == "base_scan" and back.range_min == pytest.approx(0.12)

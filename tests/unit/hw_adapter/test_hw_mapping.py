"""ROS 2 ↔ swarm mapping: LaserScan → Scan, Odometry → Odom, Cmd → TwistStamped/Twist, through
message objects and real CDR bytes (rosbags, Jazzy typestore)."""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np
import pytest

from hw_adapter import mapping
from hw_adapter.mapping import (
    CommandLimits,
    MappingConfig,
    MappingError,
    MappingState,
)
from swarm.geometry import Pose2
from swarm.messages import Cmd, Odom, Scan
from tests.fakes.ros import STAMP_NS, TS, laser_scan, odometry

# The scans of these tests come from a laser at base_link (the mount is tested on its own).
AT_BASE = MappingConfig(scan_x_m=0.0)


def _points(angles: np.ndarray, ranges: np.ndarray) -> np.ndarray:
    """Finite returns as sorted body-frame points (an order-free comparison of two scans)."""
    ok = np.isfinite(ranges)
    pts = np.column_stack([ranges[ok] * np.cos(angles[ok]), ranges[ok] * np.sin(angles[ok])])
    return pts[np.lexsort((pts[:, 1], pts[:, 0]))]


def _angles(scan: Scan) -> np.ndarray:
    return scan.angle_min_rad + np.arange(scan.ranges_m.size) * scan.angle_increment_rad


# --- /scan → Scan ------------------------------------------------------------------------------


def test_no_return_values_become_inf_and_range_min_zero_uses_the_floor() -> None:
    ros = laser_scan([1.0, np.nan, np.inf, 0.0, 0.03, 3.6, -1.0, 0.5, 0.05, 3.5])
    scan, _ = mapping.scan_from_ros(ros, MappingState(), AT_BASE)
    expected = np.array([1.0, np.inf, np.inf, np.inf, np.inf, np.inf, np.inf, 0.5, 0.05, 3.5])
    np.testing.assert_array_equal(scan.ranges_m, expected.astype(np.float32))
    assert scan.ranges_m.dtype == np.dtype("<f4")
    assert scan.range_min_m == pytest.approx(0.05) and scan.range_max_m == pytest.approx(3.5)
    np.testing.assert_array_equal(Scan.decode(scan.encode()).ranges_m, scan.ranges_m)


def test_lds01_range_min_is_kept() -> None:
    ros = laser_scan([0.11, 0.12, 0.13, 2.0], range_min=0.12)
    scan, _ = mapping.scan_from_ros(ros, MappingState(), AT_BASE)
    assert scan.range_min_m == pytest.approx(0.12)
    np.testing.assert_array_equal(scan.ranges_m, np.float32([np.inf, 0.12, 0.13, 2.0]))


@pytest.mark.parametrize("beams", [225, 228, 230, 360])
@pytest.mark.parametrize("inclusive", [False, True], ids=["exclusive", "inclusive-2pi"])
def test_variable_beam_count_lds02(beams: int, inclusive: bool) -> None:
    """Any beam count; a scan that ends at angle_min + 2π inclusive drops its duplicate beam."""
    rng = np.random.default_rng(beams)
    ranges = rng.uniform(0.2, 3.0, beams).astype(np.float32)
    inc = float(np.float32(2 * math.pi / (beams - 1 if inclusive else beams)))
    scan, _ = mapping.scan_from_ros(
        laser_scan(ranges, angle_increment=inc), MappingState(), AT_BASE
    )
    kept = beams - 1 if inclusive else beams
    assert scan.ranges_m.size == kept
    np.testing.assert_array_equal(scan.ranges_m, ranges[:kept])
    assert scan.angle_increment_rad == pytest.approx(inc)
    from agent.control.perception import scan_to_points_body  # the consumer (imported here only)

    decoded = Scan.decode(scan.encode())  # the wire validation accepts it
    assert decoded.ranges_m.size == kept
    pts, _, _ = scan_to_points_body(decoded)  # and so does the agent's perception
    assert pts.shape[0] == kept


def test_beam_i_is_at_angle_min_plus_i_increment_in_the_body_frame() -> None:
    """An obstacle 1 m to the left (body +y) seen by a scan from −π: beam at +π/2."""
    n = 360
    ranges = np.full(n, np.inf, dtype=np.float32)
    inc = 2 * math.pi / n
    j = round((math.pi / 2 + math.pi) / inc)  # the ROS beam at +π/2
    ranges[j] = 1.0
    scan, _ = mapping.scan_from_ros(
        laser_scan(ranges, angle_min=-math.pi, angle_increment=inc), MappingState(), AT_BASE
    )
    i = int(np.flatnonzero(np.isfinite(scan.ranges_m))[0])
    angle = scan.angle_min_rad + i * scan.angle_increment_rad
    assert math.cos(angle) == pytest.approx(0.0, abs=1e-6)
    assert math.sin(angle) == pytest.approx(1.0)


def test_negative_increment_keeps_the_same_rays() -> None:
    rng = np.random.default_rng(3)
    n = 200
    ranges = rng.uniform(0.2, 3.0, n).astype(np.float32)
    ranges[rng.random(n) < 0.2] = np.nan
    inc = -2 * math.pi / n
    ros = laser_scan(ranges, angle_min=1.0, angle_increment=inc)
    scan, _ = mapping.scan_from_ros(ros, MappingState(), AT_BASE)
    assert scan.angle_increment_rad > 0
    ros_angles = 1.0 + np.arange(n) * inc
    ros_ranges = np.where(np.isnan(ranges), np.inf, ranges).astype(np.float64)
    np.testing.assert_allclose(
        _points(_angles(scan), scan.ranges_m.astype(np.float64)),
        _points(ros_angles, ros_ranges),
        atol=1e-5,
    )


def test_mount_yaw_rotates_the_scan_into_the_body_frame() -> None:
    ranges = np.full(8, np.inf, dtype=np.float32)
    ranges[0] = 2.0  # straight ahead of the laser
    config = MappingConfig(scan_yaw_offset_rad=math.pi / 2)
    scan, _ = mapping.scan_from_ros(laser_scan(ranges), MappingState(), config)
    assert scan.angle_min_rad == pytest.approx(math.pi / 2)  # …is to the robot's left


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"ranges": []}, "empty"),
        ({"ranges": [1.0, 1.0], "angle_increment": 0.0}, "zero"),
        ({"ranges": [1.0], "angle_increment": 7.0}, "full turn"),
        ({"ranges": [1.0, 1.0], "range_max": 0.01}, "range_max"),
        ({"ranges": [1.0, 1.0], "range_max": math.nan}, "range_max"),
        ({"ranges": [1.0, 1.0], "angle_min": math.nan}, "angle_min"),
    ],
)
def test_bad_scans_are_refused(kwargs: dict[str, Any], match: str) -> None:
    ranges = kwargs.pop("ranges")
    if "angle_increment" not in kwargs and not ranges:
        kwargs["angle_increment"] = 0.1
    with pytest.raises(MappingError, match=match):
        mapping.scan_from_ros(laser_scan(ranges, **kwargs), MappingState(), AT_BASE)


# --- time and ticks ----------------------------------------------------------------------------


def test_t_s_is_ros_time_and_ticks_are_its_control_periods() -> None:
    """t_s is the stamp itself (one time base for every adapter), whatever came first; a tick
    is the control period (50 Hz) the stamp falls in, not a count of messages."""
    config, state = AT_BASE, MappingState()
    base_ns = STAMP_NS + 3_000_000  # 12.65 periods past a whole second: no rounding tie
    odom0, state = mapping.odom_from_ros(odometry(stamp_ns=base_ns), state, config)
    scan0, state = mapping.scan_from_ros(
        laser_scan([1.0], stamp_ns=base_ns + 5_000_000), state, config
    )
    odom1, state = mapping.odom_from_ros(odometry(stamp_ns=base_ns + 20_000_000), state, config)
    scan1, state = mapping.scan_from_ros(
        laser_scan([1.0], stamp_ns=base_ns + 205_000_000), state, config
    )
    t0_s = base_ns / 1_000_000_000
    # float64 at 1.7e9 s resolves 2.4e-7 s: far below any period the agents compare.
    assert (odom0.t_s, odom1.t_s) == (t0_s, pytest.approx(t0_s + 0.02, abs=1e-6))
    assert (scan0.t_s, scan1.t_s) == pytest.approx((t0_s + 0.005, t0_s + 0.205), abs=1e-6)
    k0 = round(t0_s * config.control_hz)
    assert (odom0.tick, odom1.tick, scan0.tick, scan1.tick) == (k0, k0 + 1, k0, k0 + 10)
    assert (state.odom_tick, state.scan_tick) == (k0 + 1, k0 + 10)


def test_sim_clock_ticks_are_the_worlds() -> None:
    """On the simulator's clock (tick k stamped k · dt, as world.ros2 serves it) every tick
    maps back to k, floats a hair either side of k periods included."""
    state = MappingState()
    for k in range(1, 2000):
        t_ns = round(k * 0.02 * 1e9)
        odom, state = mapping.odom_from_ros(odometry(stamp_ns=t_ns), state, AT_BASE)
        assert odom.tick == k


def test_ticks_never_go_back() -> None:
    """A stamp that steps back (a driver's jitter) or stays within a period keeps the tick: an
    agent takes a lower tick for a restarted clock and starts afresh."""
    state = MappingState()
    ticks = []
    for offset_ms in (0, 20, 15, 24, 40):
        odom, state = mapping.odom_from_ros(
            odometry(stamp_ns=STAMP_NS + 3_000_000 + offset_ms * 1_000_000), state, AT_BASE
        )
        ticks.append(odom.tick)
    assert [k - ticks[0] for k in ticks] == [0, 1, 1, 1, 2]


def test_receive_time_source_and_unstamped_messages() -> None:
    with pytest.raises(MappingError, match="stamp"):
        mapping.odom_from_ros(odometry(stamp_ns=0), MappingState(), AT_BASE)
    # Before the epoch (sec −1): no tick of the swarm's time base, dropped, not tick −1.
    with pytest.raises(MappingError, match=r"stamp\.sec: negative \(-1\)"):
        mapping.odom_from_ros(odometry(stamp_ns=-750_000_000), MappingState(), AT_BASE)
    with pytest.raises(MappingError, match=r"stamp\.sec: negative"):
        mapping.scan_from_ros(laser_scan([1.0], stamp_ns=-1), MappingState(), AT_BASE)
    config, state = MappingConfig(time_source="receive"), MappingState()
    a, state = mapping.odom_from_ros(odometry(stamp_ns=0), state, config, receive_ns=10**9)
    b, state = mapping.odom_from_ros(odometry(stamp_ns=0), state, config, receive_ns=15 * 10**8)
    assert (a.t_s, b.t_s) == (1.0, 1.5)


def test_a_command_is_stamped_with_the_tick_it_answers() -> None:
    """A TwistStamped carries the time of the odometry period its command answers (the whole
    loop's age is then readable at the robot and by the simulator's staleness rule); the
    adapter's own stops (tick 0) are stamped now."""
    odom, _ = mapping.odom_from_ros(
        odometry(stamp_ns=STAMP_NS + 3_000_000), MappingState(), AT_BASE
    )
    answer = Cmd(t_s=odom.t_s + 0.03, tick=odom.tick, v_mps=0.1, omega_radps=0.0)
    stamp_ns = mapping.cmd_stamp_ns(answer, AT_BASE, now_ns=STAMP_NS + 90_000_000)
    assert stamp_ns == round(odom.tick * 1e9 / AT_BASE.control_hz)
    assert abs(stamp_ns - (STAMP_NS + 3_000_000)) <= 10_000_000  # within half a period
    stop = Cmd(t_s=0.0, tick=0, v_mps=0.0, omega_radps=0.0)
    assert mapping.cmd_stamp_ns(stop, AT_BASE, now_ns=123) == 123


def test_adapters_started_apart_share_one_time_base() -> None:
    """Two adapters whose first messages are 3 s apart stamp the same instant alike, t_s and
    tick: agents compare their neighbours' Peers by tick."""
    config = AT_BASE
    _, early = mapping.odom_from_ros(odometry(stamp_ns=STAMP_NS), MappingState(), config)
    late = MappingState()
    at_ns = STAMP_NS + 3_000_000_000
    a, _ = mapping.odom_from_ros(odometry(stamp_ns=at_ns), early, config)
    b, _ = mapping.odom_from_ros(odometry(stamp_ns=at_ns), late, config)
    assert (a.t_s, a.tick) == (b.t_s, b.tick)


# --- /odom → Odom ------------------------------------------------------------------------------


@pytest.mark.parametrize("yaw", [-3.1, -1.0, 0.0, 0.5, 1.5707963, 3.1])
def test_yaw_from_the_quaternion(yaw: float) -> None:
    config = MappingConfig(relative_pose=False)
    odom, _ = mapping.odom_from_ros(odometry(x=1.0, y=2.0, yaw=yaw), MappingState(), config)
    assert odom.theta_rad == pytest.approx(yaw, abs=1e-9)
    assert (odom.x_m, odom.y_m) == (1.0, 2.0)
    q = (0.0, 0.0, 2 * math.sin(yaw / 2), 2 * math.cos(yaw / 2))  # not normalized
    odom, _ = mapping.odom_from_ros(odometry(quaternion=q), MappingState(), config)
    assert odom.theta_rad == pytest.approx(yaw, abs=1e-9)


def test_yaw_with_a_small_tilt() -> None:
    """Roll 0.05 then pitch 0.03 then yaw 0.8 (z-y-x): the heading is still 0.8."""
    r, p, y = 0.05, 0.03, 0.8
    cr, sr, cp, sp, cy, sy = (math.cos(r / 2), math.sin(r / 2), math.cos(p / 2), math.sin(p / 2),
                              math.cos(y / 2), math.sin(y / 2))  # fmt: skip
    q = (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )
    config = MappingConfig(relative_pose=False)
    odom, _ = mapping.odom_from_ros(odometry(quaternion=q), MappingState(), config)
    assert odom.theta_rad == pytest.approx(0.8, abs=1e-9)


def test_bad_quaternion_is_refused() -> None:
    with pytest.raises(MappingError, match="orientation"):
        mapping.odom_from_ros(odometry(quaternion=(0, 0, 0, 0)), MappingState(), AT_BASE)


def test_pose_is_relative_to_the_start_and_placed_at_the_start_pose() -> None:
    """The robot's odometry frame starts at (1, −0.5, 0.3); the scenario start is (−2, 0, 0)."""
    config = MappingConfig(start=Pose2(x_m=-2.0, y_m=0.0, theta_rad=0.0))
    x0, y0, th0 = 1.0, -0.5, 0.3
    first, state = mapping.odom_from_ros(odometry(x=x0, y=y0, yaw=th0), MappingState(), config)
    assert (first.x_m, first.y_m, first.theta_rad) == pytest.approx((-2.0, 0.0, 0.0), abs=1e-12)
    # 1.5 m straight ahead, turned by 0.2: world x grows by 1.5
    c, s = math.cos(th0), math.sin(th0)
    ahead = odometry(x=x0 + 1.5 * c, y=y0 + 1.5 * s, yaw=th0 + 0.2, stamp_ns=STAMP_NS + 10**9)
    odom, state = mapping.odom_from_ros(ahead, state, config)
    assert (odom.x_m, odom.y_m, odom.theta_rad) == pytest.approx((-0.5, 0.0, 0.2), abs=1e-12)
    # 1 m to the robot's left of the start: world y = +1
    left = odometry(x=x0 - s, y=y0 + c, yaw=th0, stamp_ns=STAMP_NS + 2 * 10**9)
    odom, state = mapping.odom_from_ros(left, state, config)
    assert (odom.x_m, odom.y_m, odom.theta_rad) == pytest.approx((-2.0, 1.0, 0.0), abs=1e-12)
    # headings wrap to (−π, π]
    turned = odometry(x=x0, y=y0, yaw=th0 + 3.0, stamp_ns=STAMP_NS + 3 * 10**9)
    odom, _ = mapping.odom_from_ros(turned, state, MappingConfig(start=Pose2(0.0, 0.0, 1.0)))
    assert odom.theta_rad == pytest.approx(4.0 - 2 * math.pi)


def test_absolute_pose_and_body_twist() -> None:
    config = MappingConfig(relative_pose=False, start=Pose2(5.0, 5.0, 1.0))  # start unused
    odom, _ = mapping.odom_from_ros(
        odometry(x=0.4, y=-0.2, yaw=0.1, v=0.15, omega=-0.7), MappingState(), config
    )
    assert (odom.x_m, odom.y_m) == (0.4, -0.2)
    assert (odom.v_mps, odom.omega_radps) == (0.15, -0.7)
    assert Odom.decode(odom.encode()) == odom


# --- Cmd → /cmd_vel ----------------------------------------------------------------------------


def test_cmd_to_twist_stamped_is_clamped_and_stamped() -> None:
    config = MappingConfig(limits=CommandLimits(v_max_mps=0.22, omega_max_radps=2.84))
    cmd = Cmd(t_s=1.0, tick=3, v_mps=1.0, omega_radps=-5.0)
    msg = mapping.cmd_to_ros(cmd, config, stamp_ns=STAMP_NS, types=mapping.rosbags_types())
    assert msg.__msgtype__ == mapping.TWIST_STAMPED
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_700_000_000, 250_000_000)
    assert msg.header.frame_id == "base_link"
    assert (msg.twist.linear.x, msg.twist.angular.z) == (0.22, -2.84)
    assert (msg.twist.linear.y, msg.twist.linear.z, msg.twist.angular.x, msg.twist.angular.y) == (
        0.0,
        0.0,
        0.0,
        0.0,
    )
    inside = Cmd(t_s=1.0, tick=3, v_mps=-0.1, omega_radps=0.5)
    assert mapping.clamp_cmd(inside, config.limits) == (-0.1, 0.5)
    nan = Cmd(t_s=1.0, tick=3, v_mps=math.nan, omega_radps=math.inf)
    assert mapping.clamp_cmd(nan, config.limits) == (0.0, 0.0)


def test_cmd_to_twist() -> None:
    config = MappingConfig(
        cmd_type="twist", limits=CommandLimits(v_max_mps=0.1, omega_max_radps=1.0)
    )
    msg = mapping.cmd_to_ros(
        Cmd(t_s=0.0, tick=0, v_mps=0.05, omega_radps=2.0),
        config,
        stamp_ns=STAMP_NS,
        types=mapping.rosbags_types(),
    )
    assert msg.__msgtype__ == mapping.TWIST
    assert (msg.linear.x, msg.angular.z) == (0.05, 1.0)


def test_twist_stamped_cdr_bytes() -> None:
    """Hand-built CDR: encapsulation, stamp, frame_id (length incl. NUL), pad to 8, 6 doubles."""
    cdr = mapping.cmd_to_cdr(
        Cmd(t_s=0.0, tick=0, v_mps=0.125, omega_radps=-0.5), AT_BASE, stamp_ns=STAMP_NS
    )
    expected = (
        b"\x00\x01\x00\x00"
        + struct.pack("<iI", 1_700_000_000, 250_000_000)
        + struct.pack("<I", 10)
        + b"base_link\x00"
        + b"\x00\x00"
        + struct.pack("<6d", 0.125, 0.0, 0.0, 0.0, 0.0, -0.5)
    )
    assert cdr == expected and len(cdr) == 76
    assert mapping.velocity_from_cdr(cdr, "twist_stamped") == (0.125, -0.5)


def test_twist_cdr_bytes() -> None:
    config = MappingConfig(cmd_type="twist")
    cdr = mapping.cmd_to_cdr(Cmd(t_s=0.0, tick=0, v_mps=0.2, omega_radps=1.5), config, stamp_ns=0)
    assert cdr == b"\x00\x01\x00\x00" + struct.pack("<6d", 0.2, 0.0, 0.0, 0.0, 0.0, 1.5)
    assert mapping.velocity_from_cdr(cdr, "twist") == (0.2, 1.5)


# --- CDR round trips ---------------------------------------------------------------------------


def test_laser_scan_cdr_round_trip_field_by_field() -> None:
    ranges = np.array([0.5, np.nan, np.inf, -np.inf, 0.0, 3.4, 1e-3, 2.0], dtype=np.float32)
    ros = laser_scan(ranges, angle_min=-0.5, angle_increment=0.1, range_min=0.12, range_max=3.5)
    cdr = mapping.encode_cdr(ros, mapping.LASER_SCAN)
    assert cdr[:4] == b"\x00\x01\x00\x00"
    back = mapping.decode_cdr(cdr, mapping.LASER_SCAN)
    assert back.header == ros.header
    for name in ("angle_min", "angle_max", "angle_increment", "time_increment", "scan_time"):
        assert getattr(back, name) == pytest.approx(getattr(ros, name), rel=1e-7), name
    assert (back.range_min, back.range_max) == pytest.approx((0.12, 3.5), rel=1e-7)
    np.testing.assert_array_equal(back.ranges, ranges)  # NaN where NaN, ±inf where ±inf
    np.testing.assert_array_equal(back.intensities, ros.intensities)
    scan, state = mapping.scan_from_cdr(cdr, MappingState(), AT_BASE)
    np.testing.assert_array_equal(
        scan.ranges_m, np.float32([0.5, np.inf, np.inf, np.inf, np.inf, 3.4, np.inf, 2.0])
    )
    assert scan.angle_min_rad == pytest.approx(-0.5) and scan.angle_increment_rad == pytest.approx(
        0.1
    )
    t_s = STAMP_NS / 1_000_000_000
    assert (scan.t_s, scan.tick, state.scan_tick) == (t_s, round(t_s * 50), round(t_s * 50))


def test_odometry_cdr_round_trip_field_by_field() -> None:
    ros = odometry(x=1.25, y=-0.75, yaw=2.0, v=0.2, omega=-1.1)
    cdr = mapping.encode_cdr(ros, mapping.ODOMETRY)
    back = mapping.decode_cdr(cdr, mapping.ODOMETRY)
    assert back.header == ros.header and back.child_frame_id == "base_footprint"
    assert back.pose.pose.position == ros.pose.pose.position
    assert back.pose.pose.orientation == ros.pose.pose.orientation
    np.testing.assert_array_equal(back.pose.covariance, ros.pose.covariance)
    assert back.twist.twist.linear == ros.twist.twist.linear
    assert back.twist.twist.angular == ros.twist.twist.angular
    odom, _ = mapping.odom_from_cdr(cdr, MappingState(), MappingConfig(relative_pose=False))
    assert (odom.x_m, odom.y_m, odom.v_mps, odom.omega_radps) == (1.25, -0.75, 0.2, -1.1)
    assert odom.theta_rad == pytest.approx(2.0)


@pytest.mark.parametrize("cmd_type", ["twist_stamped", "twist"])
def test_twist_cdr_round_trip_through_rosbags(cmd_type: str) -> None:
    config = MappingConfig(cmd_type=cmd_type, cmd_frame_id="base_footprint")
    cdr = mapping.cmd_to_cdr(
        Cmd(t_s=0.0, tick=0, v_mps=-0.2, omega_radps=0.75), config, stamp_ns=STAMP_NS
    )
    back = TS.deserialize_cdr(cdr, mapping.CMD_TYPES[cmd_type])  # rosbags directly
    twist = back.twist if cmd_type == "twist_stamped" else back
    assert (twist.linear.x, twist.linear.y, twist.linear.z) == (-0.2, 0.0, 0.0)
    assert (twist.angular.x, twist.angular.y, twist.angular.z) == (0.0, 0.0, 0.75)
    if cmd_type == "twist_stamped":
        assert back.header.frame_id == "base_footprint"
        assert (back.header.stamp.sec, back.header.stamp.nanosec) == (1_700_000_000, 250_000_000)


@pytest.mark.parametrize(
    "raw",
    [b"", b"\x00\x01", b"\x01\x00\x00\x00" + bytes(48), b"\x00\x01\x00\x00" + bytes(20)],
    ids=["empty", "header-only", "bad-encapsulation", "truncated"],
)
def test_bad_cdr_is_a_mapping_error(raw: bytes) -> None:
    with pytest.raises(MappingError):
        mapping.odom_from_cdr(raw, MappingState(), AT_BASE)
    with pytest.raises(MappingError):
        mapping.scan_from_cdr(raw, MappingState(), AT_BASE)

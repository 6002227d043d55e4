"""ROS 2 ↔ swarm message mapping: every line of it, shared by both backends (pure code).

ROS 2 side (TurtleBot3 on Jazzy)            swarm side (``swarm.messages``)
``/scan``    sensor_msgs/msg/LaserScan   →  ``Scan``
``/odom``    nav_msgs/msg/Odometry       →  ``Odom``
``/cmd_vel`` geometry_msgs/msg/TwistStamped (or Twist, ``cmd_type="twist"``)  ←  ``Cmd``

The functions take and return message *objects* with the ROS 2 field names (rosbags' Jazzy
classes on the rmw_zenoh backend, rclpy's generated classes on the rclpy backend: both have the
same attributes and keyword constructors, see :class:`RosTypes`), and the ``*_cdr`` variants
take and return the CDR bytes that travel on the rmw_zenoh wire (rosbags' serializer with the
``Stores.ROS2_JAZZY`` typestore: a 4-byte encapsulation header, then little-endian CDR).

Conventions (DESIGN.md, Frames and units):

* **Scan**: beam i is at ``angle_min + i·angle_increment`` in the body frame (x forward, y
  left), ``inf`` = no return. A ROS scan has the same convention in the laser frame; the mount
  yaw ``scan_yaw_offset_rad`` (TurtleBot3: 0) rotates it into the body frame, and its position
  (``scan_x_m``, ``scan_y_m``; a Burger's ``base_scan`` is 3.2 cm behind ``base_link``) moves
  every return to where it is from ``base_link`` (:func:`swarm.geometry.recentre_ranges`: exact
  range, bearing to the nearest beam; the band widens by the mount's distance). NaN, negative,
  out-of-range values and returns below ``max(range_min, min_range_floor_m)`` become ``inf``
  (an LDS-02 reports ``range_min = 0`` and 0.0 for "no echo"). Any beam count is accepted (the
  LDS-02 varies from scan to scan); a scan whose last beam wraps onto the first (``angle_max =
  angle_min + 2π`` inclusive) loses that duplicate beam; a negative increment (a sensor
  mounted upside down) is turned into the same beams in counter-clockwise order.
* **Odom**: planar pose, yaw from the quaternion. By default the pose is relative to the first
  odometry received and placed at ``start`` (the robot's start pose in the scenario's world
  frame): ``world_from_body = start ∘ odom0⁻¹ ∘ odom_from_body``. ``relative_pose=False`` uses
  the odometry frame as the world frame. ``v`` is ``twist.linear.x``, ``ω`` is
  ``twist.angular.z`` (body frame, as nav_msgs/Odometry states them).
* **Time**: ``t_s`` is the header stamp (or the receive time on the node's ROS clock,
  ``time_source="receive"``, for a driver that does not stamp) in seconds of ROS time: one time
  base for the whole swarm, so that an agent can compare its neighbours' messages with its own
  (DESIGN.md, Time; the robots' clocks synchronised, docs/decisions.md "One time base"). The
  agent's trajectory starts at the Assignment's ``t0_s`` on that same clock.
  ``tick`` is the control period the stamp falls in on that time base, ``round(t_s ·
  control_hz)`` (:func:`period_tick`; never going back): on the simulator's clock exactly the
  world's tick, and on every robot the same tick for the same instant. Agents compare their
  neighbours' Peers by tick (the newest one from an earlier tick than their own odometry's);
  a counter per adapter made the ticks of two robots unrelated, and a neighbour whose adapter
  had counted two more messages was never used (docs/decisions.md, "The circle through ROS 2").
* **Cmd**: clamped to the robot's limits (a NaN becomes 0), stamped by the caller with
  :func:`cmd_stamp_ns`: the time of the tick whose odometry it answers, so that whoever reads
  it (the simulator's bridge and its staleness rule, a driver's command timeout) sees how old
  the state behind it is, the whole loop included; the adapter's own stops are stamped now.

State is explicit: :class:`MappingState` in, a new one out.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from swarm.config.validate import real_field, string_field
from swarm.geometry import (
    BURGER_SCAN_X_M,
    Pose2,
    is_return,  # the one "no return" rule
    recentre_ranges,  # a scan from the laser's mount as seen from base_link
    wrap_angle,  # one angle convention, (−π, π], for the whole project
)
from swarm.messages import Cmd, Odom, Scan
from swarm.scenario import Timing

LASER_SCAN = "sensor_msgs/msg/LaserScan"
ODOMETRY = "nav_msgs/msg/Odometry"
TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
CMD_TYPES = {"twist_stamped": TWIST_STAMPED, "twist": TWIST}  # --cmd-type → ROS type
TIME_SOURCES = ("header", "receive")

TWO_PI = 2.0 * math.pi
# n beams × a float32 increment overshoot 2π a little; the Scan decoder (and the agent) allow
# this much, so a scan is cut to the beams that fit in 2π + this.
_FULL_TURN_SLACK_RAD = 1e-6
_NS_PER_S = 1_000_000_000


class MappingError(ValueError):
    """A ROS message cannot be mapped (bad CDR, bad fields); the message says which field."""


@functools.cache
def jazzy_typestore() -> Any:
    """The rosbags typestore of ROS 2 Jazzy's message definitions (built once, immutable).

    Imported here, not with the module: ``swarm`` builds its parser (``swarm hw``) without the
    ``ros`` extra installed; only a command that maps ROS messages needs rosbags."""
    try:
        from rosbags.typesys import Stores, get_typestore
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError(
            "the hardware adapter needs rosbags: pip install 'safeswarm[ros]'", name=exc.name
        ) from None
    return get_typestore(Stores.ROS2_JAZZY)


# --- configuration and state -------------------------------------------------------------------


@dataclass(frozen=True)
class CommandLimits:
    """The robot's actuator limits; every command is clamped to them (TurtleBot3 Burger)."""

    v_max_mps: float = 0.22
    omega_max_radps: float = 2.84

    def __post_init__(self) -> None:
        for name in ("v_max_mps", "omega_max_radps"):
            real_field(self, name, lo=0.0, lo_open=True)


@dataclass(frozen=True)
class MappingConfig:
    limits: CommandLimits = field(default_factory=CommandLimits)
    # Odometry: pose relative to the first odometry, placed at `start` (world frame); or, with
    # relative_pose=False, the odometry frame is the world frame.
    relative_pose: bool = True
    start: Pose2 = field(default_factory=Pose2)
    time_source: str = "header"  # "header": header.stamp; "receive": the caller's receive time
    min_range_floor_m: float = 0.05  # returns below max(range_min, this) are no return
    # The laser's mount in the body frame (base_link); a Burger's base_scan is 3.2 cm behind
    # base_link (turtlebot3_description). Applied where its ranges become body-frame points.
    scan_x_m: float = BURGER_SCAN_X_M
    scan_y_m: float = 0.0
    scan_yaw_offset_rad: float = 0.0  # yaw of the laser frame in the body frame (mounting)
    cmd_type: str = "twist_stamped"  # "twist_stamped" (TurtleBot3 on Jazzy) | "twist"
    cmd_frame_id: str = "base_link"  # header.frame_id of a TwistStamped
    # The swarm's control rate: a message's tick is the period of this rate its stamp falls in
    # (the scenario's [timing] control_hz; DESIGN.md's default without one).
    control_hz: float = Timing.control_hz

    def __post_init__(self) -> None:
        string_field(self, "time_source", choices=TIME_SOURCES)
        real_field(self, "control_hz", lo=1.0, hi=1000.0)
        string_field(self, "cmd_type", choices=tuple(CMD_TYPES))
        real_field(self, "min_range_floor_m", lo=0.0)
        real_field(self, "scan_yaw_offset_rad")
        real_field(self, "scan_x_m", lo=-1.0, hi=1.0)
        real_field(self, "scan_y_m", lo=-1.0, hi=1.0)


@dataclass(frozen=True)
class MappingState:
    odom_origin: Pose2 | None = None  # the first odometry pose, in the odometry frame
    odom_tick: int = -1  # tick of the latest Odom (-1: none yet)
    scan_tick: int = -1  # tick of the latest Scan


# --- small helpers ---------------------------------------------------------------------------


def yaw_from_quaternion(*, x: float, y: float, z: float, w: float) -> float:
    """Heading (rotation about z) of a unit quaternion; the quaternion is normalized first."""
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not (math.isfinite(norm) and norm > 1e-9):
        raise MappingError(f"pose.orientation: not a rotation ({x}, {y}, {z}, {w})")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _finite(name: str, value: Any) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise MappingError(f"{name}: not a number ({value!r})") from None
    if not math.isfinite(out):
        raise MappingError(f"{name}: not finite ({out})")
    return out


def _stamp_ns(header: Any) -> int:
    sec, nanosec = header.stamp.sec, header.stamp.nanosec
    if not (isinstance(sec, (int, np.integer)) and isinstance(nanosec, (int, np.integer))):
        raise MappingError("header.stamp: sec and nanosec must be integers")
    if not 0 <= nanosec < _NS_PER_S:
        raise MappingError(f"header.stamp.nanosec: out of range ({nanosec})")
    if sec < 0:  # before the epoch: no clock of the swarm's time base reads that
        raise MappingError(f"header.stamp.sec: negative ({sec})")
    return int(sec) * _NS_PER_S + int(nanosec)


def period_tick(t_s: float, *, control_hz: float, last_tick: int) -> int:
    """The tick of a message stamped ``t_s``: the control period it falls in on the swarm's
    one time base, never before ``last_tick`` (a stamp that steps back must not look like a
    restarted clock, which resets an agent). Rounded, not floored: the simulator stamps tick k
    with ``k · dt``, which floats put a hair below or above k periods."""
    return max(round(t_s * control_hz), last_tick)


def _time(header: Any, config: MappingConfig, receive_ns: int) -> float:
    """``t_s`` of a message: ROS time in seconds (the header stamp, or the receive time)."""
    if config.time_source == "header":
        t_ns = _stamp_ns(header)
        if t_ns == 0:
            raise MappingError(
                "header.stamp: zero (the driver does not stamp its messages; "
                "use time_source 'receive')"
            )
    else:
        t_ns = int(receive_ns)
    return t_ns / _NS_PER_S


# --- /scan → Scan ------------------------------------------------------------------------------


def scan_from_ros(
    msg: Any, state: MappingState, config: MappingConfig, *, receive_ns: int = 0
) -> tuple[Scan, MappingState]:
    """A sensor_msgs/LaserScan (object) as our Scan, and the next state."""
    ranges = np.array(msg.ranges, dtype=np.float32).reshape(-1)
    n = ranges.size
    if n == 0:
        raise MappingError("LaserScan.ranges: empty")
    angle_min = _finite("LaserScan.angle_min", msg.angle_min)
    inc = _finite("LaserScan.angle_increment", msg.angle_increment)
    if inc == 0.0:
        raise MappingError("LaserScan.angle_increment: zero")
    if inc < 0.0:  # clockwise beams: the same rays, listed counter-clockwise
        angle_min += (n - 1) * inc
        inc = -inc
        ranges = ranges[::-1]
    beams_per_turn = math.floor((TWO_PI + _FULL_TURN_SLACK_RAD) / inc)
    if beams_per_turn * inc > TWO_PI + _FULL_TURN_SLACK_RAD:  # the quotient rounded up
        beams_per_turn -= 1
    if beams_per_turn < 1:
        raise MappingError(f"LaserScan.angle_increment: {inc} rad exceeds a full turn")
    if n > beams_per_turn:  # the last beam(s) wrap onto the first ones: drop the duplicates
        ranges = ranges[:beams_per_turn]
    range_min = float(msg.range_min)
    if not (math.isfinite(range_min) and range_min >= 0.0):
        range_min = 0.0
    range_min = max(range_min, config.min_range_floor_m)
    range_max = _finite("LaserScan.range_max", msg.range_max)
    if not range_max > range_min:
        raise MappingError(
            f"LaserScan.range_max: {range_max} m is not above the shortest valid range "
            f"{range_min} m"
        )
    with np.errstate(invalid="ignore"):  # NaN compares False: no return
        valid = is_return(ranges, range_min, range_max)
    out = np.where(valid, ranges, np.float32(np.inf)).astype("<f4")
    angle_min_body = wrap_angle(angle_min + config.scan_yaw_offset_rad)
    mount_m = (config.scan_x_m, config.scan_y_m)
    if mount_m != (0.0, 0.0):  # the wire's scan is seen from base_link (DESIGN.md, Frames)
        out = recentre_ranges(
            out, angle_min_rad=angle_min_body, angle_increment_rad=inc, origin_m=mount_m
        ).astype("<f4")
        reach_m = math.hypot(*mount_m)
        range_min, range_max = max(0.0, range_min - reach_m), range_max + reach_m
    t_s = _time(msg.header, config, receive_ns)
    tick = period_tick(t_s, control_hz=config.control_hz, last_tick=state.scan_tick)
    scan = Scan(
        t_s=t_s,
        tick=tick,
        angle_min_rad=angle_min_body,
        angle_increment_rad=inc,
        range_min_m=range_min,
        range_max_m=range_max,
        ranges_m=out,
    )
    return scan, replace(state, scan_tick=tick)


# --- /odom → Odom ------------------------------------------------------------------------------


def odom_from_ros(
    msg: Any, state: MappingState, config: MappingConfig, *, receive_ns: int = 0
) -> tuple[Odom, MappingState]:
    """A nav_msgs/Odometry (object) as our planar Odom, and the next state."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    pose = Pose2(
        x_m=_finite("Odometry.pose.pose.position.x", p.x),
        y_m=_finite("Odometry.pose.pose.position.y", p.y),
        theta_rad=yaw_from_quaternion(
            x=_finite("orientation.x", q.x),
            y=_finite("orientation.y", q.y),
            z=_finite("orientation.z", q.z),
            w=_finite("orientation.w", q.w),
        ),
    )
    v_mps = _finite("Odometry.twist.twist.linear.x", msg.twist.twist.linear.x)
    omega_radps = _finite("Odometry.twist.twist.angular.z", msg.twist.twist.angular.z)
    t_s = _time(msg.header, config, receive_ns)
    if config.relative_pose:
        if state.odom_origin is None:
            state = replace(state, odom_origin=pose)
        assert state.odom_origin is not None
        pose = config.start.compose(state.odom_origin.inverse().compose(pose))
    tick = period_tick(t_s, control_hz=config.control_hz, last_tick=state.odom_tick)
    odom = Odom(
        t_s=t_s,
        tick=tick,
        x_m=pose.x_m,
        y_m=pose.y_m,
        theta_rad=pose.theta_rad,
        v_mps=v_mps,
        omega_radps=omega_radps,
    )
    return odom, replace(state, odom_tick=tick)


# --- Cmd → /cmd_vel ----------------------------------------------------------------------------


@dataclass(frozen=True)
class RosTypes:
    """Constructors of the message classes a command is built from (keyword arguments only):
    rosbags' (:func:`rosbags_types`) or rclpy's generated classes."""

    time: Callable[..., Any]  # builtin_interfaces/msg/Time(sec, nanosec)
    header: Callable[..., Any]  # std_msgs/msg/Header(stamp, frame_id)
    vector3: Callable[..., Any]  # geometry_msgs/msg/Vector3(x, y, z)
    twist: Callable[..., Any]  # geometry_msgs/msg/Twist(linear, angular)
    twist_stamped: Callable[..., Any]  # geometry_msgs/msg/TwistStamped(header, twist)


@functools.cache
def rosbags_types() -> RosTypes:
    t = jazzy_typestore().types
    return RosTypes(
        time=t["builtin_interfaces/msg/Time"],
        header=t["std_msgs/msg/Header"],
        vector3=t["geometry_msgs/msg/Vector3"],
        twist=t[TWIST],
        twist_stamped=t[TWIST_STAMPED],
    )


def clamp_cmd(cmd: Cmd, limits: CommandLimits) -> tuple[float, float]:
    """(v_mps, omega_radps) of ``cmd`` clamped to the limits; a non-finite value becomes 0."""

    def clamp(value: float, bound: float) -> float:
        return min(max(value, -bound), bound) if math.isfinite(value) else 0.0

    return clamp(cmd.v_mps, limits.v_max_mps), clamp(cmd.omega_radps, limits.omega_max_radps)


def cmd_stamp_ns(cmd: Cmd, config: MappingConfig, *, now_ns: int) -> int:
    """The header stamp of ``cmd`` as a TwistStamped: the start of the control period it
    answers (its tick, :func:`period_tick`) on the robot's ROS clock; ``now_ns`` for a command
    with no such tick (tick 0: the adapter's own stops)."""
    if cmd.tick <= 0:
        return int(now_ns)
    return round(cmd.tick * _NS_PER_S / config.control_hz)


def cmd_to_ros(cmd: Cmd, config: MappingConfig, *, stamp_ns: int, types: RosTypes) -> Any:
    """Our Cmd as a TwistStamped (or Twist) object, clamped, stamped ``stamp_ns``."""
    v_mps, omega_radps = clamp_cmd(cmd, config.limits)
    twist = types.twist(
        linear=types.vector3(x=v_mps, y=0.0, z=0.0),
        angular=types.vector3(x=0.0, y=0.0, z=omega_radps),
    )
    if config.cmd_type == "twist":
        return twist
    sec, nanosec = divmod(int(stamp_ns), _NS_PER_S)
    header = types.header(stamp=types.time(sec=sec, nanosec=nanosec), frame_id=config.cmd_frame_id)
    return types.twist_stamped(header=header, twist=twist)


def velocity_from_ros(msg: Any) -> tuple[float, float]:
    """(v_mps, omega_radps) of a Twist or TwistStamped object (the inverse of cmd_to_ros)."""
    twist = msg.twist if hasattr(msg, "header") else msg
    return (
        _finite("twist.linear.x", twist.linear.x),
        _finite("twist.angular.z", twist.angular.z),
    )


# --- CDR bytes ---------------------------------------------------------------------------------


def encode_cdr(msg: Any, ros_type: str) -> bytes:
    """``msg`` serialized as CDR (little endian, with its 4-byte encapsulation header)."""
    return bytes(jazzy_typestore().serialize_cdr(msg, ros_type))


def decode_cdr(data: bytes | bytearray | memoryview, ros_type: str) -> Any:
    """CDR bytes as a rosbags message object; raise MappingError (only) on bad bytes."""
    raw = bytes(data)
    if len(raw) < 4 or raw[0] != 0 or raw[1] not in (0, 1):
        raise MappingError(f"{ros_type}: not a CDR payload (header {raw[:4].hex()})")
    try:
        return jazzy_typestore().deserialize_cdr(raw, ros_type)
    except Exception as exc:  # rosbags raises SerdeError, struct errors, ...: all mean "bad CDR"
        raise MappingError(f"{ros_type}: bad CDR ({type(exc).__name__}: {exc})") from None


def scan_from_cdr(
    data: bytes | bytearray | memoryview,
    state: MappingState,
    config: MappingConfig,
    *,
    receive_ns: int = 0,
) -> tuple[Scan, MappingState]:
    return scan_from_ros(decode_cdr(data, LASER_SCAN), state, config, receive_ns=receive_ns)


def odom_from_cdr(
    data: bytes | bytearray | memoryview,
    state: MappingState,
    config: MappingConfig,
    *,
    receive_ns: int = 0,
) -> tuple[Odom, MappingState]:
    return odom_from_ros(decode_cdr(data, ODOMETRY), state, config, receive_ns=receive_ns)


def cmd_to_cdr(cmd: Cmd, config: MappingConfig, *, stamp_ns: int) -> bytes:
    msg = cmd_to_ros(cmd, config, stamp_ns=stamp_ns, types=rosbags_types())
    return encode_cdr(msg, CMD_TYPES[config.cmd_type])


def velocity_from_cdr(data: bytes | bytearray | memoryview, cmd_type: str) -> tuple[float, float]:
    """(v_mps, omega_radps) of CDR bytes of the ``cmd_type`` ("twist_stamped" | "twist")."""
    return velocity_from_ros(decode_cdr(data, CMD_TYPES[cmd_type]))

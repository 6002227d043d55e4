"""Message codecs: msgpack maps with a schema version; numeric arrays as float32 LE bytes.

Every decoder validates types, shapes, finiteness and ranges and raises :class:`DecodeError`
(never anything else) on bad input, so a node can drop and count a bad message without
crashing and without acting on it. Field names follow DESIGN.md's wire contract.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import msgpack
import numpy as np

SCHEMA = 1
MAX_BEAMS = 8192


class QpStatus(IntEnum):
    """Outcome of one control step (telemetry, run record)."""

    NO_QP = 0  # tracking mode: no safety filter ran
    OK = 1  # the QP solved and its solution passed the feasibility check
    INFEASIBLE = 2  # the QP had no solution or the solver failed: braking fallback applied
    NO_COMMAND = 3  # the world received no command for this tick (robot stopped)


class DecodeError(ValueError):
    """A payload is not a valid message; the message says which field is wrong."""


def _unpack(payload: bytes | bytearray | memoryview, kind: str) -> dict[str, Any]:
    try:
        obj = msgpack.unpackb(bytes(payload), raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises many types; all mean "not msgpack"
        raise DecodeError(f"{kind}: not a msgpack payload ({type(exc).__name__})") from None
    if not isinstance(obj, dict):
        raise DecodeError(f"{kind}: expected a map, got {type(obj).__name__}")
    if obj.get("schema") != SCHEMA:
        raise DecodeError(f"{kind}.schema: expected {SCHEMA}, got {obj.get('schema')!r}")
    return obj


def _num(obj: dict[str, Any], kind: str, key: str, *, finite: bool = True) -> float:
    value = obj.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DecodeError(f"{kind}.{key}: expected a number, got {type(value).__name__}")
    value = float(value)
    if finite and not math.isfinite(value):
        raise DecodeError(f"{kind}.{key}: not finite ({value})")
    return value


def _int(obj: dict[str, Any], kind: str, key: str) -> int:
    value = obj.get(key)
    if isinstance(value, bool) or not isinstance(value, int):
        raise DecodeError(f"{kind}.{key}: expected an integer, got {type(value).__name__}")
    if value < 0 or value >= 2**63:
        raise DecodeError(f"{kind}.{key}: out of range ({value})")
    return value


def _pack(obj: dict[str, Any]) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)


@dataclass(frozen=True)
class Odom:
    """Planar odometry (nav_msgs/Odometry in the plane): pose in the world frame, body twist."""

    t_s: float
    tick: int
    x_m: float
    y_m: float
    theta_rad: float
    v_mps: float
    omega_radps: float

    def encode(self) -> bytes:
        return _pack(
            {
                "schema": SCHEMA,
                "t_s": self.t_s,
                "tick": self.tick,
                "x_m": self.x_m,
                "y_m": self.y_m,
                "theta_rad": self.theta_rad,
                "v_mps": self.v_mps,
                "omega_radps": self.omega_radps,
            }
        )

    @classmethod
    def decode(cls, payload: bytes | bytearray | memoryview) -> Odom:
        o = _unpack(payload, "Odom")
        return cls(
            t_s=_num(o, "Odom", "t_s"),
            tick=_int(o, "Odom", "tick"),
            x_m=_num(o, "Odom", "x_m"),
            y_m=_num(o, "Odom", "y_m"),
            theta_rad=_num(o, "Odom", "theta_rad"),
            v_mps=_num(o, "Odom", "v_mps"),
            omega_radps=_num(o, "Odom", "omega_radps"),
        )


@dataclass(frozen=True)
class Cmd:
    """A velocity command (geometry_msgs/Twist in the plane), body frame."""

    t_s: float
    tick: int
    v_mps: float
    omega_radps: float

    def encode(self) -> bytes:
        return _pack(
            {
                "schema": SCHEMA,
                "t_s": self.t_s,
                "tick": self.tick,
                "v_mps": self.v_mps,
                "omega_radps": self.omega_radps,
            }
        )

    @classmethod
    def decode(cls, payload: bytes | bytearray | memoryview) -> Cmd:
        o = _unpack(payload, "Cmd")
        return cls(
            t_s=_num(o, "Cmd", "t_s"),
            tick=_int(o, "Cmd", "tick"),
            v_mps=_num(o, "Cmd", "v_mps"),
            omega_radps=_num(o, "Cmd", "omega_radps"),
        )


@dataclass(frozen=True)
class Scan:
    """A planar laser scan (sensor_msgs/LaserScan) in the body frame; ``inf`` = no return."""

    t_s: float
    tick: int
    angle_min_rad: float
    angle_increment_rad: float
    range_min_m: float
    range_max_m: float
    ranges_m: np.ndarray  # (beams,) float32; read-only view when decoded

    def encode(self) -> bytes:
        ranges = np.ascontiguousarray(self.ranges_m, dtype="<f4")
        return _pack(
            {
                "schema": SCHEMA,
                "t_s": self.t_s,
                "tick": self.tick,
                "angle_min_rad": self.angle_min_rad,
                "angle_increment_rad": self.angle_increment_rad,
                "range_min_m": self.range_min_m,
                "range_max_m": self.range_max_m,
                "ranges_m": ranges.tobytes(),
            }
        )

    @classmethod
    def decode(cls, payload: bytes | bytearray | memoryview) -> Scan:
        o = _unpack(payload, "Scan")
        raw = o.get("ranges_m")
        if not isinstance(raw, bytes):
            raise DecodeError(f"Scan.ranges_m: expected bytes, got {type(raw).__name__}")
        if len(raw) % 4 or not 0 < len(raw) // 4 <= MAX_BEAMS:
            raise DecodeError(f"Scan.ranges_m: {len(raw)} bytes is not 1..{MAX_BEAMS} float32")
        ranges = np.frombuffer(raw, dtype="<f4")
        if np.isnan(ranges).any() or (ranges < 0).any():
            raise DecodeError("Scan.ranges_m: NaN or negative range (use inf for no return)")
        inc = _num(o, "Scan", "angle_increment_rad")
        if not 0 < abs(inc) * len(ranges) <= 2 * math.pi + 1e-6:
            raise DecodeError(
                f"Scan.angle_increment_rad: {len(ranges)} beams × {inc} rad do not fit in 2π"
            )
        rmin = _num(o, "Scan", "range_min_m")
        rmax = _num(o, "Scan", "range_max_m")
        if not 0 <= rmin < rmax:
            raise DecodeError(f"Scan.range_min_m/range_max_m: need 0 ≤ min < max ({rmin}, {rmax})")
        return cls(
            t_s=_num(o, "Scan", "t_s"),
            tick=_int(o, "Scan", "tick"),
            angle_min_rad=_num(o, "Scan", "angle_min_rad"),
            angle_increment_rad=inc,
            range_min_m=rmin,
            range_max_m=rmax,
            ranges_m=ranges,
        )


@dataclass(frozen=True)
class Peer:
    """What a robot tells its neighbours in mode ``state``: its disc and its motion."""

    t_s: float
    tick: int
    id: int
    x_m: float
    y_m: float
    vx_mps: float
    vy_mps: float
    ax_mps2: float
    ay_mps2: float
    radius_m: float

    def encode(self) -> bytes:
        return _pack(
            {
                "schema": SCHEMA,
                "t_s": self.t_s,
                "tick": self.tick,
                "id": self.id,
                "x_m": self.x_m,
                "y_m": self.y_m,
                "vx_mps": self.vx_mps,
                "vy_mps": self.vy_mps,
                "ax_mps2": self.ax_mps2,
                "ay_mps2": self.ay_mps2,
                "radius_m": self.radius_m,
            }
        )

    @classmethod
    def decode(cls, payload: bytes | bytearray | memoryview) -> Peer:
        o = _unpack(payload, "Peer")
        radius = _num(o, "Peer", "radius_m")
        if not 0 < radius <= 10:
            raise DecodeError(f"Peer.radius_m: out of range ({radius})")
        return cls(
            t_s=_num(o, "Peer", "t_s"),
            tick=_int(o, "Peer", "tick"),
            id=_int(o, "Peer", "id"),
            x_m=_num(o, "Peer", "x_m"),
            y_m=_num(o, "Peer", "y_m"),
            vx_mps=_num(o, "Peer", "vx_mps"),
            vy_mps=_num(o, "Peer", "vy_mps"),
            ax_mps2=_num(o, "Peer", "ax_mps2"),
            ay_mps2=_num(o, "Peer", "ay_mps2"),
            radius_m=radius,
        )

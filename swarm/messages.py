"""Message codecs: msgpack maps with a schema version; numeric arrays as float32 LE bytes.

Every message is a frozen dataclass whose field annotations are its wire schema:

* ``float``         a finite number        (``float | None``: or None; a NaN is sent as nil)
* ``int``           an integer in [0, 2⁶³)           (``int | None``: or nil)
* ``str``, ``bool`` as is;  ``dict``: a map (the resolved scenario in an Assignment)
* ``np.ndarray``    raw little-endian float32 bytes; ``field(metadata={"cols": k})`` gives the
                    decoded shape (n, k), ``{"cols": 0}`` a flat vector

Every decoder validates types, shapes, finiteness and ranges and raises :class:`DecodeError`
(never anything else) on bad input, so a node can drop and count a bad message without crashing
and without acting on it. Field names follow DESIGN.md's wire contract; the four messages that
cross to hardware (Odom, Scan, Cmd, Peer) have exactly the fields DESIGN.md fixes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from enum import IntEnum
from typing import Any, ClassVar, TypeVar

import msgpack
import numpy as np

SCHEMA = 1
MAX_ARRAY_VALUES = 1 << 16  # no message carries more floats than this
MAX_PAYLOAD_BYTES = 1 << 20


class QpStatus(IntEnum):
    """Outcome of one control step (telemetry, run record)."""

    NO_QP = 0  # tracking mode: no safety filter ran
    OK = 1  # the QP solved and its solution passed the feasibility check
    INFEASIBLE = 2  # the QP had no solution or the solver failed: braking fallback applied
    NO_COMMAND = 3  # the world received no command for this tick (robot stopped)


class DecodeError(ValueError):
    """A payload is not a valid message; the message says which field is wrong."""


_MISSING: Any = object()


def _number(kind: str, key: str, value: Any, *, nullable: bool) -> Any:
    if value is _MISSING:
        raise DecodeError(f"{kind}.{key}: missing")
    if value is None and nullable:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DecodeError(f"{kind}.{key}: expected a number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value):
        raise DecodeError(f"{kind}.{key}: not finite ({value})")
    return value


def _integer(kind: str, key: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise DecodeError(f"{kind}.{key}: expected an integer, got {type(value).__name__}")
    if not 0 <= value < 2**63:
        raise DecodeError(f"{kind}.{key}: out of range ({value})")
    return value


def _array(kind: str, key: str, value: Any, cols: int) -> np.ndarray:
    if not isinstance(value, bytes):
        raise DecodeError(f"{kind}.{key}: expected float32 bytes, got {type(value).__name__}")
    if len(value) % 4:
        raise DecodeError(f"{kind}.{key}: {len(value)} bytes is not a whole number of float32")
    n = len(value) // 4
    if n > MAX_ARRAY_VALUES:
        raise DecodeError(f"{kind}.{key}: {n} values exceed the limit of {MAX_ARRAY_VALUES}")
    a = np.frombuffer(value, dtype="<f4")
    if cols:
        if n % cols:
            raise DecodeError(f"{kind}.{key}: {n} values are not rows of {cols}")
        a = a.reshape(-1, cols)
    return a


M = TypeVar("M", bound="Message")


class Message:
    """Base of every wire message: generic, validated msgpack encode/decode."""

    _codec: ClassVar[list[tuple[str, str, int]]]  # (field name, annotation, cols)

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls._codec = []

    @classmethod
    def _fields(cls) -> list[tuple[str, str, int]]:
        if not cls._codec:
            cls._codec = [
                (f.name, str(f.type), int(f.metadata.get("cols", 0)))
                for f in fields(cls)  # type: ignore[arg-type]
            ]
        return cls._codec

    def encode(self) -> bytes:
        out: dict[str, Any] = {"schema": SCHEMA}
        for name, ann, _ in self._fields():
            value = getattr(self, name)
            if ann == "np.ndarray":
                value = np.ascontiguousarray(value, dtype="<f4").tobytes()
            elif ann == "float | None" and value is not None and math.isnan(value):
                value = None
            elif isinstance(value, IntEnum):
                value = int(value)
            out[name] = value
        return msgpack.packb(out, use_bin_type=True)

    @classmethod
    def decode(cls: type[M], payload: bytes | bytearray | memoryview) -> M:
        kind = cls.__name__
        raw = bytes(payload)
        if len(raw) > MAX_PAYLOAD_BYTES:
            raise DecodeError(f"{kind}: payload of {len(raw)} bytes exceeds {MAX_PAYLOAD_BYTES}")
        try:
            obj = msgpack.unpackb(raw, raw=False, strict_map_key=True)
        except Exception as exc:  # msgpack raises many types; all mean "not msgpack"
            raise DecodeError(f"{kind}: not a msgpack payload ({type(exc).__name__})") from None
        if not isinstance(obj, dict):
            raise DecodeError(f"{kind}: expected a map, got {type(obj).__name__}")
        if obj.get("schema") != SCHEMA:
            raise DecodeError(f"{kind}.schema: expected {SCHEMA}, got {obj.get('schema')!r}")
        kwargs: dict[str, Any] = {}
        for name, ann, cols in cls._fields():
            value = obj.get(name, _MISSING)
            if ann == "float":
                # Fast path for the common case, a finite float (inf − inf and NaN − NaN are NaN).
                if type(value) is float and value - value == 0.0:
                    kwargs[name] = value
                else:
                    kwargs[name] = _number(kind, name, value, nullable=False)
                continue
            if value is _MISSING:
                raise DecodeError(f"{kind}.{name}: missing")
            if ann == "int" and type(value) is int and 0 <= value < 2**63:
                kwargs[name] = value
            elif ann == "float | None":
                kwargs[name] = _number(kind, name, value, nullable=True)
            elif ann == "int":
                kwargs[name] = _integer(kind, name, value)
            elif ann == "int | None":
                kwargs[name] = None if value is None else _integer(kind, name, value)
            elif ann == "np.ndarray":
                kwargs[name] = _array(kind, name, value, cols)
            elif ann in ("str", "bool", "dict"):
                expected = {"str": str, "bool": bool, "dict": dict}[ann]
                if not isinstance(value, expected):
                    raise DecodeError(f"{kind}.{name}: expected {ann}, got {type(value).__name__}")
                kwargs[name] = value
            else:  # pragma: no cover - a programming error in a message definition
                raise TypeError(f"{kind}.{name}: unsupported annotation {ann!r}")
        msg = cls(**kwargs)
        msg.check()
        return msg

    def check(self) -> None:
        """Cross-field validation after decoding; raise DecodeError."""


@dataclass(frozen=True)
class Odom(Message):
    """Planar odometry (nav_msgs/Odometry in the plane): pose in the world frame, body twist."""

    t_s: float
    tick: int
    x_m: float
    y_m: float
    theta_rad: float
    v_mps: float
    omega_radps: float


@dataclass(frozen=True)
class Cmd(Message):
    """A velocity command (geometry_msgs/Twist in the plane), body frame."""

    t_s: float
    tick: int
    v_mps: float
    omega_radps: float

    def check(self) -> None:
        if abs(self.v_mps) > 100 or abs(self.omega_radps) > 100:
            raise DecodeError(f"Cmd: implausible command ({self.v_mps}, {self.omega_radps})")


@dataclass(frozen=True)
class Scan(Message):
    """A planar laser scan (sensor_msgs/LaserScan) in the body frame; ``inf`` = no return."""

    t_s: float
    tick: int
    angle_min_rad: float
    angle_increment_rad: float
    range_min_m: float
    range_max_m: float
    ranges_m: np.ndarray  # (beams,) float32; read-only when decoded

    def check(self) -> None:
        r = self.ranges_m
        if len(r) == 0:
            raise DecodeError("Scan.ranges_m: empty")
        if np.isnan(r).any() or (r < 0).any():
            raise DecodeError("Scan.ranges_m: NaN or negative range (use inf for no return)")
        if not 0 < abs(self.angle_increment_rad) * len(r) <= 2 * math.pi + 1e-6:
            raise DecodeError(
                f"Scan.angle_increment_rad: {len(r)} beams × {self.angle_increment_rad} rad "
                "do not fit in 2π"
            )
        if not 0 <= self.range_min_m < self.range_max_m:
            raise DecodeError(
                f"Scan.range_min_m/range_max_m: need 0 ≤ min < max "
                f"({self.range_min_m}, {self.range_max_m})"
            )


@dataclass(frozen=True)
class Peer(Message):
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

    def check(self) -> None:
        if not 0 < self.radius_m <= 10:
            raise DecodeError(f"Peer.radius_m: out of range ({self.radius_m})")


@dataclass(frozen=True)
class Telemetry(Message):
    """An agent's diagnostics for one tick (dashboards, the run record)."""

    t_s: float
    tick: int
    id: int
    mode: str
    v_mps: float  # the command sent
    omega_radps: float
    qp_status: int  # QpStatus
    qp_us: float | None
    control_us: float
    min_h: float | None
    n_constraints: int
    n_active: int
    z_track: np.ndarray = field(metadata={"cols": 0})  # (2,) world frame, m/s²
    z_safe: np.ndarray = field(metadata={"cols": 0})  # (2,)
    estimates: np.ndarray = field(metadata={"cols": 3})  # (K, 3) x_m, y_m, radius_m (vision)

    def check(self) -> None:
        if self.qp_status not in set(QpStatus):
            raise DecodeError(f"Telemetry.qp_status: unknown status {self.qp_status}")
        if self.z_track.shape != (2,) or self.z_safe.shape != (2,):
            raise DecodeError("Telemetry.z_track/z_safe: expected 2 values each")


@dataclass(frozen=True)
class Truth(Message):
    """Ground truth for dashboards (never read by an agent)."""

    t_s: float
    tick: int
    pose: np.ndarray = field(metadata={"cols": 3})  # (N, 3) x_m, y_m, theta_rad
    velocity: np.ndarray = field(metadata={"cols": 2})  # (N, 2) v_mps, omega_radps
    obstacles: np.ndarray = field(metadata={"cols": 3})  # (M, 3) x_m, y_m, radius_m


@dataclass(frozen=True)
class Clock(Message):
    t_s: float
    tick: int
    realtime: bool


@dataclass(frozen=True)
class Event(Message):
    """Something worth a line in the log: a join, a leave, a watchdog stop, a collision."""

    t_s: float
    tick: int
    type: str
    robot: int | None  # the robot concerned, if any
    detail: str


@dataclass(frozen=True)
class JoinRequest(Message):
    """Asked of ``world/join``: ``want_id`` = a robot id, or None for any free robot.

    ``rejoin``: the asking agent already drives ``want_id`` (its liveliness token is up) and
    asks a restarted world for the assignment again."""

    want_id: int | None
    name: str
    rejoin: bool = False


@dataclass(frozen=True)
class Assignment(Message):
    """The world's answer: the robot an agent drives and everything it needs to drive it."""

    ok: bool
    id: int
    error: str
    scenario: dict  # the resolved scenario (swarm.scenario.scenario_to_dict)
    clock: str  # "lockstep" | "realtime"
    t0_s: float  # sim time at which the robot's trajectory starts

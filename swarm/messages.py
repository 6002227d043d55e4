"""Message codecs: msgpack maps with a schema version; numeric arrays as float32 LE bytes.

Every message is a frozen dataclass whose field annotations are its wire schema:

* ``float``         a finite number        (``float | None``: or None; a NaN is sent as nil)
* ``int``           an integer in [0, 2⁶³)           (``int | None``: or nil)
* ``str``, ``bool`` as is;  ``dict``: a map (the resolved scenario in an Assignment)
* ``np.ndarray``    raw little-endian float32 bytes; ``field(metadata={"cols": k})`` gives the
                    decoded shape (n, k), ``{"cols": 0}`` a flat vector; every value finite
                    unless ``{"inf_ok": True}`` (a scan's "no return"; NaN is never accepted)

The schema version must be the integer 1 (not ``true``, not ``1.0``); fields a decoder does not
know are ignored (a newer sender may add fields, DESIGN.md: add fields, don't rename). A field
with a default (``token: str = ""``) may be missing on the wire and then decodes to its default,
so an older sender that does not know it still decodes; a field without one is required.

Every decoder validates types, shapes, finiteness and ranges and raises :class:`DecodeError`
(never anything else) on bad input, so a node can drop and count a bad message without crashing
and without acting on it. Field names follow DESIGN.md's wire contract; the four messages that
cross to hardware (Odom, Scan, Cmd, Peer) have exactly the fields DESIGN.md fixes.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import MISSING, dataclass, field, fields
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


_QP_STATUSES = frozenset(int(s) for s in QpStatus)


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


def _array(kind: str, key: str, value: Any, cols: int, *, inf_ok: bool) -> np.ndarray:
    if not isinstance(value, bytes):
        raise DecodeError(f"{kind}.{key}: expected float32 bytes, got {type(value).__name__}")
    if len(value) % 4:
        raise DecodeError(f"{kind}.{key}: {len(value)} bytes is not a whole number of float32")
    n = len(value) // 4
    if n > MAX_ARRAY_VALUES:
        raise DecodeError(f"{kind}.{key}: {n} values exceed the limit of {MAX_ARRAY_VALUES}")
    a = np.frombuffer(value, dtype="<f4")
    if not inf_ok and not np.isfinite(a).all():
        raise DecodeError(f"{kind}.{key}: NaN or infinite value")
    if cols:
        if n % cols:
            raise DecodeError(f"{kind}.{key}: {n} values are not rows of {cols}")
        a = a.reshape(-1, cols)
    return a


def _checked_int(kind: str, key: str, value: Any) -> int:
    if value is _MISSING:
        raise DecodeError(f"{kind}.{key}: missing")
    return _integer(kind, key, value)


def _missing(kind: str, key: str) -> None:
    raise DecodeError(f"{kind}.{key}: missing")


def _wrong_type(kind: str, key: str, ann: str, value: Any) -> None:
    if value is _MISSING:
        _missing(kind, key)
    if ann == "dict" and isinstance(value, dict):  # never: msgpack maps decode to dict
        return
    raise DecodeError(f"{kind}.{key}: expected {ann}, got {type(value).__name__}")


def _f32_bytes(value: Any) -> bytes:
    return np.ascontiguousarray(value, dtype="<f4").tobytes()


def _nan_to_nil(value: float | None) -> float | None:
    return None if value is None or math.isnan(value) else value


def _int_or_nil(value: int | None) -> int | None:
    """An int on the wire (an IntEnum such as QpStatus goes as its value)."""
    return None if value is None else int(value)


# What a field's value becomes on the wire, by annotation (other annotations go as they are):
# the generated encoders and Message.encode_many apply these same functions.
_TO_WIRE: dict[str, Callable[[Any], Any]] = {
    "np.ndarray": _f32_bytes,
    "float | None": _nan_to_nil,
    "int": _int_or_nil,
    "int | None": _int_or_nil,
}


MAX_COUNTERS = 64  # names in a message's counters map
MAX_COUNTER_NAME = 64  # characters of one name


def _check_counts(where: str, counts: dict) -> None:
    """A map of counter name → count: at most MAX_COUNTERS short string names, each count an
    integer in [0, 2⁶³)."""
    if len(counts) > MAX_COUNTERS:
        raise DecodeError(f"{where}: {len(counts)} entries exceed the limit of {MAX_COUNTERS}")
    for name, n in counts.items():
        if type(name) is not str or len(name) > MAX_COUNTER_NAME:
            raise DecodeError(f"{where}: a name is not a string of ≤ {MAX_COUNTER_NAME} chars")
        if type(n) is not int or not 0 <= n < 2**63:
            raise DecodeError(f"{where}.{name}: expected a count, got {n!r:.40}")


_unpackb = msgpack.unpackb
# One msgpack Packer per thread: ``msgpack.packb`` builds a Packer (and its buffer) on every
# call, which was about half of encoding an Odom. A Packer is not thread-safe (its buffer is
# shared by the calls), so each thread keeps its own; it resets its buffer after every pack,
# failed ones too.
_packers = threading.local()


def _thread_packer() -> msgpack.Packer:
    try:
        return _packers.packer
    except AttributeError:
        packer = _packers.packer = msgpack.Packer(use_bin_type=True)
        return packer


def _pack(obj: Any) -> bytes:
    """``msgpack.packb(obj, use_bin_type=True)``: the same bytes, from this thread's Packer."""
    return _thread_packer().pack(obj)


M = TypeVar("M", bound="Message")
T = TypeVar("T")


def assemble(cls: type[T], values: dict[str, Any]) -> T:
    """An instance of the frozen dataclass ``cls`` holding ``values``, without its ``__init__``
    (which pays ``object.__setattr__`` per field: a Cmd took 2.1 µs, this 0.5). For hot paths
    with trusted values only: ``values`` must name every field, correctly typed; nothing is
    checked (decoding checks what comes off the wire, then assembles the same way)."""
    obj = object.__new__(cls)
    obj.__dict__.update(values)
    return obj


class Message:
    """Base of every wire message: generic, validated msgpack encode/decode."""

    # (field name, annotation, cols, inf_ok, default or _MISSING when the field is required)
    _codec: ClassVar[list[tuple[str, str, int, bool, Any]]]
    _compiled: ClassVar[tuple[Callable[[Any], bytes], Callable[[dict[str, Any]], Any]]]

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls._codec = []

    @classmethod
    def _fields(cls) -> list[tuple[str, str, int, bool, Any]]:
        if not cls._codec:
            cls._codec = [
                (
                    f.name,
                    str(f.type),
                    int(f.metadata.get("cols", 0)),
                    bool(f.metadata.get("inf_ok", False)),
                    _MISSING if f.default is MISSING else f.default,
                )
                for f in fields(cls)  # type: ignore[arg-type]
            ]
        return cls._codec

    def encode(self) -> bytes:
        codec = type(self).__dict__.get("_compiled")
        if codec is None:
            codec = type(self)._compile()
        return codec[0](self)

    @classmethod
    def encode_many(cls, *, shared: dict[str, Any], columns: dict[str, np.ndarray]) -> list[bytes]:
        """:meth:`encode` of n messages at once, the same bytes: ``shared`` holds the fields
        every message has in common, ``columns`` the others with one row per message, an (n,)
        array for a ``float`` field, an (n, k) one for an array field (each row's k values).

        Messages that differ only in such numbers share one byte layout: the msgpack map with
        the shared values and every key packed once, each float a marker byte and 8 big-endian
        bytes, each array a bin header and its float32 bytes. The world sends an Odom per robot
        every tick and a Scan per robot on LIDAR ticks; filling that layout for all of them with
        numpy replaced a dict and a pack per message, the world tick's largest cost at 100
        robots. The generic encoder stays the reference (tests compare the two bit for bit).
        """
        codec = cls._fields()
        names = [name for name, *_ in codec]
        if sorted([*shared, *columns]) != sorted(names):
            raise TypeError(f"{cls.__name__}.encode_many: give each of {names} exactly once")
        arrays = {name: np.asarray(col) for name, col in columns.items()}
        if not arrays:
            raise TypeError(f"{cls.__name__}.encode_many: no column gives the number of messages")
        n = len(next(iter(arrays.values())))
        packer = _thread_packer()
        constant = [packer.pack_map_header(len(codec) + 1), _pack("schema"), _pack(SCHEMA)]
        layout: list[tuple[str, Any]] = []  # the numpy dtype of one message's bytes
        values: dict[str, Any] = {}
        for name, ann, *_ in codec:
            constant.append(_pack(name))
            if name in shared:
                to_wire = _TO_WIRE.get(ann)
                value = shared[name]
                constant.append(_pack(value if to_wire is None else to_wire(value)))
                continue
            col = arrays[name]
            floats = col.dtype.kind == "f"  # integers would go on the wire as integers
            if floats and ann == "float" and col.shape == (n,):
                constant.append(_pack(0.0)[:1])  # the float64 marker the packer writes
                wire: Any = ">f8"
            elif floats and ann == "np.ndarray" and col.ndim == 2 and col.shape[0] == n:
                nbytes = 4 * col.shape[1]
                binary = _pack(bytes(nbytes))  # the bin header the packer writes for them
                constant.append(binary[: len(binary) - nbytes])
                wire = ("<f4", (col.shape[1],))
            else:
                raise TypeError(
                    f"{cls.__name__}.{name}: a column must be floats, (n,) for a float field or "
                    f"(n, k) for an array field; {ann} given {col.dtype} {col.shape}"
                )
            layout.append((f"@{len(layout)}", f"V{sum(map(len, constant))}"))
            values[layout[-1][0]] = np.void(b"".join(constant))
            constant = []
            layout.append((name, wire))
            values[name] = col
        if constant:
            layout.append((f"@{len(layout)}", f"V{sum(map(len, constant))}"))
            values[layout[-1][0]] = np.void(b"".join(constant))
        rows = np.empty(n, dtype=layout)
        for key, value in values.items():
            rows[key] = value
        blob, size = rows.tobytes(), rows.dtype.itemsize
        return [blob[i : i + size] for i in range(0, n * size, size)]

    @classmethod
    def decode(cls: type[M], payload: bytes | bytearray | memoryview) -> M:
        kind = cls.__name__
        raw = bytes(payload)
        if len(raw) > MAX_PAYLOAD_BYTES:
            raise DecodeError(f"{kind}: payload of {len(raw)} bytes exceeds {MAX_PAYLOAD_BYTES}")
        try:
            obj = _unpackb(raw, raw=False, strict_map_key=True)
        except Exception as exc:  # msgpack raises many types; all mean "not msgpack"
            raise DecodeError(f"{kind}: not a msgpack payload ({type(exc).__name__})") from None
        if type(obj) is not dict:
            raise DecodeError(f"{kind}: expected a map, got {type(obj).__name__}")
        schema = obj.get("schema")
        if type(schema) is not int or schema != SCHEMA:  # True == 1 and 1.0 == 1 in Python
            raise DecodeError(f"{kind}.schema: expected {SCHEMA}, got {schema!r}")
        codec = cls.__dict__.get("_compiled")
        if codec is None:
            codec = cls._compile()
        msg = codec[1](obj)
        msg.check()
        return msg

    @classmethod
    def _compile(cls) -> tuple[Callable[[Any], bytes], Callable[[dict[str, Any]], Any]]:
        """Generate this message's encoder and decoder from its schema, once per class.

        A loop over the schema interpreted on every call costs ~1 µs per field, more than
        msgpack itself; the generated functions are straight-line code (the way ``dataclasses``
        generates ``__init__``), with the finite-float fast path inlined and the validating
        helpers above called only for values off that path. The decoded dataclass is built by
        :func:`assemble` (a frozen dataclass's ``__init__`` pays ``object.__setattr__`` per
        field), then :meth:`check` runs as before. A field with a default is looked up with
        that default (``get(name, default)``), so an absent optional field costs nothing more
        than a present one and goes through the same type checks.
        """
        kind = cls.__name__
        enc = [f"def encode(self):\n    return _packb({{'schema': {SCHEMA}"]
        dec = ["def decode(obj):", *cls._fast_decode(), "    get = obj.get", "    d = {}"]
        defaults: dict[str, Any] = {}
        for name, ann, cols, inf_ok, default in cls._fields():
            to_wire = _TO_WIRE.get(ann)
            value = f"self.{name}" if to_wire is None else f"{to_wire.__name__}(self.{name})"
            enc.append(f", {name!r}: {value}")
            if default is _MISSING:
                dec.append(f"    v = get({name!r}, _MISSING)")
            else:
                defaults[name] = default
                dec.append(f"    v = get({name!r}, _defaults[{name!r}])")
            if ann == "float":
                dec.append("    if type(v) is not float or v - v != 0.0:")
                dec.append(f"        v = _number({kind!r}, {name!r}, v, nullable=False)")
            elif ann == "float | None":
                dec.append("    if v is _MISSING or type(v) is not float or v - v != 0.0:")
                dec.append(f"        v = _number({kind!r}, {name!r}, v, nullable=True)")
            elif ann == "int":
                dec.append("    if type(v) is not int or not 0 <= v < 9223372036854775808:")
                dec.append(f"        v = _checked_int({kind!r}, {name!r}, v)")
            elif ann == "int | None":
                dec.append("    if v is not None and type(v) is not int:")
                dec.append(f"        v = _checked_int({kind!r}, {name!r}, v)")
                dec.append("    elif v is not None and not 0 <= v < 9223372036854775808:")
                dec.append(f"        v = _checked_int({kind!r}, {name!r}, v)")
            elif ann == "np.ndarray":
                dec.append(f"    if v is _MISSING: _missing({kind!r}, {name!r})")
                dec.append(f"    v = _array({kind!r}, {name!r}, v, {cols}, inf_ok={inf_ok})")
            elif ann in ("str", "bool", "dict"):
                dec.append(f"    if type(v) is not {ann}:")
                dec.append(f"        _wrong_type({kind!r}, {name!r}, {ann!r}, v)")
            else:  # pragma: no cover - a programming error in a message definition
                raise TypeError(f"{kind}.{name}: unsupported annotation {ann!r}")
            dec.append(f"    d[{name!r}] = v")
        enc.append("})")
        dec += ["    return _assemble(cls, d)"]
        namespace: dict[str, Any] = {
            "_packb": _pack,
            **{f.__name__: f for f in _TO_WIRE.values()},
            "_number": _number,
            "_checked_int": _checked_int,
            "_array": _array,
            "_missing": _missing,
            "_wrong_type": _wrong_type,
            "_MISSING": _MISSING,
            "_defaults": defaults,
            "_assemble": assemble,
            "cls": cls,
        }
        exec("".join(enc) + "\n" + "\n".join(dec), namespace)  # generated from our own schema only
        codec = (namespace["encode"], namespace["decode"])
        cls._compiled = codec
        return codec

    @classmethod
    def _fast_decode(cls) -> list[str]:
        """The lines of a fast path at the head of the generated decoder, for a message whose
        fields are all required floats and ints (Odom, Cmd, Peer: the ones every tick carries):
        every field read at once and all of them checked in one expression (a sum of x − x is
        0.0 only when every x is finite), falling through to the field-by-field path above
        whenever anything is off, which then accepts the same values or raises its own error."""
        codec = cls._fields()
        if any(ann not in ("float", "int") or d is not _MISSING for _, ann, _, _, d in codec):
            return []
        names = [name for name, *_ in codec]
        floats = [f"f{i}" for i, (_, ann, *_) in enumerate(codec) if ann == "float"]
        ints = [f"f{i}" for i, (_, ann, *_) in enumerate(codec) if ann == "int"]
        ok = [f"type({v}) is float" for v in floats]
        ok += [f"type({v}) is int and 0 <= {v} < 9223372036854775808" for v in ints]
        if floats:
            ok.append(" + ".join(f"{v} - {v}" for v in floats) + " == 0.0")
        values = ", ".join(f"{n!r}: f{i}" for i, n in enumerate(names))
        return [
            "    try:",
            *(f"        f{i} = obj[{n!r}]" for i, n in enumerate(names)),
            "    except KeyError:",
            "        pass",
            "    else:",
            f"        if {' and '.join(ok)}:",
            f"            return _assemble(cls, {{{values}}})",
        ]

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


# A command older than this is stale: the world (realtime) and the hardware adapter stop the
# robot themselves (safety lives at the actuator), whatever happened to the agent or the link.
CMD_WATCHDOG_S = 0.5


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
    # (beams,) float32, inf = no return; read-only when decoded
    ranges_m: np.ndarray = field(metadata={"inf_ok": True})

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
    # The agent's non-zero counters (swarm.counters), cumulative since it started: the world
    # keeps each robot's latest for the run's summary. Sparse, so a good run sends {} (1 byte).
    counters: dict = field(default_factory=dict)

    def check(self) -> None:
        if self.qp_status not in _QP_STATUSES:
            raise DecodeError(f"Telemetry.qp_status: unknown status {self.qp_status}")
        if self.z_track.shape != (2,) or self.z_safe.shape != (2,):
            raise DecodeError("Telemetry.z_track/z_safe: expected 2 values each")
        if self.counters:
            _check_counts("Telemetry.counters", self.counters)


@dataclass(frozen=True)
class Truth(Message):
    """Ground truth for dashboards (never read by an agent)."""

    t_s: float
    tick: int
    pose: np.ndarray = field(metadata={"cols": 3})  # (N, 3) x_m, y_m, theta_rad
    velocity: np.ndarray = field(metadata={"cols": 2})  # (N, 2) v_mps, omega_radps
    obstacles: np.ndarray = field(metadata={"cols": 3})  # (M, 3) x_m, y_m, radius_m

    def check(self) -> None:
        if len(self.pose) != len(self.velocity):
            raise DecodeError(
                f"Truth.pose/velocity: {len(self.pose)} poses but {len(self.velocity)} velocities"
            )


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
    asks a restarted world for the assignment again, presenting the claim ``token`` of its last
    Assignment (:mod:`swarm.join`)."""

    want_id: int | None
    name: str
    rejoin: bool = False
    token: str = ""  # rejoin: the claim token of the agent's last Assignment


@dataclass(frozen=True)
class Assignment(Message):
    """The world's answer: the robot an agent drives and everything it needs to drive it."""

    ok: bool
    id: int
    error: str
    scenario: dict  # the resolved scenario (swarm.scenario.scenario_to_dict)
    clock: str  # "lockstep" | "realtime"
    t0_s: float  # sim time at which the robot's trajectory starts
    # The claim token of this grant: the agent carries it in every Cmd's Zenoh attachment, and
    # the world (or adapter) obeys a command for the robot only with it (swarm.join). Empty
    # when refused.
    token: str = ""

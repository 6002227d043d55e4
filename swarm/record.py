"""The run record: an append-only msgpack stream, crash-safe by construction.

A record is a sequence of msgpack maps, one per item, each with a ``kind``:

``header``  once, first: ``scenario`` (the resolved scenario as a TOML-compatible dict),
            ``robots`` N, ``obstacles`` M, ``dt_s``, ``transport``.
``tick``    once per world tick k, the state at t_k and what was applied over [t_k, t_k+1):
            ``tick``, ``t_s``, ``pose`` (N×3 x_m, y_m, theta_rad), ``applied`` (N×2 v_mps,
            omega_radps integrated by the world), ``cmd`` (N×2 as requested by the agent, NaN
            where none arrived), ``obstacles`` (M×2 centres), ``min_h`` (N; min barrier value the
            agent reported, NaN where none), ``qp_status`` (N; :class:`QpStatus` codes),
            ``control_us`` and ``qp_us`` (N; NaN where not measured).
``event``   a world event (``t_s``, ``tick``, ``type``, fields of the event).
``end``     once, last, if the run ended cleanly: ``wall_time_s``, ``counters`` (the world's,
            name → count, :data:`swarm.counters.COUNTERS`), ``agent_counters`` (robot id as a
            string → the latest counts its agent reported) and ``extra``.

Arrays travel as raw little-endian float64 bytes (the record is the ground truth used to compare
transports to 1e-9, so it keeps full precision). A process killed mid-run leaves a readable prefix:
the reader stops at the first incomplete item and reports the record as ``partial``.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import msgpack
import numpy as np

from swarm.inputs import read_bytes
from swarm.messages import QpStatus

__all__ = ["RECORD_FILE", "QpStatus", "Record", "RecordWriter", "read_record"]

RECORD_FILE = "record.msgpack"
RECORD_SCHEMA = 1


def _f64(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype="<f8").tobytes()


class RecordWriter:
    """Appends items to ``RUN_DIR/record.msgpack`` and flushes at least every ``flush_s``."""

    def __init__(self, path: Path, *, flush_s: float = 1.0) -> None:
        self._path = path
        self._file: IO[bytes] = path.open("wb")
        self._packer = msgpack.Packer(use_bin_type=True)
        self._flush_s = flush_s
        self._last_flush = time.monotonic()

    def _write(self, item: dict[str, Any]) -> None:
        self._file.write(self._packer.pack(item))
        now = time.monotonic()
        if now - self._last_flush >= self._flush_s:
            self.flush()
            self._last_flush = now

    def flush(self) -> None:
        self._file.flush()

    def header(
        self, *, scenario: dict[str, Any], robots: int, obstacles: int, dt_s: float, transport: str
    ) -> None:
        self._write(
            {
                "kind": "header",
                "schema": RECORD_SCHEMA,
                "scenario": scenario,
                "robots": robots,
                "obstacles": obstacles,
                "dt_s": dt_s,
                "transport": transport,
            }
        )
        self.flush()

    def tick(
        self,
        *,
        tick: int,
        t_s: float,
        pose: np.ndarray,
        applied: np.ndarray,
        cmd: np.ndarray,
        obstacles: np.ndarray,
        min_h: np.ndarray,
        qp_status: np.ndarray,
        control_us: np.ndarray,
        qp_us: np.ndarray,
    ) -> None:
        self._write(
            {
                "kind": "tick",
                "tick": tick,
                "t_s": t_s,
                "pose": _f64(pose),
                "applied": _f64(applied),
                "cmd": _f64(cmd),
                "obstacles": _f64(obstacles),
                "min_h": _f64(min_h),
                "qp_status": np.asarray(qp_status, dtype="u1").tobytes(),
                "control_us": _f64(control_us),
                "qp_us": _f64(qp_us),
            }
        )

    def event(self, *, tick: int, t_s: float, type: str, **fields: Any) -> None:
        self._write({"kind": "event", "tick": tick, "t_s": t_s, "type": type, **fields})

    def end(
        self,
        *,
        wall_time_s: float,
        counters: dict[str, int],
        agent_counters: dict[str, dict[str, int]] | None = None,
        extra: dict[str, Any] | None = None,
    ) -> None:
        """The clean end of a run; ``extra`` holds transport measurements (e.g. latency)."""
        self._write(
            {
                "kind": "end",
                "wall_time_s": wall_time_s,
                "counters": counters,
                "agent_counters": agent_counters or {},
                "extra": extra or {},
            }
        )
        self.close()

    def close(self) -> None:
        if not self._file.closed:
            self._file.flush()
            self._file.close()


@dataclass
class Record:
    """A record read back into arrays. T ticks, N robots, M obstacles."""

    header: dict[str, Any]
    tick: np.ndarray  # (T,) int64
    t_s: np.ndarray  # (T,)
    pose: np.ndarray  # (T, N, 3)
    applied: np.ndarray  # (T, N, 2)
    cmd: np.ndarray  # (T, N, 2)
    obstacles: np.ndarray  # (T, M, 2)
    min_h: np.ndarray  # (T, N)
    qp_status: np.ndarray  # (T, N) uint8
    control_us: np.ndarray  # (T, N)
    qp_us: np.ndarray  # (T, N)
    events: list[dict[str, Any]] = field(default_factory=list)
    end: dict[str, Any] | None = None  # None when the run did not end cleanly
    partial: bool = False  # True when the file ends in an incomplete item or has no end item

    @property
    def scenario(self) -> dict[str, Any]:
        return self.header["scenario"]

    @property
    def n_robots(self) -> int:
        return int(self.header["robots"])


def _iter_items(path: Path) -> Iterator[tuple[dict[str, Any] | None, bool]]:
    """Yield (item, complete); the last yield is (None, False) when the tail is truncated."""
    data = read_bytes(path, what="run record")
    unpacker = msgpack.Unpacker(raw=False, strict_map_key=False)
    unpacker.feed(data)
    consumed = 0
    try:
        for item in unpacker:
            consumed = unpacker.tell()
            yield item, True
    except (msgpack.ExtraData, msgpack.FormatError, msgpack.StackError, ValueError):
        yield None, False
        return
    if consumed != len(data):
        yield None, False


def read_record(run_dir_or_file: Path) -> Record:
    """Read a record (a run folder or the file itself); a truncated tail is tolerated."""
    path = Path(run_dir_or_file)
    if path.is_dir():
        path = path / RECORD_FILE
    if not path.exists():
        raise FileNotFoundError(f"no run record at {path}")
    header: dict[str, Any] | None = None
    ticks: list[dict[str, Any]] = []
    events: list[dict[str, Any]] = []
    end: dict[str, Any] | None = None
    truncated = False
    for item, complete in _iter_items(path):
        if not complete or item is None:
            truncated = True
            break
        if not isinstance(item, dict):
            raise ValueError(
                f"{path}: item {len(ticks) + len(events)} is a {type(item).__name__}, "
                "not a record item (not a run record)"
            )
        kind = item.get("kind")
        if kind == "header":
            header = item
        elif kind == "tick":
            ticks.append(item)
        elif kind == "event":
            events.append(item)
        elif kind == "end":
            end = item
    if header is None:
        raise ValueError(f"{path}: the record has no header (not a run record, or empty)")
    try:
        return _record_of(header, ticks, events, end, partial=truncated or end is None)
    except (KeyError, TypeError, ValueError) as exc:  # decodable msgpack, not our items
        raise ValueError(f"{path}: not a run record ({type(exc).__name__}: {exc})") from None


def _record_of(
    header: dict[str, Any],
    ticks: list[dict[str, Any]],
    events: list[dict[str, Any]],
    end: dict[str, Any] | None,
    *,
    partial: bool,
) -> Record:
    n = int(header["robots"])
    m = int(header["obstacles"])
    t = len(ticks)

    def stack(key: str, shape: tuple[int, ...], dtype: str = "<f8") -> np.ndarray:
        out = np.empty((t, *shape), dtype=np.dtype(dtype).newbyteorder("="))
        for i, item in enumerate(ticks):
            out[i] = np.frombuffer(item[key], dtype=dtype).reshape(shape)
        return out

    return Record(
        header=header,
        tick=np.array([it["tick"] for it in ticks], dtype=np.int64),
        t_s=np.array([it["t_s"] for it in ticks], dtype=np.float64),
        pose=stack("pose", (n, 3)),
        applied=stack("applied", (n, 2)),
        cmd=stack("cmd", (n, 2)),
        obstacles=stack("obstacles", (m, 2)),
        min_h=stack("min_h", (n,)),
        qp_status=stack("qp_status", (n,), "u1"),
        control_us=stack("control_us", (n,)),
        qp_us=stack("qp_us", (n,)),
        events=events,
        end=end,
        partial=partial,
    )

"""The live rerun dashboard as a Zenoh node (``swarm dashboard``, ``python -m dashboards``).

A read-only sink (STYLE point 11): it declares subscribers only — ``world/truth``,
``robot/*/telemetry``, ``robot/*/scan``, ``world/events`` — and never a publisher, a queryable
or a ``world/join`` query (joining would claim a robot). The scenario, which the view needs for
goals, radii and limits, comes from ``SCENARIO`` (a shipped name or a .toml path, e.g. a run
folder's ``scenario.toml``).

Zenoh callbacks only decode and put messages into a bounded queue; when it is full the oldest
message is dropped and counted, so memory stays bounded and a slow viewer never slows the swarm.
One main loop drains the queue into :class:`dashboards.rerun_view.SwarmView`, which batches
rows and sends them every ``--flush-period-s`` (0.1 s with a live viewer, 1 s with only a
file). A scan is logged once the Truth of its tick has arrived (scans and truth travel on
different keys, so Zenoh does not order them), with that tick's pose as world_from_body.

Sinks, any combination: ``--spawn`` (the native viewer), ``--serve-web`` (a gRPC server plus
the bundled web viewer; the URL a browser must open is printed), ``--save FILE.rrd``. It stops
on SIGTERM/SIGINT or after ``--duration-s``: closes the Zenoh session, logs what is still
queued, flushes the recording and prints a one-line summary (frames logged per robot, drops).
"""

from __future__ import annotations

import json
import logging
import math
import shutil
import sys
import threading
import time
import urllib.parse
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import zenoh

from swarm.counters import Counters
from swarm.keys import Keys
from swarm.messages import DecodeError, Event, Message, Scan, Telemetry, Truth
from swarm.scenario import Scenario, scenario_to_dict
from swarm.session import (
    SessionConfig,
    open_session,
)

if TYPE_CHECKING:
    import rerun as rr

    from dashboards.rerun_view import SwarmView

log = logging.getLogger("dashboard")
APPLICATION_ID = "safeswarm"
KINDS = ("truth", "telemetry", "scan", "event")
POSE_HISTORY_TICKS = 256  # Truth poses kept to place late-matched scans
# How often buffered rows are sent: a live viewer's update rate; with only a file, rarer
# flushes make fewer, larger chunks (each chunk costs ~1 kB in the .rrd and in its footer).
LIVE_FLUSH_PERIOD_S = 0.1
FILE_FLUSH_PERIOD_S = 1.0
FLUSH_TIMEOUT_S = 10.0  # longest wait at exit for the sinks to take the last rows
# The rerun sinks' defaults (the live dashboard and the replay): rerun's own viewer and web ports.
VIEWER_PORT = 9876  # the spawned viewer's gRPC port
WEB_PORT = 9090  # the web viewer's HTTP port
GRPC_PORT = 9877  # the gRPC server the web viewer reads
WEB_HOST = "127.0.0.1"  # the host name a browser uses to reach this machine
SERVER_MEMORY_LIMIT = "256MB"  # gRPC server buffer (late viewers get this much)


@dataclass(frozen=True)
class DashboardConfig:
    scenario: Scenario
    session: SessionConfig
    keys: Keys = field(default_factory=Keys)
    spawn: bool = False  # start the native viewer and stream to it
    viewer_port: int = VIEWER_PORT
    serve_web: bool = False  # host a gRPC server and the web viewer
    web_port: int = WEB_PORT
    grpc_port: int = GRPC_PORT
    web_host: str = WEB_HOST
    save: Path | None = None  # write the recording to this .rrd
    server_memory_limit: str = SERVER_MEMORY_LIMIT
    duration_s: float | None = None  # stop after this much wall time
    queue_size: int = 10_000  # messages held between the Zenoh threads and the main loop
    flush_period_s: float | None = None  # None: LIVE_FLUSH_PERIOD_S with a viewer, else FILE_…

    @property
    def flush_every_s(self) -> float:
        if self.flush_period_s is not None:
            return self.flush_period_s
        return LIVE_FLUSH_PERIOD_S if self.spawn or self.serve_web else FILE_FLUSH_PERIOD_S

    def __post_init__(self) -> None:
        if not (self.spawn or self.serve_web or self.save is not None):
            raise ValueError("choose at least one sink: --spawn, --serve-web or --save FILE.rrd")
        if self.queue_size < 1:
            raise ValueError(f"queue size must be ≥ 1, got {self.queue_size}")
        if self.duration_s is not None and not self.duration_s > 0:
            raise ValueError(f"--duration-s must be > 0, got {self.duration_s}")
        if self.flush_period_s is not None and not 0 < self.flush_period_s <= 10:
            raise ValueError(f"--flush-period-s must be in (0, 10], got {self.flush_period_s}")
        if self.spawn and self.serve_web and self.viewer_port == self.grpc_port:
            raise ValueError(f"--viewer-port and --grpc-port are both {self.grpc_port}")


class DropOldestQueue:
    """A bounded FIFO of (kind, robot id, message); full → the oldest goes, counted by kind."""

    def __init__(self, maxlen: int) -> None:
        self._items: deque[tuple[str, int | None, Message]] = deque()
        self._maxlen = maxlen
        self._cond = threading.Condition()
        self.dropped = dict.fromkeys(KINDS, 0)

    def put(self, kind: str, robot: int | None, msg: Message) -> None:
        with self._cond:
            if len(self._items) >= self._maxlen:
                old_kind, _, _ = self._items.popleft()
                self.dropped[old_kind] += 1
            self._items.append((kind, robot, msg))
            self._cond.notify()

    def drain(self, timeout_s: float) -> list[tuple[str, int | None, Message]]:
        """Everything queued, waiting at most ``timeout_s`` for the first item."""
        with self._cond:
            if not self._items:
                self._cond.wait(timeout_s)
            items = list(self._items)
            self._items.clear()
        return items


class ScanMatcher:
    """Pairs each scan with the Truth pose of its tick (at most one pending scan per robot)."""

    def __init__(self, view: SwarmView) -> None:
        self.view = view
        self._poses: OrderedDict[int, np.ndarray] = OrderedDict()  # tick → (N, 3)
        self._pending: dict[int, Scan] = {}
        self.unplaced = 0  # scans never logged: no Truth at all

    def on_truth(self, truth: Truth) -> None:
        if truth.pose.shape != (self.view.n, 3):
            return
        self._poses[truth.tick] = np.asarray(truth.pose, dtype=np.float64)
        self._poses.move_to_end(truth.tick)
        while len(self._poses) > POSE_HISTORY_TICKS:
            self._poses.popitem(last=False)
        for rid, scan in list(self._pending.items()):
            if scan.tick <= truth.tick:
                del self._pending[rid]
                self._place(rid, scan)

    def on_scan(self, robot: int, scan: Scan) -> None:
        if scan.tick in self._poses:
            self._place(robot, scan)
            return
        older = self._pending.pop(robot, None)
        if older is not None:  # its Truth never came: the latest pose is the best we have
            self._place(robot, older)
        self._pending[robot] = scan

    def _place(self, robot: int, scan: Scan) -> None:
        poses = self._poses.get(scan.tick)
        if poses is None and self._poses:
            poses = next(reversed(self._poses.values()))
        if poses is None or not 0 <= robot < len(poses):
            self.unplaced += 1
            return
        self.view.on_scan(robot, scan, poses[robot])

    def flush(self) -> None:
        for rid, scan in list(self._pending.items()):
            self._place(rid, scan)
        self._pending.clear()


def _rerun_executable() -> str | None:
    """The viewer binary beside this interpreter (a venv not on PATH), else from PATH."""
    beside = Path(sys.executable).parent / "rerun"
    return str(beside) if beside.is_file() else shutil.which("rerun")


def attach_sinks(
    rec: rr.RecordingStream,
    blueprint: Any,
    *,
    name: str,
    spawn: bool,
    serve_web: bool,
    save: Path | None,
    viewer_port: int,
    grpc_port: int,
    web_port: int,
    web_host: str,
    server_memory_limit: str,
) -> str | None:
    """Send ``rec`` to every requested sink at once (native viewer, gRPC server + bundled web
    viewer, .rrd file); shared by the live dashboard and ``swarm replay``. Returns the URL a
    browser must open when serving the web viewer, else None.

    ``rr.serve_grpc`` would replace the other sinks, so the gRPC server is a ``GrpcServerSink``
    beside them, and the spawned viewer is connected through ``set_sinks`` too.
    """
    import rerun as rr

    sinks: list[Any] = []
    if spawn:
        rr.spawn(
            port=viewer_port,
            connect=False,  # connected below, through set_sinks, beside the other sinks
            server_memory_limit=server_memory_limit,
            executable_path=_rerun_executable(),
            recording=rec,
        )
        sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{viewer_port}/proxy"))
    if serve_web:
        sinks.append(rr.GrpcServerSink(port=grpc_port, server_memory_limit=server_memory_limit))
    if save is not None:
        save.parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(save))
    rec.set_sinks(*sinks, default_blueprint=blueprint)
    rec.send_recording_name(name)
    if not serve_web:
        return None
    grpc_url = f"rerun+http://{web_host}:{grpc_port}/proxy"
    rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=grpc_url)
    return f"http://{web_host}:{web_port}/?url={urllib.parse.quote(grpc_url, safe='')}"


class DashboardNode:
    def __init__(self, config: DashboardConfig) -> None:
        self.cfg = config
        self.keys = config.keys
        self.declared: list[str] = []  # every key expression this node subscribed to
        self.queue = DropOldestQueue(config.queue_size)
        self.counters = Counters(log)  # what it dropped: in the summary it prints at the end
        self.missed_ticks = 0  # Truth ticks that never arrived (a gap in the sequence)
        self._last_truth_tick = -1
        self._lock = threading.Lock()
        self.web_url: str | None = None

    # --- callbacks (Zenoh threads): decode and queue, nothing else ----------------------------
    def _subscriber(
        self, kind: str, decode: Callable[[bytes], Message]
    ) -> Callable[[zenoh.Sample], None]:
        def on_sample(sample: zenoh.Sample) -> None:
            key = str(sample.key_expr)
            try:
                msg = decode(sample.payload.to_bytes())
            except DecodeError as exc:
                self._count_bad(key, str(exc))
                return
            robot = self.keys.robot_id_of(key)
            if kind == "truth" and isinstance(msg, Truth):
                with self._lock:
                    if msg.tick > self._last_truth_tick + 1 and self._last_truth_tick >= 0:
                        self.missed_ticks += msg.tick - self._last_truth_tick - 1
                    self._last_truth_tick = msg.tick
            if kind == "scan" and robot is None:
                self._count_bad(key, "no robot id in the key")
                return
            self.queue.put(kind, robot, msg)

        return on_sample

    @property
    def decode_errors(self) -> int:
        return self.counters["decode_errors"]

    def _count_bad(self, key: str, why: str) -> None:
        self.counters.count("decode_errors", key, f"dropped a bad message: {why}")

    # --- rerun ---------------------------------------------------------------------------------
    def _attach_sinks(self, rec: rr.RecordingStream, blueprint: Any) -> None:
        cfg = self.cfg
        self.web_url = attach_sinks(
            rec,
            blueprint,
            name=cfg.scenario.name,
            spawn=cfg.spawn,
            serve_web=cfg.serve_web,
            save=cfg.save,
            viewer_port=cfg.viewer_port,
            grpc_port=cfg.grpc_port,
            web_port=cfg.web_port,
            web_host=cfg.web_host,
            server_memory_limit=cfg.server_memory_limit,
        )
        rec.send_blueprint(blueprint)
        if self.web_url is not None:
            print(f"dashboard: open {self.web_url}", flush=True)
        if cfg.save is not None:
            log.info("recording to %s", cfg.save)

    # --- main loop -----------------------------------------------------------------------------
    def run(self, stop: threading.Event | None = None) -> dict[str, Any]:
        """Run until ``stop`` is set or the duration is over; return the summary."""
        stop = stop or threading.Event()
        cfg, k = self.cfg, self.keys
        wall0 = time.monotonic()
        # rerun-sdk is the optional extra ``dashboards``: imported here, not with this module,
        # so that ``swarm`` can build its parser (add_dashboard_arguments) without it.
        import rerun as rr

        from dashboards.rerun_view import SwarmView

        rec = rr.RecordingStream(APPLICATION_ID)
        view = SwarmView(scenario_to_dict(cfg.scenario), rec)
        self._attach_sinks(rec, view.blueprint())
        view.log_static()
        matcher = ScanMatcher(view)
        warned_shape = False
        try:
            with open_session(cfg.session) as session:
                for kind, key, cls in (
                    ("truth", k.truth, Truth),
                    ("telemetry", k.robot("*", "telemetry"), Telemetry),
                    ("scan", k.robot("*", "scan"), Scan),
                    ("event", k.events, Event),
                ):
                    self.declared.append(key)
                    session.declare_subscriber(key, self._subscriber(kind, cls.decode))
                log.info("%s", json.dumps({"event": "subscriptions", "keys": self.declared}))
                deadline = math.inf if cfg.duration_s is None else wall0 + cfg.duration_s
                period_s = cfg.flush_every_s
                next_flush = time.monotonic() + period_s
                while not stop.is_set() and (now := time.monotonic()) < deadline:
                    for item in self.queue.drain(max(0.0, min(0.1, next_flush - now))):
                        warned_shape |= self._dispatch(view, matcher, item, warned=warned_shape)
                    if (now := time.monotonic()) >= next_flush:
                        view.flush()
                        next_flush = now + period_s
            # The session is closed: no callback runs any more; log what is still queued.
            for item in self.queue.drain(0.0):
                self._dispatch(view, matcher, item, warned=True)
            matcher.flush()
        finally:
            view.flush()
            # Bounded: a viewer that never came up (or went away) must not hold the exit.
            try:
                rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
            except RuntimeError as exc:  # the SDK's "flush timed out"
                log.error("the recording's sinks did not take every row: %s", exc)
            rec.disconnect()
        summary = {
            "frames_logged": {str(i): n for i, n in enumerate(view.frames_logged)},
            "dropped": dict(self.queue.dropped),
            "dropped_total": sum(self.queue.dropped.values()),
            "missed_ticks": self.missed_ticks,
            "refused": view.frames_dropped,
            "unplaced_scans": matcher.unplaced,
            "decode_errors": self.decode_errors,
            "counters": self.counters.nonzero(),  # every name of swarm.counters that is not 0
            "wall_time_s": round(time.monotonic() - wall0, 3),
        }
        return summary

    def _dispatch(
        self,
        view: SwarmView,
        matcher: ScanMatcher,
        item: tuple[str, int | None, Message],
        *,
        warned: bool,
    ) -> bool:
        """Hand one queued message to the view; True once a robot-count mismatch was warned."""
        _kind, robot, msg = item
        if isinstance(msg, Truth):
            if msg.pose.shape[0] != view.n and not warned:
                log.warning(
                    "world/truth has %d robots but the scenario has %d: is SCENARIO the one "
                    "the world runs? (such frames are refused)",
                    msg.pose.shape[0],
                    view.n,
                )
                warned = True
            view.on_truth(msg)
            matcher.on_truth(msg)
        elif isinstance(msg, Telemetry):
            if robot is not None and robot != msg.id:
                view.frames_dropped += 1
            else:
                view.on_telemetry(msg)
        elif isinstance(msg, Scan) and robot is not None:
            matcher.on_scan(robot, msg)
        elif isinstance(msg, Event):
            log.info(
                "event %s%s%s",
                msg.type,
                "" if msg.robot is None else f" robot {msg.robot}",
                f": {msg.detail}" if msg.detail else "",
            )
            view.on_event(msg)
        return warned

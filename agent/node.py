"""One robot's agent as a Zenoh node (``swarm agent``, ``python -m agent``).

decode → pure step (:class:`agent.control.controller.Controller`) → encode/publish, nothing
else. The agent asks ``world/join`` for a robot (``--id auto``) or claims one (``--id K``); the
reply carries the scenario, so the agent needs no files. It subscribes to ITS OWN ``odom`` and
(modes that read it: ``reads_scan`` in :mod:`swarm.modes`) ITS OWN ``scan`` only — and,
in the modes that read neighbours (``state`` and the baselines ``robotarium``, ``orca``:
``reads_peers`` in :mod:`swarm.modes`), to the Peers of the cells of the plane around its robot
(:mod:`swarm.interest`: its own cell and adjacent ones, moved as it crosses a border, so the
router delivers only the neighbours that can matter) — and publishes its ``cmd_vel``, ``peer``
(those modes, on the key of the cell it stands in) and ``telemetry``.
Decentralization is a property of this wiring: the key expressions it declares are recorded
in :attr:`AgentNode.declared` and logged at start.

It commands only while the world's liveliness token is present, and when a world (re)appears
after being away it joins again for the same robot, presenting its claim token. Every Cmd
carries the claim token of its latest Assignment as its Zenoh attachment (the Cmd's fields stay
DESIGN.md's): the world and the hardware adapter obey a robot's commands only with it
(:mod:`swarm.join`).

Stale input (realtime): it plans from its odometry predicted to the time its command takes
effect — forward by the command in flight and by the odometry's age, read from the sample's
Zenoh timestamp (stamped by the router that forwarded it; :func:`predict_in_flight`) and
converted to sim time at the rate the world's clock runs (:class:`swarm.staleness.SimRate`). With
``--inject-loss``/``--inject-delay-ms`` (:mod:`swarm.faults`) every incoming sample (odom,
scan, peer) goes through a fault injector first.

Hostile input: every decoded odometry, scan and Peer is checked for plausibility
(:mod:`swarm.plausible`, against the scenario's bounds; a Peer's and a scan's stamp against the
latest odometry) and dropped and counted as ``implausible`` when it fails. A control step that
faults (:class:`~agent.control.controller.Controller`) or raises anyway brakes for that tick,
counted as ``step_faults``; the loop goes on.

Overload (realtime): past the staleness bound derived from the safety margin
(:mod:`swarm.staleness`) — odometry older than ``odom_age_max_s`` when the step starts, or a
near neighbour's Peer older than ``peer_age_max_s`` relative to that odometry — the agent skips
its QP and commands a stop, counted as ``stale_brakes``; a step longer than the control period is
counted as an ``overrun``. A neighbour silent for longer than ``peer_timeout_s`` (its agent
died: the world has stopped its robot) makes nobody brake: the controller treats it as a
standing disc, inflated by the distance it could have covered and capped at that timeout
(:func:`agent.control.pipeline.predicted_peers`). At exit the agent logs its counters as one
JSON line (``{"event": "counters", ...}``), which the benchmarks read.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Generic, TypeVar

import zenoh

from agent.build import build_controller
from agent.control.controller import Controller
from agent.control.pipeline import (
    Diagnostics,
    ModeState,
    Observation,
    applied_along_track,
    make_cmd,
)
from agent.outbox import PUBLISH_PHASE, READ_PHASE, PhasedOutbox
from agent.telemetry import telemetry_message
from swarm.counters import Counters
from swarm.faults import (
    FaultConfig,
    FaultInjector,
    SampleBuffer,
)
from swarm.geometry import integrate_pose  # pure kinematics, shared with the simulator
from swarm.interest import Cell, CellGrid, Hearing
from swarm.join import token_attachment
from swarm.keys import Keys
from swarm.messages import (
    Assignment,
    Cmd,
    DecodeError,
    JoinRequest,
    Odom,
    Peer,
    QpStatus,
    Scan,
)
from swarm.modes import mode_spec
from swarm.plausible import Bounds, odom_reason, peer_reason, scan_reason
from swarm.proc import Exit, RateLimitedLog
from swarm.scenario import parse_scenario
from swarm.session import (
    SessionConfig,
    open_session,
    publisher_options,
)
from swarm.staleness import SimRate, StalenessBound, stale_peer_is_near

log = logging.getLogger("agent")
T = TypeVar("T")
# Lockstep: the longest wait for a neighbour's Peer of the previous tick. Long enough for a
# neighbour descheduled between its command and its Peer on a loaded machine (a shorter wait
# gives up and the run no longer reproduces: counted as peer_waits); a neighbour that died is
# waited for on two ticks only (the window of _peers_before).
PEER_WAIT_S = 2.0
PEER_POLL_S = 0.0002  # lockstep: poll period while waiting for a straggler's Peer
PEER_QUEUE = 4096  # Peer messages buffered between two steps (N neighbours × a few ticks)
SCAN_QUEUE = 4  # scans kept between two steps (the latest wins)
PEER_KEYS_MAX = 4096  # Peer keys whose parse is remembered
# A Peer this many ticks older than its sender's latest comes from a restarted clock (a new
# world, a restarted hardware adapter), not from reordering across cell channels.
PEER_REORDER_TICKS = 5
# The diagnostics of a step in which no controller ran (a stale brake, a broken state): its
# telemetry still carries the agent's counters to the world.
_Z0 = (0.0, 0.0)
NO_CONTROL = Diagnostics(QpStatus.NO_QP, math.nan, math.nan, 0, 0, _Z0, _Z0, _Z0)
# Realtime: odometry is predicted forward by its age, at most this far (older data means a
# stalled link or clocks that disagree, and is logged): a bound on a skewed clock's harm.
MAX_ODOM_AGE_S = 0.25


def keep_newest(held: tuple[Peer | None, Peer] | None, peer: Peer) -> tuple[Peer | None, Peer]:
    """A neighbour's two newest Peers by tick, (previous, latest), with ``peer`` added.

    Arrival order is not tick order: each cell has its own subscriber and channel, and a
    neighbour crossing a border sends tick t − 1 on one cell's key and t on the other's, which
    the loop may drain in either order. A Peer far older than the latest (by more than
    :data:`PEER_REORDER_TICKS`) starts its sender's clock afresh.
    """
    if held is None:
        return None, peer
    prev, latest = held
    if peer.tick > latest.tick or peer.tick < latest.tick - PEER_REORDER_TICKS:
        return latest, peer
    if peer.tick < latest.tick and (prev is None or peer.tick > prev.tick):
        return peer, latest
    return held  # a duplicate, or older than both


_SWITCHES = {"voluntary_ctxt_switches": "voluntary", "nonvoluntary_ctxt_switches": "involuntary"}


def thread_switches() -> dict[str, int]:
    """This process's context switches so far, voluntary (a thread went to sleep: each one a
    wake-up later) and involuntary (preempted), over all its threads; zeros where /proc is
    not there (not Linux)."""
    out = {"voluntary": 0, "involuntary": 0}
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError:
        return out
    for tid in tasks:
        try:
            with open(f"/proc/self/task/{tid}/status") as f:
                for line in f:
                    name, _, value = line.partition(":")
                    kind = _SWITCHES.get(name)
                    if kind is not None:
                        out[kind] += int(value)
        except (OSError, ValueError):
            continue  # a thread that ended meanwhile
    return out


class Latest(Generic[T]):
    """The latest of the items that one thread puts, for one consumer thread that waits for
    it: the odometry from Zenoh's callback thread to the loop.

    A bare lock, released by a put, is what the consumer waits on: one C call each way, where a
    ``queue.Queue`` builds a condition and a lock in Python on every wait (a step's
    hand-over cost several times more). Items wait in a deque (atomic append and pop); a
    put that lands while the consumer is draining leaves the lock released, so the next wait
    returns at once with nothing: :meth:`get` then returns None, as on a timeout."""

    def __init__(self) -> None:
        self._items: deque[T] = deque()
        self._ready = threading.Lock()
        self._ready.acquire()  # held while nothing is put

    def put(self, item: T) -> None:
        self._items.append(item)
        with contextlib.suppress(RuntimeError):  # released already: a wake-up is pending
            self._ready.release()

    def get(self, timeout_s: float) -> T | None:
        """The latest item put since the last get (the older ones are dropped), waiting at
        most ``timeout_s`` for one; None when none came."""
        if not self._ready.acquire(timeout=max(timeout_s, 0.0)):
            return None
        latest = None
        while self._items:
            latest = self._items.popleft()
        return latest

    def clear(self) -> None:
        self._ready.acquire(blocking=False)
        self._items.clear()


class JoinRefusedError(RuntimeError):
    pass


@dataclass(frozen=True)
class AgentNodeConfig:
    session: SessionConfig
    want_id: int | None = None  # None: any free robot
    name: str = "agent"
    keys: Keys = field(default_factory=Keys)
    join_timeout_s: float = 30.0
    faults: FaultConfig = field(default_factory=FaultConfig)  # injected on the receive path


class AgentNode:
    def __init__(self, config: AgentNodeConfig) -> None:
        self.cfg = config
        self.keys = config.keys
        self.declared: list[str] = []  # every key expression this node subscribed to
        self._stop = threading.Event()  # run() sets its own
        self.counters = Counters(log)  # dropped, implausible, faults: reported in telemetry
        self._odom: Latest[tuple[Odom, float | None]] = Latest()  # (odom, stamp)
        self._faults = FaultInjector(config.faults) if config.faults.active else None
        self._stale = RateLimitedLog(log)
        self._bounds: Bounds | None = None  # the scenario's, once joined
        self._now_t_s: float | None = None  # t_s of the latest plausible odometry
        self._traceback_logged = False
        self._scan_rx: Any = None
        self._session: zenoh.Session | None = None
        self._grid: CellGrid | None = None  # the Peer cells (modes that read or send Peers)
        self._hearing: Hearing | None = None  # the cells heard (modes that read Peers)
        self._peer_subs: dict[Cell, tuple[Any, Any]] = {}  # cell → (subscriber, its channel)
        self._peer_pubs: dict[Cell, Any] = {}  # cell → publisher of our Peer there
        self._peer_keys: dict[str, tuple[int | None, Cell | None]] = {}  # key → (id, cell)
        self._peer_center: Cell | None = None  # the cell whose ring of publishers is declared
        self._peer_opts: dict[str, Any] = {}
        self._peers: dict[int, tuple[Peer | None, Peer]] = {}  # id → (previous, latest)
        self._lock = threading.Condition()
        self._world_alive = threading.Event()
        self._world_seen = False
        self._rejoin = threading.Event()
        self._rid = -1
        self._peers_received = 0  # plausible Peers read (the load of spatial interest)
        self._steps = 0
        self.claim = b""  # the Zenoh attachment of every Cmd: the claim token of the last join

    @property
    def decode_errors(self) -> int:
        return self.counters["decode_errors"]

    # --- joining ------------------------------------------------------------------------------
    def join(
        self,
        session: zenoh.Session,
        want_id: int | None,
        *,
        rejoin: bool = False,
        stop: threading.Event | None = None,
    ) -> Assignment | None:
        """Ask ``world/join`` until the world answers (it may start after us); None if
        ``stop`` is set first. A rejoin presents the claim token of the last grant; a grant's
        token becomes the attachment of every command from then on (:attr:`claim`)."""
        req = JoinRequest(
            want_id=want_id,
            name=self.cfg.name,
            rejoin=rejoin,
            token=self.claim.decode() if rejoin else "",
        ).encode()
        deadline = time.monotonic() + self.cfg.join_timeout_s
        while stop is None or not stop.is_set():
            for reply in session.get(self.keys.join, payload=req, timeout=2.0):
                if reply.ok is None:
                    continue
                try:
                    a = Assignment.decode(reply.ok.payload.to_bytes())
                except DecodeError as exc:
                    self.counters.count("decode_errors", self.keys.join, f"bad assignment: {exc}")
                    continue
                if not a.ok:
                    raise JoinRefusedError(a.error)
                self.claim = token_attachment(a.token)
                return a
            if time.monotonic() >= deadline:
                raise JoinRefusedError(
                    f"no world answered on {self.keys.join} within {self.cfg.join_timeout_s:.0f} s"
                )
            time.sleep(0.2)
        return None

    # --- callbacks (Zenoh threads) ------------------------------------------------------------
    def _subscribe(self, session: zenoh.Session, key: str, handler: Any) -> Any:
        """Declare a subscriber (a callback or a channel) and record its key expression."""
        self.declared.append(key)
        return session.declare_subscriber(key, handler)

    def _decoder(
        self,
        decode: Callable[[bytes], Any],
        store: Callable[[Any], None],
        *,
        check: Callable[[Any, str], str | None],
        stamped: bool = False,
    ) -> Callable[[zenoh.Sample], None]:
        """A callback that decodes, checks (``check(msg, key)``: None or why it is
        implausible) and stores a message — with ``stamped``, the pair (message, the sample's
        Zenoh timestamp in UNIX seconds or None) — and drops a bad one."""

        def on_sample(sample: zenoh.Sample) -> None:
            msg = self._accept(sample, decode, check)
            if msg is None:
                return
            if stamped:
                ts = sample.timestamp
                store((msg, None if ts is None else ts.get_time_as_ntp64().as_secs_f64()))
            else:
                store(msg)

        return on_sample

    def _odom_age_s(self, stamp_s: float | None) -> float:
        """How old odometry is by its Zenoh timestamp (the wall clocks of the stamping router
        and of this host: NTP-synchronized in a deployment, one clock in tests); 0 unstamped."""
        if stamp_s is None:
            return 0.0
        age_s = time.time() - stamp_s
        if age_s > MAX_ODOM_AGE_S:
            self._stale.warn(
                "odom",
                f"{age_s:.3f} s old (a stalled link, or clocks not synchronized): "
                f"predicted {MAX_ODOM_AGE_S} s ahead only",
            )
        return min(max(age_s, 0.0), MAX_ODOM_AGE_S)

    # --- channels drained by the main loop -----------------------------------------------------
    # Scans and peers are not delivered through Python callbacks: with N neighbours a callback
    # thread per message fights the control loop for the GIL, on a loaded machine many times the
    # cost of the put itself. They wait in Zenoh's own channels and the loop drains them.
    def _take(
        self,
        channel: Any,
        decode: Callable[[bytes], Any],
        check: Callable[[Any, str], str | None],
    ) -> list[Any]:
        """Every message waiting in ``channel``, decoded and plausible (the rest counted)."""
        out = []
        while (sample := channel.try_recv()) is not None:
            msg = self._accept(sample, decode, check)
            if msg is not None:
                out.append(msg)
        return out

    def _accept(
        self,
        sample: zenoh.Sample,
        decode: Callable[[bytes], Any],
        check: Callable[[Any, str], str | None],
    ) -> Any | None:
        """The sample's message, or None when it is malformed or implausible (counted)."""
        key = str(sample.key_expr)
        try:
            msg = decode(sample.payload.to_bytes())
        except DecodeError as exc:
            self.counters.count("decode_errors", key, str(exc))
            return None
        why = check(msg, key)
        if why is not None:
            self.counters.count("implausible", key, why)
            return None
        return msg

    # Plausibility (swarm.plausible) against the joined scenario's bounds; "now" is the stamp of
    # the latest plausible odometry (None before the first: stamps are then checked against
    # the run only).
    def _check_odom(self, odom: Odom, _key: str) -> str | None:
        assert self._bounds is not None
        why = odom_reason(self._bounds, odom)
        if why is None:
            self._now_t_s = odom.t_s
        return why

    def _peer_key(self, key: str) -> tuple[int | None, Cell | None]:
        """(robot id, cell) of a Peer's key, parsed once per key (a few hundred keys: robots ×
        the cells they cross; a flood of made-up keys only empties the memo)."""
        parsed = self._peer_keys.get(key)
        if parsed is None:
            if len(self._peer_keys) >= PEER_KEYS_MAX:
                self._peer_keys.clear()
            parsed = self._peer_keys[key] = self.keys.peer_of(key)
        return parsed

    def _check_peer(self, peer: Peer, key: str) -> str | None:
        assert self._bounds is not None
        key_id, on = self._peer_key(key)
        why = peer_reason(self._bounds, peer, key_id=key_id, now_t_s=self._now_t_s)
        if why is None and self._hearing is not None:
            # A Peer on another cell's key is heard by the wrong agents (a sender with another
            # cell size, or one that hides): it must not pass as the neighbour's whereabouts.
            cell = self._hearing.grid.cell_of(peer.x_m, peer.y_m)
            if on != cell:
                return f"at ({peer.x_m:.6g}, {peer.y_m:.6g}) in cell {cell}, on the key of {on}"
        return why

    def _check_scan(self, scan: Scan, _key: str) -> str | None:
        assert self._bounds is not None
        return scan_reason(self._bounds, scan, now_t_s=self._now_t_s)

    def _drain_peers(self) -> None:
        # Once per step for every cell heard: a loop without the list of _take.
        peers, accept, check = self._peers, self._accept, self._check_peer
        for _, rx in self._peer_subs.values():
            while (sample := rx.try_recv()) is not None:
                peer = accept(sample, Peer.decode, check)
                if peer is not None:
                    self._peers_received += 1
                    peers[peer.id] = keep_newest(peers.get(peer.id), peer)

    # --- spatial interest (swarm.interest) ------------------------------------------------------
    def _hear(self, cells: frozenset[Cell], dropped: frozenset[Cell] = frozenset()) -> None:
        """Subscribe to the Peers of ``cells`` and stop hearing ``dropped``; what came in from a
        dropped cell is read first (it is as good as any other)."""
        assert self._session is not None
        for cell in dropped:
            sub, rx = self._peer_subs[cell]
            for peer in self._take(rx, Peer.decode, self._check_peer):
                self._peers[peer.id] = keep_newest(self._peers.get(peer.id), peer)
            del self._peer_subs[cell]
            sub.undeclare()
        for cell in cells:
            self._peer_subs[cell] = self._channel(
                self._session, self.keys.peer_cell(cell), PEER_QUEUE
            )

    def _move_hearing(self, x_m: float, y_m: float) -> None:
        """A step: the cells around the robot at (x, y), subscriptions moved before the step's
        command goes out (so they reach the router before any Peer of the next tick)."""
        assert self._hearing is not None
        added, dropped = self._hearing.step(x_m, y_m)
        if added or dropped:
            self._hear(added, dropped)
            cells = sorted(self._hearing.current)
            log.info("%s", json.dumps({"event": "hearing", "robot": self._rid, "cells": cells}))

    def _peer_publisher(self, cell: Cell) -> Any:
        """The publisher of our Peer in ``cell``, with those of the cells around it declared
        ahead: a robot that crosses into a cell finds its publisher known to the routers."""
        assert self._session is not None
        pubs = self._peer_pubs
        if cell != self._peer_center:
            self._peer_center = cx, cy = cell
            ring = {(cx + i, cy + j) for i in (-1, 0, 1) for j in (-1, 0, 1)}
            for old in set(pubs) - ring:
                pubs.pop(old).undeclare()
            for c in ring - set(pubs):
                pubs[c] = self._session.declare_publisher(
                    self.keys.peer(self._rid, c), **self._peer_opts
                )
        return pubs[cell]

    def _prune_peers(self, now_t_s: float, *, speed_mps: float, timeout_s: float) -> None:
        """Forget the neighbours we may no longer hear: those whose latest Peer, grown by how
        far they may have gone since (at most ``timeout_s`` of it: the world stops a silent
        robot), reaches beyond the cells we subscribe to. Kept, a Peer that left our cells
        would stand as a ghost; a neighbour that matters is always deep inside them."""
        assert self._hearing is not None
        grid, cells = self._hearing.grid, self._hearing.current
        gone = [
            i
            for i, (_, q) in self._peers.items()
            if not grid.covers(
                cells, q.x_m, q.y_m, speed_mps * (min(max(now_t_s - q.t_s, 0.0), timeout_s))
            )
        ]
        for i in gone:
            del self._peers[i]

    def _latest_scan(self) -> Scan | None:
        if self._scan_rx is None:  # a mode that does not read scans
            return None
        scans = self._take(self._scan_rx, Scan.decode, self._check_scan)
        return scans[-1] if scans else None

    def _peers_before(self, tick: int, *, wait_s: float, step_m: float = 0.0) -> list[Peer]:
        """Each neighbour's latest Peer stamped before ``tick``.

        In lockstep (``wait_s`` > 0) this is exactly tick − 1 for every neighbour that answered
        tick − 2 from where its tick − 1 Peer is sure to reach us, whichever agents have already
        answered tick itself: we wait, at most ``wait_s``, for the stragglers' tick − 1 message
        (Zenoh does not order messages of different publishers), which keeps lockstep runs
        deterministic. Sure to reach us: ``step_m`` (how far a robot moves in a tick, at most)
        per tick since, and one more, inside the cells we heard through the last steps
        (:attr:`swarm.interest.Hearing.sure`); a neighbour nearer the edge may leave our cells
        and is too far to matter (docs/theory/interest.md).
        """
        out = []
        deadline = time.monotonic() + wait_s
        self._drain_peers()
        hearing = self._hearing
        while wait_s > 0 and hearing is not None:
            grid, sure = hearing.grid, hearing.sure
            behind = [
                lt
                for _, lt in self._peers.values()
                if tick - 3 <= lt.tick < tick - 1
                and grid.covers(sure, lt.x_m, lt.y_m, step_m * (tick - lt.tick))
            ]
            if not behind or self._stop.is_set():
                break
            if time.monotonic() >= deadline:
                for lt in behind:
                    self.counters.count(
                        "peer_waits", f"robot {lt.id}", f"no Peer of tick {tick - 1} in {wait_s} s"
                    )
                break
            time.sleep(PEER_POLL_S)
            self._drain_peers()
        for prev, latest in self._peers.values():
            if latest.tick < tick:
                out.append(latest)
            elif prev is not None and prev.tick < tick:
                out.append(prev)
        return out

    def _on_world_token(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            if self._world_seen and not self._world_alive.is_set():
                self._rejoin.set()
            self._world_seen = True
            self._world_alive.set()
            log.info("world is up")
        else:
            self._world_alive.clear()
            log.warning("world is gone: not commanding until it returns")

    # --- main loop ----------------------------------------------------------------------------
    def run(self, stop: threading.Event | None = None) -> int:
        stop = stop or threading.Event()
        self._stop = stop  # a lockstep wait for a straggler's Peer ends on it too
        k = self.keys
        with open_session(self.cfg.session) as session:
            assignment = self.join(session, self.cfg.want_id, stop=stop)
            if assignment is None:
                return Exit.INTERRUPTED
            rid = assignment.id
            drive = self._adopt(session, assignment)
            session.liveliness().declare_subscriber(
                k.alive("world", "*"), self._on_world_token, history=True
            )
            log.info(
                "%s", json.dumps({"event": "subscriptions", "robot": rid, "keys": self.declared})
            )
            # Declared only now, with the controller built and its kernels compiled (_adopt): the
            # world counts this token as a robot ready for tick 0.
            token = session.liveliness().declare_token(k.alive("agent", rid))
            if self._faults is not None:
                log.warning("injecting faults on the receive path: %s", self.cfg.faults.describe())
            cpu0_s, switches0 = time.process_time(), thread_switches()
            try:
                while True:
                    rejoined = self._loop(stop, session, drive)
                    if rejoined is None:
                        break
                    drive.close()
                    drive = self._adopt(session, rejoined)
            finally:
                token.undeclare()
                # What a tick costs this process (every thread: decoding, wake-ups, the step):
                # read by benchmarks (swarm.app.bench.load.agent_load, docs/BENCHMARKS.md).
                switches = thread_switches()
                load = {
                    "event": "load",
                    "robot": rid,
                    "steps": self._steps,
                    "cpu_s": round(time.process_time() - cpu0_s, 3),
                    "peers_received": self._peers_received,
                    **{f"{k}_switches": switches[k] - switches0[k] for k in switches},
                }
                log.info("%s", json.dumps(load))
                log.info(
                    "%s",
                    json.dumps(
                        {"event": "counters", "robot": rid, "counters": self.counters.snapshot()}
                    ),
                )
                if self._faults is not None:
                    self._faults.close()
                    log.warning(
                        "injected faults dropped %d of %d samples",
                        self._faults.dropped,
                        self._faults.received,
                    )
        return Exit.INTERRUPTED if stop.is_set() else Exit.OK

    def _adopt(self, session: zenoh.Session, assignment: Assignment) -> _Drive:
        """Everything that follows from one Assignment: the scenario's controller (built with its
        kernels compiled, for the types the wire delivers), the plausibility bounds, the
        odometry subscription and the scan and Peer ones of its mode, the publishers of its
        clock. A re-join after a world restart adopts the new world's Assignment through here
        in full: another scenario brings another goal, mode and controller."""
        k, rid = self.keys, assignment.id
        scenario = parse_scenario(assignment.scenario, source="world/join")
        controller = build_controller(scenario, rid, t0_s=assignment.t0_s)
        lockstep = assignment.clock == "lockstep"
        # Only the world simulator runs lockstep; in realtime a hardware adapter may serve
        # us, with its own clock and counters (swarm.plausible.Bounds.from_scenario).
        self._bounds = Bounds.from_scenario(scenario, run_clock=lockstep)
        self._now_t_s = None
        self._peers.clear()  # the previous world's ticks
        self._odom.clear()
        log.info(
            "driving robot %d of %s in mode %s (%s)",
            rid,
            scenario.name,
            scenario.mode,
            assignment.clock,
        )
        on_odom = self._decoder(Odom.decode, self._odom.put, check=self._check_odom, stamped=True)
        if self._faults is not None:
            on_odom = self._faults.wrap(on_odom)
        undeclare: list[Any] = [self._subscribe(session, k.odom(rid), on_odom)]
        spec = mode_spec(scenario.mode)
        self._scan_rx = None
        if spec.reads_scan:
            self._scan_rx = self._channel(session, k.scan(rid), SCAN_QUEUE, undeclare)[1]
        opts = publisher_options(lockstep=lockstep)
        self._session, self._rid, self._peer_opts = session, rid, opts
        self._forget_cells()  # a previous Assignment's
        grid = CellGrid.of(scenario.control, v_max_mps=scenario.robot.v_max_mps)
        self._grid = grid if spec.reads_peers or spec.publishes_peer else None
        self._hearing = None
        if spec.reads_peers:
            # The first cells from where the robot is meant to start (in lockstep it is
            # there): heard before the world's first tick, as every Peer of it must be.
            start = scenario.robots[rid].start
            self._hearing = Hearing(grid)
            self._hear(self._hearing.start(start.x_m, start.y_m))
        pub_cmd = session.declare_publisher(k.cmd_vel(rid), **opts)
        pub_tel = session.declare_publisher(k.telemetry(rid), **opts)
        undeclare += [pub_cmd, pub_tel]
        # The Peer's publisher is a cell's, by the cell the Peer is in (_peer_publisher).
        pubs = (pub_cmd, self._peer_publisher, pub_tel)
        return _Drive(controller, rid, scenario.mode, lockstep, pubs, undeclare)

    def _forget_cells(self) -> None:
        """Undeclare the Peer subscriptions and publishers of the cells (a re-join's new
        Assignment brings its own)."""
        for sub, _ in self._peer_subs.values():
            sub.undeclare()
        for pub in self._peer_pubs.values():
            pub.undeclare()
        self._peer_subs.clear()
        self._peer_pubs.clear()
        self._peer_center = None

    def _channel(
        self,
        session: zenoh.Session,
        key: str,
        capacity: int,
        undeclare: list[Any] | None = None,
    ) -> tuple[Any, Any]:
        """A subscriber whose samples wait in a channel for the main loop (see below); behind
        the fault injector, in a buffer that the injector fills: (subscriber, channel). The
        subscriber also goes into ``undeclare`` when given (a re-join's new Assignment
        replaces it).

        A ring: when full it drops the oldest sample. A FIFO would block Zenoh's worker when
        full — the one thread that also delivers odometry (swarm.session.COMPACT_RUNTIME) —
        and a flood of Peer messages would then stall the loop that drains them."""
        if self._faults is not None:
            buffer = SampleBuffer(capacity)
            sub = self._subscribe(session, key, self._faults.wrap(buffer.put))
            rx: Any = buffer
        else:
            sub = rx = self._subscribe(session, key, zenoh.handlers.RingChannel(capacity))
        if undeclare is not None:
            undeclare.append(sub)
        return sub, rx

    def _loop(
        self, stop: threading.Event, session: zenoh.Session, drive: _Drive
    ) -> Assignment | None:
        """Drive until stopped (None) or until a world that came back granted our robot again:
        then its Assignment, for :meth:`_adopt`."""
        controller, rid = drive.controller, drive.rid
        pub_cmd = drive.pubs[0]
        robot = controller.robot
        loop = _LoopState(
            state=controller.initial_state(),
            bound=StalenessBound.of(
                safety_margin_m=robot.safety_margin_m,
                v_max_mps=robot.limits.v_max_mps,
                dt_s=controller.dt_s,
            ),
        )
        while not stop.is_set():
            if self._rejoin.is_set():  # a new world: claim our robot again, adopt its scenario
                self._rejoin.clear()
                return self.join(session, rid, rejoin=True, stop=stop)
            latest = self._latest_odom(loop.outbox)
            if latest is None:
                continue
            odom, stamp_s = latest
            if not self._world_alive.is_set():
                loop.in_flight = None
                continue
            if odom.tick == loop.last_tick:  # the world repeated a tick: repeat our answer
                pub_cmd.put(loop.last_cmd, attachment=self.claim)
                continue
            if odom.tick < loop.last_tick:  # a restarted world: its clock starts again
                loop.state, loop.last_scan_tick = controller.initial_state(), -1
                loop.in_flight = None
            self._step(
                loop,
                odom,
                stamp_s,
                controller=controller,
                rid=rid,
                mode=drive.mode,
                lockstep=drive.lockstep,
                pubs=drive.pubs,
            )
        return None

    def _latest_odom(self, outbox: PhasedOutbox) -> tuple[Odom, float | None] | None:
        """The latest odometry and its stamp; None when none came within the outbox's wait (then
        what is due is published, and the neighbours' Peers read if their phase has come)."""
        # The latest odometry wins (realtime); lockstep has one pending at most.
        latest = self._odom.get(outbox.wait_s(time.monotonic(), 0.2))
        if latest is None:
            now = time.monotonic()
            outbox.flush(now)
            if outbox.take_read(now):
                self._drain_peers()
            return None
        outbox.flush()  # a new tick: nothing of the last one waits any longer
        return latest

    def _step(
        self,
        loop: _LoopState,
        odom: Odom,
        stamp_s: float | None,
        *,
        controller: Controller,
        rid: int,
        mode: str,
        lockstep: bool,
        pubs: tuple[Any, Any, Any],
    ) -> None:
        """One control step on a new tick's odometry, and its command, Peer and telemetry."""
        pub_cmd, pub_peer, pub_tel = pubs
        began_ns = time.perf_counter_ns()
        self._steps += 1
        peer_wait_s = PEER_WAIT_S if lockstep else 0.0
        scan = self._latest_scan()
        robot = controller.robot
        # How far a robot may move in a tick, with the plausibility checks' slack of 2.
        speed_mps = 2.0 * robot.limits.v_max_mps
        if self._hearing is not None:
            self._move_hearing(odom.x_m, odom.y_m)
        peers = self._peers_before(
            odom.tick, wait_s=peer_wait_s, step_m=speed_mps * controller.dt_s
        )
        if self._hearing is not None:
            self._prune_peers(
                odom.t_s - controller.dt_s,
                speed_mps=speed_mps,
                timeout_s=controller.config.peer_timeout_s,
            )
            peers = [q for q in peers if q.id in self._peers]
        fresh_scan = scan if scan is not None and scan.tick != loop.last_scan_tick else None
        age_s = 0.0 if lockstep else self._odom_age_s(stamp_s)
        tick_began = time.monotonic() - age_s
        neighbours = [q for q in peers if q.id != rid]
        stale = None if lockstep else self._stale_input(loop, controller, odom, age_s, neighbours)
        if not lockstep:
            # The robot moved by sim time since its odometry: on a world that runs slower than
            # real time (overloaded) the wall-clock age overstates it.
            sim_age_s = age_s * loop.sim_rate.update(odom.t_s, stamp_s)
            if loop.in_flight is not None:
                odom = predict_in_flight(odom, loop.in_flight, controller.dt_s + sim_age_s)
        t0 = time.perf_counter_ns()
        if stale is not None:  # too old to act on: stop, and skip the QP (spare the CPU)
            self.counters.count("stale_brakes", f"robot {rid}", stale)
            cmd = make_cmd(odom, 0.0, 0.0)
            # The stop is this tick's command: the next step integrates from it, one period on
            # (controller.period), not over the whole stall as if its last command still stood.
            loop.state = replace(
                loop.state,
                z_applied=applied_along_track(odom, 0.0, controller.dt_s),
                last_t_s=odom.t_s,
            )
            diag = NO_CONTROL
        else:
            obs = Observation(odom=odom, scan=fresh_scan, peers=neighbours)
            cmd, loop.state, diag = self._control(controller, loop.state, obs)
        control_us = (time.perf_counter_ns() - t0) * 1e-3
        if diag.step_fault:
            self.counters.count("step_faults", f"robot {rid}", diag.step_fault)
        step_s = (time.perf_counter_ns() - began_ns) * 1e-9
        if not lockstep and step_s > controller.dt_s:  # it draws the next ticks' odometry late
            self.counters.count("overruns", f"robot {rid}", f"step took {step_s * 1e3:.1f} ms")
        if fresh_scan is not None:
            loop.last_scan_tick = fresh_scan.tick
        # In realtime the command goes first, at once (it is what the world waits for: e2e
        # latency), and the Peer and telemetry wait for the common publishing phase
        # (PhasedOutbox). In lockstep all three go together once built (one wake-up of Zenoh's
        # worker sends them), the command last: the world advances the tick on its command,
        # and a telemetry sent after it could arrive a tick late, its QP status lost from the
        # record (one link keeps the order of one session's puts).
        loop.last_cmd = cmd.encode()
        if not lockstep:
            pub_cmd.put(loop.last_cmd, attachment=self.claim)
        loop.in_flight = (cmd.v_mps, cmd.omega_radps)
        loop.last_tick = odom.tick
        rest: list[tuple[Any, bytes]] = []
        if mode_spec(mode).publishes_peer:
            peer = controller.peer_message(odom, loop.state)
            assert self._grid is not None
            rest.append((pub_peer(self._grid.cell_of(peer.x_m, peer.y_m)), peer.encode()))
        tel = telemetry_message(
            robot_id=rid,
            mode=mode,
            cmd=cmd,
            diag=diag,
            control_us=control_us,
            counters=self.counters.nonzero(),
        )
        rest.append((pub_tel, tel.encode()))
        outbox = loop.outbox
        if lockstep:
            outbox.hold(tick_began, rest)
            outbox.flush()
            pub_cmd.put(loop.last_cmd, attachment=self.claim)
            return
        outbox.hold(
            tick_began + PUBLISH_PHASE * controller.dt_s,
            rest,
            read_due=tick_began + READ_PHASE * controller.dt_s
            if self._hearing is not None
            else math.inf,
        )
        outbox.flush(time.monotonic())

    def _control(
        self, controller: Controller, state: ModeState, obs: Observation
    ) -> tuple[Cmd, ModeState, Diagnostics]:
        """The controller's step; one that raises anyway (a bug: the controller turns numeric
        faults into braking itself) is logged — its traceback once — and replaced by the
        braking step, and the loop goes on."""
        try:
            return controller.step(state, obs)
        except Exception as exc:  # any bug in a step must not stop the robot's brain
            why = f"step raised {type(exc).__name__}: {exc}"
            if not self._traceback_logged:
                self._traceback_logged = True
                log.error(
                    "control step raised (braking; later ones logged briefly):\n%s",
                    traceback.format_exc(),
                )
            try:
                return controller.fault(state, obs, why)
            except Exception:  # the state itself is broken: stop, and start afresh
                stop = make_cmd(obs.odom, 0.0, 0.0)
                return stop, controller.initial_state(), NO_CONTROL._replace(step_fault=why)

    def _stale_input(
        self,
        loop: _LoopState,
        controller: Controller,
        odom: Odom,
        age_s: float,
        peers: Sequence[Peer],
    ) -> str | None:
        """Why this step's inputs are too old to act on (realtime), None when they are not:
        the odometry by its age, a near neighbour by its Peer's age relative to the odometry
        (a silent one, older than peer_timeout_s, is the controller's standing disc)."""
        bound = loop.bound
        if age_s > bound.odom_age_max_s:
            return f"odometry {age_s * 1e3:.0f} ms old (bound {bound.odom_age_max_s * 1e3:.0f} ms)"
        robot, timeout_s = controller.robot, controller.config.peer_timeout_s
        for q in peers:
            peer_age_s = odom.t_s - q.t_s
            if peer_age_s > timeout_s:
                continue
            contact_m = robot.radius_m + q.radius_m + robot.safety_margin_m
            gap_m = math.hypot(q.x_m - odom.x_m, q.y_m - odom.y_m) - contact_m
            if stale_peer_is_near(
                gap_m=gap_m, age_s=peer_age_s, v_max_mps=robot.limits.v_max_mps, bound=bound
            ):
                return (
                    f"robot {q.id}'s Peer {peer_age_s * 1e3:.0f} ms old at {gap_m:.2f} m "
                    f"(bound {bound.peer_age_max_s * 1e3:.0f} ms)"
                )
        return None


@dataclass(frozen=True)
class _Drive:
    """What one Assignment sets up (:meth:`AgentNode._adopt`), until a re-join replaces it."""

    controller: Controller
    rid: int
    mode: str
    lockstep: bool
    pubs: tuple[Any, Any, Any]  # cmd_vel, peer, telemetry
    declared: list[Any]  # its subscribers and publishers

    def close(self) -> None:
        for entity in self.declared:
            entity.undeclare()


@dataclass
class _LoopState:
    """What the agent's loop carries from one tick to the next."""

    state: ModeState
    bound: StalenessBound  # realtime: how old inputs may be (swarm.staleness)
    sim_rate: SimRate = field(default_factory=SimRate)  # realtime: sim s per wall s
    last_tick: int = -1
    last_scan_tick: int = -1
    last_cmd: bytes = b""
    in_flight: tuple[float, float] | None = None  # the last command sent (realtime)
    outbox: PhasedOutbox = field(default_factory=PhasedOutbox)


def predict_in_flight(odom: Odom, cmd: tuple[float, float], dt_s: float) -> Odom:
    """The odometry ``dt_s`` ahead under the command already sent: one control period, plus
    the odometry's age.

    In realtime a command reaches the world after the tick it was computed for has begun, so it
    acts one tick late while the previous one still drives the robot. Planning from the state
    that the command in flight will have produced keeps the CBF's prediction true under that
    delay, which planning from the measured state does not. Lockstep does not need it: there a
    command acts exactly on its own tick.

    Late odometry (delayed on the network, or waiting while the agent was busy) shows the robot
    where it was: the commands sent since have kept it moving, so it is advanced by its age as
    well (in sim time, :class:`swarm.staleness.SimRate`), and its time with it — the neighbours'
    Peer messages are then predicted to that same time, which keeps the whole picture current
    rather than uniformly late.
    """
    v, w = cmd
    x_m, y_m, theta_rad = integrate_pose((odom.x_m, odom.y_m, odom.theta_rad), v, w, dt_s)
    return Odom(
        t_s=odom.t_s + dt_s,
        tick=odom.tick,
        x_m=x_m,
        y_m=y_m,
        theta_rad=theta_rad,
        v_mps=v,
        omega_radps=w,
    )

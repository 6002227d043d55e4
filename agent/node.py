"""One robot's agent as a Zenoh node (``swarm agent``, ``python -m agent``).

decode → pure step (:class:`agent.control.controller.Controller`) → encode/publish, nothing
else. The agent asks ``world/join`` for a robot (``--id auto``) or claims one (``--id K``); the
reply carries the scenario, so the agent needs no files. It subscribes to ITS OWN ``odom`` and
(modes that read it: ``reads_scan`` in :mod:`swarm.modes`) ITS OWN ``scan`` only — and,
in the modes that read neighbours (``state`` and the baselines ``robotarium``, ``orca``:
``reads_peers`` in :mod:`swarm.modes`), to every robot's ``peer`` — and publishes its
``cmd_vel``, ``peer`` (those modes) and ``telemetry``.
Decentralization is a property of this wiring: the key expressions it declares are recorded
in :attr:`AgentNode.declared` and logged at start.

It commands only while the world's liveliness token is present, and when a world (re)appears
after being away it joins again for the same robot.

Stale input (realtime): it plans from its odometry predicted to the time its command takes
effect — forward by the command in flight and by the odometry's age, read from the sample's
Zenoh timestamp (stamped by the router that forwarded it; :func:`predict_in_flight`). With
``--inject-loss``/``--inject-delay-ms`` (:mod:`swarm.faults`) every incoming sample (odom,
scan, peer) goes through a fault injector first.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import queue
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import zenoh

from agent.build import build_controller
from agent.control.controller import Controller
from agent.control.pipeline import ModeState, Observation
from agent.telemetry import telemetry_message
from swarm.args import add_id_argument
from swarm.faults import (
    FaultConfig,
    FaultConfigError,
    FaultInjector,
    SampleBuffer,
    add_fault_arguments,
    fault_config_from_args,
)
from swarm.geometry import integrate_pose  # pure kinematics, shared with the simulator
from swarm.keys import Keys
from swarm.messages import Assignment, DecodeError, JoinRequest, Odom, Peer, Scan
from swarm.modes import mode_spec
from swarm.proc import Exit, RateLimitedLog, add_log_arguments, setup_logging, stop_on_signals
from swarm.scenario import ScenarioError, parse_scenario
from swarm.session import (
    SessionConfig,
    SessionError,
    add_session_arguments,
    open_session,
    publisher_options,
    session_from_args,
)

log = logging.getLogger("agent")
PEER_WAIT_S = 0.5  # lockstep: longest wait for a neighbour's Peer of the previous tick
PEER_POLL_S = 0.0002  # lockstep: poll period while waiting for a straggler's Peer
PEER_QUEUE = 4096  # Peer messages buffered between two steps (N neighbours × a few ticks)
SCAN_QUEUE = 4  # scans kept between two steps (the latest wins)
# Realtime: a step's Peer and telemetry are published at this fraction of the control period
# after the tick began (PhasedOutbox), the same moment for every agent.
PUBLISH_PHASE = 0.5
# Realtime: the neighbours' Peers (sent at PUBLISH_PHASE) are decoded at this fraction of the
# period, while the agent would otherwise wait, so that the next tick's path from odometry to
# command holds the step and the few Peers that came in later, not all of them.
READ_PHASE = 0.75
# Realtime: odometry is predicted forward by its age, at most this far (older data means a
# stalled link or clocks that disagree, and is logged): a bound on a skewed clock's harm.
MAX_ODOM_AGE_S = 0.25


class JoinRefusedError(RuntimeError):
    pass


@dataclass
class PhasedOutbox:
    """A step's messages held until a common phase of the control period, and the moment to
    read the neighbours' (realtime).

    Every agent's Peer goes to every other agent: N² deliveries a tick. Published as each agent
    finishes its step they reach a subscriber one by one, and each one wakes its Zenoh worker;
    published at the same moment by everyone (``due`` is the tick's start, from the odometry's
    Zenoh timestamp, plus a fixed phase) they arrive together and are read in a few batches,
    which costs a receiver several times less per message (docs/BENCHMARKS.md). Nothing is
    fresher either way: a neighbour reads Peers when its next tick begins, after the phase. The
    command is not held (the world waits for it), and the messages go out at once if the next
    odometry comes first.

    ``read_due`` is when the loop decodes the Peers that came in at that phase (``take_read``),
    instead of when the next odometry arrives: the same work, off the path from odometry to
    command (``swarm bench e2e --agents 20`` shows the gain).
    """

    pending: list[tuple[Any, bytes]] = field(default_factory=list)  # (publisher, payload)
    due: float = math.inf  # time.monotonic() at which they go
    read_due: float = math.inf  # time.monotonic() at which the neighbours' Peers are read

    def hold(
        self, due: float, messages: list[tuple[Any, bytes]], *, read_due: float = math.inf
    ) -> None:
        self.flush()
        self.pending, self.due, self.read_due = messages, due, read_due

    def wait_s(self, now: float, longest_s: float) -> float:
        """How long the loop may block before the held messages or the reading are due."""
        first = min(self.due if self.pending else math.inf, self.read_due)
        return min(longest_s, max(0.0, first - now))

    def flush(self, now: float = math.inf) -> None:
        """Publish what is held if it is due by ``now`` (by default: whatever is held)."""
        if self.pending and now >= self.due:
            for publisher, payload in self.pending:
                publisher.put(payload)
            self.pending, self.due = [], math.inf

    def take_read(self, now: float) -> bool:
        """True once, when the reading is due by ``now``."""
        if now >= self.read_due:
            self.read_due = math.inf
            return True
        return False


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
        self.decode_errors = 0
        self._odom: queue.Queue[tuple[Odom, float | None]] = queue.Queue()  # (odom, stamp)
        self._faults = FaultInjector(config.faults) if config.faults.active else None
        self._stale = RateLimitedLog(log)
        self._scan_rx: Any = None
        self._peer_rx: Any = None
        self._peers: dict[int, tuple[Peer | None, Peer]] = {}  # id → (previous, latest)
        self._lock = threading.Condition()
        self._world_alive = threading.Event()
        self._world_seen = False
        self._rejoin = threading.Event()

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
        ``stop`` is set first."""
        req = JoinRequest(want_id=want_id, name=self.cfg.name, rejoin=rejoin).encode()
        deadline = time.monotonic() + self.cfg.join_timeout_s
        while stop is None or not stop.is_set():
            for reply in session.get(self.keys.join, payload=req, timeout=2.0):
                if reply.ok is None:
                    continue
                try:
                    a = Assignment.decode(reply.ok.payload.to_bytes())
                except DecodeError as exc:
                    self.decode_errors += 1
                    log.warning("bad assignment: %s", exc)
                    continue
                if not a.ok:
                    raise JoinRefusedError(a.error)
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
        self, decode: Callable[[bytes], Any], store: Callable[[Any], None], *, stamped: bool = False
    ) -> Callable[[zenoh.Sample], None]:
        """A callback that decodes and stores a message — with ``stamped``, the pair (message,
        the sample's Zenoh timestamp in UNIX seconds or None) — and drops a bad one."""

        def on_sample(sample: zenoh.Sample) -> None:
            try:
                msg = decode(sample.payload.to_bytes())
            except DecodeError as exc:
                with self._lock:
                    self.decode_errors += 1
                log.debug("dropped %s: %s", sample.key_expr, exc)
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
    def _take(self, channel: Any, decode: Callable[[bytes], Any]) -> list[Any]:
        out = []
        while (sample := channel.try_recv()) is not None:
            try:
                out.append(decode(sample.payload.to_bytes()))
            except DecodeError as exc:
                self.decode_errors += 1
                log.debug("dropped %s: %s", sample.key_expr, exc)
        return out

    def _drain_peers(self) -> None:
        if self._peer_rx is None:
            return
        for peer in self._take(self._peer_rx, Peer.decode):
            held = self._peers.get(peer.id)
            self._peers[peer.id] = (None if held is None else held[1], peer)

    def _latest_scan(self) -> Scan | None:
        if self._scan_rx is None:  # a mode that does not read scans
            return None
        scans = self._take(self._scan_rx, Scan.decode)
        return scans[-1] if scans else None

    def _peers_before(self, tick: int, *, wait_s: float) -> list[Peer]:
        """Each neighbour's latest Peer stamped before ``tick``.

        In lockstep (``wait_s`` > 0) this is exactly tick − 1 for every neighbour that answered
        tick − 2, whichever agents have already answered tick itself: we wait, at most
        ``wait_s``, for the stragglers' tick − 1 message (Zenoh does not order messages of
        different publishers), which keeps lockstep runs deterministic.
        """
        out = []
        deadline = time.monotonic() + wait_s
        self._drain_peers()
        while wait_s > 0:
            behind = [lt for _, lt in self._peers.values() if tick - 3 <= lt.tick < tick - 1]
            if not behind or time.monotonic() >= deadline:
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
        k = self.keys
        with open_session(self.cfg.session) as session:
            assignment = self.join(session, self.cfg.want_id, stop=stop)
            if assignment is None:
                return Exit.INTERRUPTED
            rid = assignment.id
            scenario = parse_scenario(assignment.scenario, source="world/join")
            controller = build_controller(scenario, rid, t0_s=assignment.t0_s)
            log.info(
                "driving robot %d of %s in mode %s (%s)",
                rid,
                scenario.name,
                scenario.mode,
                assignment.clock,
            )
            on_odom = self._decoder(Odom.decode, self._odom.put, stamped=True)
            if self._faults is not None:
                on_odom = self._faults.wrap(on_odom)
            self._subscribe(session, k.odom(rid), on_odom)
            spec = mode_spec(scenario.mode)
            if spec.reads_scan:
                self._scan_rx = self._channel(session, k.scan(rid), SCAN_QUEUE)
            if spec.reads_peers:
                self._peer_rx = self._channel(session, k.robot("*", "peer"), PEER_QUEUE)
            session.liveliness().declare_subscriber(
                k.alive("world", "*"), self._on_world_token, history=True
            )
            opts = publisher_options(lockstep=assignment.clock == "lockstep")
            pub_cmd = session.declare_publisher(k.cmd_vel(rid), **opts)
            pub_peer = session.declare_publisher(k.peer(rid), **opts)
            pub_tel = session.declare_publisher(k.telemetry(rid), **opts)
            log.info(
                "%s", json.dumps({"event": "subscriptions", "robot": rid, "keys": self.declared})
            )
            token = session.liveliness().declare_token(k.alive("agent", rid))
            if self._faults is not None:
                log.warning("injecting faults on the receive path: %s", self.cfg.faults.describe())
            try:
                self._loop(
                    stop,
                    session,
                    controller=controller,
                    rid=rid,
                    mode=scenario.mode,
                    lockstep=assignment.clock == "lockstep",
                    pub_cmd=pub_cmd,
                    pub_peer=pub_peer,
                    pub_tel=pub_tel,
                )
            finally:
                token.undeclare()
                if self._faults is not None:
                    self._faults.close()
                    log.warning(
                        "injected faults dropped %d of %d samples",
                        self._faults.dropped,
                        self._faults.received,
                    )
        return Exit.INTERRUPTED if stop.is_set() else Exit.OK

    def _channel(self, session: zenoh.Session, key: str, capacity: int) -> Any:
        """A subscriber whose samples wait in a channel for the main loop (see below); behind
        the fault injector, in a buffer that the injector fills.

        A ring: when full it drops the oldest sample. A FIFO would block Zenoh's worker when
        full — the one thread that also delivers odometry (swarm.session.COMPACT_RUNTIME) —
        and a flood of Peer messages would then stall the loop that drains them."""
        if self._faults is not None:
            buffer = SampleBuffer(capacity)
            self._subscribe(session, key, self._faults.wrap(buffer.put))
            return buffer
        return self._subscribe(session, key, zenoh.handlers.RingChannel(capacity))

    def _loop(
        self,
        stop: threading.Event,
        session: zenoh.Session,
        *,
        controller: Controller,
        rid: int,
        mode: str,
        lockstep: bool,
        pub_cmd: Any,
        pub_peer: Any,
        pub_tel: Any,
    ) -> None:
        state: ModeState = controller.initial_state()
        publishes_peer = mode_spec(mode).publishes_peer
        peer_wait_s = PEER_WAIT_S if lockstep else 0.0
        last_tick = -1
        last_scan_tick = -1
        last_cmd = b""
        in_flight: tuple[float, float] | None = None  # the last command sent (realtime)
        outbox = PhasedOutbox()
        while not stop.is_set():
            if self._rejoin.is_set():  # a new world: claim our robot again, start afresh
                self._rejoin.clear()
                if self.join(session, rid, rejoin=True, stop=stop) is None:
                    break
                state, last_tick, last_scan_tick = controller.initial_state(), -1, -1
                in_flight = None
            try:
                odom, stamp_s = self._odom.get(timeout=outbox.wait_s(time.monotonic(), 0.2))
            except queue.Empty:
                now = time.monotonic()
                outbox.flush(now)
                if outbox.take_read(now):
                    self._drain_peers()
                continue
            outbox.flush()  # a new tick: nothing of the last one waits any longer
            while True:  # latest odometry wins (realtime); lockstep has one pending at most
                try:
                    odom, stamp_s = self._odom.get_nowait()
                except queue.Empty:
                    break
            if not self._world_alive.is_set():
                in_flight = None
                continue
            if odom.tick == last_tick:  # the world repeated a tick: repeat our answer
                pub_cmd.put(last_cmd)
                continue
            if odom.tick < last_tick:  # a restarted world: its clock starts again
                state, last_scan_tick = controller.initial_state(), -1
                in_flight = None
            scan = self._latest_scan()
            peers = self._peers_before(odom.tick, wait_s=peer_wait_s)
            fresh_scan = scan if scan is not None and scan.tick != last_scan_tick else None
            age_s = 0.0 if lockstep else self._odom_age_s(stamp_s)
            tick_began = time.monotonic() - age_s
            if not lockstep and in_flight is not None:
                odom = predict_in_flight(odom, in_flight, controller.dt_s + age_s)
            obs = Observation(odom=odom, scan=fresh_scan, peers=[q for q in peers if q.id != rid])
            t0 = time.perf_counter_ns()
            cmd, state, diag = controller.step(state, obs)
            control_us = (time.perf_counter_ns() - t0) * 1e-3
            if fresh_scan is not None:
                last_scan_tick = fresh_scan.tick
            # The command first: it is what the world waits for (e2e latency); the neighbours'
            # Peer next; telemetry, read by no robot, last. In realtime those two wait for the
            # common publishing phase (PhasedOutbox); lockstep neighbours wait for the Peer.
            last_cmd = cmd.encode()
            pub_cmd.put(last_cmd)
            in_flight = (cmd.v_mps, cmd.omega_radps)
            last_tick = odom.tick
            rest: list[tuple[Any, bytes]] = []
            if publishes_peer:
                rest.append((pub_peer, controller.peer_message(odom, state).encode()))
            tel = telemetry_message(
                robot_id=rid, mode=mode, cmd=cmd, diag=diag, control_us=control_us
            )
            rest.append((pub_tel, tel.encode()))
            if lockstep:
                outbox.hold(tick_began, rest)
            else:
                outbox.hold(
                    tick_began + PUBLISH_PHASE * controller.dt_s,
                    rest,
                    read_due=tick_began + READ_PHASE * controller.dt_s
                    if self._peer_rx is not None
                    else math.inf,
                )
            outbox.flush(time.monotonic())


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
    well, and its time with it — the neighbours' Peer messages are then predicted to that same
    time, which keeps the whole picture current rather than uniformly late.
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


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarm agent", description=__doc__.splitlines()[0])
    add_agent_arguments(p)
    return p


def add_agent_arguments(p: argparse.ArgumentParser) -> None:
    add_log_arguments(p)
    add_id_argument(p, auto=True, help="robot id to drive, or 'auto' for any free one (default)")
    add_session_arguments(p)
    p.add_argument("--name", default=None, help="a name for the world's log")
    p.add_argument(
        "--join-timeout-s",
        type=float,
        default=AgentNodeConfig.join_timeout_s,
        help="give up (exit 4) when no world answers world/join this long",
    )
    add_fault_arguments(p)


def run_from_args(args: argparse.Namespace) -> int:
    setup_logging("agent", args.log_level)
    want: int | None = args.id
    try:
        faults = fault_config_from_args(args)
        session = session_from_args(args)
    except (FaultConfigError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return Exit.BAD_INPUT
    config = AgentNodeConfig(
        session=session,
        want_id=want,
        name=args.name or f"agent-{want if want is not None else 'auto'}",
        keys=Keys(args.namespace),
        join_timeout_s=args.join_timeout_s,
        faults=faults,
    )
    try:
        return AgentNode(config).run(stop_on_signals())
    except SessionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return Exit.NO_ROUTER
    except (JoinRefusedError, ScenarioError) as exc:
        print(f"error: join refused: {exc}", file=sys.stderr)
        return Exit.JOIN_REFUSED


def main(argv: Sequence[str] | None = None) -> int:
    return run_from_args(build_parser().parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

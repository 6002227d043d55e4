"""The world simulator as a Zenoh node (``swarm world SCENARIO``, ``python -m world``).

decode → pure step (:class:`world.episode.Episode`) → encode/publish, nothing else. It serves
``world/join``, publishes every robot's ``odom`` (control rate) and ``scan`` (lidar rate),
``world/truth``, ``world/clock`` and ``world/events``, consumes every ``cmd_vel`` (and, for the
record only, every ``telemetry``), declares its liveliness token and watches the agents'.

Clocks:
* **lockstep** (default): tick k publishes scans then odometry stamped k, then waits — at most
  ``lockstep_timeout_s`` — for the command stamped k of every robot whose agent is alive, then
  integrates. Deterministic: the same scenario gives the trajectories of the in-process runner.
* **realtime** (``--realtime``): ticks on the wall clock; the latest command wins, applied only
  while its stamp is at most :attr:`~swarm.staleness.StalenessBound.command_ticks` behind the
  tick (the bound derived from the safety margin; else the robot is braked, counted as
  ``stale_commands``) and for at most ``hold_max_s`` of wall time after it arrived (else held at
  rest, ``hold_stops``); a robot whose last command is older than ``watchdog_s`` is stopped,
  counted and logged. The stamp rule is the safety rule, in sim time: what the command knew is
  never older than the margin absorbs. ``hold_max_s`` and ``watchdog_s`` are wall-time rules for
  a silent agent (held at once, reported as gone after the watchdog). A tick that starts more
  than one period behind its schedule is counted (``late_ticks``) and the schedule restarts from
  now: an overloaded world runs slower than real time instead of catching up in a burst of
  ticks that no agent could answer.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from swarm.acl import run_grants
from swarm.args import (
    add_scenario_argument,
    add_scenario_overrides,
    non_negative_int,
    positive_float,
    scenario_from_args,
)
from swarm.inputs import InputFileError, new_run_folder, output_folder
from swarm.join import ClaimTable, JoinServer, SpoofLog, presented_token
from swarm.keys import Keys
from swarm.messages import (
    CMD_WATCHDOG_S,
    Assignment,
    Clock,
    Cmd,
    DecodeError,
    Event,
    JoinRequest,
    M,
    Telemetry,
)
from swarm.metrics import summarize, write_summary
from swarm.plausible import Bounds, cmd_reason, telemetry_reason
from swarm.proc import (
    Exit,
    add_log_arguments,
    realtime_gil,
    setup_logging,
    stop_on_signals,
)
from swarm.record import read_record
from swarm.scenario import Scenario, ScenarioError, scenario_to_dict
from swarm.session import (
    SessionConfig,
    SessionError,
    add_session_arguments,
    open_session,
    publisher_options,
    secure_listener,
    session_from_args,
)
from swarm.staleness import StalenessBound, command_is_fresh
from world.episode import Episode

log = logging.getLogger("world")
# Telemetry buffered between two ticks (N agents × a few ticks); a ring drops the oldest when
# full instead of blocking Zenoh's worker, which also delivers the commands.
TELEMETRY_QUEUE = 8192
# Lockstep: the longest wait for tick 0's commands. An agent's first step pays its one-time
# compilation (numba kernels, a cold cache on a fresh install: several seconds on a loaded
# machine); timing it out would make the run differ from the in-process one for no reason.
FIRST_TICK_S = 60.0


@dataclass(frozen=True)
class WorldNodeConfig:
    scenario: Scenario
    out_dir: Path
    session: SessionConfig
    keys: Keys = field(default_factory=Keys)
    realtime: bool = False
    wait_for: int = 0  # agents that must have joined before tick 0
    start_timeout_s: float = 120.0
    lockstep_timeout_s: float = 5.0
    watchdog_s: float = CMD_WATCHDOG_S
    # Realtime: a command is applied for at most this long after it arrived; an agent that has
    # not answered since (overloaded, or its link stalls) has its robot held at rest — counted
    # as hold_stops — until a new command comes. The CBF-QP plans one control period ahead:
    # applying its answer for half a second (up to the watchdog) is not what it certified.
    hold_max_s: float = 0.1
    publish_truth: bool = True


class WorldNode:
    def __init__(self, config: WorldNodeConfig) -> None:
        self.cfg = config
        self.keys = config.keys
        self.episode = Episode(
            config.scenario,
            config.out_dir,
            transport="zenoh-realtime" if config.realtime else "zenoh",
        )
        n = self.episode.n
        self._bounds = Bounds.from_scenario(config.scenario)  # this world is the run's clock
        self._cond = threading.Condition()
        self._cmds: list[Cmd | None] = [None] * n
        self._cmd_wall: list[float] = [-math.inf] * n
        self._telemetry: list[Telemetry | None] = [None] * n
        self._tel_rx: Any = None  # the telemetry channel, once the session is open
        self._claims = ClaimTable(range(n), serves_all=True)
        self._live = self._claims.live  # robots whose agent's token is present
        self._join = JoinServer(
            self._claims,
            lock=self._cond,
            assignment=self._assignment,
            on_bad=lambda why: self._count_bad(self.keys.join, why),
        )
        self._stopped: set[int] = set()  # robots currently stopped by the watchdog
        self._odom_wall = 0.0
        self._latency_us: list[float] = []
        self._late = 0
        self._spoofs = SpoofLog(log)  # the first refused command of each source
        self._stop = threading.Event()  # set by the caller of run() to end the run early

    # --- callbacks (Zenoh threads) ------------------------------------------------------------
    def _robot_message(self, sample: zenoh.Sample, cls: type[M]) -> tuple[int, M] | None:
        """(robot id, message) of a sample on a robot's key; None for a malformed payload or a
        robot that does not exist, which is counted in ``decode_errors`` and logged."""
        key = str(sample.key_expr)
        rid = self.keys.robot_id_of(key)
        try:
            msg = cls.decode(sample.payload.to_bytes())
        except DecodeError as exc:
            self._count_bad(key, str(exc))
            return None
        if rid is None or not 0 <= rid < self.episode.n:
            self._count_bad(key, "no such robot")
            return None
        return rid, msg

    def _on_cmd(self, sample: zenoh.Sample) -> None:
        got = self._robot_message(sample, Cmd)
        if got is None:
            return
        rid, cmd = got
        why = cmd_reason(self._bounds, cmd, now_tick=self.episode.tick)
        if why is not None:
            self._count_implausible(str(sample.key_expr), why)
            return
        presented = presented_token(sample)
        with self._cond:
            if not self._claims.accepts(rid, presented):  # not from the agent that claimed rid
                self.episode.counters.count("spoofed_commands", log=False)  # per source below
                spoofed = self.episode.counters["spoofed_commands"]
            else:
                spoofed = 0
                self._cmds[rid] = cmd
                self._cmd_wall[rid] = time.monotonic()
                if cmd.tick == self.episode.tick:
                    self._latency_us.append((self._cmd_wall[rid] - self._odom_wall) * 1e6)
                self._cond.notify_all()
        if spoofed:  # logged outside the lock that the world's tick waits on
            self._spoofs.refused(str(sample.key_expr), rid, presented, spoofed)

    def _latest_telemetry(self) -> list[Telemetry | None]:
        """Each robot's latest telemetry, after draining what arrived since the last tick
        (main thread). Telemetry waits in a Zenoh channel rather than a Python callback: with
        N agents that is N fewer GIL hand-offs per tick, on the one Zenoh worker thread that
        also delivers the commands (swarm.session.COMPACT_RUNTIME)."""
        while self._tel_rx is not None and (sample := self._tel_rx.try_recv()) is not None:
            got = self._robot_message(sample, Telemetry)
            if got is None:
                continue
            rid, tel = got
            why = telemetry_reason(self._bounds, tel, key_id=rid)
            if why is None:
                self._telemetry[rid] = tel
            else:
                self._count_implausible(str(sample.key_expr), why)
        return list(self._telemetry)

    def _count_bad(self, key: str, why: str) -> None:
        self.episode.counters.count("decode_errors", key, why)

    def _count_implausible(self, key: str, why: str) -> None:
        self.episode.counters.count("implausible", key, why)

    def _on_agent_token(self, sample: zenoh.Sample) -> None:
        rid = self.keys.robot_id_of(str(sample.key_expr))
        if rid is None:
            return
        with self._cond:
            if sample.kind == zenoh.SampleKind.PUT:
                self._claims.agent_up(rid)
                kind = "agent_joined"
            else:
                self._claims.agent_gone(rid)
                if 0 <= rid < len(self._cmds):
                    self._cmds[rid] = None  # its robot stops on the next tick
                kind = "agent_left"
            self._cond.notify_all()
        self._publish_event(kind, robot=rid)

    def _assignment(self, rid: int | None, error: str, req: JoinRequest | None) -> Assignment:
        if rid is not None and req is not None:
            log.info("join: %s drives robot %d", req.name, rid)
        return Assignment(
            ok=rid is not None,
            id=rid if rid is not None else 0,
            error=error,
            scenario=scenario_to_dict(self.cfg.scenario),
            clock="realtime" if self.cfg.realtime else "lockstep",
            t0_s=0.0,
        )

    # --- publishing ---------------------------------------------------------------------------
    def _publish_event(self, type: str, *, robot: int | None = None, detail: str = "") -> None:
        ep = self.episode
        log.info(
            "event %s%s%s",
            type,
            "" if robot is None else f" robot {robot}",
            f": {detail}" if detail else "",
        )
        with self._cond:
            ep.event(type, robot=robot, detail=detail)
        if hasattr(self, "_session"):
            ev = Event(t_s=ep.state.t_s, tick=ep.tick, type=type, robot=robot, detail=detail)
            self._session.put(self.keys.events, ev.encode())

    def _publish_sensors(self) -> None:
        ep = self.episode
        odoms, scans = ep.sense()
        tick = ep.tick
        self._pub_clock.put(Clock(t_s=ep.state.t_s, tick=tick, realtime=self.cfg.realtime).encode())
        if scans is not None:
            for i, scan in enumerate(scans):
                if scan is not None:  # None: lost on the way ([realism])
                    self._pub_scan[i].put(scan)
        with self._cond:
            self._odom_wall = time.monotonic()
        for i, odom in enumerate(odoms):
            self._pub_odom[i].put(odom)
        if self.cfg.publish_truth:
            self._pub_truth.put(ep.truth().encode())

    # --- main loop ----------------------------------------------------------------------------
    def run(self, stop: threading.Event | None = None) -> int:
        """Serve the scenario until it ends (:attr:`Exit.OK`) or ``stop`` is set
        (:attr:`Exit.INTERRUPTED`); the record is finished either way."""
        self._stop = stop or threading.Event()
        k, n = self.keys, self.episode.n
        # Named at start and end: in compose the run is one folder among many in the runs volume.
        log.info("run folder %s", self.episode.out_dir.resolve())
        with open_session(self.cfg.session) as session:
            self._session = session
            opts = publisher_options(lockstep=not self.cfg.realtime)
            self._pub_odom = [session.declare_publisher(k.odom(i), **opts) for i in range(n)]
            self._pub_scan = [session.declare_publisher(k.scan(i), **opts) for i in range(n)]
            self._pub_clock = session.declare_publisher(k.clock)
            self._pub_truth = session.declare_publisher(k.truth)
            session.declare_subscriber(k.robot("*", "cmd_vel"), self._on_cmd)
            self._tel_rx = session.declare_subscriber(
                k.robot("*", "telemetry"), zenoh.handlers.RingChannel(TELEMETRY_QUEUE)
            )
            session.liveliness().declare_subscriber(
                k.alive("agent", "*"), self._on_agent_token, history=True
            )
            session.declare_queryable(k.join, self._join.on_query)
            token = session.liveliness().declare_token(k.alive("world", 0))
            try:
                if not self._wait_for_agents():
                    return Exit.INTERRUPTED if self._stop.is_set() else Exit.FAILED
                self._publish_event("run_started", detail=f"{n} robots")
                if self.cfg.realtime:
                    self._run_realtime()
                else:
                    self._run_lockstep()
                if self._stop.is_set():
                    return Exit.INTERRUPTED
                self._publish_event("run_finished")
            finally:
                self._finish()
                token.undeclare()
        return Exit.OK

    def _wait_for_agents(self) -> bool:
        deadline = time.monotonic() + self.cfg.start_timeout_s
        with self._cond:
            while len(self._live) < self.cfg.wait_for:
                if self._stop.is_set():
                    return False
                left = deadline - time.monotonic()
                if left <= 0:
                    log.error(
                        "only %d of %d agents joined within %.0f s",
                        len(self._live),
                        self.cfg.wait_for,
                        self.cfg.start_timeout_s,
                    )
                    return False
                self._cond.wait(min(left, 0.5))
        return True

    def _run_lockstep(self) -> None:
        ep = self.episode
        running = True
        while running and not self._stop.is_set():
            tick = ep.tick
            self._publish_sensors()
            wait_s = (
                self.cfg.lockstep_timeout_s
                if tick
                else max(self.cfg.lockstep_timeout_s, FIRST_TICK_S)
            )
            deadline = time.monotonic() + wait_s
            with self._cond:
                while True:
                    missing = [i for i in self._live if not self._has_command(i, tick)]
                    if not missing or time.monotonic() >= deadline or self._stop.is_set():
                        break
                    self._cond.wait(max(0.0, min(0.5, deadline - time.monotonic())))
                cmds, telemetry = self._commands_for(tick)
            if self._stop.is_set():  # interrupted while waiting: this tick is not integrated
                break
            for i in missing:
                self._publish_event("lockstep_timeout", robot=i, detail=f"no command for {tick}")
            running = ep.advance(cmds, telemetry)

    def _has_command(self, robot: int, tick: int) -> bool:
        c = self._cmds[robot]
        return c is not None and c.tick == tick

    def _commands_for(self, tick: int) -> tuple[np.ndarray, list[Telemetry | None]]:
        """(N, 2) commands stamped ``tick`` from live agents (NaN otherwise); under the lock."""
        cmds = np.full((self.episode.n, 2), np.nan)
        for i in self._live:
            c = self._cmds[i]
            if c is not None and c.tick == tick:
                cmds[i] = (c.v_mps, c.omega_radps)
        return cmds, self._latest_telemetry()

    def _run_realtime(self) -> None:
        ep = self.episode
        dt = ep.world.dt_s
        robot = self.cfg.scenario.robot
        max_ticks = StalenessBound.of(
            safety_margin_m=robot.safety_margin_m, v_max_mps=robot.v_max_mps, dt_s=dt
        ).command_ticks
        next_wall = time.monotonic()
        running = True
        while running and not self._stop.is_set():
            tick = ep.tick
            next_wall, late = tick_due(next_wall, time.monotonic(), dt)
            if late:
                ep.counters.count("late_ticks", "", f"tick {tick} started late")
            self._publish_sensors()
            next_wall += dt
            delay = next_wall - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            now = time.monotonic()
            with self._cond:
                cmds, newly_stopped = self._realtime_commands(tick, now, max_ticks)
                telemetry = self._latest_telemetry()
            for i in newly_stopped:
                self._publish_event(
                    "watchdog_stop", robot=i, detail=f"no command for {self.cfg.watchdog_s} s"
                )
            running = ep.advance(cmds, telemetry)

    def _realtime_commands(
        self, tick: int, now: float, max_ticks: int
    ) -> tuple[np.ndarray, list[int]]:
        """(N, 2) commands to apply at ``tick`` (NaN: brake) and the robots the watchdog stops
        now; counts what it refuses. Under the lock."""
        ep = self.episode
        cmds = np.full((ep.n, 2), np.nan)
        newly_stopped: list[int] = []
        for i in range(ep.n):
            c = self._cmds[i]
            age_s = now - self._cmd_wall[i]
            if c is not None and age_s <= self.cfg.watchdog_s:
                self._stopped.discard(i)
                if age_s > self.cfg.hold_max_s:  # the agent is silent: at rest until it answers
                    ep.counters.count("hold_stops", f"robot {i}", f"{age_s:.3f} s old")
                elif not command_is_fresh(cmd_tick=c.tick, tick=tick, max_ticks=max_ticks):
                    # it answers, but from too old a state
                    why = f"stamped tick {c.tick} at tick {tick} (bound {max_ticks})"
                    ep.counters.count("stale_commands", f"robot {i}", why)
                else:
                    cmds[i] = (c.v_mps, c.omega_radps)
                    if c.tick != tick:  # applied, but answered for an earlier tick
                        self._late += 1
            elif c is not None and i not in self._stopped:
                self._stopped.add(i)
                ep.counters.count("watchdog_stops", f"robot {i}", f"{age_s:.3f} s old")
                newly_stopped.append(i)
        return cmds, newly_stopped

    def _finish(self) -> None:
        lat = np.asarray(self._latency_us)
        extra: dict[str, Any] = {"late_commands": self._late}
        if lat.size:
            extra["e2e_latency_us"] = {
                "p50": float(np.percentile(lat, 50)),
                "p99": float(np.percentile(lat, 99)),
                "samples": int(lat.size),
            }
        self.episode.close(extra=extra)
        # The run summary beside the record, so a world started on its own (compose, a
        # second terminal) leaves the same summary.json as `swarm run` (which rewrites it).
        out = self.episode.out_dir
        write_summary(summarize(read_record(out)), out / "summary.json")
        log.info("run folder %s: record and summary.json written", out.resolve())


def tick_due(scheduled_s: float, now_s: float, dt_s: float) -> tuple[float, bool]:
    """When the realtime tick scheduled at ``scheduled_s`` starts, and whether it is late (more
    than one period behind): a late world slips its schedule to now rather than catching up in
    a burst of back-to-back ticks, whose commands no agent could have answered."""
    if now_s - scheduled_s > dt_s:
        return now_s, True
    return scheduled_s, False


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarm world", description=__doc__.splitlines()[0])
    add_world_arguments(p)
    return p


def add_world_arguments(p: argparse.ArgumentParser) -> None:
    add_log_arguments(p)
    add_scenario_argument(p)
    add_scenario_overrides(p)
    p.add_argument("--out", type=Path, default=None, help="run folder for the record")
    p.add_argument("--realtime", action="store_true", help="wall-clock ticks (default: lockstep)")
    p.add_argument(
        "--wait-for",
        type=non_negative_int,
        default=None,
        help="agents to wait for before tick 0 (default: all robots in lockstep, 0 in realtime)",
    )
    add_session_arguments(p, listen=True)
    p.add_argument(
        "--watchdog-s",
        type=positive_float,
        default=WorldNodeConfig.watchdog_s,
        help="realtime command watchdog",
    )
    p.add_argument(
        "--hold-max-s",
        type=positive_float,
        default=WorldNodeConfig.hold_max_s,
        help="realtime: longest a command is applied before the robot is held at rest",
    )
    p.add_argument(
        "--lockstep-timeout-s",
        type=positive_float,
        default=WorldNodeConfig.lockstep_timeout_s,
        help="longest wait for a tick's commands in lockstep",
    )
    p.add_argument(
        "--start-timeout-s",
        type=positive_float,
        default=WorldNodeConfig.start_timeout_s,
        help="give up (exit 1) when the --wait-for agents have not joined this long",
    )
    p.add_argument("--no-truth", action="store_true", help="do not publish world/truth")


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_from_args(args)


def run_from_args(args: argparse.Namespace) -> int:
    setup_logging("world", args.log_level)
    realtime_gil()
    try:
        scenario = scenario_from_args(args)
        session = secure_listener(
            session_from_args(args),  # a router with --listen, else a client
            lambda: run_grants(Keys(args.namespace), len(scenario.robots), mode=scenario.mode),
            acl_dir=args.acl_dir,
            insecure_open=args.insecure_open,
            log=log,
        )
    except (ScenarioError, FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return Exit.BAD_INPUT
    wait_for = (
        args.wait_for
        if args.wait_for is not None
        else (0 if args.realtime else len(scenario.robots))
    )
    if wait_for > len(scenario.robots):  # would wait for agents that cannot join
        print(
            f"error: --wait-for {wait_for}: the scenario has {len(scenario.robots)} robot(s)",
            file=sys.stderr,
        )
        return Exit.BAD_INPUT
    try:
        out = (
            output_folder(args.out, what="the run folder")
            if args.out
            else new_run_folder(f"{scenario.name}-world")
        )
    except InputFileError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return Exit.BAD_INPUT
    config = WorldNodeConfig(
        scenario=scenario,
        out_dir=out,
        session=session,
        keys=Keys(args.namespace),
        realtime=args.realtime,
        wait_for=wait_for,
        watchdog_s=args.watchdog_s,
        hold_max_s=args.hold_max_s,
        lockstep_timeout_s=args.lockstep_timeout_s,
        start_timeout_s=args.start_timeout_s,
        publish_truth=not args.no_truth,
    )
    try:
        return WorldNode(config).run(stop_on_signals())
    except SessionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return Exit.NO_ROUTER

"""The hardware adapter (``swarm hw --id K``, ``python -m hw_adapter``): one real TurtleBot.

ROS 2 ``/scan`` (sensor_msgs/LaserScan) and ``/odom`` (nav_msgs/Odometry) become the swarm's
``robot/K/scan`` and ``robot/K/odom``; the swarm's ``robot/K/cmd_vel`` becomes ROS 2
``/cmd_vel`` (geometry_msgs/TwistStamped on Jazzy, or Twist with ``--cmd-type twist``). All
mapping is in :mod:`hw_adapter.mapping`; this module only decodes → maps → publishes.

Two backends, one mapping (:mod:`hw_adapter.transports`): ``rmw_zenoh`` (default; a second
Zenoh session to the robot's ``rmw_zenohd``, ``--ros-connect``; the robot must run
``RMW_IMPLEMENTATION=rmw_zenoh_cpp``; no ROS 2 installation here) and ``rclpy`` (any RMW).

Safety lives at the actuator: every command is clamped to the limits, and when no ``cmd_vel``
has arrived for ``--watchdog-s`` (0.5 s) the adapter publishes a zero command itself (once per
silence, counted and logged) — whatever happened to the agent or the network. It sends the stop
``STOP_LEAD_S`` early so that, with thread wake-up and transport latency, the robot never keeps
a command for longer than ``--watchdog-s``. It also sends a zero command when it exits.

Standing in for the world: an agent gets its robot and scenario from ``world/join`` and only
commands while a ``alive/world/*`` token is present. On a real robot there is no world, so with
a scenario (``swarm hw SCENARIO --id K``; and ``--robot-index``, default K) the adapter takes
the world's place for its own robot: with the world's claim server (:mod:`swarm.join`), it
answers ``world/join`` requests for robot K (and ``--id auto`` ones while K is free) with an
Assignment (clock ``realtime``; the robot's plan is the scenario's robot ``--robot-index``; the
trajectory starts ``--start-delay-s`` after the join) and declares ``alive/world/0``. Without a
scenario it declares neither, and a world (or another adapter) must serve the join. Its own
token ``alive/hw/K`` is always declared. The odometry is mapped relative to where the robot
started and placed at the scenario's start pose of that robot, so the agent's world frame is the
scenario's.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import zenoh

from hw_adapter import mapping
from hw_adapter.mapping import (
    LASER_SCAN,
    ODOMETRY,
    MappingConfig,
    MappingError,
    MappingState,
)
from hw_adapter.rmw_zenoh import (
    Attachment,
    normalize_namespace,
    validate_node_name,
)
from hw_adapter.transports import (
    BACKENDS,
    RosSide,
    RosTransport,
    open_transport,
)
from swarm.counters import Counters
from swarm.geometry import BURGER_SCAN_X_M
from swarm.join import ClaimTable, JoinServer, SpoofLog, presented_token
from swarm.keys import Keys
from swarm.messages import CMD_WATCHDOG_S, Assignment, Cmd, DecodeError, JoinRequest, Odom, Scan
from swarm.modes import mode_spec
from swarm.plausible import Bounds, cmd_reason
from swarm.scenario import Scenario, scenario_to_dict
from swarm.session import (
    SessionConfig,
    open_session,
    publisher_options,
)

log = logging.getLogger("hw_adapter")
STOP_LEAD_S = 0.05  # the watchdog stop leaves this early (wake-up + transport latency)
ZERO_CMD = Cmd(t_s=0.0, tick=0, v_mps=0.0, omega_radps=0.0)
BURGER_SCAN_FRAME = "base_scan"  # the laser frame the default mount is a Burger's for
SILENCE_WARN_S = 2.5  # a robot publishes odometry at ≥ 10 Hz: this long without any is wrong
# A header stamp this far from the adapter's own ROS clock: the robot's clock is not the
# adapter's, and so perhaps not the other robots' (agents compare neighbours by t_s).
CLOCK_SKEW_WARN_S = 0.5


@dataclass(frozen=True)
class HwNodeConfig:
    robot_id: int  # K: the swarm's robot/K/... keys
    swarm_session: SessionConfig
    ros_session: SessionConfig  # rmw_zenoh backend: the session to the robot's rmw_zenohd
    keys: Keys = field(default_factory=Keys)
    backend: str = "rmw_zenoh"
    ros_namespace: str = "/"  # topics /NS/scan, /NS/odom, /NS/cmd_vel
    domain_id: int = 0  # ROS_DOMAIN_ID
    node_name: str = ""  # the ROS node's name; "" → safeswarm_hw_K (unique per robot)
    mapping: MappingConfig = field(default_factory=MappingConfig)
    watchdog_s: float = CMD_WATCHDOG_S  # stale cmd_vel → zero command
    scenario: Scenario | None = None  # serve world/join for robot K with this scenario
    robot_index: int = 0  # which of the scenario's robots this one is
    start_delay_s: float = 1.0  # the trajectory starts this long after the join
    # or at this t_s on the robot's clock (a rehearsal whose robots all start at once)
    start_at_s: float | None = None
    use_sim_time: bool = False  # rclpy: the node's clock follows /clock (a simulated robot)
    silence_warn_s: float = SILENCE_WARN_S  # no odometry (scan) this long → a warning naming why

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ValueError(f"backend {self.backend!r} is not one of {BACKENDS}")
        if self.robot_id < 0:
            raise ValueError(f"robot id: must be ≥ 0, got {self.robot_id}")
        object.__setattr__(self, "ros_namespace", normalize_namespace(self.ros_namespace))
        if not self.node_name:
            object.__setattr__(self, "node_name", f"safeswarm_hw_{self.robot_id}")
        validate_node_name(self.node_name)
        if self.domain_id < 0:
            raise ValueError(f"domain id: must be ≥ 0, got {self.domain_id}")
        if not (math.isfinite(self.watchdog_s) and self.watchdog_s > 2 * STOP_LEAD_S):
            raise ValueError(f"watchdog_s: must be > {2 * STOP_LEAD_S} s, got {self.watchdog_s}")
        if self.scenario is not None:
            n = len(self.scenario.robots)
            if not 0 <= self.robot_index < n:
                raise ValueError(f"robot index {self.robot_index} not in 0..{n - 1}")
            if self.robot_id >= n:
                raise ValueError(
                    f"robot id {self.robot_id}: the scenario has {n} robot(s), and the agent "
                    f"drives the scenario's robot with its own id; use an id < {n}"
                )


class HwNode:
    def __init__(self, config: HwNodeConfig) -> None:
        self.cfg = config
        self.keys = config.keys
        self.counters = Counters(log)  # what it dropped or stopped for (swarm.counters)
        self.traffic = {"scans": 0, "odoms": 0, "cmds": 0, "joins": 0}  # what it passed on
        # A robot's clock and counters: stamps are open-ended (swarm.plausible).
        limits = config.mapping.limits
        self._bounds = (
            Bounds.from_scenario(config.scenario, run_clock=False)
            if config.scenario is not None
            else Bounds.for_commands(
                v_max_mps=limits.v_max_mps, omega_max_radps=limits.omega_max_radps
            )
        )
        self._cond = threading.Condition()
        self._state = MappingState()
        self._last_t_s: float | None = None  # t_s of the latest Odom
        self._transport: RosTransport | None = None
        self._cmd_active = False  # a command is applied and not yet stopped
        self._last_cmd_mono = -math.inf
        self._claims = ClaimTable([config.robot_id], serves_all=False)
        self._join = JoinServer(
            self._claims,
            lock=self._cond,
            assignment=self._assignment,
            on_bad=lambda why: self._count_bad(self.keys.join, why),
        )
        self._pub_scan: Any = None
        self._pub_odom: Any = None
        self._spoofs = SpoofLog(log)  # the first refused command of each source
        self._frames: dict[str, str] = {}  # the frame_ids of the robot's first odom and scan

    # --- ROS → swarm (backend threads) --------------------------------------------------------
    def on_ros_scan(self, msg: Any, *, receive_ns: int) -> None:
        with self._cond:
            try:
                scan, self._state = mapping.scan_from_ros(
                    msg, self._state, self.cfg.mapping, receive_ns=receive_ns
                )
            except MappingError as exc:
                self.counters.count("mapping_errors", "/scan", str(exc))
                return
            self.traffic["scans"] += 1
            first = self.traffic["scans"] == 1
            if first:
                self._frames["scan"] = str(msg.header.frame_id)
                self._cond.notify_all()
        if first:
            self._check_scan_frame(self._frames["scan"])
        self._publish(self._pub_scan, scan)

    def _check_scan_frame(self, frame_id: str) -> None:
        mount = (self.cfg.mapping.scan_x_m, self.cfg.mapping.scan_y_m)
        if frame_id != BURGER_SCAN_FRAME and mount == (BURGER_SCAN_X_M, 0.0):
            log.warning(
                "the scan's frame is %r, not a Burger's %r, but the laser mount is a Burger's "
                "(%.3f m, 0): give this robot's base_link → %s with --scan-x-m/--scan-y-m",
                frame_id,
                BURGER_SCAN_FRAME,
                BURGER_SCAN_X_M,
                frame_id,
            )

    def on_ros_odom(self, msg: Any, *, receive_ns: int) -> None:
        with self._cond:
            try:
                odom, self._state = mapping.odom_from_ros(
                    msg, self._state, self.cfg.mapping, receive_ns=receive_ns
                )
            except MappingError as exc:
                self.counters.count("mapping_errors", "/odom", str(exc))
                return
            self.traffic["odoms"] += 1
            self._last_t_s = odom.t_s
            first = self.traffic["odoms"] == 1
            if first:
                self._frames["odom"] = str(msg.header.frame_id)
                self._frames["odom_child"] = str(msg.child_frame_id)
                self._cond.notify_all()
        if first:
            self._check_clock(odom.t_s, receive_ns)
        self._publish(self._pub_odom, odom)

    def _check_clock(self, t_s: float, receive_ns: int) -> None:
        skew_s = t_s - receive_ns / 1e9
        # receive 0: a sim-time clock that has not had its first /clock yet (no time to compare)
        if (
            self.cfg.mapping.time_source == "header"
            and receive_ns > 0
            and abs(skew_s) > CLOCK_SKEW_WARN_S
        ):
            log.warning(
                "odometry stamps are %+.3f s from this adapter's ROS clock: the robot's clock is "
                "not synchronised with this machine's (agents compare neighbours by t_s; "
                "synchronise the clocks, e.g. chrony, or use --time-source receive)",
                skew_s,
            )

    def on_scan_cdr(self, cdr: bytes, attachment: Attachment | None) -> None:
        receive_ns = time.time_ns()
        try:
            msg = mapping.decode_cdr(cdr, LASER_SCAN)
        except MappingError as exc:
            self._count_bad("/scan", str(exc))
            return
        self.on_ros_scan(msg, receive_ns=receive_ns)

    def on_odom_cdr(self, cdr: bytes, attachment: Attachment | None) -> None:
        receive_ns = time.time_ns()
        try:
            msg = mapping.decode_cdr(cdr, ODOMETRY)
        except MappingError as exc:
            self._count_bad("/odom", str(exc))
            return
        self.on_ros_odom(msg, receive_ns=receive_ns)

    def _publish(self, pub: Any, msg: Scan | Odom) -> None:
        if pub is not None:
            pub.put(msg.encode())

    def _count_bad(self, key: str, why: str) -> None:
        self.counters.count("decode_errors", key, why)

    # --- swarm → ROS (Zenoh threads) ----------------------------------------------------------
    def _on_cmd(self, sample: zenoh.Sample) -> None:
        try:
            cmd = Cmd.decode(sample.payload.to_bytes())
        except DecodeError as exc:
            self._count_bad(str(sample.key_expr), str(exc))
            return
        why = cmd_reason(self._bounds, cmd, now_t_s=self._last_t_s)
        if why is not None:
            self.counters.count("implausible", str(sample.key_expr), why)
            return
        presented = presented_token(sample)
        rid = self.cfg.robot_id
        with self._cond:
            # Serving the join, the adapter knows its robot's claim token and obeys only it;
            # without a scenario the join and its token are another server's (decisions.md).
            if self.cfg.scenario is not None and not self._claims.accepts(rid, presented):
                self.counters.count("spoofed_commands", log=False)  # logged per source below
                spoofed = self.counters["spoofed_commands"]
            else:
                spoofed = 0
                self._send_locked(cmd)
                self.traffic["cmds"] += 1
                self._last_cmd_mono = time.monotonic()
                self._cmd_active = True
                self._cond.notify_all()
        if spoofed:
            self._spoofs.refused(str(sample.key_expr), rid, presented, spoofed)
        elif mapping.clamp_cmd(cmd, self.cfg.mapping.limits) != (cmd.v_mps, cmd.omega_radps):
            why = f"v {cmd.v_mps:g} m/s, ω {cmd.omega_radps:g} rad/s: clamped to the limits"
            self.counters.count("commanded_excess", str(sample.key_expr), why)

    def _send_locked(self, cmd: Cmd) -> None:
        """Send a command to the robot; under ``_cond`` so that commands and stops stay
        ordered."""
        if self._transport is not None:
            self._transport.send_cmd(cmd)

    def _watchdog(self, stop: threading.Event) -> None:
        """Until ``stop``: a command older than the watchdog is replaced by a zero command."""
        stop_after_s = self.cfg.watchdog_s - STOP_LEAD_S
        while not stop.is_set():
            with self._cond:
                if not self._cmd_active:
                    self._cond.wait(0.1)
                    continue
                age_s = time.monotonic() - self._last_cmd_mono
                if age_s < stop_after_s:
                    self._cond.wait(min(stop_after_s - age_s, 0.1))
                    continue
                self._send_locked(ZERO_CMD)
                self._cmd_active = False
                self.counters.count("watchdog_stops", f"robot {self.cfg.robot_id}")
            log.warning(
                "%s",
                json.dumps(
                    {
                        "event": "watchdog_stop",
                        "robot": self.cfg.robot_id,
                        "cmd_age_s": round(age_s, 4),
                    }
                ),
            )

    # --- standing in for the world ------------------------------------------------------------
    def _on_agent_token(self, sample: zenoh.Sample) -> None:
        """The agent's liveliness token: gone (its process died or lost its link) stops the
        robot at once instead of after the watchdog."""
        up = sample.kind == zenoh.SampleKind.PUT
        stopped = False
        with self._cond:
            if up:
                self._claims.agent_up(self.cfg.robot_id)
            else:
                self._claims.agent_gone(self.cfg.robot_id)
                if self._cmd_active:
                    self._send_locked(ZERO_CMD)
                    self._cmd_active = False
                    stopped = True
        log.info("agent of robot %d %s", self.cfg.robot_id, "up" if up else "gone")
        if stopped:
            self.counters.count("liveliness_stops", f"robot {self.cfg.robot_id}")
            log.warning("%s", json.dumps({"event": "liveliness_stop", "robot": self.cfg.robot_id}))

    def _assignment(self, rid: int | None, error: str, req: JoinRequest | None) -> Assignment:
        """The reply to a join: the scenario with our robot's plan as entry K; a grant starts
        the trajectory ``start_delay_s`` after the robot's latest odometry."""
        t0_s = 0.0
        if rid is not None and req is not None:
            with self._cond:
                self.traffic["joins"] += 1
                t0_s = (
                    self.cfg.start_at_s
                    if self.cfg.start_at_s is not None
                    else (self._last_t_s or 0.0) + self.cfg.start_delay_s
                )
            log.info("join: %s drives robot %d (trajectory from t = %.2f s)", req.name, rid, t0_s)
        scenario = self.cfg.scenario
        assert scenario is not None
        table = scenario_to_dict(scenario)
        robots = list(table["robots"])  # the agent drives entry K: make it our robot's plan
        k, i = self.cfg.robot_id, self.cfg.robot_index
        robots[k], robots[i] = robots[i], robots[k]
        table["robots"] = robots
        return Assignment(
            ok=rid is not None,
            id=self.cfg.robot_id,
            error=error,
            scenario=table,
            clock="realtime",
            t0_s=t0_s,
        )

    # --- main loop ----------------------------------------------------------------------------
    def _ros_side(self) -> RosSide:
        cfg = self.cfg
        return RosSide(
            session=cfg.ros_session,
            node_name=cfg.node_name,
            namespace=cfg.ros_namespace,
            domain_id=cfg.domain_id,
            mapping=cfg.mapping,
            use_sim_time=cfg.use_sim_time,
        )

    def _needs_scan(self) -> bool:
        scenario = self.cfg.scenario
        return scenario is not None and mode_spec(scenario.mode).reads_scan

    def _wait_for_robot(self, transport: RosTransport, stop: threading.Event) -> bool:
        """Until the first odometry (and scan, in a mode that reads it) has been mapped; every
        ``silence_warn_s`` a warning names what is missing and what the ROS graph shows.
        False if ``stop`` came first."""
        streams = ("odom", "scan") if self._needs_scan() else ("odom",)
        counts = {"odom": "odoms", "scan": "scans"}
        warn_at = time.monotonic() + self.cfg.silence_warn_s
        while not stop.is_set():
            with self._cond:
                missing = [s for s in streams if self.traffic[counts[s]] == 0]
                if not missing:
                    return True
                self._cond.wait(min(0.1, max(0.0, warn_at - time.monotonic())))
            if time.monotonic() >= warn_at:
                for stream in missing:
                    log.warning("no %s yet: %s", stream, transport.diagnose(stream))
                warn_at = time.monotonic() + 2 * self.cfg.silence_warn_s
        return False

    def run(self, stop: threading.Event | None = None) -> int:
        stop = stop or threading.Event()
        cfg, k = self.cfg, self.keys
        rid = cfg.robot_id
        with open_session(cfg.swarm_session) as session:
            opts = publisher_options(lockstep=False)  # a real robot: latest wins
            self._pub_scan = session.declare_publisher(k.scan(rid), **opts)
            self._pub_odom = session.declare_publisher(k.odom(rid), **opts)
            with open_transport(self, backend=cfg.backend, ros=self._ros_side()) as transport:
                with self._cond:
                    self._transport = transport
                session.declare_subscriber(k.cmd_vel(rid), self._on_cmd)
                tokens = [session.liveliness().declare_token(k.alive("hw", rid))]
                session.liveliness().declare_subscriber(
                    k.alive("agent", rid), self._on_agent_token, history=True
                )
                # The robot first: a join answered before its odometry flows would start an
                # agent's trajectory clock on nothing.
                if not self._wait_for_robot(transport, stop):
                    stop.set()
                if cfg.scenario is not None and not stop.is_set():
                    session.declare_queryable(k.join, self._join.on_query)
                    tokens.append(session.liveliness().declare_token(k.alive("world", 0)))
                if not stop.is_set():
                    log.info(
                        "%s",
                        json.dumps(
                            {
                                "event": "ready",
                                "robot": rid,
                                "backend": cfg.backend,
                                "swarm": {
                                    "scan": k.scan(rid),
                                    "odom": k.odom(rid),
                                    "cmd_vel": k.cmd_vel(rid),
                                    "serves_join": cfg.scenario is not None,
                                },
                                "ros": transport.describe(),
                                "frames": dict(self._frames),
                            }
                        ),
                    )
                try:
                    self._watchdog(stop)
                finally:
                    with self._cond:
                        if self._cmd_active:
                            self._send_locked(ZERO_CMD)  # leaving: stop the robot
                        self._transport = None
                    for token in tokens:
                        token.undeclare()
                    stopped = {"event": "stopped", **self.traffic, **self.counters.snapshot()}
                    log.info("%s", json.dumps(stopped))
        return 0


# --- command line ------------------------------------------------------------------------------

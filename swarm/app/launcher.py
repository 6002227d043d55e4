"""``swarm run --transport zenoh``: the router, the world and N agents as real OS processes.

Every child is its own process (``python -m ...``) in its own session group, logging to
``RUN_DIR/logs/``. Children are spawned before this process opens its own Zenoh session (it
must never fork after opening one); it then watches ``world/truth`` for the progress bar. On
Ctrl-C or SIGTERM every child gets SIGTERM, then SIGKILL after ``GRACE_S``; the world closes its
record on SIGTERM, so the summary of what ran is still written.
"""

from __future__ import annotations

import math
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import IO

import numpy as np

from swarm.acl import DASHBOARD as DASHBOARD_USER
from swarm.acl import WORLD as WORLD_USER
from swarm.acl import agent_user, read_credentials, swarm_grants, write_acl
from swarm.geometry import min_pair_distance_m
from swarm.keys import Keys
from swarm.messages import DecodeError, Truth
from swarm.modes import mode_spec
from swarm.proc import INTERRUPTED
from swarm.scenario import Scenario
from swarm.session import (
    DEFAULT_CONNECT_TIMEOUT_MS,
    SessionConfig,
    client_config,
    open_session,
)
from world.episode import Progress

GRACE_S = 2.0
# How long the processes of a swarm whose router the launcher started itself wait for it: a
# 2-core machine starting 32 agents (each importing numpy and CasADi) left the router answering
# after the 10 s default (swarm bench load --agents 32). A router that is really gone costs
# nothing here: the launcher stops the swarm when the world exits. An external router
# (--connect) keeps the default, so that a wrong address fails fast.
LOCAL_CONNECT_TIMEOUT_MS = 60_000
DASHBOARD_LINGER_S = 0.5


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Child:
    name: str
    proc: subprocess.Popen[bytes]
    log: IO[bytes]


class Swarm:
    """Start, watch and stop the processes of one run."""

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = run_dir
        (run_dir / "logs").mkdir(parents=True, exist_ok=True)
        self.children: list[Child] = []

    def spawn(self, name: str, args: list[str]) -> Child:
        log = (self.run_dir / "logs" / f"{name}.log").open("wb")
        proc = subprocess.Popen(
            [sys.executable, *args],
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
        child = Child(name, proc, log)
        self.children.append(child)
        return child

    def stop(self, children: list[Child] | None = None) -> None:
        """SIGTERM, then SIGKILL after the grace period; close the logs."""
        children = self.children if children is None else children
        for c in children:
            if c.proc.poll() is None:
                c.proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + GRACE_S
        for c in children:
            left = max(0.0, deadline - time.monotonic())
            try:
                c.proc.wait(timeout=left)
            except subprocess.TimeoutExpired:
                c.proc.kill()
                c.proc.wait()
            c.log.close()


@dataclass(frozen=True)
class RunOutcome:
    """How a run over Zenoh ended: the world's exit status and every other process of the run
    that had died (with a non-zero status) before the world ended."""

    world_status: int
    died: tuple[str, ...] = ()  # "agent2 (status -9)", in start order

    @property
    def ok(self) -> bool:
        return self.world_status == 0 and not self.died


def run_zenoh(
    scenario: Scenario,
    scenario_file: Path,
    run_dir: Path,
    *,
    connect: str | None = None,
    connect_timeout_ms: int = DEFAULT_CONNECT_TIMEOUT_MS,
    realtime: bool = False,
    keys: Keys | None = None,
    on_progress: Callable[[Progress], None] | None = None,
    dashboard: list[str] | None = None,
    acl: bool = False,
    via_ros2: bool = False,
    via_ros2_stagger_s: float = 0.0,
) -> RunOutcome:
    """Run the swarm over Zenoh; returns how it ended. ``dashboard``: the sink
    arguments of a `swarm dashboard` to start beside it (None: no dashboard). ``acl``: the
    embedded router enforces `swarm acl`'s access control (written to RUN_DIR/acl) and every
    process connects with its own credentials. ``connect_timeout_ms``: how long the processes
    wait for the router of ``connect`` (SessionError naming it after that). ``via_ros2``: the
    world serves its robots as ROS 2 robots and one rclpy hardware adapter per robot bridges
    them to the agents (:func:`_spawn_ros2_chain`; realtime, the ``ros2`` extra), robot i's
    adapter and agent ``i·via_ros2_stagger_s`` after the first (one time base, measured)."""
    keys = keys or Keys()
    if via_ros2 and acl:
        raise ValueError("--via-ros2 runs without --acl (the ROS 2 side has no access control)")
    endpoint = connect or f"tcp/127.0.0.1:{free_tcp_port()}"
    swarm = Swarm(run_dir)
    timeout_ms = LOCAL_CONNECT_TIMEOUT_MS if connect is None else connect_timeout_ms
    common = [
        "--connect",
        endpoint,
        "--namespace",
        keys.ns,
        "--connect-timeout-ms",
        str(timeout_ms),
    ]
    creds = _write_acl(run_dir / "acl", keys, scenario, endpoint) if acl else {}
    try:
        if via_ros2:
            world = _spawn_ros2_chain(
                swarm,
                scenario,
                scenario_file,
                run_dir,
                endpoint=endpoint,
                keys=keys,
                timeout_ms=timeout_ms,
                own_router=connect is None,
                stagger_s=via_ros2_stagger_s,
            )
            keys = sim_keys(keys)  # the world's truth, for the progress
        else:
            world = _spawn_nodes(
                swarm,
                scenario,
                scenario_file,
                run_dir,
                endpoint=endpoint,
                common=common,
                creds=creds,
                own_router=connect is None,
                realtime=realtime,
                dashboard=dashboard,
                acl=acl,
            )
        watcher = client_config([endpoint], timeout_ms=timeout_ms)
        if acl:  # the progress bar reads world/truth, as a dashboard does
            user, password = read_credentials(creds[DASHBOARD_USER])
            watcher = replace(watcher, user=user, password=password)
        _watch(scenario, world, watcher, keys, on_progress)
        world_status = world.proc.wait()
        # Polled before the swarm is stopped: a process that ended on its own with a non-zero
        # status died during the run (a crash, a kill); SIGTERM at the end is not that.
        died = tuple(
            f"{c.name} (status {c.proc.returncode})"
            for c in swarm.children
            if c is not world and c.proc.poll() not in (None, 0)
        )
        return RunOutcome(world_status, died)
    finally:
        _stop_swarm(swarm)


def _spawn_nodes(
    swarm: Swarm,
    scenario: Scenario,
    scenario_file: Path,
    run_dir: Path,
    *,
    endpoint: str,
    common: list[str],
    creds: dict[str, Path],
    own_router: bool,
    realtime: bool,
    dashboard: list[str] | None,
    acl: bool,
) -> Child:
    """Start the router (``own_router``), the dashboard, the world and one agent per robot;
    returns the world's child."""

    def login(user: str) -> list[str]:
        return ["--credentials", str(creds[user])] if acl else []

    if own_router:
        router = ["-m", "swarm", "router", "--listen", endpoint]
        swarm.spawn("router", [*router, *(["--acl", str(run_dir / "acl")] if acl else [])])
    if dashboard is not None:  # before the world, so that it sees tick 0
        dash = swarm.spawn(
            "dashboard",
            [
                *("-m", "dashboards", str(scenario_file)),
                *common,
                *login(DASHBOARD_USER),
                *dashboard,
            ],
        )
        _wait_subscribed(dash, swarm.run_dir / "logs" / "dashboard.log")
    world = swarm.spawn(
        "world",
        [
            "-m",
            "world",
            str(scenario_file),
            "--out",
            str(run_dir),
            *common,
            *login(WORLD_USER),
            *(["--realtime", "--wait-for", str(len(scenario.robots))] if realtime else []),
        ],
    )
    for i in range(len(scenario.robots)):
        swarm.spawn(
            f"agent{i}",
            [
                *("-m", "agent", "--id", str(i), "--name", f"agent{i}"),
                *common,
                *login(agent_user(i)),
            ],
        )
    return world


# The ROS 2 rehearsal (swarm run --via-ros2): every robot's trajectory starts at this sim time,
# which leaves the chain (rclpy start, DDS discovery, the agents' joins) time to come up; a run's
# makespan then counts it too (compare makespan − this with a direct run).
VIA_ROS2_START_S = 8.0


def sim_keys(keys: Keys) -> Keys:
    """The simulated robots' namespace of a ROS 2 rehearsal: the world's own, apart from the
    swarm's, whose robot keys the hardware adapters serve."""
    return Keys(f"{keys.ns}_sim")


def _spawn_ros2_chain(
    swarm: Swarm,
    scenario: Scenario,
    scenario_file: Path,
    run_dir: Path,
    *,
    endpoint: str,
    keys: Keys,
    timeout_ms: int,
    own_router: bool,
    stagger_s: float = 0.0,
) -> Child:
    """world (realtime, on :func:`sim_keys`) → ``world.ros2`` (robot K as ROS 2 ``/tbK``) →
    one ``swarm hw --backend rclpy --id K --ros-namespace tbK`` per robot → the agents, on
    ``keys``; returns the world's child."""
    n = len(scenario.robots)

    def common(ns: str) -> list[str]:
        return ["--connect", endpoint, "--namespace", ns, "--connect-timeout-ms", str(timeout_ms)]

    if own_router:
        swarm.spawn("router", ["-m", "swarm", "router", "--listen", endpoint])
    sim = sim_keys(keys).ns
    world = swarm.spawn(
        "world",
        [
            *("-m", "world", str(scenario_file), "--out", str(run_dir), *common(sim)),
            *("--realtime", "--wait-for", str(n)),
        ],
    )
    swarm.spawn(
        "ros2_bridge",
        ["-m", "world.ros2", str(scenario_file), *common(sim), "--agents-namespace", keys.ns],
    )
    for i in range(n):
        if i and stagger_s:
            time.sleep(stagger_s)  # robot i's adapter starts later: its clock must not
        swarm.spawn(
            f"hw{i}",
            [
                *("-m", "hw_adapter", str(scenario_file), "--backend", "rclpy", "--id", str(i)),
                *("--ros-namespace", f"tb{i}", "--use-sim-time"),
                *("--start-at-s", str(VIA_ROS2_START_S), *common(keys.ns)),
            ],
        )
        swarm.spawn(
            f"agent{i}",
            ["-m", "agent", "--id", str(i), "--name", f"agent{i}", *common(keys.ns)],
        )
    return world


DASHBOARD_READY_S = 60.0  # longest wait for the dashboard's subscriptions before the world


def _wait_subscribed(child: Child, log_path: Path) -> None:
    """Until the dashboard has declared its subscriptions (its log says so), so that it sees
    tick 0: a lockstep world ticks as soon as its agents have joined, and agents may be ready
    before the dashboard (rerun's import is the slowest). The log, not a Zenoh session: this
    process must not open a session before it has started every child (never fork after)."""
    deadline = time.monotonic() + DASHBOARD_READY_S
    while time.monotonic() < deadline and child.proc.poll() is None:
        if b'"event": "subscriptions"' in log_path.read_bytes():
            return
        time.sleep(0.05)
    # It died, or is very slow: the world starts anyway (the run matters more than its view).


def _stop_swarm(swarm: Swarm) -> None:
    """Stop every child, the dashboard last."""
    world_first = [c for c in swarm.children if c.name == "world"]
    swarm.stop(world_first)  # the world first: it writes the end of the record
    swarm.stop([c for c in swarm.children if c.name not in ("world", "dashboard")])
    dash = [c for c in swarm.children if c.name == "dashboard"]
    if dash:
        time.sleep(DASHBOARD_LINGER_S)  # let it take in the last messages
        swarm.stop(dash)


def _raise_if_interrupted() -> None:
    if INTERRUPTED.is_set():  # the signal came, its KeyboardInterrupt did not reach us
        raise KeyboardInterrupt


def _write_acl(out: Path, keys: Keys, scenario: Scenario, endpoint: str) -> dict[str, Path]:
    """The run's ACL: its agents may read and send what its mode does (swarm.modes)."""
    modes = (mode_spec(scenario.mode),)
    grants = swarm_grants(keys, len(scenario.robots), hardware=False, modes=modes)
    return write_acl(out, grants, listen=[endpoint])


def _watch(
    scenario: Scenario,
    world: Child,
    session_config: SessionConfig,
    keys: Keys,
    on_progress: Callable[[Progress], None] | None,
) -> None:
    """Wait for the world to exit, reporting progress from ``world/truth``."""
    if on_progress is None:
        while world.proc.poll() is None:
            _raise_if_interrupted()
            time.sleep(0.2)
        return
    goals = np.array([p.goal_m for p in scenario.robots])
    tol = scenario.goal.tolerance_m
    n_ticks = round(scenario.duration_s * scenario.timing.control_hz)
    latest: dict[str, Progress] = {}
    min_sep = [math.inf]
    lock = threading.Lock()

    def on_truth(sample: object) -> None:
        try:
            t = Truth.decode(sample.payload.to_bytes())  # type: ignore[attr-defined]
        except DecodeError:
            return
        xy = t.pose[:, :2].astype(np.float64)
        if xy.shape != goals.shape:
            return
        with lock:
            min_sep[0] = min(min_sep[0], min_pair_distance_m(xy))
            reached = int((np.linalg.norm(xy - goals, axis=1) <= tol).sum())
            latest["p"] = Progress(t.tick, n_ticks, t.t_s, reached, min_sep[0])

    with open_session(session_config) as session:
        session.declare_subscriber(keys.truth, on_truth)
        while world.proc.poll() is None:
            _raise_if_interrupted()
            time.sleep(0.2)
            with lock:
                p = latest.get("p")
            if p is not None:
                on_progress(p)

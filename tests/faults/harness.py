"""What the fault-injection tests share: short scenarios, a swarm of real processes on real
Zenoh, and measurements on the world's timeline.

Times are measured on the world's record: a tick's ``t_s`` is sim time, which in realtime runs
on the wall clock. A fault happens at a wall time in the test process; it is placed on the
world's timeline through an event the world logged around it (the log line's wall time
against the event's ``t_s`` in the record), so no Zenoh session is opened in the test process
(it forks new processes while the swarm runs).

Tolerances: the watchdog spec is 0.5 s, and the world evaluates it once per tick, so a stop
decision lands up to one control period (20 ms) after the 0.5 s have run out; on top of that the
world's tick may wake late on a loaded machine and the test takes the fault's wall time around
the call that makes it (a few ms for ``ip link``): 15 ms of jitter allowed. An event's wall time
ties to sim time to within the tick in progress (20 ms again).
"""

from __future__ import annotations

import math
import shutil
import socket
import subprocess
import time
import uuid
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swarm.acl import beyond_loopback
from swarm.metrics import summarize
from swarm.record import Record, read_record
from tests.integration.procs import Proc, endpoint, processes

DT_S = 0.02  # control period of every scenario below (50 Hz, the default)
STOP_SPEC_S = 0.5  # issue 7: a robot whose commands stop is stopped within this
QUANTUM_S = DT_S  # the world decides once per tick
JITTER_S = 0.015  # the world's tick waking late under load, and timing the fault (see above)
STOP_TOLERANCE_S = STOP_SPEC_S + QUANTUM_S + JITTER_S
RECONNECT_SPEC_S = 3.0  # issue 7: every client reconnects within this after a router restart

PAIR = """\
# Two robots swap places head-on, 2.5 m apart, mode state: both move within a second of the
# start, pass each other keeping right, and settle in ~15 s.
name = "pair"
mode = "state"
duration_s = {duration_s}
seed = 0

[layout]
kind = "explicit"

[[robots]]
start = {{ x_m = -1.25, y_m = 0.0, theta_rad = 0.0 }}
goal = {{ x_m = 1.25, y_m = 0.0 }}

[[robots]]
start = {{ x_m = 1.25, y_m = 0.0, theta_rad = 3.141592653589793 }}
goal = {{ x_m = -1.25, y_m = 0.0 }}
"""

CIRCLE = """\
# {n} robots on a circle of radius {radius_m} m swap to the opposite point through the centre,
# mode state, exactly symmetric start angles: the crowded case.
name = "circle{n}"
mode = "state"
duration_s = {duration_s}
seed = 0

[layout]
kind = "circle"
n = {n}
radius_m = {radius_m}
center_m = [0.0, 0.0]
angle_offset_rad = 0.0
"""


def write_pair(directory: Path, *, duration_s: float = 30.0) -> Path:
    path = directory / "pair.toml"
    path.write_text(PAIR.format(duration_s=duration_s))
    return path


def write_circle(directory: Path, *, n: int, radius_m: float, duration_s: float) -> Path:
    path = directory / f"circle{n}.toml"
    path.write_text(CIRCLE.format(n=n, radius_m=radius_m, duration_s=duration_s))
    return path


# --- processes ---------------------------------------------------------------------------------
@dataclass
class Swarm:
    """A router, a realtime world and agents, each a process logging to ``log_dir``."""

    log_dir: Path
    procs: list[Proc]
    endpoint: str
    router_listen: tuple[str, ...] = ()
    agents: dict[int, Proc] = field(default_factory=dict)

    def router(self, name: str = "router") -> Proc:
        listen = self.router_listen or (self.endpoint,)
        args = ["-m", "swarm", "router"]
        for ep in listen:
            args += ["--listen", ep]
        if beyond_loopback(listen):
            # The namespaces' veth links (hosts()) are this test's own; the faults are the
            # subject here, access control has its tests (tests/integration/test_acl*.py).
            args.append("--insecure-open")
        return self.add(Proc(name, args, self.log_dir))

    def world(
        self, scenario: Path, *, name: str = "world", wait_for: int, extra: Sequence[str] = ()
    ) -> Proc:
        args = ["-m", "world", str(scenario), "--realtime", "--connect", self.endpoint]
        args += ["--out", str(self.log_dir / name), "--wait-for", str(wait_for), *extra]
        return self.add(Proc(name, args, self.log_dir))

    def agent(
        self,
        rid: int,
        *,
        name: str | None = None,
        connect: str | None = None,
        extra: Sequence[str] = (),
        prefix: Sequence[str] = (),
        env: Mapping[str, str] | None = None,
    ) -> Proc:
        """``swarm agent --id RID`` (the command an operator would re-spawn)."""
        args = ["-m", "swarm", "agent", "--id", str(rid), "--connect", connect or self.endpoint]
        name = name or f"agent{rid}"
        agent = Proc(name, [*args, *extra], self.log_dir, prefix=prefix, env=env)
        self.agents[rid] = self.add(agent)
        return agent

    def add(self, proc: Proc) -> Proc:
        self.procs.append(proc)
        return proc


@contextmanager
def swarm(
    log_dir: Path, *, router_listen: Sequence[str] = (), ep: str | None = None
) -> Iterator[Swarm]:
    """Every process started through the yielded :class:`Swarm` is stopped on exit."""
    with processes(log_dir) as procs:
        yield Swarm(log_dir, procs, ep or endpoint(), tuple(router_listen))


def wait_listening(ep: str, *, timeout_s: float) -> float:
    """The wall time at which a TCP connection to ``ep`` (``tcp/HOST:PORT``) first succeeds:
    when a router is up again, before it logs so. The probe connection is closed at once."""
    host, port = ep.removeprefix("tcp/").rsplit(":", 1)
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with socket.create_connection((host, int(port)), timeout=0.1):
                return now()
        except OSError:
            assert time.monotonic() < deadline, f"nothing listens on {ep} after {timeout_s} s"
            time.sleep(0.005)


def finish_when_reached(world: Proc, run_dir: Path, *, timeout_s: float) -> None:
    """Let the world run until every robot is at its goal (read from its record as it is
    written), then end it with SIGTERM, which closes the record with its end item: a run
    ends on its own only after every robot has also been at rest for a second, and robots
    creep at their goals for several seconds."""
    deadline = time.monotonic() + timeout_s
    while world.popen.poll() is None:
        assert time.monotonic() < deadline, f"not every robot reached its goal in {timeout_s} s"
        time.sleep(0.5)
        try:
            record = read_record(run_dir)
        except (FileNotFoundError, ValueError):
            continue
        if record.tick.size and all(
            distance_to_goal(record, i) <= record.scenario["goal"]["tolerance_m"]
            for i in range(record.n_robots)
        ):
            world.stop()
    assert world.popen.returncode in (0, 130), world.log()[-3000:]


# --- the record --------------------------------------------------------------------------------
def complete_record(run_dir: Path) -> Record:
    """The world's record, asserted readable and complete: a header, every tick from 0 without
    a gap, and the end item."""
    record = read_record(run_dir)
    assert not record.partial and record.end is not None, f"{run_dir}: record is partial"
    assert_ticks_contiguous(record)
    return record


def assert_ticks_contiguous(record: Record) -> None:
    assert record.tick.size > 0, "the record holds no tick"
    assert record.tick[0] == 0 and np.all(np.diff(record.tick) == 1), "ticks missing"
    np.testing.assert_allclose(record.t_s, record.tick * DT_S, atol=1e-9)


def assert_safe(record: Record) -> dict[str, Any]:
    """No robot pair ever overlapped, no robot touched an obstacle or wall; the summary."""
    summary = summarize(record)
    assert summary["collisions"] == 0, f"collisions: min separation {summary['min_separation_m']}"
    assert summary["obstacle_contacts"] == 0
    return summary


def still(record: Record, robot: int) -> np.ndarray:
    """(T,) True where the world applied zero speed to the robot over the tick."""
    return np.all(record.applied[:, robot] == 0.0, axis=1)


def first(mask: np.ndarray, start: int = 0) -> int | None:
    hits = np.flatnonzero(mask[start:])
    return None if hits.size == 0 else int(start + hits[0])


# --- the world's timeline ----------------------------------------------------------------------
class Timeline:
    """Ties the world's sim time to the wall clock through the events the world logs: the
    world writes each event to its record (with ``t_s``) and to its log (with the wall time)."""

    def __init__(self, record: Record, world: Proc) -> None:
        self.record = record
        self.world = world

    def events(self, type: str, robot: int | None = None) -> list[dict[str, Any]]:
        return [
            e
            for e in self.record.events
            if e["type"] == type and (robot is None or e.get("robot") == robot)
        ]

    def event_wall(self, type: str, robot: int | None = None, nth: int = 0) -> float:
        suffix = "" if robot is None else f" robot {robot}"
        walls = self.world.log_times(rf"event {type}{suffix}(:|$)")
        assert len(walls) > nth, f"the world logged {len(walls)} {type}{suffix} events"
        return walls[nth]

    def offset(self, type: str, robot: int | None = None, nth: int = 0) -> float:
        """wall − sim at the world's ``nth`` event ``type`` (of ``robot``)."""
        events = self.events(type, robot)
        assert len(events) > nth, f"the record holds {len(events)} {type} events: {events}"
        return self.event_wall(type, robot, nth) - float(events[nth]["t_s"])

    def index_at(self, t_s: float) -> int:
        """The tick in progress at sim time ``t_s``."""
        return int(np.clip(np.searchsorted(self.record.t_s, t_s, side="right") - 1, 0, None))


@dataclass(frozen=True)
class Stop:
    latency_s: float  # fault → the first tick the world applied zero speed, on its timeline
    index: int  # that tick


def stop_after(timeline: Timeline, robot: int, *, fault_wall: float, offset: float) -> Stop:
    """The robot's stop after a fault at ``fault_wall``: the first tick from the one in progress
    at the fault on whose command the world applied zero speed."""
    fault_sim = fault_wall - offset
    start = timeline.index_at(fault_sim)
    moving = ~still(timeline.record, robot)
    assert moving[max(0, start - 5) : start + 1].any(), "the robot was not moving at the fault"
    index = first(still(timeline.record, robot), start)
    assert index is not None, f"robot {robot} never stopped after the fault"
    return Stop(float(timeline.record.t_s[index]) - fault_sim, index)


def assert_stays_still(record: Record, robot: int, start: int, end: int) -> None:
    moved = np.flatnonzero(~still(record, robot)[start:end])
    assert moved.size == 0, f"robot {robot} moved at tick {start + moved[0]} while cut off"


def distance_to_goal(record: Record, robot: int) -> float:
    goal = record.scenario["robots"][robot]["goal"]
    final = record.pose[-1, robot, :2]
    return math.hypot(final[0] - goal["x_m"], final[1] - goal["y_m"])


def report(record_property: Any, name: str, value: float, unit: str = "s") -> None:
    """A measured figure: printed (``pytest -s``) and in the JUnit report (``record_property``)."""
    record_property(name, round(value, 4))
    print(f"[faults] {name} = {value:.3f} {unit}")


# --- network namespaces ----------------------------------------------------------------------
def netns_unusable() -> str | None:
    """Why ``ip netns`` cannot be used here, or None when it can."""
    if shutil.which("ip") is None:
        return "iproute2 is not installed (`apt-get install -y iproute2`)"
    probe = f"sswp{uuid.uuid4().hex[:6]}"
    made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f"`ip netns add` failed (needs root / CAP_SYS_ADMIN): {made.stderr.strip()}"
    try:
        veth = ["ip", "link", "add", f"{probe}h", "type", "veth", "peer", "name", "eth0"]
        made = subprocess.run([*veth, "netns", probe], capture_output=True, text=True)
        if made.returncode != 0:
            return f"cannot make a veth pair (CAP_NET_ADMIN, veth module): {made.stderr.strip()}"
    finally:
        subprocess.run(["ip", "netns", "del", probe], capture_output=True)  # and its veth pair
    return None


def ip(*args: str) -> None:
    done = subprocess.run(["ip", *args], capture_output=True, text=True)
    assert done.returncode == 0, f"ip {' '.join(args)}: {done.stderr.strip()}"


@dataclass
class Host:
    """An agent's host: a network namespace joined to the root one by a veth pair."""

    ns: str
    host_if: str  # the veth end in the root namespace (the one a test cuts)
    host_ip: str  # the router listens here
    ns_ip: str

    @property
    def prefix(self) -> list[str]:
        return ["ip", "netns", "exec", self.ns]


@contextmanager
def hosts(count: int) -> Iterator[list[Host]]:
    """``count`` namespaces, host k on 10.77.k.0/30 (.1 root side, .2 in the namespace); every
    namespace and link is deleted on exit, whatever happened."""
    tag = uuid.uuid4().hex[:5]
    made: list[Host] = []
    try:
        for k in range(count):
            h = Host(f"ssw-{tag}-{k}", f"ssw{tag}h{k}", f"10.77.{k}.1", f"10.77.{k}.2")
            ip("netns", "add", h.ns)
            made.append(h)
            ip("link", "add", h.host_if, "type", "veth", "peer", "name", "eth0", "netns", h.ns)
            ip("addr", "add", f"{h.host_ip}/30", "dev", h.host_if)
            ip("link", "set", h.host_if, "up")
            ip("-n", h.ns, "addr", "add", f"{h.ns_ip}/30", "dev", "eth0")
            ip("-n", h.ns, "link", "set", "eth0", "up")
            ip("-n", h.ns, "link", "set", "lo", "up")
        yield made
    finally:
        for h in made:
            subprocess.run(["ip", "netns", "del", h.ns], capture_output=True)
            subprocess.run(["ip", "link", "del", h.host_if], capture_output=True)  # if left


def now() -> float:
    """The wall clock the nodes' logs use (UNIX time)."""
    return time.time()

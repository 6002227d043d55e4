"""``swarm bench e2e``: world → agent → world latency of realtime swarms over Zenoh, and first
the transport floor: one round trip through the router, no controller.

A swarm's e2e latency (the world publishes a robot's odometry → it receives the matching
cmd_vel) is the transport's round trip plus the agent's own work. This measures the round trip
alone, on the same path and the same way: the bench process stands in for the world and
publishes an ``Odom`` at the control rate, under the same embedded router (its own process); an
echo process — a Zenoh client that receives in a callback and answers from its main thread
through a queue, as an agent does — publishes it back at once. Its p50 is the least e2e latency
any agent could have on this machine; the p50 of a swarm, less it, is what the agents add.

``python -m swarm.app.bench.e2e --connect ENDPOINT`` is the echo process (until SIGTERM).
"""

from __future__ import annotations

import argparse
import queue
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import zenoh.shm

from swarm.app.bench.load import run_realtime
from swarm.app.bench.timing import percentiles_us
from swarm.app.launcher import Swarm, free_tcp_port
from swarm.keys import Keys
from swarm.messages import DecodeError, Odom
from swarm.proc import Exit, sigterm_as_interrupt
from swarm.session import (
    SessionError,
    add_session_arguments,
    client_config,
    open_session,
    peer_config,
    session_from_args,
)

SHM_POOL_BYTES = 1 << 20  # the shared-memory pool of each end (pings of ~100 bytes)
READY_TIMEOUT_S = 15.0  # the router and the echo process starting, on a loaded machine


def echo(session: Any, keys: Keys, stop: threading.Event, *, shm: bool = False) -> None:
    """Answer every ping with its own bytes, from this thread, until ``stop`` is set (with
    ``shm``, from a buffer of Zenoh shared memory)."""
    inbox: queue.Queue[bytes] = queue.Queue()
    pong = session.declare_publisher(keys.bench("pong"))
    put = _shm_put(pong) if shm else pong.put
    session.declare_subscriber(keys.bench("ping"), lambda s: inbox.put(s.payload.to_bytes()))
    while not stop.is_set():
        try:
            put(inbox.get(timeout=0.2))
        except queue.Empty:
            continue


def _shm_put(publisher: Any) -> Callable[[bytes], None]:
    """``publisher.put`` from a buffer of Zenoh shared memory (a receiver on this host maps it
    instead of reading a copy off the socket)."""
    provider = zenoh.shm.ShmProvider.default_backend(SHM_POOL_BYTES)

    def put(payload: bytes) -> None:
        buf = provider.alloc(len(payload), zenoh.shm.BlockOn())
        buf[:] = payload
        publisher.put(buf)

    return put


# The routes the transport floor measures: each a (bench session, echo session flags) pair.
ROUTES = ("routed", "peer", "peer-shm")


def transport_floor(
    *,
    samples: int = 500,
    period_s: float = 0.02,
    run_dir: Path | None = None,
    route: str = "routed",
) -> dict[str, Any]:
    """Round trips bench → router → echo → router → bench at one every ``period_s``, in µs:
    p50, p99 and how many were measured (a lost one is counted in ``lost``, not averaged).
    Runs while the benchmark's machine is otherwise as quiet as for the swarm runs after it.

    ``route``: ``routed`` (today's swarm: two clients of a router, its own process), ``peer``
    (the bench a Zenoh peer listening, the echo a peer connected to it: no router hop) or
    ``peer-shm`` (the same, both ends putting from Zenoh shared memory)."""
    if samples < 1 or period_s <= 0:
        raise ValueError(f"need samples ≥ 1 and period_s > 0 (got {samples}, {period_s})")
    if route not in ROUTES:
        raise ValueError(f"route {route!r} is not one of {', '.join(ROUTES)}")
    keys = Keys()
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    swarm = Swarm(run_dir or Path(tempfile.mkdtemp(prefix="swarm-floor-")))
    sent: dict[int, int] = {}  # tick → perf_counter_ns at the put
    rtt_ns: list[int] = []
    lock = threading.Lock()
    first = threading.Event()

    def on_pong(sample: Any) -> None:
        now = time.perf_counter_ns()
        try:
            tick = Odom.decode(sample.payload.to_bytes()).tick
        except DecodeError:
            return
        with lock:
            t0 = sent.pop(tick, None)
            if t0 is not None and tick > 0:
                rtt_ns.append(now - t0)
        first.set()

    common = ["--connect", endpoint, "--namespace", keys.ns]
    if route != "routed":
        common += ["--peer", *(["--shm"] if route == "peer-shm" else [])]
    bench = client_config([endpoint]) if route == "routed" else peer_config(listen=[endpoint])
    try:  # children first: this process must not fork once its session is open
        if route == "routed":
            swarm.spawn("router", ["-m", "swarm", "router", "--listen", endpoint])
        swarm.spawn("echo", ["-m", "swarm.app.bench.e2e", *common])
        with open_session(bench) as session:
            ping = session.declare_publisher(keys.bench("ping"))
            put = _shm_put(ping) if route == "peer-shm" else ping.put
            session.declare_subscriber(keys.bench("pong"), on_pong)
            deadline = time.monotonic() + READY_TIMEOUT_S
            while not first.is_set():  # warm-up pings (tick 0) until the echo answers
                if time.monotonic() > deadline:
                    raise RuntimeError(f"no echo within {READY_TIMEOUT_S:.0f} s on {endpoint}")
                with lock:
                    sent[0] = time.perf_counter_ns()
                put(_odom(0))
                first.wait(0.1)
            start = time.monotonic()
            for tick in range(1, samples + 1):
                time.sleep(max(0.0, start + tick * period_s - time.monotonic()))
                payload = _odom(tick)
                with lock:
                    sent[tick] = time.perf_counter_ns()
                put(payload)
            time.sleep(min(1.0, 10 * period_s))  # the last answers
    finally:
        swarm.stop()
    with lock:
        measured = list(rtt_ns)
    if not measured:
        raise RuntimeError(f"the echo answered the warm-up but none of {samples} pings")
    return {
        **percentiles_us(measured),
        "samples": len(measured),
        "lost": samples - len(measured),
        "period_s": period_s,
        "route": route,
    }


def bench_e2e(
    *, agents: list[int], seconds: float, mode: str, floor_samples: int, say: Callable[[str], None]
) -> dict[str, Any]:
    """The transport floor (``floor_samples`` round trips on each of :data:`ROUTES`, one after
    the other in this run; 0: skipped), then one realtime run per swarm size in ``agents``."""
    routes = {}
    for route in ROUTES if floor_samples else ():
        routes[route] = transport_floor(samples=floor_samples, route=route)
        p50_us = routes[route]["p50"]
        say(f"transport floor {route} (round trip, no controller): p50 {p50_us:.0f} µs")
    runs = [run_realtime(n=n, seconds=seconds, mode=mode, on_progress=say) for n in agents]
    return {
        "benchmark": "e2e",
        "transport_floor_us": routes.get("routed"),  # the swarm's own route
        "transport_floor_routes_us": routes,
        "rows": runs,
    }


def _odom(tick: int) -> bytes:
    return Odom(
        t_s=tick * 0.02, tick=tick, x_m=1.0, y_m=-0.5, theta_rad=0.3, v_mps=0.1, omega_radps=0.0
    ).encode()


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m swarm.app.bench.e2e",
        description="the echo process of the transport floor (until SIGTERM)",
    )
    add_session_arguments(p)
    p.add_argument("--peer", action="store_true", help="a Zenoh peer of --connect (no router)")
    p.add_argument("--shm", action="store_true", help="answer from Zenoh shared memory")
    args = p.parse_args(argv)
    sigterm_as_interrupt()
    stop = threading.Event()
    config = session_from_args(args)
    if args.peer:
        config = peer_config(connect=config.connect)
    try:
        with open_session(config) as session:
            echo(session, Keys(args.namespace), stop, shm=args.shm)
    except SessionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return Exit.NO_ROUTER
    except KeyboardInterrupt:
        return 0
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

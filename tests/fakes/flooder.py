"""A hostile Zenoh client: floods every robot's keys with well-formed but extreme messages.

``python -m tests.fakes.flooder --connect EP --robots N --rounds R --out counts.json``

It waits for the world's clock, then in each round puts, on every robot K's ``odom``, ``scan``,
``peer`` (in the origin's cell) and ``cmd_vel`` key, one message that decodes (every number
finite, every type right) and is near the run in every field but one, which is extreme: a
position of 1e200, a speed of 1e300, a tick of 2⁶³ − 1, a time of 1e300, a neighbour id that is
not its key's, a range of 3e38... Rounds cycle through the fields, so every field of every
message is tried. The commands carry no claim token. It writes how many messages it put on each
key, the test's expectation of what the nodes count.
"""

from __future__ import annotations

import argparse
import json
import math
import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import zenoh

from swarm.keys import Keys
from swarm.messages import Clock, Cmd, Message, Odom, Peer, Scan
from swarm.session import client_config, open_session

HUGE = 1e200
INT_MAX = 2**63 - 1
F32_MAX = 3.0e38  # the largest float32 is 3.4e38: still finite on the wire


def odom_variants(t_s: float, tick: int) -> list[Odom]:
    base = Odom(t_s=t_s, tick=tick, x_m=0.0, y_m=0.0, theta_rad=0.0, v_mps=0.0, omega_radps=0.0)
    return [
        replace(base, x_m=HUGE),
        replace(base, y_m=-1e308),
        replace(base, theta_rad=1e300),
        replace(base, v_mps=1e300),
        replace(base, omega_radps=-HUGE),
        replace(base, t_s=1e300),
        replace(base, tick=INT_MAX),
    ]


def peer_variants(rid: int, n: int, t_s: float, tick: int) -> list[Peer]:
    base = Peer(
        t_s=t_s,
        tick=tick,
        id=rid,
        x_m=0.0,
        y_m=0.0,
        vx_mps=0.0,
        vy_mps=0.0,
        ax_mps2=0.0,
        ay_mps2=0.0,
        radius_m=0.15,
    )
    return [
        replace(base, x_m=HUGE),
        replace(base, y_m=-1e308),
        replace(base, vx_mps=1e300),
        replace(base, vy_mps=-HUGE),
        replace(base, ax_mps2=HUGE),
        replace(base, ay_mps2=-1e308),
        replace(base, t_s=1e300),
        replace(base, tick=INT_MAX),
        replace(base, id=(rid + 1) % n if n > 1 else 10**9),  # not the robot of its key
        replace(base, id=10**9),  # no such robot
    ]


def scan_variants(t_s: float, tick: int, beams: int = 360) -> list[Scan]:
    base = Scan(
        t_s=t_s,
        tick=tick,
        angle_min_rad=0.0,
        angle_increment_rad=2 * math.pi / beams,
        range_min_m=0.12,
        range_max_m=3.5,
        ranges_m=np.full(beams, 2.0, dtype=np.float32),
    )
    return [
        replace(base, ranges_m=np.full(beams, F32_MAX, dtype=np.float32)),
        replace(base, range_max_m=1e300),
        replace(base, angle_min_rad=1e300),
        replace(base, angle_increment_rad=1e-300),
        replace(base, t_s=1e300),
        replace(base, tick=INT_MAX),
    ]


def cmd_variants(t_s: float, tick: int) -> list[Cmd]:
    base = Cmd(t_s=t_s, tick=tick, v_mps=-0.2, omega_radps=2.0)  # plausible, but no token
    return [
        base,
        replace(base, v_mps=99.0),
        replace(base, omega_radps=-99.0),
        replace(base, t_s=1e300),
        replace(base, tick=INT_MAX),
    ]


Variants = Callable[[int, float, int], list[Message]]


def flood_messages(n: int) -> dict[str, Variants]:
    """Per key kind, the variants for robot ``rid`` at the run's (t_s, tick)."""
    return {
        "odom": lambda rid, t, k: list(odom_variants(t, k)),
        "scan": lambda rid, t, k: list(scan_variants(t, k)),
        "peer": lambda rid, t, k: list(peer_variants(rid, n, t, k)),
        "cmd_vel": lambda rid, t, k: list(cmd_variants(t, k)),
    }


def flood(
    session: zenoh.Session,
    keys: Keys,
    n: int,
    *,
    rounds: int,
    period_s: float,
    clock: Callable[[], Clock],
) -> Counter[str]:
    """Put ``rounds`` rounds, each near the world's latest ``clock()``; return how many
    messages went to each key."""
    sent: Counter[str] = Counter()
    kinds = flood_messages(n)
    opts = {"congestion_control": zenoh.CongestionControl.BLOCK}
    for r in range(rounds):
        now = clock()
        for rid in range(n):
            for kind, variants in kinds.items():
                options = variants(rid, now.t_s, now.tick)
                msg = options[r % len(options)]
                # A Peer goes on its cell's key (swarm.interest): the origin's, (0, 0), which
                # every agent of a swarm about the origin hears.
                key = keys.peer(rid, (0, 0)) if kind == "peer" else keys.robot(rid, kind)
                session.put(key, msg.encode(), **opts)  # type: ignore[arg-type]
                sent[key] += 1
        time.sleep(period_s)
    return sent


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="flooder", description=__doc__.splitlines()[0])
    p.add_argument("--connect", required=True)
    p.add_argument("--robots", type=int, required=True)
    p.add_argument("--rounds", type=int, default=35)
    p.add_argument("--period-s", type=float, default=0.1)
    p.add_argument("--namespace", default="swarm")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    keys = Keys(args.namespace)
    latest: list[Clock] = []
    ticking = threading.Event()

    def on_clock(sample: zenoh.Sample) -> None:
        clock = Clock.decode(sample.payload.to_bytes())
        latest[:] = [clock]
        if clock.tick >= 5:
            ticking.set()

    with open_session(client_config([args.connect])) as session:
        session.declare_subscriber(keys.clock, on_clock)
        if not ticking.wait(120.0):
            raise SystemExit("flooder: the world never ticked")
        sent = flood(
            session,
            keys,
            args.robots,
            rounds=args.rounds,
            period_s=args.period_s,
            clock=lambda: latest[0],
        )
    args.out.write_text(json.dumps(dict(sent)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

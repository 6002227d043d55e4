"""A stranger that drives a robot it did not claim: the attacker of the claim-token tests.

``python -m tests.fakes.spoofer --connect EP --robot K --hz 200 --seconds 3 --out sent.json``
publishes Cmd(v_mps, omega_radps) on ``robot/K/cmd_vel`` faster than the control rate, stamped
with the tick of the robot's latest odometry (what the world waits for in lockstep), from two
sources in turn: no attachment (any Zenoh client) and a wrong claim token. It starts once the
world's token is up and its cmd_vel subscriber matches, stops after ``--seconds`` or when the
world's token goes, and writes how many it sent of each source to ``--out``.

With ``--claim-s S`` it first joins robot K itself, declares the agent's liveliness token and
drives S seconds with its claim token (a legitimate agent, which the world obeys), then leaves
(undeclares the token) and spoofs, presenting that old token as a third source.
"""

from __future__ import annotations

import argparse
import json
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import zenoh

from swarm.join import token_attachment
from swarm.keys import Keys
from swarm.messages import Assignment, Cmd, Event, JoinRequest, Odom
from swarm.session import client_config, open_session, publisher_options

WRONG = b"0123456789abcdef" * 2  # a well-formed token that the world never issued


class _World:
    """The world's token and robot K's latest odometry tick, from Zenoh callbacks."""

    def __init__(self) -> None:
        self.up = threading.Event()
        self.gone = threading.Event()
        self.tick = 0
        self.left: set[int | None] = set()  # robots whose agent_left event the world published

    def on_token(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self.up.set()
        else:
            self.gone.set()

    def on_odom(self, sample: zenoh.Sample) -> None:
        self.tick = Odom.decode(sample.payload.to_bytes()).tick

    def on_event(self, sample: zenoh.Sample) -> None:
        ev = Event.decode(sample.payload.to_bytes())
        if ev.type == "agent_left":
            self.left.add(ev.robot)


def _put_for(
    pub: zenoh.Publisher,
    world: _World,
    *,
    seconds: float,
    hz: float,
    v: float,
    omega: float,
    sources: Sequence[tuple[str, bytes | None]],
) -> dict[str, int]:
    """Put at ``hz`` for ``seconds`` (or until the world goes), cycling through ``sources``:
    how many of each were sent, and ``elapsed_ms``."""
    sent = {name: 0 for name, _ in sources}
    sent["elapsed_ms"] = 0
    start = time.monotonic()
    i = 0
    while time.monotonic() - start < seconds and not world.gone.is_set():
        name, attachment = sources[i % len(sources)]
        tick = world.tick
        cmd = Cmd(t_s=tick * 0.02, tick=tick, v_mps=v, omega_radps=omega).encode()
        pub.put(cmd, attachment=attachment)
        sent[name] += 1
        i += 1
        time.sleep(max(0.0, start + i / hz - time.monotonic()))
    sent["elapsed_ms"] = round((time.monotonic() - start) * 1e3)
    return sent


def _join(session: zenoh.Session, keys: Keys, robot: int) -> Assignment:
    req = JoinRequest(want_id=robot, name="spoofer").encode()
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        for reply in session.get(keys.join, payload=req, timeout=2.0):
            if reply.ok is not None:
                a = Assignment.decode(reply.ok.payload.to_bytes())
                if not a.ok:
                    raise RuntimeError(f"join refused: {a.error}")
                return a
        time.sleep(0.2)
    raise RuntimeError("no world answered the join")


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="spoofer", description=__doc__.splitlines()[0])
    p.add_argument("--connect", required=True)
    p.add_argument("--robot", type=int, required=True)
    p.add_argument("--hz", type=float, default=200.0)
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--v", type=float, default=-0.2)
    p.add_argument("--omega", type=float, default=2.0)
    p.add_argument("--claim-s", type=float, default=0.0)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    keys, world = Keys(), _World()
    out: dict[str, object] = {}
    with open_session(client_config([args.connect])) as session:
        session.liveliness().declare_subscriber(
            keys.alive("world", "*"), world.on_token, history=True
        )
        session.declare_subscriber(keys.odom(args.robot), world.on_odom)
        session.declare_subscriber(keys.events, world.on_event)
        pub = session.declare_publisher(
            keys.cmd_vel(args.robot), **publisher_options(lockstep=True)
        )
        if not world.up.wait(30.0):
            raise RuntimeError("no world token within 30 s")
        deadline = time.monotonic() + 10.0
        while not pub.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.01)
        sources: list[tuple[str, bytes | None]] = [("none", None), ("wrong", WRONG)]
        if args.claim_s > 0:
            a = _join(session, keys, args.robot)
            claim = token_attachment(a.token)
            token = session.liveliness().declare_token(keys.alive("agent", args.robot))
            # a legitimate agent: drives straight ahead with its token
            out["claimed"] = _put_for(
                pub,
                world,
                seconds=args.claim_s,
                hz=50.0,
                v=0.2,
                omega=0.0,
                sources=[("claimed", claim)],
            )["claimed"]
            token.undeclare()
            deadline = time.monotonic() + 10.0  # the world has forgotten the token: it said so
            while args.robot not in world.left and time.monotonic() < deadline:
                time.sleep(0.01)
            if args.robot not in world.left:
                raise RuntimeError(f"the world never said robot {args.robot}'s agent left")
            sources.append(("old", claim))
        out["sent"] = _put_for(
            pub,
            world,
            seconds=args.seconds,
            hz=args.hz,
            v=args.v,
            omega=args.omega,
            sources=sources,
        )
    args.out.write_text(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""A deterministic stand-in for a realtime run, to ask what timing does to a scenario's outcome.

``python docs/scripts/realtime_emulation.py circle --late 0.8 --seed 1 --offsets 0,2,4,6,8``

The in-process runner's loop (:func:`swarm.app.runner.run_inprocess`) with the agent's realtime
pieces: every agent plans from its odometry predicted one period ahead by the command it sent
last (:func:`agent.node.predict_in_flight`); each robot's command acts on its own tick or, drawn
per robot and tick with probability ``--late``, one tick late (the previous one acts, as when it
reaches a realtime world after the tick began); ``--brake`` brakes a robot for a tick with that
probability (a stale command). Each agent takes its neighbours' Peers by the agent's rule — the
newest stamped with an earlier tick than its own odometry's (``agent.node._peers_before``) —
with a tick offset per robot (``--offsets``): a neighbour whose ticks run d ahead gives its Peer
of one tick back for d ≤ 0, two for d = 1, and none for d ≥ 2, as with the hardware adapters'
per-robot tick counters before their ticks became the stamps' periods (docs/decisions.md, "The
circle through ROS 2"). Seeded: the same arguments give the same run.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from agent.build import build_controller
from agent.control.pipeline import Observation
from agent.node import predict_in_flight
from swarm.messages import Odom, Peer
from swarm.metrics import summarize
from swarm.record import read_record
from swarm.scenario import load_scenario
from world.episode import Episode


def _peer_lag_ticks(offset_ahead: int) -> int | None:
    """How many ticks back the Peer an agent uses of a neighbour whose ticks run this far
    ahead of its own (None: it uses none)."""
    if offset_ahead <= 0:
        return 1
    return 2 if offset_ahead == 1 else None


def emulate(
    scenario_name: str,
    out: Path,
    *,
    late_prob: float,
    brake_prob: float,
    seed: int,
    offsets: list[int] | None,
) -> dict[str, object]:
    """Run the emulation into ``out``; the run's summary."""
    scenario = load_scenario(scenario_name)
    episode = Episode(scenario, out, transport="inprocess")
    n = episode.n
    offsets = offsets or [0] * n
    if len(offsets) != n:
        raise SystemExit(f"--offsets: {len(offsets)} given for {n} robots")
    controllers = [build_controller(scenario, i) for i in range(n)]
    states = [c.initial_state() for c in controllers]
    dt_s = controllers[0].dt_s
    rng = np.random.default_rng(seed)
    in_flight: list[tuple[float, float] | None] = [None] * n
    previous = np.zeros((n, 2))
    history: list[list[bytes]] = []  # every tick's Peers, by robot
    running = True
    try:
        while running:
            odoms, _ = episode.sense(scans=False)
            cmds = np.zeros((n, 2))
            peers: list[bytes] = []
            for i, controller in enumerate(controllers):
                odom = Odom.decode(odoms[i])
                sent = in_flight[i]
                if sent is not None:
                    odom = predict_in_flight(odom, sent, dt_s)
                seen = []
                for j in range(n):
                    lag = _peer_lag_ticks(offsets[j] - offsets[i])
                    if j != i and lag is not None and len(history) >= lag:
                        seen.append(Peer.decode(history[-lag][j]))
                obs = Observation(odom=odom, scan=None, peers=seen)
                cmd, states[i], _ = controller.step(states[i], obs)
                cmds[i] = (cmd.v_mps, cmd.omega_radps)
                in_flight[i] = (cmd.v_mps, cmd.omega_radps)
                peers.append(controller.peer_message(odom, states[i]).encode())
            history.append(peers)
            late = rng.random(n) < late_prob
            applied = np.where(late[:, None], previous, cmds)
            applied[rng.random(n) < brake_prob] = np.nan
            previous = cmds
            running = episode.advance(applied, [None] * n)
    finally:
        episode.close()
    return summarize(read_record(out))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario")
    p.add_argument("--late", type=float, default=0.0, help="probability a command acts late")
    p.add_argument("--brake", type=float, default=0.0, help="probability of a braked tick")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--offsets", default="", help="tick offset per robot, e.g. 0,2,4,6,8")
    args = p.parse_args()
    offsets = [int(x) for x in args.offsets.split(",")] if args.offsets else None
    with tempfile.TemporaryDirectory() as tmp:
        s = emulate(
            args.scenario,
            Path(tmp),
            late_prob=args.late,
            brake_prob=args.brake,
            seed=args.seed,
            offsets=offsets,
        )
    print(
        f"{args.scenario} late {args.late} brake {args.brake} seed {args.seed} offsets "
        f"{offsets}: makespan {s['makespan_s']} s, time to goal {s['time_to_goal_s']}, "
        f"collisions {s['collisions']}, reached {s['reached']}, "
        f"min separation {s['min_separation_m']:.3f} m"
    )


if __name__ == "__main__":
    main()

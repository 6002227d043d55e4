"""The in-process runner: the world and every robot's controller stepped in one process.

It uses the same pure step functions as the Zenoh nodes and passes every message through the
same codecs (float32 scans, the same fields), so a lockstep run over Zenoh reproduces it.
Peer information follows the lockstep rule of the nodes: at tick k an agent uses its
neighbours' ``Peer`` messages stamped k − 1 (predicted to t_k by the controller).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from agent.build import build_controller
from agent.control.pipeline import Observation
from agent.telemetry import telemetry_message
from swarm.messages import Cmd, Odom, Peer, Scan, Telemetry
from swarm.modes import mode_spec
from swarm.record import RECORD_FILE
from swarm.scenario import Scenario
from world.episode import Episode, Progress


def run_inprocess(
    scenario: Scenario,
    out_dir: Path,
    *,
    on_progress: Callable[[Progress], None] | None = None,
) -> Path:
    """Run ``scenario`` to its end; writes ``out_dir/record.msgpack`` and returns its path."""
    episode = Episode(scenario, out_dir, transport="inprocess")
    n = episode.n
    controllers = [build_controller(scenario, i) for i in range(n)]
    agent_states = [c.initial_state() for c in controllers]
    spec = mode_spec(scenario.mode)
    with_scans, with_peers = spec.reads_scan, spec.publishes_peer
    peers: list[bytes] = []
    try:
        running = True
        while running:
            odoms, scans = episode.sense(scans=with_scans)
            peer_msgs = [Peer.decode(b) for b in peers]
            cmds = np.full((n, 2), np.nan)
            telemetry: list[Telemetry | None] = [None] * n
            new_peers: list[bytes] = []
            for i, ctrl in enumerate(controllers):
                odom = Odom.decode(odoms[i])
                sent = None if scans is None else scans[i]
                scan = None if sent is None else Scan.decode(sent)
                obs = Observation(odom=odom, scan=scan, peers=[q for q in peer_msgs if q.id != i])
                t0 = time.perf_counter_ns()
                cmd, agent_states[i], diag = ctrl.step(agent_states[i], obs)
                control_us = (time.perf_counter_ns() - t0) * 1e-3
                got = Cmd.decode(cmd.encode())
                cmds[i] = (got.v_mps, got.omega_radps)
                tel = telemetry_message(
                    robot_id=i, mode=scenario.mode, cmd=cmd, diag=diag, control_us=control_us
                )
                telemetry[i] = Telemetry.decode(tel.encode())
                if with_peers:
                    new_peers.append(ctrl.peer_message(odom, agent_states[i]).encode())
            peers = new_peers
            running = episode.advance(cmds, telemetry)
            if on_progress is not None and (episode.tick % 25 == 0 or not running):
                on_progress(episode.progress())
    finally:
        episode.close()
    return out_dir / RECORD_FILE

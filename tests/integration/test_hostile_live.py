"""Issue 24's hostile messages on a running swarm (real processes, real Zenoh, lockstep circle
and vision): a Peer at x = 1e200 on robot 3's key (circle: every agent reads it), a scan stamped
1e300 s with a range_max of 1e300 m on robot 3's (vision: its agent reads it; accepted, that
stamp would make its perception refuse every later scan), an odometry at x = 1e308 on robot 2's
and a 50 m/s command for robot 1 (all finite, all well-formed), put over and over while the run
goes on.

Every one is dropped as implausible, so the run is the clean run: every agent is alive at the
end, 0 collisions, all 5 reached, the trajectories equal an in-process run of the same scenario
to 1e-9 m (lockstep is deterministic), the world counts exactly the commands sent, and every
agent logs its ``implausible`` count.
"""

from __future__ import annotations

import math
import re
import time
from pathlib import Path

import numpy as np
import pytest

from swarm.app.runner import run_inprocess
from swarm.keys import Keys
from swarm.messages import Cmd, Odom, Peer, Scan
from swarm.metrics import load_summary
from swarm.record import read_record
from swarm.scenario import load_scenario
from swarm.session import client_config, open_session
from tests.integration.procs import Proc, endpoint, processes

pytestmark = pytest.mark.timeout(300)
KEYS = Keys()
N = 5  # robots of the shipped circle
ROUNDS = 40  # puts of each hostile message, 0.1 s apart: spread over the first part of the run
PEER = Peer(
    t_s=0.0,
    tick=0,
    id=3,
    x_m=1e200,
    y_m=0.0,
    vx_mps=0.0,
    vy_mps=0.0,
    ax_mps2=0.0,
    ay_mps2=0.0,
    radius_m=0.15,
)
ODOM = Odom(t_s=1.0, tick=50, x_m=1e308, y_m=0.0, theta_rad=0.0, v_mps=0.0, omega_radps=0.0)
CMD = Cmd(t_s=0.0, tick=0, v_mps=50.0, omega_radps=0.0)
SCAN = Scan(
    t_s=1e300,
    tick=10,
    angle_min_rad=-math.pi,
    angle_increment_rad=2 * math.pi / 360,
    range_min_m=0.12,
    range_max_m=1e300,
    ranges_m=np.full(360, 1.0, dtype=np.float32),
)
SO_FAR = re.compile(r"implausible (\S+): .*\((\d+) so far\)")


def _implausible_logged(agent: Proc) -> dict[str, int]:
    """Per key, the largest "(N so far)" of the agent's implausible log lines (rate-limited:
    a lower bound of its count)."""
    out: dict[str, int] = {}
    for key, n in SO_FAR.findall(agent.log()):
        out[key] = max(out.get(key, 0), int(n))
    return out


@pytest.mark.parametrize("name", ["circle", "vision"])
def test_extreme_but_finite_messages_change_nothing(name: str, tmp_path: Path) -> None:
    scenario = load_scenario(name)
    reads_peers = scenario.mode == "state"
    run_inprocess(scenario, tmp_path / "clean")
    ep = endpoint()
    with processes(tmp_path) as procs:
        procs.append(Proc("router", ["-m", "swarm", "router", "--listen", ep], tmp_path))
        world = Proc(
            "world",
            ["-m", "world", name, "--connect", ep, "--out", str(tmp_path / "run")],
            tmp_path,
        )
        procs.append(world)
        agents = [
            Proc(f"agent{i}", ["-m", "agent", "--connect", ep, "--id", str(i)], tmp_path)
            for i in range(N)
        ]
        procs.extend(agents)
        sent = 0
        world.wait_log("run_started", timeout_s=120)
        with open_session(client_config([ep])) as session:
            while world.popen.poll() is None and sent < ROUNDS:
                if reads_peers:
                    session.put(KEYS.peer(3), PEER.encode())
                else:
                    session.put(KEYS.scan(3), SCAN.encode())
                session.put(KEYS.odom(2), ODOM.encode())
                session.put(KEYS.cmd_vel(1), CMD.encode())
                sent += 1
                time.sleep(0.1)
        assert world.popen.wait(timeout=240) == 0, world.log()[-3000:]
        alive = [a.name for a in agents if a.popen.poll() is None]
        logged = [_implausible_logged(a) for a in agents]
    assert sent == ROUNDS, "the run ended before the hostile messages were all sent"
    assert alive == [a.name for a in agents], "an agent died: " + "".join(
        a.log()[-2000:] for a in agents if a.name not in alive
    )
    summary = load_summary(tmp_path / "run" / "summary.json")
    assert (summary["collisions"], summary["reached"]) == (0, N)
    record, clean = read_record(tmp_path / "run"), read_record(tmp_path / "clean")
    np.testing.assert_allclose(record.pose, clean.pose, rtol=0, atol=1e-9)
    assert record.end is not None
    assert record.end["counters"]["implausible"] == sent  # every hostile command, nothing else
    assert record.end["counters"]["decode_errors"] == 0
    if reads_peers:
        for i, counts in enumerate(logged):  # every agent reads every Peer (robot/*/peer)
            assert counts.get(KEYS.peer(3), 0) > 0, (i, counts)
    else:
        assert logged[3].get(KEYS.scan(3), 0) > 0, logged[3]
    assert logged[2].get(KEYS.odom(2), 0) > 0, logged[2]
    assert "step_faults" not in "".join(a.log() for a in agents)

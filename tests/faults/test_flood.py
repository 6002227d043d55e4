"""A live flood of well-formed but extreme messages on every robot's keys (real processes).

During a `swarm run` of ``circle`` (mode state) and ``vision`` over a real router, a hostile
client (:mod:`tests.fakes.flooder`) puts on every robot's ``odom``, ``scan``, ``peer`` and
``cmd_vel`` keys messages that decode but carry one extreme field each (1e200 positions, 1e300
speeds, ticks of 2⁶³ − 1, the wrong neighbour id, 3e38 ranges) and commands without a claim
token. Every process lives, no robot collides, every robot reaches its goal, and what the nodes
counted is exactly what was sent to the keys they read: every flooded message dropped, counted
once by each node that received it.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from swarm.app.runner import run_inprocess
from swarm.keys import Keys
from swarm.metrics import load_summary
from swarm.modes import mode_spec
from swarm.proc import Exit
from swarm.record import read_record
from swarm.scenario import load_scenario
from tests.faults.harness import wait_listening
from tests.integration.procs import ENV, Proc, endpoint, wait_until

pytestmark = pytest.mark.timeout(300)
ROUNDS = 30  # of every variant on every key, 0.1 s apart: spread over the first part of a run
DROPPED = ("decode_errors", "implausible", "spoofed_commands")  # the ways a message is refused


def _dropped(counters: dict[str, int]) -> int:
    return sum(int(counters.get(name, 0)) for name in DROPPED)


@pytest.mark.parametrize("scenario", ["circle", "vision"])
def test_flood_of_extreme_messages_is_dropped_counted_and_harmless(
    scenario: str, tmp_path: Path
) -> None:
    spec = load_scenario(scenario)
    n = len(spec.robots)
    # The clean twin first: it also compiles the perception kernels into numba's disk cache, so
    # that on a fresh clone the agents below do not spend their start-up compiling.
    run_inprocess(spec, tmp_path / "clean")
    ep = endpoint()
    sent_file = tmp_path / "sent.json"
    router = Proc("router", ["-m", "swarm", "router", "--listen", ep], tmp_path)
    wait_listening(ep, timeout_s=60.0)  # a loaded machine: the router first
    flood_args = ["--connect", ep, "--robots", str(n), "--rounds", str(ROUNDS)]
    flooder = Proc(
        "flooder", ["-m", "tests.fakes.flooder", *flood_args, "--out", str(sent_file)], tmp_path
    )
    try:
        out = tmp_path / "run"
        quiet_out = ["--out", str(out), "--quiet"]
        run = subprocess.run(
            [sys.executable, "-m", "swarm", "run", scenario, "--connect", ep, *quiet_out],
            env=ENV,
            capture_output=True,
            text=True,
            timeout=280,
        )
        assert run.returncode == Exit.OK, run.stdout[-3000:] + run.stderr[-3000:]
        wait_until(sent_file.exists, timeout_s=30, what="the flooder's counts", procs=[flooder])
    finally:
        flooder.stop()
        router.stop()
    summary = load_summary(out / "summary.json")
    assert summary["collisions"] == 0
    assert summary["obstacle_contacts"] == 0
    assert summary["reached"] == n, summary["time_to_goal_s"]
    np.testing.assert_allclose(
        read_record(out).pose, read_record(tmp_path / "clean").pose, rtol=0, atol=1e-9
    )
    sent = json.loads(sent_file.read_text())
    keys, reads = Keys(), mode_spec(summary["mode"])
    assert sum(sent.values()) == 4 * ROUNDS * n  # the flood ran to its end during the run
    counters = summary["counters"]
    # The world reads every cmd_vel: each flooded command refused once.
    world_sent = sum(sent[keys.cmd_vel(i)] for i in range(n))
    assert _dropped(counters["world"]) == world_sent
    # An agent reads its own odom, its own scan (vision) and every robot's peer (state).
    all_peers = sum(sent[keys.peer(i, (0, 0))] for i in range(n))
    for i in range(n):
        expected = sent[keys.odom(i)]
        expected += sent[keys.scan(i)] if reads.reads_scan else 0
        expected += all_peers if reads.reads_peers else 0
        assert _dropped(counters["agents"][str(i)]) == expected, (i, counters["agents"][str(i)])

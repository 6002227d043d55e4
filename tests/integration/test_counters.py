"""Counters that reach the user (issue 24, item 5): a lockstep run over Zenoh with real
processes (router, world, agent 1) and a real agent node in this process (robot 0).

Agent 1 gets garbage on its own odometry key: its decode errors must be in ``summary.json``
under agent 1. Robot 0's agent asks for 1 m/s (4.5 × v_max: beyond the limits, within the
plausible 10 ×) on ten ticks: the robot moves at most at v_max, and the ten ticks are counted as
commanded excess. The in-process runner gives the same
summary keys.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import msgpack
import pytest

import agent.node
from agent.node import AgentNode, AgentNodeConfig
from dashboards.report import counters_section
from swarm.counters import COUNTERS
from swarm.keys import Keys
from swarm.metrics import load_summary
from swarm.record import read_record
from swarm.scenario import load_scenario
from swarm.session import client_config, open_session
from tests.integration.procs import ENV, Proc, endpoint, processes

KEYS = Keys()
SCENARIO = Path(__file__).parents[2] / "scenarios" / "headon.toml"
EXCESS_TICKS = range(20, 30)  # robot 0's agent asks for EXCESS_MPS on these ticks
EXCESS_MPS = 1.0
GARBAGE = [b"\xc1", b"", b"\x93\x01\x02\x03", msgpack.packb({"schema": 1, "t_s": 0.0})]


class _Greedy:
    """A controller that asks for EXCESS_MPS on EXCESS_TICKS, and is robot 0's otherwise."""

    def __init__(self, inner: Any) -> None:
        self._inner = inner

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)

    def step(self, state: Any, obs: Any) -> Any:
        cmd, state, diag = self._inner.step(state, obs)
        if obs.odom.tick in EXCESS_TICKS:
            cmd = dataclasses.replace(cmd, v_mps=EXCESS_MPS)
        return cmd, state, diag


def _short_headon(tmp_path: Path) -> Path:
    """headon for 12 s of sim time (600 ticks): long enough for both cases, short to run."""
    text = SCENARIO.read_text(encoding="utf-8").replace("duration_s = 60.0", "duration_s = 12.0")
    assert "duration_s = 12.0" in text
    path = tmp_path / "headon12.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_agent_counters_and_commanded_excess_reach_the_summary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    scenario = _short_headon(tmp_path)
    v_max_mps = load_scenario(str(scenario)).robot.v_max_mps
    build = agent.node.build_controller
    monkeypatch.setattr(agent.node, "build_controller", lambda *a, **k: _Greedy(build(*a, **k)))
    ep, out = endpoint(), tmp_path / "run"
    stop = threading.Event()
    with processes(tmp_path) as procs:
        procs.append(Proc("router", ["-m", "swarm", "router", "--listen", ep], tmp_path))
        world = Proc(
            "world", ["-m", "world", str(scenario), "--connect", ep, "--out", str(out)], tmp_path
        )
        procs.append(world)
        procs.append(Proc("agent1", ["-m", "agent", "--connect", ep, "--id", "1"], tmp_path))
        greedy = AgentNode(AgentNodeConfig(session=client_config([ep]), want_id=0))
        thread = threading.Thread(target=greedy.run, args=(stop,), daemon=True)
        thread.start()
        try:
            with open_session(client_config([ep])) as session:
                world.wait_log("run_started", timeout_s=60.0)
                for payload in GARBAGE:
                    session.put(KEYS.odom(1), payload)
            assert world.popen.wait(timeout=180) == 0, world.log()[-3000:]
        finally:
            stop.set()
            thread.join(10.0)
    summary = load_summary(out)

    # Agent 1's decode errors, under agent 1, and in the run's totals (nobody else counted one).
    agents = summary["counters"]["agents"]
    assert list(agents) == ["0", "1"]
    assert agents["1"]["decode_errors"] == len(GARBAGE), agents
    assert agents["0"]["decode_errors"] == 0
    assert summary["decode_errors"] == len(GARBAGE)
    assert summary["dropped_messages"] >= len(GARBAGE)
    end = read_record(out).end
    assert end is not None and end["agent_counters"]["1"]["decode_errors"] == len(GARBAGE)
    assert f"| agent 1 | decode_errors | {len(GARBAGE)} |" in "\n".join(counters_section(summary))

    # EXCESS_MPS asked, v_max applied: what the robot did is within its limits; asks counted.
    assert summary["max_speed_mps"] <= v_max_mps * (1 + 1e-12)
    assert summary["limit_violations"] == 0
    assert summary["max_commanded_speed_mps"] == EXCESS_MPS
    assert summary["commanded_excess"] == len(EXCESS_TICKS)
    assert summary["counters"]["world"]["commanded_excess"] == len(EXCESS_TICKS)
    assert "commanded_excess robot 0" in world.log()  # logged at WARNING, once for robot 0

    # The in-process runner: the same summary keys, the same per-process tables.
    inprocess = tmp_path / "inprocess"
    run = ["run", str(scenario), "--transport", "inprocess", "--out", str(inprocess), "--quiet"]
    done = subprocess.run(
        [sys.executable, "-m", "swarm", *run],
        capture_output=True,
        text=True,
        timeout=300,
        env=ENV,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    alone = load_summary(inprocess)
    assert list(alone) == list(summary)
    assert list(alone["counters"]["agents"]) == ["0", "1"]
    assert all(list(t) == list(COUNTERS) for t in alone["counters"]["agents"].values())
    assert all(alone[name] == 0 for name in COUNTERS)  # nothing to drop in one process

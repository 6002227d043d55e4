"""swarm bench load's agent_tick: what a step cost each agent, from the agents' own load lines."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from swarm.app.bench.load import agent_load


def _log(run_dir: Path, name: str, load: dict) -> None:
    line = f"2026-12-22 05:00:00,000 agent INFO {json.dumps({'event': 'load', **load})}\n"
    (run_dir / "logs" / f"{name}.log").write_text("2026-12-22 agent INFO driving robot\n" + line)


def test_per_step_figures_are_medians_over_the_agents_and_idle_agents_are_left_out(
    tmp_path: Path,
) -> None:
    (tmp_path / "logs").mkdir()
    steps = {"steps": 100, "peers_received": 800, "involuntary_switches": 300}
    _log(tmp_path, "agent0", {"robot": 0, "cpu_s": 0.1, "voluntary_switches": 1000, **steps})
    _log(tmp_path, "agent1", {"robot": 1, "cpu_s": 0.2, "voluntary_switches": 1200, **steps})
    _log(tmp_path, "agent2", {"robot": 2, "cpu_s": 0.3, "voluntary_switches": 1400, **steps})
    _log(tmp_path, "agent3", {"robot": 3, "steps": 0, "cpu_s": 0.3})  # never stepped
    (tmp_path / "logs" / "world.log").write_text('{"event": "load", "steps": 5, "cpu_s": 9.0}\n')
    got = agent_load(tmp_path)
    assert got == {
        "agents": 3,
        "cpu_ms_per_step_median": pytest.approx(2.0),
        "cpu_ms_per_step_max": pytest.approx(3.0),
        "voluntary_switches_per_step": pytest.approx(12.0),
        "involuntary_switches_per_step": pytest.approx(3.0),
        "peers_read_per_step": pytest.approx(8.0),
    }


def test_no_agent_that_stepped_gives_none(tmp_path: Path) -> None:
    (tmp_path / "logs").mkdir()
    assert agent_load(tmp_path) is None

"""Spatial interest over real Zenoh: agents that hear only the cells around them (and move
their subscriptions as they cross borders) reproduce the in-process run, where every
controller is handed every neighbour's Peer."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from swarm.interest import CellGrid
from swarm.keys import Keys
from swarm.record import read_record
from swarm.scenario import load_scenario
from tests.integration.procs import ENV, assert_same_run

# Six robots on a circle of radius 4 m swap across it: they start in cells apart (neighbours
# 4 m apart, beyond the 3 m sensing radius; opposite ones 8 m), each crosses at least one
# border, and they all meet in the middle, where neighbours heard late would change commands.
pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]

SCENARIO = """
name = "spread"
mode = "state"
duration_s = 30.0
seed = 0

[layout]
kind = "circle"
n = 6
radius_m = 4.0
center_m = [0.7, -0.4]
angle_offset_rad = 0.17
"""


def _run(*args: str) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "swarm", "run", *args, "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
        env=ENV,
        check=False,
    )
    assert r.returncode == 0, r.stderr[-3000:]


def _events(log: str, event: str) -> list[dict]:
    marker = f'"event": "{event}"'
    return [json.loads(line[line.index("{") :]) for line in log.splitlines() if marker in line]


def test_agents_hearing_their_cells_match_the_inprocess_run(tmp_path: Path) -> None:
    """Lockstep over Zenoh equals in-process to 1e-9 (trajectories and commands), while each
    agent started hearing only the cells around it and moved them on the way."""
    file = tmp_path / "spread.toml"
    file.write_text(SCENARIO)
    _run(str(file), "--out", str(tmp_path / "zenoh"))
    _run(str(file), "--transport", "inprocess", "--out", str(tmp_path / "inproc"))
    assert_same_run(tmp_path / "zenoh", tmp_path / "inproc")
    a = read_record(tmp_path / "zenoh")
    # The robots came within sensing range of each other: the neighbours did matter.
    xy = a.pose[:, :, :2]
    d = np.linalg.norm(xy[:, :, None, :] - xy[:, None, :, :], axis=-1)
    d[:, np.arange(6), np.arange(6)] = np.inf
    assert d.min() < 1.0
    scenario = load_scenario(str(file))
    grid = CellGrid.of(scenario.control, v_max_mps=scenario.robot.v_max_mps)
    starts = {grid.cell_of(p.start.x_m, p.start.y_m) for p in scenario.robots}
    keys, moved, missed = Keys(), 0, 0
    for i in range(6):
        log = (tmp_path / "zenoh" / "logs" / f"agent{i}.log").read_text()
        (subscribed,) = _events(log, "subscriptions")
        heard = {keys.cell_of(k) for k in subscribed["keys"][1:]}
        missed += len(starts - heard)  # start cells this agent did not hear at first
        moved += len(_events(log, "hearing"))
    assert missed > 0, "every agent heard every start cell: nothing was filtered"
    assert moved > 0, "no agent moved its subscriptions"

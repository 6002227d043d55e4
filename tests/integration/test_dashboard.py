"""The live rerun dashboard between real processes over real Zenoh (its in-process parts:
tests/unit/dashboards/test_rerun_view.py)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from swarm.keys import Keys
from swarm.record import read_record
from tests.integration.procs import ENV, Proc, endpoint, processes
from tests.rrd import rows_by_entity, verify


def test_dashboard_without_router_fails_clearly(tmp_path: Path) -> None:
    args = ["--scenario", "headon", "--connect", endpoint(), "--connect-timeout-ms", "1000"]
    r = subprocess.run(
        [sys.executable, "-m", "dashboards", *args, "--save", str(tmp_path / "x.rrd")],
        capture_output=True,
        text=True,
        timeout=60,
        env=ENV,
        check=False,
    )
    assert r.returncode == 3, r.stderr[-3000:]
    assert "cannot open a Zenoh client session" in r.stderr


def _summary(log: str) -> dict[str, Any]:
    for line in log.splitlines():
        if line.startswith("dashboard summary "):
            return json.loads(line[len("dashboard summary ") :])
    raise AssertionError(f"the dashboard printed no summary:\n{log[-3000:]}")


@pytest.mark.timeout(120)
def test_live_dashboard_logs_every_truth_of_a_lockstep_run(tmp_path: Path) -> None:
    ep = endpoint()
    rrd = tmp_path / "run.rrd"
    keys = Keys()
    with processes(tmp_path) as procs:
        router = Proc("router", ["-m", "swarm", "router", "--listen", ep], tmp_path)
        procs.append(router)
        router.wait_log("listening on")
        world = Proc(
            "world",
            ["-m", "world", "headon", "--connect", ep, "--out", str(tmp_path / "run")],
            tmp_path,
        )
        procs.append(world)
        dash = Proc(
            "dashboard",
            ["-m", "dashboards", "--scenario", "headon", "--connect", ep, "--save", str(rrd)],
            tmp_path,
        )
        procs.append(dash)
        dash.wait_log('"event": "subscriptions"')  # subscribed before tick 0
        agents = [
            Proc(f"agent{i}", ["-m", "agent", "--connect", ep, "--id", "auto"], tmp_path)
            for i in range(2)
        ]
        procs.extend(agents)
        assert world.popen.wait(timeout=90) == 0, world.log()[-3000:]
        dash.wait_log("event run_finished", timeout_s=15)
        dash.signal(signal.SIGTERM)
        assert dash.popen.wait(timeout=30) == 0, dash.log()[-3000:]
        dash_log = dash.log()
    subs = next(
        json.loads(line[line.index("{") :])["keys"]
        for line in dash_log.splitlines()
        if '"event": "subscriptions"' in line
    )
    assert subs == [keys.truth, keys.robot("*", "telemetry"), keys.robot("*", "scan"), keys.events]
    summary = _summary(dash_log)
    record = read_record(tmp_path / "run")
    ticks = len(record.tick)
    assert ticks > 100 and not record.partial
    verify(rrd)
    temporal, _ = rows_by_entity(rrd)
    dropped = summary["dropped"]["truth"] + summary["missed_ticks"]
    for i in range(2):
        assert summary["frames_logged"][str(i)] == ticks - dropped
        assert temporal[f"world/robots/{i}/pose"] == ticks - dropped
        assert temporal.get(f"robots/{i}/v_mps", 0) > 0
        assert temporal.get(f"world/robots/{i}/scan", 0) > 0
    assert summary["decode_errors"] == 0

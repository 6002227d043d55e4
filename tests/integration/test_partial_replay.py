"""A world SIGKILLed mid-run leaves a partial record that replays and reports, and says so.

Real processes over real Zenoh on loopback: a router, the world (lockstep `headon`) and its two
agents. The world is killed with SIGKILL once part of its record is on disk, so the record ends
wherever the writer last handed bytes to the kernel (at a flush, or inside a tick item when its
file buffer filled), with no `end` item. (A tail cut inside an item:
tests/unit/dashboards/test_replay.py.)
"""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from dashboards.animation import ANIMATION_FILE
from dashboards.report import REPORT_FILE
from swarm.metrics import load_summary
from swarm.record import RECORD_FILE, read_record
from tests.integration.procs import ENV, Proc, endpoint, processes, wait_until

pytestmark = pytest.mark.timeout(240)
RERUN = str(Path(sys.executable).parent / "rerun")
# Kill once this much of the record is on disk: ~150 of headon's ~1230 ticks (a tick is ~270
# bytes for two robots; the writer's file buffer reaches the disk in 8 KiB blocks and at least
# once a second).
KILL_AT_BYTES = 40_000


def _swarm(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "swarm", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env={**ENV, "COLUMNS": "160"},
        cwd=cwd,
        check=False,
    )


def _kill_world_mid_run(tmp_path: Path) -> Path:
    run_dir = tmp_path / "run"
    record_path = run_dir / RECORD_FILE
    ep = endpoint()
    with processes(tmp_path) as procs:
        procs.append(Proc("router", ["-m", "swarm", "router", "--listen", ep], tmp_path))
        world = Proc(
            "world",
            ["-m", "world", "headon", "--connect", ep, "--out", str(run_dir)],
            tmp_path,
        )
        procs.append(world)
        procs.extend(
            Proc(f"agent{i}", ["-m", "agent", "--connect", ep, "--id", str(i)], tmp_path)
            for i in range(2)
        )
        world.wait_log("run_started", timeout_s=90)
        wait_until(
            lambda: record_path.exists() and record_path.stat().st_size >= KILL_AT_BYTES,
            timeout_s=60.0,
            what=f"{KILL_AT_BYTES} bytes of record",
            procs=[world],
            poll_s=0.01,  # fine-grained: the kill lands at about that size, mid-run
        )
        world.signal(signal.SIGKILL)
        assert world.popen.wait(timeout=10) == -signal.SIGKILL
    return run_dir


def _pose_ticks(rrd: Path, entity: str) -> list[int]:
    ticks: list[int] = []
    for chunk in RrdReader(rrd).stream():
        if not chunk.is_static and str(chunk.entity_path).lstrip("/") == entity:
            ticks += chunk.to_record_batch().to_pydict()["tick"]
    return sorted(ticks)


def test_killed_world_leaves_a_record_that_replays_and_reports_as_partial(tmp_path: Path) -> None:
    run_dir = _kill_world_mid_run(tmp_path)
    record = read_record(run_dir)
    assert record.partial and record.end is None
    n_ticks = len(record.tick)
    assert 100 < n_ticks < 1000, n_ticks  # killed mid-run: headon runs ~1230 ticks
    np.testing.assert_array_equal(record.tick, np.arange(n_ticks))  # a prefix, no gap
    last = int(record.tick[-1])

    rrd = tmp_path / "x.rrd"
    r = _swarm("replay", str(run_dir), "--save", str(rrd), cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"partial record: replayed up to tick {last} (t = " in r.stdout, r.stdout
    assert "the run did not end cleanly" in r.stdout
    verify = subprocess.run(
        [RERUN, "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=60, check=False
    )
    assert verify.returncode == 0, verify.stdout + verify.stderr
    for rid in range(record.n_robots):
        # One pose frame per recorded tick, 0 … the last one that reached the disk.
        assert _pose_ticks(rrd, f"world/robots/{rid}/pose") == list(range(last + 1))

    r = _swarm("report", str(run_dir), cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "partial record" in r.stdout, r.stdout
    summary = load_summary(run_dir)
    assert summary["partial"] is True
    assert summary["ticks"] == n_ticks and summary["wall_time_s"] is None
    assert "**partial record**" in (run_dir / REPORT_FILE).read_text()
    assert (run_dir / ANIMATION_FILE).stat().st_size > 0

"""`swarm run circle --dashboard --save run.rrd`: the recording a user gets from the main job."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from swarm.record import read_record
from tests.integration.procs import ENV
from tests.rrd import rows_by_entity

pytestmark = pytest.mark.timeout(240)


def test_swarm_run_with_dashboard_saves_a_valid_recording(tmp_path: Path) -> None:
    rrd = tmp_path / "run.rrd"
    out = tmp_path / "run"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "swarm",
            "run",
            "circle",
            "--dashboard",
            "--save",
            str(rrd),
            "--out",
            str(out),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=200,
        env=ENV,
        check=False,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    verify = subprocess.run(
        [str(Path(sys.executable).parent / "rerun"), "rrd", "verify", str(rrd)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert verify.returncode == 0, verify.stderr
    rows, _static = rows_by_entity(rrd)  # temporal rows per entity path (no leading '/')
    ticks = len(read_record(out).tick)
    log = (out / "logs" / "dashboard.log").read_text()
    assert '"dropped_total": 0' in log  # so every published tick must be in the recording
    for rid in range(5):
        for leaf in ("pose", "heading", "margin", "trail"):
            assert rows.get(f"world/robots/{rid}/{leaf}", 0) > 0, (rid, leaf, sorted(rows))
        for series in ("min_h", "v_mps", "omega_radps", "qp_us"):
            assert rows.get(f"robots/{rid}/{series}", 0) > 0, (rid, series)
        assert rows[f"world/robots/{rid}/pose"] == ticks  # one pose frame per published tick

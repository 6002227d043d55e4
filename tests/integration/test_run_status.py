"""`swarm run` over Zenoh exits non-zero when a process of the run dies (real processes, kill -9).

The report is still written (the record's prefix is readable), and the message names the
process that died; a healthy run's exit 0 is checked by test_zenoh_swarm.py.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from swarm.proc import Exit
from tests.integration.procs import ENV, wait_until

pytestmark = pytest.mark.timeout(240)

PAIR = """
name = "pair"
mode = "state"
duration_s = 30.0
[layout]
kind = "explicit"
[[robots]]
start = { x_m = -1.5, y_m = 0.0, theta_rad = 0.0 }
goal = { x_m = 1.5, y_m = 0.0 }
[[robots]]
start = { x_m = 1.5, y_m = 0.3, theta_rad = 3.14159 }
goal = { x_m = -1.5, y_m = 0.3 }
"""


def _children(run: subprocess.Popen[str], needle: str) -> list[int]:
    """The pids of ``run``'s child processes whose command line contains ``needle``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, ValueError, IndexError):
            continue  # it ended while we looked
        if ppid == run.pid and needle in cmdline:
            found.append(int(entry.name))
    return found


def _kill_mid_run(tmp_path: Path, pattern: str) -> tuple[int, str, Path]:
    """Start `swarm run`, kill -9 its child matching ``pattern`` once the world is ticking,
    and return (exit status, output, run folder)."""
    scenario = tmp_path / "pair.toml"
    scenario.write_text(PAIR)
    out = tmp_path / "run"
    run = subprocess.Popen(
        [sys.executable, "-m", "swarm", "run", str(scenario), "--out", str(out), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=ENV,
    )
    try:
        world_log = out / "logs" / "world.log"
        wait_until(
            lambda: world_log.exists() and "run_started" in world_log.read_text(errors="replace"),
            timeout_s=90,
            what="the world's run_started",
        )
        (pid,) = wait_until(lambda: _children(run, pattern), timeout_s=10, what=pattern)
        os.kill(pid, signal.SIGKILL)
        output, _ = run.communicate(timeout=180)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    return run.returncode, output, out


def test_a_killed_agent_fails_the_run(tmp_path: Path) -> None:
    status, output, out = _kill_mid_run(tmp_path, "-m agent --id 1 ")
    assert status == Exit.FAILED, output
    assert "agent1 (status -9) died during the run" in output
    assert (out / "summary.json").exists() and (out / "report.md").exists()


def test_a_killed_world_fails_the_run(tmp_path: Path) -> None:
    status, output, out = _kill_mid_run(tmp_path, "-m world ")
    assert status == Exit.FAILED, output
    assert "the world exited with status -9" in output
    assert (out / "summary.json").exists()  # the record's prefix is summarized

"""Every documented exit status (swarm.proc.EXIT_MEANING) produced by real commands (real
processes over real Zenoh where a session is involved), each with its one-line message, and
listed in the CLI reference.

``swarm run``'s own 1 (a process of the run died, kill -9) and 130 (Ctrl-C mid-run) are in
test_run_status.py and test_zenoh_swarm.py; here every code comes from the cheapest real
command that produces it, the processes started side by side to keep the test short.
"""

from __future__ import annotations

import signal
from pathlib import Path

import pytest

from swarm.app.cli import main
from swarm.proc import EXIT_MEANING, Exit
from tests.integration.procs import Proc, endpoint, processes, wait_until
from tests.integration.test_docs import _load_script

pytestmark = pytest.mark.timeout(180)

# One robot for a long realtime run: the world keeps serving world/join while the test asks.
ONE_ROBOT = """
name = "one"
mode = "tracking"
duration_s = 600.0
[layout]
kind = "explicit"
[[robots]]
start = { x_m = 0.0, y_m = 0.0, theta_rad = 0.0 }
goal = { x_m = 2.0, y_m = 1.0 }
"""
QUICK_GIVE_UP = ["--connect-timeout-ms", "300"]  # no router there: fail fast


def _swarm(name: str, args: list[str], log_dir: Path) -> Proc:
    return Proc(name, ["-m", "swarm", *args], log_dir)


def _status(proc: Proc, timeout_s: float = 120.0) -> int:
    proc.popen.wait(timeout=timeout_s)
    return proc.popen.returncode


def _error_line(proc: Proc) -> str:
    """The one line of ``proc``'s output that says what went wrong (no traceback)."""
    log = proc.log()
    assert "Traceback" not in log, log
    lines = [line for line in log.splitlines() if "error" in line.lower()]
    assert lines, log
    return lines[-1]


def test_ok_and_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """0 and 2, in-process (`main(argv)`: nothing opens a session before these exits)."""
    assert main(["scenarios"]) == Exit.OK
    assert "circle" in capsys.readouterr().out
    latin1 = tmp_path / "latin1.toml"
    latin1.write_bytes(b'name = "caf\xe9"\n')
    for argv, named in (
        (["world", "circle", "--watchdog-s", "nan"], "argument --watchdog-s: must be finite"),
        (["agent", "--connect", "tcp/127.0.0.1:99999"], "port 99999 is not in 1..65535"),
        (["world", str(latin1)], f"{latin1}: scenario is not UTF-8 text"),
    ):
        try:
            status = main(argv)
        except SystemExit as exc:  # an argument error
            status = int(exc.code or 0)
        assert status == Exit.BAD_INPUT, argv
        assert named in capsys.readouterr().err, argv


def test_no_router(tmp_path: Path) -> None:
    """3: every command that connects, to an endpoint where no router listens, names it."""
    dead = endpoint()  # a free port: nothing listens there
    commands = {
        "run": ["run", "circle", "--n", "1", "--connect", dead, "--out", str(tmp_path / "r")],
        "world": ["world", "circle", "--connect", dead],
        "agent": ["agent", "--connect", dead],
        "dashboard": ["dashboard", "circle", "--connect", dead, "--save", str(tmp_path / "d.rrd")],
        "hw": ["hw", "--id", "0", "--connect", dead, "--ros-connect", dead],
    }
    with processes(tmp_path) as procs:
        procs += [
            _swarm(name, [*argv, *QUICK_GIVE_UP], tmp_path) for name, argv in commands.items()
        ]
        for proc in procs:
            assert _status(proc) == Exit.NO_ROUTER, (proc.name, proc.log()[-2000:])
            assert dead in _error_line(proc), (proc.name, proc.log())


def test_failed_join_refused_and_interrupted(tmp_path: Path) -> None:
    """1 (a world whose agents never join), 4 (an agent claiming a robot that does not exist,
    or one another agent drives, of a real world) and 130 (SIGINT to a running world and to a
    running agent)."""
    scenario = tmp_path / "one.toml"
    scenario.write_text(ONE_ROBOT)
    ep = endpoint()
    with processes(tmp_path) as procs:
        lonely = _swarm(
            "lonely",
            ["world", str(scenario), "--listen", endpoint(), "--start-timeout-s", "0.5"],
            tmp_path,
        )
        world = _swarm("world", ["world", str(scenario), "--listen", ep, "--realtime"], tmp_path)
        driver = _swarm("driver", ["agent", "--id", "0", "--connect", ep], tmp_path)
        procs += [lonely, world, driver]
        world.wait_log("drives robot 0", timeout_s=90)
        taken = _swarm("taken", ["agent", "--id", "0", "--connect", ep], tmp_path)
        absent = _swarm("absent", ["agent", "--id", "7", "--connect", ep], tmp_path)
        procs += [taken, absent]
        assert _status(taken) == Exit.JOIN_REFUSED, taken.log()
        assert "robot 0 is driven by another agent" in _error_line(taken)
        assert _status(absent) == Exit.JOIN_REFUSED, absent.log()
        assert "robot 7 does not exist" in _error_line(absent)
        assert _status(lonely) == Exit.FAILED, lonely.log()
        assert "only 0 of 1 agents joined" in _error_line(lonely)
        assert driver.popen.poll() is None and world.popen.poll() is None  # still driving
        driver.signal(signal.SIGINT)
        assert _status(driver, 30) == Exit.INTERRUPTED, driver.log()
        wait_until(lambda: "agent_left" in world.log(), timeout_s=30, what="agent_left")
        world.signal(signal.SIGINT)
        assert _status(world, 30) == Exit.INTERRUPTED, world.log()


def test_the_cli_reference_lists_every_exit_status() -> None:
    """The reference is generated from EXIT_MEANING (docs/scripts/gen_reference.py)."""
    page = _load_script("gen_reference").cli_reference()
    for code, meaning in EXIT_MEANING.items():
        assert f"{int(code)} {meaning}" in page
    assert set(EXIT_MEANING) == set(Exit)

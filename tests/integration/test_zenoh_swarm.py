"""The swarm over real Zenoh between real processes on loopback (multicast scouting off).

Faults — agents killed or frozen, the world or the router restarted, loss and delay, a
network partition — are in tests/faults/ (marker ``faults``)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest
import zenoh

from swarm.keys import Keys
from swarm.metrics import load_summary
from swarm.record import Record, read_record
from swarm.session import client_config, open_session
from tests.integration.procs import (
    ENV,
    Proc,
    assert_same_run,
    endpoint,
    processes,
    swarm_cli,
    wait_until,
)

pytestmark = pytest.mark.timeout(240)
KEYS = Keys()
RUNNING_TICKS = 100  # ticks recorded before the interrupt: 2 s of circle10 at 50 Hz


def _subscriptions(agent: Proc) -> list[str]:
    for line in agent.log().splitlines():
        if '"event": "subscriptions"' in line:
            return json.loads(line[line.index("{") :])["keys"]
    raise AssertionError(f"{agent.name} logged no subscriptions:\n{agent.log()}")


def test_lockstep_over_zenoh_matches_inprocess(tmp_path: Path) -> None:
    """5 agent processes in lockstep reproduce the in-process run to 1e-9."""
    swarm_cli("run", "circle", "--out", str(tmp_path / "zenoh"), "--quiet", timeout_s=180.0)
    swarm_cli(
        "run",
        "circle",
        "--transport",
        "inprocess",
        "--out",
        str(tmp_path / "inproc"),
        "--quiet",
        timeout_s=180.0,
    )
    assert_same_run(tmp_path / "zenoh", tmp_path / "inproc")
    s = load_summary(tmp_path / "zenoh")
    assert s["transport"] == "zenoh"
    assert (s["collisions"], s["reached"], s["decode_errors"]) == (0, 5, 0)
    # Measured from odom published to its cmd_vel received: that path holds the control step.
    e2e, step = s["e2e_latency_us"], s["control_step_us"]
    assert step["p50"] <= e2e["p50"] <= e2e["p99"] < 1e6, (e2e, step)
    logs = sorted(p.name for p in (tmp_path / "zenoh" / "logs").iterdir())
    assert logs == [
        "agent0.log",
        "agent1.log",
        "agent2.log",
        "agent3.log",
        "agent4.log",
        "router.log",
        "world.log",
    ]


def test_realism_lockstep_over_zenoh_matches_inprocess(tmp_path: Path) -> None:
    """With the Burger's imperfections (latency, wheel lag, lost commands and scans, odometry
    error, 5 Hz scans of varying beam count) a lockstep run over Zenoh still reproduces the
    in-process one to 1e-9: the world draws every error, the agents only see the results."""
    common = ("run", "headon", "--mode", "vision", "--realism", "turtlebot3", "--quiet")
    swarm_cli(*common, "--out", str(tmp_path / "zenoh"), timeout_s=180.0)
    swarm_cli(
        *common, "--transport", "inprocess", "--out", str(tmp_path / "inproc"), timeout_s=180.0
    )
    assert_same_run(tmp_path / "zenoh", tmp_path / "inproc")
    s = load_summary(tmp_path / "zenoh")
    assert (s["collisions"], s["reached"], s["decode_errors"], s["implausible"]) == (0, 2, 0, 0)


def test_agents_subscribe_only_to_their_own_sensors(tmp_path: Path) -> None:
    """Decentralization is in the wiring: each agent's declared subscriptions are its own
    odom (its own scan in modes vision/brake) and, in mode state, the Peers of the cells around
    it; the run succeeds without world/truth."""
    ep = endpoint()
    with processes(tmp_path) as procs:
        procs.append(Proc("router", ["-m", "swarm", "router", "--listen", ep], tmp_path))
        world = Proc(
            "world",
            [
                "-m",
                "world",
                "headon",
                "--connect",
                ep,
                "--no-truth",
                "--out",
                str(tmp_path / "run"),
            ],
            tmp_path,
        )
        procs.append(world)
        agents = [
            Proc(f"agent{i}", ["-m", "agent", "--connect", ep, "--id", "auto"], tmp_path)
            for i in range(2)
        ]
        procs.extend(agents)
        assert world.popen.wait(timeout=120) == 0, world.log()[-3000:]
        for agent in agents:
            agent.wait_log('"event": "subscriptions"')
        declared = [_subscriptions(a) for a in agents]
    ids = set()
    for keys in declared:
        rid = KEYS.robot_id_of(keys[0])
        assert rid is not None
        ids.add(rid)
        # Mode state reads no scan; its neighbours' Peers only from the cells around its start
        # (swarm.interest): its own and adjacent ones, nine at most.
        assert keys[0] == KEYS.odom(rid)
        cells = [KEYS.cell_of(key) for key in keys[1:]]
        assert all(
            c is not None and key == KEYS.peer_cell(c)
            for c, key in zip(cells, keys[1:], strict=True)
        )
        assert 1 <= len(set(cells)) == len(cells) <= 9, keys
        assert KEYS.truth not in keys
    assert ids == {0, 1}
    record = read_record(tmp_path / "run")
    goals = np.array([[2.0, 0.0], [-2.0, 0.0]])
    assert np.linalg.norm(record.pose[-1, :, :2] - goals, axis=1).max() <= 0.05


def test_client_without_router_fails_clearly(tmp_path: Path) -> None:
    t0 = time.monotonic()
    r = subprocess.run(
        [sys.executable, "-m", "agent", "--connect", endpoint(), "--connect-timeout-ms", "1000"],
        capture_output=True,
        text=True,
        timeout=60,
        env=ENV,
        check=False,
    )
    elapsed = time.monotonic() - t0
    assert r.returncode == 3
    assert "cannot open a Zenoh client session" in r.stderr
    assert elapsed < 15  # 1 s connect timeout + interpreter start-up on a loaded machine


def _moved_m(record: Record) -> np.ndarray:
    """How far each robot is from where it started, at the record's last tick (m)."""
    return np.linalg.norm(record.pose[-1, :, :2] - record.pose[0, :, :2], axis=1)


def test_spawned_agent_joins_a_running_realtime_world(tmp_path: Path) -> None:
    ep = endpoint()
    with processes(tmp_path) as procs:
        world = Proc(
            "world",
            ["-m", "world", "headon", "--realtime", "--listen", ep, "--out", str(tmp_path / "run")],
            tmp_path,
        )
        procs.append(world)
        world.wait_log("event run_started")  # running, with nobody driving yet
        agent = Proc("agent", ["-m", "agent", "--connect", ep, "--id", "auto"], tmp_path)
        procs.append(agent)
        agent.wait_log("driving robot 0")

        def robot_0_moved() -> bool:
            record = read_record(tmp_path / "run")  # partial while the world writes it
            return bool(len(record.tick)) and _moved_m(record)[0] > 0.3

        wait_until(robot_0_moved, timeout_s=30.0, what="robot 0 to drive 0.3 m", procs=procs)
        world.stop()
    record = read_record(tmp_path / "run")
    moved = _moved_m(record)
    assert moved[0] > 0.3  # the joined agent drove robot 0
    assert moved[1] == 0.0  # nobody drives robot 1: it never moves
    assert any(e["type"] == "agent_joined" and e["robot"] == 0 for e in record.events)


def _garbage(session: zenoh.Session, rng: np.random.Generator) -> None:
    wrong_schema = msgpack.packb({"schema": 99, "t_s": 0.0})
    wrong_shape = msgpack.packb({"schema": 1, "t_s": "x", "tick": -1})
    not_a_map = msgpack.packb([1, 2, 3])
    keys = [KEYS.truth, KEYS.clock, KEYS.events]
    for rid in range(2):
        keys += [
            KEYS.scan(rid),
            KEYS.odom(rid),
            KEYS.cmd_vel(rid),
            KEYS.peer(rid, (0, 0)),
            KEYS.telemetry(rid),
        ]
    for key in keys:
        for payload in (
            rng.bytes(int(rng.integers(0, 64))),
            wrong_schema,
            wrong_shape,
            not_a_map,
            b"",
            b"\xc1",
        ):
            session.put(key, payload)
    for _reply in session.get(KEYS.join, payload=rng.bytes(16), timeout=1.0):
        pass


def test_garbage_on_every_key_is_dropped_and_counted(tmp_path: Path) -> None:
    """Garbage and wrong-schema msgpack on every key during a lockstep run: the run completes,
    the world counts what it received, and the trajectories are those of a clean run."""
    swarm_cli(
        "run",
        "headon",
        "--transport",
        "inprocess",
        "--out",
        str(tmp_path / "clean"),
        "--quiet",
        timeout_s=180.0,
    )
    ep = endpoint()
    with processes(tmp_path) as procs:
        procs.append(Proc("router", ["-m", "swarm", "router", "--listen", ep], tmp_path))
        world = Proc(
            "world",
            ["-m", "world", "headon", "--connect", ep, "--out", str(tmp_path / "run")],
            tmp_path,
        )
        procs.append(world)
        procs.extend(
            Proc(f"agent{i}", ["-m", "agent", "--connect", ep, "--id", str(i)], tmp_path)
            for i in range(2)
        )
        rng = np.random.default_rng(0)
        with open_session(client_config([ep])) as session:
            world.wait_log("run_started")
            rounds = 0
            while world.popen.poll() is None and rounds < 200:
                _garbage(session, rng)
                rounds += 1
                time.sleep(0.01)  # paces the flood: rounds spread over the whole run
        assert world.popen.wait(timeout=120) == 0, world.log()[-3000:]
    assert rounds >= 5
    a, b = read_record(tmp_path / "run"), read_record(tmp_path / "clean")
    np.testing.assert_allclose(a.pose, b.pose, rtol=0, atol=1e-9)
    assert a.end is not None and a.end["counters"]["decode_errors"] >= rounds


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_launcher_interrupt_stops_every_child(sig: int, tmp_path: Path) -> None:
    """Ctrl-C or SIGTERM to `swarm run` ends every child and still writes the summary."""
    out = tmp_path / "run"
    p = subprocess.Popen(
        [sys.executable, "-m", "swarm", "run", "circle10", "--out", str(out), "--quiet"],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )

    def driving() -> bool:
        """Mid-run: every child is up (a lockstep tick needs every agent's command)."""
        assert p.poll() is None, "swarm run ended before the interrupt"
        path = out / "record.msgpack"
        if not path.exists() or path.stat().st_size < 4096:  # the header is complete
            return False
        return len(read_record(out).tick) >= RUNNING_TICKS

    wait_until(driving, timeout_s=60.0, what=f"{RUNNING_TICKS} ticks of circle10")
    t0 = time.monotonic()
    p.send_signal(sig)
    p.wait(timeout=30)
    assert p.returncode == 130
    assert time.monotonic() - t0 < 8.0  # children get ≤ 2 s each stage, plus the report
    assert (out / "summary.json").exists()
    children = subprocess.run(["pgrep", "-f", str(out)], capture_output=True, text=True)
    assert children.stdout.strip() == ""  # no orphan process left

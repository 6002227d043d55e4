"""A robot obeys only its agent (issue 24), without ``--acl``: real processes over a router.

A stranger (``python -m tests.fakes.spoofer``) publishes robot 1's cmd_vel at 200 Hz — four
times the control rate — with values that would drive it elsewhere (v = −0.2 m/s, ω = 2 rad/s),
from two sources: no attachment, and a well-formed token the world never issued. The world
obeys a robot's commands only with the claim token of its join (swarm.join), so:

* lockstep: the summary and every robot's recorded path are those of the unspoofed run (the
  in-process runner: lockstep over Zenoh reproduces it to 1e-9, test_zenoh_swarm);
* realtime: robot 1 never applies the spoof's values; every spoof is counted and each source
  logged once;
* after robot 1's agent has left, not even its old token moves it.

Count tolerance: the spoofer's publisher is reliable with congestion control BLOCK, on
loopback, and it stops before the world does (``--seconds``) or as soon as the world's token
goes: every put reaches the world while it runs, so the count is exact in the realtime cases;
in lockstep the spoofer runs until the world ends, and the puts in flight then (at most 0.1 s
of them, 20) may arrive after the world stopped counting.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from swarm.metrics import load_summary
from swarm.record import read_record
from tests.faults.harness import wait_listening, write_circle, write_pair
from tests.integration.procs import ENV, Proc, endpoint, processes

pytestmark = pytest.mark.timeout(240)
SPOOF = (-0.2, 2.0)  # (v_mps, omega_radps) the spoofer sends: within the limits, never clamped
HZ = 200.0
CONTROL_HZ = 50.0  # the scenarios' control rate (the default)
IN_FLIGHT = int(HZ * 0.1)  # lockstep: puts that may still be in flight when the world ends
# Summary keys measured on the wall clock or naming the transport: they differ between any two
# runs; every other key (collisions, separation, reached, times to goal, ...) must be equal.
TIMING_KEYS = {
    "transport",
    "wall_time_s",
    "control_step_us",
    "qp_solve_us",
    "e2e_latency_us",
    "late_commands",
    "late_command_share",
}


INPROCESS = ("--transport", "inprocess", "--quiet", "--out")


def _realtime(ep: str, run: Path, *, wait_for: int) -> tuple[str, ...]:
    return ("--realtime", "--wait-for", str(wait_for), "--connect", ep, "--out", str(run))


MIN_SPOOFS = 100  # a lockstep run of 10 sim s lasts ≥ 1.5 s of wall time here: ≥ 300 at 200 Hz


def _router_and_world(
    procs: list[Proc], tmp_path: Path, ep: str, scenario: Path, *args: str
) -> Proc:
    procs.append(Proc("router", ["-m", "swarm", "router", "--listen", ep], tmp_path))
    wait_listening(ep, timeout_s=60.0)  # a loaded machine: the router first
    world = Proc("world", ["-m", "world", str(scenario), *args], tmp_path)
    procs.append(world)
    return world


def _spoofer(tmp_path: Path, ep: str, *args: str) -> tuple[Proc, Path]:
    out = tmp_path / "spoofer.json"
    args = ("--connect", ep, "--robot", "1", "--hz", str(HZ), "--out", str(out), *args)
    return Proc("spoofer", ["-m", "tests.fakes.spoofer", *args], tmp_path), out


def _refusals(world: Proc) -> list[str]:
    return [line for line in world.log().splitlines() if "command refused for robot 1" in line]


def _assert_same(a: object, b: object, where: str) -> None:
    """Equal, floats to 1e-9: lockstep over Zenoh reproduces the in-process run to that, not
    bit for bit (min_barrier_h, from the agents' telemetry, differed by 6e-15 in one run)."""
    if isinstance(a, dict) and isinstance(b, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            _assert_same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert a == pytest.approx(b, rel=0, abs=1e-9), where
    else:
        assert a == b, where


def _spoofed(run: Path) -> int:
    end = read_record(run).end
    assert end is not None
    return int(end["counters"]["spoofed_commands"])


def _sent(out: Path) -> tuple[dict[str, int], float]:
    """How many spoofs the spoofer sent of each source, and its rate in Hz."""
    got = json.loads(out.read_text())["sent"]
    elapsed_s = got.pop("elapsed_ms") * 1e-3
    return got, sum(got.values()) / elapsed_s


def test_lockstep_spoofed_run_is_the_unspoofed_run(tmp_path: Path) -> None:
    scenario = write_circle(tmp_path, n=3, radius_m=1.5, duration_s=10.0)
    ref = subprocess.run(
        [sys.executable, "-m", "swarm", "run", str(scenario), *INPROCESS, str(tmp_path / "ref")],
        env=ENV,
        capture_output=True,
        text=True,
        timeout=180,
        check=False,
    )
    assert ref.returncode == 0, ref.stderr[-3000:]
    ep, run = endpoint(), tmp_path / "run"
    with processes(tmp_path) as procs:
        world = _router_and_world(procs, tmp_path, ep, scenario, "--connect", ep, "--out", str(run))
        spoofer, out = _spoofer(tmp_path, ep, "--seconds", "600")  # until the world is gone
        procs.append(spoofer)
        procs.extend(
            Proc(f"agent{i}", ["-m", "agent", "--connect", ep, "--id", str(i)], tmp_path)
            for i in range(3)
        )
        assert world.popen.wait(timeout=180) == 0, world.log()[-3000:]
        assert spoofer.popen.wait(timeout=30) == 0, spoofer.log()[-3000:]
    a, b = read_record(run), read_record(tmp_path / "ref")
    assert a.pose.shape == b.pose.shape
    np.testing.assert_allclose(a.pose[:, 1], b.pose[:, 1], rtol=0, atol=1e-9)  # robot 1's path
    np.testing.assert_allclose(a.pose, b.pose, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.cmd, b.cmd, rtol=0, atol=1e-9)
    spoofed, ref_summary = load_summary(run), load_summary(tmp_path / "ref")
    assert spoofed.keys() == ref_summary.keys()
    by_source, hz = _sent(out)
    sent, counted = sum(by_source.values()), _spoofed(run)
    # The summary is the unspoofed run's, but for the counts of what was refused (the world's).
    assert spoofed["spoofed_commands"] == spoofed["counters"]["world"]["spoofed_commands"]
    assert spoofed["spoofed_commands"] == spoofed["dropped_messages"] == counted
    for summary in (spoofed, ref_summary):
        summary["counters"]["world"].pop("spoofed_commands")
        del summary["spoofed_commands"], summary["dropped_messages"]
    for key in spoofed.keys() - TIMING_KEYS:
        _assert_same(spoofed[key], ref_summary[key], key)
    print(f"\nlockstep: {sent} spoofs at {hz:.0f} Hz, {counted} counted, {len(a.tick)} ticks")
    # A stream at over twice the control rate, for the whole run (a lockstep world may tick
    # faster than the spoofer sends: its rate is the machine's, not 50 Hz).
    assert hz > 2 * CONTROL_HZ and sent >= MIN_SPOOFS
    assert sent - IN_FLIGHT <= counted <= sent
    assert len(_refusals(world)) == 2  # one line per source: no token, the wrong token


def test_realtime_robot_never_applies_a_spoof_and_every_spoof_is_counted(tmp_path: Path) -> None:
    scenario = write_circle(tmp_path, n=3, radius_m=1.5, duration_s=10.0)
    ep, run = endpoint(), tmp_path / "run"
    with processes(tmp_path) as procs:
        world = _router_and_world(procs, tmp_path, ep, scenario, *_realtime(ep, run, wait_for=3))
        procs.extend(
            Proc(f"agent{i}", ["-m", "agent", "--connect", ep, "--id", str(i)], tmp_path)
            for i in range(3)
        )
        world.wait_log("event run_started", timeout_s=60.0)
        spoofer, out = _spoofer(tmp_path, ep, "--seconds", "4")
        procs.append(spoofer)
        assert spoofer.popen.wait(timeout=60) == 0, spoofer.log()[-3000:]
        assert world.popen.wait(timeout=60) == 0, world.log()[-3000:]
    record = read_record(run)
    applied = record.applied[:, 1]  # what the world integrated for robot 1, tick by tick
    followed = np.isclose(applied[:, 0], SPOOF[0]) & np.isclose(applied[:, 1], SPOOF[1])
    assert not followed.any()
    assert np.isfinite(applied[:, 0]).sum() > 0.9 * len(record.tick)  # its agent drove it
    sent, hz = _sent(out)
    counted = _spoofed(run)
    print(f"\nrealtime: sent {sent} at {hz:.0f} Hz, counted {counted}")
    assert hz > 2 * CONTROL_HZ and min(sent.values()) > 100  # two sources in turn, 4 s
    assert counted == sum(sent.values())
    lines = _refusals(world)
    assert len(lines) == 2, lines
    assert any("no claim token" in line for line in lines)
    assert load_summary(run)["collisions"] == 0


def test_after_its_agent_left_not_even_the_old_token_moves_the_robot(tmp_path: Path) -> None:
    scenario = write_pair(tmp_path, duration_s=10.0)
    ep, run = endpoint(), tmp_path / "run"
    with processes(tmp_path) as procs:
        world = _router_and_world(procs, tmp_path, ep, scenario, *_realtime(ep, run, wait_for=0))
        world.wait_log("event run_started", timeout_s=60.0)
        # joins robot 1, drives it 1.5 s with its token, leaves, then spoofs (with that token too)
        spoofer, out = _spoofer(tmp_path, ep, "--claim-s", "1.5", "--seconds", "2")
        procs.append(spoofer)
        assert spoofer.popen.wait(timeout=60) == 0, spoofer.log()[-3000:]
        assert world.popen.wait(timeout=60) == 0, world.log()[-3000:]
    record = read_record(run)
    (left,) = [e["tick"] for e in record.events if e["type"] == "agent_left" and e["robot"] == 1]
    (joined,) = [
        e["tick"] for e in record.events if e["type"] == "agent_joined" and e["robot"] == 1
    ]
    xy = record.pose[:, 1, :2]
    assert np.linalg.norm(xy[left] - xy[joined]) > 0.1  # its agent drove it: obeyed
    after = xy[left + 1 :]  # the world drops its command on the leave: at rest from the next tick
    np.testing.assert_array_equal(after, np.broadcast_to(after[0], after.shape))
    assert not np.isfinite(record.cmd[left + 1 :, 1, 0]).any()  # no command taken after it
    sent, hz = _sent(out)
    print(f"\nafter the leave: sent {sent} at {hz:.0f} Hz, counted {_spoofed(run)}")
    assert set(sent) == {"none", "wrong", "old"} and min(sent.values()) > 50
    assert _spoofed(run) == sum(sent.values())
    lines = _refusals(world)
    assert len(lines) == 3, lines  # no token, the wrong token, the old token: once each

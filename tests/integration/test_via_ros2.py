"""The simulator as ROS 2 robots: ``swarm run SCENARIO --via-ros2`` (world → ``world.ros2`` →
one rclpy ``swarm hw`` per robot → unchanged agents) against the same scenario run directly in
realtime, on real rclpy over FastDDS (the ``ros2`` extra).

Every ROS 2 run has a domain of its own, discovery on localhost (``ros_env``).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from swarm.app.launcher import VIA_ROS2_START_S
from swarm.scenario import load_scenario
from tests.integration.test_hw_rclpy import ros_env

pytest.importorskip("rclpy", reason="the ros2 extra (pip install 'safeswarm[ros2]') is absent")
pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]

# The ROS 2 chain adds one hop each way (DDS, ~ms) to the direct realtime loop: the robots'
# arrival times may move by a few control periods, not by a second (issue 20's bound). The
# circle once resolved its exact swap differently through the chain (27.08, 27.56 s against
# 24.44 s): the adapters counted ticks per robot, and agents pick neighbours' Peers by tick
# (docs/decisions.md, "The circle through ROS 2").
MAKESPAN_TOL_S = 1.0
# A chain of 12 realtime processes on 2 cores sometimes falls behind: the world then refuses
# commands as stale (swarm.staleness; the commands carry the tick they answer through ROS 2, so
# this is the whole loop's age) and the swap resolves another way (measured: 24.44 s with 0
# stale commands as directly, 25.26 s with 20; stalls brake a robot for several ticks in a row).
# Such a run says the machine was busy, not that the chain is wrong: it is run again (twice),
# and if every try is stale the makespan may be late by the time the world held robots (held_s).
CLEAN_TRIES = 3
# Per-adapter clocks would put robot 1's trajectory 3 s late. On one time base, with one tick per
# instant, six realtime headon runs through ROS 2 (3 together, 3 with robot 1's adapter 3 s
# late) arrived within 0.04 s of each other and kept 0.6384–0.6387 m: 10 control periods of
# arrival and issue 20's 1 cm of separation leave room for a machine that is not idle.
ARRIVAL_TOL_S = 0.2
MIN_SEPARATION_TOL_M = 0.01


def _run(tmp_path: Path, scenario: str, name: str, *flags: str) -> dict[str, Any]:
    out = tmp_path / name
    run = subprocess.run(
        [sys.executable, "-m", "swarm", "run", scenario, "--quiet", "--out", str(out), *flags],
        capture_output=True,
        text=True,
        timeout=240,
        env=ros_env(),
        check=False,
    )
    assert run.returncode == 0, f"{run.stdout[-2000:]}\n{run.stderr[-2000:]}"
    summary: dict[str, Any] = json.loads((out / "summary.json").read_text())
    return summary


def _clean_run(tmp_path: Path, scenario: str, name: str, *flags: str) -> dict[str, Any]:
    """A run through ROS 2 in which the world refused no command as stale (CLEAN_TRIES)."""
    return _clean(_busy_run(tmp_path, scenario, name, *flags), scenario)


def _clean(summary: dict[str, Any], scenario: str) -> dict[str, Any]:
    if summary["stale_commands"]:
        raise AssertionError(
            f"{scenario} via ROS 2: {CLEAN_TRIES} runs, each with commands refused as stale "
            f"(the last: {summary['stale_commands']}): the chain does not keep up on this machine"
        )
    return summary


def _busy_run(tmp_path: Path, scenario: str, name: str, *flags: str) -> dict[str, Any]:
    """The first run through ROS 2 with no stale command in CLEAN_TRIES, else the last one."""
    for attempt in range(CLEAN_TRIES):
        summary = _run(tmp_path, scenario, f"{name}-{attempt}", *flags)
        if summary["stale_commands"] == 0:
            break
    return summary


def held_s(summary: dict[str, Any], scenario: str) -> float:
    """How much later a run whose world refused stale commands may end: each refused command
    holds its robot braking for a tick, and the robot then needs about as long again to regain
    its speed; the robots' holds are spread over the run, so their mean is what the makespan
    sees (measured at load 8–10: 137–1056 stale commands, 1.1–7.7 s late)."""
    control_hz = load_scenario(scenario).timing.control_hz
    return 2.0 * summary["stale_commands"] / summary["robots"] / control_hz


@pytest.fixture(scope="module")
def headon_via_ros2(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """headon through ROS 2 with every adapter started together, run once for the module:
    both tests below need it, and each run is a realtime chain of 30 s."""
    return _busy_run(tmp_path_factory.mktemp("headon"), "headon", "together", "--via-ros2")


@pytest.mark.parametrize("scenario", ["headon", "circle"])
def test_through_ros2_as_directly(
    tmp_path: Path, scenario: str, request: pytest.FixtureRequest
) -> None:
    """0 collisions, all reached, and the makespan within 1 s of a direct realtime run's (the
    chain's trajectories start at VIA_ROS2_START_S of sim time, which its makespan counts),
    plus the held time (held_s) where no try of CLEAN_TRIES kept up."""
    direct = _run(tmp_path, scenario, "direct", "--realtime")
    if scenario == "headon":
        ros2 = request.getfixturevalue("headon_via_ros2")
    else:
        ros2 = _busy_run(tmp_path, scenario, "ros2", "--via-ros2")
    n = direct["robots"]
    shifted_s = ros2["makespan_s"] - VIA_ROS2_START_S
    print(
        f"\n{scenario}: makespan direct {direct['makespan_s']:.2f} s, via ROS 2 {shifted_s:.2f} s "
        f"(+{VIA_ROS2_START_S:g} s lead); min separation {direct['min_separation_m']:.3f} / "
        f"{ros2['min_separation_m']:.3f} m; control step p50 "
        f"{ros2['control_step_us']['p50']} µs"
    )
    for s in (direct, ros2):
        assert s["collisions"] == 0 and s["reached"] == n, s
    # A clean run holds issue 20's 1 s; a machine too busy for the chain in every try leaves
    # the held time on top, and says so.
    held = held_s(ros2, scenario)
    if held:
        print(f"busy machine: {ros2['stale_commands']} stale commands, +{held:.2f} s")
    assert abs(shifted_s - direct["makespan_s"]) <= MAKESPAN_TOL_S + held
    assert ros2["control_step_us"]["p50"] is not None  # the agents' telemetry reached the record


def test_adapters_started_3_s_apart_behave_as_started_together(
    tmp_path: Path, headon_via_ros2: dict[str, Any]
) -> None:
    """headon through ROS 2 with robot 1's adapter (and agent) started 3 s after robot 0's: on
    one time base (ROS time, here the sim clock) the run is the same as with both together.
    Each robot's arrival within ARRIVAL_TOL_S (per-adapter clocks put robot 1's 3 s late) and
    the minimum separation within MIN_SEPARATION_TOL_M."""
    together = _clean(headon_via_ros2, "headon")
    apart = _clean_run(tmp_path, "headon", "apart", "--via-ros2", "--via-ros2-stagger-s", "3")
    print(
        f"\nheadon via ROS 2: min separation together {together['min_separation_m']:.4f} m, "
        f"3 s apart {apart['min_separation_m']:.4f} m; makespan {together['makespan_s']:.2f} / "
        f"{apart['makespan_s']:.2f} s"
    )
    for s in (together, apart):
        assert s["collisions"] == 0 and s["reached"] == 2, s
    for a, b in zip(apart["time_to_goal_s"], together["time_to_goal_s"], strict=True):
        assert abs(a - b) <= ARRIVAL_TOL_S
    assert abs(apart["min_separation_m"] - together["min_separation_m"]) <= MIN_SEPARATION_TOL_M

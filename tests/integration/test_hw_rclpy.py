"""The hardware adapter's rclpy backend against a real ROS 2 node (the ``ros2`` extra: rclpy over
FastDDS): ``swarm hw --backend rclpy`` between a Burger stand-in (``tests.fakes.ros_burger``)
and a real agent; and what it says when the robot cannot be found.

Each test runs its ROS 2 processes on a domain of its own, discovery kept on this host
(:func:`ros_env`), so that parallel test runs do not hear each other.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import pytest

from swarm.scenario import load_scenario
from tests.integration.procs import ENV, Proc, endpoint, processes, wait_until
from tests.integration.test_hw_e2e import _check_stops, _records

pytest.importorskip("rclpy", reason="the ros2 extra (pip install 'safeswarm[ros2]') is absent")
pytestmark = pytest.mark.timeout(90)

_domains = itertools.count()


def ros_env(domain_id: int | None = None) -> dict[str, str]:
    """The environment of a test's ROS 2 processes: a domain no other test (of this or a
    parallel run) uses, discovery on localhost only."""
    if domain_id is None:
        domain_id = 1 + (os.getpid() * 7 + next(_domains)) % 200
    return {
        **ENV,
        "ROS_DOMAIN_ID": str(domain_id),
        # (ROS_LOCALHOST_ONLY is deprecated in Jazzy and, set, overrides this)
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    }


def _hw(ep: str, *extra: str) -> list[str]:
    return ["-m", "hw_adapter", "--backend", "rclpy", "--id", "0", "--connect", ep, *extra]


def _ready(proc: Proc) -> dict[str, Any]:
    line = next(ln for ln in proc.log().splitlines() if '"event": "ready"' in ln)
    return json.loads(line[line.index("{") :])


def test_agent_drives_a_ros2_burger_through_rclpy(tmp_path: Path) -> None:
    """Brake on the Burger stand-in: ready names the real RMW, topics, domain and QoS; the
    robot stops ≥ r + margin from the obstacle; SIGSTOP → watchdog zero, SIGKILL → zero."""
    ep, out, env = endpoint(), tmp_path / "robot.jsonl", ros_env()
    scenario = load_scenario("brake")
    start = scenario.robots[0].start
    obstacle = scenario.obstacles[0]
    assert obstacle.center_m is not None and start.theta_rad == 0.0
    # The Burger's odometry starts at its origin: the scenario's start is that origin.
    ox, oy = obstacle.center_m[0] - start.x_m, obstacle.center_m[1] - start.y_m
    with processes(tmp_path) as procs:
        procs.append(Proc("router", ["-m", "swarm", "router", "--listen", ep], tmp_path))
        burger = ["-m", "tests.fakes.ros_burger", "--out", str(out)]  # base_scan 3.2 cm back
        burger += ["--obstacle", str(ox), str(oy), str(obstacle.radius_m)]
        procs.append(Proc("burger", burger, tmp_path, env=env))
        adapter = Proc("hw", _hw(ep, "--scenario", "brake"), tmp_path, env=env)
        procs.append(adapter)
        adapter.wait_log('"event": "ready"', timeout_s=30.0)
        ros = _ready(adapter)["ros"]
        assert ros["rmw"] == "rmw_fastrtps_cpp" and ros["domain"] == int(env["ROS_DOMAIN_ID"])
        assert ros["node"] == "/safeswarm_hw_0"
        assert ros["topics"] == {"scan": "/scan", "odom": "/odom", "cmd_vel": "/cmd_vel"}
        assert ros["qos"]["scan"].startswith("best_effort")
        frames = _ready(adapter)["frames"]
        assert frames == {"odom": "odom", "odom_child": "base_footprint", "scan": "base_scan"}
        agent = Proc("agent", ["-m", "agent", "--id", "0", "--connect", ep], tmp_path)
        procs.append(agent)
        agent.wait_log("driving robot 0 of brake in mode brake (realtime)")
        t_agent = time.monotonic()

        def stopped() -> dict[str, Any] | None:
            poses = [r for r in _records(out) if r["kind"] == "pose"]
            if len(poses) < 10:
                return None
            last = poses[-1]
            recent = [r for r in poses if r["t"] > last["t"] - 1.0]
            still = max(math.hypot(r["x"] - last["x"], r["y"] - last["y"]) for r in recent)
            return last if last["x"] > 1.5 and still < 0.003 else None

        wait_until(stopped, timeout_s=45.0, what="the Burger to stop", procs=procs)
        poses = [r for r in _records(out) if r["kind"] == "pose"]
        centre_m = min(math.hypot(r["x"] - ox, r["y"] - oy) for r in poses)
        surface_m = centre_m - obstacle.radius_m
        print(f"\nrclpy brake: centre {surface_m:.4f} m from the obstacle's surface at the closest")
        # r + margin = 0.20 m; 1 cm of slack for the realtime loop (odometry → agent → adapter →
        # robot latency); without the laser's mount applied it is 0.168 m (issue 20)
        assert surface_m > scenario.robot.radius_m + scenario.robot.safety_margin_m - 0.01
        cmds = [r for r in _records(out) if r["kind"] == "cmd"]
        assert cmds and all(r["frame"] == "base_link" for r in cmds)
        _check_stops(agent, adapter, out, t_agent=t_agent)
        assert adapter.stop() == 0
    line = next(ln for ln in adapter.log().splitlines() if '"event": "stopped"' in ln)
    stats = json.loads(line[line.index("{") :])
    assert stats["mapping_errors"] == 0 and stats["decode_errors"] == 0
    assert stats["watchdog_stops"] == 1 and stats["liveliness_stops"] == 1


@pytest.mark.parametrize(
    ("case", "burger_args", "hw_args", "expect"),
    [
        ("best-effort odometry", ["--odom-qos", "best_effort"], [], None),
        ("wrong namespace", [], ["--ros-namespace", "tb9"], "/tb9/odom"),
        ("wrong domain", [], ["--domain-id", "231"], "domain 231"),
    ],
)
def test_a_robot_not_found_is_named_within_3_s(
    tmp_path: Path, case: str, burger_args: list[str], hw_args: list[str], expect: str | None
) -> None:
    """Best-effort odometry works; a wrong namespace or domain gives a warning within 3 s that
    names the topic, domain, namespace and QoS, and no ready (no join answered)."""
    ep, env = endpoint(), ros_env()
    with processes(tmp_path) as procs:
        procs.append(Proc("router", ["-m", "swarm", "router", "--listen", ep], tmp_path))
        burger = ["-m", "tests.fakes.ros_burger", "--out", str(tmp_path / "r.jsonl")]
        procs.append(Proc("burger", [*burger, *burger_args], tmp_path, env=env))
        adapter = Proc("hw", _hw(ep, *hw_args), tmp_path, env=env)
        procs.append(adapter)
        adapter.wait_log("rclpy", timeout_s=20.0)  # the first log line: rclpy is up
        if expect is None:
            adapter.wait_log('"event": "ready"', timeout_s=20.0)
            return
        adapter.wait_log("no odom yet", timeout_s=20.0)
        (t_start,) = adapter.log_times(r"rclpy node")
        (t_warn,) = adapter.log_times(r"no odom yet")[:1]
        warning = next(ln for ln in adapter.log().splitlines() if "no odom yet" in ln)
        print(f"\n{case}: {t_warn - t_start:.2f} s after start: {warning}")
        assert t_warn - t_start <= 3.0
        assert expect in warning and "best_effort" in warning and "namespace" in warning
        assert '"event": "ready"' not in adapter.log()


def test_a_person_walking_in_never_touches_the_burger(tmp_path: Path) -> None:
    """Brake on the Burger (base_scan 3.2 cm behind base_link): a person (a 0.2 m disc) walks
    at the robot along its line at 0.1 m/s for 14 s; the robot stops and backs off, and
    never touches them."""
    ep, out, env = endpoint(), tmp_path / "robot.jsonl", ros_env()
    person_r_m, robot_r_m = 0.2, load_scenario("brake").robot.radius_m
    with processes(tmp_path) as procs:
        procs.append(Proc("router", ["-m", "swarm", "router", "--listen", ep], tmp_path))
        burger = ["-m", "tests.fakes.ros_burger", "--out", str(out)]
        burger += ["--walker", "1.6", "0.0", str(person_r_m), "--walk", "-0.1", "0.0", "14.0"]
        procs.append(Proc("burger", burger, tmp_path, env=env))
        adapter = Proc("hw", _hw(ep, "--scenario", "brake"), tmp_path, env=env)
        procs.append(adapter)
        adapter.wait_log('"event": "ready"', timeout_s=30.0)
        procs.append(Proc("agent", ["-m", "agent", "--id", "0", "--connect", ep], tmp_path))

        def walked() -> bool:
            rows = [r for r in _records(out) if r["kind"] == "walker"]
            return len(rows) > 1 and rows[-1]["px"] <= 1.6 - 0.1 * 14.0 + 1e-9

        wait_until(walked, timeout_s=60.0, what="the person to finish walking", procs=procs)
        time.sleep(1.0)  # the subject: a second standing still in front of the robot
    rows = [r for r in _records(out) if r["kind"] == "walker"]
    gap_m = min(math.hypot(r["x"] - r["px"], r["y"] - r["py"]) for r in rows)
    clearance_m = gap_m - person_r_m - robot_r_m
    backed_m = max(r["x"] for r in rows) - rows[-1]["x"]
    print(f"\nperson at 0.1 m/s: min clearance {clearance_m:.4f} m, robot backed {backed_m:.3f} m")
    assert clearance_m > 0.0, "the person touched the robot"
    assert backed_m > 0.3  # it backed away, not only stopped

"""The hardware adapter end to end, with no ROS installed.

A fake TurtleBot (``python -m tests.fakes.turtlebot``: an rmw_zenoh robot behind a Zenoh router
standing in for ``rmw_zenohd``, see its docstring) logs every command it receives and the pose
it integrates from them.

Between it and a real ``python -m agent`` process: ``python -m hw_adapter --backend
rmw_zenoh`` serving ``world/join`` with the shipped ``brake`` scenario.
"""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh

from hw_adapter import mapping
from hw_adapter.mapping import MappingConfig, velocity_from_cdr
from hw_adapter.node import HwNode, HwNodeConfig
from swarm.join import token_attachment
from swarm.keys import Keys
from swarm.messages import Assignment, Cmd, JoinRequest, Odom, Scan
from swarm.scenario import load_scenario
from swarm.session import client_config, open_session, router_config
from tests.fakes.ros import STAMP_NS, laser_scan, odometry
from tests.fakes.turtlebot import CMD_KEY, ODOM_KEY, SCAN_KEY, attachment
from tests.integration.procs import ENV, Proc, endpoint, processes, wait_until

pytestmark = pytest.mark.timeout(60)

ROBOT_RADIUS_M = 0.15  # the brake scenario's robot (a Burger)
OBSTACLE_RADIUS_M = 0.2
ODOM_START = (1.0, -0.5, 0.3)  # where the fake robot's odometry frame says it starts


# ------------------------------------------------------------------------------------------------
# Helpers


def _records(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    lines = path.read_text().splitlines()
    out = []
    for line in lines:
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:  # a line being written
            break
    return out


def _world_from_odom(x: float, y: float) -> tuple[float, float]:
    """The brake scenario's world frame from the fake robot's odometry frame (the oracle of the
    adapter's relative-pose mapping): the odometry start is the scenario start (−2, 0, 0)."""
    x0, y0, th0 = ODOM_START
    dx, dy = x - x0, y - y0
    c, s = math.cos(th0), math.sin(th0)
    return -2.0 + c * dx + s * dy, -s * dx + c * dy


def _odom_from_world(x: float, y: float) -> tuple[float, float]:
    x0, y0, th0 = ODOM_START
    c, s = math.cos(th0), math.sin(th0)
    dx, dy = x + 2.0, y
    return x0 + c * dx - s * dy, y0 + s * dx + c * dy


# ------------------------------------------------------------------------------------------------
# Tests


def test_agent_drives_the_fake_turtlebot_and_the_watchdog_stops_it(tmp_path: Path) -> None:
    """Brake scenario on the fake robot: it stops before the obstacle; after SIGKILL of the
    agent, the adapter's watchdog sends a zero command within 0.5 s of the last command."""
    swarm_ep, ros_ep = endpoint(), endpoint()
    out = tmp_path / "robot.jsonl"
    scenario = load_scenario("brake")
    assert scenario.obstacles[0].center_m is not None  # static
    (obs_x, obs_y), obs_r = scenario.obstacles[0].center_m, scenario.obstacles[0].radius_m
    assert (obs_r, scenario.robot.radius_m) == (OBSTACLE_RADIUS_M, ROBOT_RADIUS_M)
    ox, oy = _odom_from_world(obs_x, obs_y)
    time.monotonic()
    with processes(tmp_path) as procs:
        procs.append(Proc("router", ["-m", "swarm", "router", "--listen", swarm_ep], tmp_path))
        procs.append(Proc("rmw_zenohd", ["-m", "swarm", "router", "--listen", ros_ep], tmp_path))
        robot = Proc(
            "robot",
            [
                "-m",
                "tests.fakes.turtlebot",
                "--connect",
                ros_ep,
                "--out",
                str(out),
                "--start",
                *map(str, ODOM_START),
                "--obstacle",
                str(ox),
                str(oy),
                str(obs_r),
            ],
            tmp_path,
        )
        procs.append(robot)
        adapter = Proc(
            "hw",
            [
                "-m",
                "hw_adapter",
                "--backend",
                "rmw_zenoh",
                "--id",
                "0",
                "--connect",
                swarm_ep,
                "--ros-connect",
                ros_ep,
                "--scenario",
                "brake",
                "--scan-x-m",
                "0",  # the fake robot casts its scan from base_link
            ],
            tmp_path,
        )
        procs.append(adapter)
        adapter.wait_log('"event": "ready"')

        # The ROS graph sees the adapter (what `ros2 node list` / `ros2 topic list` read).
        with open_session(client_config([ros_ep])) as s:
            tokens = [str(r.ok.key_expr) for r in s.liveliness().get("@ros2_lv/0/**") if r.ok]
        kinds = sorted(tok.split("/")[5] for tok in tokens)
        assert kinds == ["MP", "MS", "MS", "NN"], tokens
        assert any(tok.endswith("/NN/%/%/safeswarm_hw_0") for tok in tokens)
        assert any(f"/MP/%/%/safeswarm_hw_0/%cmd_vel/{CMD_KEY.split('/', 2)[2]}/" in tok
                   for tok in tokens)  # fmt: skip

        agent = Proc("agent", ["-m", "agent", "--id", "0", "--connect", swarm_ep], tmp_path)
        procs.append(agent)
        agent.wait_log("driving robot 0 of brake in mode brake (realtime)")
        t_agent = time.monotonic()

        def stopped() -> dict[str, Any] | None:
            poses = [r for r in _records(out) if r["kind"] == "pose"]
            if len(poses) < 20:
                return None
            last = poses[-1]
            x, _ = _world_from_odom(last["x"], last["y"])
            recent = [r for r in poses if r["t"] > last["t"] - 1.0]
            still = max(math.hypot(r["x"] - last["x"], r["y"] - last["y"]) for r in recent)
            return last if x > -0.5 and still < 0.003 else None

        final = wait_until(
            stopped, timeout_s=45.0, what="the robot to stop before the obstacle", procs=procs
        )
        t_stopped = time.monotonic()
        poses = [r for r in _records(out) if r["kind"] == "pose"]
        dist = min(
            math.hypot(*np.subtract(_world_from_odom(r["x"], r["y"]), (obs_x, obs_y)))
            for r in poses
        )
        clearance_m = dist - obs_r - ROBOT_RADIUS_M
        fx, fy = _world_from_odom(final["x"], final["y"])
        print(
            f"\nstopped at world ({fx:.3f}, {fy:.3f}), min surface clearance {clearance_m:.3f} m, "
            f"{t_stopped - t_agent:.1f} s after the agent joined"
        )
        assert clearance_m > 0.0, "the robot touched the obstacle"
        # the brake scenario's target: centre ≥ r + margin from the surface (2 cm of slack for
        # the realtime loop: odometry → agent → adapter → robot latency)
        assert clearance_m > scenario.robot.safety_margin_m - 0.02
        assert abs(fy) < 0.05  # it drove along the scenario's line, in the scenario's frame
        cmds = [r for r in _records(out) if r["kind"] == "cmd"]
        assert cmds and all(r["attachment_ok"] for r in cmds)
        assert max(abs(r["v"]) for r in cmds) <= scenario.robot.v_max_mps + 1e-12

        _check_stops(agent, adapter, out, t_agent=t_agent)
        assert adapter.stop() == 0
    log_text = adapter.log_path.read_text()
    line = next(ln for ln in log_text.splitlines() if '"event": "stopped"' in ln)
    stats = json.loads(line[line.index("{") :])
    print(f"adapter counters: {stats}")
    assert stats["decode_errors"] == 0 and stats["mapping_errors"] == 0
    # One watchdog stop is the SIGSTOP's (timed in _check_stops); a loaded machine can starve the
    # agent past the watchdog once more while it drives (a CI run at load 9: 2), which is the
    # watchdog doing its job. The liveliness stop is the SIGKILL's, and only it.
    assert stats["watchdog_stops"] >= 1 and stats["liveliness_stops"] == 1
    assert stats["joins"] == 1


def _check_stops(agent: Proc, adapter: Proc, out: Path, *, t_agent: float) -> None:
    """The two ways a robot stops when its agent does: SIGSTOP (the agent is frozen, its token
    stays) → the watchdog's zero within 0.5 s of the last command; then, resumed and killed
    (SIGKILL: its token goes) → a zero at the robot within 0.1 s of the kill."""

    def cmds_after(t: float) -> list[dict[str, Any]]:
        return [r for r in _records(out) if r["kind"] == "cmd" and r["t"] > t]

    agent.signal(signal.SIGSTOP)
    t_freeze = time.monotonic()
    adapter.wait_log('"event": "watchdog_stop"', timeout_s=5.0)
    wait_until(
        lambda: any((r["v"], r["w"]) == (0.0, 0.0) for r in cmds_after(t_freeze)),
        timeout_s=5.0,
        what="the watchdog's zero command",
    )
    before = [r for r in _records(out) if r["kind"] == "cmd" and r["t"] <= t_freeze]
    zero = next(r for r in cmds_after(t_freeze) if (r["v"], r["w"]) == (0.0, 0.0))
    agent_cmds = [r for r in _records(out) if r["kind"] == "cmd" and r["t"] < zero["t"]]
    gap_s = zero["t"] - agent_cmds[-1]["t"]
    print(
        f"SIGSTOP: watchdog zero {gap_s * 1e3:.1f} ms after the agent's last command reached the "
        f"robot ({len(before)} agent commands in {t_freeze - t_agent:.1f} s)"
    )
    assert gap_s < 0.5

    agent.signal(signal.SIGCONT)
    t_thaw = time.monotonic()
    wait_until(lambda: len(cmds_after(t_thaw)) >= 10, timeout_s=10.0, what="the agent to resume")
    agent.signal(signal.SIGKILL)
    t_kill = time.monotonic()
    adapter.wait_log('"event": "liveliness_stop"', timeout_s=5.0)
    wait_until(lambda: cmds_after(t_kill), timeout_s=5.0, what="the liveliness zero command")
    time.sleep(0.3)  # anything later would come after it
    last = cmds_after(t_kill)[-1]
    delay_s = last["t"] - t_kill
    print(f"SIGKILL: zero command at the robot {delay_s * 1e3:.1f} ms after the kill")
    assert (last["v"], last["w"]) == (0.0, 0.0)
    assert delay_s <= 0.1


def _alive(session: zenoh.Session, keys: Keys, *, at_least: int = 1) -> list[str]:
    """The hw and world liveliness tokens present on the swarm side ([] while fewer than
    ``at_least``)."""
    found = []
    for role in ("hw", "world"):
        replies = session.liveliness().get(keys.alive(role, "*"))
        found += [str(r.ok.key_expr) for r in replies if r.ok is not None]
    return sorted(found) if len(found) >= at_least else []


def _matched(pub: zenoh.Publisher) -> Callable[[], bool]:
    """Whether a subscriber matches ``pub`` (its interest has reached this session)."""
    return lambda: pub.matching_status.matching


def _in_process_adapter(
    *, swarm_ep: str, ros_ep: str, scenario: str | None
) -> tuple[HwNode, threading.Event, threading.Thread]:
    config = HwNodeConfig(
        robot_id=0,
        swarm_session=client_config([swarm_ep]),
        ros_session=client_config([ros_ep]),
        scenario=load_scenario(scenario) if scenario else None,
        mapping=MappingConfig(scan_x_m=0.0),  # the tests' scans come from base_link
    )
    node, stop = HwNode(config), threading.Event()
    thread = threading.Thread(target=node.run, args=(stop,), daemon=True)
    thread.start()
    return node, stop, thread


def test_join_tokens_clamp_and_watchdog_in_process(caplog: pytest.LogCaptureFixture) -> None:
    """The adapter answers world/join only for its robot, declares alive/hw/0 and alive/world/0,
    forwards commands clamped and, 0.5 s after the last one, sends a zero; it obeys only the
    commands that carry the join's claim token, and logs the refused source once."""
    caplog.set_level(logging.WARNING, logger="hw_adapter")
    swarm_ep, ros_ep = endpoint(), endpoint()
    keys = Keys()
    with (
        open_session(router_config([swarm_ep])) as sw,
        open_session(router_config([ros_ep])) as ros,
    ):
        got: list[tuple[float, float, float]] = []

        def on_cmd(sample: zenoh.Sample) -> None:
            v, w = velocity_from_cdr(sample.payload.to_bytes(), "twist_stamped")
            got.append((time.monotonic(), v, w))

        ros.declare_subscriber(CMD_KEY, on_cmd)
        node, stop, thread = _in_process_adapter(swarm_ep=swarm_ep, ros_ep=ros_ep, scenario="brake")
        feeding = threading.Thread(target=_feed_robot, args=(ros, stop), daemon=True)
        feeding.start()
        try:
            alive = wait_until(
                lambda: _alive(sw, keys, at_least=2),
                timeout_s=10.0,
                what="alive/hw and alive/world",
            )
            assert alive == [keys.alive("hw", 0), keys.alive("world", 0)]

            def ask(want: int | None) -> list[Assignment]:
                req = JoinRequest(want_id=want, name="test").encode()
                return [
                    Assignment.decode(r.ok.payload.to_bytes())
                    for r in sw.get(keys.join, payload=req, timeout=1.0)
                    if r.ok is not None
                ]

            assert ask(1) == []  # another robot's: silent
            (a,) = ask(0)
            # t_s is ROS time: the trajectory starts start_delay_s (1 s) after the odometry's stamp
            assert a.ok and a.id == 0 and a.clock == "realtime"
            assert a.t0_s == pytest.approx(STAMP_NS / 1e9 + 1.0)
            assert a.scenario["robots"][0]["start"] == {"x_m": -2.0, "y_m": 0.0, "theta_rad": 0.0}
            assert a.scenario["mode"] == "brake"
            (b,) = ask(0)  # claimed and not yet driven: refused
            assert not b.ok and "driven" in b.error
            assert ask(None) == []

            pub = sw.declare_publisher(keys.cmd_vel(0))
            wait_until(_matched(pub), timeout_s=5.0, what="the adapter's cmd_vel subscriber")
            claim = token_attachment(a.token)  # what an agent carries with every command
            for i in range(25):
                t_s = STAMP_NS / 1e9 + 0.02 * i  # on the robot's clock, as an agent stamps them
                cmd = Cmd(t_s=t_s, tick=i, v_mps=1.0, omega_radps=-4.0).encode()
                pub.put(cmd, attachment=claim)
                pub.put(cmd)  # no token (any Zenoh client): refused and counted
                time.sleep(0.02)  # the subject: commands at 50 Hz, as an agent sends them
            t_last = time.monotonic()
            time.sleep(0.8)  # the subject: silence, so that the 0.5 s watchdog fires (once)
            assert len(got) >= 20
            sent = [g for g in got if g[0] <= t_last + 0.05]
            assert all((v, w) == (0.22, -2.84) for _, v, w in sent)  # clamped to the Burger
            stops = [g for g in got if g[0] > t_last + 0.05]
            assert [(v, w) for _, v, w in stops] == [(0.0, 0.0)]
            delay_s = stops[0][0] - sent[-1][0]
            print(f"\nin-process watchdog: zero {delay_s * 1e3:.1f} ms after the last command")
            assert 0.4 < delay_s < 0.5
            assert node.counters["watchdog_stops"] == 1 and node.traffic["cmds"] == 25
            assert node.counters["commanded_excess"] == 25  # every accepted one beyond the Burger
            assert node.counters["spoofed_commands"] == 25
            refused = [r for r in caplog.records if "command refused for robot 0" in r.message]
            assert len(refused) == 1 and "no claim token" in refused[0].message
        finally:
            stop.set()
            thread.join(5.0)
            feeding.join(5.0)
        assert not thread.is_alive()


def _feed_robot(ros: zenoh.Session, stop: threading.Event) -> None:
    """A robot's /odom and /scan at 20 Hz, all stamped STAMP_NS, until ``stop``: the adapter
    serves the join only once its robot's messages flow."""
    pub_odom, pub_scan = ros.declare_publisher(ODOM_KEY), ros.declare_publisher(SCAN_KEY)
    odom = mapping.encode_cdr(odometry(x=1.0, y=2.0, yaw=0.5), mapping.ODOMETRY)
    scan = mapping.encode_cdr(laser_scan([1.0, 2.0]), mapping.LASER_SCAN)
    seq = 0
    while not stop.wait(0.05):
        seq += 1
        pub_odom.put(odom, attachment=attachment(seq, bytes(16)))
        pub_scan.put(scan, attachment=attachment(seq, bytes(16)))


def test_without_a_scenario_the_adapter_serves_no_join() -> None:
    swarm_ep, ros_ep = endpoint(), endpoint()
    keys = Keys()
    with open_session(router_config([swarm_ep])) as sw, open_session(router_config([ros_ep])):
        _, stop, thread = _in_process_adapter(swarm_ep=swarm_ep, ros_ep=ros_ep, scenario=None)
        try:
            alive = wait_until(lambda: _alive(sw, keys), timeout_s=10.0, what="alive/hw/0")
            assert alive == [keys.alive("hw", 0)]
            req = JoinRequest(want_id=0, name="test").encode()
            assert [r for r in sw.get(keys.join, payload=req, timeout=0.5) if r.ok] == []
        finally:
            stop.set()
            thread.join(5.0)


def test_odom_and_scan_reach_the_swarm_keys() -> None:
    """CDR /odom and /scan from a ROS-side session come out as our Odom and Scan."""
    swarm_ep, ros_ep = endpoint(), endpoint()
    keys = Keys()
    ts = mapping.jazzy_typestore()
    t = ts.types
    with (
        open_session(router_config([swarm_ep])) as sw,
        open_session(router_config([ros_ep])) as ros,
    ):
        odoms: list[Odom] = []
        scans: list[Scan] = []
        sw.declare_subscriber(
            keys.odom(0), lambda s: odoms.append(Odom.decode(s.payload.to_bytes()))
        )
        sw.declare_subscriber(
            keys.scan(0), lambda s: scans.append(Scan.decode(s.payload.to_bytes()))
        )
        node, stop, thread = _in_process_adapter(swarm_ep=swarm_ep, ros_ep=ros_ep, scenario="brake")
        try:
            pub_scan, pub_odom = ros.declare_publisher(SCAN_KEY), ros.declare_publisher(ODOM_KEY)
            for pub in (pub_scan, pub_odom):
                wait_until(_matched(pub), timeout_s=10.0, what="the adapter's /scan and /odom")
            hdr = t["std_msgs/msg/Header"](
                stamp=t["builtin_interfaces/msg/Time"](sec=1000, nanosec=0), frame_id="x"
            )
            scan = t["sensor_msgs/msg/LaserScan"](
                header=hdr, angle_min=0.0, angle_max=math.pi, angle_increment=math.pi / 2,
                time_increment=0.0, scan_time=0.0, range_min=0.0, range_max=3.5,
                ranges=np.float32([1.0, np.nan, 0.0]), intensities=np.zeros(0, np.float32),
            )  # fmt: skip
            pub_scan.put(bytes(ts.serialize_cdr(scan, "sensor_msgs/msg/LaserScan")),
                         attachment=attachment(1, bytes(16)))  # fmt: skip
            pub_odom.put(b"\x00\x01\x00\x00garbage", attachment=attachment(1, bytes(16)))
            wait_until(
                lambda: scans and node.counters["decode_errors"],
                timeout_s=5.0,
                what="the scan on the swarm side and the odometry's decode error",
            )
        finally:
            stop.set()
            thread.join(5.0)
        assert len(scans) == 1 and odoms == []
        np.testing.assert_array_equal(scans[0].ranges_m, np.float32([1.0, np.inf, np.inf]))
        assert node.counters["decode_errors"] == 1 and node.traffic["scans"] == 1


@pytest.mark.parametrize(
    "argv",
    [
        ["-m", "hw_adapter", "--backend", "rclpy", "--id", "0"],
        ["-m", "swarm", "run", "headon", "--via-ros2"],
    ],
)
def test_rclpy_backend_without_ros_exits_2(tmp_path: Path, argv: list[str]) -> None:
    """Without the ros2 extra (emulated: an ``rclpy`` package that fails to import shadows the
    installed one, as a missing package would) the rclpy backend and the ROS 2 rehearsal say
    how to install it."""
    shadow = tmp_path / "rclpy"
    shadow.mkdir()
    (shadow / "__init__.py").write_text("raise ImportError('No module named rclpy')\n")
    path = os.pathsep.join(p for p in (str(tmp_path), ENV.get("PYTHONPATH", "")) if p)
    run = subprocess.run(
        [sys.executable, *argv],
        capture_output=True,
        text=True,
        timeout=30,
        cwd=tmp_path,
        env={**ENV, "PYTHONPATH": path},
        check=False,
    )
    assert run.returncode == 2, run.stderr
    stderr = " ".join(run.stderr.split())  # rich may wrap the line
    assert "rclpy backend needs ROS 2" in stderr and "--backend rmw_zenoh" in stderr
    assert "pip install 'safeswarm[ros2]'" in stderr and "/opt/ros" not in stderr


def test_bad_arguments_exit_2() -> None:
    run = subprocess.run(
        [sys.executable, "-m", "hw_adapter", "--id", "3", "--scenario", "brake"],
        capture_output=True,
        text=True,
        timeout=30,
        env=ENV,
        check=False,
    )
    assert run.returncode == 2 and "robot index 3" in run.stderr

"""The hardware adapter's mapping flags are generated from MappingConfig."""

from __future__ import annotations

import logging

import pytest

from hw_adapter.cli import MAPPING_FLAGS, _control_hz, build_parser, refused_flags
from hw_adapter.mapping import MappingConfig
from hw_adapter.node import HwNode, HwNodeConfig
from swarm.config.flags import config_values
from swarm.scenario import load_scenario
from swarm.session import SessionConfig
from tests.fakes.ros import laser_scan


def test_hw_adapter_mapping_flags_mirror_mapping_config() -> None:
    args = build_parser().parse_args(
        ["--id", "0", "--min-range-floor-m", "0.1", "--cmd-type", "twist"]
    )
    config = MappingConfig(**config_values(args, MAPPING_FLAGS))
    assert (config.min_range_floor_m, config.cmd_type) == (0.1, "twist")
    defaults = MappingConfig(
        **config_values(build_parser().parse_args(["--id", "0"]), MAPPING_FLAGS)
    )
    assert defaults == MappingConfig()


def test_the_control_rate_of_ticks_is_the_flags_else_the_scenarios() -> None:
    """Ticks are periods of the swarm's control rate: --control-hz, else the scenario's, else
    DESIGN.md's 50 Hz."""
    circle = load_scenario("circle")
    parse = build_parser().parse_args
    assert _control_hz(parse(["--id", "0"]), None) == 50.0
    assert _control_hz(parse(["--id", "0"]), circle) == circle.timing.control_hz
    assert _control_hz(parse(["--id", "0", "--control-hz", "20"]), circle) == 20.0


@pytest.mark.parametrize(
    ("argv", "refused"),
    [
        (["--backend", "rclpy", "--ros-connect", "tcp/10.0.0.2:7447"], "--ros-connect"),
        (["--backend", "rclpy", "--ros-mode", "peer"], "--ros-mode"),
        (["--backend", "rmw_zenoh", "--use-sim-time"], "--use-sim-time"),
        (["--backend", "rclpy", "--use-sim-time"], None),
        (["--backend", "rmw_zenoh", "--ros-mode", "peer"], None),
    ],
)
def test_flags_of_the_other_backend_are_refused(argv: list[str], refused: str | None) -> None:
    error = refused_flags(build_parser().parse_args(["--id", "0", *argv]))
    if refused is None:
        assert error is None
    else:
        assert error is not None and refused in error and "applies to --backend" in error


def test_node_names_are_unique_per_robot() -> None:
    configs = [
        HwNodeConfig(robot_id=k, swarm_session=SessionConfig(), ros_session=SessionConfig())
        for k in (0, 1)
    ]
    assert [c.node_name for c in configs] == ["safeswarm_hw_0", "safeswarm_hw_1"]


def test_a_scan_frame_other_than_a_burgers_with_the_burger_mount_is_named(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """The default mount is a Burger's base_scan: a robot whose scan says another frame is
    told to give its own (the frame_ids are shown in `ready` too)."""
    caplog.set_level(logging.WARNING, logger="hw_adapter")
    node = HwNode(
        HwNodeConfig(robot_id=0, swarm_session=SessionConfig(), ros_session=SessionConfig())
    )
    scan = laser_scan([1.0, 2.0])
    scan.header.frame_id = "laser_frame"
    node.on_ros_scan(scan, receive_ns=0)
    node.on_ros_scan(scan, receive_ns=0)  # once, at the first scan
    warned = [r for r in caplog.records if "laser_frame" in r.message]
    assert len(warned) == 1 and "--scan-x-m" in warned[0].message

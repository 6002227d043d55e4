"""dashboards.plots and dashboards.summary_table on synthetic records."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image
from rich.console import Console

from dashboards.plots import DPI, FIGSIZE_IN, write_plots
from dashboards.summary_table import (
    ALL_ZERO,
    counters_rows,
    counters_table,
    format_value,
    print_summary,
    summary_table,
)
from swarm.counters import COUNTERS
from swarm.metrics import summarize
from swarm.record import RECORD_FILE, QpStatus, Record, RecordWriter, read_record

EXPECTED_SIZE_PX = (round(FIGSIZE_IN[0] * DPI), round(FIGSIZE_IN[1] * DPI))  # (880, 550)
MIN_PIXEL_STD = 5.0  # grey levels (0 … 255); a blank or single-colour image has std ≈ 0
MIN_NON_WHITE_FRACTION = 0.01


def _scenario(n_robots: int, *, with_world: bool) -> dict[str, Any]:
    goals = [
        {"x_m": 2.0 * math.cos(math.pi + 2 * math.pi * i / n_robots), "y_m": 0.0}
        for i in range(n_robots)
    ]
    scenario: dict[str, Any] = {
        "name": "plot-test",
        "mode": "state",
        "duration_s": 6.0,
        "seed": 0,
        "robot": {
            "radius_m": 0.15,
            "safety_margin_m": 0.05,
            "v_max_mps": 0.22,
            "omega_max_radps": 2.84,
            "accel_max_mps2": 1.0,
        },
        "goal": {"tolerance_m": 0.05, "deadlock_window_s": 2.0},
        "layout": {"kind": "explicit"},
        "robots": [{"start": {"x_m": 0.0, "y_m": 0.0, "theta_rad": 0.0}, "goal": g} for g in goals],
        "obstacles": [],
    }
    if with_world:
        scenario["obstacles"] = [
            {"radius_m": 0.3, "center_m": [0.0, 1.0], "speed_mps": 0.0, "loop": False},
            {
                "radius_m": 0.2,
                "waypoints_m": [[1.5, -1.5], [-1.5, -1.5]],
                "speed_mps": 0.5,
                "loop": False,
            },
        ]
        scenario["arena"] = {"min_m": [-3.0, -3.0], "max_m": [3.0, 3.0]}
    return scenario


def _write_record(run_dir: Path, *, n_robots: int, with_world: bool, with_barrier: bool) -> Record:
    """Robots on a circle of radius 2 m driving across it along curved paths."""
    scenario = _scenario(n_robots, with_world=with_world)
    n_ticks, dt_s = 61, 0.1
    t_s = np.arange(n_ticks) * dt_s
    s = t_s / t_s[-1]  # 0 … 1
    writer = RecordWriter(run_dir / RECORD_FILE)
    writer.header(
        scenario=scenario,
        robots=n_robots,
        obstacles=len(scenario["obstacles"]),
        dt_s=dt_s,
        transport="inproc",
    )
    for k in range(n_ticks):
        pose = np.zeros((n_robots, 3))
        for i in range(n_robots):
            phi = 2 * math.pi * i / n_robots
            # Straight across the circle plus a sideways bulge, so that the paths are curves.
            along = 2.0 - 4.0 * s[k]
            side = 0.6 * math.sin(math.pi * s[k])
            pose[i] = (
                along * math.cos(phi) - side * math.sin(phi),
                along * math.sin(phi) + side * math.cos(phi),
                phi + math.pi - 0.5 * math.cos(math.pi * s[k]),
            )
        cmd = np.column_stack(
            [np.full(n_robots, 0.2 * math.sin(math.pi * s[k])), np.full(n_robots, 0.3)]
        )
        if k % 10 == 3:
            cmd[0] = np.nan  # a missed command: a gap in the plot
        obstacles = (
            np.array([[0.0, 1.0], [1.5 - 3.0 * s[k], -1.5]]) if with_world else np.zeros((0, 2))
        )
        min_h = (
            0.5 - 0.4 * np.sin(np.pi * s[k]) + 0.01 * np.arange(n_robots)
            if with_barrier
            else np.full(n_robots, np.nan)
        )
        writer.tick(
            tick=k,
            t_s=float(t_s[k]),
            pose=pose,
            applied=np.nan_to_num(cmd),
            cmd=cmd,
            obstacles=obstacles,
            min_h=min_h,
            qp_status=np.full(n_robots, QpStatus.OK),
            control_us=np.full(n_robots, 50.0),
            qp_us=np.full(n_robots, 20.0),
        )
    writer.end(wall_time_s=0.5, counters={})
    return read_record(run_dir)


def _assert_png_has_content(path: Path) -> None:
    with Image.open(path) as image:
        assert image.format == "PNG"
        assert image.size == EXPECTED_SIZE_PX
        grey = np.asarray(image.convert("L"), dtype=float)
    assert grey.std() > MIN_PIXEL_STD, f"{path.name} looks blank"
    assert (grey < 250).mean() > MIN_NON_WHITE_FRACTION, f"{path.name} is almost all white"


@pytest.mark.parametrize("n_robots", [3, 12])
def test_all_plots_written(tmp_path: Path, n_robots: int) -> None:
    record = _write_record(tmp_path, n_robots=n_robots, with_world=True, with_barrier=True)
    out_dir = tmp_path / "plots"
    written = write_plots(record, out_dir)
    names = ["xy.png", "states.png", "inputs.png", "barrier.png", "separation.png"]
    assert [p.name for p in written] == names
    for path in written:
        assert path.parent == out_dir
        _assert_png_has_content(path)


def test_single_robot_without_barrier_skips_those_plots(tmp_path: Path) -> None:
    record = _write_record(tmp_path, n_robots=1, with_world=False, with_barrier=False)
    written = write_plots(record, tmp_path)
    assert [p.name for p in written] == ["xy.png", "states.png", "inputs.png"]
    assert not (tmp_path / "barrier.png").exists()
    assert not (tmp_path / "separation.png").exists()
    for path in written:
        _assert_png_has_content(path)


def test_record_without_ticks_writes_nothing(tmp_path: Path) -> None:
    writer = RecordWriter(tmp_path / RECORD_FILE)
    writer.header(
        scenario=_scenario(2, with_world=False), robots=2, obstacles=0, dt_s=0.1, transport="x"
    )
    writer.close()
    assert write_plots(read_record(tmp_path), tmp_path / "plots") == []


# --- summary table -------------------------------------------------------------------------------


def test_summary_table_lists_every_metric(tmp_path: Path) -> None:
    record = _write_record(tmp_path, n_robots=12, with_world=True, with_barrier=True)
    summary = summarize(record)
    table = summary_table(summary)
    assert [c.header for c in table.columns] == ["metric", "value"]
    assert table.row_count == len(summary) - 1  # the per-process counters: a table of their own
    console = Console(record=True, width=140, color_system=None)
    print_summary(summary, console)
    text = console.export_text()
    for key in summary:
        assert key in text
    assert "12 values" in text  # time_to_goal_s, summarized
    assert ALL_ZERO in text  # nothing was counted


def test_counters_table_lists_the_non_zero_counters_per_process() -> None:
    world = {**dict.fromkeys(COUNTERS, 0), "late_ticks": 3}
    agents = {
        "10": {**dict.fromkeys(COUNTERS, 0), "decode_errors": 1, "implausible": 2},
        "2": dict.fromkeys(COUNTERS, 0),
        "9": {**dict.fromkeys(COUNTERS, 0), "decode_errors": 4},
    }
    summary = {"counters": {"world": world, "agents": agents}}
    assert counters_rows(summary) == [
        ("world", "late_ticks", 3),
        ("agent 9", "decode_errors", 4),  # by robot id, not as text
        ("agent 10", "decode_errors", 1),
        ("agent 10", "implausible", 2),
    ]
    console = Console(record=True, width=200, color_system=None)
    console.print(counters_table(summary))
    text = console.export_text()
    assert COUNTERS["late_ticks"] in text and "agent 10" in text and ALL_ZERO not in text
    assert counters_rows({}) == []  # a summary of an older build


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (None, "—"),
        (True, "yes"),
        (3, "3"),
        (0.0, "0"),
        (0.123456, "0.1235"),
        (12.3456, "12.346"),
        (12345.6, "12,346"),
        (2.5e-5, "2.500e-05"),
        (math.nan, "—"),
        ([1.0, None], "[1.000, —]"),
        ({"p50": 1.5, "p99": None}, "p50 1.500  p99 —"),
        (
            [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, None],
            "7 values, 1 null; min 1.000, median 3.500, max 6.000",
        ),
    ],
)
def test_format_value(value: Any, text: str) -> None:
    assert format_value(value) == text

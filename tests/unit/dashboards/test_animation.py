"""animation.gif: for every shipped scenario's run, for a long crowded run, and with LIDAR."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from PIL import Image

from dashboards.animation import ANIMATION_FILE, LIDAR_COLOR, _LidarOf, write_animation
from dashboards.report import REPORT_FILE
from swarm.app.cli import main
from swarm.app.runner import run_inprocess
from swarm.proc import Exit
from swarm.record import RECORD_FILE, QpStatus, Record, RecordWriter, read_record
from swarm.scenario import load_scenario, parse_scenario, scenario_to_dict, shipped_scenarios

MAX_GIF_BYTES = 10 * 1024 * 1024  # the bound, for a 60 s run of 10 robots
FPS = 10  # write_animation's default


def _expected_frames(record: Record, fps: int) -> int:
    """One frame every step = round(1 / (fps·dt)) ticks: ceil(T / step) frames for T ticks."""
    dt_s = float(record.header["dt_s"])
    step = max(1, round(1.0 / (fps * dt_s)))
    return math.ceil(len(record.tick) / step)


def _first_last_frames(path: Path) -> tuple[int, int, np.ndarray, np.ndarray]:
    """(frames, frame duration in ms, first frame, last frame) of a GIF, frames as RGB."""
    with Image.open(path) as im:
        assert im.format == "GIF"
        n_frames = int(getattr(im, "n_frames", 1))
        duration_ms = int(im.info["duration"])
        first = np.asarray(im.convert("RGB"))
        im.seek(n_frames - 1)
        last = np.asarray(im.convert("RGB"))
    return n_frames, duration_ms, first, last


def _assert_gif(path: Path, record: Record) -> None:
    assert path.exists()
    size_bytes = path.stat().st_size
    assert size_bytes < MAX_GIF_BYTES
    n_frames, duration_ms, first, last = _first_last_frames(path)
    # The measurement, for `pytest -s` (README quotes these sizes).
    print(f"{record.scenario['name']}: {n_frames} frames, {size_bytes / 1e6:.2f} MB")
    assert n_frames == _expected_frames(record, FPS)
    # … which is the run's duration at the frame rate, to one frame.
    sim_s = len(record.tick) * float(record.header["dt_s"])
    assert abs(n_frames - sim_s * FPS) <= 1
    assert duration_ms == round(1000 / FPS)
    assert first.shape == last.shape == (360, 360, 3)
    assert not np.array_equal(first, last)


@pytest.mark.slow
@pytest.mark.parametrize("name", shipped_scenarios())
def test_every_shipped_scenario_gets_an_animation(name: str, tmp_path: Path) -> None:
    """The run of `swarm run NAME --transport inprocess`, animated as `swarm report` does it
    (at its defaults; report.md's embedding is checked in test_report_lidar_of)."""
    run_inprocess(load_scenario(name), tmp_path)
    record = read_record(tmp_path)
    path = write_animation(record, tmp_path)
    assert path == tmp_path / ANIMATION_FILE
    _assert_gif(path, record)


def _write_busy_record(run_dir: Path, *, n_robots: int, duration_s: float) -> Record:
    """``n_robots`` driving circles of 0.6 m at v_max for the whole ``duration_s``: every frame
    changes everywhere, a worst case for the GIF's size (a real run settles and stops)."""
    scenario = scenario_to_dict(load_scenario("circle10", n=n_robots))
    scenario["duration_s"] = duration_s
    scenario["goal"]["deadlock_window_s"] = min(duration_s, scenario["goal"]["deadlock_window_s"])
    dt_s = 1.0 / float(scenario["timing"]["control_hz"])
    v_mps = float(scenario["robot"]["v_max_mps"])
    orbit_m = 0.6
    omega_radps = v_mps / orbit_m
    phase = 2 * math.pi * np.arange(n_robots) / n_robots
    centres = 2.5 * np.column_stack([np.cos(phase), np.sin(phase)])
    writer = RecordWriter(run_dir / RECORD_FILE)
    writer.header(scenario=scenario, robots=n_robots, obstacles=0, dt_s=dt_s, transport="test")
    applied = np.tile([v_mps, omega_radps], (n_robots, 1))
    for k in range(round(duration_s / dt_s)):
        angle = phase + omega_radps * k * dt_s
        pose = np.column_stack(
            [
                centres[:, 0] + orbit_m * np.cos(angle),
                centres[:, 1] + orbit_m * np.sin(angle),
                angle + math.pi / 2,
            ]
        )
        writer.tick(
            tick=k,
            t_s=k * dt_s,
            pose=pose,
            applied=applied,
            cmd=applied,
            obstacles=np.zeros((0, 2)),
            min_h=np.full(n_robots, 1.0),
            qp_status=np.full(n_robots, QpStatus.OK),
            control_us=np.full(n_robots, 50.0),
            qp_us=np.full(n_robots, 10.0),
        )
    writer.end(wall_time_s=1.0, counters={})
    return read_record(run_dir)


@pytest.mark.slow
def test_a_60_s_run_of_10_robots_stays_under_10_mb(tmp_path: Path) -> None:
    record = _write_busy_record(tmp_path, n_robots=10, duration_s=60.0)
    path = write_animation(record, tmp_path)
    _assert_gif(path, record)
    assert _expected_frames(record, FPS) == 600


@pytest.fixture(scope="module")
def crowd(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """3 s of 10 robots on their orbits: each one's neighbours are 1–2 m away, in LIDAR range."""
    out = tmp_path_factory.mktemp("crowd")
    _write_busy_record(out, n_robots=10, duration_s=3.0)
    return out


def _lidar_pixels(path: Path, frame: int) -> int:
    """Pixels of (almost) the LIDAR colour in one frame of a GIF."""
    target = np.array(to_rgb(LIDAR_COLOR)) * 255
    with Image.open(path) as im:
        im.seek(frame)
        rgb = np.asarray(im.convert("RGB"), dtype=float)
    return int((np.abs(rgb - target).max(axis=-1) < 30).sum())


def test_lidar_of_draws_one_robots_returns(crowd: Path, tmp_path: Path) -> None:
    record = read_record(crowd)
    plain = write_animation(record, tmp_path / "plain.gif")
    lidar = write_animation(record, tmp_path / "lidar.gif", lidar_of=3)
    for frame in (0, 15, 29):
        assert _lidar_pixels(plain, frame) == 0
        assert _lidar_pixels(lidar, frame) > 10


def test_lidar_returns_lie_on_the_other_robots_surfaces(crowd: Path) -> None:
    """Noise-free ray casting from the recorded poses: every return of robot 3 is on another
    robot's circle (no walls, no obstacles here), within the sensor's range."""
    record = read_record(crowd)
    scenario = parse_scenario(record.scenario, source="test")
    lidar = _LidarOf(scenario, record, 3)
    others = np.delete(np.arange(record.n_robots), 3)
    for k in (0, 70, 149):
        hits = lidar.points_world(k)
        assert len(hits) > 10
        centres_m = record.pose[k, others, :2]
        d_m = np.linalg.norm(hits[:, None, :] - centres_m[None, :, :], axis=-1)  # (hits, others)
        np.testing.assert_allclose(
            np.abs(d_m - scenario.robot.radius_m).min(axis=1), 0.0, atol=1e-9
        )
        range_m = np.linalg.norm(hits - record.pose[k, 3, :2], axis=1)
        assert range_m.max() <= scenario.lidar.range_max_m
    with pytest.raises(ValueError, match="robot 10"):
        _LidarOf(scenario, record, 10)


def test_report_lidar_of(crowd: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    shutil.copy(crowd / RECORD_FILE, tmp_path / RECORD_FILE)
    assert main(["report", str(tmp_path), "--lidar-of", "10"]) == Exit.BAD_INPUT
    assert "lidar of robot 10" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [tmp_path / RECORD_FILE]  # rejected before any writing
    assert main(["report", str(tmp_path), "--lidar-of", "3"]) == 0
    _assert_gif(tmp_path / ANIMATION_FILE, read_record(tmp_path))
    assert f"![animation]({ANIMATION_FILE})" in (tmp_path / REPORT_FILE).read_text()

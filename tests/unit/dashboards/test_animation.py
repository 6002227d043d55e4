"""animation.gif: for every shipped scenario's run, for a long crowded run, and with LIDAR."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from PIL import Image

from dashboards.animation import ANIMATION_FILE, LIDAR_COLOR, frame_ticks, write_animation
from dashboards.report import REPORT_FILE, write_report
from swarm.app.cli import main
from swarm.app.report import RecordedScans
from swarm.app.runner import run_inprocess
from swarm.proc import Exit
from swarm.record import RECORD_FILE, Record, read_record
from swarm.scenario import load_scenario, shipped_scenarios
from tests.budget import bounded
from tests.fakes.records import write_busy_record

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
    (at its defaults; report.md's embedding is checked in test_report_lidar_of). Its first 12 s
    unless SWARM_TESTS_FULL=1 (tests/budget.py): every robot, scan, obstacle and walker of the
    scenario is drawn from the first frame on; the 60 s bound is the next test's."""
    run_inprocess(bounded(load_scenario(name), 12.0), tmp_path)
    record = read_record(tmp_path)
    path = write_animation(record, tmp_path)
    assert path == tmp_path / ANIMATION_FILE
    _assert_gif(path, record)


@pytest.mark.slow
def test_a_60_s_run_of_10_robots_stays_under_10_mb(tmp_path: Path) -> None:
    record = write_busy_record(tmp_path, n_robots=10, duration_s=60.0)
    path = write_animation(record, tmp_path)
    _assert_gif(path, record)
    assert _expected_frames(record, FPS) == 600


@pytest.fixture(scope="module")
def crowd(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """3 s of 10 robots on their orbits: each one's neighbours are 1–2 m away, in LIDAR range."""
    out = tmp_path_factory.mktemp("crowd")
    write_busy_record(out, n_robots=10, duration_s=3.0)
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
    lidar = write_animation(record, tmp_path / "lidar.gif", lidar_of=3, scans=RecordedScans(record))
    for frame in (0, 15, 29):
        assert _lidar_pixels(plain, frame) == 0
        assert _lidar_pixels(lidar, frame) > 10


class _OneReturnAhead:
    """A scan source with one return 1 m straight ahead of the robot; it notes what it is asked."""

    def __init__(self, record: Record) -> None:
        self.record = record
        self.asked: list[tuple[int, int]] = []

    def points_world(self, k: int, robot: int) -> np.ndarray:
        self.asked.append((k, robot))
        x, y, theta = self.record.pose[k, robot]
        return np.array([[x + math.cos(theta), y + math.sin(theta)]])


def test_the_animation_draws_what_its_scan_source_returns(crowd: Path, tmp_path: Path) -> None:
    record = read_record(crowd)
    source = _OneReturnAhead(record)
    path = write_animation(record, tmp_path / "one.gif", lidar_of=2, scans=source)
    assert source.asked == [(int(k), 2) for k in frame_ticks(record, FPS)]  # each frame, once
    # One dot and one faint ray a frame: a few pixels of the LIDAR colour, fewer than a real scan.
    many = write_animation(record, tmp_path / "real.gif", lidar_of=2, scans=RecordedScans(record))
    for frame in (0, 15, 29):
        assert 0 < _lidar_pixels(path, frame) < _lidar_pixels(many, frame)
    with pytest.raises(ValueError, match="robot 10"):
        write_animation(record, tmp_path / "bad.gif", lidar_of=10, scans=source)
    with pytest.raises(ValueError, match="no scan source"):
        write_animation(record, tmp_path / "bad.gif", lidar_of=2)
    assert not (tmp_path / "bad.gif").exists()


def test_report_lidar_of(crowd: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    shutil.copy(crowd / RECORD_FILE, tmp_path / RECORD_FILE)
    assert main(["report", str(tmp_path), "--lidar-of", "10"]) == Exit.BAD_INPUT
    assert "lidar of robot 10" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [tmp_path / RECORD_FILE]  # rejected before any writing
    with pytest.raises(ValueError, match="no scan source"):
        write_report(tmp_path, animation=True, lidar_of=3)  # the roof gives the scans
    assert list(tmp_path.iterdir()) == [tmp_path / RECORD_FILE]
    assert main(["report", str(tmp_path), "--lidar-of", "3"]) == 0
    _assert_gif(tmp_path / ANIMATION_FILE, read_record(tmp_path))
    assert f"![animation]({ANIMATION_FILE})" in (tmp_path / REPORT_FILE).read_text()

"""Replay of a run folder into rerun, and the run's animated GIF."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from PIL import Image
from rerun.chunk import RrdReader

from dashboards.animation import write_animation
from dashboards.replay import ReplayResult, messages_of, replay
from swarm.app.runner import run_inprocess
from swarm.messages import Event, Truth
from swarm.record import RECORD_FILE, read_record
from swarm.scenario import load_scenario

MAX_GIF_BYTES = 10 * 1024 * 1024


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("headon")
    run_inprocess(load_scenario("headon"), out)
    return out


def _replay_to_rrd(run: Path, rrd: Path) -> tuple[ReplayResult, Counter[str]]:
    rec = rr.RecordingStream("safeswarm-test")
    rec.save(str(rrd))
    result = replay(run, rec)
    rec.flush()
    rec.disconnect()
    rows: Counter[str] = Counter()
    for chunk in RrdReader(rrd).stream():
        if not chunk.is_static:
            rows[chunk.entity_path.strip("/")] += chunk.num_rows
    return result, rows


def test_replay_logs_one_pose_row_per_tick(run_dir: Path, tmp_path: Path) -> None:
    record = read_record(run_dir)
    assert not record.partial
    result, rows = _replay_to_rrd(run_dir, tmp_path / "replay.rrd")
    ticks = len(record.tick)
    assert result.ticks == ticks and not result.partial
    for i in range(record.n_robots):
        assert rows[f"world/robots/{i}/pose"] == ticks
        assert rows[f"world/robots/{i}/heading"] == ticks
        # One telemetry row per tick whose command reached the world.
        sent = int(np.isfinite(record.cmd[:, i]).all(axis=1).sum())
        assert 0 < rows[f"robots/{i}/v_mps"] <= sent


def test_replay_of_a_truncated_record_reports_partial(run_dir: Path, tmp_path: Path) -> None:
    full = read_record(run_dir)
    cut = tmp_path / "cut"
    cut.mkdir()
    data = (run_dir / RECORD_FILE).read_bytes()
    (cut / RECORD_FILE).write_bytes(data[: len(data) - 3000])
    record = read_record(cut)
    assert record.partial and 0 < len(record.tick) < len(full.tick)
    result, rows = _replay_to_rrd(cut, tmp_path / "cut.rrd")
    assert result.partial
    assert result.ticks == len(record.tick) < len(full.tick)
    last = int(record.tick[-1])
    assert result.message.startswith(f"partial record: replayed up to tick {last} (t = ")
    assert "the run did not end cleanly" in result.message
    assert rows["world/robots/0/pose"] == len(record.tick)


def test_animation(run_dir: Path, tmp_path: Path) -> None:
    record = read_record(run_dir)
    fps = 10
    path = write_animation(record, tmp_path / "animation.gif", fps=fps)
    assert path.exists()
    assert path.stat().st_size < MAX_GIF_BYTES
    # One frame every step = round(1 / (fps·dt)) ticks: ceil(T / step) frames for T ticks,
    # i.e. about duration × fps (T·dt = duration).
    dt_s = float(record.header["dt_s"])
    step = max(1, round(1.0 / (fps * dt_s)))
    expected = math.ceil(len(record.tick) / step)
    assert abs(expected - len(record.tick) * dt_s * fps) <= 1
    with Image.open(path) as im:
        n_frames = int(getattr(im, "n_frames", 1))
        assert n_frames == expected
        im.seek(0)
        first = np.asarray(im.convert("RGB"))
        im.seek(n_frames - 1)
        last = np.asarray(im.convert("RGB"))
        assert im.info.get("duration") == pytest.approx(1000 / fps, abs=1)
    assert first.shape == last.shape
    assert not np.array_equal(first, last)


def test_recorded_events_become_event_messages(run_dir: Path) -> None:
    record = read_record(run_dir)
    last = int(record.tick[-1])
    record.events = [
        {
            "kind": "event",
            "tick": 3,
            "t_s": float(record.t_s[3]),
            "type": "qp_infeasible",
            "robot": 1,
            "detail": "",
        },
        {
            "kind": "event",
            "tick": last + 5,
            "t_s": 99.0,
            "type": "late",
            "robot": None,
            "detail": "after the last tick",
        },
    ]
    events = [m for m in messages_of(record) if isinstance(m, Event)]
    assert events == [
        Event(t_s=float(record.t_s[3]), tick=3, type="qp_infeasible", robot=1, detail="")
    ]
    truths = [m for m in messages_of(record) if isinstance(m, Truth)]
    assert len(truths) == len(record.tick)
    assert truths[0].obstacles.shape == (0, 3)

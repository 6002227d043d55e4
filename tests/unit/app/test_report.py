"""swarm.app.report: the LIDAR returns of a recorded run, cast again from its ground truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from swarm.app.report import RecordedScans
from swarm.record import read_record
from swarm.scenario import parse_scenario
from tests.fakes.records import write_busy_record


@pytest.fixture(scope="module")
def crowd(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """3 s of 10 robots on their orbits: each one's neighbours are 1–2 m away, in LIDAR range."""
    out = tmp_path_factory.mktemp("crowd")
    write_busy_record(out, n_robots=10, duration_s=3.0)
    return out


def test_lidar_returns_lie_on_the_other_robots_surfaces(crowd: Path) -> None:
    """Noise-free ray casting from the recorded poses: every return of robot 3 is on another
    robot's circle (no walls, no obstacles here), within the sensor's range."""
    record = read_record(crowd)
    scenario = parse_scenario(record.scenario, source="test")
    scans = RecordedScans(record)
    others = np.delete(np.arange(record.n_robots), 3)
    for k in (0, 70, 149):
        hits = scans.points_world(k, 3)
        assert len(hits) > 10
        centres_m = record.pose[k, others, :2]
        d_m = np.linalg.norm(hits[:, None, :] - centres_m[None, :, :], axis=-1)  # (hits, others)
        np.testing.assert_allclose(
            np.abs(d_m - scenario.robot.radius_m).min(axis=1), 0.0, atol=1e-9
        )
        range_m = np.linalg.norm(hits - record.pose[k, 3, :2], axis=1)
        assert range_m.max() <= scenario.lidar.range_max_m
    with pytest.raises(ValueError, match="robot 10"):
        scans.points_world(0, 10)

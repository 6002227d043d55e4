"""The rerun dashboard in one process: the message → entity mapping (SwarmView), the node's
drop-oldest queue and scan matcher, and its argument check (the live node between real
processes: tests/integration/test_dashboard.py)."""

from __future__ import annotations

import math
from datetime import timedelta
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from dashboards.cli import main as dashboard_main
from dashboards.node import DropOldestQueue, ScanMatcher
from dashboards.rerun_view import SwarmView
from swarm.geometry import scan_points_body, world_from_body
from swarm.messages import Event, QpStatus, Scan, Telemetry, Truth
from tests.rrd import rows, rows_by_entity, verify

N_TICKS = 50
DT_S = 0.02
BEAMS = 360

ROBOT_PATHS = (
    "world/robots/{i}/pose",
    "world/robots/{i}/heading",
    "world/robots/{i}/margin",
    "world/robots/{i}/trail",
    "world/robots/{i}/scan",
    "world/robots/{i}/estimates",
    "robots/{i}/min_h",
    "robots/{i}/v_mps",
    "robots/{i}/v_max",
    "robots/{i}/omega_radps",
    "robots/{i}/omega_max",
    "robots/{i}/z_track",
    "robots/{i}/z_safe",
    "robots/{i}/qp_us",
    "robots/{i}/control_us",
    "robots/{i}/qp_status",
)
STATIC_PATHS = ("world/goals", "world/obstacles", "world/arena")


def _scenario3() -> dict[str, Any]:
    return {
        "name": "dash3",
        "mode": "vision",
        "duration_s": 10.0,
        "layout": {"kind": "explicit"},
        "robots": [
            {
                "start": {"x_m": -2.0, "y_m": 0.0, "theta_rad": 0.0},
                "goal": {"x_m": 2.0, "y_m": 0.0},
            },
            {
                "start": {"x_m": 2.0, "y_m": 0.0, "theta_rad": 3.14},
                "goal": {"x_m": -2.0, "y_m": 0.0},
            },
            {
                "start": {"x_m": 0.0, "y_m": 2.0, "theta_rad": -1.57},
                "goal": {"x_m": 0.0, "y_m": -2.0},
            },
        ],
        "obstacles": [
            {"radius_m": 0.2, "center_m": [1.0, 1.5]},
            {"radius_m": 0.2, "waypoints_m": [[1.0, -1.5], [-1.0, -1.5]], "speed_mps": 0.3},
        ],
        "arena": {"min_m": [-3.0, -3.0], "max_m": [3.0, 3.0]},
    }


def _roundtrip(msg: Any) -> Any:
    """Through the wire codec, so the view sees what a subscriber decodes (float32 arrays)."""
    return type(msg).decode(msg.encode())


STARTS = np.array([[-2.0, 0.0, 0.0], [2.0, 0.0, math.pi], [0.0, 2.0, -math.pi / 2]])
SCAN_RANGE_M = 1.5


def _pose(k: int) -> np.ndarray:
    """The hand-made (3, 3) poses at tick k: robots 0 and 1 close in along x, 2 goes south."""
    pose = STARTS.copy()
    pose[:, 0] += np.array([1.0, -1.0, 0.0]) * 0.2 * k * DT_S
    pose[:, 1] += np.array([0.0, 0.0, -1.0]) * 0.2 * k * DT_S
    return pose


def _feed(view: SwarmView) -> None:
    ranges = np.full(BEAMS, SCAN_RANGE_M, dtype=np.float32)
    ranges[::7] = np.inf  # some beams without a return
    view.on_event(_roundtrip(Event(t_s=0.0, tick=0, type="run_started", robot=None, detail="")))
    for k in range(N_TICKS):
        t_s = k * DT_S
        pose = _pose(k)
        truth = Truth(
            t_s=t_s,
            tick=k,
            pose=pose,
            velocity=np.tile([0.2, 0.0], (3, 1)),
            obstacles=np.array([[1.0, 1.5, 0.2], [1.0 - 0.3 * t_s, -1.5, 0.2]]),
        )
        view.on_truth(_roundtrip(truth))
        for i in range(3):
            if k % 5 == 0:
                scan = Scan(
                    t_s=t_s,
                    tick=k,
                    angle_min_rad=0.0,
                    angle_increment_rad=2 * math.pi / BEAMS,
                    range_min_m=0.12,
                    range_max_m=3.5,
                    ranges_m=ranges,
                )
                view.on_scan(i, _roundtrip(scan), pose[i])
            others = np.delete(pose, i, axis=0)
            tel = Telemetry(
                t_s=t_s,
                tick=k,
                id=i,
                mode="vision",
                v_mps=0.2,
                omega_radps=0.1 * i,
                qp_status=int(QpStatus.OK),
                qp_us=20.0 + k,
                control_us=100.0 + k,
                min_h=1.0 - 0.01 * k,
                n_constraints=2,
                n_active=0,
                z_track=np.array([0.1, -0.1]),
                z_safe=np.array([0.05, -0.05]),
                estimates=np.column_stack([others[:, :2], np.full(2, 0.15)]),
            )
            view.on_telemetry(_roundtrip(tel))
        if k == 20:
            ev = Event(t_s=t_s, tick=k, type="qp_infeasible", robot=1, detail="")
            view.on_event(_roundtrip(ev))


def test_world_from_body_and_scan_points() -> None:
    """A beam straight ahead of a robot facing north at (1, 2) hits (1, 2 + range)."""
    ranges = np.array([1.0, np.inf, 2.0, 0.05], dtype=np.float32)  # ahead, none, behind, < min
    scan = Scan(
        t_s=0.0,
        tick=0,
        angle_min_rad=0.0,
        angle_increment_rad=math.pi / 2,
        range_min_m=0.12,
        range_max_m=3.5,
        ranges_m=ranges,
    )
    body = scan_points_body(scan.ranges_m, scan)
    np.testing.assert_allclose(body, [[1.0, 0.0], [-2.0, 0.0]], atol=1e-12)
    t = world_from_body(np.array([1.0, 2.0, math.pi / 2]))
    p_world = (np.column_stack([body, np.ones(2)]) @ t.T)[:, :2]
    np.testing.assert_allclose(p_world, [[1.0, 3.0], [1.0, 0.0]], atol=1e-12)


def test_swarm_view_writes_every_entity(tmp_path: Path) -> None:
    rrd = tmp_path / "view.rrd"
    rec = rr.RecordingStream("safeswarm_test")
    rec.set_sinks(rr.FileSink(rrd))
    view = SwarmView(_scenario3(), rec)
    rec.send_blueprint(view.blueprint())
    view.log_static()
    _feed(view)
    view.flush()
    rec.flush()
    rec.disconnect()
    assert view.frames_logged == [N_TICKS] * 3
    assert view.frames_dropped == 0
    verify(rrd)
    temporal, static = rows_by_entity(rrd)
    for i in range(3):
        for pattern in ROBOT_PATHS:
            path = pattern.format(i=i)
            assert temporal.get(path, 0) > 0, f"{path} has no temporal rows"
        assert temporal[f"world/robots/{i}/pose"] == N_TICKS
        assert temporal[f"world/robots/{i}/scan"] == N_TICKS // 5
        assert temporal[f"robots/{i}/v_mps"] == N_TICKS
        assert f"world/robots/{i}/pose" in static  # radius and colour, logged once
    for path in STATIC_PATHS:
        assert path in static, path
    assert temporal["world/obstacles/moving"] == N_TICKS
    assert temporal["events"] == 2  # run_started, qp_infeasible
    # The values, against the hand-made inputs (float32 on the wire and in rerun).
    for i in range(3):
        poses = rows(rrd, f"world/robots/{i}/pose", "Points2D:positions")
        assert sorted(poses) == list(range(N_TICKS))
        got = np.array([poses[k][0] for k in range(N_TICKS)])
        want = np.array([_pose(k)[i, :2] for k in range(N_TICKS)])
        np.testing.assert_allclose(got, want, atol=1e-5)
        scans = rows(rrd, f"world/robots/{i}/scan", "Points2D:positions")
        for k, points in scans.items():
            d = np.linalg.norm(np.array(points) - _pose(k)[i, :2], axis=1)
            assert len(points) == BEAMS - len(range(0, BEAMS, 7))
            np.testing.assert_allclose(d, SCAN_RANGE_M, atol=1e-5)
            x, y, theta = _pose(k)[i]
            bearing = theta + 2 * math.pi / BEAMS  # beam 1, the first with a return
            first = [x + SCAN_RANGE_M * math.cos(bearing), y + SCAN_RANGE_M * math.sin(bearing)]
            np.testing.assert_allclose(points[0], first, atol=1e-5)
    sim_time = next(
        c.to_record_batch().to_pydict()["sim_time"]
        for c in RrdReader(rrd).stream()
        if str(c.entity_path) == "/robots/0/v_mps" and not c.is_static
    )
    assert sim_time[:2] == [timedelta(0), timedelta(seconds=DT_S)]
    assert RrdReader(rrd).blueprints(), "the blueprint is saved with the recording"


def test_two_views_write_two_recordings(tmp_path: Path) -> None:
    """No global state: two streams, two files, each with its own rows."""
    views = []
    for name in ("a", "b"):
        rec = rr.RecordingStream("safeswarm_test")
        rec.set_sinks(rr.FileSink(tmp_path / f"{name}.rrd"))
        view = SwarmView(_scenario3(), rec)
        view.log_static()
        views.append(view)
    _feed(views[0])
    for view in views:
        view.flush()
        view.rec.flush()
        view.rec.disconnect()
    assert rows_by_entity(tmp_path / "a.rrd")[0]["world/robots/0/pose"] == N_TICKS
    assert "world/robots/0/pose" not in rows_by_entity(tmp_path / "b.rrd")[0]


def test_view_refuses_a_truth_of_the_wrong_size(tmp_path: Path) -> None:
    rec = rr.RecordingStream("safeswarm_test")
    rec.set_sinks(rr.FileSink(tmp_path / "x.rrd"))
    view = SwarmView(_scenario3(), rec)
    z = np.zeros((2, 3))
    view.on_truth(Truth(t_s=0.0, tick=0, pose=z, velocity=z[:, :2], obstacles=np.zeros((0, 3))))
    assert (view.frames_logged, view.frames_dropped) == ([0, 0, 0], 1)
    rec.disconnect()


def test_view_warns_once_when_two_robots_overlap(tmp_path: Path) -> None:
    rrd = tmp_path / "c.rrd"
    rec = rr.RecordingStream("safeswarm_test")
    rec.set_sinks(rr.FileSink(rrd))
    view = SwarmView(_scenario3(), rec)
    for k, gap_m in enumerate([0.5, 0.25, 0.2, 0.5]):  # overlapping (< 2r = 0.3) at ticks 1, 2
        pose = np.array([[0.0, 0.0, 0.0], [gap_m, 0.0, 0.0], [0.0, 2.0, 0.0]])
        z = np.zeros((0, 3))
        view.on_truth(Truth(t_s=k * DT_S, tick=k, pose=pose, velocity=pose[:, :2], obstacles=z))
    view.flush()
    rec.flush()
    rec.disconnect()
    events = rows(rrd, "events", "TextLog:text")
    assert list(events) == [1]
    assert "robots 0 and 1 overlap" in events[1][0]
    assert rows(rrd, "events", "TextLog:level")[1] == ["WARN"]


def test_queue_drops_the_oldest_and_counts() -> None:
    q = DropOldestQueue(3)
    events = [Event(t_s=0.0, tick=k, type="x", robot=None, detail="") for k in range(5)]
    for ev in events:
        q.put("event", None, ev)
    assert [m.tick for _, _, m in q.drain(0.0)] == [2, 3, 4]
    assert q.dropped["event"] == 2
    assert q.drain(0.0) == []


def test_scan_waits_for_the_truth_of_its_tick(tmp_path: Path) -> None:
    placed: list[tuple[int, int, np.ndarray]] = []

    class Recorder:
        n = 3

        def on_scan(self, robot: int, scan: Scan, pose: np.ndarray) -> None:
            placed.append((robot, scan.tick, pose.copy()))

    matcher = ScanMatcher(Recorder())  # type: ignore[arg-type]
    scan = Scan(
        t_s=0.1,
        tick=5,
        angle_min_rad=0.0,
        angle_increment_rad=0.1,
        range_min_m=0.1,
        range_max_m=3.0,
        ranges_m=np.ones(8, dtype=np.float32),
    )

    def truth(tick: int) -> Truth:
        pose = np.full((3, 3), float(tick))
        return Truth(
            t_s=tick * DT_S, tick=tick, pose=pose, velocity=pose[:, :2], obstacles=np.zeros((0, 3))
        )

    matcher.on_truth(truth(4))
    matcher.on_scan(1, scan)  # its truth (tick 5) has not arrived: held
    assert placed == []
    matcher.on_truth(truth(5))
    assert [(r, k) for r, k, _ in placed] == [(1, 5)]
    np.testing.assert_array_equal(placed[0][2], [5.0, 5.0, 5.0])


def test_dashboard_needs_a_sink(capsys: pytest.CaptureFixture[str]) -> None:
    assert dashboard_main(["--scenario", "headon"]) == 2
    assert "at least one sink" in capsys.readouterr().err

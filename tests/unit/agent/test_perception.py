"""Perception (agent/control/perception.py) against scans with known ground truth.

The oracle is the simulator: every scan is ray cast by ``world.lidar.cast_scans`` from discs
and walls whose positions we chose, so the truth (centres, velocities, which robot is which,
where the walls are) is known exactly and never comes from the code under test. Each test
states its tolerance and why:

- centre of a robot at 2 m with σ = 1 cm range noise: ≤ 2 cm (the brief's requirement); the
  fit averages ~8 returns, so its typical error is ~0.5 cm and 2 cm is the worst case over seeds;
- velocity after 5 scans at 10 Hz of a robot at 0.2 m/s: ≤ 5 cm/s (the brief's requirement;
  a least-squares slope through 5 positions with ~0.5 cm noise has σ ≈ 1.5 cm/s per axis);
- a half-hidden robot: centre ≤ 3 cm (the fit sees a quarter of the circle; 3 σ of its
  lateral uncertainty);
- static points lie on the arena walls to ≤ 5 cm (5 σ of the range noise);
- hand-computed transforms and predictions: 1e-12 (a few floating-point operations).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.control import perception as pc
from agent.control.perception import (
    PerceptionState,
    ScanRejected,
    Track,
    initial_state,
    predict_discs,
    scan_to_points_body,
    static_points,
    update,
)
from agent.control.perception.segmentation import segmentation_params
from agent.control.perception.tracking import tracking_params
from swarm.config.perception import PerceptionConfig
from swarm.geometry import body_to_world, world_from_body
from swarm.messages import Odom, Scan
from world.lidar import LidarModel, cast_scans

ROBOT_R_M = 0.15
DT_S = 0.1  # 10 Hz scans
CFG = PerceptionConfig()


def lidar(*, noise_std_m: float = 0.01, dropout_prob: float = 0.0, beams: int = 360) -> LidarModel:
    return LidarModel(
        beams=beams,
        range_min_m=0.12,
        range_max_m=3.5,
        noise_std_m=noise_std_m,
        dropout_prob=dropout_prob,
    )


def make_scan(
    model: LidarModel,
    pose: tuple[float, float, float],
    centers=(),
    radii=None,
    *,
    arena=None,
    rng: np.random.Generator | None = None,
    t_s: float = 0.0,
    tick: int = 0,
) -> tuple[Scan, Odom]:
    """One scan of the ego robot at ``pose`` (its own body included, as in the simulator)."""
    others = np.asarray(centers, dtype=float).reshape(-1, 2)
    others_r = np.full(len(others), ROBOT_R_M) if radii is None else np.asarray(radii, float)
    pose_arr = np.asarray(pose, dtype=float).reshape(1, 3)
    ranges = cast_scans(
        model,
        poses=pose_arr,
        circle_centers_m=np.vstack([pose_arr[:, :2], others]),
        circle_radii_m=np.concatenate([[ROBOT_R_M], others_r]),
        owner=np.concatenate([[0], -np.ones(len(others), dtype=int)]),
        arena_min_m=None if arena is None else np.asarray(arena[0], dtype=float),
        arena_max_m=None if arena is None else np.asarray(arena[1], dtype=float),
        rng=rng,
    )[0]
    scan = Scan(
        t_s=t_s,
        tick=tick,
        angle_min_rad=model.angle_min_rad,
        angle_increment_rad=model.angle_increment_rad,
        range_min_m=model.range_min_m,
        range_max_m=model.range_max_m,
        ranges_m=ranges.astype(np.float32),  # the wire format
    )
    odom = Odom(
        t_s=t_s, tick=tick, x_m=pose[0], y_m=pose[1], theta_rad=pose[2], v_mps=0.0, omega_radps=0.0
    )
    return scan, odom


def raw_scan(ranges, *, n: int | None = None, inc: float | None = None, t_s: float = 0.0) -> Scan:
    arr = np.asarray(ranges, dtype=np.float32)
    beams = arr.size if n is None else n
    return Scan(
        t_s=t_s,
        tick=0,
        angle_min_rad=0.0,
        angle_increment_rad=2 * math.pi / max(beams, 1) if inc is None else inc,
        range_min_m=0.12,
        range_max_m=3.5,
        ranges_m=arr,
    )


ODOM0 = Odom(t_s=0.0, tick=0, x_m=0.0, y_m=0.0, theta_rad=0.0, v_mps=0.0, omega_radps=0.0)


def nearest(tracks, p) -> tuple[Track | None, float]:
    best, best_d = None, math.inf
    for tr in tracks:
        d = float(np.hypot(*(tr.p_world - np.asarray(p))))
        if d < best_d:
            best, best_d = tr, d
    return best, best_d


# --- configuration -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("robot_radius_m", 0.0),
        ("jump_m", -0.1),
        ("jump_spacing_factor", 0.5),
        ("max_gap_beams", -1),
        ("max_gap_beams", 1.5),
        ("min_points", 2),
        ("fit_residual_max_m", math.nan),
        ("gate_m", math.inf),
        ("accel_noise_mps2", 0.0),
        ("meas_std_m", -1.0),
        ("max_coast_s", 0.0),
        ("max_tracks", 0),
        ("static_points_max", -1),
        ("edge_tolerance_m", 0.2),
        ("min_arc_rad", 4.0),
        ("fit_iterations", True),
    ],
)
def test_config_rejects_bad_values_by_name(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        PerceptionConfig(**{field: value})


# --- points and frames ---------------------------------------------------------------------


def test_world_from_body_hand_computed() -> None:
    odom = Odom(t_s=0.0, tick=0, x_m=1.0, y_m=2.0, theta_rad=math.pi / 2, v_mps=0, omega_radps=0)
    pose = (odom.x_m, odom.y_m, odom.theta_rad)
    transform = world_from_body(pose)
    rot, t = transform[:2, :2], transform[:2, 2]
    np.testing.assert_allclose(rot, [[0.0, -1.0], [1.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(t, [1.0, 2.0], atol=1e-12)
    # Facing north (+y): 1 m ahead is north of the robot, 1 m to the left is west of it.
    np.testing.assert_allclose(
        body_to_world(np.array([[1.0, 0.0], [0.0, 1.0]]), pose),
        [[1.0, 3.0], [0.0, 2.0]],
        atol=1e-12,
    )
    odom30 = replace(odom, theta_rad=math.radians(30.0))
    c, s = math.sqrt(3) / 2, 0.5
    np.testing.assert_allclose(
        body_to_world(np.array([[2.0, 1.0]]), (1.0, 2.0, odom30.theta_rad)),
        [[1.0 + 2 * c - s, 2.0 + 2 * s + c]],
        atol=1e-12,
    )


def test_scan_to_points_keeps_beam_order_and_drops_invalid_returns() -> None:
    ranges = [1.0, math.nan, math.inf, 0.05, 4.0, 2.0, 0.0, -1.0]  # min 0.12, max 3.5
    angles, r, pts = scan_to_points_body(raw_scan(ranges))
    n = len(ranges)
    np.testing.assert_allclose(angles, np.arange(n) * 2 * math.pi / n, atol=1e-12)
    assert np.isfinite(r).tolist() == [True, False, False, False, False, True, False, False]
    assert np.isinf(r[~np.isfinite(r)]).all()  # no return is inf, never NaN
    np.testing.assert_allclose(pts[0], [1.0, 0.0], atol=1e-7)
    a5 = 5 * 2 * math.pi / n
    np.testing.assert_allclose(pts[5], [2.0 * math.cos(a5), 2.0 * math.sin(a5)], atol=1e-6)
    assert np.isnan(pts[~np.isfinite(r)]).all()


@pytest.mark.parametrize(
    ("n", "inc"),
    [(361, 2 * math.pi / 360), (360, 0.02), (10, -1.0), (5, math.nan), (3, 0.0)],
)
def test_beam_count_angle_mismatch_is_rejected(n: int, inc: float) -> None:
    scan = raw_scan(np.ones(n), inc=inc)
    with pytest.raises(ScanRejected):
        scan_to_points_body(scan)
    with pytest.raises(ScanRejected):
        update(initial_state(), scan, ODOM0, CFG)


def test_full_turn_and_partial_scans_are_accepted() -> None:
    for n, inc in [(360, 2 * math.pi / 360), (270, 2 * math.pi / 360), (1, 0.0), (0, 0.1)]:
        angles, _, _ = scan_to_points_body(raw_scan(np.ones(n), inc=inc))
        assert angles.shape == (n,)


def test_bad_header_stamp_and_odometry_are_rejected() -> None:
    good = raw_scan(np.ones(360))
    for bad in (
        replace(good, range_min_m=2.0, range_max_m=1.0),
        replace(good, range_max_m=math.inf),
        replace(good, angle_min_rad=math.nan),
        replace(good, ranges_m=np.ones((2, 180), dtype=np.float32)),
        replace(good, t_s=math.nan),
    ):
        with pytest.raises(ScanRejected):
            update(initial_state(), bad, ODOM0, CFG)
    with pytest.raises(ScanRejected):
        update(initial_state(), good, replace(ODOM0, x_m=math.inf), CFG)
    state, _ = update(initial_state(), replace(good, t_s=1.0), ODOM0, CFG)
    for stale_t in (1.0, 0.5):  # a repeated or older stamp: the scan is rejected, state kept
        with pytest.raises(ScanRejected):
            update(state, replace(good, t_s=stale_t), ODOM0, CFG)


@pytest.mark.parametrize(
    "ranges",
    [
        np.full(360, np.inf),
        np.full(360, np.nan),
        np.zeros(360),
        np.where(np.arange(360) % 2 == 0, np.nan, np.inf),
        np.zeros(0),
        np.full(360, 1.0e30),
    ],
    ids=["inf", "nan", "zero", "nan-inf", "no-beams", "huge"],
)
def test_empty_scans_give_no_tracks_and_no_exception(ranges: np.ndarray) -> None:
    state = initial_state()
    for k in range(3):
        state, diag = update(state, raw_scan(ranges, t_s=k * DT_S), ODOM0, CFG)
        assert diag.returns == 0 and diag.detections == 0
    assert state.tracks == ()
    assert static_points(state).shape == (0, 2)
    assert predict_discs(state, 0.25, ego_radius_m=0.15, safety_margin_m=0.05, config=CFG) == []


# --- detection -----------------------------------------------------------------------------


def test_robot_centre_within_2cm_at_2m_with_1cm_noise() -> None:
    """20 seeds, random bearing and ego pose; tolerance 2 cm on the worst one."""
    model = lidar(noise_std_m=0.01)
    errors = []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        pose = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-math.pi, math.pi))
        bearing = rng.uniform(-math.pi, math.pi)
        truth = np.array(pose[:2]) + 2.0 * np.array([math.cos(bearing), math.sin(bearing)])
        scan, odom = make_scan(model, pose, [truth], rng=rng)
        state, diag = update(initial_state(), scan, odom, CFG)
        assert diag.detections == 1 and len(state.tracks) == 1, f"seed {seed}: {diag}"
        errors.append(float(np.hypot(*(state.tracks[0].p_world - truth))))
    assert max(errors) <= 0.02, errors
    assert np.mean(errors) <= 0.01  # the typical error is well inside the worst case


def test_robot_straddling_beam_zero_is_one_detection() -> None:
    """The scan is circular: a robot dead ahead covers the last and the first beams."""
    model = lidar(noise_std_m=0.0)
    scan, odom = make_scan(model, (0.0, 0.0, 0.0), [(1.5, 0.0)])
    r = np.asarray(scan.ranges_m)
    assert np.isfinite(r[0]) and np.isfinite(r[-1])  # it does straddle the wrap
    state, diag = update(initial_state(), scan, odom, CFG)
    assert diag.segments == 1 and diag.detections == 1
    np.testing.assert_allclose(state.tracks[0].p_world, [1.5, 0.0], atol=0.005)


def test_half_occluded_robot_is_still_found() -> None:
    """A robot at 2 m, half hidden behind a robot at 1.2 m: the hidden half is checked on the
    noise-free scan; the centre must come out within 3 cm over 10 noisy seeds."""
    model = lidar(noise_std_m=0.01)
    far = np.array([2.0, 0.0])
    near = np.array([1.2, 0.15])  # in front, covering the far robot's left half
    alone, _ = make_scan(lidar(noise_std_m=0.0), (0, 0, 0), [far])
    both, _ = make_scan(lidar(noise_std_m=0.0), (0, 0, 0), [far, near])
    far_beams = np.isfinite(alone.ranges_m)
    still_far = far_beams & np.isclose(both.ranges_m, alone.ranges_m)
    hidden = 1.0 - still_far.sum() / far_beams.sum()
    assert 0.35 <= hidden <= 0.65, hidden
    for seed in range(10):
        rng = np.random.default_rng(100 + seed)
        scan, odom = make_scan(model, (0, 0, 0), [far, near], rng=rng)
        state, diag = update(initial_state(), scan, odom, CFG)
        assert diag.detections == 2, f"seed {seed}: {diag}"
        _, err = nearest(state.tracks, far)
        assert err <= 0.03, f"seed {seed}: {err}"
        _, err_near = nearest(state.tracks, near)
        assert err_near <= 0.02


def test_arena_walls_give_static_points_not_tracks() -> None:
    """Walls seen from 8 poses for 10 noisy scans with dropouts: no track ever; the static
    points are the closest returns and lie on the walls (≤ 5 cm)."""
    model = lidar(noise_std_m=0.01, dropout_prob=0.02)
    lo, hi = np.array([-1.5, -1.2]), np.array([2.0, 1.8])
    for seed in range(8):
        rng = np.random.default_rng(seed)
        pose = (rng.uniform(-1.2, 1.7), rng.uniform(-0.9, 1.5), rng.uniform(-math.pi, math.pi))
        state = initial_state()
        for k in range(10):
            scan, odom = make_scan(model, pose, arena=(lo, hi), rng=rng, t_s=k * DT_S, tick=k)
            state, diag = update(state, scan, odom, CFG)
            assert diag.detections == 0 and state.tracks == (), f"seed {seed}: {diag}"
        pts = static_points(state)
        assert pts.shape == (CFG.static_points_max, 2)
        to_wall = np.minimum(np.abs(pts - lo), np.abs(pts - hi)).min(axis=1)
        assert to_wall.max() <= 0.05
        # The kept points are the closest ones: none is farther than the nearest wall + 1 m…
        dist = np.hypot(*(pts - np.array(pose[:2])).T)
        nearest_wall = min(pose[0] - lo[0], hi[0] - pose[0], pose[1] - lo[1], hi[1] - pose[1])
        assert dist.min() == pytest.approx(nearest_wall, abs=0.05)


def test_obstacles_of_another_size_are_static() -> None:
    """A 0.3 m and a 0.5 m radius obstacle are not robots (their arcs are too long)."""
    model = lidar(noise_std_m=0.01)
    for seed in range(5):
        rng = np.random.default_rng(seed)
        scan, odom = make_scan(model, (0, 0, 0), [(1.5, 0.5), (-1.0, -1.5)], [0.3, 0.5], rng=rng)
        state, diag = update(initial_state(), scan, odom, CFG)
        assert state.tracks == () and diag.static_points > 0


# --- tracking ------------------------------------------------------------------------------


def test_velocity_within_5cmps_after_5_scans() -> None:
    """A robot at 0.2 m/s in a random direction, seen by a rotating ego robot; 12 seeds."""
    model = lidar(noise_std_m=0.01)
    errors = []
    for seed in range(12):
        rng = np.random.default_rng(seed)
        heading = rng.uniform(-math.pi, math.pi)
        v = 0.2 * np.array([math.cos(heading), math.sin(heading)])
        start = np.array([1.8, 0.3]) + rng.normal(0.0, 0.2, 2)
        state = initial_state()
        for k in range(5):
            t = k * DT_S
            pose = (0.1, -0.2, 0.3 + 0.5 * t)  # the ego turns: the scan frame moves
            scan, odom = make_scan(model, pose, [start + v * t], rng=rng, t_s=t, tick=k)
            state, _ = update(state, scan, odom, CFG)
        assert len(state.tracks) == 1
        errors.append(float(np.hypot(*(state.tracks[0].v_world - v))))
    assert max(errors) <= 0.05, errors


def test_static_robot_stays_put_while_the_ego_drives() -> None:
    """Frames: a standing robot seen from a moving, turning ego robot has ~zero velocity."""
    model = lidar(noise_std_m=0.01)
    rng = np.random.default_rng(7)
    truth = np.array([1.0, 1.0])
    state = initial_state()
    for k in range(20):
        t = k * DT_S
        pose = (-1.0 + 0.2 * t, 0.1 * t, 0.4 * t)
        scan, odom = make_scan(model, pose, [truth], rng=rng, t_s=t, tick=k)
        state, _ = update(state, scan, odom, CFG)
    (track,) = state.tracks
    assert np.hypot(*(track.p_world - truth)) <= 0.02
    assert np.hypot(*track.v_world) <= 0.05
    assert track.hits == 20 and track.misses == 0


def test_crossing_robots_keep_their_identities() -> None:
    """Two robots cross the line of sight (the far one fully hidden for a few scans) over 31
    scans with noise and dropouts; each keeps one track id, and no third track appears."""
    model = lidar(noise_std_m=0.01, dropout_prob=0.02)
    for seed in range(4):
        rng = np.random.default_rng(seed)
        state = initial_state()
        ids: dict[int, set[int]] = {0: set(), 1: set()}
        far_missed = 0
        for k in range(31):
            t = k * DT_S
            a = np.array([1.2, -0.3 + 0.2 * t])  # near, moving left (+y)
            b = np.array([1.9, 0.45 - 0.3 * t])  # far, moving right (−y)
            scan, odom = make_scan(model, (0, 0, 0), [a, b], rng=rng, t_s=t, tick=k)
            state, _ = update(state, scan, odom, CFG)
            for who, truth in enumerate((a, b)):
                seen = [tr for tr in state.tracks if tr.misses == 0]
                tr, err = nearest(seen, truth)
                if tr is not None and err <= 0.1:
                    ids[who].add(tr.id)
                elif who == 1:
                    far_missed += 1
        assert len(ids[0]) == 1 and len(ids[1]) == 1 and ids[0] != ids[1], (seed, ids)
        assert state.next_id == 2, seed
        assert far_missed >= 2, "the far robot should have been hidden for a while"


def test_inflated_distance_grows_while_a_track_coasts() -> None:
    model = lidar(noise_std_m=0.01)
    rng = np.random.default_rng(3)
    state = initial_state()
    truth = np.array([1.5, -0.5])
    for k in range(10):
        scan, odom = make_scan(model, (0, 0, 0), [truth], rng=rng, t_s=k * DT_S, tick=k)
        state, _ = update(state, scan, odom, CFG)
    kw = {"ego_radius_m": 0.15, "safety_margin_m": 0.05, "config": CFG}
    base = 0.15 + CFG.robot_radius_m + 0.05
    (seen,) = predict_discs(state, 0.9, **kw)
    assert seen.share == 1.0
    assert base < seen.distance_m < base + 0.05  # seen 10 times: σ_pos is a few mm
    # The robot disappears (scans without it): the track coasts, its disc grows.
    distances = [seen.distance_m]
    t_s = 0.9
    for k in range(10, 19):
        t_s = k * DT_S
        scan, odom = make_scan(model, (0, 0, 0), [], rng=rng, t_s=t_s, tick=k)
        state, diag = update(state, scan, odom, CFG)
        (disc,) = predict_discs(state, t_s + 0.05, **kw)  # between two scans
        distances.append(disc.distance_m)
    assert all(b > a for a, b in itertools.pairwise(distances)), distances
    assert state.tracks[0].misses == 9
    # Unseen for longer than max_coast_s: gone from the discs, then deleted.
    assert predict_discs(state, 0.9 + CFG.max_coast_s + 0.05, **kw) == []
    for k in range(19, 21):
        scan, odom = make_scan(model, (0, 0, 0), [], rng=rng, t_s=k * DT_S, tick=k)
        state, diag = update(state, scan, odom, CFG)
    assert state.tracks == () and diag.dropped == 1


def test_predict_discs_against_hand_computed_extrapolation() -> None:
    x = np.array([1.0, 2.0, 0.1, -0.2, 0.3, 0.05])
    cov = np.diag([0.01**2, 0.02**2, 0.01, 0.01, 0.01, 0.01])
    track = Track(id=4, x_world=x, cov_world=cov, last_seen_t_s=1.0, hits=3, misses=0)
    state = PerceptionState(
        tracks=(track,), next_id=5, last_t_s=1.0, static_points_world=np.zeros((0, 2))
    )
    cfg = PerceptionConfig(accel_noise_mps2=0.5)
    dt = 0.2
    (disc,) = predict_discs(
        state, 1.0 + dt, ego_radius_m=0.1, safety_margin_m=0.05, config=cfg, inflation_sigmas=2.0
    )
    p = x[0:2] + x[2:4] * dt + 0.5 * x[4:6] * dt**2
    v = x[2:4] + x[4:6] * dt
    assert (disc.x_m, disc.y_m) == pytest.approx(tuple(p), abs=1e-12)
    assert (disc.vx_mps, disc.vy_mps) == pytest.approx(tuple(v), abs=1e-12)
    assert (disc.ax_mps2, disc.ay_mps2) == pytest.approx((0.3, 0.05), abs=1e-12)
    # Position variance per axis: σp² + dt²σv² + dt⁴/4·σa² + q·dt⁵/20 (no cross terms here).
    var_y = 0.02**2 + dt**2 * 0.01 + dt**4 / 4 * 0.01 + 0.5**2 * dt**5 / 20
    assert disc.distance_m == pytest.approx(0.1 + 0.15 + 0.05 + 2.0 * math.sqrt(var_y), abs=1e-12)
    assert disc.share == 1.0
    # Before the state's time: the state's time.
    (now,) = predict_discs(state, 0.5, ego_radius_m=0.1, safety_margin_m=0.05, config=cfg)
    assert (now.x_m, now.y_m) == pytest.approx((1.0, 2.0), abs=1e-12)
    with pytest.raises(ValueError, match="t_s"):
        predict_discs(state, math.nan, ego_radius_m=0.1, safety_margin_m=0.05, config=cfg)


def test_track_limit_sends_overflowing_robots_to_static_points() -> None:
    model = lidar(noise_std_m=0.0)
    centers = [(1.0, 0.0), (0.0, 1.2), (-1.4, 0.0), (0.0, -1.6)]
    scan, odom = make_scan(model, (0, 0, 0), centers)
    state, diag = update(initial_state(), scan, odom, replace(CFG, max_tracks=2))
    assert diag.detections == 4 and diag.new == 2 and diag.overflow == 2
    # The two closest robots are tracked; the two others are static points near their surfaces.
    assert sorted(tr.id for tr in state.tracks) == [0, 1]
    for c in centers[:2]:
        assert nearest(state.tracks, c)[1] <= 0.01
    pts = static_points(state)
    for c in centers[2:]:
        d = np.hypot(*(pts - np.asarray(c)).T)
        assert np.abs(d - ROBOT_R_M).min() <= 0.01


def test_state_is_immutable() -> None:
    scan, odom = make_scan(lidar(noise_std_m=0.0), (0, 0, 0), [(1.0, 0.5)])
    state, _ = update(initial_state(), scan, odom, CFG)
    with pytest.raises(ValueError, match="read-only"):
        state.tracks[0].x_world[0] = 0.0
    with pytest.raises(ValueError, match="read-only"):
        static_points(state)[0, 0] = 0.0


# --- robustness ------------------------------------------------------------------------------

_range_values = st.one_of(
    st.floats(min_value=-1.0, max_value=5.0, width=32),
    st.sampled_from([math.nan, math.inf, -math.inf, 0.0, 1.0e30]),
)


@st.composite
def random_scans(draw) -> Scan:
    if draw(st.booleans()):  # arbitrary numbers
        n = draw(st.integers(min_value=0, max_value=400))
        ranges = np.array(draw(st.lists(_range_values, min_size=n, max_size=n)), dtype=np.float32)
    else:  # a realistic scene, then corrupted
        n = 360
        k = draw(st.integers(min_value=0, max_value=8))
        xy = st.floats(min_value=-3.0, max_value=3.0)
        centers = [(draw(xy), draw(xy)) for _ in range(k)]
        radii = [draw(st.floats(min_value=0.05, max_value=0.6)) for _ in range(k)]
        seed = draw(st.integers(min_value=0, max_value=2**32 - 1))
        ranges = cast_scans(
            lidar(noise_std_m=draw(st.sampled_from([0.0, 0.01, 0.05])), dropout_prob=0.05),
            poses=np.zeros((1, 3)),
            circle_centers_m=np.array(centers).reshape(-1, 2),
            circle_radii_m=np.array(radii),
            owner=-np.ones(k, dtype=int),
            rng=np.random.default_rng(seed),
        )[0].astype(np.float32)
        for i in draw(st.lists(st.integers(min_value=0, max_value=n - 1), max_size=20)):
            ranges[i] = draw(_range_values)
    inc = draw(
        st.one_of(
            st.just(2 * math.pi / max(n, 1)),
            st.floats(min_value=-0.1, max_value=0.1),
            st.sampled_from([math.nan, 0.0]),
        )
    )
    return Scan(
        t_s=0.0,
        tick=0,
        angle_min_rad=draw(st.floats(min_value=-10.0, max_value=10.0)),
        angle_increment_rad=inc,
        range_min_m=draw(st.sampled_from([0.0, 0.12, 1.0])),
        range_max_m=draw(st.sampled_from([3.5, 0.5, 100.0, math.inf])),
        ranges_m=ranges,
    )


_poses = st.one_of(
    st.just((0.0, 0.0, 0.0)),  # a standing robot: tracks get associated and updated
    st.tuples(
        st.floats(min_value=-1e9, max_value=1e9),
        st.floats(min_value=-1e9, max_value=1e9),
        st.floats(min_value=-1e6, max_value=1e6),
    ),
)
_gaps_s = st.sampled_from([1e-6, 0.05, 0.1, 0.3, 5.0, 1e9])


@settings(max_examples=60, deadline=None)
@given(steps=st.lists(st.tuples(random_scans(), _poses, _gaps_s), min_size=1, max_size=4))
def test_random_scans_raise_only_scan_rejected_and_give_finite_discs(steps) -> None:
    state = initial_state()
    t_s = 0.0
    for k, (scan, (x_m, y_m, theta_rad), gap_s) in enumerate(steps):
        t_s += gap_s
        odom = Odom(
            t_s=t_s, tick=k, x_m=x_m, y_m=y_m, theta_rad=theta_rad, v_mps=0.0, omega_radps=0.0
        )
        try:
            state, diag = update(state, replace(scan, t_s=t_s), odom, CFG)
        except ScanRejected:
            continue
        assert diag.detections <= diag.segments <= diag.returns
        assert np.isfinite(static_points(state)).all()
        for t_pred in (t_s, t_s + 0.05, t_s + 0.5, t_s + 5.0):
            for disc in predict_discs(
                state, t_pred, ego_radius_m=0.15, safety_margin_m=0.05, config=CFG
            ):
                assert all(math.isfinite(v) for v in disc), disc
                assert disc.distance_m >= 0.15 + CFG.robot_radius_m + 0.05
    assert all(np.isfinite(tr.cov_world).all() for tr in state.tracks)


def test_module_is_pure() -> None:
    """No clock, no I/O: no module of the perception package imports time or an I/O module."""
    import ast
    import importlib
    import inspect
    import pkgutil

    modules = [pc] + [
        importlib.import_module(info.name)
        for info in pkgutil.iter_modules(pc.__path__, prefix=pc.__name__ + ".")
    ]
    assert len(modules) >= 5  # the package itself, types, scan, segmentation, tracking, ...
    imported = {
        alias.name.split(".")[0]
        for module in modules
        for node in ast.walk(ast.parse(inspect.getsource(module)))
        if isinstance(node, (ast.Import, ast.ImportFrom))
        for alias in (
            node.names if isinstance(node, ast.Import) else [ast.alias(node.module or "")]
        )
    }
    assert "numpy" in imported  # the walk did see the kernels' imports
    assert imported.isdisjoint({"time", "datetime", "os", "socket", "zenoh", "logging", "random"})


def test_a_track_seen_once_is_dropped_after_two_misses() -> None:
    """A one-scan detection (a phantom) must not coast for max_coast_s as a disc."""
    model = lidar(noise_std_m=0.0)
    state = initial_state()
    for k, centers in enumerate([[(1.0, 0.5)], [], [], []]):
        scan, odom = make_scan(model, (0, 0, 0), centers, t_s=k * DT_S, tick=k)
        state, diag = update(state, scan, odom, CFG)
        assert len(state.tracks) == (1 if k < 2 else 0), k
    assert diag.dropped == 0  # dropped on the scan before


def test_kernel_parameters_are_the_config_fields_by_name() -> None:
    """The kernels read their parameters by field name; each field is the config's value, typed
    as the kernels are compiled for it (float64 or int64)."""
    cfg = replace(CFG, jump_m=0.2, min_points=4, accel_noise_mps2=1.5, init_speed_std_mps=0.3)
    seg = segmentation_params(cfg)
    for name in seg._fields:
        assert getattr(seg, name) == getattr(cfg, name), name
    assert type(seg.min_points) is int and type(seg.jump_m) is float
    trk = tracking_params(cfg)
    assert trk.jerk_psd == pytest.approx(1.5**2)
    assert trk.init_speed_var == pytest.approx(0.3**2)
    assert (trk.gate_m, trk.max_coast_s, trk.max_tracks) == (
        cfg.gate_m,
        cfg.max_coast_s,
        cfg.max_tracks,
    )

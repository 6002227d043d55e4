"""Mode vision's moving obstacles (issue 21): robot perception and the obstacle tracker on the
same scans, ray cast by the simulator from discs and walls we placed (the truth is known).

Tolerances: a walker's estimated velocity within 5 cm/s after 3 s of 10 Hz scans (as in
test_obstacles.py: the filter's speed σ settles near 3.5 cm/s); its predicted centre within
6 cm of the truth (the segment centroid pushed by π/4 of its half-width is exact only for a
disc seen from afar; seen from 1–2 m a 0.2 m disc's shows a few cm of bias).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from agent.build import build_controller
from agent.control.barriers import Disc, least_violating, pair_row
from agent.control.controller import Controller
from agent.control.modes import CbfMode
from agent.control.modes.cbf import nearest_discs, qp_rows
from agent.control.perception import initial_state, update
from agent.control.perception.obstacles import (
    OBSTACLE_PARAMS,
    ObstacleState,
    arc_line_rms_m,
    predict_moving_discs,
    update_obstacles,
    wall_chord_min_m,
)
from agent.control.perception.segmentation import (
    BeamTable,
    segment_kernel,
    segment_lines,
    segmentation_params,
)
from swarm.config.perception import PerceptionConfig
from swarm.messages import Odom
from swarm.scenario import load_scenario
from tests.unit.agent.test_perception import lidar, make_scan

CFG = PerceptionConfig()
DT_S = 0.1
EGO_R, MARGIN = 0.15, 0.05
ARENA = ((-3.0, -3.0), (3.0, 3.0))


def _run(centre0, velocity, radius_m: float, *, seed: int, scans: int = 30, arena=None):
    """(robot perception, obstacle state, true centre) after ``scans`` scans of an ego at rest
    at the origin watching one disc start at ``centre0`` and move at ``velocity``."""
    model = lidar(noise_std_m=0.01)
    rng = np.random.default_rng(seed)
    perception, obstacles = initial_state(), ObstacleState()
    centre = np.asarray(centre0, float)
    for k in range(scans):
        t = k * DT_S
        centre = np.asarray(centre0, float) + np.asarray(velocity, float) * t
        scan, odom = make_scan(
            model, (0.0, 0.0, 0.0), [centre], [radius_m], arena=arena, rng=rng, t_s=t, tick=k
        )
        perception, _ = update(perception, scan, odom, CFG)
        obstacles = update_obstacles(
            obstacles, scan, odom, CFG, claimed=perception.robot_segments, arena=arena
        )
    return perception, obstacles, centre


@pytest.mark.parametrize("seed", range(4))
def test_a_moving_robot_is_a_robot_track_only(seed: int) -> None:
    """A robot-sized disc at 0.2 m/s: one robot track, no moving obstacle, no static point."""
    perception, obstacles, centre = _run((1.5, -0.8), (0.0, 0.2), 0.15, seed=seed)
    assert len(perception.tracks) == 1
    assert obstacles.moving == ()
    static = obstacles.static_points_world
    assert static.shape[0] == 0 or np.hypot(*(static - centre).T).min() > 0.3


@pytest.mark.parametrize("seed", range(4))
def test_a_walker_is_a_moving_disc_of_its_size_and_velocity(seed: int) -> None:
    v = (0.12 * math.cos(2.0 + seed), 0.12 * math.sin(2.0 + seed))
    _, obstacles, centre = _run((1.6, 0.4), v, 0.2, seed=seed, arena=ARENA)
    discs = predict_moving_discs(
        obstacles, 3.0, ego_radius_m=EGO_R, safety_margin_m=MARGIN, config=CFG
    )
    assert len(discs) == 1, obstacles.moving
    d = discs[0]
    assert math.hypot(d.vx_mps - v[0], d.vy_mps - v[1]) <= 0.05
    truth = centre + np.asarray(v) * (3.0 - 2.9)  # the last scan was at 2.9 s
    assert math.hypot(d.x_m - truth[0], d.y_m - truth[1]) <= 0.06
    # Never smaller than the real walker's barrier distance, never more than the cap beyond.
    assert EGO_R + 0.2 + MARGIN <= d.distance_m <= EGO_R + 0.2 + MARGIN + 0.06 + CFG.inflation_max_m
    assert d.share == 1.0
    # The walker's returns left the static set; the walls' stayed in it.
    static = obstacles.static_points_world
    assert np.hypot(*(static - centre).T).min() > 0.3
    assert static.shape[0] > 100


def test_the_velocity_uncertainty_widens_the_disc() -> None:
    _, obstacles, _ = _run((1.6, 0.4), (-0.1, 0.05), 0.2, seed=7)
    kw = {"ego_radius_m": EGO_R, "safety_margin_m": MARGIN, "config": CFG}
    now = predict_moving_discs(obstacles, 3.0, horizon_s=0.0, **kw)[0]
    ahead = predict_moving_discs(obstacles, 3.0, horizon_s=1.0, **kw)[0]
    m = obstacles.moving[0]
    sigma_v = math.sqrt(
        np.linalg.eigvalsh(np.array([[m.v_cov[0], m.v_cov[1]], [m.v_cov[1], m.v_cov[2]]]))[-1]
    )
    assert ahead.distance_m - now.distance_m == pytest.approx(2.0 * sigma_v, rel=1e-9)
    assert sigma_v > 0.0


def test_wall_pieces_between_occluders_are_wall_with_a_known_arena() -> None:
    """Two posts in front of a wall cut it into pieces; the ego driving by makes the pieces'
    ends slide. With the arena known they are wall, never tracks; without it a piece shorter
    than the straightness rule's chord (here 0.3 m long) is still tracked (what the arena rule
    adds)."""
    model = lidar(noise_std_m=0.01)
    posts = [(0.0, 2.2), (0.8, 2.2)]
    near_wall = {None: 0, ARENA: 0}
    for arena in (None, ARENA):
        rng = np.random.default_rng(3)
        state = ObstacleState()
        for k in range(30):
            t = k * DT_S
            pose = (-1.0 + 0.2 * t, 0.5, 0.0)
            scan, odom = make_scan(
                model, pose, posts, [0.15, 0.15], arena=ARENA, rng=rng, t_s=t, tick=k
            )
            state = update_obstacles(state, scan, odom, CFG, arena=arena)
            if arena is not None:
                assert state.moving == (), f"scan {k}: {state.moving}"
        near_wall[arena] = sum(1 for tr in state.tracking.tracks if tr.x_world[1] > 2.7)
    assert near_wall[ARENA] == 0
    assert near_wall[None] > 0


WALL_Y = 3.0  # the arena's top wall, seen from (0, 1.5) facing it
# The hidden-ends rule is off by default (docs/decisions.md, Wall pieces without a known arena:
# it took a walker half hidden behind a post for wall); these tests check it as built.
HIDDEN_ON = OBSTACLE_PARAMS._replace(wall_hidden_ends=True)
LINE_OFF = HIDDEN_ON._replace(wall_line_sigmas=0.0)  # no segment is straight enough


def _in_front_of_the_wall(centres0, radii, speed_mps: float, *, seed: int, params):
    """Per scan, the moving obstacles of an ego at rest at (0, 1.5) facing the top wall while
    the discs at ``centres0`` move along +x at ``speed_mps``; no arena given to perception
    (the scan still has the walls)."""
    model = lidar(noise_std_m=0.01)
    rng = np.random.default_rng(seed)
    perception, obstacles = initial_state(), ObstacleState()
    out = []
    for k in range(40):
        t = k * DT_S
        centres = np.asarray(centres0, float) + np.array([speed_mps, 0.0]) * t
        scan, odom = make_scan(
            model, (0.0, 1.5, 0.0), centres, radii, arena=ARENA, rng=rng, t_s=t, tick=k
        )
        perception, _ = update(perception, scan, odom, CFG)
        obstacles = update_obstacles(
            obstacles, scan, odom, CFG, params, claimed=perception.robot_segments
        )
        out.append((centres, obstacles.moving))
    return out


def _on_wall(m) -> bool:
    return bool(np.all(np.abs(m.points_world[:, 1] - WALL_Y) <= 0.05))  # 5σ of range noise


@pytest.mark.parametrize("speed_mps", [0.1, 0.15, 0.25])
def test_wall_pieces_between_moving_robots_are_wall_without_an_arena(speed_mps: float) -> None:
    """Three robots drive along y = 2.4, 0.6 m in front of the wall, and cut it into pieces
    whose ends slide with them. Straight and longer than any body's chord, the pieces are wall:
    no moving track on the wall on any scan, 4 seeds. Without the straightness rule the same
    scans give wall tracks that move (what the rule is for)."""
    robots = [(-1.5, 2.4), (-0.6, 2.4), (0.3, 2.4)]
    for seed in range(4):
        for params, want in ((HIDDEN_ON, False), (LINE_OFF, True)):
            runs = _in_front_of_the_wall(robots, [0.15] * 3, speed_mps, seed=seed, params=params)
            on_wall = [m for _, moving in runs for m in moving if _on_wall(m)]
            assert bool(on_wall) is want, (seed, params.wall_line_sigmas, on_wall[:2])


@pytest.mark.parametrize("radius_m", [0.2, 0.3])
@pytest.mark.parametrize("speed_mps", [0.1, 0.25])
def test_a_walker_in_front_of_the_same_wall_is_still_moving(
    radius_m: float, speed_mps: float
) -> None:
    """A walker disc along y = 2.4 in front of the wall: its arc is too curved to be wall. It is
    a moving track on every scan from the 20th (min_hits and the speed's σ test take up to
    17 scans at 0.1 m/s), with its velocity within 5 cm/s at the end and its
    points on its surface; never a wall track. As many moving scans as without the rule."""
    for seed in range(3):
        runs = _in_front_of_the_wall(
            [(-1.0, 2.4)], [radius_m], speed_mps, seed=seed, params=HIDDEN_ON
        )
        for k, (centres, moving) in enumerate(runs):
            assert not any(_on_wall(m) for m in moving), (seed, k)
            if k < 20:
                continue
            assert len(moving) == 1, (seed, k, moving)
            dist = np.hypot(*(moving[0].points_world - centres[0]).T)
            assert np.abs(dist - radius_m).max() <= 0.05  # 5σ of range noise
        m = runs[-1][1][0]
        assert math.hypot(m.v_mps[0] - speed_mps, m.v_mps[1]) <= 0.05
        off = _in_front_of_the_wall(
            [(-1.0, 2.4)], [radius_m], speed_mps, seed=seed, params=LINE_OFF
        )
        assert [len(m) for _, m in runs] == [len(m) for _, m in off]


def test_the_wall_chord_bound_is_the_arc_rms_of_the_largest_body() -> None:
    """Oracle: the smallest singular value of 2001 evenly spread arc points (centred), over
    √n, is their RMS distance to the TLS line. At the bound the largest body's arc is 4 cm
    (2 × the 2σ straightness bound) off its line to 1e-4 m (the discrete sampling); smaller
    bodies that can span it are more curved over it; a disc whose half circle is flatter gets 2r."""
    p = OBSTACLE_PARAMS
    target = 2.0 * p.wall_line_sigmas * CFG.meas_std_m
    chord = wall_chord_min_m(p.body_radius_max_m, target)

    def rms(radius: float, chord_m: float) -> float:
        x = np.linspace(-chord_m / 2, chord_m / 2, 2001)
        pts = np.column_stack([x, np.sqrt(radius**2 - x**2)])
        pts -= pts.mean(axis=0)
        return float(np.linalg.svd(pts, compute_uv=False)[-1] / math.sqrt(len(x)))

    assert 0.4 < chord < 2.0 * p.body_radius_max_m
    assert rms(p.body_radius_max_m, chord) == pytest.approx(target, abs=1e-4)
    assert arc_line_rms_m(0.2, 0.35) == pytest.approx(rms(0.2, 0.35), abs=1e-4)
    for radius in np.linspace(chord / 2, p.body_radius_max_m, 5):  # smaller cannot span it
        assert rms(float(radius), chord) >= target - 1e-4
    assert wall_chord_min_m(0.1, 0.1) == pytest.approx(0.2)


def _lines_of(ranges: np.ndarray, *, rad: float = 0.1):
    """(rms, chord, hidden) of every segment of a 360-beam scan with these ranges, with the
    segment's beams, through segment_kernel and segment_lines as update_obstacles calls them."""
    n = ranges.size
    ang = np.arange(n) * (2 * math.pi / n)
    beams = BeamTable(ranges, np.cos(ang), np.sin(ang), True, 2 * math.pi / n, 0.12, 3.5)
    xy, r, beam, starts, ends = segment_kernel(beams, segmentation_params(CFG))
    rms, chord, hidden = segment_lines(beams, xy, r, beam, starts, ends, rad)
    return xy, beam, starts, ends, rms, chord, hidden


def test_segment_lines_match_a_numpy_line_fit_and_hand_made_ends() -> None:
    """A flat piece at x = 2 on beams 10–25 (a wall seen head-on, ranges 2/cos): its RMS and
    chord against the SVD line fit and the end points computed here (1e-9: a few operations);
    whether its ends are hidden, by hand: nearer returns on both sides yes; one side farther
    (a silhouette edge) or nothing there (short of the range limit) no; nothing there with the
    end within ``rad`` of the 3.5 m limit yes, but not on both sides (a body near the limit)."""
    ang = np.arange(360) * (2 * math.pi / 360)

    def scan(left: float, right: float, x_m: float = 2.0) -> np.ndarray:
        ranges = np.full(360, np.inf)
        ranges[10:26] = x_m / np.cos(ang[10:26])
        ranges[9], ranges[26] = left, right
        return ranges

    cases = [
        (scan(1.0, 1.2), True),
        (scan(1.0, 3.3), False),
        (scan(np.inf, 1.0), False),
        (scan(np.inf, 1.0, x_m=3.5 * math.cos(ang[10]) - 0.05), True),
    ]
    near_limit = scan(np.inf, np.inf)
    near_limit[10:26] = 3.45  # an arc about the sensor, both ends 5 cm short of the limit
    for ranges, want in [*cases, (near_limit, False)]:
        xy, beam, starts, ends, rms, chord, hidden = _lines_of(ranges)
        (j,) = np.flatnonzero(beam[starts] == 10)
        pts = xy[:, starts[j] : ends[j] + 1].T
        assert ends[j] - starts[j] + 1 == 16
        c = pts - pts.mean(axis=0)
        assert rms[j] == pytest.approx(np.linalg.svd(c, compute_uv=False)[-1] / 4.0, abs=1e-9)
        assert chord[j] == pytest.approx(float(np.hypot(*(pts[-1] - pts[0]))), abs=1e-9)
        assert rms[j] < 1e-9 or ranges is near_limit  # on a line
        assert bool(hidden[j]) is want


def test_a_wall_piece_cut_by_the_range_limit_is_wall() -> None:
    """From (0, 0.5) the top wall leaves the 3.5 m range at x ≈ ±2.4: the piece between the
    leftmost robot and the range limit grows from nothing as the robot drives right, shorter
    than the chord bound for its first scans. Its ends are hidden (a robot; the range): wall
    once it has the ``wall_line_min_points`` returns a line fit needs, and no such piece is a
    moving track, 4 seeds; without the hidden-ends rule it is. (Slivers of fewer returns can
    still move: docs/decisions.md.)"""
    model = lidar(noise_std_m=0.01)
    robots = np.array([(-1.5, 2.3), (-0.6, 2.3), (0.3, 2.3)])
    no_hidden = OBSTACLE_PARAMS
    for seed in range(4):
        for params, want in ((HIDDEN_ON, False), (no_hidden, True)):
            rng = np.random.default_rng(seed)
            perception, obstacles = initial_state(), ObstacleState()
            seen = False
            for k in range(40):
                t = k * DT_S
                scan, odom = make_scan(
                    model,
                    (0.0, 0.5, 0.0),
                    robots + np.array([0.2 * t, 0.0]),
                    [0.15] * 3,
                    arena=ARENA,
                    rng=rng,
                    t_s=t,
                    tick=k,
                )
                perception, _ = update(perception, scan, odom, CFG)
                obstacles = update_obstacles(
                    obstacles, scan, odom, CFG, params, claimed=perception.robot_segments
                )
                seen |= any(
                    _on_wall(m) and len(m.points_world) >= params.wall_line_min_points
                    for m in obstacles.moving
                )
            assert seen is want, (seed, params.wall_hidden_ends)


def test_arena_known_false_hides_the_arena_from_the_controller_only() -> None:
    scenario = load_scenario("vision_walkers")
    assert build_controller(scenario, 0).arena == ARENA
    lab = replace(scenario, control=replace(scenario.control, arena_known=False))
    assert lab.arena is not None and build_controller(lab, 0).arena is None


def test_claimed_must_match_the_segments() -> None:
    scan, odom = make_scan(lidar(), (0.0, 0.0, 0.0), [(1.0, 0.0)], [0.2], t_s=1.0)
    with pytest.raises(ValueError, match="claimed"):
        update_obstacles(ObstacleState(), scan, odom, CFG, claimed=np.ones(99, np.bool_))


def test_least_violating_on_an_interval_matches_a_fine_grid() -> None:
    """Against an oracle on an asymmetric interval (mode vision's z_t box): the best of
    200 001 grid points; the slacks differ by at most max|a|·step."""
    rng = np.random.default_rng(5)
    for _ in range(200):
        lo, hi = -rng.uniform(0.1, 1.0), rng.uniform(-0.05, 1.0)
        lo, hi = min(lo, hi), max(lo, hi)
        grid = np.linspace(lo, hi, 200_001)
        rows = [(rng.uniform(-1, 1), rng.uniform(-0.5, 0.5)) for _ in range(rng.integers(1, 6))]
        x = least_violating(rows, lo, hi)
        slack = np.min([a * grid - b for a, b in rows], axis=0)
        assert lo <= x <= hi
        assert min(a * x - b for a, b in rows) >= slack.max() - (grid[1] - grid[0]) - 1e-12


def _vision_robot_at_rest() -> tuple[Controller, CbfMode, Odom]:
    """A vision controller and its mode, the robot at rest at the origin heading +x."""
    ctrl = build_controller(load_scenario("vision"), 0)
    mode = ctrl.impl
    assert isinstance(mode, CbfMode)
    odom = Odom(t_s=5.0, tick=250, x_m=0.0, y_m=0.0, theta_rad=0.0, v_mps=0.0, omega_radps=0.0)
    return ctrl, mode, odom


def test_an_infeasible_qp_with_a_walker_backs_away_instead_of_braking() -> None:
    """The fallback of an infeasible QP for a vision robot at rest heading +x with one disc
    at its front left: standing, it brakes (z = 0 at rest); closing on the robot at 0.14 m/s,
    the robot reverses as hard as it may (the row's slack grows with −z_t)."""
    ctrl, mode, odom = _vision_robot_at_rest()
    lo, hi = -1.0, 1.0
    p, v = (0.0, 0.0), (0.0, 0.0)
    for moving, want in ((False, 0.0), (True, lo)):
        vx, vy = (-0.1, -0.1) if moving else (0.0, 0.0)
        walker = Disc(0.45, 0.3, vx, vy, 0.0, 0.0, 0.5, 1.0)
        rows = qp_rows(
            [pair_row(p, v, walker, ctrl.config.k1_per_s, ctrl.config.k2_per_s2)],
            heading=(1.0, 0.0),
            box=(lo, hi, 0.0, 0.0),
        )
        z = mode._fallback(rows, 0, [walker], odom, 0.02, box=(lo, hi))
        assert z == pytest.approx((want, 0.0), abs=1e-12)


def test_the_walker_fallback_never_backs_into_a_robot_braking_would_keep_clear_of() -> None:
    """The same robot, a walker closing faster, and a robot standing 0.4 m behind it: the
    least-violating z_t over both rows breaks that robot's row, which braking (z_t = 0)
    meets; guarded, the robot backs away only until that row is active (docs/decisions.md)."""
    ctrl, mode, odom = _vision_robot_at_rest()
    lo, hi = -1.0, 1.0
    p, v = (0.0, 0.0), (0.0, 0.0)
    k1, k2 = ctrl.config.k1_per_s, ctrl.config.k2_per_s2
    robot = Disc(-0.4, 0.0, 0.0, 0.0, 0.0, 0.0, 0.35, 0.5)
    walker = Disc(0.45, 0.3, -0.3, -0.3, 0.0, 0.0, 0.5, 1.0)
    rows = qp_rows(
        [pair_row(p, v, robot, k1, k2), pair_row(p, v, walker, k1, k2)],
        heading=(1.0, 0.0),
        box=(lo, hi, 0.0, 0.0),
    )
    ax, ay, b, _ = rows[2]  # the robot's row: met by braking
    assert -b > 0.0
    free = mode._fallback(rows, 0, [walker], odom, 0.02, box=(lo, hi))
    assert ax * free[0] + ay * free[1] - b < -1e-3  # unguarded: it backs into the robot
    z = mode._fallback(rows, 1, [walker], odom, 0.02, box=(lo, hi))
    assert ax * z[0] + ay * z[1] - b == pytest.approx(0.0, abs=1e-12)  # backs to the row
    assert free[0] < z[0] < 0.0 and z[1] == 0.0


def test_a_crowd_keeps_its_nearest_robot_tracks_in_their_own_order() -> None:
    """15 tracks for 12 rows: the 12 whose surfaces are nearest stay, in track order (the far
    ones early in the list are the ones dropped); 12 or fewer come back as they are."""
    rng = np.random.default_rng(5)
    far = [Disc(3.0 + k, 0.0, 0.0, 0.0, 0.0, 0.0, 0.35, 1.0) for k in range(3)]
    near = [
        Disc(*rng.uniform(-1.0, 1.0, 2), 0.0, 0.0, 0.0, 0.0, rng.uniform(0.3, 0.5), 1.0)
        for _ in range(12)
    ]
    assert nearest_discs([near[0], *far, *near[1:]], (0.0, 0.0), 12) == near
    # The barrier distance counts: a larger disc farther off can be nearer by its surface.
    small = Disc(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.35, 1.0)
    big = Disc(1.6, 0.0, 0.0, 0.0, 0.0, 0.0, 1.5, 1.0)
    assert nearest_discs([small, big], (0.0, 0.0), 1) == [big]
    assert nearest_discs(near, (5.0, 5.0), 12) == near

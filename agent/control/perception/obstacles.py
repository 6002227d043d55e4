"""Tracks of every obstacle in the scan that is not wall, whatever its size (issue 21).

Per scan: the returns are cut into segments as mode vision cuts them
(:func:`~agent.control.perception.segmentation.segment_kernel`); a segment wider than
``wall_half_width_m`` is wall and stays static points, and so is a **straight** one too long to
be a body: its returns lie within ``wall_line_sigmas`` range-noise σ (RMS) of their
total-least-squares line and its end points are at least :func:`wall_chord_min_m` apart, the
chord over which the arc of the largest body (``body_radius_max_m``) is curved well beyond that
bound (docs/theory/vision.md, section 6); a straight segment of any length is wall too when
both its ends are hidden (the beam beyond each returns nearer, or nothing at the range limit;
one of them nearer):
seen through a gap, while a body seen whole has silhouette edges. No disc of that size or
smaller passes the first test, so a piece of wall between occluders, whose ends slide as they
move, is never a track; nor is a flat-sided moving thing longer than that chord, or one seen
only between nearer things (they stay static points). Segments the robot tracker holds are
never wall. Every other segment is one detection:
its centroid, pushed away from the sensor by ``π/4`` of its half-width (the centroid of the
visible half of a disc seen from afar lies ``πr/4`` in front of its centre, so a viewpoint that
changes does not read as motion), with a position standard deviation of ``meas_std_m +
meas_std_per_width·half-width`` (the shape of a partly seen body, not the range noise,
dominates). The detections go through mode vision's filter
(:func:`~agent.control.perception.tracking.filter_kernel`: constant acceleration, gated greedy
nearest neighbour, born on every unmatched detection at rest, dropped when unseen for
``max_coast_s`` or a one-scan phantom).

A track is **moving** when it was seen on this scan, on at least ``min_hits`` scans, and its
speed exceeds both ``static_speed_mps`` and ``moving_sigmas`` standard deviations of the speed
along its own direction (once moving, it stays so while faster than ``static_speed_mps``:
no flicker at the threshold). A moving track hands its segment's points, velocity, velocity
covariance and acceleration to the controller (:class:`MovingObstacle`); every other return is a
static point, as cheap as before. Pure code, no I/O, no clock.

Mode vision runs this beside its robot perception on the same scan. The segments the robot
tracker holds (``claimed``, from :attr:`PerceptionState.robot_segments`) are still tracked
here, but a claimed segment of a robot's size is never a moving obstacle (nor static points):
a robot is one robot track, never also an obstacle. A claimed segment larger than a robot (a
walker seen from close by, whose visible arc fits a robot's circle) stays a moving obstacle, of
its own size and with the velocity its track has learnt. :func:`predict_moving_discs` turns
the moving tracks into second-order barrier discs.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from agent.control.barriers import Disc
from agent.control.perception.kernel import freeze
from agent.control.perception.scan import beam_trig, checked
from agent.control.perception.segmentation import (
    BeamTable,
    segment_kernel,
    segment_lines,
    segmentation_params,
    valid_ranges,
)
from agent.control.perception.tracking import (
    TrackingParams,
    discs_kernel,
    filter_kernel,
    tracking_params,
)
from agent.control.perception.types import (
    EMPTY_POINTS,
    PerceptionState,
    ScanRejected,
    build,
    next_state,
    stacks,
)
from swarm.config.perception import PerceptionConfig
from swarm.messages import Odom, Scan

# The centroid of a half-disc's rim sampled evenly across its chord lies π/4 of the radius in
# front of the centre (the mean of √(r² − y²) over y uniform in [−r, r]).
_RIM_CENTROID_DEPTH = math.pi / 4.0


class ObstacleParams(NamedTuple):
    """How segments become obstacle tracks and when a track counts as moving."""

    wall_half_width_m: float = 0.6  # a segment wider than 2× this is wall, never tracked (m)
    # With a known arena, a segment whose returns lie this close to its walls (most of them)
    # is wall too: the pieces of wall between occluders are short, and the occluders moving
    # make them seem to walk (m).
    wall_tolerance_m: float = 0.05
    # A straight segment is wall (no arena needed): RMS distance to its line at most this many
    # range-noise σ (PerceptionConfig.meas_std_m; a wall's returns scatter σ·|cos incidence|
    # about it, so at 2σ and 5 returns a wall fails with p ≈ 2·10⁻⁴), at least this many
    # returns, and a chord no disc up to body_radius_max_m (robots, walkers) curves less over.
    wall_line_sigmas: float = 2.0
    wall_line_min_points: int = 5
    body_radius_max_m: float = 0.3
    # … and a straight segment of any length with both ends occluded (seen between nearer
    # things, or cut by the range) is wall too: a body seen whole has silhouette edges.
    wall_hidden_ends: bool = False
    # A claimed segment (mode vision: a robot track holds it) is left to that track when its
    # disc (MovingObstacle.radius_m) is no larger than a robot's radius plus this (m).
    robot_size_tolerance_m: float = 0.03
    meas_std_m: float = 0.02  # detection position std, fixed part (m)
    meas_std_per_width: float = 0.05  # … plus this × the segment's half-width
    static_speed_mps: float = 0.05  # slower than this is static whatever the covariance says
    moving_sigmas: float = 2.0  # the speed must exceed this many of its standard deviations
    min_hits: int = 3  # scans a track needs before it may count as moving
    # White-jerk intensity of the obstacle filter (m/s²/√s): people and carts change velocity
    # slowly; mode vision's 0.2 (for robots) leaves a walker's speed σ near 0.07 m/s, too
    # wide to tell 0.1 m/s from rest.
    accel_noise_mps2: float = 0.05


OBSTACLE_PARAMS = ObstacleParams()


class MovingObstacle(NamedTuple):
    """One moving track at the time of its scan, world frame."""

    track_id: int
    points_world: np.ndarray  # (n, 2) its segment's returns (m)
    v_mps: tuple[float, float]  # estimated velocity
    v_cov: tuple[float, float, float]  # its covariance [σxx, σxy, σyy] (m²/s²)
    a_mps2: tuple[float, float]  # estimated acceleration
    center_m: tuple[float, float]  # estimated centre
    half_width_m: float  # half the segment's width: the radius of a disc that covers it
    t_s: float  # the scan's stamp
    # About center_m: the larger of half_width_m and the farthest return of the segment, so
    # the disc holds every return seen even when the filtered centre lags the body.
    radius_m: float = 0.0


@dataclass(frozen=True)
class ObstacleState:
    """The obstacle tracks (as mode vision's robot tracks), their half-widths, and what the
    controller reads: the static points and the moving obstacles of the last scan."""

    tracking: PerceptionState = field(
        default_factory=lambda: PerceptionState((), 0, None, EMPTY_POINTS)
    )
    half_widths_m: tuple[float, ...] = ()  # per track, of its last detection
    moving: tuple[MovingObstacle, ...] = ()
    rejected_scans: int = 0  # scans refused (ScanRejected): the state was kept

    @property
    def static_points_world(self) -> np.ndarray:
        return self.tracking.static_points_world

    @property
    def moving_ids(self) -> frozenset[int]:
        return frozenset(m.track_id for m in self.moving) if self.moving else _NO_IDS


def update_obstacles(
    state: ObstacleState,
    scan: Scan,
    odom: Odom,
    config: PerceptionConfig,
    params: ObstacleParams = OBSTACLE_PARAMS,
    *,
    claimed: np.ndarray | None = None,
    arena: tuple[tuple[float, float], tuple[float, float]] | None = None,
) -> ObstacleState:
    """Fold one scan (with the odometry of the same tick) into the obstacle tracks (see the
    module docstring). A scan that :func:`~agent.control.perception.scan.checked` refuses,
    or that is not later than the previous one, keeps the state and counts it.

    ``claimed``: per segment of this scan (the order of
    :func:`~agent.control.perception.segmentation.segment_kernel` with ``config``), whether
    the robot tracker holds it: never static points, and a moving obstacle only when larger
    than a robot (see the module docstring).
    ``arena``: the known walls' (min corner, max corner); a segment that lies mostly within
    ``params.wall_tolerance_m`` of them is wall (static points, never tracked).

    Raises:
        ValueError: ``claimed`` does not have one entry per segment of this scan.
    """
    try:
        raw, inc_signed, rmin, rmax = checked(scan)
        t_s = float(scan.t_s)
        last = state.tracking.last_t_s
        if not math.isfinite(t_s) or (last is not None and not t_s > last):
            raise ScanRejected(f"Scan.t_s: {t_s} is not after the previous scan ({last})")
    except (ScanRejected, TypeError, ValueError):
        return _replace(state, rejected_scans=state.rejected_scans + 1)
    _, cos, sin = beam_trig(raw.size, float(scan.angle_min_rad), inc_signed)
    inc = abs(inc_signed)
    circular = raw.size * inc >= 2.0 * math.pi - 0.5 * inc
    beams = BeamTable(valid_ranges(raw, rmin, rmax), cos, sin, circular, inc, rmin, rmax)
    xy, seg_r, seg_beam, starts, ends = segment_kernel(beams, segmentation_params(config))
    c, s = math.cos(odom.theta_rad), math.sin(odom.theta_rad)
    sensor = np.array([odom.x_m, odom.y_m])
    world = np.empty((xy.shape[1], 2))
    world[:, 0] = c * xy[0] - s * xy[1] + sensor[0]
    world[:, 1] = s * xy[0] + c * xy[1] + sensor[1]
    skip = np.zeros(starts.size, np.bool_) if claimed is None else np.asarray(claimed, np.bool_)
    if skip.shape != starts.shape:
        raise ValueError(f"claimed: {skip.shape[0]} entries for {starts.size} segments")
    # A segment the robot tracker holds is a robot's (or a walker's) arc, never wall.
    wall = _straight_walls(beams, xy, seg_r, seg_beam, starts, ends, config, params) & ~skip
    if arena is not None:
        (x0, y0), (x1, y1) = arena
        gap = np.minimum(
            np.minimum(world[:, 0] - x0, x1 - world[:, 0]),
            np.minimum(world[:, 1] - y0, y1 - world[:, 1]),
        )
        on_wall = (gap <= params.wall_tolerance_m).astype(np.float64)
        for seg, (lo, hi) in enumerate(zip(starts.tolist(), ends.tolist(), strict=True)):
            wall[seg] |= 2.0 * on_wall[lo : hi + 1].sum() >= hi + 1 - lo
    seg_of_det, det, det_cov, det_range, det_hw = _detections(
        world, starts, ends, sensor, params, wall
    )
    dt = 0.0 if state.tracking.last_t_s is None else t_s - state.tracking.last_t_s
    track_params = obstacle_tracking_params(config, params)
    X, P, meta, last_seen, _, _, _, _, det_of = filter_kernel(
        stacks(state.tracking), t_s, dt, det, det_cov, det_range, track_params
    )
    old_hw = state.half_widths_m
    hw = [
        det_hw[j] if j >= 0 else (old_hw[src] if src >= 0 else 0.0)
        for j, src in zip(det_of.tolist(), meta[0].tolist(), strict=True)
    ]
    not_static = np.zeros(world.shape[0], np.bool_)
    for seg in np.flatnonzero(skip).tolist():  # the robot tracker's points are not static
        not_static[int(starts[seg]) : int(ends[seg]) + 1] = True
    robot_size_m = config.robot_radius_m + params.robot_size_tolerance_m
    tracking = next_state(
        state.tracking, t_s, tracks=(X, P, meta, last_seen), static_world=EMPTY_POINTS
    )
    moving: list[MovingObstacle] = []
    for k, tr in enumerate(tracking.tracks):
        j = int(det_of[k])
        was = tr.id in state.moving_ids
        if j < 0 or not is_moving(
            tr.x_world, tr.cov_world, hits=tr.hits, was_moving=was, params=params
        ):
            continue
        seg = seg_of_det[j]
        lo, hi = int(starts[seg]), int(ends[seg]) + 1
        x, p = tr.x_world, tr.cov_world
        pts = world[lo:hi]
        reach = float(np.sqrt(np.max(np.sum(np.square(pts - x[0:2]), axis=1))))
        if skip[seg] and max(float(hw[k]), reach) <= robot_size_m:
            continue  # a robot: its robot track has it
        not_static[lo:hi] = True
        moving.append(
            MovingObstacle(
                track_id=tr.id,
                points_world=freeze(world[lo:hi].copy()),
                v_mps=(float(x[2]), float(x[3])),
                v_cov=(float(p[2, 2]), float(p[2, 3]), float(p[3, 3])),
                a_mps2=(float(x[4]), float(x[5])),
                center_m=(float(x[0]), float(x[1])),
                half_width_m=float(hw[k]),
                t_s=t_s,
                radius_m=max(float(hw[k]), reach),
            )
        )
    static = freeze(world[~not_static]) if not_static.any() else freeze(world)
    tracking = _with_static(tracking, static)
    return ObstacleState(tracking, tuple(hw), tuple(moving), state.rejected_scans)


_NO_IDS: frozenset[int] = frozenset()

# A body's arc must be curved this many times the straightness bound: its measured RMS² is the
# arc's plus the noise's plus a cross term of σ 2·rms_arc·σ/√n, so at twice the bound (4σ) the
# noise would have to take 12σ² off, > 3.3 of that σ at n = 5 returns.
_ARC_RMS_FACTOR = 2.0


def _straight_walls(  # noqa: PLR0917 (private, one caller)
    beams: BeamTable,
    xy: np.ndarray,
    seg_r: np.ndarray,
    seg_beam: np.ndarray,
    starts: np.ndarray,
    ends: np.ndarray,
    config: PerceptionConfig,
    params: ObstacleParams,
) -> np.ndarray:
    """(S,) the segments that are straight pieces of wall (see the module docstring)."""
    rms_max = params.wall_line_sigmas * config.meas_std_m
    chord_min = wall_chord_min_m(params.body_radius_max_m, _ARC_RMS_FACTOR * rms_max)
    # An end at the range limit is hidden only within one jump of it (the wall goes on past
    # the range; a body's silhouette there is rarely so close to the limit).
    rms, chord, hidden = segment_lines(beams, xy, seg_r, seg_beam, starts, ends, config.jump_m)
    straight = (ends - starts + 1 >= params.wall_line_min_points) & (rms <= rms_max)
    return straight & ((chord >= chord_min) | (hidden & params.wall_hidden_ends))


@functools.cache
def wall_chord_min_m(radius_m: float, rms_m: float) -> float:
    """The shortest chord over which the arc of a disc of ``radius_m``, sampled evenly across
    its chord (a disc seen from afar), lies at an RMS distance of at least ``rms_m`` from its
    total-least-squares line; ``2·radius_m`` (no disc that size spans more) when even the
    half circle is flatter. The RMS grows with the chord: bisection."""
    if arc_line_rms_m(radius_m, 2.0 * radius_m) < rms_m:
        return 2.0 * radius_m
    lo, hi = 0.0, 2.0 * radius_m
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if arc_line_rms_m(radius_m, mid) >= rms_m else (mid, hi)
    return hi


def arc_line_rms_m(radius_m: float, chord_m: float) -> float:
    """RMS distance to their total-least-squares line of the points of a circular arc of
    ``radius_m`` over ``chord_m``, spread evenly along the chord: with x uniform on [−a, a]
    (a = chord/2), y = √(R² − x²) has mean (a√(R² − a²) + R² asin(a/R)) / 2a and the line is
    the chord's direction while Var y ≤ Var x = a²/3."""
    r, a = radius_m, min(0.5 * chord_m, radius_m)
    if a <= 0.0:
        return 0.0
    mean_y = (a * math.sqrt(r * r - a * a) + r * r * math.asin(a / r)) / (2.0 * a)
    var_y = r * r - a * a / 3.0 - mean_y * mean_y
    return math.sqrt(max(min(var_y, a * a / 3.0), 0.0))


def is_moving(
    x_world: np.ndarray,
    cov_world: np.ndarray,
    *,
    hits: int,
    was_moving: bool,
    params: ObstacleParams,
) -> bool:
    """The rule of the module docstring on one track's state [p, v, a] and covariance; a track
    moving on the previous scan stays moving while faster than ``static_speed_mps``."""
    vx, vy = float(x_world[2]), float(x_world[3])
    speed = math.hypot(vx, vy)
    if hits < params.min_hits or speed <= params.static_speed_mps:
        return False
    if was_moving:
        return True
    ux, uy = vx / speed, vy / speed
    var_along = (
        ux * ux * cov_world[2, 2] + 2.0 * ux * uy * cov_world[2, 3] + uy * uy * cov_world[3, 3]
    )
    return speed > params.moving_sigmas * math.sqrt(max(float(var_along), 0.0))


def _detections(  # noqa: PLR0917 (private, one caller)
    world: np.ndarray,
    starts: np.ndarray,
    ends: np.ndarray,
    sensor: np.ndarray,
    params: ObstacleParams,
    skip: np.ndarray,
) -> tuple[list[int], np.ndarray, np.ndarray, np.ndarray, list[float]]:
    """(segment of each detection, centres (D, 2), covariances (D, 2, 2), ranges (D,),
    half-widths) of the segments that are not wall and not in ``skip`` (see the module
    docstring)."""
    segs: list[int] = []
    centres: list[tuple[float, float]] = []
    stds: list[float] = []
    ranges: list[float] = []
    widths: list[float] = []
    for seg, (lo, hi) in enumerate(zip(starts.tolist(), ends.tolist(), strict=True)):
        if skip[seg]:
            continue
        pts = world[lo : hi + 1]
        span = pts.max(axis=0) - pts.min(axis=0)
        half_width = 0.5 * math.hypot(float(span[0]), float(span[1]))
        if half_width > params.wall_half_width_m:
            continue
        mean = pts.mean(axis=0)
        ray = mean - sensor
        dist = math.hypot(float(ray[0]), float(ray[1]))
        push = _RIM_CENTROID_DEPTH * half_width / dist if dist > 0.0 else 0.0
        centres.append((float(mean[0] + push * ray[0]), float(mean[1] + push * ray[1])))
        stds.append(params.meas_std_m + params.meas_std_per_width * half_width)
        ranges.append(dist)
        widths.append(half_width)
        segs.append(seg)
    n = len(segs)
    det = np.array(centres, dtype=np.float64).reshape(n, 2)
    cov = np.zeros((n, 2, 2))
    var = np.square(np.array(stds, dtype=np.float64))
    cov[:, 0, 0] = var
    cov[:, 1, 1] = var
    return segs, det, cov, np.array(ranges, dtype=np.float64), widths


def obstacle_tracking_params(
    config: PerceptionConfig, params: ObstacleParams = OBSTACLE_PARAMS
) -> TrackingParams:
    """Mode vision's filter parameters with the obstacles' jerk intensity."""
    return tracking_params(config)._replace(jerk_psd=params.accel_noise_mps2**2)


def predict_moving_discs(
    state: ObstacleState,
    t_s: float,
    *,
    ego_radius_m: float,
    safety_margin_m: float,
    config: PerceptionConfig,
    inflation_sigmas: float = 2.0,
    horizon_s: float = 1.0,
    params: ObstacleParams = OBSTACLE_PARAMS,
) -> list[Disc]:
    """Every moving obstacle predicted to ``t_s`` as a barrier disc, as
    :func:`~agent.control.perception.predict_discs` predicts a robot track (constant
    acceleration, full responsibility) with the obstacle's own radius
    (:attr:`MovingObstacle.radius_m`).

    ``distance_m = ego_radius_m + radius_m + safety_margin_m + min(κ (σ_pos + horizon_s·σ_vel),
    inflation_max_m)``, κ = ``inflation_sigmas``, σ_pos and σ_vel the standard deviations of the
    predicted position and velocity along their worst directions: the true obstacle stays in the
    inflated disc for ``horizon_s`` ahead however its velocity errs within κσ (the velocity's
    uncertainty in the margin; docs/theory/vision.md, "Moving obstacles")."""
    moving = state.moving
    if not moving:
        return []
    by_id = {tr.id: tr for tr in state.tracking.tracks}
    tracks = [by_id[m.track_id] for m in moving]
    X0 = np.array([tr.x_world for tr in tracks], dtype=np.float64)
    P0 = np.array([tr.cov_world for tr in tracks], dtype=np.float64)
    last_seen = np.array([tr.last_seen_t_s for tr in tracks], dtype=np.float64)
    t_scan = moving[0].t_s
    t_now = max(float(t_s), t_scan)
    if t_now - t_scan > config.max_coast_s:  # the next scan deletes them (as robot tracks)
        return []
    base = ego_radius_m + safety_margin_m
    cap = float(config.inflation_max_m)
    track_args: tuple[Any, ...] = tuple(obstacle_tracking_params(config, params))  # see .kernel
    rows = discs_kernel(
        X0,
        P0,
        last_seen,
        t_now,
        t_now - t_scan,
        track_args,
        float(inflation_sigmas),
        cap,
        base,
    )
    discs = []
    for m, row, p in zip(moving, rows.tolist(), P0, strict=True):
        sigma_v = math.sqrt(max(float(np.linalg.eigvalsh(p[2:4, 2:4])[-1]), 0.0))
        inflation = min(row[6] - base + inflation_sigmas * horizon_s * sigma_v, cap)
        row[6] = base + m.radius_m + inflation
        discs.append(Disc._make(row))
    return discs


def _with_static(tracking: PerceptionState, static: np.ndarray) -> PerceptionState:
    """``tracking`` with its static points replaced (its stacks kept)."""
    return build(PerceptionState, {**tracking.__dict__, "static_points_world": static})


def _replace(state: ObstacleState, *, rejected_scans: int) -> ObstacleState:
    return ObstacleState(state.tracking, state.half_widths_m, state.moving, rejected_scans)

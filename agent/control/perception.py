"""Perception for mode ``vision`` (lab section 1.4): robots and static obstacles from one scan.

Pure code: no I/O, no clock (time comes from message stamps), no randomness. One call of
:func:`update` per scan; :func:`predict_discs` and :func:`static_points` at any control tick.

Pipeline, per scan (all arrays in the body frame until step 4):

1. **Points** (:func:`scan_to_points_body`): beam i at ``angle_min + i·increment``; NaN, inf and
   ranges outside [range_min, range_max] are no return. A scan whose beams do not fit in one
   turn (``beams·|increment| > 2π``) or whose header is not finite is rejected
   (:class:`ScanRejected`); the caller counts it.
2. **Segmentation** of the returns in beam order, circularly when the scan covers the full turn
   (the last beam then neighbours the first). A segment ends where more than ``max_gap_beams``
   beams are missing or where two consecutive returns are farther apart than
   ``jump_m + jump_spacing_factor · r · Δφ`` (r the nearer of the two ranges, Δφ their angular
   separation): r·Δφ is the point spacing on a surface facing the sensor, so the threshold grows
   with range and tolerates walls seen obliquely (incidence up to acos(1/factor)).
3. **Classification.** A segment is a candidate robot when it has at least ``min_points`` returns,
   no more beams than a disc of radius r = ``robot_radius_m`` can cover at that range, and a
   chord (first to last point) ≤ 2r + ``chord_tolerance_m`` (the visible chord of a disc is at
   most 2r, and range noise barely changes it: the end rays are tangent to the disc). Its centre
   is fitted with the radius fixed at the *known* r: Gauss–Newton on Σ(‖pᵢ − c‖ − r)² from "the
   mean point pushed r further along its ray", ``fit_iterations`` steps, all candidates at once.
   The fit is accepted (a robot detection) when it is finite and well conditioned, its RMS
   residual is ≤ ``fit_residual_max_m``, the centre lies behind the points (farther from the
   sensor than their mean), the points cover an arc ≥ ``min_arc_rad`` around it, and **free
   space** agrees: none of the ``max_gap_beams + 1`` beams beyond either end of the segment
   returned from behind the fitted disc (shrunk by ``edge_tolerance_m``) — a beam that went
   through the disc proves there is none (a beam without return proves nothing: dropouts).
   This is what tells a short piece of wall from a robot: the circle through a flat piece
   extends past its ends, where the wall's own next returns are. A segment occluded at both
   ends (nearer returns, or range_max, right beside both ends) has no free edge to check; it
   must then have ``min_points + 2`` returns and be curved (the circle fits it better than a
   straight line). The centre covariance is the Gauss–Newton one, s²(UᵀU)⁻¹ (U the unit vectors
   centre → point), s the larger of ``meas_std_m`` and the fit's own residual scale. Every
   other return — walls, obstacles of another size, fragments — is a **static point**; the
   ``static_points_max`` closest to the sensor over the whole scan are kept (the closest are the
   ones that can constrain soonest).
4. **World frame** through ``world_from_body`` (the odometry pose at the scan's time).
5. **Tracking.** A constant-acceleration Kalman filter per track, state
   x = [px, py, vx, vy, ax, ay] in the world frame, driven by white jerk whose power spectral
   density is ``accel_noise_mps2² / 1 s`` (the acceleration random-walks by about
   ``accel_noise_mps2`` per √s). A constant-acceleration model is what the second-order CBF
   needs (it consumes the neighbour's acceleration); new tracks start at rest with the priors
   ``init_speed_std_mps`` and ``init_accel_std_mps2``, which also keep the acceleration estimate
   from chasing position noise. Association is gated nearest neighbour, globally greedy by
   Euclidean distance (the closest track–detection pair of all is matched first), so that two
   robots crossing in front of the sensor keep their identities: the one in front matches its
   own track at centimetres while the one behind coasts. Unmatched detections start tracks
   (closest to the sensor first, at most ``max_tracks``; the points of a detection that finds no
   room become static points). A track unseen for more than ``max_coast_s`` is deleted, and so
   is a track seen on one scan only and missed on the next two: a one-scan phantom (say, a
   piece of wall next to a dropout) does not coast for a second as a disc.

Between scans, :func:`predict_discs` extrapolates every track with constant acceleration and
hands the CBF-QP one :class:`~agent.control.barriers.Disc` per track with share 1 (a robot seen
by LIDAR does not tell us it cooperates) and the barrier distance inflated by
``inflation_sigmas`` times the predicted position standard deviation.

Known limits (all on the conservative side: what is not a robot track is a static point).
Obstacles whose radius is within ~``chord_tolerance_m`` of ``robot_radius_m`` can pass for
robots far away (in simulation with σ = 1 cm, a 0.2 m obstacle beyond 2 m does in a few % of
scans). A robot closer to a wall than ``jump_m`` merges into the wall's segment. A robot with
fewer than ``min_points`` returns (far, or almost hidden) is only static points. Tracks live in
the odometry's world frame: they are as good as the odometry over ``max_coast_s``.

Cost: numpy's per-call overhead dominates (a few hundred calls per scan, ~1–2 µs each on the
2 GHz vCPUs this was measured on); a 360-beam scan with 10 robots in view and walls costs
~0.85 ms per update() and ~80 µs per predict_discs(), independent of the machine's load.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from agent.control.barriers import Disc
from agent.control.config import ConfigError
from swarm.messages import Odom, Scan

# Slack on "the beams fit in one turn" (rad): the same as the Scan decoder's, wide enough for a
# float32 angle_increment times a few thousand beams.
_FULL_TURN_TOL_RAD = 1.0e-6
# UᵀU of a fit with a smaller determinant than this (dimensionless, unit vectors) is singular:
# all points seen from the centre in nearly one direction; the fit is rejected.
_MIN_NORMAL_DET = 1.0e-9

_EMPTY_POINTS = np.zeros((0, 2))
_EMPTY_POINTS.setflags(write=False)


class ScanRejected(ValueError):  # noqa: N818 (the name the callers know)
    """A scan (or its odometry) cannot be used; the message says why. The caller counts it."""


# ------------------------------------------------------------------------------------------------
# Configuration


@dataclass(frozen=True)
class PerceptionConfig:
    # --- what is being looked for -------------------------------------------------------------
    robot_radius_m: float = 0.15  # known radius of every other robot (m)
    # --- segmentation ----------------------------------------------------------------------------
    jump_m: float = 0.10  # consecutive returns farther apart than this split a segment (m) …
    jump_spacing_factor: float = 3.0  # … plus this × r·Δφ, the spacing on a facing surface (≥ 1)
    max_gap_beams: int = 2  # missing beams (dropouts) tolerated inside a segment (≥ 0)
    # --- classification ----------------------------------------------------------------------
    min_points: int = 3  # fewest returns of a robot detection (≥ 3: the fit has 2 unknowns)
    fit_residual_max_m: float = 0.025  # largest RMS residual of an accepted circle fit (m)
    chord_tolerance_m: float = 0.01  # a robot's chord may exceed 2·robot_radius_m by this (m)
    min_arc_rad: float = 0.35  # smallest arc the points cover around the fitted centre (rad)
    edge_tolerance_m: float = 0.03  # a beam beside a robot may cut its disc this deep (m)
    fit_iterations: int = 2  # Gauss–Newton steps of the fixed-radius circle fit (≥ 1)
    meas_std_m: float = 0.01  # standard deviation of one range return (m): fit covariance
    # --- tracking --------------------------------------------------------------------------------
    gate_m: float = 0.3  # largest distance predicted track ↔ detection that can associate (m)
    accel_noise_mps2: float = 0.2  # white-jerk intensity: acceleration random walk per √s (m/s²)
    init_speed_std_mps: float = 0.3  # prior std of each velocity component of a new track (m/s)
    init_accel_std_mps2: float = 0.1  # prior std of each acceleration component, new track (m/s²)
    max_coast_s: float = 1.0  # a track unseen for longer than this is deleted (s)
    max_tracks: int = 16  # most tracks kept at once (≥ 1)
    # --- what the controller gets ----------------------------------------------------------
    static_points_max: int = 64  # closest non-robot returns kept as static points (≥ 0)
    inflation_max_m: float = 0.3  # cap on the uncertainty inflation of a disc's distance (m)

    def __post_init__(self) -> None:
        ints_min = {"max_gap_beams": 0, "min_points": 3, "fit_iterations": 1, "max_tracks": 1}
        ints_min["static_points_max"] = 0
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ints_min:
                if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                    raise ConfigError(f"perception.{f.name}: must be an integer, got {value!r}")
                if value < ints_min[f.name]:
                    raise ConfigError(
                        f"perception.{f.name}: must be ≥ {ints_min[f.name]}, got {value}"
                    )
                continue
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float, np.integer, np.floating))
                or not math.isfinite(value)
                or value <= 0
            ):
                raise ConfigError(
                    f"perception.{f.name}: must be a finite number > 0, got {value!r}"
                )
        if self.jump_spacing_factor < 1.0:
            raise ConfigError(
                f"perception.jump_spacing_factor: must be ≥ 1, got {self.jump_spacing_factor}"
            )
        if self.edge_tolerance_m >= self.robot_radius_m:
            raise ConfigError(
                f"perception.edge_tolerance_m: must be < robot_radius_m ({self.robot_radius_m}), "
                f"got {self.edge_tolerance_m}"
            )
        if self.max_coast_s > 60.0:
            raise ConfigError(f"perception.max_coast_s: must be ≤ 60 s, got {self.max_coast_s}")
        if self.min_arc_rad >= math.pi:
            raise ConfigError(f"perception.min_arc_rad: must be < π, got {self.min_arc_rad}")


# ------------------------------------------------------------------------------------------------
# State


@dataclass(frozen=True)
class Track:
    """One tracked robot. ``x_world`` = [px, py, vx, vy, ax, ay] (m, m/s, m/s²), world frame."""

    id: int
    x_world: np.ndarray  # (6,) read-only
    cov_world: np.ndarray  # (6, 6) read-only, covariance of x_world
    last_seen_t_s: float  # stamp of the last scan with a detection associated (s)
    hits: int  # scans with an associated detection, the first one included
    misses: int  # consecutive scans without one (0 right after a hit)

    @property
    def p_world(self) -> np.ndarray:
        return self.x_world[0:2]

    @property
    def v_world(self) -> np.ndarray:
        return self.x_world[2:4]

    @property
    def a_world(self) -> np.ndarray:
        return self.x_world[4:6]


@dataclass(frozen=True)
class PerceptionState:
    tracks: tuple[Track, ...]  # ordered by id
    next_id: int  # id of the next new track
    last_t_s: float | None  # stamp of the last accepted scan (s); tracks are at this time
    static_points_world: np.ndarray  # (K, 2) read-only, world frame (m)


@dataclass(frozen=True)
class PerceptionDiag:
    """Counts of one :func:`update`, for telemetry."""

    returns: int  # valid returns in the scan
    segments: int  # segments of the returns
    detections: int  # segments accepted as robots
    rejected: int  # robot candidates (size and chord plausible) whose circle fit was rejected
    associated: int  # detections matched to an existing track
    new: int  # tracks started
    dropped: int  # tracks deleted (unseen for longer than max_coast_s, phantoms, overflowed)
    overflow: int  # detections that found no room (max_tracks): their points became static
    static_points: int  # static points kept


def initial_state() -> PerceptionState:
    """No tracks, no scan seen yet."""
    return PerceptionState(tracks=(), next_id=0, last_t_s=None, static_points_world=_EMPTY_POINTS)


def static_points(state: PerceptionState) -> np.ndarray:
    """(K, 2) world-frame static points of the last scan, for the controller's point rows."""
    return state.static_points_world


# ------------------------------------------------------------------------------------------------
# Scan → points → world
#
# The per-scan path is written for numpy's per-call overhead, which dominates on arrays of a few
# hundred elements: few calls, ufuncs and ndarray methods rather than numpy's Python-level
# helpers (np.roll, np.diff, np.stack, np.clip, … cost 5–30 ufunc calls each).


@dataclass(frozen=True)
class _Beams:
    ranges: np.ndarray  # (n,) float64, inf = no return
    cos: np.ndarray  # (n,) cos of each beam's body-frame angle
    sin: np.ndarray  # (n,)


def _beams(scan: Scan) -> tuple[_Beams, np.ndarray]:
    """Validated beams of ``scan`` and their angles (see :func:`scan_to_points_body`)."""
    try:
        ranges = np.asarray(scan.ranges_m, dtype=np.float64)
    except (TypeError, ValueError):
        raise ScanRejected("Scan.ranges_m: not an array of numbers") from None
    if ranges.ndim != 1:
        raise ScanRejected(f"Scan.ranges_m: expected 1-D, got shape {ranges.shape}")
    header = (scan.angle_min_rad, scan.angle_increment_rad, scan.range_min_m, scan.range_max_m)
    if not all(_is_finite_number(v) for v in header):
        raise ScanRejected(f"Scan: non-finite header {header}")
    inc = float(scan.angle_increment_rad)
    rmin, rmax = float(scan.range_min_m), float(scan.range_max_m)
    n = ranges.size
    if n > 1 and inc == 0.0:
        raise ScanRejected("Scan.angle_increment_rad: zero with more than one beam")
    if n * abs(inc) > 2.0 * math.pi + _FULL_TURN_TOL_RAD:
        raise ScanRejected(f"Scan.angle_increment_rad: {n} beams × {inc} rad do not fit in 2π")
    if not 0.0 <= rmin < rmax:
        raise ScanRejected(f"Scan.range_min_m/range_max_m: need 0 ≤ min < max ({rmin}, {rmax})")
    angles = np.arange(n) * inc
    angles += float(scan.angle_min_rad)
    # Comparisons with NaN are False: NaN is no return. A range of 0 is never a return.
    valid = (ranges >= rmin) & (ranges <= rmax) & (ranges > 0.0)
    return _Beams(np.where(valid, ranges, np.inf), np.cos(angles), np.sin(angles)), angles


def scan_to_points_body(scan: Scan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every beam of ``scan``, in beam order (row i is beam i).

    Returns:
        angles_rad (n,) body-frame beam angles; ranges_m (n,) float64 with ``inf`` for no return
        (NaN, inf, 0, and returns outside [range_min_m, range_max_m]); points_body (n, 2)
        [x_m, y_m] (x forward, y left), NaN rows where there is no return.
        ``np.isfinite(ranges_m)`` is the mask of returns.

    Raises:
        ScanRejected: non-finite or inconsistent header, ranges not 1-D numbers, or beams that do
            not fit in one turn (n·|increment| > 2π).
    """
    beams, angles = _beams(scan)
    r_pts = np.where(beams.ranges < np.inf, beams.ranges, np.nan)
    points = np.empty((angles.size, 2))
    np.multiply(r_pts, beams.cos, out=points[:, 0])
    np.multiply(r_pts, beams.sin, out=points[:, 1])
    return angles, beams.ranges, points


def world_from_body(odom: Odom) -> tuple[np.ndarray, np.ndarray]:
    """The transform ``world_from_body`` of the odometry pose: p_world = R @ p_body + t.

    Returns R (2, 2), the counter-clockwise rotation by θ, and t (2,) = [x_m, y_m].
    """
    c, s = math.cos(odom.theta_rad), math.sin(odom.theta_rad)
    return np.array([[c, -s], [s, c]]), np.array([odom.x_m, odom.y_m], dtype=np.float64)


def to_world(points_body: np.ndarray, odom: Odom) -> np.ndarray:
    """(K, 2) body-frame points → (K, 2) world-frame points through ``world_from_body(odom)``."""
    rot, t = world_from_body(odom)
    pts = np.asarray(points_body, dtype=np.float64).reshape(-1, 2)
    return pts @ rot.T + t


def _is_finite_number(value: object) -> bool:
    return (
        isinstance(value, (int, float, np.integer, np.floating))
        and not isinstance(value, bool)
        and math.isfinite(value)
    )


# ------------------------------------------------------------------------------------------------
# Segmentation and classification (body frame)

_NO_INT = np.zeros(0, dtype=np.int64)


@dataclass(frozen=True)
class _Segments:
    xy: np.ndarray  # (2, K) returns in segment order (each segment contiguous), body frame (m)
    r: np.ndarray  # (K,) their ranges (m)
    beam: np.ndarray  # (K,) beam index of each return
    starts: np.ndarray  # (S,) first column of each segment
    ends: np.ndarray  # (S,) last column of each segment
    circular: bool  # the scan covers the full turn: beam n − 1 neighbours beam 0


def _segment(beams: _Beams, *, inc_rad: float, config: PerceptionConfig) -> _Segments:
    ranges = beams.ranges
    n = ranges.size
    inc = abs(inc_rad)
    circular = n * inc >= 2.0 * math.pi - 0.5 * inc
    beam = (ranges < np.inf).nonzero()[0]
    k = beam.size
    if k == 0:
        return _Segments(np.zeros((2, 0)), ranges[beam], beam, beam, beam, circular)
    r = ranges[beam]
    xy = np.empty((2, k))
    np.multiply(r, beams.cos[beam], out=xy[0])
    np.multiply(r, beams.sin[beam], out=xy[1])
    # Pair j is (return j, return j + 1); the last pair wraps to the first return.
    nxt = np.empty((4, k))  # x, y, r, beam of the next return
    nxt[0:2, :-1] = xy[:, 1:]
    nxt[0:2, -1] = xy[:, 0]
    nxt[2, :-1] = r[1:]
    nxt[2, -1] = r[0]
    nxt[3, :-1] = beam[1:]
    nxt[3, -1] = beam[0] + n
    gap = nxt[3] - beam  # beams from one return to the next: 1 = adjacent
    step = nxt[0:2] - xy
    thr = np.minimum(r, nxt[2])
    thr *= gap * (config.jump_spacing_factor * inc)
    thr += config.jump_m
    step *= step
    brk = (gap > config.max_gap_beams + 1) | (step[0] + step[1] > thr * thr)
    if not circular or k == 1:
        brk[-1] = True
    ends = brk.nonzero()[0]  # last return of each segment
    if ends.size == 0:  # one closed ring of returns around the sensor
        return _Segments(xy, r, beam, np.zeros(1, np.int64), np.full(1, k - 1), circular)
    shift = int(ends[-1]) + 1
    if shift < k:  # the first segment wraps past the last beam: start the order after a break
        order = np.arange(shift, shift + k)
        order %= k
        xy, r, beam = xy.take(order, axis=1), r[order], beam[order]
        ends = ends + (k - shift)
        ends %= k
        ends.sort()
    starts = np.empty(ends.size, dtype=np.int64)
    starts[0] = 0
    starts[1:] = ends[:-1]
    starts[1:] += 1
    return _Segments(xy, r, beam, starts, ends, circular)


@dataclass(frozen=True)
class _Detections:
    centers: np.ndarray  # (D, 2) body frame (m)
    covs: np.ndarray  # (D, 2, 2) body frame (m²)
    seg: np.ndarray  # (D,) segment index of each detection
    candidates: int  # segments that reached the fit


_NO_DETECTIONS = _Detections(np.zeros((0, 2)), np.zeros((0, 2, 2)), _NO_INT, 0)


def _detect(
    segs: _Segments,
    beams: _Beams,
    *,
    inc_rad: float,
    range_min_m: float,
    range_max_m: float,
    config: PerceptionConfig,
) -> _Detections:
    """Fixed-radius circle fits of every candidate segment at once (see the module docstring).

    Vectorized over segments: the returns of a segment are contiguous, so per-segment sums are
    one ``np.add.reduceat``. Degenerate fits divide by zero; the inf/NaN they give fail the
    acceptance test, hence the errstate.
    """
    if segs.starts.size == 0 or inc_rad == 0.0:  # no returns, or a single beam
        return _NO_DETECTIONS
    rad = config.robot_radius_m
    starts, ends, xy = segs.starts, segs.ends, segs.xy
    counts = ends - starts
    counts += 1
    chord = xy.take(ends, axis=1) - xy.take(starts, axis=1)
    chord *= chord
    chord_max = 2.0 * rad + config.chord_tolerance_m
    # A disc of radius r whose nearest point is r_min away subtends less than 2·asin(r / r_min):
    # at most that many increments + 1 beams, +1 of slack.
    max_beams = np.arcsin(np.minimum(rad / np.minimum.reduceat(segs.r, starts), 1.0))
    max_beams *= 2.0 / abs(inc_rad)
    cand = (
        (counts >= config.min_points)
        & (counts <= max_beams + 2.0)
        & (chord[0] + chord[1] <= chord_max * chord_max)
    )
    sel = cand.nonzero()[0]
    n_c = sel.size
    if n_c == 0:
        return _NO_DETECTIONS
    P = xy.compress(cand.repeat(counts), axis=1)  # (2, m) the candidates' returns
    cnt = counts[sel]
    cs = np.zeros(n_c, dtype=np.int64)  # first column of each candidate in P
    cnt[:-1].cumsum(out=cs[1:])
    lab = np.arange(n_c).repeat(cnt)
    nf = cnt.astype(np.float64)
    first_row, last_row = starts[sel], ends[sel]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        # Moments of the points: means, and the scatter for the line test below.
        mom = np.empty((5, P.shape[1]))
        mom[0:2] = P
        np.multiply(P[0], P, out=mom[2:4])
        np.multiply(P[1], P[1], out=mom[4])
        mom = np.add.reduceat(mom, cs, axis=1)
        mom /= nf
        mean_norm = np.hypot(mom[0], mom[1])
        C = mom[0:2] * (1.0 + rad / mean_norm)  # the mean point pushed r further along its ray
        # Gauss–Newton on e_i = ‖p_i − c‖ − r: e(c + δ) ≈ e − U δ, so δ = (UᵀU)⁻¹ Uᵀ e, with U
        # the unit vectors centre → point (and Σe² after the step ≈ Σe² − (Uᵀe)ᵀδ).
        W = np.empty((6, P.shape[1]))  # u_x², u_x u_y, u_y², u_x e, u_y e, e² per point
        step = np.empty((2, n_c))
        for _ in range(config.fit_iterations):
            U = P - C.take(lab, axis=1)
            dist = np.hypot(U[0], U[1])
            U /= dist
            dist -= rad  # e
            np.multiply(U[0], U, out=W[0:2])
            np.multiply(U[1], U[1], out=W[2])
            np.multiply(U, dist, out=W[3:5])
            np.multiply(dist, dist, out=W[5])
            a, b, d, gx, gy, ee = np.add.reduceat(W, cs, axis=1)
            det = a * d - b * b
            np.multiply(d, gx, out=step[0])
            step[0] -= b * gy
            np.multiply(a, gy, out=step[1])
            step[1] -= b * gx
            step /= det
            C += step
        cx, cy = C
        ee -= gx * step[0] + gy * step[1]
        rms = np.sqrt(np.maximum(ee, 0.0) / nf)
        # Arc covered around the centre: the angle between the unit vectors to the end points.
        ends_u = U.take(cs, axis=1) * U.take(cs + cnt - 1, axis=1)
        cos_arc = ends_u[0] + ends_u[1]
        # Free space: the beams just beyond either end of the segment (max_gap_beams + 1 each
        # side) did not hit it. One that crosses the fitted disc (shrunk by edge_tolerance_m)
        # within [range_min, range_max] yet returned from behind it, or returned nothing, went
        # through it: no robot there. (A real robot's beam may also drop out; then the robot is
        # missed for one scan and its track coasts.)
        g1 = config.max_gap_beams + 1
        off = np.arange(1, g1 + 1)
        n_beams = beams.ranges.size
        nb = np.empty((n_c, 2 * g1), dtype=np.int64)
        np.subtract(segs.beam[first_row][:, None], off, out=nb[:, :g1])
        np.add(segs.beam[last_row][:, None], off, out=nb[:, g1:])
        outside = None
        if segs.circular:
            nb %= n_beams
        else:
            outside = (nb < 0) | (nb >= n_beams)
            nb[outside] = 0
        r_nb = beams.ranges[nb]
        proj = beams.cos[nb] * cx[:, None]
        proj += beams.sin[nb] * cy[:, None]
        rho = rad - config.edge_tolerance_m
        disc = proj * proj - (cx * cx + cy * cy - rho * rho)[:, None]
        t_in = proj - np.sqrt(np.maximum(disc, 0.0))
        slack = 3.0 * config.meas_std_m
        through = (disc > 0.0) & (t_in > range_min_m + slack) & (t_in < range_max_m - slack)
        through &= r_nb > t_in + slack  # farther, or inf
        if outside is not None:
            through &= ~outside
            r_nb[outside] = np.inf
        # An end is occluded when the next beam returns nearer than the end point, or returns
        # nothing while the end point is within robot_radius_m of range_max_m (the rest of the
        # disc may lie beyond the range). Occluded at both ends (seen through a gap), the
        # segment has no silhouette edge to check: it needs min_points + 2 points and they must
        # be curved (the circle fits them better than a straight line).
        r_ends = np.empty((n_c, 2))
        r_ends[:, 0] = segs.r[first_row]
        r_ends[:, 1] = segs.r[last_row]
        r_next = r_nb[:, 0::g1]  # the beam right next to each end
        occluded = (r_next < r_ends) | ((r_next == np.inf) & (r_ends > range_max_m - rad))
        gap_seen = occluded[:, 0] & occluded[:, 1]
        ok = (
            (det > _MIN_NORMAL_DET)
            & (rms <= config.fit_residual_max_m)
            & (np.hypot(cx, cy) > mean_norm)
            & (cos_arc <= math.cos(config.min_arc_rad))
            & ~through.any(axis=1)
            & np.isfinite(cx + cy)
        )
        for j in (ok & gap_seen).nonzero()[0].tolist():  # rare: plain floats are cheaper
            ok[j] = cnt[j] >= config.min_points + 2 and rms[j] < _line_rms(*mom[:, j].tolist())
        keep = ok.nonzero()[0]
        # Centre covariance s²(UᵀU)⁻¹, s² the larger of the sensor's and the fit's own variance.
        scale2 = np.maximum(config.meas_std_m**2, ee[keep] / np.maximum(nf[keep] - 2.0, 1.0))
        scale2 /= det[keep]
    covs = np.empty((keep.size, 2, 2))
    covs[:, 0, 0] = d[keep] * scale2
    covs[:, 0, 1] = covs[:, 1, 0] = -b[keep] * scale2
    covs[:, 1, 1] = a[keep] * scale2
    return _Detections(C.take(keep, axis=1).T, covs, sel[keep], n_c)


def _line_rms(mx: float, my: float, mxx: float, mxy: float, myy: float) -> float:
    """RMS distance of points to their total-least-squares line, from their moments (means of
    x, y, x², xy, y²): the square root of the smaller eigenvalue of their scatter matrix."""
    sxx = mxx - mx * mx
    sxy = mxy - mx * my
    syy = myy - my * my
    half_tr = 0.5 * (sxx + syy)
    line_var = half_tr - math.sqrt(max(half_tr * half_tr - (sxx * syy - sxy * sxy), 0.0))
    return math.sqrt(max(line_var, 0.0))


# ------------------------------------------------------------------------------------------------
# Kalman filter (constant acceleration, white jerk), state order [px, py, vx, vy, ax, ay]

_EYE6 = np.eye(6)
_EYE6.setflags(write=False)


def _transition(dt_s: float) -> np.ndarray:
    F = _EYE6.copy()
    F[0, 2] = F[1, 3] = F[2, 4] = F[3, 5] = dt_s
    F[0, 4] = F[1, 5] = 0.5 * dt_s * dt_s
    return F


def _process_noise(dt_s: float, config: PerceptionConfig) -> np.ndarray:
    """Q of white jerk with PSD q = accel_noise_mps2² / 1 s over dt_s: for each axis
    q·[[t⁵/20, t⁴/8, t³/6], [t⁴/8, t³/3, t²/2], [t³/6, t²/2, t]] (x and y uncoupled)."""
    q = config.accel_noise_mps2**2
    t = dt_s
    pp, pv, pa = q * t**5 / 20.0, q * t**4 / 8.0, q * t**3 / 6.0
    vv, va, aa = q * t**3 / 3.0, q * t**2 / 2.0, q * t
    return np.array(
        [
            [pp, 0.0, pv, 0.0, pa, 0.0],
            [0.0, pp, 0.0, pv, 0.0, pa],
            [pv, 0.0, vv, 0.0, va, 0.0],
            [0.0, pv, 0.0, vv, 0.0, va],
            [pa, 0.0, va, 0.0, aa, 0.0],
            [0.0, pa, 0.0, va, 0.0, aa],
        ]
    )


def _freeze(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class _Filtered:
    tracks: list[Track]
    next_id: int
    associated: int
    new: int
    dropped: int
    overflow: np.ndarray  # indices of detections that found no room


def _track_filter(
    state: PerceptionState,
    *,
    t_s: float,
    det_world: np.ndarray,
    det_cov_world: np.ndarray,
    det_range: np.ndarray,
    config: PerceptionConfig,
) -> _Filtered:
    """Predict, associate, update, delete, create (see the module docstring)."""
    tracks = state.tracks
    n_t = len(tracks)
    n_d = det_world.shape[0]
    next_id = state.next_id
    out: list[Track] = []
    dropped = 0
    det_track = [-1] * n_d
    dt = 0.0 if state.last_t_s is None else t_s - state.last_t_s
    if dt > config.max_coast_s:  # every track was last seen at last_t_s or before: all expire
        dropped, n_t = n_t, 0
    if n_t:
        F = _transition(dt)
        X = np.array([tr.x_world for tr in tracks]) @ F.T
        P = F @ np.array([tr.cov_world for tr in tracks]) @ F.T
        P += _process_noise(dt, config)
        track_det = [-1] * n_t
        if n_d:
            ddx = X[:, 0:1] - det_world[:, 0]
            ddy = X[:, 1:2] - det_world[:, 1]
            dist = np.hypot(ddx, ddy)  # (tracks, detections)
            flat = dist.ravel()
            pairs = (flat <= config.gate_m).nonzero()[0]
            # Globally greedy: the closest (track, detection) pair of all first, and so on.
            for pair in pairs[flat[pairs].argsort(kind="stable")].tolist():
                i, j = divmod(pair, n_d)
                if track_det[i] < 0 and det_track[j] < 0:
                    track_det[i] = j
                    det_track[j] = i
        hit = [i for i in range(n_t) if track_det[i] >= 0]
        if hit:
            every = len(hit) == n_t  # the usual case: no gather/scatter of the hit tracks
            Ph = P if every else P[hit]
            z = det_world[[track_det[i] for i in hit]]
            S = Ph[:, 0:2, 0:2] + det_cov_world[[track_det[i] for i in hit]]
            s_inv = np.empty_like(S)  # the 2×2 inverse, adjugate / determinant
            s_inv[:, 0, 0] = S[:, 1, 1]
            s_inv[:, 1, 1] = S[:, 0, 0]
            np.negative(S[:, 0, 1], out=s_inv[:, 0, 1])
            np.negative(S[:, 1, 0], out=s_inv[:, 1, 0])
            s_inv /= (S[:, 0, 0] * S[:, 1, 1] - S[:, 0, 1] * S[:, 1, 0])[:, None, None]
            K = Ph[:, :, 0:2] @ s_inv  # (h, 6, 2) Kalman gains
            z -= X[:, 0:2] if every else X[hit, 0:2]  # innovation
            dx = (K @ z[:, :, None])[:, :, 0]
            Ph = Ph - K @ Ph[:, 0:2, :]
            Ph += Ph.transpose(0, 2, 1)
            Ph *= 0.5  # keep it symmetric
            if every:
                X += dx
                P = Ph
            else:
                X[hit] += dx
                P[hit] = Ph
        # A track whose state or covariance overflowed is dropped (inf and NaN propagate).
        with np.errstate(over="ignore", invalid="ignore"):
            total = float(X.sum() + P.sum())
            if math.isfinite(total):
                finite = [True] * n_t
            else:
                finite = np.isfinite(X.sum(axis=1) + P.sum(axis=(1, 2))).tolist()
        _freeze(X)  # the tracks hold read-only views
        _freeze(P)
        for i, tr in enumerate(tracks):
            seen = track_det[i] >= 0
            last_seen = t_s if seen else tr.last_seen_t_s
            # Deleted: unseen for longer than max_coast_s, or seen on one scan only and missed on
            # the next two (a one-scan phantom must not coast for max_coast_s), or overflowed.
            phantom = tr.hits == 1 and not seen and tr.misses >= 1
            if not finite[i] or t_s - last_seen > config.max_coast_s or phantom:
                dropped += 1
                continue
            out.append(
                Track(
                    id=tr.id,
                    x_world=X[i],
                    cov_world=P[i],
                    last_seen_t_s=last_seen,
                    hits=tr.hits + 1 if seen else tr.hits,
                    misses=0 if seen else tr.misses + 1,
                )
            )
    free = [j for j in range(n_d) if det_track[j] < 0]
    free.sort(key=lambda j: float(det_range[j]))  # closest detections first
    room = max(config.max_tracks - len(out), 0)
    prior = np.zeros((6, 6))
    prior[2, 2] = prior[3, 3] = config.init_speed_std_mps**2
    prior[4, 4] = prior[5, 5] = config.init_accel_std_mps2**2
    for j in free[:room]:
        x = np.zeros(6)
        x[0:2] = det_world[j]
        cov = prior.copy()
        cov[0:2, 0:2] = det_cov_world[j]
        out.append(Track(next_id, _freeze(x), _freeze(cov), t_s, 1, 0))
        next_id += 1
    overflow = np.array(free[room:], dtype=np.int64)
    return _Filtered(out, next_id, n_d - len(free), min(room, len(free)), dropped, overflow)


# ------------------------------------------------------------------------------------------------
# Public steps


def update(
    state: PerceptionState, scan: Scan, odom: Odom, config: PerceptionConfig
) -> tuple[PerceptionState, PerceptionDiag]:
    """Fold one scan into the perception state (see the module docstring).

    ``odom`` is the robot's odometry at the scan's time (same tick); the scan's stamp ``t_s`` is
    the time of the new state.

    Raises:
        ScanRejected: the scan is unusable (see :func:`scan_to_points_body`), its stamp is not
            finite or not later than the previous scan's, or the odometry pose is not finite.
            ``state`` is then still valid: keep it.
    """
    t_s = scan.t_s
    if not _is_finite_number(t_s):
        raise ScanRejected(f"Scan.t_s: not finite ({t_s!r})")
    t_s = float(t_s)
    if state.last_t_s is not None and not t_s > state.last_t_s:
        raise ScanRejected(f"Scan.t_s: {t_s} is not after the previous scan ({state.last_t_s})")
    if not all(_is_finite_number(v) for v in (odom.x_m, odom.y_m, odom.theta_rad)):
        raise ScanRejected("Odom: non-finite pose")
    beams, _ = _beams(scan)
    inc = float(scan.angle_increment_rad)
    segs = _segment(beams, inc_rad=inc, config=config)
    rmin, rmax = float(scan.range_min_m), float(scan.range_max_m)
    dets = _detect(segs, beams, inc_rad=inc, range_min_m=rmin, range_max_m=rmax, config=config)
    rot, t = world_from_body(odom)
    det_world = dets.centers @ rot.T
    det_world += t
    det_cov_world = rot @ dets.covs @ rot.T
    det_range = np.hypot(dets.centers[:, 0], dets.centers[:, 1])
    filt = _track_filter(
        state,
        t_s=t_s,
        det_world=det_world,
        det_cov_world=det_cov_world,
        det_range=det_range,
        config=config,
    )
    # Static points: every return outside the accepted robot segments (those of detections that
    # found no track included), the static_points_max closest to the sensor.
    robot_seg = np.zeros(segs.starts.size, dtype=bool)
    robot_seg[dets.seg] = True
    robot_seg[dets.seg[filt.overflow]] = False
    static = ~robot_seg.repeat(segs.ends - segs.starts + 1)
    static_r = segs.r[static]
    static_xy = segs.xy.compress(static, axis=1)
    k_max = config.static_points_max
    if static_r.size > k_max:
        closest = static_r.argpartition(k_max - 1)[:k_max] if k_max else _NO_INT
        static_xy = static_xy.take(closest, axis=1)
    static_world = np.empty((static_xy.shape[1], 2))
    np.multiply(rot[0, 0], static_xy[0], out=static_world[:, 0])
    static_world[:, 0] += rot[0, 1] * static_xy[1]
    static_world[:, 0] += t[0]
    np.multiply(rot[1, 0], static_xy[0], out=static_world[:, 1])
    static_world[:, 1] += rot[1, 1] * static_xy[1]
    static_world[:, 1] += t[1]
    new_state = PerceptionState(
        tracks=tuple(filt.tracks),
        next_id=filt.next_id,
        last_t_s=t_s,
        static_points_world=_freeze(static_world),
    )
    diag = PerceptionDiag(
        returns=int(segs.r.size),
        segments=int(segs.starts.size),
        detections=int(dets.seg.size),
        rejected=dets.candidates - int(dets.seg.size),
        associated=filt.associated,
        new=filt.new,
        dropped=filt.dropped,
        overflow=int(filt.overflow.size),
        static_points=int(static_world.shape[0]),
    )
    return new_state, diag


def predict_discs(
    state: PerceptionState,
    t_s: float,
    *,
    ego_radius_m: float,
    safety_margin_m: float,
    config: PerceptionConfig,
    inflation_sigmas: float = 2.0,
) -> list[Disc]:
    """Every track extrapolated to ``t_s`` (constant acceleration) as a barrier disc.

    ``distance_m = ego_radius_m + robot_radius_m + safety_margin_m + min(inflation_sigmas·σ_pos,
    inflation_max_m)``, σ_pos the standard deviation of the predicted position along its worst
    direction (the square root of the larger eigenvalue of its 2×2 covariance); ``share = 1``
    (non-cooperative: the ego robot takes full responsibility, with the estimated acceleration).
    A ``t_s`` before the state's time is treated as the state's time; a track unseen for more
    than ``max_coast_s`` at ``t_s`` is left out (the next update would delete it).

    Raises:
        ValueError: ``t_s`` not finite or ``inflation_sigmas`` not a finite number ≥ 0.
    """
    if not _is_finite_number(t_s):
        raise ValueError(f"t_s: not finite ({t_s!r})")
    if not (_is_finite_number(inflation_sigmas) and inflation_sigmas >= 0.0):
        raise ValueError(f"inflation_sigmas: must be a finite number ≥ 0, got {inflation_sigmas!r}")
    if not state.tracks or state.last_t_s is None:
        return []
    t_now = float(t_s)
    live = [tr for tr in state.tracks if t_now - tr.last_seen_t_s <= config.max_coast_s]
    if not live:
        return []
    dt = max(t_now - state.last_t_s, 0.0)
    F = _transition(dt)
    X = np.array([tr.x_world for tr in live]) @ F.T
    Fp = F[0:2]
    Ppp = Fp @ np.array([tr.cov_world for tr in live]) @ Fp.T  # (T, 2, 2)
    q_pp = config.accel_noise_mps2**2 * dt**5 / 20.0  # position block of the process noise
    a = Ppp[:, 0, 0] + q_pp
    b = Ppp[:, 0, 1]
    d = Ppp[:, 1, 1] + q_pp
    half_tr = 0.5 * (a + d)
    lam_max = half_tr + np.sqrt(np.maximum(half_tr * half_tr - (a * d - b * b), 0.0))
    sigma = np.sqrt(np.maximum(lam_max, 0.0))
    inflation = np.minimum(inflation_sigmas * sigma, config.inflation_max_m)
    base = ego_radius_m + config.robot_radius_m + safety_margin_m
    dist = (inflation + base).tolist()
    return [
        Disc(r[0], r[1], r[2], r[3], r[4], r[5], dist_m, 1.0)
        for r, dist_m in zip(X.tolist(), dist, strict=True)
    ]

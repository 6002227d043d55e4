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

Cost: the per-scan loops (steps 1–5) are one numba kernel, :func:`_update_kernel`, and
:func:`predict_discs` is another (compiled on first use, cached on disk next to this module:
``@njit(cache=True)``). On the 2 GHz vCPUs this was measured on, a 360-beam scan with 10 robots
in view costs ~85 µs per update() — ~20 µs of it in the kernel, the rest building the frozen
result objects and validating the message — and ~20 µs per predict_discs(). (With numpy, whose
per-call overhead dominated on arrays this small, it was ~0.75 ms and ~80 µs.)
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
from numba import njit

from agent.control.barriers import Disc
from swarm.config.perception import PerceptionConfig
from swarm.messages import Odom, Scan

# Slack on "the beams fit in one turn" (rad): the same as the Scan decoder's, wide enough for a
# float32 angle_increment times a few thousand beams.
_FULL_TURN_TOL_RAD = 1.0e-6
_T = TypeVar("_T")
# UᵀU of a fit with a smaller determinant than this (dimensionless, unit vectors) is singular:
# all points seen from the centre in nearly one direction; the fit is rejected.
_MIN_NORMAL_DET = 1.0e-9

_EMPTY_POINTS = np.zeros((0, 2))
_EMPTY_POINTS.setflags(write=False)


class ScanRejected(ValueError):  # noqa: N818 (the name the callers know)
    """A scan (or its odometry) cannot be used; the message says why. The caller counts it."""


# ------------------------------------------------------------------------------------------------
# Configuration


@functools.cache
def _kernel_args(config: PerceptionConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The parameters as the kernels take them (see :func:`_update_kernel`), built once."""
    params = np.array(
        [
            config.robot_radius_m,
            config.chord_tolerance_m,
            config.fit_residual_max_m,
            config.min_arc_rad,
            config.edge_tolerance_m,
            config.meas_std_m,
            config.jump_m,
            config.jump_spacing_factor,
        ],
        dtype=np.float64,
    )
    ints = np.array(
        [
            config.min_points,
            config.fit_iterations,
            config.max_gap_beams,
            config.static_points_max,
            config.max_tracks,
        ],
        dtype=np.int64,
    )
    fparams = np.array(
        [
            config.accel_noise_mps2**2,
            config.gate_m,
            config.max_coast_s,
            config.init_speed_std_mps**2,
            config.init_accel_std_mps2**2,
        ],
        dtype=np.float64,
    )
    for arr in (params, ints, fparams):
        arr.setflags(write=False)
    return params, ints, fparams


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
    # The tracks stacked for the kernels (see :func:`_stacks`) when :func:`update` made this
    # state (its tracks hold row views of them); None otherwise (the stacks are then built).
    _stacked: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = field(
        default=None, init=False, repr=False, compare=False
    )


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
# The per-scan loops are numba kernels (``@njit``, compiled once and cached on disk): on arrays
# of a few hundred elements numpy's per-call overhead, not the arithmetic, would dominate. The
# kernels compile with ``error_model="numpy"``: a division by zero gives inf/NaN as in numpy
# (degenerate fits then fail their acceptance tests) instead of raising.

_JIT = njit(cache=True, error_model="numpy")


def _freeze(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


@_JIT
def _valid_ranges(ranges: np.ndarray, rmin: float, rmax: float) -> np.ndarray:
    """``ranges`` with inf for no return: NaN (comparisons with NaN are False), inf, 0 (never a
    return) and ranges outside [rmin, rmax]."""
    r = np.empty(ranges.size)
    for i in range(ranges.size):
        v = ranges[i]
        r[i] = v if (v >= rmin and v <= rmax and v > 0.0) else math.inf
    return r


@functools.lru_cache(maxsize=8)
def _beam_trig(n: int, angle_min: float, inc: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read-only (angles, cos, sin) of beams 0 … n − 1 (one table per LIDAR: a scan's geometry
    does not change from scan to scan)."""
    angles = np.arange(n) * inc
    angles += angle_min
    return _freeze(angles), _freeze(np.cos(angles)), _freeze(np.sin(angles))


_FLOAT_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))


def _checked(scan: Scan) -> tuple[np.ndarray, float, float, float]:
    """(ranges as float32 or float64, increment, range_min, range_max) of a valid ``scan`` (see
    :func:`scan_to_points_body`)."""
    ranges = scan.ranges_m
    # The wire format (float32) and float64 arrays go to the kernels as they are.
    if type(ranges) is not np.ndarray or ranges.dtype not in _FLOAT_DTYPES:
        try:
            ranges = np.asarray(ranges, dtype=np.float64)
        except (TypeError, ValueError):
            raise ScanRejected("Scan.ranges_m: not an array of numbers") from None
    if ranges.ndim != 1:
        raise ScanRejected(f"Scan.ranges_m: expected 1-D, got shape {ranges.shape}")
    if not (
        _is_finite_number(scan.angle_min_rad)
        and _is_finite_number(scan.angle_increment_rad)
        and _is_finite_number(scan.range_min_m)
        and _is_finite_number(scan.range_max_m)
    ):
        header = (scan.angle_min_rad, scan.angle_increment_rad, scan.range_min_m, scan.range_max_m)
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
    return ranges, inc, rmin, rmax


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
    raw, inc, rmin, rmax = _checked(scan)
    angles, cos, sin = _beam_trig(raw.size, float(scan.angle_min_rad), inc)
    ranges = _valid_ranges(raw, rmin, rmax)
    r_pts = np.where(ranges < np.inf, ranges, np.nan)
    points = np.empty((angles.size, 2))
    np.multiply(r_pts, cos, out=points[:, 0])
    np.multiply(r_pts, sin, out=points[:, 1])
    return angles.copy(), ranges, points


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
    if type(value) is float:  # the usual case, first
        return math.isfinite(value)
    return (
        isinstance(value, (int, float, np.integer, np.floating))
        and not isinstance(value, bool)
        and math.isfinite(value)
    )


# ------------------------------------------------------------------------------------------------
# Segmentation and classification (body frame)


@_JIT
def _segment_kernel(  # noqa: PLR0917 (a kernel: positional by necessity)
    ranges: np.ndarray,
    cos: np.ndarray,
    sin: np.ndarray,
    circular: bool,
    jump_m: float,
    spacing: float,
    max_gap: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Step 2 on the valid ``ranges`` (inf = no return); ``spacing`` = jump_spacing_factor·Δφ.

    Returns xy (2, K), the returns in segment order (each segment contiguous, the first one
    starting after a break), body frame (m); r (K,) their ranges; beam (K,) their beam
    indices; starts and ends (S,), the first and last column of each segment.
    """
    n = ranges.size
    k = 0
    for i in range(n):
        if ranges[i] < math.inf:
            k += 1
    beam0 = np.empty(k, np.int64)
    j = 0
    for i in range(n):
        if ranges[i] < math.inf:
            beam0[j] = i
            j += 1
    if k == 0:
        return np.zeros((2, 0)), np.zeros(0), beam0, beam0.copy(), beam0.copy()
    # Pair j is (return j, return j + 1); the last pair wraps to the first return.
    brk = np.zeros(k, np.bool_)
    n_seg = 0
    last_end = -1
    for j in range(k):
        b = beam0[j]
        bn = beam0[j + 1] if j + 1 < k else beam0[0] + n
        bw = bn - n if bn >= n else bn
        rj = ranges[b]
        rn = ranges[bw]
        gap = float(bn - b)  # beams from one return to the next: 1 = adjacent
        dx = rn * cos[bw] - rj * cos[b]
        dy = rn * sin[bw] - rj * sin[b]
        thr = min(rj, rn) * (gap * spacing) + jump_m
        cut = gap > max_gap + 1 or dx * dx + dy * dy > thr * thr
        if j == k - 1 and (not circular or k == 1):
            cut = True
        if cut:
            brk[j] = True
            n_seg += 1
            last_end = j
    if n_seg == 0:  # one closed ring of returns around the sensor
        shift = 0
        brk[k - 1] = True
        n_seg = 1
    else:  # the first segment may wrap past the last beam: start the order after a break
        shift = last_end + 1 if last_end + 1 < k else 0
    xy = np.empty((2, k))
    r = np.empty(k)
    beam = np.empty(k, np.int64)
    starts = np.empty(n_seg, np.int64)
    ends = np.empty(n_seg, np.int64)
    s = 0
    starts[0] = 0
    for i in range(k):
        src = i + shift if i + shift < k else i + shift - k
        b = beam0[src]
        rb = ranges[b]
        r[i] = rb
        beam[i] = b
        xy[0, i] = rb * cos[b]
        xy[1, i] = rb * sin[b]
        if brk[src]:
            ends[s] = i
            s += 1
            if s < n_seg:
                starts[s] = i + 1
    return xy, r, beam, starts, ends


@_JIT
def _line_rms(mx: float, my: float, mxx: float, mxy: float, myy: float) -> float:
    """RMS distance of points to their total-least-squares line, from their moments (means of
    x, y, x², xy, y²): the square root of the smaller eigenvalue of their scatter matrix."""
    sxx = mxx - mx * mx
    sxy = mxy - mx * my
    syy = myy - my * my
    half_tr = 0.5 * (sxx + syy)
    line_var = half_tr - math.sqrt(max(half_tr * half_tr - (sxx * syy - sxy * sxy), 0.0))
    return math.sqrt(max(line_var, 0.0))


@_JIT
def _detect_kernel(  # noqa: PLR0917 (a kernel: positional by necessity)
    xy: np.ndarray,
    seg_r: np.ndarray,
    seg_beam: np.ndarray,
    starts: np.ndarray,
    ends: np.ndarray,
    ranges: np.ndarray,
    cos: np.ndarray,
    sin: np.ndarray,
    circular: bool,
    inc: float,
    range_min_m: float,
    range_max_m: float,
    params: np.ndarray,
    ints: np.ndarray,
    pose: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Step 3: fixed-radius circle fits and acceptance tests of every segment (see the module
    docstring), one segment at a time. Degenerate fits divide by zero; the inf/NaN they give
    fail the acceptance tests.

    ``inc`` = |angle increment| (0: a single beam, no fit); params = [robot_radius,
    chord_tolerance, fit_residual_max, min_arc, edge_tolerance, meas_std, …]; ints =
    [min_points, fit_iterations, max_gap_beams, …]; pose = [cos θ, sin θ, x, y]. Returns
    (centres (D, 2) and covariances (D, 2, 2) in the world frame, ranges (D,) sensor → centre,
    segment index of each detection (D,), candidates: segments that reached the fit).
    """
    rad, chord_tol, res_max, min_arc, edge_tol, meas_std = (
        params[0],
        params[1],
        params[2],
        params[3],
        params[4],
        params[5],
    )
    min_points, iters, g1 = ints[0], ints[1], ints[2] + 1
    n_seg = starts.size if inc > 0.0 else 0  # a single beam: no fit
    n_beams = ranges.size
    chord_max = 2.0 * rad + chord_tol
    cos_arc_max = math.cos(min_arc)
    rho = rad - edge_tol
    slack = 3.0 * meas_std
    centers = np.empty((n_seg, 2))
    covs = np.empty((n_seg, 2, 2))
    rng = np.empty(n_seg)
    seg = np.empty(n_seg, np.int64)
    n_det = 0
    n_c = 0
    for j in range(n_seg):
        s0 = starts[j]
        s1 = ends[j]
        cnt = s1 - s0 + 1
        cdx = xy[0, s1] - xy[0, s0]
        cdy = xy[1, s1] - xy[1, s0]
        r_min = seg_r[s0]
        for i in range(s0 + 1, s1 + 1):
            r_min = min(r_min, seg_r[i])
        # A disc of radius r whose nearest point is r_min away subtends less than
        # 2·asin(r / r_min): at most that many increments + 1 beams, +1 of slack.
        max_beams = math.asin(min(rad / r_min, 1.0)) * (2.0 / inc)
        if not (
            cnt >= min_points
            and cnt <= max_beams + 2.0
            and cdx * cdx + cdy * cdy <= chord_max * chord_max
        ):
            continue
        n_c += 1
        nf = float(cnt)
        # Moments of the points: means, and the scatter for the line test.
        mx = my = mxx = mxy = myy = 0.0
        for i in range(s0, s1 + 1):
            px = xy[0, i]
            py = xy[1, i]
            mx += px
            my += py
            mxx += px * px
            mxy += px * py
            myy += py * py
        mx /= nf
        my /= nf
        mxx /= nf
        mxy /= nf
        myy /= nf
        mean_norm = math.hypot(mx, my)
        grow = 1.0 + rad / mean_norm  # the mean point pushed r further along its ray
        cx = mx * grow
        cy = my * grow
        # Gauss–Newton on e_i = ‖p_i − c‖ − r: e(c + δ) ≈ e − U δ, so δ = (UᵀU)⁻¹ Uᵀ e, with U
        # the unit vectors centre → point (and Σe² after the step ≈ Σe² − (Uᵀe)ᵀδ).
        a = b = d = gx = gy = ee = det = sx = sy = 0.0
        u0x = u0y = u1x = u1y = 0.0
        for _ in range(iters):
            a = b = d = gx = gy = ee = 0.0
            for i in range(s0, s1 + 1):
                ux = xy[0, i] - cx
                uy = xy[1, i] - cy
                dist = math.sqrt(ux * ux + uy * uy)
                ux /= dist
                uy /= dist
                e = dist - rad
                a += ux * ux
                b += ux * uy
                d += uy * uy
                gx += ux * e
                gy += uy * e
                ee += e * e
                if i == s0:
                    u0x, u0y = ux, uy
                if i == s1:
                    u1x, u1y = ux, uy
            det = a * d - b * b
            sx = (d * gx - b * gy) / det
            sy = (a * gy - b * gx) / det
            cx += sx
            cy += sy
        ee -= gx * sx + gy * sy
        rms = math.sqrt(max(ee, 0.0) / nf)
        # Arc covered around the centre: the angle between the unit vectors to the end points.
        cos_arc = u0x * u1x + u0y * u1y
        ok = (
            det > _MIN_NORMAL_DET
            and rms <= res_max
            and math.hypot(cx, cy) > mean_norm
            and cos_arc <= cos_arc_max
            and math.isfinite(cx + cy)
        )
        if not ok:
            continue
        # Free space: the beams just beyond either end of the segment (max_gap_beams + 1 each
        # side) did not hit it. One that crosses the fitted disc (shrunk by edge_tolerance_m)
        # within [range_min, range_max] yet returned from behind it, or returned nothing, went
        # through it: no robot there. (A real robot's beam may also drop out; then the robot is
        # missed for one scan and its track coasts.)
        # An end is occluded when the next beam returns nearer than the end point, or returns
        # nothing while the end point is within robot_radius_m of range_max_m (the rest of the
        # disc may lie beyond the range). Occluded at both ends (seen through a gap), the
        # segment has no silhouette edge to check: it needs min_points + 2 points and they must
        # be curved (the circle fits them better than a straight line).
        c2 = cx * cx + cy * cy - rho * rho
        occluded_both = True
        for side in range(2):
            base = seg_beam[s0] if side == 0 else seg_beam[s1]
            r_end = seg_r[s0] if side == 0 else seg_r[s1]
            for o in range(1, g1 + 1):
                nb = base - o if side == 0 else base + o
                if circular:
                    while nb < 0:
                        nb += n_beams
                    while nb >= n_beams:
                        nb -= n_beams
                elif nb < 0 or nb >= n_beams:
                    if o == 1 and not r_end > range_max_m - rad:
                        occluded_both = False
                    continue
                r_nb = ranges[nb]
                if o == 1 and not (
                    r_nb < r_end or (r_nb == math.inf and r_end > range_max_m - rad)
                ):
                    occluded_both = False
                proj = cos[nb] * cx + sin[nb] * cy
                disc = proj * proj - c2
                t_in = proj - math.sqrt(max(disc, 0.0))
                if (
                    disc > 0.0
                    and t_in > range_min_m + slack
                    and t_in < range_max_m - slack
                    and r_nb > t_in + slack  # farther, or inf
                ):
                    ok = False
        if ok and occluded_both:  # rare
            ok = cnt >= min_points + 2 and rms < _line_rms(mx, my, mxx, mxy, myy)
        if not ok:
            continue
        # Centre covariance s²(UᵀU)⁻¹, s² the larger of the sensor's and the fit's own variance.
        scale2 = max(meas_std * meas_std, ee / max(nf - 2.0, 1.0)) / det
        sxx = d * scale2
        sxy = -b * scale2
        syy = a * scale2
        # World frame: c_w = R c + t, Σ_w = (R Σ) Rᵀ.
        rc, rs = pose[0], pose[1]
        centers[n_det, 0] = rc * cx - rs * cy + pose[2]
        centers[n_det, 1] = rs * cx + rc * cy + pose[3]
        m00 = rc * sxx - rs * sxy
        m01 = rc * sxy - rs * syy
        m10 = rs * sxx + rc * sxy
        m11 = rs * sxy + rc * syy
        covs[n_det, 0, 0] = m00 * rc - m01 * rs
        covs[n_det, 0, 1] = m00 * rs + m01 * rc
        covs[n_det, 1, 0] = m10 * rc - m11 * rs
        covs[n_det, 1, 1] = m10 * rs + m11 * rc
        rng[n_det] = math.hypot(cx, cy)
        seg[n_det] = j
        n_det += 1
    return centers[:n_det], covs[:n_det], rng[:n_det], seg[:n_det], n_c


@_JIT
def _static_kernel(  # noqa: PLR0917 (a kernel: positional by necessity)
    xy: np.ndarray,
    r: np.ndarray,
    starts: np.ndarray,
    ends: np.ndarray,
    robot_seg: np.ndarray,
    k_max: int,
    pose: np.ndarray,
) -> np.ndarray:
    """(K, 2) world-frame returns outside the robot segments, the ``k_max`` closest to the
    sensor (in no particular order), through ``pose`` = [cos θ, sin θ, x, y]."""
    k = r.size
    idx = np.empty(k, np.int64)
    m = 0
    for j in range(starts.size):
        if not robot_seg[j]:
            for i in range(starts[j], ends[j] + 1):
                idx[m] = i
                m += 1
    idx = idx[:m]
    if m > k_max:
        idx = idx[np.argpartition(r[idx], k_max - 1)[:k_max]] if k_max else idx[:0]
    out = np.empty((idx.size, 2))
    rc, rs = pose[0], pose[1]
    for p in range(idx.size):
        x = xy[0, idx[p]]
        y = xy[1, idx[p]]
        out[p, 0] = rc * x - rs * y + pose[2]
        out[p, 1] = rs * x + rc * y + pose[3]
    return out


# ------------------------------------------------------------------------------------------------
# Kalman filter (constant acceleration, white jerk), state order [px, py, vx, vy, ax, ay]


@_JIT
def _transition(dt_s: float) -> np.ndarray:
    F = np.eye(6)
    F[0, 2] = F[1, 3] = F[2, 4] = F[3, 5] = dt_s
    F[0, 4] = F[1, 5] = 0.5 * dt_s * dt_s
    return F


@_JIT
def _process_noise(dt_s: float, q: float) -> np.ndarray:
    """Q of white jerk with PSD q (= accel_noise_mps2² / 1 s) over dt_s: for each axis
    q·[[t⁵/20, t⁴/8, t³/6], [t⁴/8, t³/3, t²/2], [t³/6, t²/2, t]] (x and y uncoupled)."""
    t = dt_s
    blk = np.array(
        [
            [q * t**5 / 20.0, q * t**4 / 8.0, q * t**3 / 6.0],
            [q * t**4 / 8.0, q * t**3 / 3.0, q * t**2 / 2.0],
            [q * t**3 / 6.0, q * t**2 / 2.0, q * t],
        ]
    )
    Q = np.zeros((6, 6))
    for i in range(3):
        for j in range(3):
            Q[2 * i, 2 * j] = Q[2 * i + 1, 2 * j + 1] = blk[i, j]
    return Q


@_JIT
def _predict_kernel(
    X0: np.ndarray, P0: np.ndarray, dt: float, q: float
) -> tuple[np.ndarray, np.ndarray]:
    """Every track's state and covariance ``dt`` later: F x, F P Fᵀ + Q."""
    F = _transition(dt)
    Q = _process_noise(dt, q)
    n = X0.shape[0]
    X = np.empty((n, 6))
    P = np.empty((n, 6, 6))
    FP = np.empty((6, 6))
    for t in range(n):
        for i in range(6):
            acc = 0.0
            for k in range(6):
                acc += F[i, k] * X0[t, k]
            X[t, i] = acc
            for j in range(6):
                acc = 0.0
                for k in range(6):
                    acc += F[i, k] * P0[t, k, j]
                FP[i, j] = acc
        for i in range(6):
            for j in range(6):
                acc = 0.0
                for k in range(6):
                    acc += FP[i, k] * F[j, k]
                P[t, i, j] = acc + Q[i, j]
    return X, P


_NO_X = _freeze(np.zeros((0, 6)))
_NO_P = _freeze(np.zeros((0, 6, 6)))
_NO_LAST = _freeze(np.zeros(0))
_NO_COUNTS = _freeze(np.zeros((2, 0), dtype=np.int64))


def _stacks(state: PerceptionState) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The tracks' states (T, 6), covariances (T, 6, 6), last-seen stamps (T,) and
    [hits, misses] (2, T)."""
    if state._stacked is not None:
        return state._stacked
    tracks = state.tracks
    if not tracks:
        return _NO_X, _NO_P, _NO_LAST, _NO_COUNTS
    X = np.array([tr.x_world for tr in tracks], dtype=np.float64)
    P = np.array([tr.cov_world for tr in tracks], dtype=np.float64)
    last_seen = np.array([tr.last_seen_t_s for tr in tracks], dtype=np.float64)
    counts = np.array([[tr.hits for tr in tracks], [tr.misses for tr in tracks]], dtype=np.int64)
    return X, P, last_seen, counts


@_JIT
def _filter_kernel(  # noqa: PLR0917 (a kernel: positional by necessity)
    X0: np.ndarray,
    P0: np.ndarray,
    last_seen0: np.ndarray,
    counts0: np.ndarray,
    t_s: float,
    dt: float,
    det: np.ndarray,
    det_cov: np.ndarray,
    det_range: np.ndarray,
    fparams: np.ndarray,
    max_tracks: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, int, int]:
    """Predict, associate, update, delete, create (see the module docstring).

    counts0 = (2, T) [hits, misses] of the tracks; fparams = [accel_noise², gate, max_coast,
    init_speed_std², init_accel_std²]. Returns the new tracks (kept old ones in order, then new
    ones) as (X, P, (3, M) [old index or −1 for a new track, hits, misses], last seen,
    overflowing detections, associated, new, dropped).
    """
    q, gate, max_coast, speed_var, accel_var = (
        fparams[0],
        fparams[1],
        fparams[2],
        fparams[3],
        fparams[4],
    )
    n_old = X0.shape[0]
    n_d = det.shape[0]
    # dt > max_coast: every track was last seen at last_t_s or before, all expire.
    n_t = n_old if dt <= max_coast else 0
    X, P = _predict_kernel(X0[:n_t], P0[:n_t], dt, q)
    track_det = np.full(n_t, -1, np.int64)
    det_track = np.full(n_d, -1, np.int64)
    if n_d and n_t:
        dist = np.empty(n_t * n_d)
        for i in range(n_t):
            for j in range(n_d):
                dist[i * n_d + j] = math.hypot(X[i, 0] - det[j, 0], X[i, 1] - det[j, 1])
        pairs = np.nonzero(dist <= gate)[0]
        # Globally greedy: the closest (track, detection) pair of all first, and so on.
        for pair in pairs[np.argsort(dist[pairs], kind="mergesort")]:
            i = pair // n_d
            j = pair - i * n_d
            if track_det[i] < 0 and det_track[j] < 0:
                track_det[i] = j
                det_track[j] = i
    K = np.empty((6, 2))
    Pn = np.empty((6, 6))
    keep = np.zeros(n_t, np.bool_)
    n_keep = 0
    for t in range(n_t):
        j = track_det[t]
        if j >= 0:
            s00 = P[t, 0, 0] + det_cov[j, 0, 0]
            s01 = P[t, 0, 1] + det_cov[j, 0, 1]
            s10 = P[t, 1, 0] + det_cov[j, 1, 0]
            s11 = P[t, 1, 1] + det_cov[j, 1, 1]
            sdet = s00 * s11 - s01 * s10  # S⁻¹ = adjugate / determinant
            i00, i01, i10, i11 = s11 / sdet, -s01 / sdet, -s10 / sdet, s00 / sdet
            for i in range(6):  # Kalman gain K = P Hᵀ S⁻¹
                K[i, 0] = P[t, i, 0] * i00 + P[t, i, 1] * i10
                K[i, 1] = P[t, i, 0] * i01 + P[t, i, 1] * i11
            zx = det[j, 0] - X[t, 0]  # innovation
            zy = det[j, 1] - X[t, 1]
            for i in range(6):
                X[t, i] += K[i, 0] * zx + K[i, 1] * zy
                for m in range(6):
                    Pn[i, m] = P[t, i, m] - (K[i, 0] * P[t, 0, m] + K[i, 1] * P[t, 1, m])
            for i in range(6):
                for m in range(6):
                    P[t, i, m] = 0.5 * (Pn[i, m] + Pn[m, i])  # keep it symmetric
        # A track whose state or covariance overflowed is dropped (inf and NaN propagate).
        total = 0.0
        for i in range(6):
            total += X[t, i]
            for m in range(6):
                total += P[t, i, m]
        seen = j >= 0
        last_seen = t_s if seen else last_seen0[t]
        # Deleted: unseen for longer than max_coast_s, or seen on one scan only and missed on
        # the next two (a one-scan phantom must not coast for max_coast_s), or overflowed.
        phantom = counts0[0, t] == 1 and not seen and counts0[1, t] >= 1
        if math.isfinite(total) and not t_s - last_seen > max_coast and not phantom:
            keep[t] = True
            n_keep += 1
    dropped = n_old - n_keep
    free = np.nonzero(det_track < 0)[0]
    free = free[np.argsort(det_range[free], kind="mergesort")]  # closest detections first
    room = max(max_tracks - n_keep, 0)
    n_new = min(room, free.size)
    m = n_keep + n_new
    Xo = np.zeros((m, 6))
    Po = np.zeros((m, 6, 6))
    meta = np.empty((3, m), np.int64)
    last_o = np.empty(m)
    k = 0
    for t in range(n_t):
        if keep[t]:
            Xo[k] = X[t]
            Po[k] = P[t]
            seen = track_det[t] >= 0
            meta[0, k] = t
            meta[1, k] = counts0[0, t] + 1 if seen else counts0[0, t]
            meta[2, k] = 0 if seen else counts0[1, t] + 1
            last_o[k] = t_s if seen else last_seen0[t]
            k += 1
    for j in free[:n_new]:  # new tracks start at rest
        Xo[k, 0] = det[j, 0]
        Xo[k, 1] = det[j, 1]
        Po[k, 0:2, 0:2] = det_cov[j]
        Po[k, 2, 2] = Po[k, 3, 3] = speed_var
        Po[k, 4, 4] = Po[k, 5, 5] = accel_var
        meta[0, k] = -1
        meta[1, k] = 1
        meta[2, k] = 0
        last_o[k] = t_s
        k += 1
    return Xo, Po, meta, last_o, free[n_new:].copy(), n_d - free.size, n_new, dropped


@_JIT
def _update_kernel(  # noqa: PLR0917 (a kernel: positional by necessity)
    raw: np.ndarray,
    cos: np.ndarray,
    sin: np.ndarray,
    circular: bool,
    inc: float,
    range_min_m: float,
    range_max_m: float,
    pose: np.ndarray,
    X0: np.ndarray,
    P0: np.ndarray,
    last_seen0: np.ndarray,
    counts0: np.ndarray,
    t_s: float,
    dt: float,
    params: np.ndarray,
    ints: np.ndarray,
    fparams: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[int, ...]]:
    """One :func:`update` (steps 1–5 of the module docstring) on arrays.

    ``inc`` = |angle increment|; ``pose`` = [cos θ, sin θ, x, y] (world_from_body); the tracks
    as :func:`_stacks` gives them; params, ints, fparams = ``_kernel_args(config)``:
    [robot_radius, chord_tolerance, fit_residual_max, min_arc, edge_tolerance, meas_std, jump,
    jump_spacing_factor], [min_points, fit_iterations, max_gap_beams, static_points_max,
    max_tracks] and those of :func:`_filter_kernel`. Returns the new tracks as
    :func:`_filter_kernel` does, the static points (K, 2), and the counts [candidates, returns,
    segments, detections, associated, new, dropped, overflow].
    """
    ranges = _valid_ranges(raw, range_min_m, range_max_m)
    xy, r, beam, starts, ends = _segment_kernel(
        ranges, cos, sin, circular, params[6], params[7] * inc, ints[2]
    )
    centers, covs, rng, seg, n_c = _detect_kernel(
        xy,
        r,
        beam,
        starts,
        ends,
        ranges,
        cos,
        sin,
        circular,
        inc,
        range_min_m,
        range_max_m,
        params,
        ints,
        pose,
    )
    X, P, meta, last_seen, overflow, associated, n_new, dropped = _filter_kernel(
        X0, P0, last_seen0, counts0, t_s, dt, centers, covs, rng, fparams, ints[4]
    )
    # Static points: every return outside the accepted robot segments (those of detections that
    # found no track included), the static_points_max closest to the sensor.
    robot_seg = np.zeros(starts.size, np.bool_)
    for d in range(seg.size):
        robot_seg[seg[d]] = True
    for d in overflow:
        robot_seg[seg[d]] = False
    static = _static_kernel(xy, r, starts, ends, robot_seg, ints[3], pose)
    counts = (n_c, r.size, starts.size, seg.size, associated, n_new, dropped, overflow.size)
    return X, P, meta, last_seen, static, counts


_new_object = object.__new__
_set_attr = object.__setattr__


def _build(cls: type[_T], attrs: dict[str, Any]) -> _T:
    """``cls(**attrs)`` for a frozen dataclass of this module, with the instance dictionary set
    at once: the frozen ``__init__`` sets each field with its own ``object.__setattr__``, which
    with ten tracks was most of update()'s Python time. ``attrs`` holds every field (also the
    ``init=False`` ones); the result is the same object (same class, same fields)."""
    obj = _new_object(cls)
    _set_attr(obj, "__dict__", attrs)
    return obj


def _make_tracks(
    ids: list[int],
    X: np.ndarray,
    P: np.ndarray,
    *,
    last_seen: list[float],
    hits: list[int],
    misses: list[int],
) -> list[Track]:
    """``Track(ids[i], X[i], P[i], last_seen[i], hits[i], misses[i])`` for every i, built as
    :func:`_build` does (written out: this is the loop it is for)."""
    out: list[Track] = []
    for tid, x, p, last, h, m in zip(ids, X, P, last_seen, hits, misses, strict=True):
        tr = _new_object(Track)
        _set_attr(
            tr,
            "__dict__",
            {
                "id": tid,
                "x_world": x,
                "cov_world": p,
                "last_seen_t_s": last,
                "hits": h,
                "misses": m,
            },
        )
        out.append(tr)
    return out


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
    if not (
        _is_finite_number(odom.x_m)
        and _is_finite_number(odom.y_m)
        and _is_finite_number(odom.theta_rad)
    ):
        raise ScanRejected("Odom: non-finite pose")
    raw, inc_signed, rmin, rmax = _checked(scan)
    _, cos, sin = _beam_trig(raw.size, float(scan.angle_min_rad), inc_signed)
    inc = abs(inc_signed)
    circular = raw.size * inc >= 2.0 * math.pi - 0.5 * inc
    theta = float(odom.theta_rad)
    pose = np.array([math.cos(theta), math.sin(theta), float(odom.x_m), float(odom.y_m)])
    dt = 0.0 if state.last_t_s is None else t_s - state.last_t_s
    X, P, meta, last_seen, static_world, counts = _update_kernel(
        raw,
        cos,
        sin,
        circular,
        inc,
        rmin,
        rmax,
        pose,
        *_stacks(state),
        t_s,
        dt,
        *_kernel_args(config),
    )
    _freeze(X)  # the tracks hold read-only views
    _freeze(P)
    _freeze(last_seen)
    src, hits, misses = meta.tolist()
    tracks = state.tracks
    next_id = state.next_id
    ids: list[int] = []
    for s in src:
        if s >= 0:
            ids.append(tracks[s].id)
        else:
            ids.append(next_id)
            next_id += 1
    out = _make_tracks(ids, X, P, last_seen=last_seen.tolist(), hits=hits, misses=misses)
    # The tracks hold row views of the stacks; meta[1:] is [hits, misses].
    new_state = _build(
        PerceptionState,
        {
            "tracks": tuple(out),
            "next_id": next_id,
            "last_t_s": t_s,
            "static_points_world": _freeze(static_world),
            "_stacked": (X, P, last_seen, _freeze(meta)[1:]),
        },
    )
    n_c, returns, segments, detections, associated, new, dropped, overflow = counts
    diag = _build(
        PerceptionDiag,
        {
            "returns": returns,
            "segments": segments,
            "detections": detections,
            "rejected": n_c - detections,
            "associated": associated,
            "new": new,
            "dropped": dropped,
            "overflow": overflow,
            "static_points": int(static_world.shape[0]),
        },
    )
    return new_state, diag


@_JIT
def _discs_kernel(  # noqa: PLR0917 (a kernel: positional by necessity)
    X0: np.ndarray,
    P0: np.ndarray,
    last_seen: np.ndarray,
    t_s: float,
    dt: float,
    max_coast: float,
    q: float,
    sigmas: float,
    cap: float,
    base: float,
) -> np.ndarray:
    """(T, 8) rows [px, py, vx, vy, ax, ay, distance, share = 1] of :func:`predict_discs`, one
    per track seen within ``max_coast`` of ``t_s``."""
    F = _transition(dt)
    q_pp = q * dt**5 / 20.0  # position block of the process noise
    n = X0.shape[0]
    out = np.empty((n, 8))
    FP = np.empty((2, 6))
    row = 0
    for t in range(n):
        if not t_s - last_seen[t] <= max_coast:
            continue
        for i in range(6):
            acc = 0.0
            for k in range(6):
                acc += F[i, k] * X0[t, k]
            out[row, i] = acc
        for i in range(2):
            for j in range(6):
                acc = 0.0
                for k in range(6):
                    acc += F[i, k] * P0[t, k, j]
                FP[i, j] = acc
        a = q_pp
        b = 0.0
        d = q_pp
        for k in range(6):
            a += FP[0, k] * F[0, k]
            b += FP[0, k] * F[1, k]
            d += FP[1, k] * F[1, k]
        half_tr = 0.5 * (a + d)
        lam_max = half_tr + math.sqrt(max(half_tr * half_tr - (a * d - b * b), 0.0))
        sigma = math.sqrt(max(lam_max, 0.0))
        out[row, 6] = min(sigmas * sigma, cap) + base
        out[row, 7] = 1.0
        row += 1
    return out[:row]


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
    X0, P0, last_seen, _ = _stacks(state)
    rows = _discs_kernel(
        X0,
        P0,
        last_seen,
        t_now,
        max(t_now - state.last_t_s, 0.0),
        float(config.max_coast_s),
        float(config.accel_noise_mps2) ** 2,
        float(inflation_sigmas),
        float(config.inflation_max_m),
        ego_radius_m + config.robot_radius_m + safety_margin_m,
    )
    return list(map(Disc._make, rows.tolist()))

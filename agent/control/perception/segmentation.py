"""Steps 1–3 of a scan, in the body frame: valid ranges, segments, and the robot detections.

Numba kernels (see :mod:`agent.control.perception.kernel`). A segment is a candidate robot when
its size and chord fit a disc of the known radius; the candidate's centre is fitted with that
radius fixed (Gauss–Newton) and accepted by the tests of :func:`_accept_fit` and
:func:`_free_space`. Every other return is a static point (:func:`static_kernel`).
"""

from __future__ import annotations

import math
from typing import NamedTuple, get_type_hints

import numpy as np

from agent.control.perception.kernel import JIT, is_return_jit
from swarm.config.perception import PerceptionConfig

# UᵀU of a fit with a smaller determinant than this (dimensionless, unit vectors) is singular:
# all points seen from the centre in nearly one direction; the fit is rejected.
_MIN_NORMAL_DET = 1.0e-9


class SegmentationParams(NamedTuple):
    """The :class:`PerceptionConfig` fields the segmentation kernels read (numba takes a
    NamedTuple of scalars as one argument and reads its fields by name)."""

    robot_radius_m: float
    chord_tolerance_m: float
    fit_residual_max_m: float
    min_arc_rad: float
    edge_tolerance_m: float
    meas_std_m: float
    jump_m: float
    jump_spacing_factor: float
    min_points: int
    fit_iterations: int
    max_gap_beams: int
    static_points_max: int


def segmentation_params(config: PerceptionConfig) -> SegmentationParams:
    """The fields of ``config`` the segmentation reads, under their own names, as float64 and
    int64 (what the kernels are compiled for)."""
    return SegmentationParams._make(
        kind(getattr(config, name)) for name, kind in get_type_hints(SegmentationParams).items()
    )


class BeamTable(NamedTuple):
    """The beams of one scan as the kernels read them: ``ranges`` (n,) float64, inf = no return
    (:func:`valid_ranges`); unit vectors ``cos``, ``sin`` (n,); ``circular`` when the scan covers
    the full turn (the last beam neighbours the first); ``inc`` = |angle increment| (rad)."""

    ranges: np.ndarray
    cos: np.ndarray
    sin: np.ndarray
    circular: bool
    inc: float
    range_min_m: float
    range_max_m: float


@JIT
def valid_ranges(ranges: np.ndarray, rmin: float, rmax: float) -> np.ndarray:
    """``ranges`` as float64 with inf for no return (swarm.geometry.is_return)."""
    r = np.empty(ranges.size)
    for i in range(ranges.size):
        v = ranges[i]
        r[i] = v if is_return_jit(v, rmin, rmax) else math.inf
    return r


@JIT
def _returns(ranges: np.ndarray) -> np.ndarray:
    """Beam indices of the returns, in beam order."""
    k = 0
    for i in range(ranges.size):
        if ranges[i] < math.inf:
            k += 1
    beam = np.empty(k, np.int64)
    j = 0
    for i in range(ranges.size):
        if ranges[i] < math.inf:
            beam[j] = i
            j += 1
    return beam


@JIT
def _breaks(beams: BeamTable, beam0: np.ndarray, params: SegmentationParams) -> np.ndarray:
    """brk (K,): True where a segment ends after return j (step 2 of the package doc). Pair j
    is (return j, return j + 1); the last pair wraps to the first return."""
    ranges, cos, sin = beams.ranges, beams.cos, beams.sin
    n = ranges.size
    k = beam0.size
    spacing = params.jump_spacing_factor * beams.inc
    brk = np.zeros(k, np.bool_)
    for j in range(k):
        b = beam0[j]
        bn = beam0[j + 1] if j + 1 < k else beam0[0] + n
        bw = bn - n if bn >= n else bn
        rj = ranges[b]
        rn = ranges[bw]
        gap = float(bn - b)  # beams from one return to the next: 1 = adjacent
        dx = rn * cos[bw] - rj * cos[b]
        dy = rn * sin[bw] - rj * sin[b]
        thr = min(rj, rn) * (gap * spacing) + params.jump_m
        cut = gap > params.max_gap_beams + 1 or dx * dx + dy * dy > thr * thr
        if j == k - 1 and (not beams.circular or k == 1):
            cut = True
        brk[j] = cut
    return brk


@JIT
def segment_kernel(
    beams: BeamTable, params: SegmentationParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Step 2 on the valid ranges of ``beams``.

    Returns xy (2, K), the returns in segment order (each segment contiguous, the first one
    starting after a break), body frame (m); r (K,) their ranges; beam (K,) their beam
    indices; starts and ends (S,), the first and last column of each segment.
    """
    ranges, cos, sin = beams.ranges, beams.cos, beams.sin
    beam0 = _returns(ranges)
    k = beam0.size
    if k == 0:
        return np.zeros((2, 0)), np.zeros(0), beam0, beam0.copy(), beam0.copy()
    brk = _breaks(beams, beam0, params)
    n_seg = 0
    last_end = -1
    for j in range(k):
        if brk[j]:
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


@JIT
def _line_rms(mx: float, my: float, mxx: float, mxy: float, myy: float) -> float:
    """RMS distance of points to their total-least-squares line, from their moments (means of
    x, y, x², xy, y²): the square root of the smaller eigenvalue of their scatter matrix."""
    sxx = mxx - mx * mx
    sxy = mxy - mx * my
    syy = myy - my * my
    half_tr = 0.5 * (sxx + syy)
    line_var = half_tr - math.sqrt(max(half_tr * half_tr - (sxx * syy - sxy * sxy), 0.0))
    return math.sqrt(max(line_var, 0.0))


@JIT
def _is_candidate(  # noqa: PLR0917 (a kernel: positional by necessity)
    xy: np.ndarray, seg_r: np.ndarray, s0: int, s1: int, inc: float, params: SegmentationParams
) -> bool:
    """Segment [s0, s1] has the size of a robot: enough points, no more beams than the disc
    can cover at that range, and a chord of at most 2r + chord_tolerance_m."""
    rad = params.robot_radius_m
    cnt = s1 - s0 + 1
    cdx = xy[0, s1] - xy[0, s0]
    cdy = xy[1, s1] - xy[1, s0]
    chord_max = 2.0 * rad + params.chord_tolerance_m
    r_min = seg_r[s0]
    for i in range(s0 + 1, s1 + 1):
        r_min = min(r_min, seg_r[i])
    # A disc of radius r whose nearest point is r_min away subtends less than
    # 2·asin(r / r_min): at most that many increments + 1 beams, +1 of slack.
    max_beams = math.asin(min(rad / r_min, 1.0)) * (2.0 / inc)
    return (
        cnt >= params.min_points
        and cnt <= max_beams + 2.0
        and cdx * cdx + cdy * cdy <= chord_max * chord_max
    )


@JIT
def _moments(xy: np.ndarray, s0: int, s1: int) -> tuple[float, float, float, float, float]:
    """Means of x, y, x², xy, y² over the points s0 … s1."""
    nf = float(s1 - s0 + 1)
    mx = my = mxx = mxy = myy = 0.0
    for i in range(s0, s1 + 1):
        px = xy[0, i]
        py = xy[1, i]
        mx += px
        my += py
        mxx += px * px
        mxy += px * py
        myy += py * py
    return mx / nf, my / nf, mxx / nf, mxy / nf, myy / nf


@JIT
def _fit_circle(  # noqa: PLR0917 (a kernel: positional by necessity)
    xy: np.ndarray, s0: int, s1: int, cx: float, cy: float, rad: float, iters: int
) -> tuple[float, float, float, float, float, float, float]:
    """Gauss–Newton on e_i = ‖p_i − c‖ − r from (cx, cy): e(c + δ) ≈ e − U δ, so
    δ = (UᵀU)⁻¹ Uᵀ e, with U the unit vectors centre → point (and Σe² after the step
    ≈ Σe² − (Uᵀe)ᵀδ).

    Returns (cx, cy, a, b, d, Σe², cos_arc): the centre, UᵀU = [[a, b], [b, d]] and Σe² of
    the last step, and the cosine of the arc covered around the centre (the angle between the
    unit vectors to the end points).
    """
    a = b = d = gx = gy = ee = sx = sy = 0.0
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
    return cx, cy, a, b, d, ee, u0x * u1x + u0y * u1y


@JIT
def end_occluded(beams: BeamTable, beam: int, r_end: float, step: int, rad: float) -> bool:
    """Whether a segment's end return (beam ``beam``, range ``r_end``) is occluded on its
    outer side, the beam ``beam + step`` (step ±1): that beam returns nearer, or nothing (or
    lies off a partial scan's edge) while the end is within ``rad`` of range_max_m (the
    rest may lie beyond the range)."""
    n = beams.ranges.size
    far = r_end > beams.range_max_m - rad
    nb = beam + step
    if beams.circular:
        nb = nb % n
    elif nb < 0 or nb >= n:
        return far
    r_nb = beams.ranges[nb]
    return r_nb < r_end or (r_nb == math.inf and far)


@JIT
def segment_lines(  # noqa: PLR0917 (a kernel: positional by necessity)
    beams: BeamTable,
    xy: np.ndarray,
    seg_r: np.ndarray,
    seg_beam: np.ndarray,
    starts: np.ndarray,
    ends: np.ndarray,
    rad: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per segment (S,): the RMS distance of its returns to their total-least-squares line,
    the distance between its end points, and whether both its ends are occluded
    (:func:`end_occluded` with ``rad``), one of them by a nearer return (a body near the
    range limit has both ends there): what tells a piece of wall (perception.obstacles)."""
    n_seg = starts.size
    rms = np.empty(n_seg)
    chord = np.empty(n_seg)
    hidden = np.empty(n_seg, np.bool_)
    for j in range(n_seg):
        s0 = starts[j]
        s1 = ends[j]
        mx, my, mxx, mxy, myy = _moments(xy, s0, s1)
        rms[j] = _line_rms(mx, my, mxx, mxy, myy)
        chord[j] = math.hypot(xy[0, s1] - xy[0, s0], xy[1, s1] - xy[1, s0])
        b0, r0, b1, r1 = seg_beam[s0], seg_r[s0], seg_beam[s1], seg_r[s1]
        hidden[j] = (
            end_occluded(beams, b0, r0, -1, rad)
            and end_occluded(beams, b1, r1, 1, rad)
            and (end_occluded(beams, b0, r0, -1, 0.0) or end_occluded(beams, b1, r1, 1, 0.0))
        )
    return rms, chord, hidden


@JIT
def _free_space(  # noqa: PLR0917 (a kernel: positional by necessity)
    beams: BeamTable,
    seg_r: np.ndarray,
    seg_beam: np.ndarray,
    s0: int,
    s1: int,
    cx: float,
    cy: float,
    params: SegmentationParams,
) -> tuple[bool, bool]:
    """(clear, occluded_both) of a fitted disc at (cx, cy).

    Free space: the beams just beyond either end of the segment (max_gap_beams + 1 each side)
    did not hit it. One that crosses the fitted disc (shrunk by edge_tolerance_m) within
    [range_min, range_max] yet returned from behind it, or returned nothing, went through it:
    no robot there (``clear`` False). (A real robot's beam may also drop out; then the robot is
    missed for one scan and its track coasts.) An end is occluded when the next beam returns
    nearer than the end point, or returns nothing while the end point is within robot_radius_m
    of range_max_m (the rest of the disc may lie beyond the range).
    """
    ranges, cos, sin = beams.ranges, beams.cos, beams.sin
    n_beams = ranges.size
    rad = params.robot_radius_m
    rho = rad - params.edge_tolerance_m
    slack = 3.0 * params.meas_std_m
    rmin, rmax = beams.range_min_m, beams.range_max_m
    c2 = cx * cx + cy * cy - rho * rho
    clear = True
    occluded_both = True
    for side in range(2):
        base = seg_beam[s0] if side == 0 else seg_beam[s1]
        r_end = seg_r[s0] if side == 0 else seg_r[s1]
        if not end_occluded(beams, base, r_end, 2 * side - 1, rad):
            occluded_both = False
        for o in range(1, params.max_gap_beams + 2):
            nb = base - o if side == 0 else base + o
            if beams.circular:
                while nb < 0:
                    nb += n_beams
                while nb >= n_beams:
                    nb -= n_beams
            elif nb < 0 or nb >= n_beams:
                continue
            r_nb = ranges[nb]
            proj = cos[nb] * cx + sin[nb] * cy
            disc = proj * proj - c2
            t_in = proj - math.sqrt(max(disc, 0.0))
            if (
                disc > 0.0
                and t_in > rmin + slack
                and t_in < rmax - slack
                and r_nb > t_in + slack  # farther, or inf
            ):
                clear = False
    return clear, occluded_both


@JIT
def _write_world(  # noqa: PLR0917 (a kernel: positional by necessity)
    centers: np.ndarray,
    covs: np.ndarray,
    row: int,
    cx: float,
    cy: float,
    cov: tuple[float, float, float],
    pose: np.ndarray,
) -> None:
    """Row ``row`` of centers/covs: the body-frame centre and covariance [[sxx, sxy], [sxy,
    syy]] = ``cov`` in the world frame, c_w = R c + t, Σ_w = (R Σ) Rᵀ, pose = [cos θ, sin θ,
    x, y]."""
    sxx, sxy, syy = cov
    rc, rs = pose[0], pose[1]
    centers[row, 0] = rc * cx - rs * cy + pose[2]
    centers[row, 1] = rs * cx + rc * cy + pose[3]
    m00 = rc * sxx - rs * sxy
    m01 = rc * sxy - rs * syy
    m10 = rs * sxx + rc * sxy
    m11 = rs * sxy + rc * syy
    covs[row, 0, 0] = m00 * rc - m01 * rs
    covs[row, 0, 1] = m00 * rs + m01 * rc
    covs[row, 1, 0] = m10 * rc - m11 * rs
    covs[row, 1, 1] = m10 * rs + m11 * rc


@JIT
def detect_kernel(  # noqa: PLR0917 (a kernel: positional by necessity)
    xy: np.ndarray,
    seg_r: np.ndarray,
    seg_beam: np.ndarray,
    starts: np.ndarray,
    ends: np.ndarray,
    beams: BeamTable,
    params: SegmentationParams,
    pose: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Step 3: fixed-radius circle fits and acceptance tests of every segment (see the package
    docstring), one segment at a time. Degenerate fits divide by zero; the inf/NaN they give
    fail the acceptance tests.

    ``pose`` = [cos θ, sin θ, x, y]. Returns (centres (D, 2) and covariances (D, 2, 2) in the
    world frame, ranges (D,) sensor → centre, segment index of each detection (D,),
    candidates: segments that reached the fit).
    """
    rad = params.robot_radius_m
    meas_std = params.meas_std_m
    n_seg = starts.size if beams.inc > 0.0 else 0  # a single beam: no fit
    cos_arc_max = math.cos(params.min_arc_rad)
    centers = np.empty((n_seg, 2))
    covs = np.empty((n_seg, 2, 2))
    rng = np.empty(n_seg)
    seg = np.empty(n_seg, np.int64)
    n_det = 0
    n_c = 0
    for j in range(n_seg):
        s0 = starts[j]
        s1 = ends[j]
        if not _is_candidate(xy, seg_r, s0, s1, beams.inc, params):
            continue
        n_c += 1
        cnt = s1 - s0 + 1
        nf = float(cnt)
        mx, my, mxx, mxy, myy = _moments(xy, s0, s1)
        mean_norm = math.hypot(mx, my)
        grow = 1.0 + rad / mean_norm  # the mean point pushed r further along its ray
        cx, cy, a, b, d, ee, cos_arc = _fit_circle(
            xy, s0, s1, mx * grow, my * grow, rad, params.fit_iterations
        )
        det = a * d - b * b
        rms = math.sqrt(max(ee, 0.0) / nf)
        ok = (
            det > _MIN_NORMAL_DET
            and rms <= params.fit_residual_max_m
            and math.hypot(cx, cy) > mean_norm
            and cos_arc <= cos_arc_max
            and math.isfinite(cx + cy)
        )
        if not ok:
            continue
        ok, occluded_both = _free_space(beams, seg_r, seg_beam, s0, s1, cx, cy, params)
        # Occluded at both ends (seen through a gap), the segment has no silhouette edge to
        # check: it needs min_points + 2 points and they must be curved (the circle fits them
        # better than a straight line).
        if ok and occluded_both:  # rare
            ok = cnt >= params.min_points + 2 and rms < _line_rms(mx, my, mxx, mxy, myy)
        if not ok:
            continue
        # Centre covariance s²(UᵀU)⁻¹, s² the larger of the sensor's and the fit's own variance.
        scale2 = max(meas_std * meas_std, ee / max(nf - 2.0, 1.0)) / det
        _write_world(centers, covs, n_det, cx, cy, (d * scale2, -b * scale2, a * scale2), pose)
        rng[n_det] = math.hypot(cx, cy)
        seg[n_det] = j
        n_det += 1
    return centers[:n_det], covs[:n_det], rng[:n_det], seg[:n_det], n_c


@JIT
def static_kernel(  # noqa: PLR0917 (a kernel: positional by necessity)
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

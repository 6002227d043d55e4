"""Perception for mode ``vision`` (lab section 1.4): robots and static obstacles from one scan.

Pure code: no I/O, no clock (time comes from message stamps), no randomness. One call of
:func:`update` per scan; :func:`predict_discs` and :func:`static_points` at any control tick.

Method, per scan. (1) The beams become ranges with inf for no return
(:func:`swarm.geometry.is_return`); a scan whose beams do not fit in one turn or whose header is
not finite is rejected (:class:`ScanRejected`, the caller counts it). (2) The returns are cut
into segments in beam order, circularly for a full turn, where more than ``max_gap_beams``
beams are missing or two neighbours are farther apart than ``jump_m + jump_spacing_factor·r·Δφ``
(the spacing on a surface facing the sensor, so oblique walls stay whole). (3) A segment of a
robot's size and chord gets a circle of the *known* radius fitted (Gauss–Newton); it is a
robot when the fit is good, the centre lies behind the points, the arc is wide enough and
**free space** agrees: no beam just beyond either end went through the disc (what tells a
short piece of wall from a robot); a segment occluded at both ends must instead be curved.
Every other return is a static point (the ``static_points_max`` nearest). (4) Detections go to
the world frame through the odometry pose at the scan's time. (5) A constant-acceleration
Kalman filter per track (white jerk, since the second-order CBF consumes the neighbour's
acceleration), gated nearest-neighbour association, globally greedy so crossing robots keep
their identities; tracks unseen for ``max_coast_s``, and one-scan phantoms, are deleted.

Between scans :func:`predict_discs` extrapolates every track and gives the CBF-QP one
:class:`~agent.control.barriers.Disc` per track (share 1: a robot seen by LIDAR does not tell
us it cooperates), inflated by ``inflation_sigmas`` position standard deviations. What is not a
robot track is a static point, so the known limits (an obstacle of a robot's size far away, a
robot hugging a wall, a robot with fewer than ``min_points`` returns) err on the safe side.

Modules: :mod:`.types` (state, diagnostics), :mod:`.scan` (header checks, beam tables),
:mod:`.segmentation` (steps 1–3), :mod:`.tracking` (step 5 and the prediction), all numba
kernels (:mod:`.kernel`); this module composes them.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from agent.control.barriers import Disc
from agent.control.perception.kernel import JIT, freeze
from agent.control.perception.scan import (
    beam_trig,
    checked,
    is_finite_number,
    scan_to_points_body,
)
from agent.control.perception.segmentation import (
    BeamTable,
    SegmentationParams,
    detect_kernel,
    segment_kernel,
    segmentation_params,
    static_kernel,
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
    PerceptionDiag,
    PerceptionState,
    ScanRejected,
    Track,
    build,
    next_state,
    stacks,
)
from swarm.config.perception import PerceptionConfig
from swarm.messages import Odom, Scan

__all__ = [
    "PerceptionDiag",
    "PerceptionState",
    "ScanRejected",
    "Track",
    "freeze",
    "initial_state",
    "predict_discs",
    "scan_to_points_body",
    "static_points",
    "update",
]


def initial_state() -> PerceptionState:
    """No tracks, no scan seen yet."""
    return PerceptionState(tracks=(), next_id=0, last_t_s=None, static_points_world=EMPTY_POINTS)


def static_points(state: PerceptionState) -> np.ndarray:
    """(K, 2) world-frame static points of the last scan, for the controller's point rows."""
    return state.static_points_world


# Kernel arguments per config object, looked up by identity: hashing a frozen dataclass of twenty
# fields (what functools.cache does) costs more than the lookup is worth on every scan. Each
# entry holds its config, so its id cannot be reused while the entry lives.
_ARGS_BY_ID: dict[int, tuple[PerceptionConfig, tuple[tuple[Any, ...], tuple[Any, ...]]]] = {}
_ARGS_BY_ID_MAX = 64


def _kernel_args(config: PerceptionConfig) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
    """The parameters as :func:`_update_kernel` is entered with them (plain tuples: see
    :mod:`.kernel`), built once per config object."""
    hit = _ARGS_BY_ID.get(id(config))
    if hit is not None and hit[0] is config:
        return hit[1]
    args = (tuple(segmentation_params(config)), tuple(tracking_params(config)))
    if len(_ARGS_BY_ID) >= _ARGS_BY_ID_MAX:  # a bound for callers that build configs in a loop
        _ARGS_BY_ID.clear()
    _ARGS_BY_ID[id(config)] = (config, args)
    return args


@JIT
def _update_kernel(  # noqa: PLR0917 (a kernel: positional by necessity)
    raw: np.ndarray,
    beam_args: tuple[Any, ...],
    pose: np.ndarray,
    tracks: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    t_s: float,
    dt: float,
    seg_args: tuple[Any, ...],
    track_args: tuple[Any, ...],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[int, ...]]:
    """One :func:`update` (steps 1–5) on arrays.

    ``raw`` the scan's ranges; ``beam_args`` the fields of a
    :class:`~agent.control.perception.segmentation.BeamTable` after ``ranges``; ``pose`` =
    [cos θ, sin θ, x, y] (world_from_body); the tracks as
    :func:`~agent.control.perception.types.stacks` gives them; ``seg_args``, ``track_args`` as
    :func:`_kernel_args` gives them. Returns the new tracks as
    :func:`~agent.control.perception.tracking.filter_kernel` does, the static points (K, 2),
    which segments are robots that a track holds (S,), and the counts [candidates, returns,
    segments, detections, associated, new, dropped, overflow].
    """
    seg_params = SegmentationParams(*seg_args)
    track_params = TrackingParams(*track_args)
    _, _, _, _, range_min_m, range_max_m = beam_args
    beams = BeamTable(valid_ranges(raw, range_min_m, range_max_m), *beam_args)
    xy, r, beam, starts, ends = segment_kernel(beams, seg_params)
    centers, covs, rng, seg, n_c = detect_kernel(xy, r, beam, starts, ends, beams, seg_params, pose)
    X, P, meta, last_seen, overflow, associated, n_new, dropped, _ = filter_kernel(
        tracks, t_s, dt, centers, covs, rng, track_params
    )
    # Static points: every return outside the accepted robot segments (those of detections that
    # found no track included), the static_points_max closest to the sensor.
    robot_seg = np.zeros(starts.size, np.bool_)
    for d in range(seg.size):
        robot_seg[seg[d]] = True
    for d in overflow:
        robot_seg[seg[d]] = False
    static = static_kernel(xy, r, starts, ends, robot_seg, seg_params.static_points_max, pose)
    counts = (n_c, r.size, starts.size, seg.size, associated, n_new, dropped, overflow.size)
    return X, P, meta, last_seen, static, robot_seg, counts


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
    t_s = _checked_stamp(state, scan, odom)
    raw, inc_signed, rmin, rmax = checked(scan)
    _, cos, sin = beam_trig(raw.size, float(scan.angle_min_rad), inc_signed)
    inc = abs(inc_signed)
    circular = raw.size * inc >= 2.0 * math.pi - 0.5 * inc
    theta = float(odom.theta_rad)
    pose = np.array([math.cos(theta), math.sin(theta), float(odom.x_m), float(odom.y_m)])
    dt = 0.0 if state.last_t_s is None else t_s - state.last_t_s
    seg_args, track_args = _kernel_args(config)
    X, P, meta, last_seen, static_world, robot_seg, counts = _update_kernel(
        raw,
        (cos, sin, circular, inc, rmin, rmax),
        pose,
        stacks(state),
        t_s,
        dt,
        seg_args,
        track_args,
    )
    new_state = next_state(
        state,
        t_s,
        tracks=(X, P, meta, last_seen),
        static_world=static_world,
        robot_segments=robot_seg,
    )
    n_c, returns, segments, detections, associated, new, dropped, overflow = counts
    diag = build(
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


def _checked_stamp(state: PerceptionState, scan: Scan, odom: Odom) -> float:
    """The scan's stamp, after checking it and the odometry pose (see :func:`update`)."""
    t_s = scan.t_s
    if not is_finite_number(t_s):
        raise ScanRejected(f"Scan.t_s: not finite ({t_s!r})")
    t_s = float(t_s)
    if state.last_t_s is not None and not t_s > state.last_t_s:
        raise ScanRejected(f"Scan.t_s: {t_s} is not after the previous scan ({state.last_t_s})")
    if not (
        is_finite_number(odom.x_m)
        and is_finite_number(odom.y_m)
        and is_finite_number(odom.theta_rad)
    ):
        raise ScanRejected("Odom: non-finite pose")
    return t_s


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
    if not is_finite_number(t_s):
        raise ValueError(f"t_s: not finite ({t_s!r})")
    if not (is_finite_number(inflation_sigmas) and inflation_sigmas >= 0.0):
        raise ValueError(f"inflation_sigmas: must be a finite number ≥ 0, got {inflation_sigmas!r}")
    if not state.tracks or state.last_t_s is None:
        return []
    t_now = float(t_s)
    X0, P0, last_seen, _ = stacks(state)
    rows = discs_kernel(
        X0,
        P0,
        last_seen,
        t_now,
        max(t_now - state.last_t_s, 0.0),
        _kernel_args(config)[1],
        float(inflation_sigmas),
        float(config.inflation_max_m),
        ego_radius_m + config.robot_radius_m + safety_margin_m,
    )
    return list(map(Disc._make, rows.tolist()))

"""Steps 5 and the prediction: a constant-acceleration Kalman filter per track, world frame.

State order [px, py, vx, vy, ax, ay], driven by white jerk; association is gated nearest
neighbour, globally greedy (see the package docstring). Numba kernels (see
:mod:`agent.control.perception.kernel`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from agent.control.perception.kernel import JIT
from swarm.config.perception import PerceptionConfig


class TrackingParams(NamedTuple):
    """The :class:`PerceptionConfig` fields the filter kernels read, as they read them."""

    jerk_psd: float  # accel_noise_mps2² / 1 s: PSD of the white jerk (m²/s⁵)
    gate_m: float
    max_coast_s: float
    init_speed_var: float  # init_speed_std_mps² (m²/s²)
    init_accel_var: float  # init_accel_std_mps2² (m²/s⁴)
    max_tracks: int


def tracking_params(config: PerceptionConfig) -> TrackingParams:
    """The filter's parameters from ``config`` (variances and the jerk PSD from the stds)."""
    return TrackingParams(
        jerk_psd=float(config.accel_noise_mps2**2),
        gate_m=float(config.gate_m),
        max_coast_s=float(config.max_coast_s),
        init_speed_var=float(config.init_speed_std_mps**2),
        init_accel_var=float(config.init_accel_std_mps2**2),
        max_tracks=int(config.max_tracks),
    )


@JIT
def _transition(dt_s: float) -> np.ndarray:
    F = np.eye(6)
    F[0, 2] = F[1, 3] = F[2, 4] = F[3, 5] = dt_s
    F[0, 4] = F[1, 5] = 0.5 * dt_s * dt_s
    return F


@JIT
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


@JIT
def _predict(X0: np.ndarray, P0: np.ndarray, dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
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


@JIT
def _associate(X: np.ndarray, det: np.ndarray, gate: float) -> tuple[np.ndarray, np.ndarray]:
    """(track → detection, detection → track) indices, −1 for none: gated nearest neighbour,
    globally greedy (the closest (track, detection) pair of all first, and so on)."""
    n_t = X.shape[0]
    n_d = det.shape[0]
    track_det = np.full(n_t, -1, np.int64)
    det_track = np.full(n_d, -1, np.int64)
    if n_d and n_t:
        dist = np.empty(n_t * n_d)
        for i in range(n_t):
            for j in range(n_d):
                dist[i * n_d + j] = math.hypot(X[i, 0] - det[j, 0], X[i, 1] - det[j, 1])
        pairs = np.nonzero(dist <= gate)[0]
        for pair in pairs[np.argsort(dist[pairs], kind="mergesort")]:
            i = pair // n_d
            j = pair - i * n_d
            if track_det[i] < 0 and det_track[j] < 0:
                track_det[i] = j
                det_track[j] = i
    return track_det, det_track


@JIT
def _correct(  # noqa: PLR0917 (a kernel: positional by necessity)
    X: np.ndarray,
    P: np.ndarray,
    t: int,
    z: np.ndarray,
    R: np.ndarray,
    scratch: tuple[np.ndarray, np.ndarray],
) -> None:
    """Kalman update of track ``t`` in place with the position measurement ``z`` (2,) of
    covariance ``R`` (2, 2); P is kept symmetric. ``scratch`` = (6, 2) and (6, 6) work arrays
    for the gain and the new covariance (allocated once per scan, not per track)."""
    K, Pn = scratch
    s00 = P[t, 0, 0] + R[0, 0]
    s01 = P[t, 0, 1] + R[0, 1]
    s10 = P[t, 1, 0] + R[1, 0]
    s11 = P[t, 1, 1] + R[1, 1]
    sdet = s00 * s11 - s01 * s10  # S⁻¹ = adjugate / determinant
    i00, i01, i10, i11 = s11 / sdet, -s01 / sdet, -s10 / sdet, s00 / sdet
    for i in range(6):  # Kalman gain K = P Hᵀ S⁻¹
        K[i, 0] = P[t, i, 0] * i00 + P[t, i, 1] * i10
        K[i, 1] = P[t, i, 0] * i01 + P[t, i, 1] * i11
    zx = z[0] - X[t, 0]  # innovation
    zy = z[1] - X[t, 1]
    for i in range(6):
        X[t, i] += K[i, 0] * zx + K[i, 1] * zy
        for m in range(6):
            Pn[i, m] = P[t, i, m] - (K[i, 0] * P[t, 0, m] + K[i, 1] * P[t, 1, m])
    for i in range(6):
        for m in range(6):
            P[t, i, m] = 0.5 * (Pn[i, m] + Pn[m, i])


@JIT
def _finite_track(X: np.ndarray, P: np.ndarray, t: int) -> bool:
    """Track ``t``'s state and covariance did not overflow (inf and NaN propagate to a sum)."""
    total = 0.0
    for i in range(6):
        total += X[t, i]
        for m in range(6):
            total += P[t, i, m]
    return math.isfinite(total)


@JIT
def filter_kernel(  # noqa: PLR0917 (a kernel: positional by necessity)
    tracks: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    t_s: float,
    dt: float,
    det: np.ndarray,
    det_cov: np.ndarray,
    det_range: np.ndarray,
    params: TrackingParams,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, int, int, np.ndarray]:
    """Predict, associate, update, delete, create (see the package docstring).

    ``tracks`` = (X (T, 6), P (T, 6, 6), last seen (T,), [hits, misses] (2, T)). Returns the
    new tracks (kept old ones in order, then new ones) as (X, P, (3, M) [old index or −1 for a
    new track, hits, misses], last seen, overflowing detections, associated, new, dropped,
    (M,) the detection each new track holds, −1 where it coasted).
    """
    X0, P0, last_seen0, counts0 = tracks
    max_coast = params.max_coast_s
    n_old = X0.shape[0]
    n_d = det.shape[0]
    # dt > max_coast: every track was last seen at last_t_s or before, all expire.
    n_t = n_old if dt <= max_coast else 0
    X, P = _predict(X0[:n_t], P0[:n_t], dt, params.jerk_psd)
    track_det, det_track = _associate(X, det, params.gate_m)
    keep = np.zeros(n_t, np.bool_)
    n_keep = 0
    scratch = (np.empty((6, 2)), np.empty((6, 6)))
    for t in range(n_t):
        j = track_det[t]
        seen = j >= 0
        if seen:
            _correct(X, P, t, det[j], det_cov[j], scratch)
        last_seen = t_s if seen else last_seen0[t]
        # Deleted: unseen for longer than max_coast_s, or seen on one scan only and missed on
        # the next two (a one-scan phantom must not coast for max_coast_s), or overflowed.
        phantom = counts0[0, t] == 1 and not seen and counts0[1, t] >= 1
        if _finite_track(X, P, t) and not t_s - last_seen > max_coast and not phantom:
            keep[t] = True
            n_keep += 1
    dropped = n_old - n_keep
    free = np.nonzero(det_track < 0)[0]
    free = free[np.argsort(det_range[free], kind="mergesort")]  # closest detections first
    room = max(params.max_tracks - n_keep, 0)
    n_new = min(room, free.size)
    m = n_keep + n_new
    Xo = np.zeros((m, 6))
    Po = np.zeros((m, 6, 6))
    meta = np.empty((3, m), np.int64)
    last_o = np.empty(m)
    det_of = np.full(m, -1, np.int64)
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
            det_of[k] = track_det[t]
            k += 1
    for j in free[:n_new]:  # new tracks start at rest
        Xo[k, 0] = det[j, 0]
        Xo[k, 1] = det[j, 1]
        Po[k, 0:2, 0:2] = det_cov[j]
        Po[k, 2, 2] = Po[k, 3, 3] = params.init_speed_var
        Po[k, 4, 4] = Po[k, 5, 5] = params.init_accel_var
        meta[0, k] = -1
        meta[1, k] = 1
        meta[2, k] = 0
        last_o[k] = t_s
        det_of[k] = j
        k += 1
    overflow = free[n_new:].copy()
    return Xo, Po, meta, last_o, overflow, n_d - free.size, n_new, dropped, det_of


@JIT
def discs_kernel(  # noqa: PLR0917 (a kernel: positional by necessity)
    X0: np.ndarray,
    P0: np.ndarray,
    last_seen: np.ndarray,
    t_s: float,
    dt: float,
    params_args: tuple[float, float, float, float, float, int],
    sigmas: float,
    cap: float,
    base: float,
) -> np.ndarray:
    """(T, 8) rows [px, py, vx, vy, ax, ay, distance, share = 1] of predict_discs, one per
    track seen within ``max_coast_s`` of ``t_s``; ``params_args`` = ``tuple(TrackingParams)``
    (see :mod:`.kernel`)."""
    params = TrackingParams(*params_args)
    F = _transition(dt)
    q_pp = params.jerk_psd * dt**5 / 20.0  # position block of the process noise
    n = X0.shape[0]
    out = np.empty((n, 8))
    FP = np.empty((2, 6))
    row = 0
    for t in range(n):
        if not t_s - last_seen[t] <= params.max_coast_s:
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

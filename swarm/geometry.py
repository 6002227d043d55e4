"""Unicycle kinematics of a differential-drive robot, integrated exactly over one step.

Pure code: no I/O, no clock. The world simulator calls :func:`integrate_unicycle` once per tick
with every robot's commanded (and already limited) velocities.

Model, for each robot, with the command held constant over the step (zero-order hold)::

    ẋ = v cos θ,   ẏ = v sin θ,   θ̇ = ω

For constant v, ω the solution is an arc of a circle. Writing Δθ = ω·dt, the textbook form

    Δx = v/ω (sin(θ + Δθ) − sin θ),   Δy = −v/ω (cos(θ + Δθ) − cos θ)

divides by ω and cancels catastrophically as ω → 0. With the sum-to-product identities it is
exactly equal to

    Δx = v·dt · sinc(Δθ/2) · cos(θ + Δθ/2),   Δy = v·dt · sinc(Δθ/2) · sin(θ + Δθ/2)

with sinc(u) = sin(u)/u: the robot moves along the chord of the arc, whose direction is the mean
heading θ + Δθ/2 and whose length is v·dt·sinc(Δθ/2). This form never divides by ω, and
sinc is evaluated with a Taylor series near 0 (see :func:`_sinc`), so both branches agree to
rounding at the switch-over and the result is smooth in ω.
"""

from __future__ import annotations

import math
from typing import overload

import numpy as np

TWO_PI = 2.0 * math.pi

# |u| below which sinc(u) = sin(u)/u is replaced by its Taylor series 1 − u²/6 + u⁴/120.
# The first omitted term is u⁶/5040 ≈ 2e-22 here, far below double precision (1.1e-16), and for
# |u| ≥ this threshold sin(u)/u is accurate to ~1 ulp, so the two branches agree to rounding.
_SINC_SERIES_BELOW = 1.0e-3


@overload
def wrap_angle(a: float) -> float: ...


@overload
def wrap_angle(a: np.ndarray) -> np.ndarray: ...


def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Wrap angle(s) in radians to the half-open interval (−π, π].

    A scalar gives a ``float``; an ``np.ndarray`` gives a float64 array of the same shape.
    The input must be finite (an infinite angle has no wrapped value).
    """
    if isinstance(a, float | int):  # one angle: plain math, a twentieth of numpy's cost
        w = math.remainder(a, TWO_PI)  # exact, and a itself when already in range
        return math.pi if w == -math.pi else w
    angle = np.asarray(a, dtype=np.float64)
    wrapped = math.pi - np.mod(math.pi - angle, TWO_PI)
    # np.mod can round a tiny negative remainder up to exactly 2π, which would give −π.
    wrapped = np.where(wrapped <= -math.pi, wrapped + TWO_PI, wrapped)
    # Angles already in range are returned bit for bit (the shift by π would round them).
    wrapped = np.where((angle > -math.pi) & (angle <= math.pi), angle, wrapped)
    if isinstance(a, np.ndarray):
        return wrapped
    return float(wrapped)


def _sinc(u: np.ndarray) -> np.ndarray:
    """Unnormalized sinc, sin(u)/u, elementwise; 1 at u = 0, no division by a value near 0."""
    u_sq = u * u
    series = 1.0 - u_sq / 6.0 * (1.0 - u_sq / 20.0)  # 1 − u²/6 + u⁴/120
    small = np.abs(u) < _SINC_SERIES_BELOW
    exact = np.divide(np.sin(u), u, out=np.ones_like(u), where=~small)
    return np.where(small, series, exact)


def integrate_pose(
    pose: tuple[float, float, float], v_mps: float, omega_radps: float, dt_s: float
) -> tuple[float, float, float]:
    """One unicycle's (x_m, y_m, theta_rad) advanced by ``dt_s``: :func:`integrate_unicycle`'s
    closed form in scalar math (an agent predicts its own pose every step; numpy on one row
    costs ~40 µs there). Theta is wrapped to (−π, π]; inputs must be finite."""
    x_m, y_m, theta_rad = pose
    half_turn_rad = 0.5 * omega_radps * dt_s
    if abs(half_turn_rad) < _SINC_SERIES_BELOW:
        u_sq = half_turn_rad * half_turn_rad
        sinc = 1.0 - u_sq / 6.0 * (1.0 - u_sq / 20.0)
    else:
        sinc = math.sin(half_turn_rad) / half_turn_rad
    chord_m = v_mps * dt_s * sinc
    heading_mid_rad = theta_rad + half_turn_rad
    return (
        x_m + chord_m * math.cos(heading_mid_rad),
        y_m + chord_m * math.sin(heading_mid_rad),
        wrap_angle(theta_rad + omega_radps * dt_s),
    )


def integrate_unicycle(
    pose: np.ndarray, v_mps: np.ndarray, omega_radps: np.ndarray, dt_s: float
) -> np.ndarray:
    """Advance N unicycles by ``dt_s`` seconds with constant commands, exactly (closed-form arc).

    Args:
        pose: (N, 3) array of rows [x_m, y_m, theta_rad] in the world frame.
        v_mps: (N,) forward speed of each robot, m/s (negative drives backwards).
        omega_radps: (N,) turn rate of each robot, rad/s (counter-clockwise positive).
        dt_s: step length in seconds, finite and ≥ 0.

    Returns:
        A new (N, 3) float64 array [x_m, y_m, theta_rad]; theta wrapped to (−π, π].
        The inputs are not modified.

    Raises:
        ValueError: on a shape mismatch, a non-finite input or a negative ``dt_s``.
    """
    pose_arr = np.asarray(pose, dtype=np.float64)
    v = np.asarray(v_mps, dtype=np.float64)
    omega = np.asarray(omega_radps, dtype=np.float64)
    if pose_arr.ndim != 2 or pose_arr.shape[1] != 3:
        raise ValueError(f"pose: expected shape (N, 3), got {pose_arr.shape}")
    n = pose_arr.shape[0]
    if v.shape != (n,):
        raise ValueError(f"v_mps: expected shape ({n},), got {v.shape}")
    if omega.shape != (n,):
        raise ValueError(f"omega_radps: expected shape ({n},), got {omega.shape}")
    if not (math.isfinite(dt_s) and dt_s >= 0.0):
        raise ValueError(f"dt_s: must be finite and ≥ 0, got {dt_s!r}")
    for name, arr in (("pose", pose_arr), ("v_mps", v), ("omega_radps", omega)):
        if not np.isfinite(arr).all():
            raise ValueError(f"{name}: must be finite")

    theta = pose_arr[:, 2]
    half_turn_rad = 0.5 * omega * dt_s
    chord_m = v * dt_s * _sinc(half_turn_rad)
    heading_mid_rad = theta + half_turn_rad

    out = np.empty_like(pose_arr)
    out[:, 0] = pose_arr[:, 0] + chord_m * np.cos(heading_mid_rad)
    out[:, 1] = pose_arr[:, 1] + chord_m * np.sin(heading_mid_rad)
    out[:, 2] = wrap_angle(theta + omega * dt_s)
    return out

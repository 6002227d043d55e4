"""A pose filter on odometry: the white part of the localization error averaged over ticks.

Odometry's velocities are the base's own (exact in the world; wheel encoders on a robot), its
position carries white noise of σ_n per axis on top of a bias and a slow drift. Each tick the
filter predicts its previous estimate forward with those velocities (unicycle, over the time
since the previous message) and moves it a fixed fraction K of the way towards the measured
position: a steady-state Kalman filter of a random walk (the drift's increments and the
prediction's own error, σ_q per tick) seen through white noise σ_n. It tracks the measurement's
slow part — truth, bias and drift pass — and leaves of the white part σ_n·√(K/(2 − K)). The
derivation, and what it does to the error bounds, is docs/theory/robust.md ("An odometry
filter").

The heading is filtered the same way with its own gain (its white noise σ_θ against what the
prediction with the mean angular speed misses); the velocities pass unchanged.

After a (re)start it averages the measurements since (gain 1/n) until the steady gain is the
larger. A measurement the prediction cannot explain — a jump beyond :data:`RESET_GATE_K` innovation
standard deviations, a clock that ran backwards or stood, a gap longer than
:data:`MAX_GAP_S` — is taken as it is: the filter restarts from it. Pure: the estimate is carried
in the controller's state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from swarm.config.realism import GAUSS_RADIUS_K, RealismConfig
from swarm.geometry import integrate_pose, wrap_angle
from swarm.messages import Odom, assemble

# The longest the filter takes to follow an error its model does not know (a push, a slipping
# wheel): the gain never falls below 1 − exp(−dt/T). With exact velocities and no drift the
# Kalman gain would go to 0 and the filter would trust its prediction forever.
MAX_TIME_CONSTANT_S = 0.5
# An innovation farther than this many of its standard deviations (radius, 2-D) is no noise but
# a jump (a relocalization, a reset odometry): the filter takes the measurement. Twice the
# per-sample radius of the error bounds: noise alone exceeds it with probability e^(−2k²) ≈ 1e-16.
RESET_GATE_K = 2.0 * GAUSS_RADIUS_K
# A gap between two messages longer than this restarts the filter too (the prediction over it
# is no longer good to a millimetre); pipeline.MAX_PERIOD_S, the longest period a command stands.
MAX_GAP_S = 0.25
# The sample count stops here: past it the steady gain (≥ 1 − e^(−dt/T)) is larger than 1/n at
# any control rate up to 1 kHz.
SAMPLES_CAP = 1000


class PoseEstimate(NamedTuple):
    """The filter's state: its last estimate (the odometry it was made from, with the filtered
    pose) and the measurements since the filter (re)started, that one included."""

    odom: Odom
    samples: int


def steady_state_gain(*, process_std_m: float, noise_std_m: float) -> float:
    """The steady-state Kalman gain of a random walk of per-step σ_q seen through white noise
    σ_n: the prior variance P⁻ solves P⁻ = (1 − K) P⁻ + σ_q², K = P⁻ / (P⁻ + σ_n²), so
    P⁻ = σ_q²/2 · (1 + √(1 + 4 σ_n²/σ_q²))."""
    if noise_std_m == 0.0:
        return 1.0
    q2, r2 = process_std_m**2, noise_std_m**2
    if q2 == 0.0:
        return 0.0
    prior = 0.5 * q2 * (1.0 + math.sqrt(1.0 + 4.0 * r2 / q2))
    return prior / (prior + r2)


def residual_white_std_m(*, gain: float, noise_std_m: float, model_std_m: float) -> float:
    """The part of the filtered error that the white noise and the prediction's own error
    leave, per axis: e_k = (1 − K)(e_{k−1} + m_k) + K n_k, stationary variance
    K σ_n²/(2 − K) + (1 − K)² σ_m²/(K (2 − K))."""
    k = gain
    white = k * noise_std_m**2 / (2.0 - k)
    model = (1.0 - k) ** 2 * model_std_m**2 / (k * (2.0 - k))
    return math.sqrt(white + model)


@dataclass(frozen=True)
class PoseFilter:
    gain: float  # K: the share of the position's innovation taken each tick
    heading_gain: float  # the same for the heading (1: it passes as measured)
    gate_m: float  # a position innovation (radius) beyond this restarts the filter
    gate_rad: float  # a heading innovation beyond this restarts it too
    mean_velocity: bool  # integrate with the mean of the two ticks' velocities (a lagging base)
    residual_std_m: float  # σ of the white part it leaves, per axis (residual_white_std_m)

    def update(self, est: PoseEstimate | None, odom: Odom) -> tuple[Odom, PoseEstimate]:
        """``odom`` with the filtered pose, and the new estimate."""
        prev = est.odom if est is not None else None
        dt = odom.t_s - prev.t_s if prev is not None else 0.0
        if est is None or prev is None or not 0.0 < dt <= MAX_GAP_S:
            return odom, PoseEstimate(odom, 1)
        v, w = odom.v_mps, odom.omega_radps
        if self.mean_velocity:
            v, w = 0.5 * (v + prev.v_mps), 0.5 * (w + prev.omega_radps)
        x, y, th = integrate_pose((prev.x_m, prev.y_m, prev.theta_rad), v, w, dt)
        ex, ey = odom.x_m - x, odom.y_m - y
        eth = wrap_angle(odom.theta_rad - th)
        if (
            math.hypot(ex, ey) > self.gate_m
            or abs(eth) > self.gate_rad
            or (ex - ex) + (ey - ey) + (eth - eth) != 0.0
        ):
            return odom, PoseEstimate(odom, 1)
        # Until the steady gain is reached, the mean of the measurements since the restart
        # (gain 1/n): the estimate's σ is then σ_n/√n, the least n measurements allow.
        n = est.samples + 1
        gain = max(self.gain, 1.0 / n)
        x, y = x + gain * ex, y + gain * ey
        th_gain = max(self.heading_gain, 1.0 / n)
        th = odom.theta_rad if th_gain == 1.0 else wrap_angle(th + th_gain * eth)
        filtered = at_pose(odom, x, y, th)
        return filtered, PoseEstimate(filtered, min(n, SAMPLES_CAP))


def at_pose(odom: Odom, x_m: float, y_m: float, theta_rad: float) -> Odom:
    """``odom`` with its pose replaced (hot path: no frozen ``__init__``)."""
    values = dict(odom.__dict__)
    values.update(x_m=x_m, y_m=y_m, theta_rad=theta_rad)
    return assemble(Odom, values)


def pose_filter(
    realism: RealismConfig,
    *,
    dt_s: float,
    v_max_mps: float,
    accel_max_mps2: float,
) -> PoseFilter | None:
    """The filter for the scenario's stated errors at control period ``dt_s``; None when its
    odometry has no white position noise (an ideal scenario: odometry passes as it is).

    The process noise per tick is the drift's increment, σ_d √(1 − e^(−2 dt/τ)), and the
    prediction's own error: with a base that lags, its speed changes within the tick at most at
    the wheels' slew limit (else the robot's), which the mean of the two ends integrates within
    a dt²/4; with the heading's white noise the chord turns by it, v_max dt σ_θ. An ideal base
    holds each command over the tick, so the message's own velocity integrates it exactly. The
    heading's: the angular speed's change within the tick, at most 2 a / track width, the same
    way (α dt²/4), against σ_θ; an ideal base turns exactly."""
    sigma_n = realism.pose_noise_std_m
    if sigma_n == 0.0:
        return None
    lagging = not realism.actuation_ideal
    accel = realism.wheel_accel_max_mps2 or accel_max_mps2
    drift = realism.pose_drift_std_m * math.sqrt(
        1.0 - math.exp(-2.0 * dt_s / realism.pose_drift_time_s)
    )
    model = math.hypot(
        accel * dt_s**2 / 4.0 if lagging else 0.0,
        v_max_mps * dt_s * realism.heading_noise_std_rad,
    )
    gain = steady_state_gain(process_std_m=math.hypot(drift, model), noise_std_m=sigma_n)
    floor = 1.0 - math.exp(-dt_s / MAX_TIME_CONSTANT_S)
    gain = max(gain, floor)
    innovation = math.sqrt(sigma_n**2 + gain * sigma_n**2 / (2.0 - gain) + drift**2 + model**2)
    sigma_th = realism.heading_noise_std_rad
    turn = 2.0 * accel / realism.wheel_separation_m * dt_s**2 / 4.0 if lagging else 0.0
    heading_gain = steady_state_gain(process_std_m=turn, noise_std_m=sigma_th)
    if heading_gain < 1.0:
        heading_gain = max(heading_gain, floor)
    heading_innovation = math.hypot(sigma_th, turn) * math.sqrt(2.0)
    return PoseFilter(
        gain=gain,
        heading_gain=heading_gain,
        gate_m=RESET_GATE_K * innovation,
        # The heading's innovation is one-dimensional: k of the 2-D radius is a wider gate than
        # its tail needs, and one that no white noise passes either.
        gate_rad=RESET_GATE_K * heading_innovation if sigma_th > 0.0 else math.inf,
        mean_velocity=lagging,
        residual_std_m=residual_white_std_m(gain=gain, noise_std_m=sigma_n, model_std_m=model),
    )

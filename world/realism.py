"""Real-robot imperfections the world applies (the scenario's ``[realism]``, swarm.config.realism).

Two parts, both off when the config is ideal:

* :class:`Base`, pure: what a differential-drive base does with the commands it is sent — they
  arrive ``cmd_latency_s`` late (a lost one leaves the last received in force), and each wheel's
  speed follows its target through a first-order lag and a slew limit (swarm.actuation, the
  model a controller that knows its base predicts with); the state it carries is
  :class:`BaseState`.
* :class:`Sensors`: what the robots are told — odometry with a constant bias, a slow
  Gauss–Markov drift and white noise (the agent's Peers are built from it, so they carry the
  same error), and scans that may be lost, carry a jittered stamp and vary in beam count. (An
  LDS-02 reports no return as NaN: that is ROS's representation, which the hardware adapter maps
  onto the wire's inf, hw_adapter/mapping.py; the wire itself never carries NaN.) It holds the
  error processes and their random streams (one per kind, so switching one imperfection on
  does not change the draws of another).

The world's truth (poses, velocities), the metrics and the record never see these errors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarm.actuation import latency_split, wheel_model
from swarm.config.realism import RealismConfig
from swarm.geometry import wrap_angle


@dataclass(frozen=True)
class BaseState:
    received: np.ndarray  # (lag_ticks + 2, N, 2) commands the base got, oldest first, per tick
    wheels_mps: np.ndarray  # (N, 2) left and right wheel speeds at the tick


class Base:
    """The base's response to commands (pure: :meth:`step` over :class:`BaseState`)."""

    def __init__(
        self,
        cfg: RealismConfig,
        *,
        dt_s: float,
        v_max_mps: float,
        omega_max_radps: float,
    ) -> None:
        self.dt_s = dt_s
        self.model = wheel_model(cfg, v_max_mps=v_max_mps, omega_max_radps=omega_max_radps)
        self.lag_ticks, self.split_s = latency_split(cfg.cmd_latency_s, dt_s)

    def initial(self, n: int) -> BaseState:
        return BaseState(received=np.zeros((self.lag_ticks + 2, n, 2)), wheels_mps=np.zeros((n, 2)))

    def step(
        self, pose: np.ndarray, state: BaseState, commands: np.ndarray, *, lost: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, BaseState]:
        """Integrate one tick: ``commands`` (N, 2), already saturated, are those sent at this
        tick, ``lost`` (N,) those that never arrive. Returns the new pose, the (N, 2) velocity at
        the end of the tick and the new state."""
        m = self.model
        arrived = np.where(lost[:, None], state.received[-1], commands)
        received = np.concatenate([state.received[1:], arrived[None]], axis=0)
        older, newer = received[-self.lag_ticks - 2], received[-self.lag_ticks - 1]
        wheels = state.wheels_mps
        pose, wheels = m.advance(pose, wheels, m.wheels(older[:, 0], older[:, 1]), self.split_s)
        pose, wheels = m.advance(
            pose, wheels, m.wheels(newer[:, 0], newer[:, 1]), self.dt_s - self.split_s
        )
        v, omega = m.unicycle(wheels)
        return pose, np.stack([v, omega], axis=1), BaseState(received=received, wheels_mps=wheels)


class Sensors:
    """Odometry and scan errors of N robots; the random streams come from ``seed``."""

    def __init__(self, cfg: RealismConfig, *, n: int, dt_s: float, seed: int) -> None:
        self.cfg = cfg
        self.n = n
        streams = np.random.SeedSequence([seed, 0x5EA1]).spawn(7)
        pose_rng, drift_rng, bias_rng, *rest = (np.random.default_rng(s) for s in streams)
        self._pose_rng, self._drift_rng = pose_rng, drift_rng
        self._stamp_rng, self._beams_rng, self._scan_loss_rng, self._cmd_loss_rng = rest
        angle = bias_rng.uniform(-math.pi, math.pi, n)
        self.bias_m = cfg.pose_bias_m * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        self._decay = math.exp(-dt_s / cfg.pose_drift_time_s)
        self.drift_m = cfg.pose_drift_std_m * drift_rng.standard_normal((n, 2))

    def measured_pose(self, pose: np.ndarray) -> np.ndarray:
        """The poses odometry reports at this tick (advances the drift by one tick)."""
        cfg = self.cfg
        out = np.array(pose, dtype=np.float64)
        if cfg.pose_drift_std_m > 0.0:
            kick = math.sqrt(1.0 - self._decay**2) * cfg.pose_drift_std_m
            self.drift_m = self._decay * self.drift_m + kick * self._drift_rng.standard_normal(
                (self.n, 2)
            )
        out[:, :2] += self.bias_m + self.drift_m
        if cfg.pose_noise_std_m > 0.0:
            out[:, :2] += cfg.pose_noise_std_m * self._pose_rng.standard_normal((self.n, 2))
        if cfg.heading_noise_std_rad > 0.0:
            noisy = out[:, 2] + cfg.heading_noise_std_rad * self._pose_rng.standard_normal(self.n)
            out[:, 2] = wrap_angle(noisy)
        return out

    def commands_lost(self) -> np.ndarray:
        """(N,) which of this tick's commands the network loses."""
        if self.cfg.cmd_loss_prob == 0.0:
            return np.zeros(self.n, dtype=bool)
        return self._cmd_loss_rng.random(self.n) < self.cfg.cmd_loss_prob

    def beams(self, nominal: int) -> np.ndarray | None:
        """(N,) this scan's beam count per robot, or None when it never varies."""
        j = self.cfg.scan_beams_jitter
        if j == 0:
            return None
        return np.maximum(8, nominal + self._beams_rng.integers(-j, j + 1, self.n))

    def scan_delivery(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """How this tick's scans reach the robots: (N,) which are lost, and (N,) the stamp each
        carries (the scan's time ``t_s`` with the stamp error)."""
        cfg = self.cfg
        lost = np.zeros(self.n, dtype=bool)
        if cfg.scan_loss_prob > 0.0:
            lost = self._scan_loss_rng.random(self.n) < cfg.scan_loss_prob
        jitter = np.zeros(self.n)
        if cfg.scan_stamp_jitter_s > 0.0:
            jitter = cfg.scan_stamp_jitter_s * self._stamp_rng.standard_normal(self.n)
        return lost, t_s + jitter

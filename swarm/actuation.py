"""A differential-drive base's response to its commands: wheel-speed lag and slew (pure).

One model for the two sides that need it: the world simulates a base with it ([realism],
world/realism.py), and a controller that knows its base predicts over its latency and leads its
command through the lag with it (agent/control/actuation.py). Each wheel's speed follows its
target through a first-order lag of time constant ``tau_s`` and a slew limit; the wheel speeds
give (v, ω) through the track width. Integrated in substeps of at most :data:`SUBSTEP_S`, each an
exact arc at the substep's final speeds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarm.config.realism import RealismConfig
from swarm.geometry import integrate_pose, integrate_unicycle

Pose = tuple[float, float, float]  # x_m, y_m, theta_rad
Wheels = tuple[float, float]  # left, right wheel speed (m/s)

SUBSTEP_S = 0.002  # longest substep (the lag is ≥ 10× this wherever it matters)


@dataclass(frozen=True)
class WheelModel:
    track_m: float  # wheel separation (m)
    tau_s: float  # first-order wheel-speed time constant (s; 0: instant)
    slew_mps2: float  # each wheel's speed slew limit (m/s²; 0: none)
    v_max_mps: float
    omega_max_radps: float

    def wheels(self, v_mps: np.ndarray, omega_radps: np.ndarray) -> np.ndarray:
        """(N, 2) left and right wheel speeds of (v, ω)."""
        b = 0.5 * self.track_m
        return np.stack([v_mps - omega_radps * b, v_mps + omega_radps * b], axis=-1)

    def unicycle(self, wheels_mps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(v, ω) of (N, 2) wheel speeds, within the robot's limits."""
        v = 0.5 * (wheels_mps[..., 0] + wheels_mps[..., 1])
        omega = (wheels_mps[..., 1] - wheels_mps[..., 0]) / self.track_m
        return (
            np.clip(v, -self.v_max_mps, self.v_max_mps),
            np.clip(omega, -self.omega_max_radps, self.omega_max_radps),
        )

    def decay(self, duration_s: float) -> float:
        """The lag's e^(−t/τ) over ``duration_s`` (0 for an instant base)."""
        return 0.0 if self.tau_s == 0.0 else math.exp(-duration_s / self.tau_s)

    def _substeps(self, duration_s: float) -> tuple[int, float, float, float]:
        """How :meth:`advance` cuts ``duration_s``: the number of substeps, their length, the
        fraction of the gap to the target the lag closes in one, and the slew bound in one."""
        steps = max(1, math.ceil(duration_s / SUBSTEP_S - 1e-9))
        h = duration_s / steps
        slew = math.inf if self.slew_mps2 == 0.0 else self.slew_mps2 * h
        return steps, h, 1.0 - self.decay(h), slew

    def advance(
        self, pose: np.ndarray, wheels_mps: np.ndarray, target_mps: np.ndarray, duration_s: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Drive (N, 3) poses for ``duration_s`` with the wheels following (N, 2) targets;
        the new poses and wheel speeds."""
        if duration_s <= 0.0:
            return pose, wheels_mps
        steps, h, follow, slew = self._substeps(duration_s)
        wheels = wheels_mps
        for _ in range(steps):
            wheels = wheels + np.clip((target_mps - wheels) * follow, -slew, slew)
            v, omega = self.unicycle(wheels)
            pose = integrate_unicycle(pose, v, omega, h)
        return pose, wheels

    def advance_one(
        self, pose: Pose, wheels_mps: Wheels, target_mps: Wheels, duration_s: float
    ) -> tuple[Pose, Wheels]:
        """:meth:`advance` for one robot in scalar math (a controller predicts its own base
        every step, over tens of substeps; numpy on one row costs ~20× more there). The same
        operations in the same order: equal to :meth:`advance` up to rounding."""
        if duration_s <= 0.0:
            return pose, wheels_mps
        steps, h, follow, slew = self._substeps(duration_s)
        left, right = wheels_mps
        target_l, target_r = target_mps
        v_max, w_max, track = self.v_max_mps, self.omega_max_radps, self.track_m
        for _ in range(steps):
            left += min(max((target_l - left) * follow, -slew), slew)
            right += min(max((target_r - right) * follow, -slew), slew)
            v = min(max(0.5 * (left + right), -v_max), v_max)
            omega = min(max((right - left) / track, -w_max), w_max)
            pose = integrate_pose(pose, v, omega, h)
        return pose, (left, right)

    def wheels_one(self, v_mps: float, omega_radps: float) -> Wheels:
        """:meth:`wheels` of one (v, ω)."""
        b = 0.5 * self.track_m
        return v_mps - omega_radps * b, v_mps + omega_radps * b

    def unicycle_one(self, wheels_mps: Wheels) -> tuple[float, float]:
        """:meth:`unicycle` of one robot's wheel speeds."""
        left, right = wheels_mps
        v = min(max(0.5 * (left + right), -self.v_max_mps), self.v_max_mps)
        omega = min(max((right - left) / self.track_m, -self.omega_max_radps), self.omega_max_radps)
        return v, omega


def latency_split(latency_s: float, dt_s: float) -> tuple[int, float]:
    """A command latency as (whole ticks, the rest in s): within a tick the previous command
    acts for the rest before the newer one arrives (the world's base and the controller's
    prediction both split it so)."""
    lag = math.floor(latency_s / dt_s + 1e-9)
    return lag, max(0.0, latency_s - lag * dt_s)


def wheel_model(cfg: RealismConfig, *, v_max_mps: float, omega_max_radps: float) -> WheelModel:
    """The wheels a scenario's ``[realism]`` describes."""
    return WheelModel(
        track_m=cfg.wheel_separation_m,
        tau_s=cfg.wheel_time_constant_s,
        slew_mps2=cfg.wheel_accel_max_mps2,
        v_max_mps=v_max_mps,
        omega_max_radps=omega_max_radps,
    )

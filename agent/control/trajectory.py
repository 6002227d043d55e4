"""Point-to-point reference trajectories p_d(t) with ṗ_d(t) and p̈_d(t).

Both profiles move along the straight segment start → goal with a scalar timing law s(t),
``p_d(t) = start + s(t) · (goal − start)/L``, and hold the goal after they end. The duration is
chosen from the actuator limits, never given by hand, so the reference never asks for more than
``cruise_mps ≤ v_max_mps`` or ``accel_mps2 ≤ accel_max_mps2``:

* ``trapezoid`` (default): accelerate at ``accel_mps2`` to ``cruise_mps``, cruise, decelerate
  (a triangle when the segment is too short to reach cruise). Time-optimal under both bounds.
* ``sinusoid``: the lab's timing ``s(t) = L (1 − cos(π t / T)) / 2``; peak speed ``L π / (2T)``
  and peak acceleration ``L π² / (2T²)``, so ``T = max(L π / (2 v), π √(L / (2 a)))``. It takes
  π/2 ≈ 1.57× longer than cruising at the same peak speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

from swarm.geometry import Vec2


@dataclass(frozen=True)
class Trajectory:
    start_m: Vec2
    goal_m: Vec2
    t0_s: float  # sim time at which the motion starts
    duration_s: float
    profile: str  # "trapezoid" | "sinusoid"
    cruise_mps: float  # peak speed along the path
    accel_mps2: float  # peak acceleration along the path

    @property
    def end_s(self) -> float:
        """Sim time at which the reference reaches the goal (and holds it from then on)."""
        return self.t0_s + self.duration_s

    @cached_property
    def length_m(self) -> float:
        return math.hypot(self.goal_m[0] - self.start_m[0], self.goal_m[1] - self.start_m[1])

    def _timing(self, tau_s: float) -> tuple[float, float, float]:
        """Arc length s, speed ṡ and acceleration s̈ at time tau after the start."""
        L, T = self.length_m, self.duration_s
        if tau_s <= 0.0 or L == 0.0:
            return 0.0, 0.0, 0.0
        if tau_s >= T:
            return L, 0.0, 0.0
        if self.profile == "sinusoid":
            w = math.pi / T
            return (
                0.5 * L * (1.0 - math.cos(w * tau_s)),
                0.5 * L * w * math.sin(w * tau_s),
                0.5 * L * w * w * math.cos(w * tau_s),
            )
        a = self.accel_mps2
        t_acc = self.cruise_mps / a
        if tau_s < t_acc:
            return 0.5 * a * tau_s * tau_s, a * tau_s, a
        if tau_s <= T - t_acc:
            return 0.5 * a * t_acc * t_acc + self.cruise_mps * (tau_s - t_acc), self.cruise_mps, 0.0
        r = T - tau_s
        return L - 0.5 * a * r * r, a * r, -a

    def sample(self, t_s: float) -> tuple[Vec2, Vec2, Vec2]:
        """(p_d, ṗ_d, p̈_d) in the world frame at sim time ``t_s``."""
        s, sd, sdd = self._timing(t_s - self.t0_s)
        L = self.length_m
        if L == 0.0:
            return self.goal_m, (0.0, 0.0), (0.0, 0.0)
        ux = (self.goal_m[0] - self.start_m[0]) / L
        uy = (self.goal_m[1] - self.start_m[1]) / L
        return (
            (self.start_m[0] + s * ux, self.start_m[1] + s * uy),
            (sd * ux, sd * uy),
            (sdd * ux, sdd * uy),
        )


def plan_point_to_point(
    *,
    start_m: Vec2,
    goal_m: Vec2,
    v_max_mps: float,
    accel_max_mps2: float,
    profile: str = "trapezoid",
    speed_fraction: float = 0.8,
    accel_fraction: float = 0.25,
    t0_s: float = 0.0,
) -> Trajectory:
    """The fastest reference of ``profile`` whose speed and acceleration stay within the
    given fractions of the robot's limits."""
    if not (0.0 < speed_fraction <= 1.0 and 0.0 < accel_fraction <= 1.0):
        raise ValueError("speed_fraction and accel_fraction must be in (0, 1]")
    v = speed_fraction * v_max_mps
    a = accel_fraction * accel_max_mps2
    L = math.hypot(goal_m[0] - start_m[0], goal_m[1] - start_m[1])
    if profile == "sinusoid":
        duration = max(L * math.pi / (2.0 * v), math.pi * math.sqrt(L / (2.0 * a)))
        # Report the peaks actually reached (≤ the bounds).
        cruise = L * math.pi / (2.0 * duration) if duration > 0 else 0.0
        accel = L * math.pi**2 / (2.0 * duration**2) if duration > 0 else 0.0
    elif profile == "trapezoid":
        if L >= v * v / a:
            duration, cruise = L / v + v / a, v
        else:  # triangle: the peak speed is reached at the midpoint
            cruise = math.sqrt(L * a)
            duration = 2.0 * cruise / a
        accel = a
    else:
        raise ValueError(f"unknown trajectory profile {profile!r}")
    return Trajectory(
        start_m=(float(start_m[0]), float(start_m[1])),
        goal_m=(float(goal_m[0]), float(goal_m[1])),
        t0_s=t0_s,
        duration_s=duration,
        profile=profile,
        cruise_mps=cruise,
        accel_mps2=accel,
    )

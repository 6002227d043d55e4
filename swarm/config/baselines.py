"""Typed configuration of the two baseline controllers (modes robotarium and orca).

Both are implemented from their papers for comparison only (agent/control/baselines/); their
gains and lengths are validated here, by name, like every other configuration.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from swarm.config.validate import real_field

MAX_PROJECTION_DISTANCE_M = 0.5  # the controlled point must stay near the robot


def check_baseline_config(config: Any, *, name: str) -> None:
    """A baseline's config (a dataclass of gains and lengths, with ``projection_distance_m``):
    every field a finite number > 0 and the projection distance at most
    :data:`MAX_PROJECTION_DISTANCE_M`; ConfigError naming ``name.field`` otherwise."""
    for f in fields(config):
        hi = MAX_PROJECTION_DISTANCE_M if f.name == "projection_distance_m" else None
        real_field(config, f.name, lo=0.0, lo_open=True, hi=hi, prefix=f"{name}.")


@dataclass(frozen=True)
class RobotariumConfig:
    # l: the controlled point p_l = p + l (cos θ, sin θ); the Robotarium's default 0.05 m
    projection_distance_m: float = 0.05
    # γ in ḣ ≥ −γ h³ with h in m², hence 1/(m⁴·s); the Robotarium's default 100
    barrier_gain_per_m4_s: float = 100.0
    # k in u_nom = k (goal − p); the Robotarium's single-integrator position controller uses 1
    goal_gain_per_s: float = 1.0

    def __post_init__(self) -> None:
        check_baseline_config(self, name="robotarium")


@dataclass(frozen=True)
class OrcaConfig:
    # τ: only collisions with other robots within this time constrain the velocity; short
    # enough that far robots do not block the way, long enough to react in time at cruise speed
    # (docs/decisions.md has the layouts it was chosen on).
    time_horizon_s: float = 2.0
    # τ_w: the same for the arena walls (RVO2's timeHorizonObst)
    time_horizon_walls_s: float = 2.0
    # l: ORCA's holonomic agent is the point p_l = p + l (cos θ, sin θ); as the robotarium's
    projection_distance_m: float = 0.05
    # k in the preferred velocity k (goal − p), saturated at the cruise speed (as robotarium)
    goal_gain_per_s: float = 1.0

    def __post_init__(self) -> None:
        check_baseline_config(self, name="orca")

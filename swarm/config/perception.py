"""Typed configuration of mode vision's perception (every field with its unit).

The scenario file's optional ``[perception]`` table maps onto :class:`PerceptionConfig`, except
``robot_radius_m``: the scenario's robots all have one radius, ``[robot] radius_m``, which the
loader passes in (and rejects in the table by name).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

from swarm.config.validate import ConfigError, integer_field, real_field

# Every other field is a finite real > 0; these are integers with a least value ...
INTEGER_MINIMA = {
    "max_gap_beams": 0,
    "min_points": 3,
    "fit_iterations": 1,
    "max_tracks": 1,
    "static_points_max": 0,
}
# ... and these reals have other bounds (check_real's keywords).
REAL_BOUNDS: dict[str, dict[str, Any]] = {
    "jump_spacing_factor": {"lo": 1.0},
    "max_coast_s": {"lo": 0.0, "lo_open": True, "hi": 60.0},
    "min_arc_rad": {"lo": 0.0, "lo_open": True, "hi": math.pi, "hi_open": True},
}


@dataclass(frozen=True)
class PerceptionConfig:
    # --- what is being looked for -------------------------------------------------------------
    robot_radius_m: float = 0.15  # known radius of every other robot (m)
    # --- segmentation ----------------------------------------------------------------------------
    jump_m: float = 0.10  # consecutive returns farther apart than this split a segment (m) …
    jump_spacing_factor: float = 3.0  # … plus this × r·Δφ, the spacing on a facing surface (≥ 1)
    max_gap_beams: int = 2  # missing beams (dropouts) tolerated inside a segment (≥ 0)
    # --- classification ----------------------------------------------------------------------
    min_points: int = 3  # fewest returns of a robot detection (≥ 3: the fit has 2 unknowns)
    fit_residual_max_m: float = 0.025  # largest RMS residual of an accepted circle fit (m)
    chord_tolerance_m: float = 0.01  # a robot's chord may exceed 2·robot_radius_m by this (m)
    min_arc_rad: float = 0.35  # smallest arc the points cover around the fitted centre (rad)
    edge_tolerance_m: float = 0.03  # a beam beside a robot may cut its disc this deep (m)
    fit_iterations: int = 2  # Gauss–Newton steps of the fixed-radius circle fit (≥ 1)
    meas_std_m: float = 0.01  # standard deviation of one range return (m): fit covariance
    # --- tracking --------------------------------------------------------------------------------
    gate_m: float = 0.3  # largest distance predicted track ↔ detection that can associate (m)
    accel_noise_mps2: float = 0.2  # white-jerk intensity: acceleration random walk per √s (m/s²)
    init_speed_std_mps: float = 0.3  # prior std of each velocity component of a new track (m/s)
    init_accel_std_mps2: float = 0.1  # prior std of each acceleration component, new track (m/s²)
    max_coast_s: float = 1.0  # a track unseen for longer than this is deleted (s)
    max_tracks: int = 16  # most tracks kept at once (≥ 1)
    # --- what the controller gets ----------------------------------------------------------
    static_points_max: int = 64  # closest non-robot returns kept as static points (≥ 0)
    inflation_max_m: float = 0.3  # cap on the uncertainty inflation of a disc's distance (m)

    def __post_init__(self) -> None:
        prefix = "perception."
        for f in fields(self):
            if f.name in INTEGER_MINIMA:
                integer_field(self, f.name, lo=INTEGER_MINIMA[f.name], prefix=prefix)
            elif f.name in REAL_BOUNDS:
                real_field(self, f.name, **REAL_BOUNDS[f.name], prefix=prefix)
            else:
                real_field(self, f.name, lo=0.0, lo_open=True, prefix=prefix)
        if self.edge_tolerance_m >= self.robot_radius_m:
            raise ConfigError(
                "perception.edge_tolerance_m",
                f"must be < robot_radius_m ({self.robot_radius_m}), got {self.edge_tolerance_m}",
            )

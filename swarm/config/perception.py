"""Typed configuration of mode vision's perception (every field with its unit).

The scenario's robots all have one radius, which the controller passes in as
``robot_radius_m``; the other fields keep their defaults unless a caller sets them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from swarm.config.control import ConfigError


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
        ints_min = {"max_gap_beams": 0, "min_points": 3, "fit_iterations": 1, "max_tracks": 1}
        ints_min["static_points_max"] = 0
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ints_min:
                if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                    raise ConfigError(f"perception.{f.name}: must be an integer, got {value!r}")
                if value < ints_min[f.name]:
                    raise ConfigError(
                        f"perception.{f.name}: must be ≥ {ints_min[f.name]}, got {value}"
                    )
                continue
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float, np.integer, np.floating))
                or not math.isfinite(value)
                or value <= 0
            ):
                raise ConfigError(
                    f"perception.{f.name}: must be a finite number > 0, got {value!r}"
                )
        if self.jump_spacing_factor < 1.0:
            raise ConfigError(
                f"perception.jump_spacing_factor: must be ≥ 1, got {self.jump_spacing_factor}"
            )
        if self.edge_tolerance_m >= self.robot_radius_m:
            raise ConfigError(
                f"perception.edge_tolerance_m: must be < robot_radius_m ({self.robot_radius_m}), "
                f"got {self.edge_tolerance_m}"
            )
        if self.max_coast_s > 60.0:
            raise ConfigError(f"perception.max_coast_s: must be ≤ 60 s, got {self.max_coast_s}")
        if self.min_arc_rad >= math.pi:
            raise ConfigError(f"perception.min_arc_rad: must be < π, got {self.min_arc_rad}")

"""Typed configuration of the world's real-robot imperfections (the scenario's ``[realism]``).

Off by default: every field at its default is the ideal simulator (a command acts at once and
exactly, odometry is the truth, scans are on time). The world applies what is set here to what
it *reports and does*; its truth, metrics and record stay exact (world/realism.py).

``profile`` names a set of values (:data:`PROFILES`) that the fields a table leaves out take;
a field the table sets wins. The resolved config keeps every value, so writing it back and
reading it again gives the same config. Where each number of a profile comes from is in the
scenario guide (docs/guides/scenarios.md, Realism).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from swarm.config.validate import (
    check_keys,
    check_string,
    integer_field,
    real_field,
    string_field,
)

IDEAL = "ideal"
TURTLEBOT3 = "turtlebot3"


@dataclass(frozen=True)
class RealismConfig:
    profile: str = IDEAL  # the named set of values the unset fields took (PROFILES)
    # --- actuation: the base ------------------------------------------------------------------
    cmd_latency_s: float = 0.0  # a command's travel from the agent to the wheels (s)
    wheel_time_constant_s: float = 0.0  # first-order wheel-speed response (s; 0: instant)
    wheel_accel_max_mps2: float = 0.0  # each wheel's speed slew limit (m/s²; 0: none)
    wheel_separation_m: float = 0.160  # track width: (v, ω) ↔ wheel speeds (Burger: 0.160 m)
    cmd_loss_prob: float = 0.0  # a command lost on the way: the base keeps the last one it got
    # --- localization: odometry, and so the Peers each agent builds from its own --------------
    pose_noise_std_m: float = 0.0  # white position noise of each odometry message (m, per axis)
    heading_noise_std_rad: float = 0.0  # white heading noise of each odometry message (rad)
    pose_bias_m: float = 0.0  # constant position offset, its direction drawn per robot (m)
    pose_drift_std_m: float = 0.0  # slow drift: stationary std of a Gauss–Markov offset (m)
    pose_drift_time_s: float = 10.0  # the drift's correlation time (s)
    # --- LIDAR --------------------------------------------------------------------------------
    lidar_hz: float = 0.0  # the sensor's scan rate; 0: [timing] lidar_hz (set, it replaces it)
    scan_stamp_jitter_s: float = 0.0  # std of each scan's stamp error (t_s; the tick is exact)
    scan_beams_jitter: int = 0  # each scan's beam count varies uniformly within ± this
    scan_loss_prob: float = 0.0  # a scan lost on the way (the agent keeps its previous one)

    def __post_init__(self) -> None:
        prefix = "realism."
        string_field(self, "profile", choices=tuple(PROFILES), prefix=prefix)
        for name, bounds in INTEGER_BOUNDS.items():
            integer_field(self, name, **bounds, prefix=prefix)
        for name, real_bounds in REAL_BOUNDS.items():
            real_field(self, name, **real_bounds, prefix=prefix)

    @property
    def is_ideal(self) -> bool:
        """True when nothing differs from the ideal simulator (the profile name aside)."""
        return all(getattr(self, f.name) == f.default for f in fields(self) if f.name != "profile")

    @property
    def actuation_ideal(self) -> bool:
        return (
            self.cmd_latency_s == 0.0
            and self.wheel_time_constant_s == 0.0
            and (self.wheel_accel_max_mps2 == 0.0 and self.cmd_loss_prob == 0.0)
        )

    @property
    def pose_error_bound_m(self) -> float:
        """A bound on one robot's odometry position error (m, a radius) that a sample exceeds
        with probability at most :data:`ERROR_TAIL_PROB`: the bias plus the radius of the 2-D
        Gaussian of drift and noise at that tail (docs/theory/robust.md)."""
        return self.pose_error_bound(white_std_m=self.pose_noise_std_m)

    @property
    def pair_error_bound_m(self) -> float:
        """The same bound on the error of the difference of two robots' positions (each with its
        own independent bias direction, drift and noise): 2 b + k √2 σ."""
        return self.pair_error_bound(white_std_m=self.pose_noise_std_m)

    def pose_error_bound(self, *, white_std_m: float) -> float:
        """:attr:`pose_error_bound_m` of a position whose white part is ``white_std_m`` per axis
        instead of the odometry's own (a filtered one: agent/control/odometry.py)."""
        return self.pose_bias_m + GAUSS_RADIUS_K * math.hypot(white_std_m, self.pose_drift_std_m)

    def pair_error_bound(self, *, white_std_m: float) -> float:
        """:attr:`pair_error_bound_m` of two such positions."""
        sigma = math.hypot(white_std_m, self.pose_drift_std_m)
        return 2.0 * self.pose_bias_m + GAUSS_RADIUS_K * math.sqrt(2.0) * sigma


# The per-sample tail of the localization bounds, and the radius (in σ) of an isotropic 2-D
# Gaussian that holds but that often: P(|e| > k σ) = exp(−k²/2).
ERROR_TAIL_PROB = 1e-4
GAUSS_RADIUS_K = math.sqrt(-2.0 * math.log(ERROR_TAIL_PROB))


# The checks of every field but the profile (swarm.config.validate's keywords). The upper
# bounds are where a setting is a unit slip rather than a robot (ms for s, cm for m).
_PROBABILITY = {"lo": 0.0, "hi": 1.0, "hi_open": True}
INTEGER_BOUNDS: dict[str, dict[str, int]] = {"scan_beams_jitter": {"lo": 0, "hi": 1000}}
REAL_BOUNDS: dict[str, dict[str, Any]] = {
    "cmd_latency_s": {"lo": 0.0, "hi": 2.0},
    "wheel_time_constant_s": {"lo": 0.0, "hi": 5.0},
    "wheel_accel_max_mps2": {"lo": 0.0, "hi": 10.0},
    "wheel_separation_m": {"lo": 0.0, "lo_open": True, "hi": 10.0},
    "cmd_loss_prob": _PROBABILITY,
    "pose_noise_std_m": {"lo": 0.0, "hi": 10.0},
    "heading_noise_std_rad": {"lo": 0.0, "hi": 10.0},
    "pose_bias_m": {"lo": 0.0, "hi": 10.0},
    "pose_drift_std_m": {"lo": 0.0, "hi": 10.0},
    "pose_drift_time_s": {"lo": 0.0, "lo_open": True, "hi": 3600.0},
    "lidar_hz": {"lo": 0.0, "hi": 1000.0},
    "scan_stamp_jitter_s": {"lo": 0.0, "hi": 1.0},
    "scan_loss_prob": _PROBABILITY,
}

# The named profiles: the fields they set (the rest keep their defaults).
PROFILES: dict[str, dict[str, Any]] = {
    IDEAL: {},
    TURTLEBOT3: {
        "cmd_latency_s": 0.04,
        "wheel_time_constant_s": 0.1,
        "wheel_accel_max_mps2": 1.5,
        "wheel_separation_m": 0.160,
        "cmd_loss_prob": 0.01,
        "pose_noise_std_m": 0.005,
        "heading_noise_std_rad": 0.0087,
        "pose_bias_m": 0.01,
        "pose_drift_std_m": 0.01,
        "pose_drift_time_s": 10.0,
        "lidar_hz": 5.0,
        "scan_stamp_jitter_s": 0.01,
        "scan_beams_jitter": 3,
        "scan_loss_prob": 0.02,
    },
}


def build_realism(value: Mapping[str, Any]) -> RealismConfig:
    """A scenario's ``[realism]`` table: the profile's values under the table's own."""
    known = [f.name for f in fields(RealismConfig)]
    check_keys(value, known=known, path="realism")
    profile = check_string("realism.profile", value.get("profile", IDEAL), choices=PROFILES)
    return RealismConfig(**{**PROFILES[profile], **value, "profile": profile})

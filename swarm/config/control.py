"""Typed configuration of one robot's controller (every field with its unit).

The scenario file's optional ``[control]`` table maps one to one onto :class:`ControlConfig`;
omitted fields take the defaults below. Validation lives in ``__post_init__`` so a bad value is
rejected with the field's name before anything starts.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from swarm.config.validate import (
    ConfigError,
    bool_field,
    check_keys,
    integer_field,
    real_field,
    string_field,
)

TRAJECTORY_PROFILES = ("trapezoid", "sinusoid")
# Every other number is a finite real > 0; these are integers ≥ 1 ...
INTEGER_FIELDS = ("max_neighbors", "vision_static_points", "brake_sectors")
BOOL_FIELDS = (
    "contact_guard",
    "compensate_actuation",
    "robust_margins",
    "filter_odometry",
    "arena_known",
)
# ... and these reals have an upper bound too: fractions of a limit, and "ahead of the robot".
UPPER_BOUNDS = {
    "speed_fraction": 1.0,
    "accel_fraction": 1.0,
    "homing_speed_fraction": 1.0,
    "keep_right_side_cone_deg": 90.0,
}


@dataclass(frozen=True)
class ControlConfig:
    # --- nominal trajectory -------------------------------------------------------------
    trajectory: str = "trapezoid"  # "trapezoid" (fast default) or "sinusoid" (the lab's timing)
    # The reference cruises at v_max: a limit, not a target (the CBF-QP does the slowing).
    speed_fraction: float = 1.0  # cruise speed of the reference as a fraction of v_max_mps
    accel_fraction: float = 0.25  # reference acceleration as a fraction of accel_max_mps2
    # --- tracking law z = p̈_d + K_d ė + K_p e (pole placement, see tracking.py) ---------------
    tracking_omega_n_radps: float = 0.8  # natural frequency of the closed-loop error dynamics
    tracking_zeta: float = 1.0  # damping ratio (1 = critically damped, no overshoot)
    tracking_feedback_max_mps2: float = 0.35  # saturation (norm) of the feedback part of z_track
    # --- homing law once the reference has ended (a robot held up goes home, tracking.py) ------
    homing_gain_per_s: float = 2.0  # λ: v_home = min(λ d, speed); slows within speed/λ of goal
    homing_speed_fraction: float = 1.0  # homing speed as a fraction of v_max_mps
    # --- holding at the goal (every mode, pipeline.goal_hold) --------------------------------
    # Once the reference has ended, a robot closer than goal_hold_m to its goal holds still
    # (brakes, never turns) until it is pushed farther than goal_release_m away: a hysteresis
    # wide enough that odometry noise (millimetres) never toggles it.
    goal_hold_m: float = 0.02
    goal_release_m: float = 0.05
    # --- second-order CBF ḧ + k₁ḣ + k₂h ≥ 0 (conditions checked in barriers.py) --------------
    k1_per_s: float = 2.0  # k₁ > 0
    k2_per_s2: float = 0.75  # k₂ > 0, k₁² ≥ 4k₂ (real roots: h never oscillates below 0)
    # --- QP cost (z − z_nom)ᵀ Q (z − z_nom), Q = R(θ) diag(q_t, q_n) R(θ)ᵀ -------------------
    q_tangent: float = 10.0  # weight on changing the along-track acceleration (braking)
    q_normal: float = 1.0  # weight on changing the lateral acceleration (steering)
    # --- symmetry breaker: a handed keep-right rule in the nominal input ---------------------
    keep_right_accel_mps2: float = 0.35  # peak rightward acceleration added to z_nom
    keep_right_horizon_s: float = 5.0  # only conflicts predicted within this time count
    keep_right_clearance_m: float = 0.35  # predicted miss distance (beyond 2r+margin) that counts
    # A conflict ahead (within the cone) predicted to miss by more than this already has a side:
    # the bias widens the miss there instead of keeping right (symmetry.py, crossings).
    keep_right_side_miss_m: float = 0.05
    keep_right_side_cone_deg: float = 45.0  # half-angle of "ahead", about the preferred heading
    # --- escape from a still ring (symmetry.still_ring, modes state and vision) --------------
    # A robot at rest short of its goal, with a neighbour within escape_near_m beyond its pair
    # distance and every such neighbour at rest too, for escape_after_s, drops its goal pull
    # and keeps right alone (the ring turns and opens) for escape_for_s.
    escape_after_s: float = 1.0
    escape_for_s: float = 2.0
    escape_near_m: float = 0.5
    # --- singular region of the dynamic extension (v → 0) ------------------------------------
    v_singular_mps: float = 0.02  # below this |v| the robot turns in place instead of z_n / v
    heading_gain_per_s: float = 4.0  # proportional gain of the in-place turn
    slow_mps: float = 0.03  # below this speed a robot leaves pair conditions to moving robots
    # --- neighbourhood ---------------------------------------------------------------------
    sensing_radius_m: float = 3.0  # neighbours farther than this are not constrained
    max_neighbors: int = 12  # QP rows for neighbours (the closest ones are kept)
    vision_static_points: int = 8  # mode vision: closest non-robot scan points as QP rows
    peer_timeout_s: float = 0.5  # a Peer older than this is a standing disc (its robot stopped)
    # Inside a disc's margin (h < 0) never drive towards it (barriers.contact_guard). Off only
    # to study the bare CBF-QP (docs/theory/barriers.md, the initial condition).
    contact_guard: bool = True
    # With a [realism] base that has latency or wheel lag: predict over the latency and lead
    # through the lag (agent/control/actuation.py). Off only to measure what that buys.
    compensate_actuation: bool = True
    # With [realism] errors: inflate every barrier's margin by the stated position-error bound
    # and the latency's reach that is not compensated (pipeline.robust_margin_m). Off only to
    # measure what that buys; an ideal scenario adds nothing either way.
    robust_margins: bool = True
    # With [realism] white position noise: filter the odometry's position with its own
    # velocities (agent/control/odometry.py) and size the robust margins from what it leaves.
    # Off only to measure what that buys; an ideal scenario passes odometry unchanged either way.
    filter_odometry: bool = True
    # The controller is given the scenario's [arena]: its wall rows, and (mode vision) wall
    # pieces told by position. False: a lab whose walls the controller only sees in its scan
    # (the world keeps them). On by default; off to measure perception without that knowledge.
    arena_known: bool = True
    # --- braking CBF (mode brake, lab section 2.1) -----------------------------------------
    # γ in ḣ ≥ −γ h. The braking barrier treats scan points as static, so an obstacle closing at
    # v_o pushes the robot back until d² − D² = −2 d v_o / γ: with γ = 5 and D = r + margin =
    # 0.2 m that stops at d ≈ 0.17 m > r for v_o ≤ 0.15 m/s (a person walking slowly at it).
    brake_gamma_per_s: float = 5.0
    brake_sectors: int = 12  # the closest scan point in each angular sector is a constraint

    def __post_init__(self) -> None:
        prefix = "control."
        string_field(self, "trajectory", choices=TRAJECTORY_PROFILES, prefix=prefix)
        for name in BOOL_FIELDS:
            bool_field(self, name, prefix=prefix)
        for f in fields(self):
            if f.name == "trajectory" or f.name in BOOL_FIELDS:
                continue
            if f.name in INTEGER_FIELDS:
                integer_field(self, f.name, lo=1, prefix=prefix)
            else:
                hi = UPPER_BOUNDS.get(f.name)
                real_field(self, f.name, lo=0.0, lo_open=True, hi=hi, prefix=prefix)
        if self.goal_release_m <= self.goal_hold_m:
            raise ConfigError(
                "control.goal_hold_m, control.goal_release_m",
                "need goal_release_m > goal_hold_m "
                f"(got {self.goal_release_m}, {self.goal_hold_m})",
            )
        if self.k1_per_s**2 < 4.0 * self.k2_per_s2:
            raise ConfigError(
                "control.k1_per_s, control.k2_per_s2",
                "need k1² ≥ 4·k2 so that the roots of s² + k1 s + k2 are real "
                f"(got k1={self.k1_per_s}, k2={self.k2_per_s2})",
            )

    @classmethod
    def from_mapping(cls, table: dict[str, Any]) -> ControlConfig:
        """Build from a TOML table, rejecting unknown keys by name."""
        check_keys(table, known=[f.name for f in fields(cls)], path="control")
        return cls(**table)

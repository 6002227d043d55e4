"""Plausibility: is a well-formed message physically possible in this run? (pure: no I/O, no
clock; the caller passes "now").

Decoding (:mod:`swarm.messages`) checks types, shapes and finiteness; a finite x of 1e200 passes
it and overflows the controller. Every node checks each decoded message that reaches control or
simulation against :class:`Bounds`, derived from the scenario, before acting on it; a function
per message returns None (plausible) or a one-line reason, and the node drops and counts
``implausible`` exactly like a malformed message.

Every bound is a stated multiple of a scenario limit, chosen wide: a legitimate message must
never be dropped, and the bounds exist to keep numbers in the range where control arithmetic is
exact, not to judge behaviour (what the shipped scenarios reach is in docs/decisions.md,
"Plausibility bounds"). Spoofing is another layer's job (claims, ACL).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarm.messages import Cmd, Odom, Peer, Scan, Telemetry
from swarm.scenario import Scenario

# Positions: a robot stays within the arena, or near the places the scenario names (starts,
# goals, obstacle paths). The margin covers odometry drift on hardware and robots pushed out of
# a simulated arena (walls are counted, not enforced); measured: no shipped run leaves the
# arena or the layout's box by more than 0.4 m.
POSITION_MARGIN_M = 25.0
# Speeds: odometry reports what the base did (at most v_max, ω_max in simulation); a robot
# pushed or lifted by hand reads a few times more on its wheel encoders.
SPEED_MULTIPLE = 10.0
# Accelerations (a Peer's ax, ay: the z its robot applied): a CBF mode's z stays within
# accel_max along track and |v|·ω_max across it, but a mode over velocities (brake, the
# baselines) may reverse its speed in one tick, 2·v_max/dt. Measured: 6.6·accel_max (brake), at
# most 1.0·accel_max in the modes that publish Peers.
ACCEL_MULTIPLE = 10.0
# Commands: a command moderately beyond the limits is valid (the base clamps it, counted as
# commanded excess elsewhere); this far beyond, it was not meant for this robot.
CMD_MULTIPLE = 10.0
# A Peer's radius is the scenario's robot radius (one [robot] table for every robot).
RADIUS_MULTIPLE = 2.0
# Stamps near now: in simulation every stamp is the world clock and a message is at most a few
# ticks (lockstep) or MAX_ODOM_AGE_S plus a stalled loop (realtime) from its reader's odometry;
# on hardware the robots' clocks must share one time base (DESIGN.md), synchronised well below
# a second. A message from further away in time cannot be placed in the present.
STAMP_WINDOW_S = 30.0
# Headings: every source wraps θ to (−π, π]; one that does not (an integrated yaw) stays far
# below this (ω_max for an hour is 1e4 rad); near 1e15 rad sin and cos lose every digit.
THETA_LIMIT_RAD = 1e6
# Open-ended runs (realtime: a hardware adapter's clock and counters): t_s is ROS time since
# the adapter's first message; builtin_interfaces/Time counts seconds in an int32, and a tick
# counter beyond 2⁵³ is no longer exact in any float (the record, JSON).
OPEN_T_MAX_S = float(2**31)
OPEN_TICK_MAX = 2**53
# Scans: no planar LIDAR ranges a kilometre; a scenario states at most 100 m. The beam count
# bounds the cost of a step (a scenario states at most 4096; hardware LIDARs ≤ ~3200 a turn).
RANGE_MAX_LIMIT_M = 1000.0
BEAMS_MAX = 8192
# 1e-4 rad is 62 832 beams per turn, finer than any planar LIDAR (a 360-beam scan: 0.0175); a
# finer step folds every beam onto one bearing.
ANGLE_INCREMENT_MIN_RAD = 1e-4
ANGLE_MIN_LIMIT_RAD = 2.0 * math.pi


@dataclass(frozen=True)
class Bounds:
    """What a message may carry in one run (:meth:`from_scenario`)."""

    x_m: tuple[float, float]  # position box, world frame
    y_m: tuple[float, float]
    speed_mps: float  # |v| of odometry, |vx|, |vy| of a Peer
    omega_radps: float  # |ω| of odometry
    accel_mps2: float  # |ax|, |ay| of a Peer
    cmd_v_mps: float  # |v| of a command
    cmd_omega_radps: float  # |ω| of a command
    radius_m: float  # a Peer's radius
    n_robots: int  # robot ids are 0 … n_robots − 1
    t_s: tuple[float, float]  # every stamp's range
    tick_max: int  # every tick's upper bound

    @classmethod
    def from_scenario(cls, scenario: Scenario, *, run_clock: bool = True) -> Bounds:
        """The bounds of ``scenario``. ``run_clock``: stamps come from the world simulator
        (t_s from 0 to duration_s, ticks to duration · control_hz), as in every lockstep run and
        in the world itself; False where they may be a robot's clock and counters (an agent in
        realtime may be served by a hardware adapter)."""
        r = scenario.robot
        if scenario.arena is not None:
            (x0, y0), (x1, y1) = scenario.arena.min_m, scenario.arena.max_m
        else:
            pts = [(p.start.x_m, p.start.y_m) for p in scenario.robots]
            pts += [p.goal_m for p in scenario.robots]
            pts += [q for o in scenario.obstacles for q in o.path_m]
            x0, x1 = min(p[0] for p in pts), max(p[0] for p in pts)
            y0, y1 = min(p[1] for p in pts), max(p[1] for p in pts)
        m = POSITION_MARGIN_M
        dt_s = 1.0 / scenario.timing.control_hz
        accel = max(r.accel_max_mps2, 2.0 * r.v_max_mps / dt_s, r.v_max_mps * r.omega_max_radps)
        if run_clock:
            t_s = (-STAMP_WINDOW_S, scenario.duration_s + STAMP_WINDOW_S)
            tick_max = math.ceil(
                (scenario.duration_s + STAMP_WINDOW_S) * scenario.timing.control_hz
            )
        else:
            t_s, tick_max = (-STAMP_WINDOW_S, OPEN_T_MAX_S), OPEN_TICK_MAX
        return cls(
            x_m=(x0 - m, x1 + m),
            y_m=(y0 - m, y1 + m),
            speed_mps=SPEED_MULTIPLE * r.v_max_mps,
            omega_radps=SPEED_MULTIPLE * r.omega_max_radps,
            accel_mps2=ACCEL_MULTIPLE * accel,
            cmd_v_mps=CMD_MULTIPLE * r.v_max_mps,
            cmd_omega_radps=CMD_MULTIPLE * r.omega_max_radps,
            radius_m=RADIUS_MULTIPLE * r.radius_m,
            n_robots=len(scenario.robots),
            t_s=t_s,
            tick_max=tick_max,
        )

    @classmethod
    def for_commands(cls, *, v_max_mps: float, omega_max_radps: float) -> Bounds:
        """Bounds for a node that knows only the actuator limits (a hardware adapter without a
        scenario): commands are checked, positions and ids are not bounded."""
        inf = math.inf
        return cls(
            x_m=(-inf, inf),
            y_m=(-inf, inf),
            speed_mps=inf,
            omega_radps=inf,
            accel_mps2=inf,
            cmd_v_mps=CMD_MULTIPLE * v_max_mps,
            cmd_omega_radps=CMD_MULTIPLE * omega_max_radps,
            radius_m=inf,
            n_robots=2**63,
            t_s=(-STAMP_WINDOW_S, OPEN_T_MAX_S),
            tick_max=OPEN_TICK_MAX,
        )


def _stamp(b: Bounds, t_s: float, tick: int, now_t_s: float | None) -> str | None:
    lo, hi = b.t_s
    if not lo <= t_s <= hi:
        return f"t_s {t_s:.6g} outside the run's {lo:.6g}..{hi:.6g} s"
    if tick > b.tick_max:
        return f"tick {tick} beyond the run's {b.tick_max}"
    if now_t_s is not None and abs(t_s - now_t_s) > STAMP_WINDOW_S:
        return f"t_s {t_s:.6g} is {t_s - now_t_s:+.3g} s from now ({now_t_s:.6g} s)"
    return None


def _position(b: Bounds, x_m: float, y_m: float) -> str | None:
    if b.x_m[0] <= x_m <= b.x_m[1] and b.y_m[0] <= y_m <= b.y_m[1]:
        return None
    return f"position ({x_m:.6g}, {y_m:.6g}) outside {b.x_m}×{b.y_m} m"


def odom_reason(b: Bounds, odom: Odom) -> str | None:
    """None if ``odom`` is plausible, else why not (one line)."""
    why = _position(b, odom.x_m, odom.y_m)
    if why is not None:
        return why
    if abs(odom.theta_rad) > THETA_LIMIT_RAD:
        return f"theta_rad {odom.theta_rad:.6g} beyond ±{THETA_LIMIT_RAD:g}"
    if abs(odom.v_mps) > b.speed_mps:
        return f"v_mps {odom.v_mps:.6g} beyond ±{b.speed_mps:g}"
    if abs(odom.omega_radps) > b.omega_radps:
        return f"omega_radps {odom.omega_radps:.6g} beyond ±{b.omega_radps:g}"
    return _stamp(b, odom.t_s, odom.tick, None)


def peer_reason(b: Bounds, peer: Peer, *, key_id: int | None, now_t_s: float | None) -> str | None:
    """None if ``peer`` (received on robot ``key_id``'s key) is plausible at ``now_t_s`` (the
    reader's latest odometry stamp; None: not known yet), else why not."""
    if not peer.id < b.n_robots:
        return f"id {peer.id}: no such robot (0..{b.n_robots - 1})"
    if key_id is not None and peer.id != key_id:
        return f"id {peer.id} on robot {key_id}'s key"
    why = _position(b, peer.x_m, peer.y_m)
    if why is not None:
        return why
    if abs(peer.vx_mps) > b.speed_mps or abs(peer.vy_mps) > b.speed_mps:
        return f"velocity ({peer.vx_mps:.6g}, {peer.vy_mps:.6g}) beyond ±{b.speed_mps:g}"
    if abs(peer.ax_mps2) > b.accel_mps2 or abs(peer.ay_mps2) > b.accel_mps2:
        return f"acceleration ({peer.ax_mps2:.6g}, {peer.ay_mps2:.6g}) beyond ±{b.accel_mps2:g}"
    if peer.radius_m > b.radius_m:
        return f"radius_m {peer.radius_m:.6g} beyond {b.radius_m:g}"
    return _stamp(b, peer.t_s, peer.tick, now_t_s)


def scan_reason(b: Bounds, scan: Scan, *, now_t_s: float | None) -> str | None:
    """None if ``scan`` is plausible at ``now_t_s`` (the reader's latest odometry stamp)."""
    if scan.range_max_m > RANGE_MAX_LIMIT_M:
        return f"range_max_m {scan.range_max_m:.6g} beyond {RANGE_MAX_LIMIT_M:g}"
    if len(scan.ranges_m) > BEAMS_MAX:
        return f"{len(scan.ranges_m)} beams, more than {BEAMS_MAX}"
    if abs(scan.angle_min_rad) > ANGLE_MIN_LIMIT_RAD:
        return f"angle_min_rad {scan.angle_min_rad:.6g} beyond ±2π"
    if abs(scan.angle_increment_rad) < ANGLE_INCREMENT_MIN_RAD:
        return f"angle_increment_rad {scan.angle_increment_rad:.6g} finer than any LIDAR"
    r = scan.ranges_m
    if bool(((r > RANGE_MAX_LIMIT_M) & np.isfinite(r)).any()):
        return f"a finite range beyond {RANGE_MAX_LIMIT_M:g} m"
    return _stamp(b, scan.t_s, scan.tick, now_t_s)


def cmd_reason(
    b: Bounds, cmd: Cmd, *, now_t_s: float | None = None, now_tick: int | None = None
) -> str | None:
    """None if ``cmd`` is plausible; ``now_tick``: the reader's current tick (a command answers
    a tick already published, one ahead at most while the reader advances)."""
    if abs(cmd.v_mps) > b.cmd_v_mps or abs(cmd.omega_radps) > b.cmd_omega_radps:
        return (
            f"command ({cmd.v_mps:.6g}, {cmd.omega_radps:.6g}) beyond {CMD_MULTIPLE:g}× the limits"
        )
    if now_tick is not None and cmd.tick > now_tick + 1:
        return f"tick {cmd.tick} ahead of the current tick {now_tick}"
    return _stamp(b, cmd.t_s, cmd.tick, now_t_s)


def telemetry_reason(b: Bounds, tel: Telemetry, *, key_id: int) -> str | None:
    """None if ``tel`` (received on robot ``key_id``'s key) is plausible for the record."""
    if tel.id != key_id:
        return f"telemetry of robot {tel.id} on robot {key_id}'s key"
    if abs(tel.v_mps) > b.cmd_v_mps or abs(tel.omega_radps) > b.cmd_omega_radps:
        return (
            f"command ({tel.v_mps:.6g}, {tel.omega_radps:.6g}) beyond {CMD_MULTIPLE:g}× the limits"
        )
    return _stamp(b, tel.t_s, tel.tick, None)

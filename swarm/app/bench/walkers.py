"""``swarm bench walkers``: a walker crossing a mode-brake robot's path from eight directions
(issue 21), in-process lockstep runs in worker processes.

One robot drives the 4 m line (0, 0) → (4, 0) in mode ``brake``. A walker (a scripted disc of
``radius_m``) walks a straight line at ``speed_mps`` that, without a reaction, meets the robot
where the robot would be: through the line's midpoint at the time the robot would pass it
(measured on a run without the walker) shifted by an offset (early, on time, late: the walker
crosses in front of the robot, into it, or into its flank), then :data:`WALK_ON_M` beyond,
where it stands. The
direction names the bearing, from the robot's heading, that the walker comes from: head-on (0°),
the front diagonals (±45°), the sides (±90°), the rear diagonals (±135°). From behind (180°) a
walker slower than the robot could never reach it on the line: it starts
:data:`BEHIND_GAP_M` behind the robot's start and walks along the line past the goal, where it
reaches the robot waiting. A case records contacts (surface clearance < 0), the smallest surface
clearance, whether the robot reached its goal, and QP failures.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from swarm.app.bench.quality import pooled_rows, quality_row
from swarm.app.runner import run_inprocess
from swarm.record import read_record
from swarm.scenario import parse_scenario

# Bearing (deg from the robot's heading, counter-clockwise) the walker comes from.
DIRECTIONS: dict[str, float] = {
    "head-on": 0.0,
    "front-left": 45.0,
    "left": 90.0,
    "rear-left": 135.0,
    "behind": 180.0,
    "rear-right": -135.0,
    "right": -90.0,
    "front-right": -45.0,
}
SPEEDS_MPS = (0.1, 0.15, 0.2, 0.3)
RADII_M = (0.2, 0.3)
OFFSETS_S = (-2.0, 0.0, 2.0)  # the walker reaches the meeting point this much after the robot
TARGET_SPEED_MPS = 0.15  # done-when: no contact at this speed and below
LINE_START_M = (0.0, 0.0)
LINE_GOAL_M = (4.0, 0.0)
MEET_M = (2.0, 0.0)  # where an unreacting walker and robot would meet
WALK_ON_M = 3.0  # the walker walks this far past the meeting point, then stands
ROBOT_RADIUS_M = 0.15  # the scenario's default robot
BEHIND_GAP_M = 0.5  # from behind: surface gap at the start between walker and robot (m)
SLACK_S = 15.0  # sim time after the walker stopped


def robot_table(*, seconds: float, obstacles: list[dict[str, Any]]) -> dict[str, Any]:
    """The scenario table: the brake robot on its line, with ``obstacles``."""
    table: dict[str, Any] = {
        "name": "walkers",
        "mode": "brake",
        "duration_s": float(seconds),
        "seed": 0,
        "layout": {"kind": "explicit"},
        "robots": [
            {
                "start": {"x_m": LINE_START_M[0], "y_m": LINE_START_M[1], "theta_rad": 0.0},
                "goal": {"x_m": LINE_GOAL_M[0], "y_m": LINE_GOAL_M[1]},
            }
        ],
    }
    if obstacles:
        table["obstacles"] = obstacles
    return table


def meet_time_s() -> float:
    """When the robot, alone, passes the meeting point (a lockstep run of its line)."""
    scenario = parse_scenario(robot_table(seconds=40.0, obstacles=[]), source="walkers-free")
    with tempfile.TemporaryDirectory(prefix="swarm-walkers-") as tmp:
        run_inprocess(scenario, Path(tmp) / "free")
        rec = read_record(Path(tmp) / "free")
    past = np.nonzero(rec.pose[:, 0, 0] >= MEET_M[0])[0]
    if past.size == 0:
        raise RuntimeError("the robot never passed the meeting point on its own")
    return float(rec.t_s[past[0]])


def walker_path(
    direction: str, *, speed_mps: float, radius_m: float, meet_s: float, offset_s: float
) -> tuple[list[list[float]], float]:
    """(waypoints, seconds the walk takes) of one case (see the module docstring): the walker
    reaches the meeting point ``offset_s`` after the robot passes it (``meet_s``); from behind
    the offset moves its start back by as long a walk (a surface gap of 0.1 m at least)."""
    if direction not in DIRECTIONS:
        raise ValueError(f"unknown direction {direction!r} (available: {list(DIRECTIONS)})")
    if direction == "behind":
        gap_m = max(BEHIND_GAP_M + speed_mps * offset_s, 0.1)
        start_x = LINE_START_M[0] - (ROBOT_RADIUS_M + radius_m + gap_m)
        end_x = LINE_GOAL_M[0] + WALK_ON_M
        return [[start_x, 0.0], [end_x, 0.0]], (end_x - start_x) / speed_mps
    bearing = math.radians(DIRECTIONS[direction])
    ux, uy = -math.cos(bearing), -math.sin(bearing)  # it walks towards the robot's side
    lead = speed_mps * max(meet_s + offset_s, 0.0)
    start = [MEET_M[0] - ux * lead, MEET_M[1] - uy * lead]
    end = [MEET_M[0] + ux * WALK_ON_M, MEET_M[1] + uy * WALK_ON_M]
    return [start, end], (lead + WALK_ON_M) / speed_mps


def case_label(direction: str, speed_mps: float, radius_m: float, offset_s: float) -> str:
    return f"{direction}-v{speed_mps:g}-r{radius_m:g}-dt{offset_s:+g}"


def _case_row(job: tuple[str, float, float, float, float]) -> dict[str, Any]:
    """One case: a worker of :func:`bench_walkers`."""
    direction, speed_mps, radius_m, offset_s, meet_s = job
    waypoints, walk_s = walker_path(
        direction, speed_mps=speed_mps, radius_m=radius_m, meet_s=meet_s, offset_s=offset_s
    )
    walker = {"radius_m": radius_m, "waypoints_m": waypoints, "speed_mps": speed_mps}
    walker["loop"] = False
    label = case_label(direction, speed_mps, radius_m, offset_s)
    seconds = math.ceil(walk_s + SLACK_S)
    scenario = parse_scenario(robot_table(seconds=seconds, obstacles=[walker]), source=label)
    with tempfile.TemporaryDirectory(prefix="swarm-walkers-") as tmp:
        row = quality_row(label, scenario, Path(tmp) / "run")
    return {
        "case": label,
        "direction": direction,
        "speed_mps": speed_mps,
        "radius_m": radius_m,
        "offset_s": offset_s,
        "duration_s": seconds,
        "contacts": row["obstacle_contacts"],
        "min_clearance_m": row["min_obstacle_clearance_m"],
        "reached": row["reached"] == 1,
        "qp_failures": row["qp_failures"],
        "limit_violations": row["limit_violations"],
        "wall_s": row["wall_s"],
    }


def _line(row: dict[str, Any]) -> str:
    return (
        f"{row['case']:30s} contacts {row['contacts']} min clearance "
        f"{row['min_clearance_m']:+.3f} m reached {row['reached']} "
        f"qp failures {row['qp_failures']}"
    )


def bench_walkers(
    *,
    directions: Sequence[str] = tuple(DIRECTIONS),
    speeds_mps: Sequence[float] = SPEEDS_MPS,
    radii_m: Sequence[float] = RADII_M,
    offsets_s: Sequence[float] = OFFSETS_S,
    jobs: int = 2,
    on_progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Every (direction, speed, radius, offset) case in ``jobs`` worker processes (lockstep:
    the result does not depend on ``jobs``); per case its row, per direction the smallest
    clearance at the target speeds, and the contacts at and below :data:`TARGET_SPEED_MPS`."""
    unknown = [d for d in directions if d not in DIRECTIONS]
    if (
        unknown
        or jobs < 1
        or any(not v > 0.0 for v in speeds_mps)
        or any(not r > 0.0 for r in radii_m)
    ):
        raise ValueError(
            f"need directions from {list(DIRECTIONS)}, speeds > 0, radii > 0, jobs ≥ 1 "
            f"(got {list(directions)}, {list(speeds_mps)}, {list(radii_m)}, {jobs})"
        )
    meet_s = meet_time_s()
    work = [
        (d, v, r, o, meet_s)
        for v in speeds_mps
        for r in radii_m
        for o in offsets_s
        for d in directions
    ]
    rows = pooled_rows(_case_row, work, jobs=jobs, line=_line, on_progress=on_progress)
    slow = [r for r in rows if r["speed_mps"] <= TARGET_SPEED_MPS + 1e-9]
    per_direction = {
        d: {
            "min_clearance_m_at_target": min(
                (r["min_clearance_m"] for r in slow if r["direction"] == d), default=None
            ),
            "contacts_at_target": sum(r["contacts"] for r in slow if r["direction"] == d),
            "contacts_faster": sum(
                r["contacts"] for r in rows if r["direction"] == d and r not in slow
            ),
        }
        for d in directions
    }
    return {
        "benchmark": "walkers",
        "meet_time_s": meet_s,
        "speeds_mps": list(speeds_mps),
        "radii_m": list(radii_m),
        "offsets_s": list(offsets_s),
        "target_speed_mps": TARGET_SPEED_MPS,
        "rows": rows,
        "directions": per_direction,
        "cases_at_target": len(slow),
        "contacts_at_target": sum(r["contacts"] for r in slow),
    }

"""Run metrics: the ``summary.json`` contract of DESIGN.md ("Runs and results"), from a record.

Everything here is computed from ground truth (the world's record), never from what an agent
believed. Distances are between robot centres (robots are discs of radius ``r``); an obstacle is a
disc of its own radius; the arena walls are the four sides of an axis-aligned box.

Conventions (stated once, used everywhere below):

- State samples are the recorded ticks: ``pose[k]`` is the state at ``t_s[k]``. Contacts, goals
  and separations are evaluated at these samples; ``sim_time_s`` is the time of the last one.
- "Touched" and "collided" are strict: centre distance ``< 2 r`` (robot pair), ``< r + r_o``
  (robot-obstacle), distance to a wall ``< r``. "Within tolerance" of a goal is ``<= tolerance_m``.
- Every float in a summary is finite or ``None`` (JSON ``null``); a summary never holds NaN.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarm.geometry import pairwise_min_distance_m, tick_chunks
from swarm.record import QpStatus, Record

SUMMARY_FILE = "summary.json"

# A robot that is not at its goal and whose centre stays within this distance of its final
# position over the whole deadlock window (goal.deadlock_window_s) counts as deadlocked. The
# record is ground truth, so a stopped robot moves exactly 0; 2 cm tolerates creeping and
# jittering in place, while a robot making progress at even 10 % of a Burger's top speed
# (22 mm/s) leaves it in under a second.
DEADLOCK_DISPLACEMENT_TOL_M = 0.02

# Relative slack when checking commands against actuator limits, so that a command clipped
# exactly to the limit (and rounded on its way through float32/float64) is not a violation.
LIMIT_REL_TOL = 1e-9

_WALL_NAMES = ("x_min", "x_max", "y_min", "y_max")


def _field(table: Mapping[str, Any], *path: str) -> Any:
    """``table[path[0]][path[1]]...`` or a ValueError naming the missing field."""
    node: Any = table
    for i, key in enumerate(path):
        if not isinstance(node, Mapping) or key not in node:
            raise ValueError(f"record scenario lacks field {'.'.join(path[: i + 1])!r}")
        node = node[key]
    return node


def _finite_or_none(x: float | np.floating | None) -> float | None:
    if x is None:
        return None
    value = float(x)
    return value if math.isfinite(value) else None


def _finite_min(a: np.ndarray) -> float | None:
    """Minimum over the finite entries of ``a``; None when there are none."""
    finite = a[np.isfinite(a)]
    return float(finite.min()) if finite.size else None


def _finite_max_abs(a: np.ndarray) -> float | None:
    finite = a[np.isfinite(a)]
    return float(np.abs(finite).max()) if finite.size else None


def obstacle_clearance_m(
    p_world: np.ndarray,
    *,
    robot_radius_m: float,
    obstacle_centers_m: np.ndarray,
    obstacle_radii_m: np.ndarray,
    arena_min_m: np.ndarray | None = None,
    arena_max_m: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Surface-to-surface clearance from each robot to each obstacle and wall, chunked over time.

    ``p_world`` (T, N, 2) robot positions, ``obstacle_centers_m`` (T, M, 2), ``obstacle_radii_m``
    (M,). Walls exist when ``arena_min_m``/``arena_max_m`` (2,) are given: four per arena, in the
    order x_min, x_max, y_min, y_max. Returns ``(per_tick, per_pair)``: ``per_tick`` (T,) the
    smallest clearance at each tick over all robots and obstacles/walls, ``per_pair`` (N, M + W)
    the smallest clearance over all ticks for each robot and obstacle (then wall). A negative
    clearance is an overlap. Where there is nothing to clear, values are +inf.
    """
    n_ticks, n_robots = p_world.shape[0], p_world.shape[1]
    n_obstacles = obstacle_radii_m.shape[0]
    has_arena = arena_min_m is not None and arena_max_m is not None
    n_walls = 4 if has_arena else 0
    per_tick = np.full(n_ticks, np.inf)
    per_pair = np.full((n_robots, n_obstacles + n_walls), np.inf)
    if n_robots == 0 or per_pair.shape[1] == 0:
        return per_tick, per_pair
    for chunk in tick_chunks(n_ticks, n_robots * (n_obstacles + n_walls)):
        p = p_world[chunk]  # (C, N, 2)
        parts = []
        if n_obstacles:
            c = obstacle_centers_m[chunk]  # (C, M, 2)
            centre = np.hypot(
                p[:, :, None, 0] - c[:, None, :, 0], p[:, :, None, 1] - c[:, None, :, 1]
            )  # (C, N, M)
            parts.append(centre - robot_radius_m - obstacle_radii_m[None, None, :])
        if has_arena:
            lo = np.asarray(arena_min_m, dtype=float)
            hi = np.asarray(arena_max_m, dtype=float)
            to_wall = np.stack(
                [p[..., 0] - lo[0], hi[0] - p[..., 0], p[..., 1] - lo[1], hi[1] - p[..., 1]],
                axis=-1,
            )  # (C, N, 4), negative when outside the arena
            parts.append(to_wall - robot_radius_m)
        clearance = np.concatenate(parts, axis=-1)
        clearance[~np.isfinite(clearance)] = np.inf
        per_tick[chunk] = clearance.min(axis=(1, 2))
        np.minimum(per_pair, clearance.min(axis=0), out=per_pair)
    return per_tick, per_pair


def _percentiles_us(samples: np.ndarray, keys: tuple[str, ...]) -> dict[str, float | None]:
    finite = samples[np.isfinite(samples)]
    if finite.size == 0:
        return dict.fromkeys(keys)
    stats = {
        "p50": float(np.percentile(finite, 50.0)),
        "p99": float(np.percentile(finite, 99.0)),
        "max": float(finite.max()),
    }
    return {key: stats[key] for key in keys}


def _time_to_goal_s(
    t_s: np.ndarray, dist_to_goal_m: np.ndarray, tolerance_m: float
) -> list[float | None]:
    """Per robot, the earliest sample time from which the robot stays within tolerance."""
    out: list[float | None] = []
    for r in range(dist_to_goal_m.shape[1]):
        outside = ~(dist_to_goal_m[:, r] <= tolerance_m)  # NaN counts as outside
        if outside.size == 0 or outside[-1]:
            out.append(None)
            continue
        outside_idx = np.flatnonzero(outside)
        first_inside_for_good = int(outside_idx[-1]) + 1 if outside_idx.size else 0
        out.append(float(t_s[first_inside_for_good]))
    return out


def _deadlocked(
    t_s: np.ndarray, p_world: np.ndarray, reached: np.ndarray, window_s: float
) -> np.ndarray:
    """(N,) robots not at their goal that stayed put over the last ``window_s``.

    The window must be covered by the record (``t_end - t_0 >= window_s``): a run shorter than the
    window cannot show a deadlock.
    """
    n_robots = p_world.shape[1]
    if t_s.size == 0 or t_s[-1] - t_s[0] < window_s:
        return np.zeros(n_robots, dtype=bool)
    in_window = t_s >= t_s[-1] - window_s
    offset_m = p_world[in_window] - p_world[-1][None]  # (W, N, 2)
    excursion_m = np.hypot(offset_m[..., 0], offset_m[..., 1])
    excursion_m = np.where(np.isfinite(excursion_m), excursion_m, np.inf)
    return ~reached & (excursion_m.max(axis=0) < DEADLOCK_DISPLACEMENT_TOL_M)


@dataclass(frozen=True)
class _RunSpec:
    """The scenario fields a summary is judged against, read from the record header."""

    radius_m: float
    v_max_mps: float
    omega_max_radps: float
    tolerance_m: float
    window_s: float
    goal_m: np.ndarray  # (N, 2)
    obstacle_radii_m: np.ndarray  # (M,)
    arena_min_m: np.ndarray | None
    arena_max_m: np.ndarray | None


def _run_spec(record: Record) -> _RunSpec:
    """The record's scenario fields; a missing field, or tables that do not match the record's
    robots and obstacles, raise ValueError."""
    scenario = record.scenario
    n_robots = record.n_robots
    radius_m = float(_field(scenario, "robot", "radius_m"))
    v_max_mps = float(_field(scenario, "robot", "v_max_mps"))
    omega_max_radps = float(_field(scenario, "robot", "omega_max_radps"))
    tolerance_m = float(_field(scenario, "goal", "tolerance_m"))
    window_s = float(_field(scenario, "goal", "deadlock_window_s"))
    robots_table = _field(scenario, "robots")
    if len(robots_table) != n_robots:
        raise ValueError(f"record scenario has {len(robots_table)} robots, header says {n_robots}")
    goal_m = np.array(
        [[float(r["goal"]["x_m"]), float(r["goal"]["y_m"])] for r in robots_table], dtype=float
    ).reshape(n_robots, 2)
    obstacles_table = scenario.get("obstacles", [])
    if len(obstacles_table) != record.obstacles.shape[1]:
        raise ValueError(
            f"record scenario has {len(obstacles_table)} obstacles, "
            f"the record has {record.obstacles.shape[1]}"
        )
    obstacle_radii_m = np.array([float(o["radius_m"]) for o in obstacles_table], dtype=float)
    arena = scenario.get("arena")
    return _RunSpec(
        radius_m=radius_m,
        v_max_mps=v_max_mps,
        omega_max_radps=omega_max_radps,
        tolerance_m=tolerance_m,
        window_s=window_s,
        goal_m=goal_m,
        obstacle_radii_m=obstacle_radii_m,
        arena_min_m=np.asarray(arena["min_m"], dtype=float) if arena else None,
        arena_max_m=np.asarray(arena["max_m"], dtype=float) if arena else None,
    )


def _contacts(record: Record, spec: _RunSpec) -> dict[str, Any]:
    """Robot-robot separation, and robot-obstacle and robot-wall clearance."""
    p_world = record.pose[:, :, :2]
    _, pair_min_m = pairwise_min_distance_m(p_world)
    _, clearance_pair_m = obstacle_clearance_m(
        p_world,
        robot_radius_m=spec.radius_m,
        obstacle_centers_m=record.obstacles,
        obstacle_radii_m=spec.obstacle_radii_m,
        arena_min_m=spec.arena_min_m,
        arena_max_m=spec.arena_max_m,
    )
    return {
        "collisions": int(np.count_nonzero(pair_min_m < 2.0 * spec.radius_m)),
        "min_separation_m": _finite_or_none(pair_min_m.min()) if pair_min_m.size else None,
        "obstacle_contacts": int(np.count_nonzero(clearance_pair_m < 0.0)),
        "min_obstacle_clearance_m": (
            _finite_or_none(clearance_pair_m.min()) if clearance_pair_m.size else None
        ),
    }


def _goals(record: Record, spec: _RunSpec) -> dict[str, Any]:
    """Who reached their goal, when, and who is deadlocked."""
    p_world = record.pose[:, :, :2]
    to_goal_m = p_world - spec.goal_m[None]  # (T, N, 2)
    dist_to_goal_m = np.hypot(to_goal_m[..., 0], to_goal_m[..., 1])  # (T, N)
    # Judged at the last tick (no tick at all: nobody reached).
    reached_mask = (dist_to_goal_m[-1:] <= spec.tolerance_m).any(axis=0)
    time_to_goal_s = _time_to_goal_s(record.t_s, dist_to_goal_m, spec.tolerance_m)
    makespan_s = (
        max(t for t in time_to_goal_s if t is not None)
        if record.n_robots and all(t is not None for t in time_to_goal_s)
        else None
    )
    deadlocked = _deadlocked(record.t_s, p_world, reached_mask, spec.window_s)
    return {
        "reached": int(np.count_nonzero(reached_mask)),
        "time_to_goal_s": time_to_goal_s,
        "makespan_s": makespan_s,
        "deadlocks": int(np.count_nonzero(deadlocked)),
    }


def _limits(record: Record, spec: _RunSpec) -> dict[str, Any]:
    """Commands against actuator limits (NaN = no command: never a violation)."""
    v_cmd = record.cmd[:, :, 0]
    omega_cmd = record.cmd[:, :, 1]
    over = (np.abs(v_cmd) > spec.v_max_mps * (1.0 + LIMIT_REL_TOL)) | (
        np.abs(omega_cmd) > spec.omega_max_radps * (1.0 + LIMIT_REL_TOL)
    )
    return {
        "max_speed_mps": _finite_max_abs(v_cmd),
        "max_omega_radps": _finite_max_abs(omega_cmd),
        "limit_violations": int(np.count_nonzero(over)),
    }


def _timing_and_counters(record: Record) -> dict[str, Any]:
    """Step and solve times, and the counters and transport measurements of the ``end`` item."""
    counters: Mapping[str, Any] = (record.end or {}).get("counters") or {}
    extra: Mapping[str, Any] = (record.end or {}).get("extra") or {}
    n_commanded = int(np.isfinite(record.cmd[:, :, 0]).sum())
    qp_failures = int(np.count_nonzero(record.qp_status == QpStatus.INFEASIBLE))
    return {
        "control_step_us": _percentiles_us(record.control_us, ("p50", "p99", "max")),
        "qp_solve_us": _percentiles_us(record.qp_us, ("p50", "p99")),
        "qp_failures": qp_failures,
        "fallbacks": int(counters.get("fallbacks", qp_failures)),
        "watchdog_stops": int(counters.get("watchdog_stops", 0)),
        "hold_stops": int(counters.get("hold_stops", 0)),
        "stale_commands": int(counters.get("stale_commands", 0)),
        "late_ticks": int(counters.get("late_ticks", 0)),
        "decode_errors": int(counters.get("decode_errors", 0)),
        "dropped_messages": int(counters.get("dropped_messages", 0)),
        # Transport measurements (Zenoh runs): odom published → matching cmd_vel received at
        # the world, and in realtime the ticks whose command was not the one stamped for them.
        "e2e_latency_us": extra.get("e2e_latency_us"),
        "late_commands": extra.get("late_commands"),
        "late_command_share": (
            extra["late_commands"] / max(1, n_commanded) if "late_commands" in extra else None
        ),
    }


def summarize(record: Record, *, wall_time_s: float | None = None) -> dict[str, Any]:
    """The run summary of DESIGN.md, key for key, plus ``partial`` and ``min_barrier_h``.

    ``wall_time_s`` overrides the record's own (from its ``end`` item; None for a partial run).
    Scenario fields are read from the record header (the resolved scenario); a missing field
    raises ValueError naming it.
    """
    spec = _run_spec(record)
    scenario = record.scenario
    n_ticks = int(record.t_s.shape[0])
    if wall_time_s is None and record.end is not None:
        wall_time_s = record.end.get("wall_time_s")
    return {
        "scenario": scenario.get("name"),
        "mode": scenario.get("mode"),
        "transport": record.header.get("transport"),
        "robots": record.n_robots,
        "seed": scenario.get("seed"),
        "sim_time_s": float(record.t_s[-1]) if n_ticks else 0.0,
        "wall_time_s": _finite_or_none(wall_time_s),
        "ticks": n_ticks,
        **_contacts(record, spec),
        **_goals(record, spec),
        **_limits(record, spec),
        **_timing_and_counters(record),
        "partial": bool(record.partial),
        "min_barrier_h": _finite_min(record.min_h),
    }


def _jsonable(value: Any) -> Any:
    """Plain JSON types; non-finite floats become None."""
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [_jsonable(v) for v in value]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return _finite_or_none(value)
    return value


def write_summary(summary: Mapping[str, Any], path: Path) -> None:
    """Write ``summary`` as JSON (indent 2); NaN and infinities are written as null."""
    text = json.dumps(_jsonable(summary), indent=2, allow_nan=False)
    Path(path).write_text(text + "\n", encoding="utf-8")


def load_summary(path: Path) -> dict[str, Any]:
    """Read a summary written by :func:`write_summary` (a run folder or the file itself)."""
    path = Path(path)
    if path.is_dir():
        path = path / SUMMARY_FILE
    loaded = json.loads(path.read_text(encoding="utf-8"))
    if not isinstance(loaded, dict):
        raise ValueError(f"{path}: a summary is a JSON object, got {type(loaded).__name__}")
    return loaded

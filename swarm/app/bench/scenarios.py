"""The scenario tables the benchmarks run (beside the shipped scenarios): a circle of any size,
random layouts at a constant density, and two crossing streams."""

from __future__ import annotations

import math
import tomllib
from typing import Any

from swarm.scenario import scenario_path

SPACING_M = 0.785  # neighbour spacing on the start circle (the 5-robot circle's at N = 20)


def circle_table(*, n: int, seconds: float, mode: str = "state") -> dict[str, Any]:
    """The shipped circle scenario with ``n`` robots, lasting ``seconds`` of sim time (radius
    grown so neighbours start ≥ 0.78 m apart)."""
    table = tomllib.loads(scenario_path("circle").read_text())
    table["name"] = f"circle{n}"
    table["mode"] = mode
    table["duration_s"] = float(seconds)
    table["layout"]["n"] = n
    table["layout"]["radius_m"] = max(2.5, n * SPACING_M / (2.0 * math.pi))
    # A short benchmark run still needs a deadlock window that fits in it.
    table.setdefault("goal", {})["deadlock_window_s"] = min(10.0, float(seconds))
    return table


TILE_ROBOTS = 8  # robots per tile: a circle of 1 m radius at SPACING_M
TILE_PITCH_M = 8.0  # between tile centres: beyond two Peer cells (swarm.interest) of a Burger


def tiles_table(*, n: int, seconds: float, mode: str = "state") -> dict[str, Any]:
    """``n`` robots in tiles of :data:`TILE_ROBOTS`, each tile a circle swap of its own (start
    angles offset by 0.17 rad), the tiles on a square grid :data:`TILE_PITCH_M` apart: a swarm
    whose density does not grow with N, unlike one circle (where every robot meets every
    other in the middle). The last tile may hold fewer robots."""
    tiles = math.ceil(n / TILE_ROBOTS)
    cols = math.ceil(math.sqrt(tiles))
    radius_m = TILE_ROBOTS * SPACING_M / (2.0 * math.pi)
    robots = []
    for i in range(n):
        tile, k = divmod(i, TILE_ROBOTS)
        size = min(TILE_ROBOTS, n - tile * TILE_ROBOTS)
        cx, cy = TILE_PITCH_M * (tile % cols), TILE_PITCH_M * (tile // cols)
        a = 2.0 * math.pi * k / size + 0.17
        x, y = cx + radius_m * math.cos(a), cy + radius_m * math.sin(a)
        robots.append(
            {
                "start": {"x_m": x, "y_m": y, "theta_rad": math.remainder(a + math.pi, math.tau)},
                "goal": {"x_m": 2.0 * cx - x, "y_m": 2.0 * cy - y},
            }
        )
    return {
        "name": f"tiles{n}",
        "mode": mode,
        "duration_s": float(seconds),
        "seed": 0,
        "goal": {"deadlock_window_s": min(10.0, float(seconds))},
        "layout": {"kind": "explicit"},
        "robots": robots,
    }


LAYOUTS = {"circle": circle_table, "tiles": tiles_table}


def random_scenario_table(
    *, n: int, mode: str = "state", seed: int = 0, area_per_robot_m2: float = 2.25
) -> dict[str, Any]:
    """A scenario table with ``n`` robots drawn in a square sized for a constant density
    (``area_per_robot_m2``; the default puts ~17 others inside a 3.5 m LIDAR range)."""
    half = 0.5 * math.sqrt(n * area_per_robot_m2)
    return {
        "name": f"random{n}",
        "mode": mode,
        "duration_s": 60.0,
        "seed": seed,
        "layout": {
            "kind": "random",
            "n": n,
            "area_min_m": [-half, -half],
            "area_max_m": [half, half],
            "min_spacing_m": 0.8,
        },
    }


def crossing_table(*, per_stream: int = 3, spacing_m: float = 0.8) -> dict[str, Any]:
    """Two perpendicular streams of robots crossing through the origin (east- and northbound)."""
    offsets = [spacing_m * (i - (per_stream - 1) / 2) for i in range(per_stream)]
    robots = [
        {"start": {"x_m": -3.0, "y_m": o, "theta_rad": 0.0}, "goal": {"x_m": 3.0, "y_m": o}}
        for o in offsets
    ] + [
        {
            "start": {"x_m": o, "y_m": -3.0, "theta_rad": math.pi / 2},
            "goal": {"x_m": o, "y_m": 3.0},
        }
        for o in offsets
    ]
    return {
        "name": f"crossing{2 * per_stream}",
        "mode": "state",
        "duration_s": 90.0,
        "seed": 0,
        "layout": {"kind": "explicit"},
        "robots": robots,
    }


START_SPACING_M = 0.8  # neighbouring starts at R_min: 2 R sin(π/N) = 0.8 m
CROWDED_SLACK_S = 40.0  # sim time beyond the straight crossing at v_max before a case is cut off


def min_radius_m(n: int) -> float:
    """R_min(N) = 0.4 / sin(π/N): the radius at which neighbouring starts are 0.8 m apart."""
    return 0.5 * START_SPACING_M / math.sin(math.pi / n)


def crowded_table(*, n: int, radius_m: float, mode: str, v_max_mps: float = 0.22) -> dict[str, Any]:
    """The scenario table of one case: the shipped circle with ``n`` robots on ``radius_m``,
    lasting the straight crossing at v_max plus :data:`CROWDED_SLACK_S`."""
    seconds = math.ceil(2.0 * radius_m / v_max_mps + CROWDED_SLACK_S)
    table = circle_table(n=n, seconds=float(seconds), mode=mode)
    table["name"] = f"crowded{n}"
    table["layout"]["radius_m"] = radius_m
    return table


def case_label(n: int, radius_m: float) -> str:
    return f"circle{n}-r{radius_m:.2f}"

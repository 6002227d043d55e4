"""``swarm bench robustness``: where safety breaks under real-robot imperfections.

Sweeps the world's ``[realism]`` one setting at a time — command latency, localization noise,
wheel lag — and the Burger profile, over a circle, crossing and random suite, for each
controller mode; in-process lockstep runs (the trajectories a Zenoh lockstep run gives),
summarized as the run summary does. The *envelope* of a mode is, per setting, the largest swept
value up to which every run of the suite stayed collision- and contact-free.
"""

from __future__ import annotations

import multiprocessing
import tempfile
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from swarm.app.bench.quality import quality_row
from swarm.app.bench.scenarios import circle_table, crossing_table, random_scenario_table
from swarm.config.realism import TURTLEBOT3
from swarm.modes import MODE_NAMES
from swarm.scenario import parse_scenario

# The swept settings and their values (the first, 0, is the ideal run every sweep shares).
SWEEPS: dict[str, tuple[float, ...]] = {
    "cmd_latency_s": (0.0, 0.05, 0.1, 0.15),
    "pose_noise_std_m": (0.0, 0.01, 0.02, 0.03, 0.05),
    "wheel_time_constant_s": (0.0, 0.1, 0.2, 0.3),
}
QUICK_SWEEPS: dict[str, tuple[float, ...]] = {
    "cmd_latency_s": (0.0, 0.1),
    "pose_noise_std_m": (0.0, 0.03),
    "wheel_time_constant_s": (0.0,),
}
MODES = ("state", "vision", "brake", "robotarium", "orca")
IDEAL = "ideal"


def points(sweeps: dict[str, tuple[float, ...]]) -> list[tuple[str, dict[str, Any]]]:
    """(label, [realism] table) of every run point: the ideal run, each setting's non-zero
    values alone, and the Burger profile."""
    out: list[tuple[str, dict[str, Any]]] = [(IDEAL, {})]
    for name, values in sweeps.items():
        out += [(f"{name}={v:g}", {name: v}) for v in values if v != 0.0]
    return [*out, (TURTLEBOT3, {"profile": TURTLEBOT3})]


def suite(*, quick: bool) -> list[tuple[str, dict[str, Any]]]:
    """(label, scenario table): circles (the shipped 5-robot one and 10), the crossing and
    random layouts of the quality suite."""
    sizes, seeds = ((5,), (0,)) if quick else ((5, 10), (0, 1))
    out = [(f"circle{n}", circle_table(n=n, seconds=90.0)) for n in sizes]
    out.append(("crossing6", crossing_table()))
    out += [
        (f"random8-seed{s}", {**random_scenario_table(n=8, seed=s), "name": f"random8s{s}"})
        for s in seeds
    ]
    return out


def _run(job: tuple[str, dict[str, Any], str, str, dict[str, Any], str]) -> dict[str, Any]:
    label, table, mode, point, realism, tmp = job
    scenario = parse_scenario({**table, "mode": mode, "realism": realism}, source=label)
    row = quality_row(label, scenario, Path(tmp) / f"{label}-{mode}-{point}")
    return {**row, "point": point, "realism": realism}


def bench_robustness(
    *,
    modes: tuple[str, ...] = MODES,
    quick: bool = False,
    only: list[str] | None = None,
    jobs: int = 2,
    on_progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Every suite scenario × mode × point (in ``jobs`` worker processes; lockstep, so the
    result does not depend on ``jobs``), with each mode's envelope; ``only``: these suite
    labels."""
    unknown = [m for m in modes if m not in MODE_NAMES]
    if unknown:
        raise ValueError(f"unknown controller mode(s) {unknown} (available: {MODE_NAMES})")
    if jobs < 1:
        raise ValueError(f"need jobs ≥ 1, got {jobs}")
    sweeps = QUICK_SWEEPS if quick else SWEEPS
    scenarios = suite(quick=quick)
    if only is not None:
        missing = sorted(set(only) - {label for label, _ in scenarios})
        if missing:
            raise ValueError(f"no suite entry {missing} (the suite: {[x for x, _ in scenarios]})")
        scenarios = [entry for entry in scenarios if entry[0] in only]
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="swarm-robustness-") as tmp:
        work = [
            (label, table, mode, point, realism, tmp)
            for point, realism in points(sweeps)
            for label, table in scenarios
            for mode in modes
        ]
        with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            for k, row in enumerate(pool.map(_run, work), start=1):
                rows.append(row)
                if on_progress is not None:
                    on_progress(
                        f"[{k}/{len(work)}] {row['point']:28s} {row['scenario']:16s} "
                        f"{row['mode']:10s} collisions {row['collisions']} contacts "
                        f"{row['obstacle_contacts']} reached {row['reached']}/{row['robots']}"
                    )
    return {
        "benchmark": "robustness",
        "sweeps": {k: list(v) for k, v in sweeps.items()},
        "rows": rows,
        "envelope": envelope(rows, sweeps=sweeps, modes=modes),
    }


def safe(row: dict[str, Any]) -> bool:
    return bool(row["collisions"] == 0 and row["obstacle_contacts"] == 0)


def envelope(
    rows: list[dict[str, Any]], *, sweeps: dict[str, tuple[float, ...]], modes: tuple[str, ...]
) -> dict[str, dict[str, Any]]:
    """Per mode and setting: the largest swept value up to which every run was safe (None if
    even the ideal run was not), and whether the Burger profile's runs all were."""
    by_point: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        by_point.setdefault((r["mode"], r["point"]), []).append(r)

    def all_safe(mode: str, point: str) -> bool:
        return all(safe(r) for r in by_point.get((mode, point), []))

    out: dict[str, dict[str, Any]] = {}
    for mode in modes:
        entry: dict[str, Any] = {}
        for name, values in sweeps.items():
            reached = None
            for v in values:
                point = IDEAL if v == 0.0 else f"{name}={v:g}"
                if not all_safe(mode, point):
                    break
                reached = v
            entry[name] = reached
        entry[TURTLEBOT3] = all_safe(mode, TURTLEBOT3)
        entry["turtlebot3_all_reached"] = all(
            r["reached"] == r["robots"] for r in by_point.get((mode, TURTLEBOT3), [])
        )
        out[mode] = entry
    return out

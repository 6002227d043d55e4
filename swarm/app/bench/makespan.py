"""``swarm bench makespan``: mode state against the robotarium baseline on many random layouts,
in worker processes."""

from __future__ import annotations

import multiprocessing
import tempfile
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from swarm.app.bench.quality import all_home, checked_control, quality_row, with_control
from swarm.app.bench.scenarios import random_scenario_table
from swarm.scenario import parse_scenario


def _random_layout_row(job: tuple[int, int, str, dict[str, Any]]) -> dict[str, Any]:
    """One random layout (``n`` robots, ``seed``) in one mode, with a ``[control]`` table (mode
    state only): a worker of bench_makespan."""
    n, seed, mode, control = job
    label = f"random{n}-seed{seed}"
    table = {**random_scenario_table(n=n, seed=seed, mode=mode), "name": f"random{n}s{seed}"}
    scenario = with_control(parse_scenario(table, source=label), control)
    with tempfile.TemporaryDirectory(prefix="swarm-makespan-") as tmp:
        return quality_row(label, scenario, Path(tmp))


def bench_makespan(
    *,
    seeds: int = 32,
    robots: int = 8,
    jobs: int = 2,
    control: dict[str, Any] | None = None,
    on_progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Mode state against the robotarium baseline on ``seeds`` random layouts (seeds 0, 1, …;
    the quality suite's random8 entries are the first four): per layout, the two makespans
    and their ratio; over all, how often state is no slower and the distribution of the
    ratio. A layout counts only where both brought every robot home without a collision;
    a state run that did not is listed as a failure. Runs in ``jobs`` worker processes (the
    runs are lockstep: the result does not depend on ``jobs``). ``control`` overrides fields of
    mode state's ``[control]`` table (the baseline keeps its own defaults): a gain study."""
    if seeds < 1 or robots < 2 or jobs < 1:
        raise ValueError(f"need seeds ≥ 1, robots ≥ 2, jobs ≥ 1 (got {seeds}, {robots}, {jobs})")
    control = checked_control(control)
    work = [
        (robots, seed, mode, control) for seed in range(seeds) for mode in ("state", "robotarium")
    ]
    runs: dict[tuple[str, str], dict[str, Any]] = {}
    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        for row in pool.map(_random_layout_row, work):
            runs[(row["scenario"], row["mode"])] = row
            if on_progress is not None:
                on_progress(f"{row['scenario']:16s} {row['mode']:10s} {row['makespan_s']}")

    def finished(r: dict[str, Any]) -> bool:
        return r["collisions"] == 0 and all_home(r)

    rows, ratios, failures = [], [], []
    for seed in range(seeds):
        label = f"random{robots}-seed{seed}"
        ours, base = runs[(label, "state")], runs[(label, "robotarium")]
        ratio = None
        if not finished(ours):
            failures.append(label)
        elif finished(base):
            ratio = ours["makespan_s"] / base["makespan_s"]
            ratios.append(ratio)
        rows.append(
            {
                "scenario": label,
                "state_makespan_s": ours["makespan_s"],
                "robotarium_makespan_s": base["makespan_s"],
                "ratio": None if ratio is None else round(ratio, 4),
                "state_min_separation_m": ours["min_separation_m"],
                "state_deadlocks": ours["deadlocks"],
                "state_collisions": ours["collisions"],
            }
        )
    r = np.asarray(ratios)
    return {
        "benchmark": "makespan",
        "robots": robots,
        "seeds": seeds,
        "control": control,
        "rows": rows,
        "state_failures": failures,
        "compared": len(ratios),
        "state_no_slower": int((r <= 1.0).sum()),
        "ratio": None
        if not len(r)
        else {
            "median": float(np.median(r)),
            "mean": float(r.mean()),
            "p90": float(np.percentile(r, 90)),
            "max": float(r.max()),
            "min": float(r.min()),
        },
    }

"""``swarm bench quality``: the scenario suite × the controllers, in-process lockstep runs
summarized as the run summary does (collisions, separation, deadlocks, makespan)."""

from __future__ import annotations

import dataclasses
import multiprocessing
import tempfile
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from swarm.app.bench.scenarios import (
    case_label,
    circle_table,
    crossing_table,
    crowded_table,
    random_scenario_table,
)
from swarm.app.runner import run_inprocess
from swarm.metrics import summarize
from swarm.modes import MODE_NAMES
from swarm.record import read_record
from swarm.scenario import build_control, load_scenario, parse_scenario


def quality_suite(*, quick: bool = False) -> list[tuple[str, dict[str, Any] | str, bool]]:
    """(label, scenario table or shipped name, peers needed) of the quality benchmark: exact
    circles of 2–20 robots (offset 0), random start/goal sets from seeds, a crossing, the
    head-on swap, the vision scenarios (mode vision only: the baselines read peers) and crowded
    exact circles (also in mode vision)."""
    sizes = (2, 5) if quick else (2, 3, 4, 6, 8, 12, 16, 20)
    seeds = (0,) if quick else (0, 1, 2, 3)
    suite: list[tuple[str, dict[str, Any] | str, bool]] = [
        (f"circle{n}", circle_table(n=n, seconds=90.0), True) for n in sizes
    ]
    suite += [
        (f"random8-seed{s}", {**random_scenario_table(n=8, seed=s), "name": f"random8s{s}"}, True)
        for s in seeds
    ]
    suite += [("crossing6", crossing_table(), True), ("headon", "headon", True)]
    suite += [("vision", "vision", False)] + ([] if quick else [("vision8", "vision8", False)])
    crowded = ((5, 0.7),) if quick else CROWDED
    suite += [
        (case_label(n, r), crowded_table(n=n, radius_m=r, mode="state"), True) for n, r in crowded
    ]
    return suite


# Crowded starts (swarm.app.bench.crowded): the two of issue 22 (5 robots on 0.7 m, 6 on 0.9 m:
# still rings before the escape) and two more at R_min(N), neighbouring starts 0.8 m apart.
CROWDED = ((5, 0.7), (6, 0.9), (8, 1.0453), (12, 1.5455))


def suite_modes(label: str, peers: bool, modes: tuple[str, ...]) -> tuple[str, ...]:
    """The modes a suite entry runs in: the vision scenarios in vision only (the baselines
    read peers), the crowded circles in vision as well as ``modes``."""
    if not peers:
        return ("vision",)
    if label.startswith("circle") and "-r" in label and "vision" not in modes:
        return (*modes, "vision")
    return modes


def bench_quality(
    *,
    modes: tuple[str, ...] = ("state", "robotarium", "orca"),
    quick: bool = False,
    only: list[str] | None = None,
    control: dict[str, Any] | None = None,
    on_progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Every scenario (or those labelled in ``only``) of :func:`quality_suite` with every
    controller (in-process, lockstep: the same trajectories as over Zenoh), summarized as the
    run summary does. ``control`` overrides mode state's ``[control]`` fields."""
    unknown = [m for m in modes if m not in MODE_NAMES]
    if unknown:
        raise ValueError(f"unknown controller mode(s) {unknown} (available: {MODE_NAMES})")
    control = checked_control(control)
    suite = quality_suite(quick=quick)
    if only is not None:
        labels = {label for label, _, _ in suite}
        missing = sorted(set(only) - labels)
        if missing:
            raise ValueError(f"no suite entry {missing} (the suite: {sorted(labels)})")
        suite = [entry for entry in suite if entry[0] in only]
    rows = []
    with tempfile.TemporaryDirectory(prefix="swarm-quality-") as tmp:
        for label, source, peers in suite:
            for mode in suite_modes(label, peers, modes):
                if isinstance(source, str):
                    scenario = load_scenario(source, mode=mode)
                else:
                    scenario = parse_scenario({**source, "mode": mode}, source=label)
                scenario = with_control(scenario, control)
                row = quality_row(label, scenario, Path(tmp) / f"{label}-{mode}")
                rows.append(row)
                if on_progress is not None:
                    on_progress(
                        f"{label:16s} {mode:10s} collisions {row['collisions']} "
                        f"reached {row['reached']}/{row['robots']} makespan {row['makespan_s']}"
                    )
    return {"benchmark": "quality", "rows": rows, **quality_verdict(rows)}


def checked_control(control: Any) -> dict[str, Any]:
    """A ``--control`` override (fields of mode state's ``[control]`` table), validated before
    anything runs by the scenario file's own rules: not an object, an unknown field or a bad
    value raises ScenarioError (a ValueError) naming it."""
    if control is None:
        return {}
    build_control(control)
    return control


def with_control(scenario: Any, control: dict[str, Any]) -> Any:
    """``scenario`` with ``control`` overriding its ``[control]`` fields in mode state only (the
    baselines keep their defaults: a gain study of ours, not of theirs)."""
    if not control or scenario.mode != "state":
        return scenario
    return dataclasses.replace(scenario, control=dataclasses.replace(scenario.control, **control))


def quality_row(label: str, scenario: Any, out: Any) -> dict[str, Any]:
    """One in-process lockstep run of ``scenario`` into directory ``out``, summarized."""
    t0 = time.perf_counter()
    run_inprocess(scenario, out)
    s = summarize(read_record(out))
    return {
        "scenario": label,
        "mode": scenario.mode,
        "robots": s["robots"],
        "collisions": s["collisions"],
        "min_separation_m": s["min_separation_m"],
        "obstacle_contacts": s["obstacle_contacts"],
        "min_obstacle_clearance_m": s["min_obstacle_clearance_m"],
        "reached": s["reached"],
        "deadlocks": s["deadlocks"],
        "makespan_s": s["makespan_s"],
        "limit_violations": s["limit_violations"],
        "qp_failures": s["qp_failures"],
        "wall_s": round(time.perf_counter() - t0, 1),
    }


def all_home(row: dict[str, Any]) -> bool:
    """Every robot of a quality row reached its goal (so the row has a makespan)."""
    return bool(row["reached"] == row["robots"] and row["makespan_s"] is not None)


def quality_verdict(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """What the quality targets read (swarm.app.bench.targets): mode state collision- and
    deadlock-free everywhere, and the scenarios where its makespan is worse than the robotarium
    baseline's among those where that baseline brought every robot home."""
    ours = [r for r in rows if r["mode"] == "state"]
    base = {r["scenario"]: r for r in rows if r["mode"] == "robotarium"}
    slower = []
    compared = 0
    for r in ours:
        b = base.get(r["scenario"])
        if b is None or not all_home(b):
            continue  # no finished baseline run to compare with
        compared += 1
        if r["makespan_s"] is None or r["makespan_s"] > b["makespan_s"]:
            slower.append(r["scenario"])
    safe = all(r["collisions"] == 0 and r["deadlocks"] == 0 for r in ours)
    return {
        "state_collision_free_and_deadlock_free": safe,
        "scenarios_compared_with_robotarium": compared,
        "state_slower_than_robotarium_on": slower,
    }


def pooled_rows(
    worker: Callable[[Any], dict[str, Any]],
    work: Iterable[Any],
    *,
    jobs: int,
    line: Callable[[dict[str, Any]], str],
    on_progress: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """``worker`` on every item of ``work`` in ``jobs`` spawned processes, the rows in the
    order of ``work`` (lockstep runs: the result does not depend on ``jobs``); each row is
    reported as ``line(row)`` as it arrives."""
    rows: list[dict[str, Any]] = []
    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        for row in pool.map(worker, work):
            rows.append(row)
            if on_progress is not None:
                on_progress(line(row))
    return rows

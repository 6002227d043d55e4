"""``swarm bench robustness``: where safety breaks under real-robot imperfections.

Sweeps the world's ``[realism]`` one setting at a time — command latency, localization noise,
wheel lag — and the Burger profile, over a circle, crossing and random suite, for each
controller mode; in-process lockstep runs (the trajectories a Zenoh lockstep run gives),
summarized as the run summary does. The *envelope* of a mode is, per setting, the largest swept
value up to which every run of the suite stayed collision- and contact-free.

The *Burger check* (``part="burger"``) runs the shipped scenarios in their own modes and the
quality suite's random layouts in mode state, ideal and with the Burger profile, and says where
the profile keeps 0 collisions, 0 contacts, every robot home and the makespan within
:data:`MAKESPAN_SLACK` of the ideal run.

Runs are independent and lockstep, so a row depends only on its job: with ``cache`` each row
is kept in its own file (written atomically), a killed or partial run resumes where it stopped,
and several invocations may share one cache (at worst a job runs twice).
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import tempfile
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from agent.build import build_controller
from swarm.app.bench.quality import quality_row
from swarm.app.bench.scenarios import circle_table, crossing_table, random_scenario_table
from swarm.config.realism import TURTLEBOT3
from swarm.modes import MODE_NAMES
from swarm.scenario import load_scenario, parse_scenario

# The swept settings and their values (the first, 0, is the ideal run every sweep shares).
SWEEPS: dict[str, tuple[float, ...]] = {
    "cmd_latency_s": (0.0, 0.05, 0.1, 0.15),
    "pose_noise_std_m": (0.0, 0.01, 0.02, 0.03, 0.05),
    "wheel_time_constant_s": (0.0, 0.1, 0.2, 0.3),
}
# The ranges: latency 0–150 ms, localization σ 0–5 cm, wheel lag 0–0.3 s.
QUICK_SWEEPS: dict[str, tuple[float, ...]] = {
    "cmd_latency_s": (0.0, 0.1),
    "pose_noise_std_m": (0.0, 0.03),
    "wheel_time_constant_s": (0.0,),
}
MODES = ("state", "vision", "brake", "robotarium", "orca")
IDEAL = "ideal"
PARTS = ("sweep", "burger")
# The Burger check: the shipped scenarios (each in its own mode) and the quality suite's
# random layouts (mode state); the makespan with the profile may exceed the ideal one by this.
SHIPPED = ("circle", "circle10", "vision", "vision8", "headon", "brake", "brake_approach")
RANDOM_SEEDS = (0, 1, 2, 3)
MAKESPAN_SLACK = 0.10
SUITE_GROUPS = ("circle", "crossing", "random")


def suite_group(label: str) -> str:
    """The part of the suite a label belongs to: circle5 → circle, random8-seed1 → random."""
    for group in SUITE_GROUPS:
        if label.startswith(group):
            return group
    raise ValueError(f"suite label {label!r} is in none of {SUITE_GROUPS}")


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


# (suite label, scenario table or shipped name, mode, point label, [realism] table)
Job = tuple[str, dict[str, Any] | str, str, str, dict[str, Any]]


def _scenario(job: Job) -> Any:
    label, source, mode, _point, realism = job
    if isinstance(source, str):  # a shipped scenario: the Burger check sets only the profile
        return load_scenario(source, mode=mode, realism=realism.get("profile"))
    return parse_scenario({**source, "mode": mode, "realism": realism}, source=label)


def _run(job: Job, tmp: str) -> dict[str, Any]:
    label, _source, mode, point, realism = job
    scenario = _scenario(job)
    row = quality_row(label, scenario, Path(tmp) / f"{label}-{mode}-{point}")
    robust_m = build_controller(scenario, 0).robot.robust_margin_m
    return {**row, "point": point, "realism": realism, "robust_margin_m": robust_m}


def _key(job: Job) -> str:
    """The cache file name of a job: its labels, and a digest of everything that defines it."""
    label, source, mode, point, realism = job
    blob = json.dumps([label, source, mode, point, realism], sort_keys=True, default=str)
    digest = hashlib.sha256(blob.encode()).hexdigest()[:12]
    return f"{label}-{mode}-{point}-{digest}.json".replace("/", "_")


def _cached_run(args: tuple[Job, str, str | None]) -> tuple[dict[str, Any], bool]:
    """The row of a job, from the cache if it holds it (True), else run (and cached)."""
    job, tmp, cache = args
    path = None if cache is None else Path(cache) / _key(job)
    if path is not None and path.exists():
        return json.loads(path.read_text()), True
    row = _run(job, tmp)
    if path is not None:
        part = path.with_suffix(f".{os.getpid()}.part")
        part.write_text(json.dumps(row, indent=1) + "\n")
        part.replace(path)  # atomic: a reader sees the whole row or none
    return row, False


def sweep_jobs(
    modes: tuple[str, ...], *, quick: bool, only: list[str] | None, point_labels: list[str] | None
) -> list[Job]:
    sweeps = QUICK_SWEEPS if quick else SWEEPS
    scenarios = suite(quick=quick)
    if only is not None:
        scenarios = [entry for entry in scenarios if entry[0] in only]
    pts = _chosen(points(sweeps), point_labels)
    return [
        (label, table, mode, point, realism)
        for point, realism in pts
        for label, table in scenarios
        for mode in modes
    ]


def burger_suite(*, quick: bool) -> list[tuple[str, dict[str, Any] | str, str]]:
    """(label, shipped name or table, mode) of the Burger check."""
    shipped = ("circle", "headon", "brake_approach") if quick else SHIPPED
    out: list[tuple[str, dict[str, Any] | str, str]] = [
        (name, name, load_scenario(name).mode) for name in shipped
    ]
    for s in RANDOM_SEEDS[:1] if quick else RANDOM_SEEDS:
        table = {**random_scenario_table(n=8, seed=s), "name": f"random8s{s}"}
        out.append((f"random8-seed{s}", table, "state"))
    return out


def burger_jobs(*, quick: bool, only: list[str] | None) -> list[Job]:
    entries = burger_suite(quick=quick)
    if only is not None:
        entries = [e for e in entries if e[0] in only]
    return [
        (label, source, mode, point, realism)
        for point, realism in ((IDEAL, {}), (TURTLEBOT3, {"profile": TURTLEBOT3}))
        for label, source, mode in entries
    ]


def _chosen(
    pts: list[tuple[str, dict[str, Any]]], labels: list[str] | None
) -> list[tuple[str, dict[str, Any]]]:
    if labels is None:
        return pts
    missing = sorted(set(labels) - {p for p, _ in pts})
    if missing:
        raise ValueError(f"no sweep point {missing} (the points: {[p for p, _ in pts]})")
    return [p for p in pts if p[0] in labels]


def bench_robustness(
    *,
    modes: tuple[str, ...] = MODES,
    quick: bool = False,
    only: list[str] | None = None,
    jobs: int = 2,
    parts: tuple[str, ...] = PARTS,
    point_labels: list[str] | None = None,
    cache: Path | None = None,
    cached_only: bool = False,
    on_progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Every suite scenario × mode × point (in ``jobs`` worker processes; lockstep, so the
    result does not depend on ``jobs``), with each mode's envelope, and the Burger check;
    ``only``: these suite labels; ``point_labels``: these sweep points; ``cache``: a directory
    that keeps every row (a rerun takes them from there); ``cached_only``: run nothing, report
    the cache's rows and list the jobs it lacks under ``missing``."""
    unknown = [m for m in modes if m not in MODE_NAMES]
    if unknown:
        raise ValueError(f"unknown controller mode(s) {unknown} (available: {MODE_NAMES})")
    bad = [p for p in parts if p not in PARTS]
    if bad or not parts:
        raise ValueError(f"unknown part(s) {bad} (the parts: {PARTS})")
    if jobs < 1:
        raise ValueError(f"need jobs ≥ 1, got {jobs}")
    sweeps = QUICK_SWEEPS if quick else SWEEPS
    if only is not None:
        known = [x for x, _ in suite(quick=quick)] if "sweep" in parts else []
        known += [x for x, _, _ in burger_suite(quick=quick)] if "burger" in parts else []
        unknown_labels = sorted(set(only) - set(known))
        if unknown_labels:
            raise ValueError(f"no suite entry {unknown_labels} (the suites: {known})")
    work: list[tuple[str, Job]] = []
    if "sweep" in parts:
        chosen = sweep_jobs(modes, quick=quick, only=only, point_labels=point_labels)
        work += [("sweep", j) for j in chosen]
    if "burger" in parts:
        work += [("burger", j) for j in burger_jobs(quick=quick, only=only)]
    if cached_only and cache is None:
        raise ValueError("cached_only needs a cache directory")
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
    missing: list[tuple[str, Job]] = []
    if cached_only:
        assert cache is not None
        missing = [(part, job) for part, job in work if not (cache / _key(job)).exists()]
        work = [(part, job) for part, job in work if (cache / _key(job)).exists()]
    out: dict[str, list[dict[str, Any]]] = {"sweep": [], "burger": []}
    with tempfile.TemporaryDirectory(prefix="swarm-robustness-") as tmp:
        args = [(job, tmp, None if cache is None else str(cache)) for _, job in work]
        with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            results = pool.map(_cached_run, args)
            for k, ((part, _job), (row, cached)) in enumerate(zip(work, results, strict=True), 1):
                out[part].append(row)
                if on_progress is not None:
                    on_progress(
                        f"[{k}/{len(work)}] {part:6s} {row['point']:28s} {row['scenario']:16s} "
                        f"{row['mode']:10s} collisions {row['collisions']} contacts "
                        f"{row['obstacle_contacts']} reached {row['reached']}/{row['robots']} "
                        f"makespan {row['makespan_s']}{' (cached)' if cached else ''}"
                    )
    result: dict[str, Any] = {"benchmark": "robustness", "quick": quick}
    if cached_only:
        result["missing"] = [f"{part}: {job[0]} {job[2]} {job[3]}" for part, job in missing]
    if "sweep" in parts:
        rows = out["sweep"]
        result.update(
            sweeps={k: list(v) for k, v in sweeps.items()},
            rows=rows,
            envelope=envelope(rows, sweeps=sweeps, modes=modes),
            envelope_by_suite={
                group: envelope(of, sweeps=sweeps, modes=modes)
                for group in SUITE_GROUPS
                if (of := [r for r in rows if suite_group(r["scenario"]) == group])
            },
        )
    if "burger" in parts:
        result["burger"] = burger_verdict(
            out["burger"], complete=not any(part == "burger" for part, _ in missing)
        )
    return result


def burger_verdict(rows: list[dict[str, Any]], *, complete: bool = True) -> dict[str, Any]:
    """Per scenario of the Burger check: the ideal and the profile's run, and what holds; the
    overall verdicts are None unless every run of the check is there (``complete``)."""
    ideal = {r["scenario"]: r for r in rows if r["point"] == IDEAL}
    checks = []
    for r in rows:
        if r["point"] != TURTLEBOT3:
            continue
        i = ideal.get(r["scenario"])
        ratio = None
        if i is not None and i["makespan_s"] and r["makespan_s"] is not None:
            ratio = round(r["makespan_s"] / i["makespan_s"], 4)
        checks.append(
            {
                "scenario": r["scenario"],
                "mode": r["mode"],
                "collisions": r["collisions"],
                "obstacle_contacts": r["obstacle_contacts"],
                "reached": r["reached"],
                "robots": r["robots"],
                "ideal_makespan_s": None if i is None else i["makespan_s"],
                "makespan_s": r["makespan_s"],
                "makespan_ratio": ratio,
                "robust_margin_m": r.get("robust_margin_m"),
                "safe": safe(r),
                # Every robot the ideal run brought home (brake stops short of its goal by
                # design), and within the slack of the ideal makespan where there is one.
                "all_reached": i is not None and r["reached"] >= i["reached"],
                "within_slack": (ratio is not None and ratio <= 1.0 + MAKESPAN_SLACK)
                or (i is not None and i["makespan_s"] is None),
            }
        )
        checks[-1]["holds"] = all(checks[-1][k] for k in ("safe", "all_reached", "within_slack"))
    holds = [c for c in checks if c["holds"]]
    return {
        "rows": rows,
        "checks": checks,
        "makespan_slack": MAKESPAN_SLACK,
        "complete": complete,
        "all_safe": all(c["safe"] for c in checks) if complete else None,
        "all_hold": len(holds) == len(checks) if complete else None,
        "fails": [c["scenario"] for c in checks if c not in holds],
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

    def all_safe(mode: str, point: str) -> bool | None:
        """Every run of the point safe; None where the point lacks a scenario the mode's ideal
        point has (not measured, or only in part)."""
        got = by_point.get((mode, point), [])
        wanted = {r["scenario"] for r in by_point.get((mode, IDEAL), [])}
        if not got or not wanted <= {r["scenario"] for r in got}:
            return None
        return all(safe(r) for r in got)

    out: dict[str, dict[str, Any]] = {}
    for mode in modes:
        entry: dict[str, Any] = {}
        for name, values in sweeps.items():
            reached = None
            for v in values:
                point = IDEAL if v == 0.0 else f"{name}={v:g}"
                if not all_safe(mode, point):  # a collision, or not run: the envelope ends
                    break
                reached = v
            entry[name] = reached
        entry[TURTLEBOT3] = all_safe(mode, TURTLEBOT3)
        burger = by_point.get((mode, TURTLEBOT3), [])
        entry["turtlebot3_all_reached"] = (
            all(r["reached"] == r["robots"] for r in burger) if burger else None
        )
        out[mode] = entry
    return out

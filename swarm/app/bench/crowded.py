"""``swarm bench crowded``: exactly symmetric circle swaps from the most crowded start up, in
worker processes.

N robots on a circle of radius R, each going to the point across, with start angles exactly
2πi/N (no offset): every robot's problem is the mirror image of its neighbours', the case no
published decentralized method resolves (docs/theory/deadlock.md). For each N the radii run
from R_min(N) = 0.4 / sin(π/N) (neighbouring starts 0.8 m apart) to ``max_radius_m`` in steps of
``step_m``. A case passes with 0 collisions, 0 deadlocks, every robot home and no limit
violation.
"""

from __future__ import annotations

import json
import math
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from swarm.app.bench.quality import (
    all_home,
    checked_control,
    pooled_rows,
    quality_row,
    with_control,
)
from swarm.app.bench.scenarios import case_label, crowded_table, min_radius_m
from swarm.inputs import InputFileError, read_text
from swarm.scenario import parse_scenario


def radii_m(n: int, *, max_radius_m: float = 5.0, step_m: float = 0.25) -> list[float]:
    """R_min(N), R_min + step, … up to ``max_radius_m`` (rounded to 0.1 mm)."""
    r0 = min_radius_m(n)
    count = math.floor((max_radius_m - r0) / step_m + 1e-9) + 1
    return [round(r0 + k * step_m, 4) for k in range(max(count, 0))]


def crowded_cases(
    sizes: Sequence[int], *, max_radius_m: float = 5.0, step_m: float = 0.25
) -> list[tuple[int, float]]:
    """Every (N, R) of the sweep, N in ``sizes``: the most crowded radius of every N first,
    then each N's next one, so that a sweep cut short has covered the hard cases of every N."""
    per_n = [radii_m(n, max_radius_m=max_radius_m, step_m=step_m) for n in sizes]
    depth = max((len(rs) for rs in per_n), default=0)
    return [
        (n, rs[k]) for k in range(depth) for n, rs in zip(sizes, per_n, strict=True) if k < len(rs)
    ]


def _case_row(job: tuple[int, float, str, dict[str, Any]]) -> dict[str, Any]:
    """One case in one mode: a worker of :func:`bench_crowded`."""
    n, radius_m, mode, control = job
    label = case_label(n, radius_m)
    scenario = with_control(
        parse_scenario(crowded_table(n=n, radius_m=radius_m, mode=mode), source=label), control
    )
    with tempfile.TemporaryDirectory(prefix="swarm-crowded-") as tmp:
        row = quality_row(label, scenario, Path(tmp))
    row["radius_m"] = radius_m
    row["passed"] = case_passed(row)
    return row


def case_passed(row: dict[str, Any]) -> bool:
    """0 collisions, 0 deadlocks, every robot home, no limit violation."""
    return bool(
        row["collisions"] == 0
        and row["deadlocks"] == 0
        and all_home(row)
        and row["limit_violations"] == 0
    )


def _line(row: dict[str, Any]) -> str:
    return (
        f"{row['scenario']:16s} {row['mode']:8s} "
        f"{'pass' if row['passed'] else 'FAIL'} reached {row['reached']}/"
        f"{row['robots']} deadlocks {row['deadlocks']} collisions "
        f"{row['collisions']} limit violations {row['limit_violations']} "
        f"makespan {row['makespan_s']} min separation {row['min_separation_m']:.3f}"
    )


def bench_crowded(
    *,
    sizes: Sequence[int] = tuple(range(2, 21)),
    modes: Sequence[str] = ("state", "vision"),
    max_radius_m: float = 5.0,
    step_m: float = 0.25,
    jobs: int = 2,
    control: dict[str, Any] | None = None,
    resume: dict[str, Any] | None = None,
    on_progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Every case of :func:`crowded_cases` in every mode of ``modes``, in ``jobs`` worker
    processes (lockstep runs: the result does not depend on ``jobs``); per case its summary
    and verdict, per mode the cases that failed. ``control`` overrides fields of mode state's
    ``[control]`` table (swarm.app.bench.quality.with_control). ``resume``: an earlier
    result of the same sweep (the same step, largest radius and control), whose rows are kept
    and not run again, so a sweep cut short goes on where it stopped."""
    if any(n < 2 for n in sizes) or jobs < 1 or step_m <= 0.0:
        raise ValueError(
            f"need sizes ≥ 2, jobs ≥ 1, step > 0 (got {list(sizes)}, {jobs}, {step_m})"
        )
    control = checked_control(control)
    cases = crowded_cases(sizes, max_radius_m=max_radius_m, step_m=step_m)
    work = [(n, r, mode, control) for mode in modes for n, r in cases]
    done = _resumed_rows(resume, max_radius_m=max_radius_m, step_m=step_m, control=control)
    todo = [job for job in work if (case_label(job[0], job[1]), job[2]) not in done]
    if on_progress is not None and done:
        on_progress(f"resumed: {len(work) - len(todo)} of {len(work)} cases done, {len(todo)} left")
    ran = pooled_rows(_case_row, todo, jobs=jobs, line=_line, on_progress=on_progress)
    fresh = {(r["scenario"], r["mode"]): r for r in ran}
    rows = [
        done.get((case_label(n, r), mode)) or fresh[(case_label(n, r), mode)]
        for n, r, mode, _ in work
    ]
    per_mode: dict[str, dict[str, Any]] = {
        mode: {
            "cases": sum(1 for r in rows if r["mode"] == mode),
            "failed": [r["scenario"] for r in rows if r["mode"] == mode and not r["passed"]],
        }
        for mode in modes
    }
    return {
        "benchmark": "crowded",
        "sizes": list(sizes),
        "max_radius_m": max_radius_m,
        "step_m": step_m,
        "control": control,
        "rows": rows,
        "modes": per_mode,
        "failed_total": sum(len(m["failed"]) for m in per_mode.values()),
    }


def read_sweep(path: Path) -> dict[str, Any]:
    """An earlier sweep's JSON (``swarm bench crowded --out``), for ``resume``."""
    text = read_text(path, what="crowded sweep")
    try:
        loaded = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputFileError(path, f"not JSON: {exc}") from None
    if not isinstance(loaded, dict):
        raise InputFileError(path, "not a JSON object")
    return loaded


def _resumed_rows(
    resume: dict[str, Any] | None, *, max_radius_m: float, step_m: float, control: dict[str, Any]
) -> dict[tuple[str, str], dict[str, Any]]:
    """The rows of an earlier crowded sweep by (case, mode); refused unless it is the same
    sweep, whose rows would otherwise mix two different experiments."""
    if resume is None:
        return {}
    if resume.get("benchmark") != "crowded":
        raise ValueError(f"--resume: not a crowded sweep (benchmark {resume.get('benchmark')!r})")
    same = {"max_radius_m": max_radius_m, "step_m": step_m, "control": control}
    differ = [f"{k} {resume.get(k)!r} (now {v!r})" for k, v in same.items() if resume.get(k) != v]
    if differ:
        raise ValueError(f"--resume: another sweep: {', '.join(differ)}")
    rows = resume.get("rows")
    if not isinstance(rows, list) or not all(
        isinstance(r, dict) and {"scenario", "mode", "passed"} <= r.keys() for r in rows
    ):
        raise ValueError("--resume: its rows are not crowded rows (scenario, mode, passed)")
    return {(str(r["scenario"]), str(r["mode"])): r for r in rows}

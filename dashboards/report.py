"""The run report: ``summary.json``, the PNG plots and ``report.md`` of a run folder."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from dashboards.animation import ScanSource, write_animation
from dashboards.plots import write_plots
from dashboards.summary_table import ALL_ZERO, PER_PROCESS, counters_rows, format_value
from swarm.counters import COUNTERS
from swarm.metrics import SUMMARY_FILE, summarize, write_summary
from swarm.record import Record, read_record

REPORT_FILE = "report.md"


def write_report(
    run_dir: Path,
    *,
    wall_time_s: float | None = None,
    animation: bool = False,
    lidar_of: int | None = None,
    scans_of: Callable[[Record], ScanSource] | None = None,
) -> dict[str, Any]:
    """Read ``run_dir``'s record, write its summary, plots (and, with ``animation``,
    ``animation.gif``, with the LIDAR returns of robot ``lidar_of`` when given, from the scan
    source ``scans_of(record)``) and report.md; return the summary. ValueError when
    ``lidar_of`` is not a robot of the run, or is given without ``scans_of``."""
    record = read_record(run_dir)
    if lidar_of is not None and not 0 <= lidar_of < record.n_robots:
        raise ValueError(f"lidar of robot {lidar_of}: the run has robots 0 … {record.n_robots - 1}")
    if lidar_of is not None and scans_of is None:
        raise ValueError(f"lidar of robot {lidar_of}: no scan source to draw its returns from")
    summary = summarize(record, wall_time_s=wall_time_s)
    write_summary(summary, run_dir / SUMMARY_FILE)
    plots = write_plots(record, run_dir)
    lines = [
        f"# Run report: {summary['scenario']} ({summary['mode']}, {summary['transport']})",
        "",
        f"{summary['robots']} robots, seed {summary['seed']}, {summary['ticks']} ticks, "
        f"{format_value(summary['sim_time_s'])} s simulated"
        + (" — **partial record** (the run did not end cleanly)" if summary["partial"] else ""),
        "",
        *counters_section(summary),
        "## Summary",
        "",
        "| metric | value |",
        "|---|---|",
        *(f"| {k} | {format_value(v)} |" for k, v in summary.items() if k != PER_PROCESS),
        "",
    ]
    if animation:
        scans = None if lidar_of is None or scans_of is None else scans_of(record)
        gif = write_animation(record, run_dir, lidar_of=lidar_of, scans=scans)
        lines += ["## animation", "", f"![animation]({gif.name})", ""]
    for path in plots:
        lines += [f"## {path.stem}", "", f"![{path.stem}]({path.name})", ""]
    (run_dir / REPORT_FILE).write_text("\n".join(lines), encoding="utf-8")
    return summary


def counters_section(summary: dict[str, Any]) -> list[str]:
    """report.md's counters: the non-zero ones per process, first thing after the title."""
    rows = counters_rows(summary)
    if not rows:
        return ["## Counters", "", f"{ALL_ZERO.capitalize()}.", ""]
    return [
        "## Counters",
        "",
        "| process | counter | count | meaning |",
        "|---|---|---|---|",
        *(f"| {p} | {name} | {n} | {COUNTERS.get(name, '')} |" for p, name, n in rows),
        "",
    ]

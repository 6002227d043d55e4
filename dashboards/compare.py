"""Runs side by side (``swarm compare RUN_DIR RUN_DIR …``): one table, one plot.

The table has one column per run (labelled by its folder name, with scenario and mode) and one
row per summary metric, in the order of ``summary.json`` (DESIGN.md, "Runs and results"); a
metric whose value is a mapping (``control_step_us``, ``qp_solve_us``, ``e2e_latency_us``) gets
one row per entry, named ``metric.entry``. The numbers are each run's ``summary.json`` as written;
a run folder without one (a killed run that was never reported) is summarized from its record.

The plot has two panels over sim time, one line per run: the minimum centre distance over all
robot pairs at each tick (:func:`swarm.geometry.pairwise_min_distance_m`, the 2r contact distance
dashed) and the robots at their goal for good by that time (a robot counts from its
``time_to_goal_s`` on, :func:`swarm.metrics.summarize`; the curve therefore ends at the run's
``reached`` and steps to all robots at its ``makespan_s``). Both are computed from the record,
the ground truth.

This module loads and draws; printing and exit codes live in :mod:`swarm.app.cli`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
from rich.table import Table
from rich.text import Text

from dashboards.plots import DPI
from dashboards.summary_table import PER_PROCESS, format_value
from dashboards.summary_table import _style as summary_style  # the run table's cell styles
from swarm.geometry import pairwise_min_distance_m
from swarm.inputs import read_text
from swarm.metrics import SUMMARY_FILE, summarize
from swarm.record import RECORD_FILE, read_record

COMPARE_FILE = "compare.png"
FIGSIZE_IN = (8.0, 6.0)
_LINESTYLES = ("-", "--", "-.", ":")


class NotARunError(ValueError):
    """A path given as a run folder is not one; the message names the path."""


@dataclass(frozen=True)
class RunSeries:
    """One run's summary and the curves of the comparison plot. T ticks."""

    label: str  # the column header: the folder name (made unique among the runs compared)
    run_dir: Path
    summary: dict[str, Any]  # summary.json as written (or computed from the record)
    t_s: np.ndarray  # (T,) sim time of each tick
    min_separation_m: np.ndarray  # (T,) smallest centre distance over all pairs; NaN: < 2 robots
    reached: np.ndarray  # (T,) int: robots at their goal for good by each tick
    n_robots: int
    radius_m: float
    partial: bool  # the record did not end cleanly

    @property
    def title(self) -> str:
        """``label (scenario · mode)``, and ``, partial`` for a partial record."""
        what = f"{self.summary.get('scenario')} · {self.summary.get('mode')}"
        return f"{self.label} ({what}{', partial' if self.partial else ''})"


def _reached_by(t_s: np.ndarray, time_to_goal_s: Sequence[float | None]) -> np.ndarray:
    """(T,) how many robots have a time to goal at or before each ``t_s``."""
    times = np.sort([t for t in time_to_goal_s if t is not None])
    return np.searchsorted(times, t_s, side="right").astype(np.int64)


def load_run(run_dir: Path, *, label: str | None = None) -> RunSeries:
    """Read a run folder: its summary.json (or the summary of its record) and its curves.

    Raises :class:`NotARunError`, naming the folder, when ``run_dir`` is not a run folder (no
    such folder, no record, an unreadable record or summary)."""
    run_dir = Path(run_dir)
    if not run_dir.exists():
        raise NotARunError(f"{run_dir}: no such folder")
    if not run_dir.is_dir():
        raise NotARunError(f"{run_dir} is not a run folder (a file; give the folder)")
    if not (run_dir / RECORD_FILE).exists():
        raise NotARunError(f"{run_dir} is not a run folder: it has no {RECORD_FILE}")
    try:
        record = read_record(run_dir)
        computed = summarize(record)
    except ValueError as exc:
        raise NotARunError(f"{run_dir} is not a readable run folder: {exc}") from exc
    summary_path = run_dir / SUMMARY_FILE
    summary = computed
    if summary_path.exists():
        try:
            loaded = json.loads(read_text(summary_path, what="summary"))
        except (OSError, ValueError) as exc:
            raise NotARunError(f"{run_dir}: {SUMMARY_FILE} is not readable: {exc}") from exc
        if not isinstance(loaded, dict):
            raise NotARunError(f"{run_dir}: {SUMMARY_FILE} does not hold a JSON object")
        summary = loaded
    per_tick_m, _ = pairwise_min_distance_m(record.pose[:, :, :2])
    return RunSeries(
        label=label or run_dir.resolve().name,
        run_dir=run_dir,
        summary=summary,
        t_s=record.t_s,
        min_separation_m=np.where(np.isfinite(per_tick_m), per_tick_m, np.nan),
        reached=_reached_by(record.t_s, computed["time_to_goal_s"]),
        n_robots=record.n_robots,
        radius_m=float(record.scenario["robot"]["radius_m"]),
        partial=record.partial,
    )


def _labels(run_dirs: Sequence[Path]) -> list[str]:
    """Folder names; where two runs share one, as many parent folders as make them differ."""
    parts = [Path(d).resolve().parts for d in run_dirs]
    labels = [p[-1] for p in parts]
    depth = 1
    while len(set(labels)) < len(labels) and depth < max(len(p) for p in parts):
        depth += 1
        labels = ["/".join(p[-depth:]) for p in parts]
    return labels


def load_runs(run_dirs: Sequence[Path]) -> list[RunSeries]:
    """:func:`load_run` for each folder, labelled by a unique folder name."""
    return [load_run(d, label=label) for d, label in zip(run_dirs, _labels(run_dirs), strict=True)]


def compare_rows(runs: Sequence[RunSeries]) -> list[tuple[str, list[Any]]]:
    """``(metric, one value per run)`` for every metric of any run, in summary order; a
    mapping-valued metric becomes ``metric.entry`` rows. A run without a metric gets None. The
    per-process counters are left out: their totals are rows of their own."""
    keys: dict[str, None] = {}
    entries: dict[str, dict[str, None]] = {}
    for run in runs:
        for key, value in run.summary.items():
            if key == PER_PROCESS:
                continue
            keys.setdefault(key)
            if isinstance(value, Mapping):
                for entry in value:
                    entries.setdefault(key, {}).setdefault(str(entry))
    rows: list[tuple[str, list[Any]]] = []
    for key in keys:
        if key in entries:
            for entry in entries[key]:
                values = []
                for run in runs:
                    value = run.summary.get(key)
                    values.append(value.get(entry) if isinstance(value, Mapping) else None)
                rows.append((f"{key}.{entry}", values))
        else:
            rows.append((key, [run.summary.get(key) for run in runs]))
    return rows


def compare_table(runs: Sequence[RunSeries]) -> Table:
    """The rich table: a metric column, then one column per run. Counts that should be zero
    are red where they are not (as in the run summary), rows where the runs differ are bold."""
    table = Table(title="swarm compare", show_header=True, header_style="bold")
    table.add_column("metric", style="cyan", no_wrap=True)
    for run in runs:
        what = f"{run.summary.get('scenario')} · {run.summary.get('mode')}"
        table.add_column(f"{run.label}\n{what}", overflow="fold")
    for metric, values in compare_rows(runs):
        key = metric.split(".", 1)[0]
        texts = [format_value(v) for v in values]
        cells = [
            Text(text, style=summary_style(key, value) or "")
            for value, text in zip(values, texts, strict=True)
        ]
        table.add_row(metric, *cells, style="bold" if len(set(texts)) > 1 else None)
    return table


def compare_json(runs: Sequence[RunSeries], *, plot_path: Path | None = None) -> dict[str, Any]:
    """The table as JSON-ready data: ``runs`` (label, run_dir, scenario, mode, partial),
    ``metrics`` (metric → one value per run, as in the table) and ``plot`` (the PNG or None)."""
    return {
        "runs": [
            {
                "label": run.label,
                "run_dir": str(run.run_dir),
                "scenario": run.summary.get("scenario"),
                "mode": run.summary.get("mode"),
                "partial": run.partial,
            }
            for run in runs
        ],
        "metrics": dict(compare_rows(runs)),
        "plot": None if plot_path is None else str(plot_path),
    }


def write_compare_plot(runs: Sequence[RunSeries], path: Path) -> Path:
    """Min separation and robots reached over time, one line per run, as a PNG at ``path``
    (its folder created if needed); returns ``path``."""
    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax_sep, ax_reached = fig.subplots(2, 1, sharex=True)
    for k, run in enumerate(runs):
        # Colour and dash per run, earlier runs wider: runs that coincide stay visible.
        style = {
            "color": f"C{k % 10}",
            "linestyle": _LINESTYLES[k % len(_LINESTYLES)],
            "linewidth": max(1.0, 2.4 - 0.5 * k),
        }
        ax_sep.plot(run.t_s, run.min_separation_m, label=run.title, **style)
        ax_reached.step(run.t_s, run.reached, where="post", **style)
        color = style["color"]
        ax_reached.axhline(run.n_robots, color=color, linestyle=":", linewidth=0.8)
    for radius_m in sorted({run.radius_m for run in runs}):
        ax_sep.axhline(
            2 * radius_m, color="r", linestyle="--", linewidth=1.0, label=f"2r = {2 * radius_m:g} m"
        )
    if all(run.n_robots < 2 for run in runs):
        ax_sep.text(0.5, 0.5, "single robot: no pairs", transform=ax_sep.transAxes, ha="center")
    ax_sep.set_ylabel("min centre distance (m)")
    ax_sep.set_title("minimum pairwise centre distance", fontsize=9)
    ax_sep.grid(True, linewidth=0.3)
    ax_sep.legend(loc="upper right", fontsize="small")
    ax_reached.set_ylabel("robots at goal")
    ax_reached.set_xlabel("t (s, sim)")
    ax_reached.set_title("robots at their goal for good (dotted: robots in the run)", fontsize=9)
    ax_reached.set_ylim(-0.2, max((run.n_robots for run in runs), default=1) + 0.5)
    ax_reached.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax_reached.grid(True, linewidth=0.3)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, format="png")
    return path


__all__ = [
    "COMPARE_FILE",
    "NotARunError",
    "RunSeries",
    "compare_json",
    "compare_rows",
    "compare_table",
    "load_run",
    "load_runs",
    "write_compare_plot",
]

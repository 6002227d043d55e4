"""The run summary as a terminal table (rich)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from rich.console import Console
from rich.table import Table

from swarm.counters import COUNTERS

# Counts that should be zero in a good run: shown in red when they are not.
_BAD_WHEN_NONZERO = frozenset(
    {
        "collisions",
        "obstacle_contacts",
        "deadlocks",
        "limit_violations",
        "qp_failures",
        "fallbacks",
        "watchdog_stops",
        "dropped_messages",
        *COUNTERS,
    }
)
# The summary's per-process counters: shown as their own table (counters_rows), not as a row.
PER_PROCESS = "counters"
ALL_ZERO = "every counter is 0: no process dropped, refused or braked for anything"
_LIST_SHOWN_IN_FULL = 6  # longer lists are summarized (count, nulls, min/median/max)


def format_value(value: Any) -> str:
    """A summary value as short text: floats to a sensible precision, lists summarized."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return _format_float(value)
    if isinstance(value, Mapping):
        return "  ".join(f"{k} {format_value(v)}" for k, v in value.items())
    if isinstance(value, list | tuple):
        return _format_list(list(value))
    return str(value)


def _format_float(x: float) -> str:
    if not math.isfinite(x):
        return "—"
    ax = abs(x)
    if ax == 0.0:
        return "0"
    if ax >= 1e6 or ax < 1e-3:
        return f"{x:.3e}"
    if ax >= 1000.0:
        return f"{x:,.0f}"
    if ax >= 1.0:
        return f"{x:.3f}"
    return f"{x:.4f}"


def _format_list(values: list[Any]) -> str:
    if len(values) <= _LIST_SHOWN_IN_FULL:
        return "[" + ", ".join(format_value(v) for v in values) + "]"
    numbers = sorted(float(v) for v in values if isinstance(v, int | float))
    nulls = sum(v is None for v in values)
    text = f"{len(values)} values"
    if nulls:
        text += f", {nulls} null"
    if numbers:
        mid = len(numbers) // 2
        median = numbers[mid] if len(numbers) % 2 else 0.5 * (numbers[mid - 1] + numbers[mid])
        text += (
            f"; min {_format_float(numbers[0])}, median {_format_float(median)},"
            f" max {_format_float(numbers[-1])}"
        )
    return text


def _style(key: str, value: Any) -> str | None:
    if key in _BAD_WHEN_NONZERO and isinstance(value, int) and value != 0:
        return "bold red"
    if key == "partial" and value is True:
        return "yellow"
    return None


def counters_rows(summary: Mapping[str, Any]) -> list[tuple[str, str, int]]:
    """(process, counter, count) for every non-zero counter of the summary's per-process
    ``counters`` (the world first, then the agents by robot id), in COUNTERS order."""
    per = summary.get(PER_PROCESS)
    if not isinstance(per, Mapping):
        return []
    processes: list[tuple[str, Any]] = [("world", per.get("world"))]
    agents = per.get("agents")
    if isinstance(agents, Mapping):
        ids = sorted(agents, key=lambda k: int(k) if str(k).isdigit() else math.inf)
        processes += [(f"agent {k}", agents[k]) for k in ids]
    rows = []
    for process, counts in processes:
        if isinstance(counts, Mapping):
            rows += [(process, n, int(v)) for n, v in counts.items() if isinstance(v, int) and v]
    return rows


def counters_table(summary: Mapping[str, Any]) -> Table:
    """The non-zero counters per process: process, counter, count, what one count means."""
    table = Table(title="counters (non-zero)", show_header=True, header_style="bold")
    for column in ("process", "counter", "count", "meaning"):
        table.add_column(column, overflow="fold", no_wrap=column != "meaning")
    rows = counters_rows(summary)
    for process, name, n in rows:
        table.add_row(process, name, str(n), COUNTERS.get(name, ""), style="bold red")
    if not rows:
        table.add_row("—", "—", "0", ALL_ZERO)
    return table


def summary_table(summary: Mapping[str, Any], *, title: str | None = None) -> Table:
    """Two columns, metric and value, one row per summary key in the summary's order (the
    per-process counters excepted: :func:`counters_table`)."""
    if title is None:
        name = summary.get("scenario")
        title = f"run summary: {name}" if name else "run summary"
    table = Table(title=title, show_header=True, header_style="bold")
    table.add_column("metric", style="cyan", no_wrap=True)
    table.add_column("value", overflow="fold")
    for key, value in summary.items():
        if key != PER_PROCESS:
            table.add_row(str(key), format_value(value), style=_style(str(key), value))
    return table


def print_summary(summary: Mapping[str, Any], console: Console | None = None) -> None:
    """Show the summary table, then the counters (last: where the eye lands) on ``console``
    (a new stdout console when None)."""
    console = console or Console()
    console.print(summary_table(summary))
    console.print(counters_table(summary))

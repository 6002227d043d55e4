"""Run report plots: PNGs drawn from a run record with matplotlib's Agg canvas.

Every figure is a :class:`matplotlib.figure.Figure` on its own ``FigureCanvasAgg``: no pyplot, no
global state, safe to call from any thread or process without a display.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Rectangle

from swarm.geometry import pairwise_min_distance_m
from swarm.record import Record

FIGSIZE_IN = (8.0, 5.0)
DPI = 110
_LEGEND_MAX_ROBOTS = 10  # above this, robots are labelled by id in the xy plot only


def _figure() -> Figure:
    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=DPI, format="png")
    return path


def robot_colors(n_robots: int) -> list[Any]:
    """One colour per robot: tab10 up to the legend limit, else spread over turbo."""
    if n_robots <= _LEGEND_MAX_ROBOTS:
        cmap = matplotlib.colormaps["tab10"]
        return [cmap(i) for i in range(n_robots)]
    cmap = matplotlib.colormaps["turbo"]
    return [cmap(x) for x in np.linspace(0.05, 0.95, n_robots)]


def _title(record: Record, what: str) -> str:
    name = record.scenario.get("name", "run")
    mode = record.scenario.get("mode", "?")
    suffix = " (partial record)" if record.partial else ""
    return f"{name} [{mode}, {record.n_robots} robots]: {what}{suffix}"


def _per_robot_lines(
    ax: Axes, t_s: np.ndarray, values: np.ndarray, colors: Sequence[Any], *, label: bool
) -> list[Line2D]:
    """One line per robot; ``values`` is (T, N). Returns the lines, robot 0 first."""
    linewidth = 1.2 if values.shape[1] <= _LEGEND_MAX_ROBOTS else 0.6
    lines: list[Line2D] = []
    for i in range(values.shape[1]):
        lines += ax.plot(
            t_s,
            values[:, i],
            color=colors[i],
            linewidth=linewidth,
            label=f"robot {i}" if label else None,
        )
    return lines


def _draw_robot(ax: Axes, pose: np.ndarray, radius_m: float, color: Any, *, at_end: bool) -> None:
    """A robot to scale: a disc outline with a line from its centre along its heading."""
    x_m, y_m, theta_rad = (float(v) for v in pose)
    if not np.isfinite([x_m, y_m, theta_rad]).all():
        return
    ax.add_patch(
        Circle(
            (x_m, y_m),
            radius_m,
            fill=at_end,
            facecolor=color,
            edgecolor=color,
            alpha=0.35 if at_end else 0.9,
            linestyle="-" if at_end else "--",
            linewidth=1.0,
        )
    )
    ax.plot(
        [x_m, x_m + radius_m * np.cos(theta_rad)],
        [y_m, y_m + radius_m * np.sin(theta_rad)],
        color=color,
        linewidth=1.5,
    )


def _plot_xy(record: Record, path: Path) -> Path:
    scenario = record.scenario
    radius_m = float(scenario["robot"]["radius_m"])
    n_robots = record.n_robots
    colors = robot_colors(n_robots)
    fig = _figure()
    ax = fig.add_subplot()
    handles: list[Any] = []

    arena = scenario.get("arena")
    if arena:
        lo = np.asarray(arena["min_m"], dtype=float)
        hi = np.asarray(arena["max_m"], dtype=float)
        ax.add_patch(
            Rectangle(
                (lo[0], lo[1]), hi[0] - lo[0], hi[1] - lo[1], fill=False, edgecolor="k", lw=1.5
            )
        )
        handles.append(Line2D([], [], color="k", lw=1.5, label="arena wall"))

    obstacles = scenario.get("obstacles", [])
    for j, obstacle in enumerate(obstacles):
        r_o = float(obstacle["radius_m"])
        if obstacle.get("center_m") is not None:
            centres = np.asarray(obstacle["center_m"], dtype=float)[None]
        else:
            centres = record.obstacles[:, j, :]
            ax.plot(centres[:, 0], centres[:, 1], color="0.4", linestyle=":", linewidth=1.0)
        for c in (centres[0], centres[-1]):
            ax.add_patch(Circle((c[0], c[1]), r_o, facecolor="0.6", edgecolor="0.25", lw=1.0))
    if obstacles:
        handles.append(
            Line2D([], [], marker="o", color="0.25", markerfacecolor="0.6", ls="", label="obstacle")
        )

    robots_table = scenario.get("robots", [])
    for i in range(n_robots):
        xy = record.pose[:, i, :2]
        ax.plot(xy[:, 0], xy[:, 1], color=colors[i], linewidth=1.2, label=f"robot {i}")
        _draw_robot(ax, record.pose[0, i], radius_m, colors[i], at_end=False)
        _draw_robot(ax, record.pose[-1, i], radius_m, colors[i], at_end=True)
        if n_robots > _LEGEND_MAX_ROBOTS:
            ax.annotate(
                str(i), (xy[0, 0], xy[0, 1]), fontsize=6, ha="center", va="center", color="k"
            )
        if i < len(robots_table):
            goal = robots_table[i]["goal"]
            ax.plot(goal["x_m"], goal["y_m"], marker="x", color=colors[i], ms=7, mew=2, ls="")
    handles.append(Line2D([], [], marker="x", color="k", ls="", mew=2, label="goal"))

    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.grid(True, linewidth=0.3)
    ax.set_xlabel("x (m, world)")
    ax.set_ylabel("y (m, world)")
    ax.set_title(_title(record, "paths (dashed disc: start, filled disc: end)"), fontsize=9)
    if n_robots <= _LEGEND_MAX_ROBOTS:
        robot_handles, _ = ax.get_legend_handles_labels()
        ax.legend(
            handles=[*robot_handles, *handles],
            loc="center left",
            bbox_to_anchor=(1.01, 0.5),
            fontsize="small",
        )
    else:
        ax.legend(handles=handles, loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize="small")
    return _save(fig, path)


def _plot_states(record: Record, path: Path) -> Path:
    colors = robot_colors(record.n_robots)
    with_legend = record.n_robots <= _LEGEND_MAX_ROBOTS
    fig = _figure()
    axes = fig.subplots(4, 1, sharex=True)
    series = [
        (record.pose[:, :, 0], "x (m)"),
        (record.pose[:, :, 1], "y (m)"),
        (np.unwrap(record.pose[:, :, 2], axis=0), "θ (rad, unwrapped)"),
        (record.applied[:, :, 0], "v applied (m/s)"),
    ]
    for k, (ax, (values, ylabel)) in enumerate(zip(axes, series, strict=True)):
        _per_robot_lines(ax, record.t_s, values, colors, label=with_legend and k == 0)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(True, linewidth=0.3)
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title(_title(record, "states over time"), fontsize=9)
    if with_legend:
        fig.legend(loc="outside right center", fontsize="small")
    return _save(fig, path)


def _plot_inputs(record: Record, path: Path) -> Path:
    robot = record.scenario["robot"]
    colors = robot_colors(record.n_robots)
    with_legend = record.n_robots <= _LEGEND_MAX_ROBOTS
    fig = _figure()
    axes = fig.subplots(2, 1, sharex=True)
    rows = [
        ("v command (m/s)", float(robot["v_max_mps"]), "±v_max"),
        ("ω command (rad/s)", float(robot["omega_max_radps"]), "±ω_max"),
    ]
    robot_lines: list[Line2D] = []
    for k, (ax, (ylabel, limit, limit_label)) in enumerate(zip(axes, rows, strict=True)):
        lines = _per_robot_lines(ax, record.t_s, record.cmd[:, :, k], colors, label=with_legend)
        robot_lines = robot_lines or lines
        limit_line = ax.axhline(limit, color="k", linestyle="--", linewidth=1.0, label=limit_label)
        ax.axhline(-limit, color="k", linestyle="--", linewidth=1.0)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(True, linewidth=0.3)
        ax.legend(handles=[limit_line], loc="upper right", fontsize="x-small")
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title(_title(record, "commanded inputs (gaps: no command)"), fontsize=9)
    if with_legend:
        fig.legend(handles=robot_lines, loc="outside right center", fontsize="small")
    return _save(fig, path)


def _plot_barrier(record: Record, path: Path) -> Path:
    colors = robot_colors(record.n_robots)
    with_legend = record.n_robots <= _LEGEND_MAX_ROBOTS
    fig = _figure()
    ax = fig.add_subplot()
    _per_robot_lines(ax, record.t_s, record.min_h, colors, label=with_legend)
    ax.axhline(0.0, color="r", linestyle="--", linewidth=1.2, label="h = 0 (safe set boundary)")
    ax.grid(True, linewidth=0.3)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("min h (units of the mode's barrier)")
    ax.set_title(_title(record, "minimum barrier value per robot, as reported"), fontsize=9)
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize="small")
    return _save(fig, path)


def _plot_separation(record: Record, path: Path) -> Path:
    robot = record.scenario["robot"]
    radius_m = float(robot["radius_m"])
    margin_m = float(robot["safety_margin_m"])
    per_tick_m, _ = pairwise_min_distance_m(record.pose[:, :, :2])
    per_tick_m = np.where(np.isfinite(per_tick_m), per_tick_m, np.nan)
    fig = _figure()
    ax = fig.add_subplot()
    ax.plot(record.t_s, per_tick_m, color="C0", linewidth=1.2, label="min centre distance")
    ax.axhline(2 * radius_m, color="r", linestyle="--", linewidth=1.2, label="2r (contact)")
    ax.axhline(
        2 * radius_m + margin_m, color="orange", linestyle="--", linewidth=1.2, label="2r + margin"
    )
    ax.grid(True, linewidth=0.3)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("distance (m)")
    ax.set_title(_title(record, "minimum pairwise centre distance"), fontsize=9)
    ax.legend(loc="upper right", fontsize="small")
    return _save(fig, path)


def write_plots(record: Record, out_dir: Path) -> list[Path]:
    """Write the run report PNGs into ``out_dir`` (created if needed); return the files written.

    Always ``xy.png``, ``states.png``, ``inputs.png``; ``barrier.png`` unless no robot reported a
    barrier value; ``separation.png`` unless there is a single robot. A record without ticks
    writes nothing.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if record.t_s.size == 0:
        return []
    written = [
        _plot_xy(record, out_dir / "xy.png"),
        _plot_states(record, out_dir / "states.png"),
        _plot_inputs(record, out_dir / "inputs.png"),
    ]
    if np.isfinite(record.min_h).any():
        written.append(_plot_barrier(record, out_dir / "barrier.png"))
    if record.n_robots >= 2:
        written.append(_plot_separation(record, out_dir / "separation.png"))
    return written

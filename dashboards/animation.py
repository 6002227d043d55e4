"""A run as an animated GIF: ``animation.gif`` drawn from the run record.

Robots to scale (a disc with a heading line, and the safety circle of radius r + margin/2: two
circles touch exactly where the pair barrier is zero), goals, obstacles, the arena, fading
trails, and the current minimum centre separation and sim time in a corner. Frames are the
record's ticks subsampled to the frame rate: one frame every ``step = max(1, round(1 / (fps ·
dt_s)))`` ticks, so a record of T ticks gives ``ceil(T / step)`` frames, each shown ``1 / fps`` s.

Sized to stay small: at 10 fps, 6 × 6 in at 60 dpi (360 × 360 px), a 60 s run of 10 robots is a
few MB. Drawn on a :class:`matplotlib.figure.Figure` with its own Agg canvas (no pyplot, no global
state), written with matplotlib's :class:`~matplotlib.animation.PillowWriter`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import numpy as np
from matplotlib.animation import PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

from dashboards.plots import robot_colors
from swarm.scenario import parse_scenario
from world.record import Record

ANIMATION_FILE = "animation.gif"
FIGSIZE_IN = (6.0, 6.0)
DPI = 60
TRAIL_S = 5.0  # trail length in simulated seconds; older points fade out
PAD_M = 0.3  # view margin around everything drawn


def frame_ticks(record: Record, fps: float, max_seconds: float | None = None) -> np.ndarray:
    """Indices (into the record's ticks) of the frames: every ``step``-th tick."""
    dt_s = float(record.header["dt_s"])
    step = max(1, round(1.0 / (fps * dt_s)))
    n = len(record.t_s)
    if max_seconds is not None and n:
        n = int(np.searchsorted(record.t_s, record.t_s[0] + max_seconds, side="right"))
    return np.arange(0, n, step)


def _view_box(record: Record, scenario: Any) -> tuple[float, float, float, float]:
    pts = [record.pose[:, :, :2].reshape(-1, 2)]
    pts.append(np.array([p.goal_m for p in scenario.robots], dtype=np.float64).reshape(-1, 2))
    if record.obstacles.size:
        pts.append(record.obstacles.reshape(-1, 2))
    if scenario.arena is not None:
        pts.append(np.array([scenario.arena.min_m, scenario.arena.max_m], dtype=np.float64))
    xy = np.concatenate(pts)
    xy = xy[np.isfinite(xy).all(axis=1)]
    r = scenario.robot.radius_m + scenario.robot.safety_margin_m
    obs_r = max((o.radius_m for o in scenario.obstacles), default=0.0)
    pad = PAD_M + max(r, obs_r)
    lo, hi = xy.min(axis=0) - pad, xy.max(axis=0) + pad
    # A square box (the figure is square): the larger span in both axes.
    half = 0.5 * float(max(hi - lo))
    cx, cy = 0.5 * (lo + hi)
    return (cx - half, cx + half, cy - half, cy + half)


def write_animation(
    record: Record,
    path: Path,
    *,
    fps: int = 10,
    lidar_of: int | None = None,
    max_seconds: float | None = None,
    on_frame: Callable[[int, int], None] | None = None,
) -> Path:
    """Write the animation of ``record`` to ``path`` (a ``.gif``, or a run folder: then
    ``path/animation.gif``); returns the file written.

    ``lidar_of``: accepted for the report's interface, but nothing is drawn — the record does
    not store scans. ``max_seconds`` limits the animation to the first that many simulated
    seconds. ``on_frame(i, n)`` is called after each frame (progress)."""
    del lidar_of  # the record holds no scans (see the docstring)
    path = Path(path)
    if path.is_dir():
        path = path / ANIMATION_FILE
    if not (isinstance(fps, int) and fps > 0):
        raise ValueError(f"fps must be a positive integer, got {fps!r}")
    frames = frame_ticks(record, fps, max_seconds)
    if len(frames) == 0:
        raise ValueError("the record holds no tick: nothing to animate")
    scenario = parse_scenario(record.scenario, source="record header")
    n = record.n_robots
    radius_m = scenario.robot.radius_m
    margin_m = radius_m + 0.5 * scenario.robot.safety_margin_m
    colors = robot_colors(n)
    rgba = np.array([tuple(c)[:3] for c in colors], dtype=np.float64)
    dt_s = float(record.header["dt_s"])
    trail_ticks = max(2, round(TRAIL_S / dt_s))

    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.02, 0.02, 0.96, 0.92))
    x0, x1, y0, y1 = _view_box(record, scenario)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    name = record.scenario.get("name", "run")
    mode = record.scenario.get("mode", "?")
    ax.set_title(f"{name} [{mode}, {n} robots]", fontsize=9, pad=2)

    if scenario.arena is not None:
        lo = np.asarray(scenario.arena.min_m)
        hi = np.asarray(scenario.arena.max_m)
        ax.add_patch(Rectangle(tuple(lo), *(hi - lo), fill=False, edgecolor="0.4", linewidth=1.5))
    for i, plan in enumerate(scenario.robots):
        ax.plot(*plan.goal_m, marker="x", color=colors[i], markersize=6, markeredgewidth=1.5)
    obstacle_patches: list[Circle] = []
    for j, o in enumerate(scenario.obstacles):
        c = record.obstacles[0, j] if record.obstacles.shape[1] > j else o.start_m
        patch = Circle(tuple(c), o.radius_m, facecolor="0.6", edgecolor="0.3", linewidth=1)
        ax.add_patch(patch)
        obstacle_patches.append(patch)

    trails = LineCollection([], linewidths=1.2, capstyle="round")
    ax.add_collection(trails)
    margins: list[Circle] = []
    bodies: list[Circle] = []
    for i in range(n):
        margins.append(
            Circle((0, 0), margin_m, fill=False, edgecolor=colors[i], linestyle="--", lw=0.8)
        )
        bodies.append(
            Circle((0, 0), radius_m, facecolor=(*rgba[i], 0.35), edgecolor=colors[i], lw=1.2)
        )
        ax.add_patch(margins[-1])
        ax.add_patch(bodies[-1])
    headings = LineCollection([], colors="k", linewidths=1.2)
    ax.add_collection(headings)
    text = ax.text(
        0.02,
        0.98,
        "",
        transform=ax.transAxes,
        ha="left",
        va="top",
        fontsize=9,
        family="monospace",
        bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none", "pad": 2},
    )
    partial = " (partial record)" if record.partial else ""

    def draw(k: int) -> None:
        pose = record.pose[k]
        # Trails: segments of the last trail_ticks ticks, alpha rising with recency.
        lo = max(0, k - trail_ticks)
        seg_list, seg_colors = [], []
        if k > lo:
            xy = record.pose[lo : k + 1, :, :2]  # (L, N, 2)
            age = (k - np.arange(lo, k)) / trail_ticks  # per segment, 0 = newest
            alpha = np.clip(1.0 - age, 0.05, 1.0) * 0.9
            for i in range(n):
                segs = np.stack([xy[:-1, i], xy[1:, i]], axis=1)  # (L-1, 2, 2)
                ok = np.isfinite(segs).all(axis=(1, 2))
                seg_list.append(segs[ok])
                seg_colors.append(np.column_stack([np.tile(rgba[i], (ok.sum(), 1)), alpha[ok]]))
        if seg_list:
            trails.set_segments(list(np.concatenate(seg_list)))
            trails.set_color(cast(Any, np.concatenate(seg_colors)))
        else:
            trails.set_segments([])
        tips = []
        for i in range(n):
            x, y, th = (float(v) for v in pose[i])
            visible = math.isfinite(x) and math.isfinite(y)
            for patch in (margins[i], bodies[i]):
                patch.set_visible(visible)
                if visible:
                    patch.set_center((x, y))
            if visible and math.isfinite(th):
                tips.append([(x, y), (x + radius_m * math.cos(th), y + radius_m * math.sin(th))])
        headings.set_segments(tips)
        for j, patch in enumerate(obstacle_patches):
            if record.obstacles.shape[1] > j:
                patch.set_center(tuple(record.obstacles[k, j]))
        xy_now = pose[:, :2]
        if n >= 2:
            d = np.linalg.norm(xy_now[:, None] - xy_now[None, :], axis=-1)
            sep = np.nanmin(d[np.triu_indices(n, 1)])
            sep_text = f"min sep {sep:5.3f} m"
        else:
            sep_text = "min sep  —"
        text.set_text(f"t = {float(record.t_s[k]):6.2f} s{partial}\n{sep_text}")

    path.parent.mkdir(parents=True, exist_ok=True)
    writer = PillowWriter(fps=fps)
    with writer.saving(fig, str(path), DPI):
        for idx, k in enumerate(frames):
            draw(int(k))
            writer.grab_frame()
            if on_frame is not None:
                on_frame(idx + 1, len(frames))
    return path


__all__ = ["ANIMATION_FILE", "frame_ticks", "write_animation"]

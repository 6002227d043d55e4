"""A run as an animated GIF: ``animation.gif`` drawn from the run record.

Robots to scale (a disc with a heading line, and the safety circle of radius r + margin/2: two
circles touch exactly where the pair barrier is zero), goals, obstacles, the arena, fading
trails, and the current minimum centre separation and sim time in a corner; optionally the
LIDAR returns of one robot (``lidar_of``). Frames are the record's ticks subsampled to the frame
rate: one frame every ``step = max(1, round(1 / (fps · dt_s)))`` ticks, so a record of T ticks
gives ``ceil(T / step)`` frames, each shown ``1 / fps`` s.

Sized to stay small: at 10 fps, 6 × 6 in at 60 dpi (360 × 360 px), a 60 s run of 10 robots
moving all the time is 3.7 MB (tests/unit/dashboards/test_animation.py). Drawn on a
:class:`matplotlib.figure.Figure` with its own Agg canvas (no pyplot, no global state), written
through matplotlib's movie-writer interface by a writer that works as its PillowWriter does, but
blits and quantizes each frame as it is grabbed (:class:`_PaletteGifWriter`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from matplotlib.animation import AbstractMovieWriter
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle
from PIL import Image

from dashboards.plots import robot_colors
from swarm.record import Record
from swarm.scenario import parse_scenario

ANIMATION_FILE = "animation.gif"
FIGSIZE_IN = (6.0, 6.0)
DPI = 60
TRAIL_S = 5.0  # trail length in simulated seconds; older points fade out
TRAIL_BANDS = 10  # a trail is drawn as this many polylines of rising opacity (not per segment)
PAD_M = 0.3  # view margin around everything drawn
LIDAR_COLOR = "magenta"  # no robot colour (tab10, turbo) is near it
GIF_COLORS = 256


class _PaletteGifWriter(AbstractMovieWriter):
    """matplotlib's PillowWriter (the same GIF encoder), made ~5× faster in two ways:

    * blitting: the figure is drawn once without its ``animated`` artists (frame, title, goals,
      arena) and each frame restores that background and draws only the animated artists on
      it, in zorder, instead of a full ``savefig``. The one visible difference: a goal marker
      is drawn under a robot passing over it, not above;
    * each frame becomes a palette image as it is grabbed (Pillow's fast octree, no dithering;
      ~2 ms) instead of all frames being median-cut when the GIF is saved (~25 ms a frame),
      and it waits in memory at one byte a pixel instead of three. Frames are opaque.
    """

    def __init__(self, *, fps: int, animated: Sequence[Artist]) -> None:
        super().__init__(fps=fps)
        self._animated = sorted(animated, key=lambda a: a.get_zorder())

    def setup(self, fig: Figure, outfile: str | Path, dpi: float | None = None) -> None:
        super().setup(fig, outfile, dpi=dpi)
        canvas = fig.canvas
        if not isinstance(canvas, FigureCanvasAgg):
            raise TypeError("the animation's figure must be on an Agg canvas")
        self._canvas = canvas
        for artist in self._animated:
            artist.set_animated(True)  # left out of canvas.draw(): drawn per frame below
        canvas.draw()
        self._background = canvas.copy_from_bbox(fig.bbox)
        self._palette_frames: list[Image.Image] = []

    def grab_frame(self, **savefig_kwargs: Any) -> None:
        del savefig_kwargs  # the figure is never saved whole: see the class docstring
        self._canvas.restore_region(self._background)
        for artist in self._animated:
            self.fig.draw_artist(artist)
        rgb = np.asarray(self._canvas.buffer_rgba())[..., :3]
        self._palette_frames.append(
            Image.fromarray(rgb).quantize(
                GIF_COLORS, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE
            )
        )

    def finish(self) -> None:
        first, *rest = self._palette_frames
        first.save(
            self.outfile,
            save_all=True,
            append_images=rest,
            duration=round(1000 / self.fps),
            loop=0,
        )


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


class ScanSource(Protocol):
    """The LIDAR returns of a recorded run's robots. The record stores no scans: the roof builds
    this from the simulator's sensor model (swarm.app.report), which the dashboards do not
    import."""

    def points_world(self, k: int, robot: int) -> np.ndarray:
        """(K, 2) world-frame returns of ``robot`` at record index ``k``; (0, 2) for none."""
        ...


@dataclass
class _Artists:
    """What changes from frame to frame, and what :func:`_draw_frame` needs to redraw it."""

    record: Record
    n: int
    radius_m: float
    rgba: np.ndarray  # (n, 3) robot colours
    trail_ticks: int
    lidar_of: int | None
    scans: ScanSource | None
    obstacle_patches: list[Circle]
    trails: LineCollection
    margins: list[Circle]
    bodies: list[Circle]
    headings: LineCollection
    lidar_rays: LineCollection
    lidar_dots: Any  # the PathCollection of ax.scatter
    text: Any  # matplotlib.text.Text
    partial: str

    def animated(self) -> list[Artist]:
        return [
            *self.obstacle_patches,
            self.trails,
            *self.margins,
            *self.bodies,
            self.headings,
            self.lidar_rays,
            self.lidar_dots,
            self.text,
        ]


def _check_lidar(lidar_of: int | None, scans: ScanSource | None, n: int) -> None:
    if lidar_of is not None:
        if not 0 <= lidar_of < n:
            raise ValueError(f"lidar_of: robot {lidar_of} is not in this run (robots 0 … {n - 1})")
        if scans is None:
            raise ValueError("lidar_of: no scan source to draw the returns from")


def _axes(fig: Figure, record: Record, scenario: Any, *, lidar_of: int | None) -> Any:
    """The square, tick-less axes over the view box, titled with the run's name and mode."""
    ax = fig.add_axes((0.02, 0.02, 0.96, 0.92))
    x0, x1, y0, y1 = _view_box(record, scenario)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    name = record.scenario.get("name", "run")
    mode = record.scenario.get("mode", "?")
    lidar_title = "" if lidar_of is None else f", LIDAR of robot {lidar_of}"
    ax.set_title(f"{name} [{mode}, {record.n_robots} robots{lidar_title}]", fontsize=9, pad=2)
    return ax


def _add_artists(
    ax: Any,
    record: Record,
    scenario: Any,
    *,
    lidar_of: int | None,
    scans: ScanSource | None,
) -> _Artists:
    """Add the arena and goals (static), then every per-frame artist, in drawing order."""
    n = record.n_robots
    radius_m = scenario.robot.radius_m
    margin_m = radius_m + 0.5 * scenario.robot.safety_margin_m
    colors = robot_colors(n)
    rgba = np.array([tuple(c)[:3] for c in colors], dtype=np.float64)
    dt_s = float(record.header["dt_s"])
    trail_ticks = max(2, round(TRAIL_S / dt_s))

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

    trails = LineCollection([], linewidths=1.5, capstyle="round", joinstyle="round")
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
    # LIDAR of one robot: a faint ray to every return, and the return itself.
    lidar_rays = LineCollection([], colors=LIDAR_COLOR, linewidths=0.5, alpha=0.25)
    ax.add_collection(lidar_rays)
    lidar_dots = ax.scatter(np.zeros(0), np.zeros(0), s=5.0, color=LIDAR_COLOR, linewidths=0)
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
    return _Artists(
        record=record,
        n=n,
        radius_m=radius_m,
        rgba=rgba,
        trail_ticks=trail_ticks,
        lidar_of=lidar_of,
        scans=scans,
        obstacle_patches=obstacle_patches,
        trails=trails,
        margins=margins,
        bodies=bodies,
        headings=headings,
        lidar_rays=lidar_rays,
        lidar_dots=lidar_dots,
        text=text,
        partial=" (partial record)" if record.partial else "",
    )


def _draw_trails(art: _Artists, k: int) -> None:
    """The last trail_ticks ticks in TRAIL_BANDS polylines, alpha rising with recency (one path
    per band instead of one per segment: the same picture, a fraction of the drawing time)."""
    record, n, trail_ticks = art.record, art.n, art.trail_ticks
    lo = max(0, k - trail_ticks)
    edges = np.unique(np.linspace(lo, k, TRAIL_BANDS + 1).round().astype(int))
    polylines: list[np.ndarray] = []
    band_colors: list[tuple[float, float, float, float]] = []
    for a, b in itertools.pairwise(edges.tolist()):
        alpha = max(0.1, 1.0 - (k - b) / trail_ticks)
        for i in range(n):
            xy = record.pose[a : b + 1, i, :2]
            xy = xy[np.isfinite(xy).all(axis=1)]
            if len(xy) >= 2:
                polylines.append(xy)
                r, g, b_ = (float(c) for c in art.rgba[i])
                band_colors.append((r, g, b_, alpha))
    art.trails.set_segments(polylines)
    if polylines:
        art.trails.set_color(band_colors)


def _draw_frame(art: _Artists, k: int) -> None:
    """Move every animated artist to record index ``k``."""
    record, n, radius_m = art.record, art.n, art.radius_m
    pose = record.pose[k]
    _draw_trails(art, k)
    tips = []
    for i in range(n):
        x, y, th = (float(v) for v in pose[i])
        visible = math.isfinite(x) and math.isfinite(y)
        for patch in (art.margins[i], art.bodies[i]):
            patch.set_visible(visible)
            if visible:
                patch.set_center((x, y))
        if visible and math.isfinite(th):
            tips.append([(x, y), (x + radius_m * math.cos(th), y + radius_m * math.sin(th))])
    art.headings.set_segments(tips)
    for j, patch in enumerate(art.obstacle_patches):
        if record.obstacles.shape[1] > j:
            patch.set_center(tuple(record.obstacles[k, j]))
    if art.scans is not None and art.lidar_of is not None:
        hits = art.scans.points_world(k, art.lidar_of)
        art.lidar_dots.set_offsets(hits)
        origin = record.pose[k, art.lidar_of, :2]
        art.lidar_rays.set_segments([np.array([origin, h]) for h in hits])
    xy_now = pose[:, :2]
    if n >= 2:
        d = np.linalg.norm(xy_now[:, None] - xy_now[None, :], axis=-1)
        sep = np.nanmin(d[np.triu_indices(n, 1)])
        sep_text = f"min sep {sep:5.3f} m"
    else:
        sep_text = "min sep  —"
    art.text.set_text(f"t = {float(record.t_s[k]):6.2f} s{art.partial}\n{sep_text}")


def write_animation(
    record: Record,
    path: Path,
    *,
    fps: int = 10,
    lidar_of: int | None = None,
    scans: ScanSource | None = None,
    max_seconds: float | None = None,
    on_frame: Callable[[int, int], None] | None = None,
) -> Path:
    """Write the animation of ``record`` to ``path`` (a ``.gif``, or a run folder: then
    ``path/animation.gif``); returns the file written.

    ``lidar_of``: also draw the LIDAR returns of that robot, taken from ``scans`` (ValueError if
    no such robot, or no ``scans``).
    ``max_seconds`` limits the animation to the first that many simulated seconds.
    ``on_frame(i, n)`` is called after each frame (progress)."""
    path = Path(path)
    if path.is_dir():
        path = path / ANIMATION_FILE
    if not (isinstance(fps, int) and fps > 0):
        raise ValueError(f"fps must be a positive integer, got {fps!r}")
    frames = frame_ticks(record, fps, max_seconds)
    if len(frames) == 0:
        raise ValueError("the record holds no tick: nothing to animate")
    scenario = parse_scenario(record.scenario, source="record header")
    _check_lidar(lidar_of, scans, record.n_robots)

    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI)
    FigureCanvasAgg(fig)
    ax = _axes(fig, record, scenario, lidar_of=lidar_of)
    art = _add_artists(ax, record, scenario, lidar_of=lidar_of, scans=scans)

    path.parent.mkdir(parents=True, exist_ok=True)
    writer = _PaletteGifWriter(fps=fps, animated=art.animated())
    with writer.saving(fig, str(path), DPI):
        for idx, k in enumerate(frames):
            _draw_frame(art, int(k))
            writer.grab_frame()
            if on_frame is not None:
                on_frame(idx + 1, len(frames))
    return path


__all__ = ["ANIMATION_FILE", "ScanSource", "frame_ticks", "write_animation"]

"""The swarm as a rerun recording: one mapping from our messages to rerun entities.

Pure of Zenoh, files and clocks: a :class:`SwarmView` is handed decoded messages (by the live
dashboard node, later by a replay command) and logs them to the ``rerun.RecordingStream`` it was
given; where that stream goes (native viewer, web viewer, ``.rrd``) is the caller's business.

Every temporal log is stamped on two timelines: ``sim_time`` (a duration, seconds from the
message's ``t_s``) and ``tick`` (a sequence, the world tick). Entity paths — part of the test
contract, ``{id}`` is the robot id ``0 … N-1``:

=================================  ===========================================================
``world/arena``                    Boxes2D, the walls (static; only when the scenario has them)
``world/obstacles``                Points2D, static obstacles, radius = obstacle radius (static,
                                   possibly empty)
``world/obstacles/moving``         Points2D, moving obstacles from Truth (only when there are)
``world/goals``                    Points2D, every robot's goal, labelled by id (static)
``world/robots/{id}/pose``         Points2D, one point, radius = robot radius (from Truth)
``world/robots/{id}/heading``      Arrows2D from the centre along θ (from Truth)
``world/robots/{id}/margin``       Points2D, the safety circle, radius r + margin/2: two robots'
                                   circles touch exactly where their pair barrier h = 0
                                   (D = 2r + margin) (radius static, position from Truth)
``world/robots/{id}/trail``        LineStrips2D, the path so far: the last TRAIL_POINTS points,
                                   one every TRAIL_STEP_M of travel
``world/robots/{id}/scan``         Points2D, LIDAR returns in the world frame (world_from_body
                                   with the robot's true pose at the scan's tick)
``world/robots/{id}/estimates``    Points2D, Telemetry.estimates (x_m, y_m, radius_m; mode vision)
``robots/{id}/v_mps``              Scalars, commanded speed; ``robots/{id}/v_max`` its limit
``robots/{id}/omega_radps``        Scalars, commanded turn rate; ``robots/{id}/omega_max`` limit
``robots/{id}/min_h``              Scalars, smallest barrier value (when the agent reports one)
``robots/{id}/z_track``            Scalars ×2 (x, y), the tracking law's z, m/s²
``robots/{id}/z_safe``             Scalars ×2 (x, y), the CBF-QP's z, m/s²
``robots/{id}/qp_us``              Scalars, QP solve time (when a QP ran)
``robots/{id}/control_us``         Scalars, the agent's whole control step
``robots/{id}/qp_status``          Scalars, :class:`swarm.messages.QpStatus` code
``events``                         TextLog: world events, plus collisions the view detects in
                                   Truth (centre distance < 2r); WARN for collisions, watchdog
                                   stops, infeasible QPs, lockstep timeouts and agents that
                                   left (WARN_EVENTS), INFO otherwise
=================================  ===========================================================

Appearance that never changes (colours, radii, series names) is logged once, static, by
:meth:`SwarmView.log_static`; per-message rows carry only what moves. Rows are buffered per
entity and sent as columns (``send_columns``) by :meth:`SwarmView.flush` — one SDK call per
entity and flush instead of one per entity and message — so a caller flushes after a batch of
messages (the live node: 10 times a second with a viewer) and once at the end.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from swarm.geometry import scan_points_world
from swarm.messages import Event, Scan, Telemetry, Truth
from swarm.modes import find_mode
from swarm.scenario import MovingObstacle, Scenario, StaticObstacle, parse_scenario

SIM_TIME = "sim_time"  # timeline: seconds of simulated (or robot) time
TICK = "tick"  # timeline: world tick
TRAIL_POINTS = 500  # points kept per robot trail
TRAIL_STEP_M = 0.02  # a new trail point after this much travel (a parked robot logs nothing)
MAX_BUFFERED_ROWS = 20_000  # rows held before an automatic flush (see SwarmView.flush)
MAX_ROBOT_TABS = 16  # per-robot time-series tabs in the blueprint (the overview shows all)
WARN_EVENTS = frozenset(
    {"collision", "watchdog_stop", "qp_infeasible", "lockstep_timeout", "agent_left"}
)
_PALETTE = np.array(
    [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ],
    dtype=np.uint8,
)
_GREY = (150, 150, 150)
# Draw order in the 2-D view, back to front.
_Z_ARENA, _Z_OBSTACLE, _Z_MARGIN, _Z_TRAIL, _Z_SCAN, _Z_EST, _Z_ROBOT, _Z_GOAL = (
    0.0,
    5.0,
    10.0,
    15.0,
    20.0,
    25.0,
    30.0,
    40.0,
)


def robot_color(robot_id: int) -> tuple[int, int, int]:
    r, g, b = (int(c) for c in _PALETTE[robot_id % len(_PALETTE)])
    return (r, g, b)


class SwarmView:
    """Logs one swarm's messages to one recording stream (see the module doc for the paths)."""

    def __init__(self, scenario: Mapping[str, Any], recording: rr.RecordingStream) -> None:
        self.scenario: Scenario = parse_scenario(scenario, source="dashboard scenario")
        self.rec = recording
        s = self.scenario
        self.n = len(s.robots)
        self.radius_m = s.robot.radius_m
        self.margin_radius_m = s.robot.radius_m + 0.5 * s.robot.safety_margin_m
        self.frames_logged = [0] * self.n  # Truth frames logged, per robot (pose rows)
        self.frames_dropped = 0  # messages refused: wrong shape, unknown robot
        self._trails: list[deque[tuple[float, float]]] = [
            deque(maxlen=TRAIL_POINTS) for _ in range(self.n)
        ]
        self._moving = np.array([isinstance(o, MovingObstacle) for o in s.obstacles], dtype=bool)
        self._contacts: set[tuple[int, int]] = set()
        self._buf = _ColumnBuffer()

    # --- layout --------------------------------------------------------------------------------
    def blueprint(self) -> rrb.Blueprint:
        """The 2-D world beside per-robot time series, with the event log beneath them."""

        def series(i: int, name: str, *topics: str) -> rrb.TimeSeriesView:
            return rrb.TimeSeriesView(
                name=f"robot {i}: {name}",
                origin=f"robots/{i}",
                contents=[f"$origin/{t}" for t in topics],
            )

        every = range(self.n)
        overview = rrb.Vertical(
            rrb.TimeSeriesView(
                name="min h, every robot", contents=[f"robots/{i}/min_h" for i in every]
            ),
            rrb.TimeSeriesView(
                name="v, every robot", contents=[f"robots/{i}/v_mps" for i in every]
            ),
            name="all robots",
        )
        tabs = [
            rrb.Vertical(
                series(i, "v (m/s)", "v_mps", "v_max"),
                series(i, "ω (rad/s)", "omega_radps", "omega_max"),
                series(i, "min h", "min_h"),
                series(i, "z (m/s²)", "z_track", "z_safe"),
                series(i, "compute (µs)", "qp_us", "control_us"),
                series(i, "QP status", "qp_status"),
                name=f"robot {i}",
            )
            for i in range(min(self.n, MAX_ROBOT_TABS))
        ]
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Spatial2DView(name="world", origin="world"),
                rrb.Vertical(
                    rrb.Tabs(overview, *tabs),
                    rrb.TextLogView(name="events", origin="events"),
                    row_shares=[3, 1],
                ),
                column_shares=[3, 2],
            ),
            collapse_panels=True,
        )

    def log_static(self) -> None:
        """Goals, arena, static obstacles, and every entity's fixed appearance."""
        self._log_world_static()
        for i in range(self.n):
            self._log_robot_static(i)
            self._log_series_static(i)

    def _log_world_static(self) -> None:
        """Goals, arena and static obstacles; the look of the moving obstacles."""
        s, rec = self.scenario, self.rec
        ids = list(range(self.n))
        goals = np.array([p.goal_m for p in s.robots], dtype=np.float64)
        rec.log(
            "world/goals",
            rr.Points2D(
                goals,
                radii=max(s.goal.tolerance_m, 0.03),
                colors=[robot_color(i) for i in ids],
                labels=[f"goal {i}" for i in ids],
                draw_order=_Z_GOAL,
            ),
            static=True,
        )
        if s.arena is not None:
            lo, hi = np.asarray(s.arena.min_m), np.asarray(s.arena.max_m)
            rec.log(
                "world/arena",
                rr.Boxes2D(mins=[lo], sizes=[hi - lo], colors=[_GREY], draw_order=_Z_ARENA),
                static=True,
            )
        fixed = [o for o in s.obstacles if isinstance(o, StaticObstacle)]
        rec.log(
            "world/obstacles",
            rr.Points2D(
                np.array([o.center_m for o in fixed], dtype=np.float64).reshape(-1, 2),
                radii=[o.radius_m for o in fixed],
                colors=[_GREY] * len(fixed),
                draw_order=_Z_OBSTACLE,
            ),
            static=True,
        )
        if self._moving.any():
            rec.log(
                "world/obstacles/moving",
                rr.Points2D.from_fields(colors=[(90, 90, 90)], draw_order=_Z_OBSTACLE),
                static=True,
            )

    def _log_robot_static(self, i: int) -> None:
        """The look of robot ``i``'s entities in the world view."""
        rec = self.rec
        color = robot_color(i)
        w = f"world/robots/{i}"
        rec.log(
            f"{w}/pose",
            rr.Points2D.from_fields(
                radii=[self.radius_m],
                colors=[color],
                labels=[str(i)],
                show_labels=True,
                draw_order=_Z_ROBOT,
            ),
            static=True,
        )
        rec.log(
            f"{w}/heading",
            rr.Arrows2D.from_fields(colors=[(20, 20, 20)], radii=[0.01], draw_order=_Z_ROBOT + 1),
            static=True,
        )
        rec.log(
            f"{w}/margin",
            rr.Points2D.from_fields(
                radii=[self.margin_radius_m], colors=[(*color, 60)], draw_order=_Z_MARGIN
            ),
            static=True,
        )
        rec.log(
            f"{w}/trail",
            rr.LineStrips2D.from_fields(colors=[color], radii=[0.01], draw_order=_Z_TRAIL),
            static=True,
        )
        rec.log(
            f"{w}/scan",
            rr.Points2D.from_fields(colors=[(*color, 160)], radii=[0.015], draw_order=_Z_SCAN),
            static=True,
        )
        rec.log(
            f"{w}/estimates",
            rr.Points2D.from_fields(colors=[(*color, 110)], draw_order=_Z_EST),
            static=True,
        )

    def _log_series_static(self, i: int) -> None:
        """The names and colours of robot ``i``'s time series."""
        color = robot_color(i)
        r = f"robots/{i}"
        for topic, names, colors in (
            ("v_mps", "v", [color]),
            ("v_max", "v_max", [_GREY]),
            ("omega_radps", "ω", [color]),
            ("omega_max", "ω_max", [_GREY]),
            ("min_h", "min h", [color]),
            ("z_track", ["z_track x", "z_track y"], [(120, 120, 220), (120, 200, 120)]),
            ("z_safe", ["z_safe x", "z_safe y"], [(30, 30, 180), (30, 140, 30)]),
            ("qp_us", "QP µs", [color]),
            ("control_us", "control µs", [_GREY]),
            ("qp_status", "QP status", [color]),
        ):
            self.rec.log(f"{r}/{topic}", rr.SeriesLines(names=names, colors=colors), static=True)

    # --- messages ------------------------------------------------------------------------------
    def on_truth(self, truth: Truth) -> None:
        n = self.n
        if truth.pose.shape != (n, 3) or truth.velocity.shape != (n, 2):
            self.frames_dropped += 1
            return
        at = (truth.tick, truth.t_s)
        buf = self._buf
        pose = np.array(truth.pose, dtype=np.float64)  # a copy: rows are buffered until flush
        xy = pose[:, :2]
        heading = 2.0 * self.radius_m * np.column_stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])])
        for i in range(n):
            w = f"world/robots/{i}"
            p = xy[i : i + 1]
            buf.add(_POINTS, f"{w}/pose", at, (p, None))
            buf.add(_ARROWS, f"{w}/heading", at, (p, heading[i : i + 1]))
            buf.add(_POINTS, f"{w}/margin", at, (p, None))
            trail = self._trails[i]
            x, y = float(xy[i, 0]), float(xy[i, 1])
            if not trail or math.hypot(x - trail[-1][0], y - trail[-1][1]) >= TRAIL_STEP_M:
                trail.append((x, y))
                buf.add(_STRIPS, f"{w}/trail", at, np.array(trail))
            self.frames_logged[i] += 1
        obstacles = np.array(truth.obstacles, dtype=np.float64)
        if self._moving.any() and len(obstacles) == len(self._moving):
            moving = obstacles[self._moving]
            buf.add(_POINTS, "world/obstacles/moving", at, (moving[:, :2], moving[:, 2]))
        self._note_new_collisions(xy, at)
        self._maybe_flush()

    def _note_new_collisions(self, xy: np.ndarray, at: tuple[int, float]) -> None:
        """A WARN line the first tick a robot pair overlaps (centre distance < 2r)."""
        if self.n < 2:
            return
        d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=-1)
        i_idx, j_idx = np.nonzero(np.triu(d < 2.0 * self.radius_m, k=1))
        contacts = {(int(i), int(j)) for i, j in zip(i_idx, j_idx, strict=True)}
        for i, j in sorted(contacts - self._contacts):
            text = (
                f"collision: robots {i} and {j} overlap (centre distance {d[i, j]:.3f} m < "
                f"{2.0 * self.radius_m:.3f} m)"
            )
            self._buf.add(_TEXT, "events", at, (text, rr.TextLogLevel.WARN))
        self._contacts = contacts

    def on_telemetry(self, tel: Telemetry) -> None:
        i = tel.id
        if not 0 <= i < self.n:
            self.frames_dropped += 1
            return
        rob, buf = self.scenario.robot, self._buf
        at = (tel.tick, tel.t_s)
        r = f"robots/{i}"
        buf.add(_SCALARS, f"{r}/v_mps", at, tel.v_mps)
        buf.add(_SCALARS, f"{r}/v_max", at, rob.v_max_mps)
        buf.add(_SCALARS, f"{r}/omega_radps", at, tel.omega_radps)
        buf.add(_SCALARS, f"{r}/omega_max", at, rob.omega_max_radps)
        if _present(tel.min_h):
            buf.add(_SCALARS, f"{r}/min_h", at, tel.min_h)
        buf.add(_SCALARS, f"{r}/z_track", at, tuple(float(v) for v in tel.z_track))
        buf.add(_SCALARS, f"{r}/z_safe", at, tuple(float(v) for v in tel.z_safe))
        if _present(tel.qp_us):
            buf.add(_SCALARS, f"{r}/qp_us", at, tel.qp_us)
        buf.add(_SCALARS, f"{r}/control_us", at, tel.control_us)
        buf.add(_SCALARS, f"{r}/qp_status", at, float(tel.qp_status))
        if _tracks_robots(tel.mode) or len(tel.estimates):
            est = np.array(tel.estimates, dtype=np.float64).reshape(-1, 3)
            buf.add(_POINTS, f"world/robots/{i}/estimates", at, (est[:, :2], est[:, 2]))
        self._maybe_flush()

    def on_scan(self, robot_id: int, scan: Scan, pose: np.ndarray) -> None:
        """``pose``: the robot's (x_m, y_m, theta_rad) at the scan's tick (from Truth)."""
        if not 0 <= robot_id < self.n or np.shape(pose) != (3,):
            self.frames_dropped += 1
            return
        p_world = scan_points_world(scan.ranges_m, scan, pose=pose)
        at = (scan.tick, scan.t_s)
        self._buf.add(_POINTS, f"world/robots/{robot_id}/scan", at, (p_world, None))
        self._maybe_flush()

    def on_event(self, event: Event) -> None:
        who = "" if event.robot is None else f" robot {event.robot}"
        detail = f": {event.detail}" if event.detail else ""
        level = rr.TextLogLevel.WARN if event.type in WARN_EVENTS else rr.TextLogLevel.INFO
        at = (event.tick, event.t_s)
        self._buf.add(_TEXT, "events", at, (f"{event.type}{who}{detail}", level))
        self._maybe_flush()

    def _maybe_flush(self) -> None:
        if self._buf.rows >= MAX_BUFFERED_ROWS:
            self.flush()

    def flush(self) -> None:
        """Send every buffered row to the recording stream (the caller decides how often:
        rows wait here at most until the next flush, or until MAX_BUFFERED_ROWS are held)."""
        self._buf.send(self.rec)


def _tracks_robots(mode: str) -> bool:
    """Whether telemetry of ``mode`` carries perception's estimates (even when empty, which
    clears the last ones drawn); an unknown mode (another version's) sends what it sends."""
    spec = find_mode(mode)
    return spec is not None and spec.tracks_robots


def _present(value: float | None) -> bool:
    """A reported number (an absent one is None on the wire, NaN when built in Python)."""
    return value is not None and math.isfinite(value)


# Kinds of buffered rows; each entity holds one kind.
_POINTS, _ARROWS, _STRIPS, _SCALARS, _TEXT = "points", "arrows", "strips", "scalars", "text"


class _ColumnBuffer:
    """Rows per entity, sent as one ``send_columns`` chunk per entity.

    One log call costs tens of µs in the SDK; a swarm logs ~16 entities per robot and tick, so
    rows are batched: the recording gets the same rows, in far fewer calls.
    """

    def __init__(self) -> None:
        self._rows: dict[tuple[str, str], tuple[list[int], list[float], list[Any]]] = {}
        self.rows = 0

    def add(self, kind: str, entity: str, at: tuple[int, float], value: Any) -> None:
        held = self._rows.get((kind, entity))
        if held is None:
            held = self._rows[(kind, entity)] = ([], [], [])
        held[0].append(at[0])
        held[1].append(at[1])
        held[2].append(value)
        self.rows += 1

    def send(self, rec: rr.RecordingStream) -> None:
        for (kind, entity), (ticks, times_s, values) in self._rows.items():
            indexes = [
                rr.TimeColumn(SIM_TIME, duration=np.asarray(times_s, dtype=np.float64)),
                rr.TimeColumn(TICK, sequence=np.asarray(ticks, dtype=np.int64)),
            ]
            rec.send_columns(entity, indexes=indexes, columns=_columns(kind, values))
        self._rows.clear()
        self.rows = 0


def _columns(kind: str, values: list[Any]) -> Any:
    """The component columns of one entity's rows (see :meth:`SwarmView.on_truth` & co)."""
    if kind == _SCALARS:
        a = np.asarray(values, dtype=np.float64)
        width = 1 if a.ndim == 1 else a.shape[1]
        return rr.Scalars.columns(scalars=a.reshape(-1)).partition(np.full(len(a), width))
    if kind == _POINTS:
        lengths = [len(p) for p, _ in values]
        positions = np.concatenate([p for p, _ in values]).reshape(-1, 2)
        radii = None
        if values[0][1] is not None:
            radii = np.concatenate([r for _, r in values])
        return rr.Points2D.columns(positions=positions, radii=radii).partition(lengths)
    if kind == _ARROWS:
        origins = np.concatenate([o for o, _ in values])
        vectors = np.concatenate([v for _, v in values])
        return rr.Arrows2D.columns(origins=origins, vectors=vectors)
    if kind == _STRIPS:
        return rr.LineStrips2D.columns(strips=values)
    if kind == _TEXT:
        return rr.TextLog.columns(text=[t for t, _ in values], level=[lv for _, lv in values])
    raise ValueError(f"unknown row kind {kind!r}")  # pragma: no cover - a programming error


__all__ = [
    "SIM_TIME",
    "TICK",
    "SwarmView",
    "robot_color",
]

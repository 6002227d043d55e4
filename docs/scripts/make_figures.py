"""Make the figures of the theory pages from real runs of the project.

    .venv/bin/python docs/scripts/make_figures.py            # all of them, ~1–2 min
    .venv/bin/python docs/scripts/make_figures.py deadlock   # one of them

Every figure is drawn from a closed-loop run of the project's own code — whole scenarios run
by ``swarm.app.runner.run_inprocess`` (the same world, codecs and controllers as ``swarm run``),
or the controller stepped directly by ``docs/scripts/experiments.py`` — and written to
``docs/img/theory/``. The numbers quoted beside the figures come from the same runs (printed
by this script) and the claims they illustrate are checked by ``tests/integration/test_docs.py``.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

# docs/scripts is on sys.path when this runs as a script
import experiments as ex
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Circle

from agent.build import build_controller
from agent.control.barriers import gain_roots
from agent.control.perception import initial_state as perception_initial_state
from agent.control.perception import predict_discs, update
from swarm.config.perception import PerceptionConfig
from swarm.geometry import scan_points_world
from swarm.record import Record
from swarm.scenario import Scenario, load_scenario
from world.sim import WorldModel, WorldState

OUT = Path(__file__).resolve().parents[1] / "img" / "theory"
DPI = 110
COLORS = [f"C{i}" for i in range(10)]  # matplotlib's default colour cycle


def _save(fig: plt.Figure, name: str) -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"{name}.png"
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    print(f"wrote {path}")


def _run(scenario: Scenario | str) -> tuple[Scenario, Record, dict]:
    with tempfile.TemporaryDirectory() as tmp:
        return ex.run_scenario(scenario, Path(tmp))


def _draw_paths(ax: Axes, scenario: Scenario, record: Record, *, title: str) -> None:
    r = scenario.robot.radius_m
    for i in range(record.pose.shape[1]):
        color = COLORS[i % len(COLORS)]
        xy = record.pose[:, i, :2]
        ax.plot(xy[:, 0], xy[:, 1], color=color, lw=1.2)
        ax.plot(*xy[0], "o", color=color, ms=4)
        ax.add_patch(Circle(tuple(xy[-1]), r, fill=False, color=color, lw=1.2))
        ax.plot(*scenario.robots[i].goal_m, "x", color=color, ms=6)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)


# ------------------------------------------------------------------------------------------


def fig_unicycle() -> None:
    """The first seconds of `tracking`: the robot turns in place before it drives."""
    scenario, record, _ = _run("tracking")
    t = record.t_s
    keep = t <= 2.0
    v, w = record.cmd[keep, 0, 0], record.cmd[keep, 0, 1]
    theta = record.pose[keep, 0, 2]
    goal = scenario.robots[0].goal_m
    fig, (a, b) = plt.subplots(1, 2, figsize=(8.5, 3.0))
    a.plot(t[keep], v, label="v (m/s)")
    a.plot(t[keep], w, label="ω (rad/s)")
    a.axhline(scenario.robot.v_max_mps, color="C0", ls=":", lw=0.8)
    a.set_xlabel("t (s)")
    a.axhline(scenario.robot.omega_max_radps, color="C1", ls=":", lw=0.8)
    a.set_title("commands of the first 2 s (dotted: v_max, ω_max)", fontsize=9)
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    b.plot(t[keep], theta, label="heading θ")
    b.axhline(math.atan2(goal[1], goal[0]), color="k", ls="--", lw=0.8, label="bearing of goal")
    b.set_xlabel("t (s)")
    b.set_ylabel("rad")
    b.set_title("heading", fontsize=9)
    b.legend(fontsize=8)
    b.grid(alpha=0.3)
    _save(fig, "unicycle_start")
    print(f"  unicycle: max |ω| {np.abs(record.cmd[:, 0, 1]).max():.3f} rad/s")


def fig_tracking() -> None:
    scenario, record, summary = _run("tracking")
    trajectory = build_controller(scenario, 0).trajectory
    t = record.t_s
    ref = np.array([trajectory.sample(float(s))[0] for s in t])
    err = np.linalg.norm(ref - record.pose[:, 0, :2], axis=1)
    fig, (a, b) = plt.subplots(1, 2, figsize=(8.5, 3.2))
    a.plot(ref[:, 0], ref[:, 1], "k--", lw=1, label="reference p_d")
    a.plot(record.pose[:, 0, 0], record.pose[:, 0, 1], lw=1.5, label="robot p")
    a.set_aspect("equal")
    a.set_xlabel("x (m)")
    a.set_ylabel("y (m)")
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    a.set_title("scenario tracking", fontsize=9)
    b.plot(t, err * 100)
    b.set_xlabel("t (s)")
    b.set_ylabel("‖p_d − p‖ (cm)")
    b.set_title("tracking error", fontsize=9)
    b.grid(alpha=0.3)
    _save(fig, "tracking")
    final = float(np.linalg.norm(record.pose[-1, 0, :2] - np.array(scenario.robots[0].goal_m)))
    print(
        f"  tracking: max error {err.max() * 100:.1f} cm, final {final * 1000:.1f} mm, "
        f"time to goal {summary['time_to_goal_s']}, reference duration {trajectory.duration_s:.2f}"
    )


def fig_initial_condition() -> None:
    base = load_scenario("headon")
    cfg = base.control
    _, lam_max = gain_roots(cfg.k1_per_s, cfg.k2_per_s2)
    cruise = ex.BARRIER_SPEED_FRACTION * base.robot.v_max_mps
    dist = 2 * base.robot.radius_m + base.robot.safety_margin_m
    d_star = ex.critical_gap_m(closing_speed_mps=2 * cruise, distance_m=dist, lam_per_s=lam_max)
    fig, (a, b) = plt.subplots(1, 2, figsize=(9.0, 3.4))
    bare = replace(cfg, contact_guard=False)  # the CBF-QP alone: what the condition predicts
    for k, gap in enumerate((0.5, 0.6, 0.75, 0.9)):
        run = ex.head_on_approach(gap_m=gap, config=bare)
        guarded = ex.head_on_approach(gap_m=gap)  # the default controller, contact guard on
        guarded_gap = np.linalg.norm(guarded.pose[:, 0, :2] - guarded.pose[:, 1, :2], axis=1)
        pred = ex.boundary_solution(
            run.t_s, h0=run.h0, hdot0=run.hdot0, k1_per_s=cfg.k1_per_s, k2_per_s2=cfg.k2_per_s2
        )
        ok = run.hdot0 + lam_max * run.h0 >= 0
        label = f"d(0) = {gap} m ({'meets' if ok else 'violates'})"
        a.plot(run.t_s, run.h, color=COLORS[k], label=label)
        a.plot(run.t_s, pred, color=COLORS[k], ls="--", lw=0.8)
        gap_t = np.linalg.norm(run.pose[:, 0, :2] - run.pose[:, 1, :2], axis=1)
        b.plot(run.t_s, gap_t, color=COLORS[k], label=f"d(0) = {gap} m")
        print(
            f"  initial condition: gap {gap}: ḣ0 + λmax h0 = {run.hdot0 + lam_max * run.h0:+.3f},"
            f" min h {run.h.min():+.4f} m² (boundary ODE {pred.min():+.4f}),"
            f" min distance {gap_t.min():.3f} m; with the contact guard min h"
            f" {guarded.h.min():+.4f} m², min distance {guarded_gap.min():.3f} m"
        )
    a.axhline(0.0, color="k", lw=0.8)
    a.set_ylim(-0.08, 0.5)
    a.set_xlabel("t (s)")
    a.set_ylabel("h (m²)")
    a.set_title("h(t): closed loop (solid), boundary of the condition (dashed)", fontsize=9)
    a.legend(fontsize=7)
    a.grid(alpha=0.3)
    b.axhline(dist, color="k", ls="--", lw=0.8)
    b.axhline(2 * base.robot.radius_m, color="r", ls=":", lw=1.0)
    b.text(5.5, dist + 0.01, "D = 2r + margin", fontsize=7)
    b.text(5.5, 2 * base.robot.radius_m - 0.03, "contact 2r", fontsize=7, color="r")
    b.set_xlabel("t (s)")
    b.set_ylabel("centre distance (m)")
    b.set_title(f"closing at 2 × {cruise:.3f} m/s; critical d* = {d_star:.3f} m", fontsize=9)
    b.grid(alpha=0.3)
    _save(fig, "initial_condition")


def fig_barrier_circle() -> None:
    scenario, record, summary = _run("circle")
    cfg = scenario.control
    lam_min, lam_max = gain_roots(cfg.k1_per_s, cfg.k2_per_s2)
    series = ex.pair_series(record, scenario)
    k, p = np.unravel_index(np.argmin(series.h), series.h.shape)
    t = series.t_s
    h, hd = series.h[:, p], series.hdot[:, p]
    fig, (a, b) = plt.subplots(1, 2, figsize=(9.0, 3.2))
    a.plot(t, series.h.min(axis=1), color="k")
    a.axhline(0.0, color="r", lw=0.8)
    a.set_xlabel("t (s)")
    a.set_ylabel("min over pairs of h (m²)")
    a.set_title("circle, 5 robots: the smallest barrier value", fontsize=9)
    a.grid(alpha=0.3)
    a.set_ylim(-0.2, 2.0)
    i, j = series.pairs[p]
    b.plot(t, h, label="h")
    b.plot(t, hd + lam_min * h, label=rf"$\dot h + {lam_min:g}\,h$")
    b.plot(t, hd + lam_max * h, label=rf"$\dot h + {lam_max:g}\,h$")
    b.axhline(0.0, color="r", lw=0.8)
    b.set_xlim(max(0.0, t[k] - 8), min(t[-1], t[k] + 6))
    b.set_ylim(-0.3, 1.5)
    b.set_xlabel("t (s)")
    b.set_title(f"pair ({i}, {j}) around its closest approach", fontsize=9)
    b.legend(fontsize=8)
    b.grid(alpha=0.3)
    _save(fig, "barrier_circle")
    m1 = ex.psi_margin(series, lam_per_s=lam_max, other_per_s=lam_min).min()
    m2 = ex.psi_margin(series, lam_per_s=lam_min, other_per_s=lam_max).min()
    print(
        f"  circle: min h {series.h.min():.4f} m² (pair {series.pairs[p]}, t = {t[k]:.2f} s), "
        f"min separation {summary['min_separation_m']:.3f} m, ψ margins {m1:.2e} {m2:.2e}"
    )


def fig_deadlock() -> None:
    off = ex.KEEP_RIGHT_OFF_MPS2
    cases = [
        ("headon", {"keep_right_accel_mps2": off, "q_tangent": 1.0, "q_normal": 1.0}, "Q = I"),
        ("headon", {"keep_right_accel_mps2": off}, "Q = diag(10, 1)"),
        ("headon", {}, "Q = diag(10, 1) + keep-right"),
        ("circle", {"keep_right_accel_mps2": off, "q_tangent": 1.0, "q_normal": 1.0}, "Q = I"),
        ("circle", {"keep_right_accel_mps2": off}, "Q = diag(10, 1)"),
        ("circle", {}, "Q = diag(10, 1) + keep-right"),
    ]
    fig, axes = plt.subplots(2, 3, figsize=(10.5, 7.0))
    for ax, (name, control, label) in zip(axes.flat, cases, strict=True):
        scenario = load_scenario(name)
        if control:
            scenario = ex.with_fields(ex.with_control(scenario, **control), duration_s=40.0)
        scenario, record, s = _run(scenario)
        verdict = f"{s['deadlocks']} deadlocked" if s["deadlocks"] else f"{s['reached']} reached"
        _draw_paths(ax, scenario, record, title=f"{name}: {label}\n{verdict}")
        y_max = float(np.abs(record.pose[:, :, 1]).max()) if name == "headon" else float("nan")
        print(
            f"  deadlock: {name} {label}: reached {s['reached']}, deadlocks {s['deadlocks']}, "
            f"min separation {s['min_separation_m']:.3f} m, makespan {s['makespan_s']}, "
            f"headon max |y| {y_max:.3g} m, robot 0 final y {record.pose[-1, 0, 1]:+.3f}"
        )
        if name == "headon":
            ax.set_ylim(-1.0, 1.0)
    _save(fig, "deadlock")


def fig_limits() -> None:
    scenario, record, _ = _run("circle")
    rob = scenario.robot
    v, w = record.cmd[:, :, 0], record.cmd[:, :, 1]
    lateral = v * w
    fig, (a, b) = plt.subplots(1, 2, figsize=(9.0, 3.3))
    vv = np.linspace(-rob.v_max_mps, rob.v_max_mps, 3)
    a.plot(vv, np.abs(vv) * rob.omega_max_radps, "k--", lw=0.8, label="±|v| ω_max")
    a.plot(vv, -np.abs(vv) * rob.omega_max_radps, "k--", lw=0.8)
    a.axvline(rob.v_max_mps, color="k", ls=":", lw=0.8)
    a.axvline(-rob.v_max_mps, color="k", ls=":", lw=0.8)
    a.scatter(v.ravel(), lateral.ravel(), s=2, alpha=0.4)
    a.set_xlabel("v (m/s)")
    a.set_ylabel("lateral acceleration v·ω (m/s²)")
    a.set_title("circle: every commanded (v, v·ω), all robots and ticks", fontsize=9)
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    for i in range(v.shape[1]):
        b.plot(record.t_s, w[:, i], lw=0.8, color=COLORS[i])
    b.axhline(rob.omega_max_radps, color="k", ls=":", lw=0.8)
    b.axhline(-rob.omega_max_radps, color="k", ls=":", lw=0.8)
    b.set_xlabel("t (s)")
    b.set_ylabel("ω (rad/s)")
    b.set_title("turn rates against ±ω_max", fontsize=9)
    b.grid(alpha=0.3)
    _save(fig, "limits")
    print(
        f"  limits: max |v| {np.nanmax(np.abs(v)):.3f}, max |ω| {np.nanmax(np.abs(w)):.3f}, "
        f"max |v ω| {np.nanmax(np.abs(lateral)):.3f}"
    )


def fig_vision() -> None:
    """Robot 0 of `vision` at t = 10 s: its scan, what perception made of it, its barriers."""
    base = load_scenario("vision")
    scenario, record, _ = _run(ex.with_fields(base, duration_s=10.0))
    world = WorldModel(scenario)
    config = PerceptionConfig(robot_radius_m=scenario.robot.radius_m)
    rng = np.random.default_rng(1)
    state = perception_initial_state()
    ticks_per_scan = round(scenario.timing.control_hz / scenario.timing.lidar_hz)
    last = len(record.t_s) - 1
    scan = odom = None
    for k in range(last - 10 * ticks_per_scan, last + 1, ticks_per_scan):
        ws = WorldState(
            tick=int(record.tick[k]),
            t_s=float(record.t_s[k]),
            pose=record.pose[k],
            velocity=record.applied[k - 1] if k else np.zeros((world.n_robots, 2)),
        )
        scan = world.scans(ws, rng)[0]
        odom = world.odom(ws, 0)
        state, _ = update(state, scan, odom, config)
    assert scan is not None and odom is not None
    pts = scan_points_world(scan.ranges_m, scan, pose=(odom.x_m, odom.y_m, odom.theta_rad))
    discs = predict_discs(
        state,
        odom.t_s,
        ego_radius_m=scenario.robot.radius_m,
        safety_margin_m=scenario.robot.safety_margin_m,
        config=config,
    )
    r = scenario.robot.radius_m
    fig, ax = plt.subplots(figsize=(5.6, 5.0))
    pose = record.pose[last]
    for i in range(pose.shape[0]):
        ax.add_patch(Circle(tuple(pose[i, :2]), r, fill=False, color="0.6", lw=1.0))
    ax.add_patch(Circle(tuple(pose[0, :2]), r, color="C0", alpha=0.4))
    ax.scatter(pts[:, 0], pts[:, 1], s=4, color="k", label="scan returns (robot 0)")
    for j, d in enumerate(discs):
        ax.plot(d.x_m, d.y_m, "+", color="C3", ms=9, label="track estimate" if j == 0 else None)
        ax.add_patch(
            Circle(
                (d.x_m, d.y_m),
                d.distance_m,
                fill=False,
                ls="--",
                color="C3",
                lw=0.8,
                label="barrier distance D (inflated)" if j == 0 else None,
            )
        )
        ax.annotate(
            "",
            xy=(d.x_m + d.vx_mps * 2, d.y_m + d.vy_mps * 2),
            xytext=(d.x_m, d.y_m),
            arrowprops={"arrowstyle": "->", "color": "C3"},
        )
    ax.set_aspect("equal")
    ax.set_xlim(-2.2, 2.2)
    ax.set_ylim(-2.2, 2.2)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"vision: robot 0 (filled) at t = {record.t_s[last]:.1f} s", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    _save(fig, "vision")
    true = pose[1:, :2]
    errs = [float(np.min(np.linalg.norm(true - (d.x_m, d.y_m), axis=1))) for d in discs]
    base_d = 2 * r + scenario.robot.safety_margin_m
    print(
        f"  vision: {len(discs)} tracks, centre errors {np.round(errs, 3)} m, inflation "
        f"{np.round([d.distance_m - base_d for d in discs], 3)} m"
    )


def fig_brake() -> None:
    fig, (a, b) = plt.subplots(1, 2, figsize=(9.0, 3.3))
    for name, color in (("brake", "C0"), ("brake_approach", "C1")):
        scenario, record, summary = _run(name)
        obstacle = scenario.obstacles[0]
        surface = (
            np.linalg.norm(record.pose[:, 0, :2] - record.obstacles[:, 0, :], axis=1)
            - obstacle.radius_m
        )
        a.plot(record.t_s, surface, color=color, label=name)
        b.plot(record.t_s, record.cmd[:, 0, 0], color=color, label=name)
        print(
            f"  brake: {name}: min centre-to-surface {surface.min():.3f} m, min v "
            f"{np.nanmin(record.cmd[:, 0, 0]):+.3f} m/s, reached {summary['reached']}, "
            f"time to goal {summary['time_to_goal_s']}"
        )
    rob = scenario.robot
    a.axhline(rob.radius_m + rob.safety_margin_m, color="k", ls="--", lw=0.8)
    a.axhline(rob.radius_m, color="r", ls=":", lw=1.0)
    a.text(0.5, rob.radius_m + rob.safety_margin_m + 0.03, "r + margin", fontsize=7)
    a.text(0.5, rob.radius_m - 0.08, "contact r", fontsize=7, color="r")
    a.set_ylim(0.0, 1.5)
    a.set_xlabel("t (s)")
    a.set_ylabel("robot centre to obstacle surface (m)")
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    b.axhline(0.0, color="k", lw=0.8)
    b.set_xlabel("t (s)")
    b.set_ylabel("v (m/s)")
    b.set_title("forward speed commanded", fontsize=9)
    b.legend(fontsize=8)
    b.grid(alpha=0.3)
    _save(fig, "brake")


FIGURES: dict[str, Callable[[], None]] = {
    "unicycle": fig_unicycle,
    "tracking": fig_tracking,
    "initial_condition": fig_initial_condition,
    "barrier_circle": fig_barrier_circle,
    "deadlock": fig_deadlock,
    "limits": fig_limits,
    "vision": fig_vision,
    "brake": fig_brake,
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("figures", nargs="*", help=f"some of {list(FIGURES)} (default: all)")
    args = parser.parse_args(argv)
    unknown = [name for name in args.figures if name not in FIGURES]
    if unknown:
        parser.error(f"unknown figures {unknown}; choose from {list(FIGURES)}")
    for name in args.figures or FIGURES:
        FIGURES[name]()
    return 0


if __name__ == "__main__":
    sys.exit(main())

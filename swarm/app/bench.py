"""Benchmarks (``swarm bench ...``): JSON out, medians and tails measured in one run.

Benchmarks, not tests: this machine is shared and noisy, so targets are checked here, on
percentiles of many samples, and reported — never asserted in a timed unit test.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from agent.build import build_controller
from agent.control.controller import Controller, Observation
from swarm.messages import Odom, Peer
from swarm.scenario import load_scenario


def percentiles_us(samples_ns: list[int]) -> dict[str, float]:
    a = np.asarray(samples_ns, dtype=np.float64) * 1e-3
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99))}


def _time_calls(fn: Callable[[], object], *, samples: int, warmup: int) -> list[int]:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(samples):
        t0 = time.perf_counter_ns()
        fn()
        out.append(time.perf_counter_ns() - t0)
    return out


def crossing_observation(*, neighbours: int, t_s: float = 9.0) -> Observation:
    """Robot 0 of the 5-robot circle 1 m from the centre, ``neighbours`` others converging on
    it: every barrier row is live and the keep-right rule is active."""
    rho, speed = 1.0, 0.176
    peers = []
    for i in range(1, neighbours + 1):
        a = 2.0 * math.pi * i / (neighbours + 1)
        peers.append(
            Peer(
                t_s=t_s - 0.02,
                tick=449,
                id=i,
                x_m=rho * math.cos(a),
                y_m=rho * math.sin(a),
                vx_mps=-speed * math.cos(a),
                vy_mps=-speed * math.sin(a),
                ax_mps2=0.0,
                ay_mps2=0.0,
                radius_m=0.15,
            )
        )
    odom = Odom(
        t_s=t_s, tick=450, x_m=rho, y_m=0.0, theta_rad=math.pi, v_mps=speed, omega_radps=0.0
    )
    return Observation(odom=odom, peers=peers)


def parked_observation(controller: Controller, *, neighbours: int) -> Observation:
    """The robot at rest on its goal after its reference has ended, ``neighbours`` others
    standing 1 m around it: the tick most robots of a finished swarm spend their time in."""
    gx, gy = controller.trajectory.goal_m
    t_s = controller.trajectory.end_s + 5.0
    tick = round(t_s / controller.dt_s)
    peers = [
        Peer(
            t_s=t_s - controller.dt_s,
            tick=tick - 1,
            id=i,
            x_m=gx + math.cos(i),
            y_m=gy + math.sin(i),
            vx_mps=0.0,
            vy_mps=0.0,
            ax_mps2=0.0,
            ay_mps2=0.0,
            radius_m=0.15,
        )
        for i in range(1, neighbours + 1)
    ]
    odom = Odom(t_s=t_s, tick=tick, x_m=gx, y_m=gy, theta_rad=0.3, v_mps=0.0, omega_radps=0.0)
    return Observation(odom=odom, peers=peers)


def naive_lab_step(controller: Controller, obs: Observation) -> tuple[float, float]:
    """The usual lab solution of the same step: an Opti problem built from scratch and solved
    with ipopt every tick (same cost, same rows). A reference for the benchmark only."""
    cfg = controller.config
    odom = obs.odom
    th, v = odom.theta_rad, odom.v_mps
    c, s = math.cos(th), math.sin(th)
    p = np.array([odom.x_m, odom.y_m])
    vw = np.array([v * c, v * s])
    p_d, v_d, a_d = controller.trajectory.sample(odom.t_s)
    g = controller.gains
    z_track = np.array(a_d) + g.kd_per_s * (np.array(v_d) - vw) + g.kp_per_s2 * (np.array(p_d) - p)
    R = np.array([[c, -s], [s, c]])
    Q = R @ np.diag([cfg.q_tangent, cfg.q_normal]) @ R.T
    opti = ca.Opti()
    z = opti.variable(2)
    e = z - z_track
    opti.minimize(ca.mtimes([e.T, Q, e]))
    for q in obs.peers:
        po = np.array([q.x_m, q.y_m])
        vo = np.array([q.vx_mps, q.vy_mps])
        d, dd = p - po, vw - vo
        dist = controller.robot.radius_m + q.radius_m + controller.robot.safety_margin_m
        h = d @ d - dist**2
        hdot = 2 * d @ dd
        hddot = 2 * dd @ dd + 2 * ca.mtimes(d.reshape(1, 2), z)
        opti.subject_to(hddot + cfg.k1_per_s * hdot + cfg.k2_per_s2 * h >= 0)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
    sol = opti.solve()
    zs = np.asarray(sol.value(z)).ravel()
    return float(v + (c * zs[0] + s * zs[1]) * controller.dt_s), float((-s * zs[0] + c * zs[1]) / v)


def bench_control(
    *, samples: int = 5000, naive_samples: int = 200, neighbours: int = 4
) -> dict[str, Any]:
    """Per-agent control step (tracking + CBF-QP, ``neighbours`` neighbours) and its QP call."""
    scenario = load_scenario("circle")
    controller = build_controller(scenario, 0)
    state = controller.initial_state()
    obs = crossing_observation(neighbours=neighbours)
    step_ns = _time_calls(lambda: controller.step(state, obs), samples=samples, warmup=500)
    qp_us = [controller.step(state, obs)[2].qp_us for _ in range(samples)]
    parked = parked_observation(controller, neighbours=neighbours)
    parked_ns = _time_calls(lambda: controller.step(state, parked), samples=samples, warmup=500)
    naive_ns = _time_calls(lambda: naive_lab_step(controller, obs), samples=naive_samples, warmup=5)
    step = percentiles_us(step_ns)
    naive = percentiles_us(naive_ns)
    qp = {"p50": float(np.percentile(qp_us, 50)), "p99": float(np.percentile(qp_us, 99))}
    return {
        "benchmark": "control",
        "neighbours": neighbours,
        "samples": samples,
        "naive_samples": naive_samples,
        "control_step_us": step,
        "qp_solve_us": qp,
        "parked_step_us": percentiles_us(parked_ns),  # at rest on the goal, neighbours clear
        "naive_step_us": naive,
        "ratio": naive["p50"] / step["p50"],
        "qp_plugin": "daqp",
        "targets": {"control_step_p50_us": 100.0, "qp_p50_us": 60.0, "ratio_min": 50.0},
        "met": bool(
            step["p50"] <= 100.0 and qp["p50"] <= 60.0 and naive["p50"] / step["p50"] >= 50.0
        ),
    }


def bench_perception(*, samples: int = 2000, robots_in_view: int = 10) -> dict[str, Any]:
    """Scan-to-command: one vision-mode control step that folds in a fresh 360-beam scan with
    ``robots_in_view`` other robots around the sensor (perception update + prediction + QP)."""
    from world.sim import WorldModel, WorldState

    scenario = load_scenario("vision", n=robots_in_view + 1)
    world = WorldModel(scenario)
    st0 = world.initial_state()
    # Robot 0 at the centre of a 1.5 m ring of the others: every one of them in view.
    pose = st0.pose.copy()
    ang = np.linspace(0.0, 2.0 * np.pi, robots_in_view, endpoint=False)
    pose[1:, 0], pose[1:, 1] = 1.5 * np.cos(ang), 1.5 * np.sin(ang)
    pose[0] = (0.0, 0.0, 0.0)
    vel = np.zeros((len(pose), 2))  # the ring stands; robot 0 drives at 0.15 m/s
    vel[0, 0] = 0.15
    rng = np.random.default_rng(0)
    controller = build_controller(scenario, 0)
    state = controller.initial_state()
    timings: list[int] = []
    statuses: dict[str, int] = {}
    for k in range(samples + 50):
        st = WorldState(tick=k, t_s=k * 0.1, pose=pose, velocity=vel)
        scan = world.scans(st, rng)[0]
        obs = Observation(odom=world.odom(st, 0), scan=scan)
        t0 = time.perf_counter_ns()
        _, state, diag = controller.step(state, obs)
        if k >= 50:
            timings.append(time.perf_counter_ns() - t0)
            statuses[diag.qp_status.name] = statuses.get(diag.qp_status.name, 0) + 1
    tracks = len(state.perception.tracks)
    step = percentiles_us(timings)
    return {
        "benchmark": "perception",
        "robots_in_view": robots_in_view,
        "tracks": tracks,
        "beams": scenario.lidar.beams,
        "samples": samples,
        "scan_to_command_us": step,
        "qp_status": statuses,
        "targets": {"scan_to_command_p50_us": 300.0},
        "met": bool(step["p50"] <= 300.0),
    }


def random_scenario_table(
    *, n: int, mode: str = "state", seed: int = 0, area_per_robot_m2: float = 2.25
) -> dict[str, Any]:
    """A scenario table with ``n`` robots drawn in a square sized for a constant density
    (``area_per_robot_m2``; the default puts ~17 others inside a 3.5 m LIDAR range)."""
    half = 0.5 * math.sqrt(n * area_per_robot_m2)
    return {
        "name": f"random{n}",
        "mode": mode,
        "duration_s": 60.0,
        "seed": seed,
        "layout": {
            "kind": "random",
            "n": n,
            "area_min_m": [-half, -half],
            "area_max_m": [half, half],
            "min_spacing_m": 0.8,
        },
    }


def bench_world(
    *, sizes: tuple[int, ...] = (10, 50, 100, 200), ticks: int = 250
) -> list[dict[str, Any]]:
    """One world tick for N robots: dynamics, odometry encoded for every robot and, on LIDAR
    ticks (10 Hz of 50 Hz), a 360-beam scan per robot cast against every robot encoded too.

    ``tick_us`` is the mean over ``ticks`` consecutive ticks (LIDAR cost amortized the way the
    world pays it); ``realtime_factor`` = control period / tick_us.
    """
    from swarm.scenario import parse_scenario
    from world.sim import WorldModel

    rows = []
    for n in sizes:
        scenario = parse_scenario(random_scenario_table(n=n), source=f"bench world N={n}")
        world = WorldModel(scenario)
        rng = np.random.default_rng(0)
        state = world.initial_state()
        # Every robot driving a gentle arc: poses change, so no tick repeats the previous one.
        commands = np.column_stack((np.full(n, 0.15), np.linspace(-0.5, 0.5, n)))
        per_tick: list[int] = []
        lidar: list[int] = []
        for _ in range(ticks + 10):
            t0 = time.perf_counter_ns()
            state = world.step(state, commands)
            for i in range(n):
                world.odom(state, i).encode()
            t1 = time.perf_counter_ns()
            if world.is_lidar_tick(state.tick):
                for scan in world.scans(state, rng):
                    scan.encode()
                lidar.append(time.perf_counter_ns() - t1)
            per_tick.append(time.perf_counter_ns() - t0)
        per_tick, lidar = per_tick[10:], lidar[2:]
        tick_us = float(np.mean(per_tick)) * 1e-3
        period_us = 1e6 / scenario.timing.control_hz
        rows.append(
            {
                "robots": n,
                "tick_us": round(tick_us, 1),
                "tick_p50_us": percentiles_us(per_tick)["p50"],
                "lidar_tick_us": round(float(np.mean(lidar)) * 1e-3, 1),
                "realtime_factor": round(period_us / tick_us, 2),
                "beams": scenario.lidar.beams,
            }
        )
    return rows


def crossing_table(*, per_stream: int = 3, spacing_m: float = 0.8) -> dict[str, Any]:
    """Two perpendicular streams of robots crossing through the origin (east- and northbound)."""
    offsets = [spacing_m * (i - (per_stream - 1) / 2) for i in range(per_stream)]
    robots = [
        {"start": {"x_m": -3.0, "y_m": o, "theta_rad": 0.0}, "goal": {"x_m": 3.0, "y_m": o}}
        for o in offsets
    ] + [
        {
            "start": {"x_m": o, "y_m": -3.0, "theta_rad": math.pi / 2},
            "goal": {"x_m": o, "y_m": 3.0},
        }
        for o in offsets
    ]
    return {
        "name": f"crossing{2 * per_stream}",
        "mode": "state",
        "duration_s": 90.0,
        "seed": 0,
        "layout": {"kind": "explicit"},
        "robots": robots,
    }


def quality_suite(*, quick: bool = False) -> list[tuple[str, dict[str, Any] | str, bool]]:
    """(label, scenario table or shipped name, peers needed) of the quality benchmark: exact
    circles of 2–20 robots (offset 0), random start/goal sets from seeds, a crossing, the
    head-on swap, and the vision scenarios (mode vision only: the baselines read peers)."""
    from swarm.app.loadbench import circle_table

    sizes = (2, 5) if quick else (2, 3, 4, 6, 8, 12, 16, 20)
    seeds = (0,) if quick else (0, 1, 2, 3)
    suite: list[tuple[str, dict[str, Any] | str, bool]] = [
        (f"circle{n}", circle_table(n=n, seconds=90.0), True) for n in sizes
    ]
    suite += [
        (f"random8-seed{s}", {**random_scenario_table(n=8, seed=s), "name": f"random8s{s}"}, True)
        for s in seeds
    ]
    suite += [("crossing6", crossing_table(), True), ("headon", "headon", True)]
    suite += [("vision", "vision", False)] + ([] if quick else [("vision8", "vision8", False)])
    return suite


def bench_quality(
    *,
    modes: tuple[str, ...] = ("state", "robotarium", "orca"),
    quick: bool = False,
    only: list[str] | None = None,
    control: dict[str, Any] | None = None,
    on_progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Every scenario (or those labelled in ``only``) of :func:`quality_suite` with every
    controller (in-process, lockstep: the same trajectories as over Zenoh), summarized as the
    run summary does. ``control`` overrides mode state's ``[control]`` fields."""
    import tempfile
    from pathlib import Path

    from swarm.modes import MODE_NAMES
    from swarm.scenario import parse_scenario

    unknown = [m for m in modes if m not in MODE_NAMES]
    if unknown:
        raise ValueError(f"unknown controller mode(s) {unknown} (available: {MODE_NAMES})")
    control = checked_control(control)
    suite = quality_suite(quick=quick)
    if only is not None:
        labels = {label for label, _, _ in suite}
        missing = sorted(set(only) - labels)
        if missing:
            raise ValueError(f"no suite entry {missing} (the suite: {sorted(labels)})")
        suite = [entry for entry in suite if entry[0] in only]
    rows = []
    with tempfile.TemporaryDirectory(prefix="swarm-quality-") as tmp:
        for label, source, peers in suite:
            for mode in modes if peers else ("vision",):
                if isinstance(source, str):
                    scenario = load_scenario(source, mode=mode)
                else:
                    scenario = parse_scenario({**source, "mode": mode}, source=label)
                scenario = _with_control(scenario, control)
                row = _quality_row(label, scenario, Path(tmp) / f"{label}-{mode}")
                rows.append(row)
                if on_progress is not None:
                    on_progress(
                        f"{label:16s} {mode:10s} collisions {row['collisions']} "
                        f"reached {row['reached']}/{row['robots']} makespan {row['makespan_s']}"
                    )
    return {"benchmark": "quality", "rows": rows, **_quality_verdict(rows)}


def checked_control(control: Any) -> dict[str, Any]:
    """A ``--control`` override (fields of mode state's ``[control]`` table), validated before
    anything runs by the scenario file's own rules: not an object, an unknown field or a bad
    value raises ScenarioError (a ValueError) naming it."""
    from swarm.scenario import build_control

    if control is None:
        return {}
    build_control(control)
    return control


def _with_control(scenario: Any, control: dict[str, Any]) -> Any:
    """``scenario`` with ``control`` overriding its ``[control]`` fields in mode state only (the
    baselines keep their defaults: a gain study of ours, not of theirs)."""
    import dataclasses

    if not control or scenario.mode != "state":
        return scenario
    return dataclasses.replace(scenario, control=dataclasses.replace(scenario.control, **control))


def _quality_row(label: str, scenario: Any, out: Any) -> dict[str, Any]:
    """One in-process lockstep run of ``scenario`` into directory ``out``, summarized."""
    from swarm.app.runner import run_inprocess
    from swarm.metrics import summarize
    from swarm.record import read_record

    t0 = time.perf_counter()
    run_inprocess(scenario, out)
    s = summarize(read_record(out))
    return {
        "scenario": label,
        "mode": scenario.mode,
        "robots": s["robots"],
        "collisions": s["collisions"],
        "min_separation_m": s["min_separation_m"],
        "reached": s["reached"],
        "deadlocks": s["deadlocks"],
        "makespan_s": s["makespan_s"],
        "limit_violations": s["limit_violations"],
        "qp_failures": s["qp_failures"],
        "wall_s": round(time.perf_counter() - t0, 1),
    }


def _random_layout_row(job: tuple[int, int, str, dict[str, Any]]) -> dict[str, Any]:
    """One random layout (``n`` robots, ``seed``) in one mode, with a ``[control]`` table (mode
    state only): a worker of bench_makespan."""
    import tempfile
    from pathlib import Path

    from swarm.scenario import parse_scenario

    n, seed, mode, control = job
    label = f"random{n}-seed{seed}"
    table = {**random_scenario_table(n=n, seed=seed, mode=mode), "name": f"random{n}s{seed}"}
    scenario = _with_control(parse_scenario(table, source=label), control)
    with tempfile.TemporaryDirectory(prefix="swarm-makespan-") as tmp:
        return _quality_row(label, scenario, Path(tmp))


def bench_makespan(
    *,
    seeds: int = 32,
    robots: int = 8,
    jobs: int = 2,
    control: dict[str, Any] | None = None,
    on_progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Mode state against the robotarium baseline on ``seeds`` random layouts (seeds 0, 1, …;
    the quality suite's random8 entries are the first four): per layout, the two makespans
    and their ratio; over all, how often state is no slower and the distribution of the
    ratio. A layout counts only where both brought every robot home without a collision;
    a state run that did not is listed as a failure. Runs in ``jobs`` worker processes (the
    runs are lockstep: the result does not depend on ``jobs``). ``control`` overrides fields of
    mode state's ``[control]`` table (the baseline keeps its own defaults): a gain study."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    if seeds < 1 or robots < 2 or jobs < 1:
        raise ValueError(f"need seeds ≥ 1, robots ≥ 2, jobs ≥ 1 (got {seeds}, {robots}, {jobs})")
    control = checked_control(control)
    work = [
        (robots, seed, mode, control) for seed in range(seeds) for mode in ("state", "robotarium")
    ]
    runs: dict[tuple[str, str], dict[str, Any]] = {}
    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        for row in pool.map(_random_layout_row, work):
            runs[(row["scenario"], row["mode"])] = row
            if on_progress is not None:
                on_progress(f"{row['scenario']:16s} {row['mode']:10s} {row['makespan_s']}")

    def finished(r: dict[str, Any]) -> bool:
        return r["collisions"] == 0 and _all_home(r)

    rows, ratios, failures = [], [], []
    for seed in range(seeds):
        label = f"random{robots}-seed{seed}"
        ours, base = runs[(label, "state")], runs[(label, "robotarium")]
        ratio = None
        if not finished(ours):
            failures.append(label)
        elif finished(base):
            ratio = ours["makespan_s"] / base["makespan_s"]
            ratios.append(ratio)
        rows.append(
            {
                "scenario": label,
                "state_makespan_s": ours["makespan_s"],
                "robotarium_makespan_s": base["makespan_s"],
                "ratio": None if ratio is None else round(ratio, 4),
                "state_min_separation_m": ours["min_separation_m"],
                "state_deadlocks": ours["deadlocks"],
                "state_collisions": ours["collisions"],
            }
        )
    r = np.asarray(ratios)
    return {
        "benchmark": "makespan",
        "robots": robots,
        "seeds": seeds,
        "control": control,
        "rows": rows,
        "state_failures": failures,
        "compared": len(ratios),
        "state_no_slower": int((r <= 1.0).sum()),
        "ratio": None
        if not len(r)
        else {
            "median": float(np.median(r)),
            "mean": float(r.mean()),
            "p90": float(np.percentile(r, 90)),
            "max": float(r.max()),
            "min": float(r.min()),
        },
    }


def _all_home(row: dict[str, Any]) -> bool:
    """Every robot of a quality row reached its goal (so the row has a makespan)."""
    return bool(row["reached"] == row["robots"] and row["makespan_s"] is not None)


def _quality_verdict(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Targets: mode state collision- and deadlock-free everywhere; its makespan no worse
    than the robotarium baseline's wherever that baseline brought every robot home."""
    ours = [r for r in rows if r["mode"] == "state"]
    base = {r["scenario"]: r for r in rows if r["mode"] == "robotarium"}
    slower = []
    compared = 0
    for r in ours:
        b = base.get(r["scenario"])
        if b is None or not _all_home(b):
            continue  # no finished baseline run to compare with
        compared += 1
        if r["makespan_s"] is None or r["makespan_s"] > b["makespan_s"]:
            slower.append(r["scenario"])
    safe = all(r["collisions"] == 0 and r["deadlocks"] == 0 for r in ours)
    return {
        "state_collision_free_and_deadlock_free": safe,
        "scenarios_compared_with_robotarium": compared,
        "state_slower_than_robotarium_on": slower,
        "met": bool(ours) and safe and not slower,
    }


# --- command line (``swarm bench ...``) ---------------------------------------------------------
def add_bench_arguments(bench: Any) -> None:
    """The ``swarm bench`` subcommands (``bench`` is its argparse parser)."""
    from pathlib import Path

    bsub = bench.add_subparsers(dest="bench", required=True)

    def sub(name: str, help_: str) -> Any:
        p = bsub.add_parser(name, help=help_)
        p.add_argument("--json", action="store_true", help="print JSON only (no table)")
        p.add_argument("--out", type=Path, default=None, help="also write the JSON to this file")
        return p

    ctl = sub("control", "per-agent control step and QP call vs the naive lab way")
    ctl.add_argument("--samples", type=int, default=20000)
    ctl.add_argument("--naive-samples", type=int, default=300)
    ctl.add_argument("--neighbours", type=int, default=4)
    per = sub("perception", "scan-to-command time of mode vision")
    per.add_argument("--samples", type=int, default=2000)
    per.add_argument("--robots-in-view", type=int, default=10)
    wld = sub("world", "one world tick (dynamics + 360-beam LIDAR) for N robots")
    wld.add_argument("--robots", type=int, nargs="+", default=[10, 50, 100, 200])
    wld.add_argument("--ticks", type=int, default=250, help="ticks measured per N")
    e2e = sub("e2e", "world → agent → world latency over Zenoh with N agent processes")
    e2e.add_argument("--agents", type=int, nargs="+", default=[5, 10, 20])
    e2e.add_argument("--seconds", type=float, default=20.0, help="sim seconds per run")
    e2e.add_argument("--mode", default="state", help="controller mode of every agent")
    e2e.add_argument(
        "--floor-samples",
        type=int,
        default=500,
        help="round trips of the transport floor (swarm.app.pingbench; 0: skip it)",
    )
    scl = sub("scale", "the most agent processes run in realtime with < 1 %% late commands")
    scl.add_argument("--start", type=int, default=8)
    scl.add_argument("--step", type=int, default=8)
    scl.add_argument("--max", type=int, default=48)
    scl.add_argument("--seconds", type=float, default=30.0, help="sim seconds per run")
    scl.add_argument("--mode", default="state", help="controller mode of every agent")
    lod = sub("load", "N agent processes in realtime: late share, latency, CPU and memory")
    lod.add_argument("--agents", type=int, default=32)
    lod.add_argument("--seconds", type=float, default=60.0)
    lod.add_argument("--mode", default="state")
    mks = sub("makespan", "mode state vs the robotarium baseline on many random layouts")
    mks.add_argument("--seeds", type=int, default=32, help="random layouts (seeds 0, 1, …)")
    mks.add_argument("--robots", type=int, default=8, help="robots per layout")
    mks.add_argument("--jobs", type=int, default=2, help="worker processes")
    add_control_argument(mks)
    qua = sub("quality", "scenario suite × controllers: collisions, separation, makespan")
    qua.add_argument("--modes", nargs="+", default=None, help="default: state robotarium orca")
    qua.add_argument("--quick", action="store_true", help="a short suite (CI)")
    add_control_argument(qua)
    qua.add_argument(
        "--only", nargs="+", default=None, metavar="LABEL", help="run only these suite entries"
    )


def add_control_argument(p: Any) -> None:
    p.add_argument(
        "--control",
        type=json.loads,
        default=None,
        metavar="JSON",
        help='override mode state\'s [control] fields, e.g. \'{"k1_per_s": 3, "k2_per_s2": 2}\'',
    )


def run_bench(args: Any) -> int:
    import sys

    try:
        return _run_bench(args)
    except ValueError as exc:  # a bad size, mode or suite entry: nothing has run yet
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _run_bench(args: Any) -> int:
    import sys

    from swarm.app.loadbench import run_realtime

    def say(line: str) -> None:
        if not args.json:
            print(line, file=sys.stderr, flush=True)

    result: Any
    if args.bench == "control":
        result = bench_control(
            samples=args.samples, naive_samples=args.naive_samples, neighbours=args.neighbours
        )
    elif args.bench == "perception":
        result = bench_perception(samples=args.samples, robots_in_view=args.robots_in_view)
    elif args.bench == "world":
        rows = bench_world(sizes=tuple(args.robots), ticks=args.ticks)
        result = {"benchmark": "world", "rows": rows}
        at100 = [r for r in rows if r["robots"] == 100]
        if at100:
            result["targets"] = {"realtime_factor_at_100": 5.0}
            result["met"] = bool(at100[0]["realtime_factor"] >= 5.0)
    elif args.bench == "e2e":
        from swarm.app.pingbench import transport_floor

        floor = transport_floor(samples=args.floor_samples) if args.floor_samples else None
        if floor is not None:
            say(f"transport floor (round trip, no controller): p50 {floor['p50']:.0f} µs")
        runs = [
            run_realtime(n=n, seconds=args.seconds, mode=args.mode, on_progress=say)
            for n in args.agents
        ]
        result = {"benchmark": "e2e", "transport_floor_us": floor, "rows": runs}
        at20 = [r for r in runs if r["agents"] == 20 and r["e2e_latency_us"]]
        if at20:
            result["targets"] = {"e2e_p50_us_at_20": 1000.0}
            result["met"] = bool(at20[0]["e2e_latency_us"]["p50"] <= 1000.0)
    elif args.bench == "scale":
        result = bench_scale(
            start=args.start,
            step=args.step,
            maximum=args.max,
            seconds=args.seconds,
            mode=args.mode,
            say=say,
        )
    elif args.bench == "load":
        result = {
            "benchmark": "load",
            **run_realtime(n=args.agents, seconds=args.seconds, mode=args.mode, on_progress=say),
        }
        result["targets"] = {"collisions": 0, "late_command_share_max": 0.01}
        result["met"] = result.pop("ok")
    elif args.bench == "makespan":
        result = bench_makespan(
            seeds=args.seeds,
            robots=args.robots,
            jobs=args.jobs,
            control=args.control,
            on_progress=say,
        )
    else:  # quality
        modes = tuple(args.modes) if args.modes else ("state", "robotarium", "orca")
        result = bench_quality(
            modes=modes, quick=args.quick, only=args.only, control=args.control, on_progress=say
        )
    text = json.dumps(result, indent=None if args.json else 2)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")
    return 0


def bench_scale(
    *,
    start: int,
    step: int,
    maximum: int,
    seconds: float,
    mode: str = "state",
    say: Callable[[str], None],
) -> dict[str, Any]:
    """Grow the swarm by ``step`` agent processes until a realtime run misses the target
    (a collision or ≥ 1 % late commands); the largest N that met it is the result."""
    from swarm.app.loadbench import run_realtime

    runs, best = [], 0
    n = start
    while n <= maximum:
        r = run_realtime(n=n, seconds=seconds, mode=mode, on_progress=say)
        runs.append(r)
        say(f"N={n}: late share {r['late_command_share']}, collisions {r['collisions']}")
        if not r["ok"]:
            break
        best = n
        n += step
    return {
        "benchmark": "scale",
        "mode": mode,
        "largest_realtime_agents": best,
        "rows": runs,
        "targets": {"largest_realtime_agents_min": 32},
        "met": best >= 32,
    }

"""``swarm bench ...``: the subcommands' arguments, and one table from a subcommand to the
benchmark it runs. Every result is judged against its targets here (:func:`.targets.judge`)
before it is printed."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from swarm.app.bench.control import bench_control
from swarm.app.bench.crowded import bench_crowded, read_sweep
from swarm.app.bench.e2e import bench_e2e
from swarm.app.bench.load import bench_load, bench_scale
from swarm.app.bench.makespan import bench_makespan
from swarm.app.bench.perception import bench_perception
from swarm.app.bench.quality import bench_quality
from swarm.app.bench.robustness import MODES as ROBUSTNESS_MODES
from swarm.app.bench.robustness import PARTS as ROBUSTNESS_PARTS
from swarm.app.bench.robustness import bench_robustness
from swarm.app.bench.scenarios import LAYOUTS
from swarm.app.bench.targets import judge, target
from swarm.app.bench.walkers import DIRECTIONS, OFFSETS_S, RADII_M, SPEEDS_MPS, bench_walkers
from swarm.app.bench.world import bench_world
from swarm.args import (
    Number,
    finite_float,
    json_object,
    non_negative_int,
    positive_float,
    positive_int,
    robot_count,
)
from swarm.proc import Exit
from swarm.scenario import MAX_ROBOTS
from swarm.session import SessionError

Say = Callable[[str], None]
Runner = Callable[[argparse.Namespace, Say], dict[str, Any]]

PAIR_OR_MORE = Number(int, lo=2, hi=MAX_ROBOTS)  # makespan compares robots meeting robots

RUNNERS: dict[str, Runner] = {
    "control": lambda a, _say: bench_control(
        samples=a.samples, naive_samples=a.naive_samples, neighbours=a.neighbours
    ),
    "perception": lambda a, _say: bench_perception(
        samples=a.samples, robots_in_view=a.robots_in_view
    ),
    "world": lambda a, _say: {
        "benchmark": "world",
        "rows": bench_world(sizes=tuple(a.robots), ticks=a.ticks),
    },
    "e2e": lambda a, say: bench_e2e(
        agents=a.agents, seconds=a.seconds, mode=a.mode, floor_samples=a.floor_samples, say=say
    ),
    "scale": lambda a, say: bench_scale(
        start=a.start,
        step=a.step,
        maximum=a.max,
        seconds=a.seconds,
        mode=a.mode,
        keep_going=a.keep_going,
        hogs=a.cpu_hogs,
        layout=a.layout,
        say=say,
    ),
    "load": lambda a, say: bench_load(
        agents=a.agents,
        seconds=a.seconds,
        mode=a.mode,
        hogs=a.cpu_hogs,
        layout=a.layout,
        lockstep=a.lockstep,
        say=say,
    ),
    "makespan": lambda a, say: bench_makespan(
        seeds=a.seeds, robots=a.robots, jobs=a.jobs, control=a.control, on_progress=say
    ),
    "crowded": lambda a, say: bench_crowded(
        sizes=tuple(a.sizes),
        modes=tuple(a.modes),
        max_radius_m=a.max_radius_m,
        step_m=a.step_m,
        jobs=a.jobs,
        control=a.control,
        resume=None if a.resume is None else read_sweep(a.resume),
        on_progress=say,
    ),
    "quality": lambda a, say: bench_quality(
        modes=tuple(a.modes) if a.modes else ("state", "robotarium", "orca"),
        quick=a.quick,
        only=a.only,
        control=a.control,
        on_progress=say,
    ),
    "walkers": lambda a, say: bench_walkers(
        directions=tuple(a.directions),
        speeds_mps=tuple(a.speeds),
        radii_m=tuple(a.radii),
        offsets_s=tuple(a.offsets),
        jobs=a.jobs,
        on_progress=say,
    ),
    "robustness": lambda a, say: bench_robustness(
        modes=tuple(a.modes),
        quick=a.quick,
        only=a.only,
        jobs=a.jobs,
        parts=tuple(a.parts),
        point_labels=a.points,
        cache=a.cache,
        cached_only=a.cached_only,
        on_progress=say,
    ),
}


def add_bench_arguments(bench: argparse.ArgumentParser) -> None:
    """The ``swarm bench`` subcommands (``bench`` is its argparse parser)."""
    bsub = bench.add_subparsers(dest="bench", required=True)

    def sub(name: str, help_: str) -> argparse.ArgumentParser:
        p = bsub.add_parser(name, help=help_)
        p.add_argument("--json", action="store_true", help="print JSON only (no table)")
        p.add_argument("--out", type=Path, default=None, help="also write the JSON to this file")
        return p

    ctl = sub("control", "per-agent control step and QP call vs the naive lab way")
    ctl.add_argument("--samples", type=positive_int, default=20000)
    ctl.add_argument("--naive-samples", type=positive_int, default=300)
    ctl.add_argument("--neighbours", type=non_negative_int, default=4)
    per = sub("perception", "scan-to-command time of mode vision")
    per.add_argument("--samples", type=positive_int, default=2000)
    per.add_argument("--robots-in-view", type=non_negative_int, default=10)
    wld = sub("world", "one world tick (dynamics + 360-beam LIDAR) for N robots")
    wld.add_argument("--robots", type=robot_count, nargs="+", default=[10, 50, 100, 200])
    wld.add_argument("--ticks", type=positive_int, default=250, help="ticks measured per N")
    e2e = sub("e2e", "world → agent → world latency over Zenoh with N agent processes")
    e2e.add_argument("--agents", type=robot_count, nargs="+", default=[5, 10, 20])
    e2e.add_argument("--seconds", type=positive_float, default=20.0, help="sim seconds per run")
    e2e.add_argument("--mode", default="state", help="controller mode of every agent")
    e2e.add_argument(
        "--floor-samples",
        type=non_negative_int,
        default=500,
        help="round trips of the transport floor (swarm.app.bench.e2e; 0: skip it)",
    )
    late = target("load", "late_command_share_max").value
    scl = sub(
        "scale", f"the most agent processes run in realtime with < {late * 100:g} %% late commands"
    )
    scl.add_argument("--start", type=robot_count, default=8)
    scl.add_argument("--step", type=positive_int, default=8)
    scl.add_argument("--max", type=robot_count, default=48)
    scl.add_argument("--seconds", type=positive_float, default=30.0, help="sim seconds per run")
    scl.add_argument("--mode", default="state", help="controller mode of every agent")
    scl.add_argument(
        "--keep-going",
        action="store_true",
        help="run every size through --max, past the first miss (an overload sweep)",
    )
    add_layout_argument(scl)
    add_cpu_hogs_argument(scl)
    lod = sub("load", "N agent processes in realtime: late share, latency, CPU and memory")
    lod.add_argument("--agents", type=robot_count, default=32)
    lod.add_argument("--seconds", type=positive_float, default=60.0)
    lod.add_argument("--mode", default="state")
    add_layout_argument(lod)
    add_cpu_hogs_argument(lod)
    lod.add_argument(
        "--lockstep",
        action="store_true",
        help="the world's lockstep clock instead of realtime: what an agent's tick costs "
        "(agent_tick), without deadlines to miss",
    )
    mks = sub("makespan", "mode state vs the robotarium baseline on many random layouts")
    mks.add_argument(
        "--seeds", type=positive_int, default=32, help="random layouts (seeds 0, 1, …)"
    )
    mks.add_argument("--robots", type=PAIR_OR_MORE, default=8, help="robots per layout")
    mks.add_argument("--jobs", type=positive_int, default=2, help="worker processes")
    add_control_argument(mks)
    crd = sub("crowded", "exactly symmetric circle swaps from R_min(N) = 0.4/sin(π/N) up")
    crd.add_argument(
        "--sizes", type=PAIR_OR_MORE, nargs="+", default=list(range(2, 21)), help="robots N"
    )
    crd.add_argument("--modes", nargs="+", default=["state", "vision"])
    crd.add_argument("--max-radius-m", type=positive_float, default=5.0)
    crd.add_argument("--step-m", type=positive_float, default=0.25)
    crd.add_argument("--jobs", type=positive_int, default=2, help="worker processes")
    add_control_argument(crd)
    crd.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="JSON",
        help="an earlier --out of the same sweep: keep its rows, run only the cases it lacks",
    )
    qua = sub("quality", "scenario suite × controllers: collisions, separation, makespan")
    qua.add_argument("--modes", nargs="+", default=None, help="default: state robotarium orca")
    qua.add_argument("--quick", action="store_true", help="a short suite (CI)")
    add_control_argument(qua)
    qua.add_argument(
        "--only", nargs="+", default=None, metavar="LABEL", help="run only these suite entries"
    )
    wlk = sub("walkers", "a walker crossing a mode-brake robot's path from 8 directions")
    wlk.add_argument("--directions", nargs="+", choices=list(DIRECTIONS), default=list(DIRECTIONS))
    wlk.add_argument("--speeds", type=positive_float, nargs="+", default=list(SPEEDS_MPS))
    wlk.add_argument("--radii", type=positive_float, nargs="+", default=list(RADII_M))
    wlk.add_argument(
        "--offsets",
        type=finite_float,
        nargs="+",
        default=list(OFFSETS_S),
        help="s the walker reaches the meeting point after the robot would (early < 0 < late)",
    )
    wlk.add_argument("--jobs", type=positive_int, default=2, help="worker processes")
    rob = sub("robustness", "collision-free envelope under latency, localization error, lag")
    rob.add_argument("--modes", nargs="+", default=list(ROBUSTNESS_MODES))
    rob.add_argument("--quick", action="store_true", help="fewer points and scenarios (CI)")
    rob.add_argument("--jobs", type=positive_int, default=2, help="worker processes")
    rob.add_argument(
        "--only", nargs="+", default=None, metavar="LABEL", help="run only these suite entries"
    )
    rob.add_argument(
        "--parts",
        nargs="+",
        choices=ROBUSTNESS_PARTS,
        default=list(ROBUSTNESS_PARTS),
        help="sweep: the one-at-a-time sweep; burger: the shipped scenarios ideal vs the profile",
    )
    rob.add_argument(
        "--points", nargs="+", default=None, metavar="POINT", help="run only these sweep points"
    )
    rob.add_argument(
        "--cache",
        type=Path,
        default=None,
        metavar="DIR",
        help="keep every run's row in DIR; a rerun (or another process) takes it from there",
    )
    rob.add_argument(
        "--cached-only",
        action="store_true",
        help="with --cache: run nothing, report what DIR holds and list the runs it lacks",
    )


def add_cpu_hogs_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--cpu-hogs",
        type=non_negative_int,
        default=0,
        metavar="N",
        help="busy-loop processes run beside the swarm for the whole run (load the machine)",
    )


def add_layout_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--layout",
        choices=sorted(LAYOUTS),
        default="circle",
        help="circle: one swap circle grown with N (everyone meets in the middle); tiles: "
        "circles of 8 robots 8 m apart, the density constant as N grows",
    )


def add_control_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--control",
        type=json_object,
        default=None,
        metavar="JSON",
        help='override mode state\'s [control] fields, e.g. \'{"k1_per_s": 3, "k2_per_s2": 2}\'',
    )


def run_bench(args: argparse.Namespace) -> int:
    """Run the subcommand ``args.bench``, judge its result and print (and ``--out``) the JSON."""

    def say(line: str) -> None:
        if not args.json:
            print(line, file=sys.stderr, flush=True)

    try:
        result = judge(RUNNERS[args.bench](args, say))
    except ValueError as exc:  # a bad size, mode or suite entry: nothing has run yet
        print(f"error: {exc}", file=sys.stderr)
        return Exit.BAD_INPUT
    except SessionError as exc:  # the benchmark's own router could not be reached
        print(f"error: {exc}", file=sys.stderr)
        return Exit.NO_ROUTER
    text = json.dumps(result, indent=None if args.json else 2)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")
    return 0

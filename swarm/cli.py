"""The front door: ``swarm run | report | bench ...``.

Exit status: 0 success, 1 a run finished but failed its safety checks is NOT an error (the
summary says so), 2 bad input (scenario or arguments), 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import tomli_w

from swarm.proc import sigterm_as_interrupt

EXIT_BAD_INPUT = 2


def _add_scenario_overrides(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="a shipped scenario name (e.g. circle) or a .toml path")
    p.add_argument("--n", type=int, default=None, help="override the number of robots")
    p.add_argument("--mode", default=None, help="override the controller mode")
    p.add_argument("--seed", type=int, default=None, help="override the random seed")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="swarm", description="Safe, decentralized control of a TurtleBot swarm with CBFs."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run a scenario and write its run folder")
    _add_scenario_overrides(run)
    run.add_argument(
        "--transport",
        choices=["zenoh", "inprocess"],
        default="zenoh",
        help="zenoh: router, world and one process per agent (default); "
        "inprocess: world and controllers stepped in one process",
    )
    run.add_argument(
        "--connect",
        default=None,
        metavar="ENDPOINT",
        help="use this router instead of starting an embedded one",
    )
    run.add_argument("--realtime", action="store_true", help="wall-clock ticks (default: lockstep)")
    run.add_argument(
        "--dashboard",
        action="store_true",
        help="start the rerun dashboard beside the swarm (Zenoh transport); its sinks are "
        "--save, --spawn and --serve-web (default: --save RUN_DIR/dashboard.rrd)",
    )
    run.add_argument(
        "--save",
        type=Path,
        default=None,
        metavar="FILE.rrd",
        help="with --dashboard: save the recording to this file",
    )
    run.add_argument("--spawn", action="store_true", help="with --dashboard: native viewer")
    run.add_argument(
        "--serve-web",
        action="store_true",
        help="with --dashboard: serve the web viewer (prints the URL)",
    )
    run.add_argument(
        "--out", type=Path, default=None, help="run folder (default: runs/<scenario>-<UTC time>)"
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument(
        "--animation", action="store_true", help="also write animation.gif (10–40 s more)"
    )

    from agent.node import add_agent_arguments
    from dashboards.node import add_dashboard_arguments
    from hw_adapter.node import add_hw_arguments
    from swarm.router import add_router_arguments
    from world.node import add_world_arguments

    add_world_arguments(sub.add_parser("world", help="the world simulator node"))
    add_agent_arguments(sub.add_parser("agent", help="one robot's agent node"))
    add_router_arguments(sub.add_parser("router", help="an embedded Zenoh router"))
    add_hw_arguments(sub.add_parser("hw", help="hardware adapter: one real TurtleBot over ROS 2"))
    add_dashboard_arguments(
        sub.add_parser("dashboard", help="live rerun view of a running swarm (read-only)")
    )

    report = sub.add_parser(
        "report", help="(re)write summary.json, plots, animation.gif and report.md"
    )
    report.add_argument("run_dir", type=Path)
    report.add_argument("--no-animation", action="store_true", help="skip animation.gif")

    from dashboards.replay import add_replay_arguments

    add_replay_arguments(
        sub.add_parser("replay", help="replay a run folder into rerun (.rrd, viewer)")
    )

    scen = sub.add_parser("scenarios", help="list the shipped scenarios")
    scen.set_defaults(command="scenarios")

    bench = sub.add_parser("bench", help="benchmarks (JSON out)")
    bsub = bench.add_subparsers(dest="bench", required=True)
    ctl = bsub.add_parser("control", help="per-agent control step and QP call vs the naive lab way")
    ctl.add_argument("--json", action="store_true", help="print JSON only")
    ctl.add_argument("--samples", type=int, default=20000)
    ctl.add_argument("--naive-samples", type=int, default=300)
    ctl.add_argument("--neighbours", type=int, default=4)
    per = bsub.add_parser("perception", help="scan-to-command time of mode vision")
    per.add_argument("--json", action="store_true", help="print JSON only")
    per.add_argument("--samples", type=int, default=2000)
    per.add_argument("--robots-in-view", type=int, default=10)
    return parser


def _cmd_run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from dashboards.report import write_report
    from dashboards.summary_table import print_summary
    from swarm.launcher import run_zenoh
    from swarm.runner import run_inprocess
    from swarm.scenario import ScenarioError, load_scenario, scenario_to_dict
    from world.episode import Progress as RunProgress

    console = Console(stderr=True)
    sigterm_as_interrupt()  # SIGTERM ends the run like Ctrl-C does
    try:
        scenario = load_scenario(args.scenario, n=args.n, mode=args.mode, seed=args.seed)
    except (ScenarioError, FileNotFoundError) as exc:
        console.print(f"[bold red]error:[/] {exc}")
        return EXIT_BAD_INPUT
    out = (
        args.out
        or Path("runs") / f"{scenario.name}-{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}"
    )
    out.mkdir(parents=True, exist_ok=True)
    (out / "scenario.toml").write_text(tomli_w.dumps(scenario_to_dict(scenario)))
    wall0 = time.perf_counter()
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.fields[info]}"),
        TimeRemainingColumn(),
        console=console,
        disable=args.quiet,
        transient=True,
    ) as bar:
        task = bar.add_task(scenario.name, total=1.0, info="")

        def on_progress(p: RunProgress) -> None:
            sep = "—" if p.min_separation_m == float("inf") else f"{p.min_separation_m:.3f} m"
            bar.update(
                task,
                completed=(p.tick + 1) / p.n_ticks,
                info=f"t={p.t_s:6.1f} s  reached {p.reached}/{len(scenario.robots)}  min sep {sep}",
            )

        try:
            if args.transport == "inprocess":
                run_inprocess(scenario, out, on_progress=on_progress)
            else:
                status = run_zenoh(
                    scenario,
                    out / "scenario.toml",
                    out,
                    connect=args.connect,
                    realtime=args.realtime,
                    on_progress=on_progress,
                    dashboard=_dashboard_sinks(args, out),
                )
                if status != 0:
                    console.print(
                        f"[bold red]the world exited with status {status}[/] "
                        f"(logs in {out / 'logs'})"
                    )
                    if not (out / "record.msgpack").exists():
                        return status
        except KeyboardInterrupt:
            console.print("[yellow]interrupted: writing the summary of what ran[/]")
            write_report(out, wall_time_s=time.perf_counter() - wall0)
            return 130
    summary = write_report(out, wall_time_s=time.perf_counter() - wall0, animation=args.animation)
    print_summary(summary, Console())
    console.print(f"run folder: [bold]{out}[/] (report.md, summary.json, plots)")
    return 0


def _dashboard_sinks(args: argparse.Namespace, run_dir: Path) -> list[str] | None:
    """The `swarm dashboard` sink arguments for ``swarm run --dashboard ...`` (None: none)."""
    if not args.dashboard:
        return None
    sinks = ["--spawn"] if args.spawn else []
    sinks += ["--serve-web"] if args.serve_web else []
    if args.save is not None or not sinks:
        sinks += ["--save", str((args.save or run_dir / "dashboard.rrd").resolve())]
    return sinks


def _cmd_report(args: argparse.Namespace) -> int:
    from rich.console import Console

    from dashboards.report import write_report
    from dashboards.summary_table import print_summary

    try:
        summary = write_report(args.run_dir, animation=not args.no_animation)
    except (FileNotFoundError, ValueError) as exc:
        Console(stderr=True).print(f"[bold red]error:[/] {exc}")
        return EXIT_BAD_INPUT
    print_summary(summary, Console())
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from swarm.bench import bench_control, bench_perception

    if args.bench == "perception":
        result = bench_perception(samples=args.samples, robots_in_view=args.robots_in_view)
    else:
        result = bench_control(
            samples=args.samples, naive_samples=args.naive_samples, neighbours=args.neighbours
        )
    if args.json:
        print(json.dumps(result))
    else:
        print(json.dumps(result, indent=2))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "run":
        return _cmd_run(args)
    if args.command == "report":
        return _cmd_report(args)
    if args.command == "bench":
        return _cmd_bench(args)
    if args.command == "world":
        from world.node import run_from_args as run_world

        return run_world(args)
    if args.command == "agent":
        from agent.node import run_from_args as run_agent

        return run_agent(args)
    if args.command == "replay":
        from dashboards.replay import run_from_args as run_replay

        return run_replay(args)
    if args.command == "dashboard":
        from dashboards.node import run_from_args as run_dashboard

        return run_dashboard(args)
    if args.command == "hw":
        from hw_adapter.node import run_from_args as run_hw

        return run_hw(args)
    if args.command == "router":
        from swarm.router import run_from_args as run_router

        return run_router(args)
    if args.command == "scenarios":
        from swarm.scenario import shipped_scenarios

        print("\n".join(shipped_scenarios()))
        return 0
    raise AssertionError(args.command)


if __name__ == "__main__":
    sys.exit(main())

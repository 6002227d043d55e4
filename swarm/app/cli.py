"""The front door: ``swarm run | report | compare | bench ...``.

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

from swarm.proc import Exit, sigterm_as_interrupt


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
        "--acl",
        action="store_true",
        help="the embedded router enforces access control: each process gets its own "
        "credentials (RUN_DIR/acl, written by the same code as `swarm acl`)",
    )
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
    from swarm.app.router import add_router_arguments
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
    report.add_argument(
        "--lidar-of",
        type=int,
        default=None,
        metavar="K",
        help="draw robot K's LIDAR returns in animation.gif (ray-cast from the recorded poses)",
    )

    compare = sub.add_parser(
        "compare", help="runs side by side: one summary table and one plot over time"
    )
    compare.add_argument(
        "run_dirs", type=Path, nargs="+", metavar="RUN_DIR", help="run folders (of swarm run)"
    )
    compare.add_argument(
        "--out",
        type=Path,
        default=Path("compare.png"),
        metavar="FILE.png",
        help="the plot: min separation and robots reached over time (default: ./compare.png)",
    )
    compare.add_argument("--json", action="store_true", help="print the table as JSON only")

    from dashboards.replay import add_replay_arguments

    add_replay_arguments(
        sub.add_parser("replay", help="replay a run folder into rerun (.rrd, viewer)")
    )

    from swarm.acl import add_acl_arguments
    from swarm.certs import add_certs_arguments

    add_acl_arguments(
        sub.add_parser("acl", help="router access control and per-process credentials")
    )
    add_certs_arguments(sub.add_parser("certs", help="a private CA and TLS certificates (test)"))

    scen = sub.add_parser("scenarios", help="list the shipped scenarios")
    scen.set_defaults(command="scenarios")

    from swarm.app.bench import add_bench_arguments

    add_bench_arguments(sub.add_parser("bench", help="benchmarks (JSON out)"))
    return parser


def _cmd_run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from dashboards.report import write_report
    from dashboards.summary_table import print_summary
    from swarm.app.launcher import run_zenoh
    from swarm.app.runner import run_inprocess
    from swarm.scenario import ScenarioError, load_scenario, scenario_to_dict
    from world.episode import Progress as RunProgress

    console = Console(stderr=True)
    sigterm_as_interrupt()  # SIGTERM ends the run like Ctrl-C does
    if args.acl and (args.connect is not None or args.transport != "zenoh"):
        console.print(
            "[bold red]error:[/] --acl configures the embedded router: not with --connect "
            "(configure that router with `swarm acl`) or --transport inprocess"
        )
        return Exit.BAD_INPUT
    try:
        scenario = load_scenario(args.scenario, n=args.n, mode=args.mode, seed=args.seed)
    except (ScenarioError, FileNotFoundError) as exc:
        console.print(f"[bold red]error:[/] {exc}")
        return Exit.BAD_INPUT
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
                    acl=args.acl,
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
            return Exit.INTERRUPTED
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
        summary = write_report(
            args.run_dir, animation=not args.no_animation, lidar_of=args.lidar_of
        )
    except (FileNotFoundError, ValueError) as exc:
        Console(stderr=True).print(f"[bold red]error:[/] {exc}")
        return Exit.BAD_INPUT
    print_summary(summary, Console())
    if summary["partial"]:
        Console().print(
            f"[yellow]partial record[/]: the run did not end cleanly; reported up to "
            f"t = {summary['sim_time_s']:.2f} s ({summary['ticks']} ticks)"
        )
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.text import Text

    from dashboards.compare import (
        NotARunError,
        compare_json,
        compare_table,
        load_runs,
        write_compare_plot,
    )

    try:
        runs = load_runs(args.run_dirs)
    except NotARunError as exc:
        Console(stderr=True, soft_wrap=True).print(Text.assemble(("error: ", "bold red"), str(exc)))
        return Exit.BAD_INPUT
    plot = write_compare_plot(runs, args.out)
    if args.json:
        print(json.dumps(compare_json(runs, plot_path=plot)))
    else:
        console = Console()
        console.print(compare_table(runs))
        console.print(Text(f"plot written to {plot}"))
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from swarm.app.bench import run_bench

    return run_bench(args)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "run":
        return _cmd_run(args)
    if args.command == "report":
        return _cmd_report(args)
    if args.command == "compare":
        return _cmd_compare(args)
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
        from swarm.app.router import run_from_args as run_router

        return run_router(args)
    if args.command == "acl":
        from swarm.acl import run_acl_from_args

        return run_acl_from_args(args)
    if args.command == "certs":
        from swarm.certs import run_certs_from_args

        return run_certs_from_args(args)
    if args.command == "scenarios":
        from swarm.scenario import shipped_scenarios

        print("\n".join(shipped_scenarios()))
        return 0
    raise AssertionError(args.command)


if __name__ == "__main__":
    sys.exit(main())

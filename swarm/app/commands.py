"""The roof's own commands: ``swarm run | report | compare | scenarios`` (flags and bodies).

Dispatched from :data:`swarm.app.cli.COMMANDS`; the nodes' commands live with the nodes.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import tomli_w
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.text import Text

from dashboards.cli import add_sink_arguments
from dashboards.compare import (
    NotARunError,
    compare_json,
    compare_table,
    load_runs,
    write_compare_plot,
)
from dashboards.report import write_report
from dashboards.summary_table import print_summary
from hw_adapter.transports import RCLPY_MISSING, rclpy_available
from swarm.app.launcher import run_zenoh
from swarm.app.report import RecordedScans
from swarm.app.runner import run_inprocess
from swarm.args import (
    add_scenario_argument,
    add_scenario_overrides,
    non_negative_float,
    non_negative_int,
    positive_int,
    scenario_from_args,
)
from swarm.inputs import InputFileError, new_run_folder, output_folder
from swarm.proc import Exit, sigterm_as_interrupt
from swarm.scenario import ScenarioError, scenario_to_dict, shipped_scenarios
from swarm.session import DEFAULT_CONNECT_TIMEOUT_MS, SessionError, connect_endpoint
from world.episode import Progress as RunProgress


def add_run_arguments(run: argparse.ArgumentParser) -> None:
    add_scenario_argument(run)
    add_scenario_overrides(run)
    run.add_argument(
        "--transport",
        choices=["zenoh", "inprocess"],
        default="zenoh",
        help="zenoh: router, world and one process per agent (default); "
        "inprocess: world and controllers stepped in one process",
    )
    run.add_argument(
        "--connect",
        type=connect_endpoint,
        default=None,
        metavar="ENDPOINT",
        help="use this router instead of starting an embedded one",
    )
    run.add_argument(
        "--connect-timeout-ms",
        type=positive_int,
        default=DEFAULT_CONNECT_TIMEOUT_MS,
        help="with --connect: how long every process waits for that router (then exit 3)",
    )
    run.add_argument("--realtime", action="store_true", help="wall-clock ticks (default: lockstep)")
    run.add_argument(
        "--via-ros2",
        action="store_true",
        help="rehearse a hardware run: the world serves its robots as ROS 2 robots (/tbK), one "
        "rclpy hardware adapter per robot bridges them to the agents (realtime; the ros2 extra; "
        "trajectories start at sim t = 8 s)",
    )
    # Robot i's adapter and agent start i·this later (the one-time-base measurement).
    run.add_argument(
        "--via-ros2-stagger-s", type=non_negative_float, default=0.0, help=argparse.SUPPRESS
    )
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
    add_sink_arguments(run, ports=False, when="with --dashboard: ")
    run.add_argument(
        "--out", type=Path, default=None, help="run folder (default: runs/<scenario>-<UTC time>)"
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument(
        "--animation", action="store_true", help="also write animation.gif (10–40 s more)"
    )


def add_report_arguments(report: argparse.ArgumentParser) -> None:
    report.add_argument("run_dir", type=Path)
    report.add_argument("--no-animation", action="store_true", help="skip animation.gif")
    report.add_argument(
        "--lidar-of",
        type=non_negative_int,
        default=None,
        metavar="K",
        help="draw robot K's LIDAR returns in animation.gif (ray-cast from the recorded poses)",
    )


def add_compare_arguments(compare: argparse.ArgumentParser) -> None:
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


def no_arguments(p: argparse.ArgumentParser) -> None:
    pass


def run_run(args: argparse.Namespace) -> int:
    console = Console(stderr=True, soft_wrap=True)  # an error stays one line, whatever its width
    sigterm_as_interrupt()  # SIGTERM ends the run like Ctrl-C does
    if args.acl and (args.connect is not None or args.transport != "zenoh"):
        console.print(
            "[bold red]error:[/] --acl configures the embedded router: not with --connect "
            "(configure that router with `swarm acl`) or --transport inprocess"
        )
        return Exit.BAD_INPUT
    if args.via_ros2 and (args.transport != "zenoh" or args.acl or args.dashboard):
        console.print(
            "[bold red]error:[/] --via-ros2 runs over Zenoh, without --acl (the ROS 2 side has "
            "no access control) and without --dashboard"
        )
        return Exit.BAD_INPUT
    if args.via_ros2 and not rclpy_available():
        _print_error(console, RCLPY_MISSING.removeprefix("error: "))
        return Exit.BAD_INPUT
    try:
        scenario = scenario_from_args(args)
    except (ScenarioError, FileNotFoundError, ValueError) as exc:
        _print_error(console, exc)
        return Exit.BAD_INPUT
    try:
        out = (
            output_folder(args.out, what="the run folder")
            if args.out
            else new_run_folder(scenario.name)
        )
    except InputFileError as exc:
        _print_error(console, exc)
        return Exit.BAD_INPUT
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

        failed = False  # a process of the run died (Zenoh transport)
        try:
            if args.transport == "inprocess":
                run_inprocess(scenario, out, on_progress=on_progress)
            else:
                outcome = run_zenoh(
                    scenario,
                    out / "scenario.toml",
                    out,
                    connect=args.connect,
                    connect_timeout_ms=args.connect_timeout_ms,
                    realtime=args.realtime or args.via_ros2,
                    on_progress=on_progress,
                    dashboard=_dashboard_sinks(args, out),
                    acl=args.acl,
                    via_ros2=args.via_ros2,
                    via_ros2_stagger_s=args.via_ros2_stagger_s,
                )
                failed = not outcome.ok
                if outcome.world_status != 0:
                    console.print(
                        f"[bold red]the world exited with status {outcome.world_status}[/] "
                        f"(logs in {out / 'logs'})"
                    )
                    if not (out / "record.msgpack").exists():
                        return Exit.FAILED if outcome.world_status < 0 else outcome.world_status
                for name in outcome.died:
                    console.print(
                        f"[bold red]{name} died during the run[/] (logs in {out / 'logs'})"
                    )
        except SessionError as exc:  # the router of --connect is not there
            _print_error(console, exc)
            return Exit.NO_ROUTER
        except KeyboardInterrupt:
            console.print("[yellow]interrupted: writing the summary of what ran[/]")
            write_report(out, wall_time_s=time.perf_counter() - wall0)
            return Exit.INTERRUPTED
    summary = write_report(out, wall_time_s=time.perf_counter() - wall0, animation=args.animation)
    print_summary(summary, Console())
    console.print(f"run folder: [bold]{out}[/] (report.md, summary.json, plots)")
    # The report is written either way; a run in which a process died is not a success.
    return Exit.FAILED if failed else Exit.OK


def _print_error(console: Console, error: object) -> None:
    """``error: MESSAGE`` on one line; the message as text (a path may hold rich markup)."""
    console.print(Text.assemble(("error: ", "bold red"), str(error)))


def _dashboard_sinks(args: argparse.Namespace, run_dir: Path) -> list[str] | None:
    """The `swarm dashboard` sink arguments for ``swarm run --dashboard ...`` (None: none)."""
    if not args.dashboard:
        return None
    sinks = ["--spawn"] if args.spawn else []
    sinks += ["--serve-web"] if args.serve_web else []
    if args.save is not None or not sinks:
        sinks += ["--save", str((args.save or run_dir / "dashboard.rrd").resolve())]
    return sinks


def run_report(args: argparse.Namespace) -> int:
    try:
        summary = write_report(
            args.run_dir,
            animation=not args.no_animation,
            lidar_of=args.lidar_of,
            scans_of=RecordedScans,
        )
    except (FileNotFoundError, ValueError) as exc:
        _print_error(Console(stderr=True, soft_wrap=True), exc)
        return Exit.BAD_INPUT
    print_summary(summary, Console())
    if summary["partial"]:
        Console().print(
            f"[yellow]partial record[/]: the run did not end cleanly; reported up to "
            f"t = {summary['sim_time_s']:.2f} s ({summary['ticks']} ticks)"
        )
    return 0


def run_compare(args: argparse.Namespace) -> int:
    try:
        runs = load_runs(args.run_dirs)
    except NotARunError as exc:
        _print_error(Console(stderr=True, soft_wrap=True), exc)
        return Exit.BAD_INPUT
    plot = write_compare_plot(runs, args.out)
    if args.json:
        print(json.dumps(compare_json(runs, plot_path=plot)))
    else:
        console = Console()
        console.print(compare_table(runs))
        console.print(Text(f"plot written to {plot}"))
    return 0


def run_scenarios(args: argparse.Namespace) -> int:
    print("\n".join(shipped_scenarios()))
    return Exit.OK

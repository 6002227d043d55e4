"""The front door: ``swarm run | world | agent | ... | bench``, dispatched from :data:`COMMANDS`.

Exit status: :class:`swarm.proc.Exit` (0 success, 1 a process of the run died, 2 bad input,
3 no router, 4 join refused, 130 interrupted). A run that finished but failed its safety checks
is not an error: the summary says so.

Each command names the module that implements it, imported only when that command runs (or
when the whole parser is built, for ``swarm --help`` and the generated reference): importing
every command costs ~2 s, and ``swarm router`` or ``swarm agent`` is started once per process
of every run. This is the one place where project modules are imported by name (see
docs/architecture.md); a unit test keeps the names true.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Command:
    help: str
    module: str  # the module that implements it
    add: str = "add_arguments"  # its function that declares the flags
    runs: str = "run_from_args"  # its function that runs the parsed arguments

    def _attr(self, name: str) -> Callable[..., object]:
        fn: Callable[..., object] = getattr(importlib.import_module(self.module), name)
        return fn

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        self._attr(self.add)(parser)

    def run(self, args: argparse.Namespace) -> int:
        status = self._attr(self.runs)(args)
        assert isinstance(status, int)
        return status


# Every subcommand: its help line and where it lives (in `swarm --help` order).
COMMANDS: dict[str, Command] = {
    "run": Command(
        "run a scenario and write its run folder",
        "swarm.app.commands",
        "add_run_arguments",
        "run_run",
    ),
    "world": Command("the world simulator node", "world.node", "add_world_arguments"),
    "agent": Command("one robot's agent node", "agent.cli", "add_agent_arguments"),
    "router": Command("an embedded Zenoh router", "swarm.app.router", "add_router_arguments"),
    "hw": Command(
        "hardware adapter: one real TurtleBot over ROS 2", "hw_adapter.cli", "add_hw_arguments"
    ),
    "dashboard": Command(
        "live rerun view of a running swarm (read-only)",
        "dashboards.cli",
        "add_dashboard_arguments",
    ),
    "report": Command(
        "(re)write summary.json, plots, animation.gif and report.md",
        "swarm.app.commands",
        "add_report_arguments",
        "run_report",
    ),
    "compare": Command(
        "runs side by side: one summary table and one plot over time",
        "swarm.app.commands",
        "add_compare_arguments",
        "run_compare",
    ),
    "replay": Command(
        "replay a run folder into rerun (.rrd, viewer)", "dashboards.replay", "add_replay_arguments"
    ),
    "acl": Command(
        "router access control and per-process credentials",
        "swarm.app.security",
        "add_acl_arguments",
        "run_acl",
    ),
    "certs": Command(
        "a private CA and TLS certificates (test)",
        "swarm.app.security",
        "add_certs_arguments",
        "run_certs",
    ),
    "scenarios": Command(
        "list the shipped scenarios", "swarm.app.commands", "no_arguments", "run_scenarios"
    ),
    "bench": Command(
        "benchmarks (JSON out)", "swarm.app.bench.cli", "add_bench_arguments", "run_bench"
    ),
}


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole CLI; with ``only``, the flags of that one command only (the others are
    listed, without their flags, so that their modules are not imported)."""
    parser = argparse.ArgumentParser(
        prog="swarm", description="Safe, decentralized control of a TurtleBot swarm with CBFs."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for name, command in COMMANDS.items():
        p = sub.add_parser(name, help=command.help)
        if only is None or name == only:
            command.add_arguments(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    only = argv[0] if argv and argv[0] in COMMANDS else None
    args = build_parser(only).parse_args(argv)
    return COMMANDS[args.command].run(args)


if __name__ == "__main__":
    sys.exit(main())

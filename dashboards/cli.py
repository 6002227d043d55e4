"""The dashboard's command line (``swarm dashboard``, ``python -m dashboards``) and the rerun
sink flags it shares with the replay and ``swarm run --dashboard``: flags →
:class:`dashboards.node.DashboardConfig`, then :class:`dashboards.node.DashboardNode` runs."""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Sequence
from pathlib import Path

from dashboards import node
from dashboards.node import (
    FILE_FLUSH_PERIOD_S,
    GRPC_PORT,
    LIVE_FLUSH_PERIOD_S,
    SERVER_MEMORY_LIMIT,
    VIEWER_PORT,
    WEB_HOST,
    WEB_PORT,
    DashboardConfig,
    DashboardNode,
)
from swarm.args import (
    Number,
    add_scenario_argument,
    add_scenario_overrides,
    port,
    positive_float,
    positive_int,
    scenario_from_args,
)
from swarm.keys import Keys
from swarm.proc import Exit, add_log_arguments, setup_logging, stop_on_signals
from swarm.scenario import ScenarioError
from swarm.session import SessionError, add_session_arguments, session_from_args

# rerun's memory limits: a share of the RAM ("10%") or a size ("256MB", "1GiB").
_MEMORY_LIMIT = re.compile(
    r"(?P<number>\d+(\.\d+)?)\s*(?P<unit>%|B|kB|KB|MB|GB|TB|KiB|MiB|GiB|TiB)"
)


def memory_limit(text: str) -> str:
    """An argparse ``type=``: a rerun memory limit, a size or a share of the RAM ≤ 100 %."""
    match = _MEMORY_LIMIT.fullmatch(text.strip())
    if match is None or float(match["number"]) <= 0:
        raise argparse.ArgumentTypeError(
            f"must be a size such as 256MB or a share such as 10%, got {text!r}"
        )
    if match["unit"] == "%" and float(match["number"]) > 100:
        raise argparse.ArgumentTypeError(f"a share of the RAM must be ≤ 100%, got {text!r}")
    return text


FLUSH_PERIOD_S = Number(float, lo=0.0, hi=10.0, lo_open=True)  # as DashboardConfig checks


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="swarm dashboard", description=(node.__doc__ or "").splitlines()[0]
    )
    add_dashboard_arguments(p)
    return p


def add_dashboard_arguments(p: argparse.ArgumentParser) -> None:
    add_log_arguments(p)
    add_scenario_argument(
        p,
        alias=True,
        help="the scenario the world runs: a shipped name or a .toml path (e.g. RUN/scenario.toml)",
    )
    add_scenario_overrides(p)
    add_session_arguments(p)
    add_sink_arguments(p.add_argument_group("sinks (any combination, at least one)"))
    p.add_argument(
        "--duration-s",
        type=positive_float,
        default=None,
        help="stop after this many seconds of wall time",
    )
    p.add_argument(
        "--queue-size",
        type=positive_int,
        default=DashboardConfig.queue_size,
        help="messages buffered before the oldest drop",
    )
    p.add_argument(
        "--flush-period-s",
        type=FLUSH_PERIOD_S,
        default=None,
        help=f"how often rows are sent (default {LIVE_FLUSH_PERIOD_S} s with a viewer, "
        f"{FILE_FLUSH_PERIOD_S} s with only --save)",
    )


def add_sink_arguments(
    g: argparse._ArgumentGroup | argparse.ArgumentParser, *, ports: bool = True, when: str = ""
) -> None:
    """The rerun sink flags of the dashboard, the replay and (``ports=False``, ``when="with
    --dashboard: "``) ``swarm run --dashboard``: --save, --spawn, --serve-web and their ports."""
    g.add_argument(
        "--save", type=Path, default=None, metavar="FILE.rrd", help=f"{when}write a .rrd"
    )
    g.add_argument("--spawn", action="store_true", help=f"{when}start the native rerun viewer")
    g.add_argument(
        "--serve-web", action="store_true", help=f"{when}serve the web viewer (prints the URL)"
    )
    if not ports:
        return
    g.add_argument(
        "--viewer-port", type=port, default=VIEWER_PORT, help="the spawned viewer's port"
    )
    g.add_argument("--web-port", type=port, default=WEB_PORT, help="web viewer HTTP port")
    g.add_argument("--grpc-port", type=port, default=GRPC_PORT, help="gRPC port of the web viewer")
    g.add_argument(
        "--web-host",
        default=WEB_HOST,
        help="host name a browser uses to reach this machine (in the printed URL)",
    )
    g.add_argument(
        "--server-memory-limit",
        type=memory_limit,
        default=SERVER_MEMORY_LIMIT,
        help="gRPC server buffer for late viewers, e.g. 256MB or 10%% (oldest data goes first)",
    )


def run_from_args(args: argparse.Namespace) -> int:
    setup_logging("dashboard", args.log_level)
    try:
        scenario = scenario_from_args(args)
        config = DashboardConfig(
            scenario=scenario,
            session=session_from_args(args),
            keys=Keys(args.namespace),
            spawn=args.spawn,
            viewer_port=args.viewer_port,
            serve_web=args.serve_web,
            web_port=args.web_port,
            grpc_port=args.grpc_port,
            web_host=args.web_host,
            save=args.save,
            server_memory_limit=args.server_memory_limit,
            duration_s=args.duration_s,
            queue_size=args.queue_size,
            flush_period_s=args.flush_period_s,
        )
    except (ScenarioError, FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return Exit.BAD_INPUT
    stop = stop_on_signals()  # a clean stop: close Zenoh, log what is queued, flush the recording
    try:
        summary = DashboardNode(config).run(stop)
    except SessionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return Exit.NO_ROUTER
    except ModuleNotFoundError as exc:
        if exc.name != "rerun":
            raise
        print(
            "error: the dashboard needs rerun-sdk: pip install 'safeswarm[dashboards]'",
            file=sys.stderr,
        )
        return Exit.BAD_INPUT
    print(f"dashboard summary {json.dumps(summary)}", flush=True)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return run_from_args(build_parser().parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

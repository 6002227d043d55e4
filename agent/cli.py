"""The agent's command line (``swarm agent``, ``python -m agent``): flags →
:class:`agent.node.AgentNodeConfig`, then :class:`agent.node.AgentNode` runs."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from agent import node
from agent.node import AgentNode, AgentNodeConfig, JoinRefusedError
from swarm.args import add_id_argument, positive_float
from swarm.faults import FaultConfigError, add_fault_arguments, fault_config_from_args
from swarm.keys import Keys
from swarm.proc import Exit, add_log_arguments, setup_logging, stop_on_signals
from swarm.scenario import ScenarioError
from swarm.session import SessionError, add_session_arguments, session_from_args


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="swarm agent", description=(node.__doc__ or "").splitlines()[0]
    )
    add_agent_arguments(p)
    return p


def add_agent_arguments(p: argparse.ArgumentParser) -> None:
    add_log_arguments(p)
    add_id_argument(p, auto=True, help="robot id to drive, or 'auto' for any free one (default)")
    add_session_arguments(p)
    p.add_argument("--name", default=None, help="a name for the world's log")
    p.add_argument(
        "--join-timeout-s",
        type=positive_float,
        default=AgentNodeConfig.join_timeout_s,
        help="give up (exit 4) when no world answers world/join this long",
    )
    add_fault_arguments(p)


def run_from_args(args: argparse.Namespace) -> int:
    setup_logging("agent", args.log_level)
    want: int | None = args.id
    try:
        faults = fault_config_from_args(args)
        session = session_from_args(args)
    except (FaultConfigError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return Exit.BAD_INPUT
    config = AgentNodeConfig(
        session=session,
        want_id=want,
        name=args.name or f"agent-{want if want is not None else 'auto'}",
        keys=Keys(args.namespace),
        join_timeout_s=args.join_timeout_s,
        faults=faults,
    )
    try:
        return AgentNode(config).run(stop_on_signals())
    except SessionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return Exit.NO_ROUTER
    except (JoinRefusedError, ScenarioError) as exc:
        print(f"error: join refused: {exc}", file=sys.stderr)
        return Exit.JOIN_REFUSED


def main(argv: Sequence[str] | None = None) -> int:
    return run_from_args(build_parser().parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

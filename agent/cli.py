"""The agent's command line (``swarm agent``, ``python -m agent``): flags →
:class:`agent.node.AgentNodeConfig`, then :class:`agent.node.AgentNode` runs."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import IO

from agent import node
from agent.node import AgentNode, AgentNodeConfig, JoinRefusedError
from swarm.acl import claim_agent_credentials, read_credentials, robot_of
from swarm.args import add_id_argument, positive_float
from swarm.faults import (
    FaultConfig,
    FaultConfigError,
    add_fault_arguments,
    fault_config_from_args,
)
from swarm.keys import Keys
from swarm.proc import Exit, add_log_arguments, setup_logging, stop_on_signals
from swarm.scenario import ScenarioError
from swarm.session import SessionConfig, SessionError, add_session_arguments, session_from_args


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
    p.add_argument(
        "--credentials-dir",
        type=Path,
        default=None,
        metavar="DIR",
        help="take the credentials DIR/agent-K.json of the lowest robot K no other running agent "
        "holds, and drive K (replicas started alike, e.g. docker compose)",
    )
    p.add_argument("--name", default=None, help="a name for the world's log")
    p.add_argument(
        "--join-timeout-s",
        type=positive_float,
        default=AgentNodeConfig.join_timeout_s,
        help="give up (exit 4) when no world answers world/join this long",
    )
    add_fault_arguments(p)


class NoFreeCredentialsError(RuntimeError):
    """Every agent's credentials in a --credentials-dir are held by running agents."""


def _robot_from_credentials(args: argparse.Namespace) -> tuple[int | None, IO[str] | None]:
    """The robot to ask for: ``--id``, else that of ``agent-K`` credentials (a robot's agent
    may drive nothing else under access control). ``--credentials-dir`` claims a free
    ``agent-K.json`` (sets ``args.credentials``) and returns the file that holds the claim.
    ValueError on contradictory flags."""
    if args.credentials_dir is not None:
        if args.id is not None or args.credentials is not None or args.user is not None:
            raise ValueError(
                "--credentials-dir picks the robot and its credentials: not with "
                "--id K, --credentials or --user"
            )
        if not args.credentials_dir.is_dir():
            raise ValueError(f"--credentials-dir {args.credentials_dir}: no such folder")
        claimed = claim_agent_credentials(args.credentials_dir)
        if claimed is None:
            raise NoFreeCredentialsError(
                f"every agent-K.json in {args.credentials_dir} is held by a running agent"
            )
        robot, path, held = claimed
        args.credentials = read_credentials(path)
        return robot, held
    own = robot_of(args.credentials[0]) if args.credentials is not None else None
    if own is not None and args.id is not None and args.id != own:
        raise ValueError(f"--id {args.id} with the credentials of agent-{own}: robot {own} only")
    return (args.id if args.id is not None else own), None


def run_from_args(args: argparse.Namespace) -> int:
    setup_logging("agent", args.log_level)
    try:
        want, held = _robot_from_credentials(args)
        faults = fault_config_from_args(args)
        session = session_from_args(args)
    except (FaultConfigError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return Exit.BAD_INPUT
    except NoFreeCredentialsError as exc:
        print(f"error: join refused: {exc}", file=sys.stderr)
        return Exit.JOIN_REFUSED
    try:
        return _run(args, want, session, faults)
    finally:
        if held is not None:
            held.close()  # the claim on agent-K.json ends with this agent


def _run(
    args: argparse.Namespace, want: int | None, session: SessionConfig, faults: FaultConfig
) -> int:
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

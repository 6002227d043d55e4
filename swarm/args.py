"""Command-line arguments that several commands share, defined once: the scenario (always the
positional ``SCENARIO``, the same way to ``swarm run``, ``world``, ``dashboard``, ``hw`` and
``acl``), its overrides ``--n/--mode/--seed``, and ``--id auto|K``."""

from __future__ import annotations

import argparse

from swarm.scenario import Scenario, load_scenario

AUTO = "auto"
SCENARIO_HELP = "a shipped scenario name (e.g. circle) or a .toml path (e.g. RUN/scenario.toml)"


def add_scenario_argument(
    p: argparse.ArgumentParser, *, alias: bool = False, help: str = SCENARIO_HELP
) -> None:
    """The positional ``SCENARIO``. ``alias``: ``--scenario`` is accepted too, hidden from the
    help (the older spelling of ``dashboard`` and ``hw``); the positional may then be left out
    on the command line, and :func:`scenario_name` tells whether either was given."""
    p.add_argument(
        "scenario", nargs="?" if alias else None, default=None, metavar="SCENARIO", help=help
    )
    if alias:
        p.add_argument("--scenario", dest="scenario_flag", default=None, help=argparse.SUPPRESS)


def add_scenario_overrides(p: argparse.ArgumentParser) -> None:
    """``--n``, ``--mode``, ``--seed``: override the scenario file's values."""
    p.add_argument("--n", type=int, default=None, help="override the number of robots")
    p.add_argument("--mode", default=None, help="override the controller mode")
    p.add_argument("--seed", type=int, default=None, help="override the random seed")


def scenario_name(args: argparse.Namespace) -> str | None:
    """The scenario given positionally or as ``--scenario`` (ValueError if both, or neither
    where it is required)."""
    flag = getattr(args, "scenario_flag", None)
    if flag is not None and args.scenario is not None:
        raise ValueError("give the scenario once: SCENARIO or --scenario, not both")
    return args.scenario if flag is None else flag


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The scenario of :func:`add_scenario_argument` with :func:`add_scenario_overrides`.
    Raises ScenarioError / FileNotFoundError / ValueError on bad input."""
    name = scenario_name(args)
    if name is None:
        raise ValueError("a scenario is required: a shipped name or a .toml path")
    return load_scenario(
        name,
        n=getattr(args, "n", None),
        mode=getattr(args, "mode", None),
        seed=getattr(args, "seed", None),
    )


def robot_id(value: str) -> int | None:
    """``--id auto|K``: None for auto, else the robot id K (argparse type)."""
    if value == AUTO:
        return None
    if value.isdigit():
        return int(value)
    raise argparse.ArgumentTypeError(f"must be a robot id or {AUTO!r}, got {value!r}")


def add_id_argument(p: argparse.ArgumentParser, *, auto: bool, help: str) -> None:
    """``--id``: ``auto|K`` where the node can ask for any free robot, else K (required)."""
    if auto:
        p.add_argument("--id", type=robot_id, default=None, metavar="auto|K", help=help)
    else:
        p.add_argument("--id", type=int, required=True, metavar="K", help=help)

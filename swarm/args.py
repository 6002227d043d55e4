"""Command-line arguments that several commands share, defined once: the scenario (always the
positional ``SCENARIO``, the same way to ``swarm run``, ``world``, ``dashboard``, ``hw`` and
``acl``), its overrides ``--n/--mode/--seed``, ``--id auto|K``, and the argparse ``type=`` of
every flag with a numeric meaning (:class:`Number`: :data:`positive_float`,
:data:`non_negative_int`, ...), so that NaN, infinities and out-of-range values are an argument
error naming the flag (exit 2) in every command alike."""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from typing import Any

from swarm.config.realism import PROFILES
from swarm.config.validate import ConfigError, check_integer, check_real, fmt
from swarm.scenario import ANGLE_LIMIT_RAD, MAX_ROBOTS, Scenario, load_scenario


@dataclass(frozen=True)
class Number:
    """An argparse ``type=`` for a number within bounds (finite always): the parsed value, or
    an :class:`argparse.ArgumentTypeError` that argparse prints after the flag's name
    (``argument --watchdog-s: must be > 0, got nan``). ``rejects`` are values it refuses and
    ``example`` one it takes: the CLI test feeds them to every flag of this type."""

    kind: type  # int or float
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    @property
    def __name__(self) -> str:  # argparse and the CLI reference name a type by it
        return self.kind.__name__

    def __call__(self, text: str) -> Any:
        try:
            if self.kind is int:  # integer bounds are closed
                lo = -(2**63) if self.lo is None else int(self.lo)
                hi = None if self.hi is None else int(self.hi)
                return check_integer("", int(text), lo=lo, hi=hi)
            return check_real(
                "",
                float(text),
                lo=self.lo,
                hi=self.hi,
                lo_open=self.lo_open,
                hi_open=self.hi_open,
            )
        except ConfigError as error:
            raise argparse.ArgumentTypeError(error.reason) from None
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {self.describe()}, got {text!r}") from None

    def describe(self) -> str:
        """``a number > 0``, ``an integer in [1, 65535]``."""
        what = "an integer" if self.kind is int else "a number"
        if self.lo is not None and self.hi is not None:
            lo, hi = ("(" if self.lo_open else "[", ")" if self.hi_open else "]")
            return f"{what} in {lo}{fmt(self.lo)}, {fmt(self.hi)}{hi}"
        if self.lo is not None:
            return f"{what} {'>' if self.lo_open else '≥'} {fmt(self.lo)}"
        return what

    @property
    def rejects(self) -> tuple[str, ...]:
        """Values this type refuses: non-numbers, NaN and infinities, and past each bound."""
        out = ["nan", "inf", "-inf", "x"]
        if self.lo is not None:
            out.append(fmt(self.lo) if self.lo_open else fmt(self.lo - 1))
        if self.hi is not None:
            out.append(fmt(self.hi) if self.hi_open else fmt(self.hi + 1))
        if self.kind is int:
            out.append("1.5")
        return tuple(out)

    @property
    def example(self) -> str:
        """A value within the bounds."""
        if self.lo is None:
            return "0" if self.hi is None or self.hi >= 0 else fmt(self.hi - 1)
        return fmt(self.lo + 1) if self.hi is None or self.lo + 1 < self.hi else fmt(self.lo)


# The numeric flag types; a flag with a numeric meaning uses one of these (or its own Number),
# never a bare int or float (tests/unit/app/test_cli_numbers.py walks every parser for it).
positive_float = Number(float, lo=0.0, lo_open=True)  # durations, timeouts, speeds
non_negative_float = Number(float, lo=0.0)  # delays, distances that may be zero
finite_float = Number(float)  # a coordinate or offset of either sign
angle_rad = Number(float, lo=-ANGLE_LIMIT_RAD, hi=ANGLE_LIMIT_RAD)  # as in a scenario file
share = Number(float, lo=0.0, hi=1.0, hi_open=True)  # a probability that cannot be 1
positive_int = Number(int, lo=1)  # counts, sizes
non_negative_int = Number(int, lo=0)  # seeds, indices, counts where 0 means none
robot_count = Number(int, lo=1, hi=MAX_ROBOTS)
port = Number(int, lo=1, hi=65535)


def json_object(text: str) -> dict[str, Any]:
    """An argparse ``type=``: a JSON object (``'{"k1_per_s": 3}'``)."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not JSON ({exc}): {text!r}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"must be a JSON object {{...}}, got {text!r}")
    return value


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
    """``--n``, ``--mode``, ``--seed``, ``--realism``: override the scenario file's values."""
    add_n_argument(p)
    p.add_argument("--mode", default=None, help="override the controller mode")
    p.add_argument("--seed", type=non_negative_int, default=None, help="override the random seed")
    p.add_argument(
        "--realism",
        default=None,
        choices=tuple(PROFILES),
        help="real-robot imperfections: a [realism] profile; the file's own [realism] fields "
        "still win",
    )


def add_n_argument(p: argparse.ArgumentParser) -> None:
    """``--n``: override the number of robots of the scenario's layout."""
    p.add_argument("--n", type=robot_count, default=None, help="override the number of robots")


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
        realism=getattr(args, "realism", None),
    )


def robot_id(value: str) -> int | None:
    """``--id auto|K``: None for auto, else the robot id K (argparse type)."""
    if value == AUTO:
        return None
    try:
        return int(non_negative_int(value))
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"must be a robot id (an integer ≥ 0) or {AUTO!r}, got {value!r}"
        ) from None


def add_id_argument(p: argparse.ArgumentParser, *, auto: bool, help: str) -> None:
    """``--id``: ``auto|K`` where the node can ask for any free robot, else K (required)."""
    if auto:
        p.add_argument("--id", type=robot_id, default=None, metavar="auto|K", help=help)
    else:
        p.add_argument("--id", type=non_negative_int, required=True, metavar="K", help=help)

"""Command-line flags generated from a config dataclass, for the fields a command exposes.

A flag that mirrors a config field takes its name (``min_range_floor_m`` → ``--min-range-floor-m``),
its type and its default from the dataclass, so none of them is typed twice; a ``bool`` field
becomes ``--name/--no-name``. The command gives the help text and, for a string, the choices.
"""

from __future__ import annotations

import argparse
import dataclasses
import typing
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any


def flag_of(name: str) -> str:
    return "--" + name.replace("_", "-")


def add_config_flags(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    cls: type,
    *,
    names: Sequence[str],
    helps: Mapping[str, str],
    choices: Mapping[str, Iterable[str]] | None = None,
    types: Mapping[str, Callable[[str], Any]] | None = None,
) -> None:
    """One flag per field in ``names`` of dataclass ``cls`` (dest = the field name). A number
    field's flag takes its argparse type from ``types`` (one of :mod:`swarm.args`' bounded
    types, so that a bad value is an error naming the flag): required for every int or float
    field, whose range only the command knows."""
    hints = typing.get_type_hints(cls)
    by_name = {f.name: f for f in dataclasses.fields(cls)}
    for name in names:
        f = by_name[name]
        if f.default is dataclasses.MISSING:
            raise TypeError(f"{cls.__name__}.{name}: a flag needs a default")
        kind = hints[name]
        help_text = f"{helps[name]} (default: %(default)s)"
        if kind is bool:
            parser.add_argument(
                flag_of(name),
                dest=name,
                action=argparse.BooleanOptionalAction,
                default=f.default,
                help=help_text,
            )
            continue
        if kind not in (int, float, str):
            raise TypeError(f"{cls.__name__}.{name}: no flag for type {kind!r}")
        allowed = None if choices is None or name not in choices else list(choices[name])
        parse: Callable[[str], Any] = kind
        if kind in (int, float):
            if types is None or name not in types:
                raise TypeError(f"{cls.__name__}.{name}: a number flag needs its type in types")
            parse = types[name]
        parser.add_argument(
            flag_of(name), dest=name, type=parse, default=f.default, choices=allowed, help=help_text
        )


def config_values(args: argparse.Namespace, names: Sequence[str]) -> dict[str, Any]:
    """The parsed values of the flags :func:`add_config_flags` added, by field name."""
    return {name: getattr(args, name) for name in names}

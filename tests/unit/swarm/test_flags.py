"""Flags generated from a config dataclass: name, type and default from the class."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import pytest

from swarm.args import positive_float, positive_int
from swarm.config.flags import add_config_flags, config_values


@dataclass(frozen=True)
class Knobs:
    gain_per_s: float = 2.0
    rows: int = 4
    kind: str = "a"
    on: bool = True
    required_m: float = 0.0


NAMES = ("gain_per_s", "rows", "kind", "on")
HELPS = {"gain_per_s": "gain", "rows": "rows", "kind": "kind", "on": "switch"}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser()
    add_config_flags(
        p,
        Knobs,
        names=NAMES,
        helps=HELPS,
        choices={"kind": ("a", "b")},
        types={"gain_per_s": positive_float, "rows": positive_int},
    )
    return p


def test_defaults_come_from_the_class() -> None:
    assert Knobs(**config_values(parser().parse_args([]), NAMES)) == Knobs()


def test_flags_set_the_fields() -> None:
    argv = ["--gain-per-s", "3.5", "--rows", "7", "--kind", "b", "--no-on"]
    values = config_values(parser().parse_args(argv), NAMES)
    assert Knobs(**values) == Knobs(gain_per_s=3.5, rows=7, kind="b", on=False)
    assert isinstance(values["rows"], int)


def test_choices_and_types_are_enforced() -> None:
    with pytest.raises(SystemExit):
        parser().parse_args(["--kind", "c"])
    with pytest.raises(SystemExit):
        parser().parse_args(["--rows", "1.5"])
    with pytest.raises(SystemExit):
        parser().parse_args(["--gain-per-s", "nan"])


def test_a_number_field_needs_its_bounded_type() -> None:
    with pytest.raises(TypeError, match="gain_per_s"):
        add_config_flags(argparse.ArgumentParser(), Knobs, names=["gain_per_s"], helps=HELPS)


def test_help_shows_the_default() -> None:
    assert "(default: 2.0)" in parser().format_help()

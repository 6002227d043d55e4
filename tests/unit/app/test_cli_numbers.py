"""Every flag with a numeric meaning, in every command, refuses NaN, infinities and values out of
its range with an argument error naming the flag (exit 2).

The test walks the argparse parsers of every command of ``swarm.app.cli.COMMANDS`` (the bench
subcommands too): a flag that takes a value either has a bounded type from :mod:`swarm.args`
(:class:`swarm.args.Number`, whose ``rejects`` it feeds), or choices, or is listed below as
text. A new flag with a bare ``type=int``/``float``, or a new text flag nobody has classified,
fails here.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator

import pytest

from swarm.app.cli import build_parser
from swarm.app.security import link_spec
from swarm.args import Number, json_object, non_negative_int, robot_id
from swarm.proc import Exit

# Flags whose value is text with no numeric meaning (dest names): paths, names, endpoints.
TEXT_FLAGS = {
    "scenario",
    "scenario_flag",
    "mode",
    "modes",
    "only",
    "resume",
    "points",
    "connect",
    "listen",
    "ros_connect",
    "namespace",
    "ros_namespace",
    "credentials",
    "credentials_dir",
    "acl_dir",
    "user",
    "password",
    "tls_ca",
    "tls_cert",
    "tls_key",
    "name",
    "node_name",
    "cmd_frame_id",
    "out",
    "save",
    "config",
    "acl",
    "web_host",
    "host",
    "client",
    "run_dir",
    "run_dirs",
    "cache",
    "upstream_cn",
}
# Text with a numeric meaning that is not one number: checked by its own parser.
FORMATTED_FLAGS = {"server_memory_limit": ("lots", "-1MB", "nan%", "150%")}


def _commands(
    parser: argparse.ArgumentParser, path: tuple[str, ...] = ()
) -> Iterator[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _commands(sub, (*path, name))
            return
    yield path, parser


def _valued(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    return [
        a
        for a in parser._actions
        if not isinstance(a, argparse._HelpAction) and a.nargs != 0 and not a.const
    ]


def _required_argv(parser: argparse.ArgumentParser) -> list[str]:
    """The least a command line needs to parse: each positional and required flag, valid."""
    argv: list[str] = []
    for action in _valued(parser):
        value = action.type.example if isinstance(action.type, Number) else "x"
        if not action.option_strings and action.nargs != "?":
            argv.append(value)
        elif action.required:
            argv += [action.option_strings[0], value]
    return argv


COMMANDS = list(_commands(build_parser()))
FLAGS = [
    pytest.param(path, action, id=f"{' '.join(path)} {action.option_strings[0]}")
    for path, parser in COMMANDS
    for action in _valued(parser)
    if action.option_strings
]


def _parse_error(
    parser: argparse.ArgumentParser, argv: list[str], capsys: pytest.CaptureFixture[str]
) -> str:
    """The argparse error message of ``parser`` given ``argv`` (which must exit 2)."""
    with pytest.raises(SystemExit) as exc:
        parser.parse_args(argv)
    assert exc.value.code == Exit.BAD_INPUT
    return capsys.readouterr().err


def test_the_walk_sees_every_command() -> None:
    names = {path[0] for path, _ in COMMANDS}
    assert {"run", "world", "agent", "hw", "dashboard", "bench", "certs"} <= names
    assert len(FLAGS) > 100


@pytest.mark.parametrize(("path", "action"), FLAGS)
def test_every_numeric_flag_refuses_nan_inf_and_out_of_range(
    path: tuple[str, ...], action: argparse.Action, capsys: pytest.CaptureFixture[str]
) -> None:
    parser = dict(COMMANDS)[path]  # the command's own parser: `swarm PATH ...` without PATH
    flag = action.option_strings[0]
    base = _required_argv(parser)
    if action.type in (int, float):
        pytest.fail(f"{flag}: a bare {action.type.__name__}; use a bounded type of swarm.args")
    if isinstance(action.type, Number):
        for bad in action.type.rejects:
            err = _parse_error(parser, [*base, f"{flag}={bad}"], capsys)
            last = err.strip().splitlines()[-1]  # after argparse's usage: one line
            assert f": error: argument {flag}: must be" in last, (bad, err)
        parser.parse_args([*base, f"{flag}={action.type.example}"])  # a good one parses
    elif action.dest in FORMATTED_FLAGS:
        for bad in FORMATTED_FLAGS[action.dest]:
            assert f"argument {flag}" in _parse_error(parser, [*base, f"{flag}={bad}"], capsys)
        parser.parse_args([*base, f"{flag}={action.default}"])
    elif action.type is robot_id:  # auto|K
        for bad in non_negative_int.rejects:
            assert f"argument {flag}" in _parse_error(parser, [*base, f"{flag}={bad}"], capsys)
    elif action.type is link_spec:  # NAME=K,K,...
        for bad in ("router-b=nan", "router-b=-1", "router-b=1.5", "router-b", "=1"):
            assert f"argument {flag}" in _parse_error(parser, [*base, f"{flag}={bad}"], capsys)
        parser.parse_args([*base, f"{flag}=router-b=0"])
    elif action.type is json_object:
        for bad in ("nan", "-1", "[1]", "{"):
            assert f"argument {flag}" in _parse_error(parser, [*base, f"{flag}={bad}"], capsys)
    else:
        assert action.choices is not None or action.dest in TEXT_FLAGS, (
            f"{' '.join(path)} {flag}: a new text flag; if it has a numeric meaning give it a "
            f"type from swarm.args, else add {action.dest!r} to TEXT_FLAGS"
        )


def test_the_cases_of_the_issue_name_the_flag(capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 24, item 4: these were accepted."""
    for argv, flag in (
        (["world", "circle", "--watchdog-s", "nan"], "--watchdog-s"),
        (["world", "circle", "--watchdog-s=-1"], "--watchdog-s"),
        (["world", "circle", "--lockstep-timeout-s=-1"], "--lockstep-timeout-s"),
        (["world", "circle", "--wait-for=-3"], "--wait-for"),
    ):
        err = _parse_error(build_parser(), argv, capsys)
        assert f"argument {flag}: must be" in err, err

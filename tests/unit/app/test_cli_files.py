"""Every file a command reads, when it is missing, a folder, unreadable, not UTF-8 or not what
it should be: one line naming the file, exit 2, no traceback (issue 24, item 4: a non-UTF-8
scenario gave a traceback). In-process ``main(argv)``: each command fails before it opens a
Zenoh session."""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

import msgpack
import pytest

from swarm.app.cli import main
from swarm.proc import Exit
from tests.fakes.records import write_busy_record

UNREADABLE = Path("/proc/self/mem")  # a regular file whose read fails (EIO), even for root


def _missing(tmp: Path, name: str) -> Path:
    return tmp / "missing" / name


def _folder(tmp: Path, name: str) -> Path:
    path = tmp / name
    path.mkdir()
    return path


def _unreadable(tmp: Path, name: str) -> Path:
    if not UNREADABLE.exists():
        pytest.skip("needs Linux /proc")
    path = tmp / name
    path.symlink_to(UNREADABLE)
    return path


def _not_utf8(tmp: Path, name: str) -> Path:
    path = tmp / name
    path.write_bytes(b'name = "caf\xe9"\n')  # Latin-1, as an editor might save it
    return path


def _garbage(tmp: Path, name: str) -> Path:
    path = tmp / name
    path.write_text("this is not [it\n")
    return path


BAD_FILES: dict[str, Callable[[Path, str], Path]] = {
    "missing": _missing,
    "folder": _folder,
    "unreadable": _unreadable,
    "not_utf8": _not_utf8,
    "garbage": _garbage,
}

# Commands reading one file: argv with {} for the file (named *.toml, *.json, *.pem, ...).
FILE_COMMANDS: dict[str, tuple[str, list[str]]] = {
    "run": ("s.toml", ["run", "{}", "--transport", "inprocess", "--quiet", "--out", "{tmp}/o"]),
    "world": ("s.toml", ["world", "{}", "--out", "{tmp}/o"]),
    "dashboard": ("s.toml", ["dashboard", "{}", "--save", "{tmp}/x.rrd"]),
    "hw": ("s.toml", ["hw", "--id", "0", "{}"]),
    "acl": ("s.toml", ["acl", "{}", "--out", "{tmp}/acl"]),
    "agent credentials": ("agent-0.json", ["agent", "--credentials", "{}"]),
    "world tls": ("ca.pem", ["world", "circle", "--tls-ca", "{}"]),
    "router tls": ("router.pem", ["router", "--tls-cert", "{}", "--tls-key", "{}"]),
    "router config": ("router.json5", ["router", "--config", "{}"]),
}


def _run(argv: list[str]) -> int:
    """``main(argv)``'s status, or argparse's (a bad ``type=`` file exits from the parser)."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def _check(
    argv: list[str],
    path: Path,
    capsys: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    with caplog.at_level(logging.ERROR):
        status = _run(argv)
    err = capsys.readouterr().err + caplog.text  # the router logs its error
    assert status == Exit.BAD_INPUT, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if str(path) in line]
    assert lines, f"{path} not named in: {err}"
    assert len(lines) == 1, err


@pytest.mark.parametrize("kind", BAD_FILES)
@pytest.mark.parametrize("command", FILE_COMMANDS)
def test_a_bad_input_file_is_one_line_naming_it(
    command: str,
    kind: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    name, template = FILE_COMMANDS[command]
    path = BAD_FILES[kind](tmp_path, name)
    argv = [a.replace("{}", str(path)).replace("{tmp}", str(tmp_path)) for a in template]
    _check(argv, path, capsys, caplog)


def test_a_folder_of_a_router_acl_without_its_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    _check(["router", "--acl", str(tmp_path)], tmp_path / "router.json5", capsys, caplog)


def test_a_file_the_router_configuration_names(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    """The user dictionary of a `swarm acl` router.json5, gone: named, exit 2 (not 3)."""
    config = tmp_path / "router.json5"
    config.write_text('{transport: {auth: {usrpwd: {dictionary_file: "credentials.txt"}}}}')
    _check(["router", "--config", str(config)], tmp_path / "credentials.txt", capsys, caplog)


def _record(tmp: Path, kind: str) -> tuple[Path, Path]:
    """A run folder whose record is bad in the way ``kind`` says: (the folder, the file to
    name)."""
    run = tmp / "run"
    if kind == "no_folder":
        return run, run
    if kind == "a_file":
        run.write_text("{}")
        return run, run
    run.mkdir()
    record = run / "record.msgpack"
    if kind == "no_record":
        return run, run
    if kind == "record_is_a_folder":
        record.mkdir()
    elif kind == "unreadable":
        record.symlink_to(_unreadable(tmp, "mem"))
    elif kind == "garbage":
        record.write_bytes(b"\xc1\xc1\xc1 not msgpack")
    elif kind == "not_a_record":  # decodable msgpack, a header without its fields
        record.write_bytes(msgpack.packb({"kind": "header"}) + msgpack.packb([1, 2]))
    return run, record


RECORD_KINDS = [
    "no_folder",
    "a_file",
    "no_record",
    "record_is_a_folder",
    "unreadable",
    "garbage",
    "not_a_record",
]
RECORD_COMMANDS = {
    "report": ["report", "{}", "--no-animation"],
    "compare": ["compare", "{}", "--out", "{tmp}/c.png"],
    "replay": ["replay", "{}", "--save", "{tmp}/x.rrd"],
}


@pytest.mark.parametrize("kind", RECORD_KINDS)
@pytest.mark.parametrize("command", RECORD_COMMANDS)
def test_a_bad_run_folder_is_one_line_naming_it(
    command: str,
    kind: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    run, named = _record(tmp_path, kind)
    argv = [
        a.replace("{}", str(run)).replace("{tmp}", str(tmp_path)) for a in RECORD_COMMANDS[command]
    ]
    _check(argv, named, capsys, caplog)


def test_a_bad_summary_beside_a_good_record_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    run = tmp_path / "run"
    run.mkdir()
    write_busy_record(run, n_robots=2, duration_s=0.2)
    (run / "summary.json").write_bytes(b"\xff\xfe{}")
    _check(
        ["compare", str(run), "--out", str(tmp_path / "c.png")],
        run / "summary.json",
        capsys,
        caplog,
    )


@pytest.mark.parametrize("command", ["run", "world"])
def test_a_run_folder_where_a_file_is_is_named(
    command: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    out = tmp_path / "taken"
    out.write_text("")
    extra = ["--transport", "inprocess", "--quiet"] if command == "run" else []
    _check([command, "tracking", "--out", str(out), *extra], out, capsys, caplog)

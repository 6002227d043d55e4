"""The front door: bad input is rejected before anything starts, with the field named."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm.app.cli import build_parser, main
from swarm.args import scenario_from_args, scenario_name
from swarm.proc import Exit


def test_bad_scenario_file_exits_2_naming_the_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(
        'name = "bad"\nmode = "state"\nduration_s = 10.0\n[robot]\nv_max_mps = -1.0\n'
        '[layout]\nkind = "circle"\nn = 3\nradius_m = 2.0\n'
    )
    out = tmp_path / "run"
    status = main(["run", str(bad), "--transport", "inprocess", "--out", str(out), "--quiet"])
    assert status == Exit.BAD_INPUT
    assert "robot.v_max_mps" in capsys.readouterr().err
    assert not out.exists()  # nothing started, nothing written


def test_unknown_scenario_name_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "no_such_scenario", "--transport", "inprocess", "--quiet"]) == 2
    assert "no_such_scenario" in capsys.readouterr().err


def test_inprocess_run_writes_the_run_folder(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["run", "tracking", "--transport", "inprocess", "--out", str(out), "--quiet"]) == 0
    for name in ("scenario.toml", "record.msgpack", "summary.json", "report.md", "xy.png"):
        assert (out / name).exists(), name


@pytest.mark.parametrize(
    "argv",
    [
        ["world", "no_such_scenario"],
        ["agent", "--id", "1", "--user", "alone"],  # a user name without its password
        ["hw", "--id", "3", "--scenario", "headon"],
        ["dashboard", "no_such_scenario", "--save", "x.rrd"],
        ["router", "--config", "no/such/router.json5"],
        ["acl", "no_such_scenario", "--out", "acl"],
        ["replay", "no/such/run", "--save", "x.rrd"],
    ],
    ids=lambda argv: argv[0],
)
def test_every_command_exits_bad_input_before_opening_a_session(
    argv: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(argv) == Exit.BAD_INPUT


def test_exit_codes_are_the_documented_ones() -> None:
    readme = (Path(__file__).parents[3] / "README.md").read_text()
    flat = " ".join(readme.split())
    documented = {
        Exit.OK: "0 success",
        Exit.FAILED: "1 failed",
        Exit.BAD_INPUT: "2 bad input",
        Exit.NO_ROUTER: "3 no router",
        Exit.JOIN_REFUSED: "4 join refused",
        Exit.INTERRUPTED: "130 interrupted",
    }
    assert set(documented) == set(Exit)
    for code, text in documented.items():
        assert text in flat, text
        assert text.startswith(f"{int(code)} ")


def test_a_bad_robot_id_is_an_argument_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["agent", "--id", "first"])
    assert exc.value.code == Exit.BAD_INPUT
    assert "argument --id: must be a robot id (an integer ≥ 0) or 'auto'" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["run", "world", "dashboard", "acl"])
def test_the_scenario_is_positional_with_the_same_overrides(command: str) -> None:
    required = ["--out", "x"] if command == "acl" else []
    args = build_parser().parse_args([command, "circle", "--n", "4", *required])
    assert len(scenario_from_args(args).robots) == 4
    assert args.scenario == "circle"


@pytest.mark.parametrize("command", ["dashboard", "hw"])
def test_the_old_scenario_flag_still_works_where_it_was(command: str) -> None:
    extra = ["--id", "0"] if command == "hw" else []
    args = build_parser().parse_args([command, *extra, "--scenario", "headon"])
    assert scenario_name(args) == "headon"
    both = build_parser().parse_args([command, "headon", "--scenario", "circle", *extra])
    with pytest.raises(ValueError, match="once"):
        scenario_name(both)


def test_agent_id_is_auto_or_k() -> None:
    assert build_parser().parse_args(["agent"]).id is None
    assert build_parser().parse_args(["agent", "--id", "auto"]).id is None
    assert build_parser().parse_args(["agent", "--id", "3"]).id == 3


def test_every_command_resolves_to_its_module() -> None:
    """The table names modules and functions as strings (imported on dispatch): each must exist,
    take a parser and a Namespace, and live on the roof or in a node package."""
    import importlib

    from swarm.app.cli import COMMANDS

    for name, command in COMMANDS.items():
        module = importlib.import_module(command.module)
        assert command.module.split(".")[0] in {
            "swarm",
            "agent",
            "world",
            "hw_adapter",
            "dashboards",
        }
        assert callable(getattr(module, command.add)), (name, command.add)
        assert callable(getattr(module, command.runs)), (name, command.runs)


def test_one_command_parses_without_importing_the_others() -> None:
    import subprocess
    import sys

    out = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys\nfrom swarm.app.cli import build_parser\n"
            "build_parser('router')\n"
            "print(','.join(m for m in ('agent.node', 'world.node', 'dashboards.report', "
            "'swarm.app.bench.cli', 'casadi') if m in sys.modules))",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.strip() == ""

"""The front door: bad input is rejected before anything starts, with the field named."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm.app.cli import EXIT_BAD_INPUT, main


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
    assert status == EXIT_BAD_INPUT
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

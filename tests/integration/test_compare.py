"""`swarm compare RUN_DIR RUN_DIR …`: the `circle` run in modes state and vision side by side."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from dashboards.compare import FIGSIZE_IN, _labels, load_run, load_runs
from dashboards.plots import DPI
from dashboards.summary_table import PER_PROCESS, format_value
from swarm.app.cli import main
from swarm.metrics import load_summary, summarize
from swarm.proc import Exit
from swarm.record import RECORD_FILE, read_record
from tests.integration.procs import ENV

MODES = ("state", "vision")
EXPECTED_SIZE_PX = (round(FIGSIZE_IN[0] * DPI), round(FIGSIZE_IN[1] * DPI))  # (880, 660)
MIN_PIXEL_STD = 5.0  # grey levels; a blank image has ≈ 0
MIN_NON_WHITE_FRACTION = 0.01


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """`swarm run circle --mode M --transport inprocess` for M in MODES (≈ 5–10 s each)."""
    root = tmp_path_factory.mktemp("compare")
    out = []
    for mode in MODES:
        run_dir = root / f"circle-{mode}"
        args = ["run", "circle", "--mode", mode, "--transport", "inprocess", "--quiet"]
        assert main([*args, "--out", str(run_dir)]) == 0
        out.append(run_dir)
    return out


def _swarm_compare(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "swarm", "compare", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env={**ENV, "COLUMNS": "160"},  # rich: room for every column, no wrapped numbers
        cwd=cwd,
        check=False,
    )


def _assert_png_has_content(path: Path) -> None:
    with Image.open(path) as image:
        assert image.format == "PNG"
        assert image.size == EXPECTED_SIZE_PX
        grey = np.asarray(image.convert("L"), dtype=float)
    assert grey.std() > MIN_PIXEL_STD, f"{path} looks blank"
    assert (grey < 250).mean() > MIN_NON_WHITE_FRACTION, f"{path} is almost all white"


def _flat(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The summary as the table's rows: a mapping value becomes one ``key.entry`` row each; the
    per-process counters are not rows (their totals are)."""
    out: dict[str, Any] = {}
    for key, value in summary.items():
        if key == PER_PROCESS:
            continue
        if isinstance(value, Mapping):
            out.update({f"{key}.{entry}": v for entry, v in value.items()})
        else:
            out[key] = value
    return out


def test_compare_prints_the_table_and_writes_the_plot(runs: list[Path], tmp_path: Path) -> None:
    r = _swarm_compare(*map(str, runs), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    plot = tmp_path / "compare.png"  # the default: compare.png in the current folder
    assert plot.exists()
    assert f"plot written to {plot.name}" in r.stdout
    _assert_png_has_content(plot)
    lines = r.stdout.splitlines()
    header = "\n".join(lines[:6])
    for run_dir, mode in zip(runs, MODES, strict=True):
        assert run_dir.name in header
        assert f"circle · {mode}" in header
    summaries = [_flat(load_summary(d)) for d in runs]
    for metric in summaries[0]:
        row = next((line for line in lines if line.strip("│ ").startswith(f"{metric} ")), None)
        assert row is not None, f"no row {metric!r} in\n{r.stdout}"
        cells = [c.strip() for c in row.strip("│").split("│")]
        assert cells == [metric, *(format_value(s[metric]) for s in summaries)], row


def test_compare_json_holds_every_summary_number(runs: list[Path], tmp_path: Path) -> None:
    plot = tmp_path / "plots" / "both.png"
    r = _swarm_compare(*map(str, runs), "--json", "--out", str(plot), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    table = json.loads(r.stdout)  # JSON only on stdout
    assert table["plot"] == str(plot)
    _assert_png_has_content(plot)
    assert [run["label"] for run in table["runs"]] == [d.name for d in runs]
    assert [run["mode"] for run in table["runs"]] == list(MODES)
    summaries = [_flat(load_summary(d)) for d in runs]
    assert list(table["metrics"]) == list(summaries[0])
    for metric, values in table["metrics"].items():
        assert values == [s[metric] for s in summaries], metric
    # The numbers a user compares, for the record (both modes are safe and complete).
    for s in summaries:
        assert (s["collisions"], s["reached"], s["deadlocks"], s["qp_failures"]) == (0, 5, 0, 0)


def test_compare_curves_agree_with_the_summaries(runs: list[Path]) -> None:
    for series in load_runs(runs):
        s = series.summary
        assert series.t_s.shape == series.min_separation_m.shape == series.reached.shape
        assert np.nanmin(series.min_separation_m) == pytest.approx(s["min_separation_m"], abs=1e-12)
        assert series.reached[0] == 0 and series.reached[-1] == s["reached"]
        assert np.all(np.diff(series.reached) >= 0)  # "at the goal for good": never decreases
        first_all = int(np.argmax(series.reached == series.n_robots))
        assert series.t_s[first_all] == pytest.approx(s["makespan_s"])


def test_a_run_without_summary_is_summarized_from_its_record(
    runs: list[Path], tmp_path: Path
) -> None:
    bare = tmp_path / "killed"
    bare.mkdir()
    shutil.copy(runs[0] / RECORD_FILE, bare / RECORD_FILE)
    series = load_run(bare)
    assert series.summary == summarize(read_record(bare))
    assert series.label == "killed"


def test_a_folder_that_is_not_a_run_exits_2_naming_it(
    runs: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    missing = tmp_path / "missing"
    for bad, why in ((empty, "has no record.msgpack"), (missing, "no such folder")):
        out = tmp_path / f"{bad.name}.png"
        assert main(["compare", str(runs[0]), str(bad), "--out", str(out)]) == Exit.BAD_INPUT
        err = capsys.readouterr().err
        assert str(bad) in err and why in err, err
        assert not out.exists()  # nothing written
    headerless = tmp_path / "headerless"  # a run killed before its record's header was written
    headerless.mkdir()
    (headerless / RECORD_FILE).write_bytes(b"")
    assert main(["compare", str(headerless), "--out", str(tmp_path / "h.png")]) == Exit.BAD_INPUT
    err = capsys.readouterr().err
    assert str(headerless) in err and "no header" in err, err


def test_labels_are_folder_names_made_unique() -> None:
    assert _labels([Path("/r/a"), Path("/r/b")]) == ["a", "b"]
    assert _labels([Path("/x/run"), Path("/y/run"), Path("/x/other")]) == [
        "x/run",
        "y/run",
        "x/other",
    ]

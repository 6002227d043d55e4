"""The benchmarks' targets as data (swarm.app.bench.targets): one definition per target, judged in
one place, and the page's fall-back for a JSON written before the verdicts were."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from swarm.app.bench.targets import (
    REALTIME_RUN,
    TARGETS,
    Target,
    check,
    checks_of,
    judge,
    measurement,
    verdict,
)

ROOT = Path(__file__).resolve().parents[3]

STEP = Target("step_p50_us", "step p50", "step_us.p50", "<=", 100.0, "µs")


def test_a_target_met() -> None:
    c = check(STEP, {"step_us": {"p50": 99.5}})
    assert (c["measured"], c["met"]) == (99.5, True)
    assert (c["name"], c["target"], c["comparison"], c["unit"]) == (
        "step_p50_us",
        100.0,
        "<=",
        "µs",
    )


def test_a_target_not_met() -> None:
    assert check(STEP, {"step_us": {"p50": 100.5}})["met"] is False


def test_a_missing_measurement_is_a_miss_unless_the_target_is_optional() -> None:
    assert check(STEP, {"step_us": {}})["measured"] is None
    assert check(STEP, {})["met"] is False
    optional = Target(
        "at_100", "factor at 100", "rows[robots=100].factor", ">=", 5.0, optional=True
    )
    assert check(optional, {"rows": [{"robots": 10, "factor": 9.0}]})["met"] is None
    assert check(optional, {"rows": [{"robots": 100, "factor": 4.0}]})["met"] is False


def test_paths_select_rows_and_count() -> None:
    result = {"rows": [{"mode": "state", "x": 1}, {"mode": "orca", "x": 2}, {"mode": "state"}]}
    assert measurement(result, "rows[mode=orca].x") == 2
    assert measurement(result, "len(rows[mode=state])") == 2
    assert measurement(result, "rows[mode=state]") == {"mode": "state", "x": 1}
    assert measurement(result, "len(rows[mode=none])") == 0
    assert measurement(result, "rows[mode=none].x") is None
    assert measurement({"flag": False}, "flag") is False  # a false measurement is not missing


def test_an_unknown_comparison_is_refused() -> None:
    with pytest.raises(ValueError, match="comparison"):
        Target("x", "x", "x", "=>", 1.0)


def test_verdict_ignores_unjudged_targets_and_is_none_without_any() -> None:
    assert verdict([{"met": True}, {"met": None}]) is True
    assert verdict([{"met": True}, {"met": False}]) is False
    assert verdict([{"met": None}]) is None


def test_judge_writes_targets_verdicts_and_met() -> None:
    result = judge(
        {
            "benchmark": "control",
            "control_step_us": {"p50": 90.0},
            "qp_solve_us": {"p50": 70.0},
            "ratio": 80.0,
        }
    )
    assert result["targets"] == {"control_step_p50_us": 100.0, "qp_p50_us": 60.0, "ratio_min": 50.0}
    assert [c["met"] for c in result["target_checks"]] == [True, False, True]
    assert result["met"] is False


def test_judge_leaves_met_out_when_nothing_was_measured() -> None:
    result = judge({"benchmark": "world", "rows": [{"robots": 10, "realtime_factor": 30.0}]})
    assert "met" not in result
    assert judge({"benchmark": "makespan", "rows": []}) == {"benchmark": "makespan", "rows": []}


def test_a_realtime_run_needs_every_target() -> None:
    run = {"collisions": 0, "late_command_share": 0.005, "world_status": 0}
    assert verdict([check(t, run) for t in REALTIME_RUN]) is True
    assert verdict([check(t, {**run, "late_command_share": 0.01}) for t in REALTIME_RUN]) is False
    assert verdict([check(t, {**run, "late_command_share": None}) for t in REALTIME_RUN]) is False
    assert verdict([check(t, {**run, "world_status": 1}) for t in REALTIME_RUN]) is False


@pytest.mark.parametrize("path", sorted((ROOT / "docs" / "bench").glob("*.json")), ids=str)
def test_the_definitions_agree_with_the_verdicts_of_the_shipped_json(path: Path) -> None:
    """docs/BENCHMARKS.md evaluates the definitions on JSON written before the verdicts were:
    they must reach the verdict that JSON recorded."""
    result = json.loads(path.read_text())
    if "met" not in result:
        return  # machine.json, makespan.json: no targets
    assert result["benchmark"] in TARGETS
    assert verdict(checks_of(result)) is result["met"]
    assert {t.name: t.value for t in TARGETS[result["benchmark"]]}.items() >= result.get(
        "targets", {}
    ).items()

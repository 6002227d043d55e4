"""swarm bench robustness's bookkeeping (no runs): the envelope reads only complete points, the
Burger verdict compares with the ideal run, and the cache key names a job exactly."""

from __future__ import annotations

from typing import Any

from swarm.app.bench.robustness import Job, _key, burger_verdict, envelope

SWEEPS: dict[str, tuple[float, ...]] = {"cmd_latency_s": (0.0, 0.05, 0.1)}


def _row(scenario: str, point: str, *, collisions: int = 0, **extra: Any) -> dict[str, Any]:
    row = {
        "scenario": scenario,
        "mode": "state",
        "point": point,
        "collisions": collisions,
        "obstacle_contacts": 0,
        "reached": 5,
        "robots": 5,
        "makespan_s": 20.0,
        "robust_margin_m": 0.0,
    }
    return {**row, **extra}


def test_the_envelope_ends_at_a_collision_and_at_a_point_not_fully_run() -> None:
    ideal = [_row("circle5", "ideal"), _row("circle10", "ideal")]
    lat05 = [_row("circle5", "cmd_latency_s=0.05"), _row("circle10", "cmd_latency_s=0.05")]
    lat10 = [_row("circle5", "cmd_latency_s=0.1")]  # circle10 not run: not measured
    env = envelope(ideal + lat05 + lat10, sweeps=SWEEPS, modes=("state",))["state"]
    assert env["cmd_latency_s"] == 0.05
    lat10.append(_row("circle10", "cmd_latency_s=0.1"))
    assert (
        envelope(ideal + lat05 + lat10, sweeps=SWEEPS, modes=("state",))["state"]["cmd_latency_s"]
        == 0.1
    )
    lat05[1]["collisions"] = 1  # a collision at 50 ms ends it at 0 whatever 100 ms did
    assert (
        envelope(ideal + lat05 + lat10, sweeps=SWEEPS, modes=("state",))["state"]["cmd_latency_s"]
        == 0.0
    )
    assert envelope([], sweeps=SWEEPS, modes=("state",))["state"]["cmd_latency_s"] is None


def test_the_burger_verdict_compares_with_the_ideal_run() -> None:
    rows = [
        _row("circle", "ideal", makespan_s=20.0),
        _row("circle", "turtlebot3", makespan_s=21.9),  # +9.5 %: holds
        _row("circle10", "ideal", makespan_s=20.0),
        _row("circle10", "turtlebot3", makespan_s=22.2),  # +11 %: does not
        _row("brake", "ideal", reached=0, makespan_s=None),
        _row("brake", "turtlebot3", reached=0, makespan_s=None),  # as ideal: holds
    ]
    v = burger_verdict(rows)
    assert [c["holds"] for c in v["checks"]] == [True, False, True]
    assert v["fails"] == ["circle10"] and v["all_safe"] is True and v["all_hold"] is False
    assert burger_verdict(rows, complete=False)["all_hold"] is None


def test_the_cache_key_changes_with_anything_that_defines_the_job() -> None:
    job: Job = ("circle5", {"layout": {"n": 5}}, "state", "ideal", {})
    assert _key(job) == _key(("circle5", {"layout": {"n": 5}}, "state", "ideal", {}))
    assert _key(job) != _key(("circle5", {"layout": {"n": 6}}, "state", "ideal", {}))
    assert _key(job) != _key(("circle5", {"layout": {"n": 5}}, "vision", "ideal", {}))

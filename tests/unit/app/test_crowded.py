"""Crowded exact-symmetric starts (issue 22): a bounded form of ``swarm bench crowded``.

Before the still-ring escape, 5 robots on a 0.7 m circle and 6 on 0.9 m closed into a still
ring at exactly the pair distance and stayed there (0/5 and 0/6 reached). Each case here is
one in-process lockstep run (bit-identical to a Zenoh lockstep run).
"""

from __future__ import annotations

import itertools
import math

import pytest

from swarm.app.bench.crowded import _case_row, bench_crowded, crowded_cases, radii_m
from swarm.app.bench.scenarios import case_label, min_radius_m


def test_the_sweep_starts_at_r_min_with_starts_0_8_m_apart() -> None:
    for n in (2, 5, 20):
        r0 = min_radius_m(n)
        assert 2.0 * r0 * math.sin(math.pi / n) == pytest.approx(0.8)
        rs = radii_m(n)
        assert rs[0] == pytest.approx(r0, abs=1e-4) and rs[-1] <= 5.0 < rs[-1] + 0.25
        assert all(b - a == pytest.approx(0.25) for a, b in itertools.pairwise(rs))


@pytest.mark.slow
@pytest.mark.parametrize(
    ("n", "radius_m", "mode"),
    [(5, 0.7, "state"), (6, 0.9, "state"), (8, 1.0453, "state"), (5, 0.7, "vision")],
)
def test_crowded_exact_circles_resolve(n: int, radius_m: float, mode: str) -> None:
    """0 collisions, 0 deadlocks, every robot home, no limit violation, within twice the
    straight crossing at v_max plus 10 s (a roundabout from a standing start)."""
    row = _case_row((n, radius_m, mode, {}))
    assert row["collisions"] == 0 and row["deadlocks"] == 0
    assert row["reached"] == n and row["limit_violations"] == 0
    assert row["passed"]
    assert row["makespan_s"] <= 2.0 * (2.0 * radius_m / 0.22) + 10.0


def test_bench_crowded_reports_each_case_and_rejects_bad_sizes() -> None:
    with pytest.raises(ValueError, match="sizes"):
        bench_crowded(sizes=(1,))
    res = bench_crowded(sizes=(2,), modes=("state",), max_radius_m=0.5, jobs=1)
    assert [r["scenario"] for r in res["rows"]] == ["circle2-r0.40"]
    assert res["failed_total"] == 0 and res["modes"]["state"]["failed"] == []


def test_a_resumed_sweep_runs_only_what_it_lacks_and_refuses_another_sweep() -> None:
    """Two radii of N = 2; the resumed half keeps its row as it was (a marker proves it was not
    run again) and the other case is run; a sweep with another step is refused."""
    full = bench_crowded(sizes=(2,), modes=("state",), max_radius_m=0.7, jobs=1)
    assert [r["scenario"] for r in full["rows"]] == ["circle2-r0.40", "circle2-r0.65"]
    half = {**full, "rows": [{**full["rows"][0], "kept": True}]}
    said: list[str] = []
    resumed = bench_crowded(
        sizes=(2,), modes=("state",), max_radius_m=0.7, jobs=1, resume=half, on_progress=said.append
    )
    assert said[0] == "resumed: 1 of 2 cases done, 1 left" and len(said) == 2
    assert resumed["rows"][0].get("kept") and "kept" not in resumed["rows"][1]
    # Lockstep: the same case gives the same row, but for the wall time it took.
    assert {**resumed["rows"][1], "wall_s": 0} == {**full["rows"][1], "wall_s": 0}
    with pytest.raises(ValueError, match=r"another sweep: step_m 0\.25 \(now 0\.3\)"):
        bench_crowded(sizes=(2,), modes=("state",), max_radius_m=0.7, step_m=0.3, resume=half)
    with pytest.raises(ValueError, match="not a crowded sweep"):
        bench_crowded(sizes=(2,), modes=("state",), resume={"benchmark": "quality"})


@pytest.mark.slow
@pytest.mark.parametrize("label", ["circle18-r2.55", "circle18-r4.30"])
def test_vision_crowds_of_18_keep_apart(label: str) -> None:
    """18 robots in mode vision, each case once a collision.

    On 2.55 m: occluded robots' fragments are moving tracks, and an infeasible QP with one
    among its rows took the acceleration along the heading that violated every row least,
    which drove two robots into each other (0.241 m). The fallback now keeps every robot's
    row no worse than braking would (after: 0.361 m).

    On 4.30 m: a robot had more tracks than QP rows and kept the first 12 in track order,
    leaving out a neighbour 0.35 m away (0.254 m). It now keeps the nearest (after: 0.355 m).
    """
    (radius_m,) = [r for n, r in crowded_cases([18]) if case_label(n, r) == label]
    row = _case_row((18, radius_m, "vision", {}))
    # Contact is 2r = 0.30 m; the sweep's passing vision cases dip to 0.335 m below the
    # 0.35 m barrier (perception error), so contact, not the barrier, is the bound.
    assert row["collisions"] == 0 and row["min_separation_m"] > 0.30
    assert row["reached"] == 18 and row["passed"]

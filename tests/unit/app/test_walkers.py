"""A walker crossing a mode-brake robot's path (issue 21): a bounded form of ``swarm bench
walkers``. Each case is one in-process lockstep run. Before moving obstacles were tracked the
rear-left walker arriving 3 s late left the robot driving on into it (surface clearance
−0.016 m, one contact); with the tracked velocity but without the swept segment it was −0.365 m.
"""

from __future__ import annotations

import pytest

from swarm.app.bench.walkers import DIRECTIONS, _case_row, bench_walkers, meet_time_s, walker_path


@pytest.fixture(scope="module")
def meet_s() -> float:
    return meet_time_s()


@pytest.mark.slow
@pytest.mark.parametrize(
    ("direction", "offset_s"),
    [("left", 0.0), ("rear-left", 3.0), ("head-on", 0.0), ("behind", 0.0), ("front-right", 2.0)],
)
def test_no_contact_with_a_walker_at_0_15_mps(
    direction: str, offset_s: float, meet_s: float
) -> None:
    row = _case_row((direction, 0.15, 0.3, offset_s, meet_s))
    assert row["contacts"] == 0, row
    assert row["min_clearance_m"] > 0.0 and row["limit_violations"] == 0


def test_walker_paths_meet_the_robot_and_reject_unknown_directions() -> None:
    for name in DIRECTIONS:
        (start, end), seconds = walker_path(
            name, speed_mps=0.1, radius_m=0.2, meet_s=9.5, offset_s=0.0
        )
        assert seconds > 0.0 and start != end
    (start, _), _ = walker_path("left", speed_mps=0.1, radius_m=0.2, meet_s=9.5, offset_s=0.0)
    assert start == pytest.approx([2.0, 0.95])  # 9.5 s of walking up from the meeting point
    with pytest.raises(ValueError, match="direction"):
        walker_path("up", speed_mps=0.1, radius_m=0.2, meet_s=9.5, offset_s=0.0)
    with pytest.raises(ValueError, match="directions"):
        bench_walkers(directions=("up",))

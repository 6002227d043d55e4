"""The staleness bound (swarm.staleness) against its derivation: two robots closing at top speed
for the unmodelled time the bound allows consume at most the safety margin, and one period more
would consume more than it (the bound is the largest whole number of ticks that is safe)."""

from __future__ import annotations

import math

import pytest

from swarm.staleness import SimRate, StalenessBound, command_is_fresh, stale_peer_is_near

BURGER = {"safety_margin_m": 0.05, "v_max_mps": 0.22, "dt_s": 0.02}


def test_burger_defaults() -> None:
    b = StalenessBound.of(**BURGER)
    assert b.budget_s == pytest.approx(0.05 / 0.44, rel=1e-12)  # 113.6 ms
    assert b.budget_ticks == 5
    assert b.command_ticks == 6  # one modelled tick + five unmodelled ones
    assert b.odom_age_max_s == pytest.approx(0.10, abs=1e-12)
    assert b.peer_age_max_s == pytest.approx(0.02 + 0.05 / 0.44, rel=1e-12)


@pytest.mark.parametrize(
    ("margin_m", "v_max_mps", "hz"),
    [(0.05, 0.22, 50.0), (0.1, 0.22, 50.0), (0.02, 0.5, 100.0), (0.3, 1.0, 10.0), (0.05, 2.0, 20)],
)
def test_unmodelled_motion_of_two_robots_stays_inside_the_margin(
    margin_m: float, v_max_mps: float, hz: float
) -> None:
    dt_s = 1.0 / hz
    b = StalenessBound.of(safety_margin_m=margin_m, v_max_mps=v_max_mps, dt_s=dt_s)
    unmodelled_s = (b.command_ticks - 1) * dt_s  # every applied tick after the modelled one
    assert 2 * v_max_mps * unmodelled_s <= margin_m * (1 + 1e-9)
    assert 2 * v_max_mps * (unmodelled_s + dt_s) > margin_m  # tight: one more tick is not safe
    # The agent brakes before the world would refuse its answer: its odometry bound leaves one
    # period for the step and the way back.
    assert b.odom_age_max_s + dt_s <= b.command_ticks * dt_s + 1e-12


def test_whole_number_budget_is_not_lost_to_rounding() -> None:
    # τ = 0.1 m / (2 · 0.5 m/s) = 0.1 s = 5 periods exactly (0.1 / 0.02 = 4.999… in floats)
    b = StalenessBound.of(safety_margin_m=0.1, v_max_mps=0.5, dt_s=0.02)
    assert b.budget_ticks == 5


def test_no_margin_accepts_only_the_modelled_tick() -> None:
    b = StalenessBound.of(safety_margin_m=0.0, v_max_mps=0.22, dt_s=0.02)
    assert (b.budget_ticks, b.command_ticks, b.odom_age_max_s) == (0, 1, 0.0)


@pytest.mark.parametrize(
    "bad",
    [
        {"safety_margin_m": -0.01, "v_max_mps": 0.22, "dt_s": 0.02},
        {"safety_margin_m": 0.05, "v_max_mps": 0.0, "dt_s": 0.02},
        {"safety_margin_m": 0.05, "v_max_mps": 0.22, "dt_s": 0.0},
        {"safety_margin_m": math.nan, "v_max_mps": 0.22, "dt_s": 0.02},
    ],
)
def test_bad_inputs_are_refused(bad: dict[str, float]) -> None:
    with pytest.raises(ValueError, match="staleness bound"):
        StalenessBound.of(**bad)


def test_command_freshness_window() -> None:
    assert [command_is_fresh(cmd_tick=100, tick=t, max_ticks=6) for t in range(98, 109)] == [
        False,  # 98, 99: a stamp from the future (a restarted agent, a forger)
        False,
        *([True] * 7),  # 100 … 106: its own tick, then up to six behind
        False,  # 107, 108: too old
        False,
    ]


def test_a_stale_peer_matters_only_when_it_could_close_the_gap() -> None:
    b = StalenessBound.of(**BURGER)
    v = BURGER["v_max_mps"]
    fresh = b.peer_age_max_s
    assert not stale_peer_is_near(gap_m=0.0, age_s=fresh, v_max_mps=v, bound=b)
    age = 0.2  # stale: both robots may close 2 · 0.22 · (0.2 + 0.12) = 0.1408 m meanwhile
    reach = 2 * v * (age + b.command_ticks * b.dt_s)
    assert stale_peer_is_near(gap_m=reach - 1e-6, age_s=age, v_max_mps=v, bound=b)
    assert not stale_peer_is_near(gap_m=reach + 1e-6, age_s=age, v_max_mps=v, bound=b)


def test_sim_rate_follows_a_world_that_runs_slower_than_real_time() -> None:
    rate = SimRate()
    assert rate.update(0.0, 100.0) == 1.0  # one sample: nothing known yet, real time assumed
    for k in range(1, 40):  # ticks of 20 ms sim every 80 ms wall: a quarter of real time
        r = rate.update(0.02 * k, 100.0 + 0.08 * k)
    assert r == pytest.approx(0.25, abs=1e-3)
    assert rate.update(0.02 * 40, 100.0 + 0.08 * 39 + 1e-4) == r  # a burst: no new evidence
    assert rate.update(0.02 * 41, None) == r  # unstamped: unchanged


def test_sim_rate_is_never_above_real_time_and_resets_with_the_world() -> None:
    rate = SimRate()
    rate.update(5.0, 100.0)
    assert rate.update(5.1, 100.01) == 1.0  # 0.1 s of sim in 10 ms of wall (a catch-up)
    rate.update(5.12, 100.1)
    assert rate.rate < 1.0
    assert rate.update(0.0, 100.2) == 1.0  # a restarted world: its clock starts again

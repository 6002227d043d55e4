"""Every ``swarm bench`` subcommand runs from the command line and writes its JSON (bounded
sizes here: the full benchmarks are for docs/BENCHMARKS.md, never timed in a test)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from tests.integration.procs import ENV

pytestmark = pytest.mark.timeout(300)


def bench(tmp_path: Path, *args: str) -> dict:
    out = tmp_path / f"{args[0]}.json"
    r = subprocess.run(
        [sys.executable, "-m", "swarm", "bench", *args, "--json", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=280,
        env=ENV,
        check=False,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    printed = json.loads(r.stdout)
    assert json.loads(out.read_text()) == printed
    return printed


def _measured(stats: dict, *, lo_us: float = 1.0, hi_us: float = 1e6) -> None:
    """A timing that was measured: ``lo_us ≤ p50 ≤ p99 < hi_us``. The defaults hold on any
    machine: a step is at least a Python call (1 µs) and under a second; a clock read in the
    wrong unit or a sample of nothing falls outside."""
    assert lo_us <= stats["p50"] <= stats["p99"] < hi_us, stats


def test_bench_control_and_perception(tmp_path: Path) -> None:
    ctl = bench(tmp_path, "control", "--samples", "300", "--naive-samples", "3")
    for key in ("control_step_us", "naive_step_us", "parked_step_us"):
        _measured(ctl[key])
    # The naive lab way rebuilds the Opti problem and calls ipopt every step: its target is
    # 50× slower than ours; 10× leaves room for three naive samples on a loaded machine.
    assert ctl["ratio"] >= 10.0
    assert ctl["ratio"] == pytest.approx(
        ctl["naive_step_us"]["p50"] / ctl["control_step_us"]["p50"]
    )
    # The targets, judged into the JSON: each verdict reads the value the JSON reports.
    checks = {c["name"]: c for c in ctl["target_checks"]}
    assert checks["control_step_p50_us"]["measured"] == ctl["control_step_us"]["p50"]
    assert checks["ratio_min"]["met"] == (ctl["ratio"] >= ctl["targets"]["ratio_min"])
    assert ctl["met"] == all(c["met"] for c in ctl["target_checks"])
    per = bench(tmp_path, "perception", "--samples", "30", "--robots-in-view", "4")
    assert per["tracks"] == 4  # every robot of the ring in view is tracked
    _measured(per["scan_to_command_us"])


def test_bench_world_rows_per_size(tmp_path: Path) -> None:
    r = bench(tmp_path, "world", "--robots", "10", "100", "--ticks", "20")
    assert [row["robots"] for row in r["rows"]] == [10, 100]
    for row in r["rows"]:
        assert 1.0 <= row["tick_us"] < 1e6 and row["lidar_tick_us"] >= 1.0
        # The mean tick pays for one LIDAR tick in five (10 Hz of 50 Hz; 1 % for rounding).
        assert row["lidar_tick_us"] / 5 <= 1.01 * row["tick_us"]
        assert row["realtime_factor"] == pytest.approx(20_000.0 / row["tick_us"], rel=0.01)
        # One thread's CPU time over an interval never exceeds the interval (0.1 µs rounding).
        assert 1.0 <= row["tick_cpu_us"] <= row["tick_us"] + 0.1
        assert row["realtime_factor_cpu"] == pytest.approx(20_000.0 / row["tick_cpu_us"], rel=0.01)
    assert isinstance(r["met"], bool)  # judged at N = 100
    assert r["met"] == (r["rows"][1]["realtime_factor"] >= r["targets"]["realtime_factor_at_100"])
    assert "met" not in bench(tmp_path, "world", "--robots", "10", "--ticks", "5")  # not judged


def test_bench_quality_one_entry_per_mode(tmp_path: Path) -> None:
    r = bench(tmp_path, "quality", "--quick", "--only", "headon", "--modes", "state")
    (row,) = r["rows"]
    assert row["scenario"] == "headon" and row["mode"] == "state"
    assert row["collisions"] == 0 and row["reached"] == 2 and row["deadlocks"] == 0
    # --control reaches the controller: with keep-right off (docs/theory/deadlock.md) the pair
    # still passes, but closer — 0.487 m against 0.585 m with the rule (that page's table).
    off = bench(
        tmp_path,
        "quality",
        "--only",
        "headon",
        "--modes",
        "state",
        "--control",
        '{"keep_right_accel_mps2": 1e-12}',
    )
    (row_off,) = off["rows"]
    assert row_off["reached"] == 2 and row_off["collisions"] == 0
    assert row_off["min_separation_m"] < row["min_separation_m"] - 0.05


def test_bench_makespan_compares_each_layout_with_the_baseline(tmp_path: Path) -> None:
    r = bench(tmp_path, "makespan", "--seeds", "1", "--jobs", "1")
    (row,) = r["rows"]
    assert row["scenario"] == "random8-seed0"  # the quality suite's first random layout
    assert row["state_collisions"] == 0 and row["state_deadlocks"] == 0
    assert row["ratio"] == pytest.approx(
        row["state_makespan_s"] / row["robotarium_makespan_s"], abs=1e-4
    )
    assert r["compared"] == 1 and r["state_failures"] == []
    assert r["state_no_slower"] == int(row["ratio"] <= 1.0)
    assert r["ratio"]["median"] == pytest.approx(row["ratio"], abs=1e-4)


def test_bench_robustness_sweeps_one_setting_at_a_time(tmp_path: Path) -> None:
    """The quick sweep on one layout: the ideal run, one value of each swept setting and the
    Burger profile; each run's [realism] is what its point says, and the envelope reads them."""
    cache = str(tmp_path / "cache")
    r = bench(
        tmp_path, "robustness", "--quick", "--only", "crossing6", "--modes", "state",
        "--parts", "sweep", "--cache", cache,
    )  # fmt: skip
    points = [row["point"] for row in r["rows"]]
    assert points == ["ideal", "cmd_latency_s=0.1", "pose_noise_std_m=0.03", "turtlebot3"]
    assert [row["realism"] for row in r["rows"]] == [
        {},
        {"cmd_latency_s": 0.1},
        {"pose_noise_std_m": 0.03},
        {"profile": "turtlebot3"},
    ]
    ideal, latency = r["rows"][0], r["rows"][1]
    assert ideal["reached"] == 6 and ideal["collisions"] == 0
    # 100 ms of latency changes the run (not the same trajectories as the ideal one).
    assert latency["min_separation_m"] != ideal["min_separation_m"]
    env = r["envelope"]["state"]
    safe = [row["collisions"] == 0 and row["obstacle_contacts"] == 0 for row in r["rows"]]
    assert env["cmd_latency_s"] == (0.1 if safe[0] and safe[1] else 0.0 if safe[0] else None)
    assert env["turtlebot3"] == safe[3]
    assert set(r["targets"]) == {
        "state_latency_envelope_s",
        "state_noise_envelope_m",
        "state_turtlebot3_safe",
        "burger_shipped_safe",
        "burger_shipped_hold",
    }
    # The Peer mode's margin grows by the pair bound for the localization noise (4.29 √2 σ_w,
    # σ_w what the odometry filter leaves of σ: at an ideal base its gain is the floor
    # K = 1 − e^(−dt/0.5 s) and σ_w = σ √(K/(2 − K)), docs/theory/robust.md), by nothing for a
    # compensated latency; the ideal run's by nothing.
    margins = [row["robust_margin_m"] for row in r["rows"]]
    assert margins[0] == 0.0 and margins[1] == pytest.approx(0.0)
    k = 1.0 - math.exp(-0.02 / 0.5)
    assert margins[2] == pytest.approx(4.2919 * 2**0.5 * 0.03 * math.sqrt(k / (2 - k)), rel=1e-3)
    # Resumable: the cache holds every run, and a run from it alone gives the same rows.
    again = bench(
        tmp_path, "robustness", "--quick", "--only", "crossing6", "--modes", "state",
        "--parts", "sweep", "--cache", cache, "--cached-only",
    )  # fmt: skip
    assert again["rows"] == r["rows"] and again["missing"] == []


def test_bench_robustness_burger_check(tmp_path: Path) -> None:
    """The Burger check on head-on: the ideal run and the profile's, compared (the verdict is
    complete, so the targets are judged)."""
    r = bench(tmp_path, "robustness", "--quick", "--parts", "burger", "--only", "headon")
    b = r["burger"]
    assert [row["point"] for row in b["rows"]] == ["ideal", "turtlebot3"]
    (c,) = b["checks"]
    assert c["scenario"] == "headon" and c["mode"] == "state"
    ideal, burger = b["rows"]
    ratio = burger["makespan_s"] / ideal["makespan_s"]
    assert c["makespan_ratio"] == pytest.approx(ratio, abs=1e-4)
    assert c["robust_margin_m"] > 0.08  # the pair bound of the profile: 87.9 mm + 0.8 mm
    assert b["all_safe"] == c["safe"]
    checks = {x["name"]: x for x in r["target_checks"]}
    assert checks["burger_shipped_safe"]["met"] == c["safe"]


def test_bench_walkers_one_case_from_the_command_line(tmp_path: Path) -> None:
    """One walker case (left, 0.15 m/s, r = 0.2 m, on time): its row, the per-direction
    summary and the no-contact target judged on it."""
    r = bench(
        tmp_path,
        "walkers",
        "--directions",
        "left",
        "--speeds",
        "0.15",
        "--radii",
        "0.2",
        "--offsets",
        "0",
        "--jobs",
        "1",
    )
    (row,) = r["rows"]
    assert row["case"] == "left-v0.15-r0.2-dt+0" and row["contacts"] == 0
    assert r["directions"]["left"]["min_clearance_m_at_target"] == row["min_clearance_m"] > 0.0
    assert r["contacts_at_target"] == 0 and r["met"] is True


def refused(*args: str) -> str:
    """``swarm bench ARGS`` must exit 2 (bad input, nothing run); returns its stderr."""
    r = subprocess.run(
        [sys.executable, "-m", "swarm", "bench", *args, "--json"],
        capture_output=True,
        text=True,
        timeout=60,
        env=ENV,
        check=False,
    )
    assert r.returncode == 2, r.stderr[-2000:]
    return r.stderr


def test_bench_makespan_rejects_bad_input() -> None:
    assert "seeds" in refused("makespan", "--seeds", "0")
    assert "control.k1_per_s" in refused("makespan", "--control", '{"k1_per_s": -1}')


def test_bench_quality_rejects_an_unknown_entry() -> None:
    assert "nope" in refused("quality", "--only", "nope")
    assert "nope" in refused("robustness", "--only", "nope")
    assert "nope" in refused("walkers", "--directions", "nope")


def test_bench_load_e2e_and_scale_over_zenoh(tmp_path: Path) -> None:
    """Real processes: a 3-agent realtime swarm for a few seconds, as each subcommand runs it."""
    load = bench(tmp_path, "load", "--agents", "3", "--seconds", "6")
    assert load["agents"] == 3 and load["collisions"] == 0
    assert load["processes"]["agent"]["processes"] == 3
    assert load["processes"]["agent"]["peak_rss_mib_max"] > 20  # a Python with numpy and zenoh
    # One latency sample per command answered: at least one second of 50 Hz commands from every
    # agent (start-up and a loaded machine take some of the six), at most every tick of the run.
    lat = load["e2e_latency_us"]
    assert 3 * 50 * 1 <= lat["samples"] <= 3 * 50 * (6 + 1), lat
    _measured(lat)
    assert load["met"] == (
        load["world_status"] == 0 and load["collisions"] == 0 and load["late_command_share"] < 0.01
    )
    # What a step cost each agent, from the load line it logs at exit: some CPU, some wake-ups.
    tick = load["agent_tick"]
    assert tick["agents"] == 3 and tick["cpu_ms_per_step_median"] > 0, tick
    assert tick["voluntary_switches_per_step"] > 0, tick
    locked = bench(tmp_path, "load", "--agents", "2", "--seconds", "2", "--lockstep")
    assert locked["clock"] == "lockstep" and locked["late_commands"] == 0, locked
    assert locked["agent_tick"]["agents"] == 2 and locked["agent_tick"]["peers_read_per_step"] > 0
    e2e = bench(tmp_path, "e2e", "--agents", "2", "--seconds", "4", "--floor-samples", "25")
    assert [row["agents"] for row in e2e["rows"]] == [2]
    # The transport floor: 25 round trips through its own router and echo process, over a
    # reliable link (none lost), each one a real two-hop round trip.
    floor = e2e["transport_floor_us"]
    assert floor == e2e["transport_floor_routes_us"]["routed"]
    # And without the router (peer), from shared memory (peer-shm): the same round trips.
    for route, measured in e2e["transport_floor_routes_us"].items():
        assert (measured["route"], measured["samples"], measured["lost"]) == (route, 25, 0)
        _measured(measured)
    # A command makes the same two-hop round trip and a control step on top: its latency is
    # not below the floor (half of it: the two are measured at different moments).
    latency = e2e["rows"][0]["e2e_latency_us"]
    _measured(latency)
    assert latency["p50"] >= 0.5 * floor["p50"], (latency, floor)
    scale = bench(tmp_path, "scale", "--start", "2", "--step", "2", "--max", "2", "--seconds", "4")
    assert [row["agents"] for row in scale["rows"]] == [2]
    assert scale["largest_realtime_agents"] in (0, 2)
    assert scale["largest_realtime_agents"] == (2 if scale["rows"][0]["ok"] else 0)

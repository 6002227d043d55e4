"""``swarm bench scale``'s overload sweep without running a swarm: which sizes it runs (every one
through --max with --keep-going), how it judges them, the agents' counters read from their
logs, the CPU hogs started and killed, and the flags."""

from __future__ import annotations

from typing import Any

import pytest

from swarm.app.bench import load
from swarm.app.bench.targets import judge
from swarm.app.cli import build_parser


def _fake_runs(monkeypatch: pytest.MonkeyPatch, collisions: dict[int, int]) -> list[int]:
    ran: list[int] = []

    def run_realtime(*, n: int, hogs: int, **_: Any) -> dict[str, Any]:
        ran.append(n)
        late = 0.0 if n <= 24 else 0.9  # past 24 agents the late-command target is missed
        return {
            "agents": n,
            "collisions": collisions.get(n, 0),
            "late_command_share": late,
            "stale_brakes": 1,
            "stale_commands": 2,
            "late_ticks": 3,
            "peers_heard_per_agent_tick": {"mean": 7.0, "max": 9.0},
            "ok": late < 0.01 and collisions.get(n, 0) == 0,
        }

    monkeypatch.setattr(load, "run_realtime", run_realtime)
    return ran


def test_keep_going_runs_every_size_and_judges_collisions_at_each(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    ran = _fake_runs(monkeypatch, {56: 2})
    result = judge(
        load.bench_scale(start=24, step=8, maximum=64, seconds=1.0, keep_going=True, say=print)
    )
    assert ran == [24, 32, 40, 48, 56, 64]
    assert result["largest_realtime_agents"] == 24  # the last size before the first miss
    assert result["collisions_max"] == 2
    verdicts = {c["name"]: c["met"] for c in result["target_checks"]}
    assert verdicts["collisions_at_every_size"] is False


def test_without_keep_going_the_first_miss_ends_the_sweep(monkeypatch: pytest.MonkeyPatch) -> None:
    ran = _fake_runs(monkeypatch, {})
    result = load.bench_scale(start=24, step=8, maximum=64, seconds=1.0, say=print)
    assert ran == [24, 32] and result["collisions_max"] == 0


def test_a_bad_range_is_refused() -> None:
    with pytest.raises(ValueError, match="--start"):
        load.bench_scale(start=24, step=0, maximum=64, seconds=1.0, say=print)


def test_cpu_hogs_run_for_the_block_and_are_killed_after() -> None:
    with load.cpu_hogs(2) as hogs:
        assert len(hogs) == 2 and all(h.poll() is None for h in hogs)
    assert all(h.returncode is not None for h in hogs)


def test_the_sweep_and_the_load_case_parse() -> None:
    p = build_parser()
    a = p.parse_args(
        [
            "bench",
            "scale",
            "--start",
            "24",
            "--step",
            "8",
            "--max",
            "64",
            "--keep-going",
            "--cpu-hogs",
            "0",
        ]
    )
    assert (a.start, a.step, a.max, a.keep_going, a.cpu_hogs) == (24, 8, 64, True, 0)
    a = p.parse_args(["bench", "load", "--agents", "20", "--cpu-hogs", "2"])
    assert (a.agents, a.cpu_hogs) == (20, 2)
    with pytest.raises(SystemExit):
        p.parse_args(["bench", "load", "--cpu-hogs", "-1"])

"""Realtime swarms as benchmarks: ``swarm bench load | scale`` (and the runs of ``e2e``).

Each measurement is one real run: the embedded router, the world in realtime (50 Hz) and N agent
processes over Zenoh (:func:`swarm.app.launcher.run_zenoh`), on the ``circle`` layout scaled to
N robots (:func:`swarm.app.bench.scenarios.circle_table`) or, ``--layout tiles``, on circles of
8 at a constant density (:func:`~swarm.app.bench.scenarios.tiles_table`). Each row also gives
the Peers an agent is delivered per tick, counted on the record (:func:`peers_per_tick`). While
it runs, every child process is sampled from ``/proc`` once a second (CPU time, peak resident
memory); the run's own summary gives collisions, the late-command share and the world's e2e
latency (odom published → the matching cmd_vel received), the world's overload counters
(``stale_commands``, ``late_ticks``) and the agents' (``stale_brakes``, ``overruns``, reported
in their telemetry). ``cpu_hogs`` busy loops run beside the swarm for the whole run (a machine
that others load too).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from swarm.app.bench.scenarios import LAYOUTS
from swarm.app.bench.targets import REALTIME_RUN, evaluate, verdict
from swarm.app.launcher import run_zenoh
from swarm.interest import CellGrid, peers_heard
from swarm.metrics import load_summary, summarize, write_summary
from swarm.modes import mode_spec
from swarm.record import read_record
from swarm.scenario import Scenario, parse_scenario

PROGRESS_PERIOD_S = 5.0  # one progress line per this much wall time
_CLK_TCK = os.sysconf("SC_CLK_TCK")
_PAGE_KIB = 1  # VmHWM is reported in kB already


@dataclass
class ProcStats:
    """CPU and peak memory of one child process, from /proc (Linux)."""

    name: str
    cpu_s: float = 0.0
    peak_rss_mib: float = 0.0
    first_cpu_s: float | None = None  # at the first sample: start-up (imports, JIT) excluded
    first_t_s: float = 0.0
    last_t_s: float = 0.0

    def steady_cpu_share(self) -> float:
        """CPU share of one core between the first and the last sample."""
        span = self.last_t_s - self.first_t_s
        if self.first_cpu_s is None or span <= 0:
            return math.nan
        return (self.cpu_s - self.first_cpu_s) / span


@dataclass
class ChildSampler:
    """Samples every direct child of this process: call :meth:`sample` now and then."""

    period_s: float = 1.0
    stats: dict[int, ProcStats] = field(default_factory=dict)
    _next: float = 0.0

    def sample(self, *, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now < self._next:
            return
        self._next = now + self.period_s
        me = os.getpid()
        for entry in os.scandir("/proc"):
            if not entry.name.isdigit():
                continue
            try:
                stat = Path(entry.path, "stat").read_text()
                # comm may hold spaces and parentheses: split after the last ')'
                fields_ = stat[stat.rindex(")") + 2 :].split()
                if int(fields_[1]) != me:
                    continue
                cpu_s = (int(fields_[11]) + int(fields_[12])) / _CLK_TCK
                status = Path(entry.path, "status").read_text()
                hwm = re.search(r"VmHWM:\s+(\d+) kB", status)
                cmdline = Path(entry.path, "cmdline").read_bytes().split(b"\0")
            except (OSError, ValueError):
                continue  # exited between the listing and the read
            pid = int(entry.name)
            st = self.stats.setdefault(pid, ProcStats(_role(cmdline)))
            st.cpu_s = max(st.cpu_s, cpu_s)
            if st.first_cpu_s is None:
                st.first_cpu_s, st.first_t_s = cpu_s, now
            st.last_t_s = now
            if hwm:
                st.peak_rss_mib = max(st.peak_rss_mib, int(hwm.group(1)) * _PAGE_KIB / 1024.0)

    def by_role(self) -> dict[str, dict[str, float]]:
        """Per role (router, world, agent): processes, steady CPU share of one core (from the
        first sample, taken once the world ticks, to the last), CPU seconds in all (start-up
        included) and peak MiB — for the agents, the mean and max over the agent processes."""
        out: dict[str, dict[str, float]] = {}
        for role in ("router", "world", "agent", "dashboard"):
            group = [s for s in self.stats.values() if s.name == role]
            if not group:
                continue
            cpu = [s.steady_cpu_share() for s in group]
            mem = [s.peak_rss_mib for s in group]
            out[role] = {
                "processes": len(group),
                "cpu_share_mean": round(sum(cpu) / len(cpu), 4),
                "cpu_share_max": round(max(cpu), 4),
                "cpu_s_total_mean": round(sum(s.cpu_s for s in group) / len(group), 2),
                "peak_rss_mib_mean": round(sum(mem) / len(mem), 1),
                "peak_rss_mib_max": round(max(mem), 1),
            }
        return out


def _role(cmdline: list[bytes]) -> str:
    args = [a.decode(errors="replace") for a in cmdline]
    if "-m" in args and args.index("-m") + 1 < len(args):
        module = args[args.index("-m") + 1]
        if module == "swarm" and "router" in args:
            return "router"
        return {"agent": "agent", "world": "world", "dashboards": "dashboard"}.get(module, module)
    return "other"


@contextlib.contextmanager
def cpu_hogs(count: int) -> Iterator[list[subprocess.Popen[bytes]]]:
    """``count`` busy-loop processes for the duration of the block, killed after."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]
    try:
        yield hogs
    finally:
        for hog in hogs:
            hog.kill()
        for hog in hogs:
            hog.wait()


def run_realtime(
    *,
    n: int,
    seconds: float,
    mode: str = "state",
    out_dir: Path | None = None,
    on_progress: Callable[[str], None] | None = None,
    hogs: int = 0,
    layout: str = "circle",
    lockstep: bool = False,
) -> dict[str, Any]:
    """One realtime run of ``n`` agent processes for ``seconds`` (beside ``hogs`` busy loops),
    on ``layout`` (swarm.app.bench.scenarios.LAYOUTS);
    its figures as a dict, ``ok`` when the run met every target of a realtime run
    (swarm.app.bench.targets.REALTIME_RUN). ``lockstep``: the same swarm on the world's
    lockstep clock instead (what an agent's tick costs, without realtime's deadlines)."""
    table = LAYOUTS[layout](n=n, seconds=seconds, mode=mode)
    scenario: Scenario = parse_scenario(table, source=table["name"])
    run_dir = out_dir or Path(tempfile.mkdtemp(prefix=f"swarm-bench-{n}-"))
    run_dir.mkdir(parents=True, exist_ok=True)
    scenario_file = run_dir / "scenario.toml"
    scenario_file.write_text(tomli_w.dumps(table))
    sampler = ChildSampler()

    said = [-math.inf]

    def progress(p: Any) -> None:
        sampler.sample()
        now = time.monotonic()
        if on_progress is not None and now - said[0] >= PROGRESS_PERIOD_S:
            said[0] = now
            on_progress(f"N={n}: t={p.t_s:5.1f}/{seconds:.0f} s, reached {p.reached}/{n}")

    with cpu_hogs(hogs):
        status = run_zenoh(
            scenario, scenario_file, run_dir, realtime=not lockstep, on_progress=progress
        ).world_status
    summary_file = run_dir / "summary.json"
    if not summary_file.exists():  # the world died before writing its summary: from the record
        write_summary(summarize(read_record(run_dir)), summary_file)
    summary = load_summary(summary_file)
    row = {
        "agents": n,
        "mode": mode,
        "layout": layout,
        "clock": "lockstep" if lockstep else "realtime",
        "seconds": seconds,
        "cpu_hogs": hogs,
        "wall_time_s": summary.get("wall_time_s"),  # > seconds: the world ran slower (late ticks)
        "world_status": status,
        "collisions": summary["collisions"],
        "min_separation_m": summary["min_separation_m"],
        "reached": summary["reached"],
        "late_commands": summary.get("late_commands"),
        "late_command_share": summary.get("late_command_share"),
        "watchdog_stops": summary.get("watchdog_stops"),
        "hold_stops": summary.get("hold_stops"),
        "stale_commands": summary.get("stale_commands"),
        "late_ticks": summary.get("late_ticks"),
        # The agents' counts, from their telemetry (only agents count these two).
        "stale_brakes": summary.get("stale_brakes", 0),
        "overruns": summary.get("overruns", 0),
        "e2e_latency_us": summary.get("e2e_latency_us"),
        "peers_heard_per_agent_tick": peers_per_tick(scenario, run_dir),
        "agent_tick": agent_load(run_dir),
        "processes": sampler.by_role(),
        "cpus": os.cpu_count(),
        "run_dir": str(run_dir),
    }
    row["ok"] = verdict(evaluate(REALTIME_RUN, row)) is True
    return row


def agent_load(run_dir: Path) -> dict[str, float] | None:
    """What a tick costs an agent process, from the ``load`` line each agent logs at exit
    (agent.node): CPU per step over every thread (ms; median and max over the agents), and
    per step the context switches (``voluntary``: a thread went to sleep, one wake-up each;
    ``involuntary``: preempted) and the Peers read (medians). None when no agent stepped."""
    rows = []
    for path in sorted((run_dir / "logs").glob("agent*.log")):
        for line in path.read_text(errors="replace").splitlines():
            at = line.find('{"event": "load"')
            if at >= 0:
                row = json.loads(line[at:])
                if row.get("steps"):
                    rows.append(row)
    if not rows:
        return None

    def per_step(key: str, scale: float = 1.0) -> list[float]:
        return [scale * r.get(key, math.nan) / r["steps"] for r in rows]

    cpu_ms = per_step("cpu_s", 1e3)
    return {
        "agents": len(rows),
        "cpu_ms_per_step_median": round(statistics.median(cpu_ms), 3),
        "cpu_ms_per_step_max": round(max(cpu_ms), 3),
        "voluntary_switches_per_step": round(statistics.median(per_step("voluntary_switches")), 2),
        "involuntary_switches_per_step": round(
            statistics.median(per_step("involuntary_switches")), 2
        ),
        "peers_read_per_step": round(statistics.median(per_step("peers_received")), 2),
    }


def peers_per_tick(scenario: Scenario, run_dir: Path) -> dict[str, float] | None:
    """The Peers each agent is delivered per tick (mean over agents; its mean and max over the
    run), from the record's trajectories and the cells each agent subscribes to
    (swarm.interest): a count that does not depend on the machine's load. None in a mode
    that reads no Peers."""
    if not mode_spec(scenario.mode).reads_peers:
        return None
    pose = read_record(run_dir).pose
    grid = CellGrid.of(scenario.control, v_max_mps=scenario.robot.v_max_mps)
    heard = peers_heard([[(float(x), float(y)) for x, y, _ in tick] for tick in pose], grid)
    if not heard:
        return None
    return {"mean": round(sum(heard) / len(heard), 2), "max": round(max(heard), 2)}


def bench_load(
    *,
    agents: int,
    seconds: float,
    mode: str = "state",
    hogs: int = 0,
    layout: str = "circle",
    lockstep: bool = False,
    say: Callable[[str], None],
) -> dict[str, Any]:
    """One realtime run of ``agents`` agent processes (its ``ok`` becomes the targets' verdict);
    ``lockstep``: on the world's lockstep clock."""
    result = {
        "benchmark": "load",
        **run_realtime(
            n=agents,
            seconds=seconds,
            mode=mode,
            on_progress=say,
            hogs=hogs,
            layout=layout,
            lockstep=lockstep,
        ),
    }
    del result["ok"]
    return result


def bench_scale(
    *,
    start: int,
    step: int,
    maximum: int,
    seconds: float,
    mode: str = "state",
    keep_going: bool = False,
    hogs: int = 0,
    layout: str = "circle",
    say: Callable[[str], None],
) -> dict[str, Any]:
    """Grow the swarm by ``step`` agent processes until a realtime run misses a target of a
    realtime run (a collision, too many late commands) — with ``keep_going`` on through
    ``maximum`` (an overload sweep: past capacity it must slow down or stop, never collide).
    The largest N before the first miss is the result; ``collisions_max`` the most collisions
    of any run."""
    if start < 1 or step < 1 or maximum < start:
        raise ValueError(
            f"scale: need 1 ≤ --start ≤ --max and --step ≥ 1, got {start}, {step}, {maximum}"
        )
    runs, best, missed = [], 0, False
    for n in range(start, maximum + 1, step):
        r = run_realtime(n=n, seconds=seconds, mode=mode, on_progress=say, hogs=hogs, layout=layout)
        runs.append(r)
        say(
            f"N={n}: late share {r['late_command_share']}, collisions {r['collisions']}, "
            f"stale brakes {r['stale_brakes']}, stale commands {r['stale_commands']}, "
            f"late ticks {r['late_ticks']}, Peers heard per agent per tick "
            f"{r['peers_heard_per_agent_tick']}"
        )
        missed = missed or not r["ok"]
        if not missed:
            best = n
        elif not keep_going:
            break
    return {
        "benchmark": "scale",
        "mode": mode,
        "layout": layout,
        "cpu_hogs": hogs,
        "largest_realtime_agents": best,
        "collisions_max": max(r["collisions"] for r in runs),
        "rows": runs,
    }

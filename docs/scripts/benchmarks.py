"""Run every ``swarm bench`` subcommand once and write docs/BENCHMARKS.md from the results.

    .venv/bin/python docs/scripts/benchmarks.py            # everything (~25 min on 2 cores)
    .venv/bin/python docs/scripts/benchmarks.py --render   # re-render from docs/bench/*.json

Each benchmark's JSON is kept in ``docs/bench/NAME.json`` (exactly what ``swarm bench NAME
--json`` prints), the plots in ``docs/img/bench/``. Run it on a quiet machine: the realtime
benchmarks (e2e, scale, load) share the CPU with whatever else runs.

The targets and their verdicts come from each JSON (``target_checks``, swarm.app.bench.targets);
a JSON written before it held them is judged by the same definitions here. The module is long
because the page's prose lives in it, one function per section beside the numbers it quotes.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from swarm.app.bench.robustness import suite_group
from swarm.app.bench.targets import SYMBOLS, TARGETS, Target, checks_of, target

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "bench"
IMG = ROOT / "docs" / "img" / "bench"
PAGE = ROOT / "docs" / "BENCHMARKS.md"

# name → the command line after `swarm bench` (the commands the page quotes)
RUNS: dict[str, list[str]] = {
    "control": ["control"],
    "perception": ["perception"],
    "world": ["world", "--robots", "10", "50", "100", "200", "500", "1000"],
    "e2e": ["e2e", "--agents", "5", "10", "20"],
    "load": ["load", "--agents", "32", "--seconds", "60"],
    "load-vision": ["load", "--agents", "32", "--seconds", "60", "--mode", "vision"],
    "scale": ["scale", "--start", "4", "--step", "4"],
    "scale-vision": ["scale", "--mode", "vision"],
    "overload": ["scale", "--start", "24", "--step", "8", "--max", "64", "--keep-going"],
    "overload-hogs": ["load", "--agents", "20", "--seconds", "30", "--cpu-hogs", "2"],
    "quality": ["quality"],
    "makespan": ["makespan", "--seeds", "96"],
    "crowded": ["crowded", "--modes", "state"],
    "crowded-vision": ["crowded", "--modes", "vision"],
    # Their section: docs/bench/notes/walkers.md (a plain `swarm bench walkers` runs both).
    "walkers": ["walkers", "--offsets", "0"],
    "walkers-offsets": ["walkers", "--offsets", "-2", "2", "--speeds", "0.15", "0.1"],
    "robustness": ["robustness", "--cache", "runs/robustness-cache"],  # resumable
}


def run_all(names: list[str]) -> None:
    DATA.mkdir(parents=True, exist_ok=True)
    for name in names:
        args = RUNS[name]
        t0 = time.monotonic()
        print(f"swarm bench {' '.join(args)} ...", file=sys.stderr, flush=True)
        subprocess.run(
            [sys.executable, "-m", "swarm", "bench", *args, "--out", str(DATA / f"{name}.json")],
            check=True,
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
        )
        print(f"  {time.monotonic() - t0:.0f} s", file=sys.stderr)
    (DATA / "machine.json").write_text(json.dumps(machine(), indent=2) + "\n")


def machine() -> dict[str, Any]:
    cpu = "unknown"
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            cpu = line.split(":", 1)[1].strip()
            break
    import os

    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "memory_gib": round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30, 1),
        "python": platform.python_version(),
        "os": platform.platform(),
        "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
    }


def agent_ms(agents: int) -> str:
    """CPU per agent per 50 Hz tick in the e2e row with ``agents`` agents, e.g. '1.2 ms'."""
    e2e = load("e2e") or {"rows": []}
    for r in e2e["rows"]:
        if r["agents"] == agents and "agent" in r["processes"]:
            return f"{r['processes']['agent']['cpu_share_mean'] * 20.0:.2f} ms"
    return "?"


def load(name: str) -> Any:
    path = DATA / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


def floor_text() -> str:
    """The transport floor's p50 from the e2e run, e.g. '0.62 ms' ('—' without one)."""
    floor = (load("e2e") or {}).get("transport_floor_us")
    return f"{floor['p50'] / 1000:.2f} ms" if floor else "—"


def fmt(x: Any, digits: int = 1) -> str:
    if x is None:
        return "—"
    if isinstance(x, float):
        return f"{x:.{digits}f}"
    return str(x)


def show(value: Any, unit: str = "") -> str:
    """A target's value or measurement with its unit: '100 µs', '1 %', '137×', 'yes'."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if unit == "share":
        return f"{value * 100:.3g} %"
    text = f"{value:.0f}" if isinstance(value, float) and abs(value) >= 100 else f"{value:.3g}"
    if isinstance(value, int):
        text = str(value)
    return text + unit if unit in ("", "×") else f"{text} {unit}"


def target_text(t: Target | dict[str, Any]) -> str:
    """'control step p50 ≤ 100 µs', from a definition or a verdict of the JSON."""
    if isinstance(t, Target):
        t = {"label": t.label, "comparison": t.comparison, "target": t.value, "unit": t.unit}
    if t["target"] is True and t["comparison"] == "==":
        return str(t["label"])  # a property that holds or not: "collision-free"
    return f"{t['label']} {SYMBOLS[t['comparison']]} {show(t['target'], t['unit'])}"


def targets_text(result: dict[str, Any]) -> str:
    """Each target of a benchmark's JSON, what it measured and whether that met it (the JSON's
    own verdicts; for a JSON written before it held them, the same definitions evaluated now)."""
    parts = []
    for c in checks_of(result):
        if c["met"] is None:
            verdict = "not measured"
        else:
            verdict = f"{show(c['measured'], c['unit'])}, {'met' if c['met'] else '**NOT met**'}"
        parts.append(f"{target_text(c)} — {verdict}")
    return "Targets: " + "; ".join(parts) + "."


def realtime_targets_text() -> str:
    """The targets every realtime run is judged by, e.g. 'collisions = 0, late-command share
    < 1 %, world exit status = 0'."""
    return ", ".join(target_text(t) for t in TARGETS["load"])


def e2e_target_text() -> str:
    """The e2e target as the prose quotes it, e.g. '≤ 1 ms'."""
    t = target("e2e", "e2e_p50_us_at_20")
    return f"{SYMBOLS[t.comparison]} {float(t.value) / 1000:g} ms"


def table(header: list[str], rows: list[list[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += [
        "| " + " | ".join(fmt(v) if not isinstance(v, str) else v for v in r) + " |" for r in rows
    ]
    return "\n".join(lines)


def save(fig: Any, name: str) -> str:
    """Write a benchmark figure to docs/img/bench/NAME and close it; returns NAME."""
    fig.tight_layout()
    fig.savefig(IMG / name, dpi=120)
    plt.close(fig)
    return name


def plot_world(world: dict[str, Any]) -> str:
    rows = world["rows"]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    n = [r["robots"] for r in rows]
    ax.plot(
        n, [r["tick_us"] * 1e-3 for r in rows], "o-", label="world tick (mean, LIDAR amortized)"
    )
    ax.plot(n, [r["lidar_tick_us"] * 1e-3 for r in rows], "s--", label="LIDAR tick (360 beams × N)")
    ax.axhline(20.0, color="grey", lw=0.8, ls=":", label="50 Hz period")
    factor = target("world", "realtime_factor_at_100").value
    ax.axhline(20.0 / factor, color="red", lw=0.8, ls=":", label=f"real-time factor {factor:g}")
    ax.set_xlabel("robots N")
    ax.set_ylabel("ms")
    ax.set_title("world tick cost vs N")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return save(fig, "world_tick.png")


def plot_quality(quality: dict[str, Any]) -> str:
    rows = quality["rows"]
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    modes = list(dict.fromkeys(r["mode"] for r in rows))
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    width = 0.8 / max(1, len(modes))
    for k, mode in enumerate(modes):
        by = {r["scenario"]: r for r in rows if r["mode"] == mode}
        xs = [i + (k - (len(modes) - 1) / 2) * width for i in range(len(scenarios))]
        mk = [
            by[s]["makespan_s"] if s in by and by[s]["makespan_s"] is not None else 0.0
            for s in scenarios
        ]
        sep = [
            by[s]["min_separation_m"] if s in by and by[s]["min_separation_m"] is not None else 0.0
            for s in scenarios
        ]
        a1.bar(xs, mk, width, label=mode)
        a2.bar(xs, sep, width, label=mode)
    a1.set_ylabel("makespan s\n(0: not every robot arrived)")
    a2.set_ylabel("min separation m")
    a2.axhline(0.30, color="red", lw=0.8, ls=":", label="contact (2r)")
    a2.set_xticks(range(len(scenarios)))
    a2.set_xticklabels(scenarios, rotation=45, ha="right", fontsize=8)
    a1.legend(fontsize=8)
    a2.legend(fontsize=8)
    a1.set_title("quality suite: makespan and min separation per controller")
    for a in (a1, a2):
        a.grid(alpha=0.3, axis="y")
    return save(fig, "quality.png")


# `swarm bench makespan --seeds 32 --control JSON` runs quoted on the page (the machine of
# docs/bench/machine.json); "circles": `swarm bench quality --modes state --control JSON
# --only circle2 circle3 circle4 circle6 circle8 circle12 circle16 circle20`.
SWEEP = [
    ["previous rule: keep right throughout", "23/31", "0.98", "1.67", "0", "all pass"],
    ["… seeds 0–95", "57/85", "0.99", "1.78", "5", "—"],
    ["*side rule, 0.1 m, no cone, braking bias*", "25/30", "0.92", "1.54", "1", "—"],
    ["*… bias never brakes, no cone*", "26/31", "0.90", "1.13", "0", "8–20 deadlock"],
    [
        "*… 0.05 m, 45° cone, at-rest turn along the barrier*",
        "27/31",
        "0.90",
        "1.38",
        "0",
        "circle3 53 s",
    ],
    ["*… the same, seeds 0–95*", "79/90", "0.91", "1.38", "0", "—"],
    ["*… 25° cone*", "19/30", "0.99", "1.60", "1", "all pass"],
    # layouts 0–31 of the previous run's makespan JSON (2026-12-17, before the homing law)
    ["shipped: … kept sides that cancel keep right", "24/31", "0.93", "1.53", "0", "all pass"],
]

# The homing law after the reference (docs/theory/tracking.md), seeds 0–95, the shipped
# keep-right rule: `swarm bench makespan --seeds 96 --control JSON` with `homing_gain_per_s`
# and `homing_speed_fraction`; the baseline's makespans are this run's (lockstep: identical).
HOMING = [
    ["none: the tracking PD to the end (the previous run)", "74/90", "0.920", "1.53", "0"],
    ["λ = 1 s⁻¹, v_max", "79/90", "0.893", "1.15", "0"],
    ["λ = 1.5 s⁻¹, v_max", "81/90", "0.889", "1.14", "0"],
    ["λ = 1.5 s⁻¹, the cruise speed 0.8 v_max", "79/90", "0.899", "1.27", "0"],
    ["λ = 3 s⁻¹, v_max", "86/90", "0.885", "1.13", "0"],
]


def _makespan(q: dict[str, Any], label: str, mode: str) -> Any:
    """``mode``'s makespan on suite entry ``label`` in this run's quality JSON (None: not run
    or not finished)."""
    for r in q.get("rows", []):
        if r["scenario"] == label and r["mode"] == mode:
            return r["makespan_s"]
    return None


def slower_text(q: dict[str, Any]) -> str:
    """Where mode state is slower than the robotarium baseline in the quality suite, by how
    much, and why (or that it is nowhere)."""
    slower = q.get("state_slower_than_robotarium_on") or []
    if not slower:
        return "none"
    by = []
    for label in slower:
        ours, theirs = _makespan(q, label, "state"), _makespan(q, label, "robotarium")
        by.append(f"{label} by {fmt(100.0 * (ours / theirs - 1.0), 1)} %")
    return (
        f"{', '.join(by)} (both capped at v_max: the QP's steer-over-brake weighting, "
        'docs/decisions.md, "Crowded starts")'
    )


def homing_row(mk: dict[str, Any]) -> list[str]:
    """The HOMING row of the shipped law, from this run's makespan JSON."""
    ratio = mk["ratio"]
    return [
        "shipped: λ = 2 s⁻¹, v_max (this run)",
        f"{mk['state_no_slower']}/{mk['compared']}",
        fmt(ratio["mean"], 3),
        fmt(ratio["max"], 2),
        str(len(mk["state_failures"])),
    ]


def plot_makespan(mk: dict[str, Any]) -> str:
    """Each layout's makespan ratio state / robotarium, sorted: below 1, state was faster."""
    rows = sorted((r for r in mk["rows"] if r["ratio"] is not None), key=lambda r: r["ratio"])
    fig, ax = plt.subplots(figsize=(9, 3.5))
    ratios = [r["ratio"] for r in rows]
    ax.bar(
        range(len(rows)),
        ratios,
        color=["tab:blue" if x <= 1.0 else "tab:orange" for x in ratios],
    )
    ax.axhline(1.0, color="black", lw=0.8)
    ax.set_xticks(range(len(rows)))
    ax.set_xticklabels([r["scenario"].split("-")[1] for r in rows], rotation=90, fontsize=7)
    ax.set_ylabel("makespan state / robotarium")
    ax.set_title(
        f"{mk['compared']} random layouts of {mk['robots']} robots: "
        f"state no slower on {mk['state_no_slower']}"
    )
    ax.grid(alpha=0.3, axis="y")
    return save(fig, "makespan.png")


def header_section() -> list[str]:
    """Title, and the machine the numbers were measured on."""
    m = load("machine") or {}
    parts: list[str] = [
        "# Benchmarks",
        "",
        "Numbers of ONE run of `.venv/bin/python docs/scripts/benchmarks.py` "
        f"on {m.get('cpu', '?')} ({m.get('cores', '?')} cores, {m.get('memory_gib', '?')} GiB, "
        f"Python {m.get('python', '?')}, {m.get('date_utc', '?')} UTC), a shared machine: "
        "medians and ratios are measured within one run, never across runs. Every command below "
        "prints the JSON that `docs/bench/NAME.json` holds.",
        "",
    ]
    return parts


def control_section() -> list[str]:
    """`swarm bench control`."""
    parts: list[str] = []
    ctl = load("control")
    if ctl:
        parts += [
            "## Control step — `swarm bench control`",
            "",
            table(
                ["", "p50 µs", "p99 µs"],
                [
                    [label, ctl[key]["p50"], ctl[key]["p99"]]
                    for label, key in (
                        ("control step (tracking + CBF-QP, 4 neighbours)", "control_step_us"),
                        ("its QP call (CasADi, daqp)", "qp_solve_us"),
                        ("parked: at rest on its goal, the neighbours clear", "parked_step_us"),
                        ("naive lab way (Opti rebuilt, ipopt)", "naive_step_us"),
                    )
                    if key in ctl  # parked_step_us: runs from 2026-12-17 04:00 on
                ],
            ),
            "",
            f"Ratio naive / ours at p50: **{ctl['ratio']:.0f}×**. {targets_text(ctl)}",
            "",
        ]
    return parts


def perception_section() -> list[str]:
    """`swarm bench perception`."""
    parts: list[str] = []
    per = load("perception")
    if per:
        parts += [
            "## Perception — `swarm bench perception`",
            "",
            f"Scan-to-command in mode vision ({per['robots_in_view']} robots in view, "
            f"{per['beams']} beams): p50 {per['scan_to_command_us']['p50']:.0f} µs, "
            f"p99 {per['scan_to_command_us']['p99']:.0f} µs. {targets_text(per)}",
            "",
            "This run is the first with mode vision no longer converting every scan to "
            "world points that only mode brake reads (`Controller.step`). A/B when it "
            "landed, the trees alternating, three runs each: p50 219, 221, 220 µs against "
            "178, 187, 206 µs; the previous run, on a slower machine and the old code, "
            "measured 374 µs.",
            "",
        ]
    return parts


def world_section() -> list[str]:
    """`swarm bench world`, with its plot."""
    parts: list[str] = []
    world = load("world")
    if world:
        img = plot_world(world)
        parts += [
            "## World tick — `swarm bench world`",
            "",
            table(
                [
                    "robots",
                    "tick µs (mean)",
                    "LIDAR tick µs",
                    "real-time factor at 50 Hz",
                    "in thread CPU time",
                ],
                [
                    [
                        r["robots"],
                        r["tick_us"],
                        r["lidar_tick_us"],
                        r["realtime_factor"],
                        r.get("realtime_factor_cpu", "—"),
                    ]
                    for r in world["rows"]
                ],
            ),
            "",
            f"{targets_text(world)} The LIDAR is one numba kernel over a uniform grid; odometry "
            "and scans are encoded in one batch per tick (`Message.encode_many`). The targets "
            "read the wall clock; the CPU column is the bench thread's own time, which a shared "
            "machine's load moves less. This section is of a later run of its command alone "
            "(2026-12-22 09:50 UTC, load 2), after the batched encoding.",
            "",
            f"![world tick vs N](img/bench/{img})",
            "",
        ]
    return parts


def e2e_section() -> list[str]:
    """`swarm bench e2e`, with the transport floor."""
    parts: list[str] = []
    e2e = load("e2e")
    if e2e:
        parts += [
            "## End-to-end latency over Zenoh — `swarm bench e2e --agents 5 10 20`",
            "",
            "World publishes odom → the matching cmd_vel arrives at the world; realtime, 50 Hz, "
            "one process per agent, mode state.",
            "",
            table(
                [
                    "agents",
                    "e2e p50 µs",
                    "e2e p99 µs",
                    "late share",
                    "collisions",
                    "agent CPU (share of a core)",
                ],
                [
                    [
                        r["agents"],
                        (r["e2e_latency_us"] or {}).get("p50"),
                        (r["e2e_latency_us"] or {}).get("p99"),
                        fmt(r["late_command_share"], 4),
                        r["collisions"],
                        fmt(r["processes"].get("agent", {}).get("cpu_share_mean"), 3),
                    ]
                    for r in e2e["rows"]
                ],
            ),
            "",
            targets_text(e2e),
            "",
        ]
        floor = e2e.get("transport_floor_us")
        if floor:
            parts += [
                f"The transport floor, measured first in the same run (`swarm.app.bench.e2e`): a "
                f"message to an echo process and back through the same kind of router — the "
                f"agent's path with no controller, {floor['samples']} round trips at 50 Hz — "
                f"p50 {fmt(floor['p50'], 0)} µs, p99 {fmt(floor['p99'], 0)} µs. No agent's e2e "
                "latency can be below it on this machine: the rest of each p50 is what the "
                "agents add.",
                "",
            ]
    return parts


def load_sections() -> list[str]:
    """`swarm bench load`, modes state and vision."""
    parts: list[str] = []
    for name, title in (("load", "mode state"), ("load-vision", "mode vision")):
        lo = load(name)
        if not lo:
            continue
        procs = lo["processes"]
        parts += [
            f"## Load, {title} — `swarm bench {' '.join(RUNS[name])}`",
            "",
            f"{lo['agents']} agent processes, {lo['seconds']:.0f} s realtime at 50 Hz: "
            f"collisions {lo['collisions']}, late-command share {fmt(lo['late_command_share'], 4)}"
            f", e2e p50 {fmt((lo['e2e_latency_us'] or {}).get('p50'), 0)} µs / p99 "
            f"{fmt((lo['e2e_latency_us'] or {}).get('p99'), 0)} µs. {targets_text(lo)}",
            "",
            table(
                [
                    "process",
                    "count",
                    "CPU share of a core (mean / max)",
                    "peak RSS MiB (mean / max)",
                ],
                [
                    [
                        role,
                        p["processes"],
                        f"{p['cpu_share_mean']:.3f} / {p['cpu_share_max']:.3f}",
                        f"{p['peak_rss_mib_mean']:.0f} / {p['peak_rss_mib_max']:.0f}",
                    ]
                    for role, p in procs.items()
                ],
            ),
            "",
        ]
    return parts


def reading_section() -> list[str]:
    """How to read the realtime numbers (load, scale)."""
    parts: list[str] = []
    if load("load") or load("scale"):
        parts += [
            "### Reading the realtime numbers",
            "",
            "Every agent is a Python process that handles, per 50 Hz tick, its odometry, its "
            "command, its telemetry and (mode state) one Peer message from every neighbour. "
            f"At 20 agents that costs {agent_ms(20)} of CPU per agent per tick (the e2e table: "
            "share of a core × 20 ms), most of it receiving and decoding the 19 Peers rather "
            "than the control step (~0.1 ms, `swarm bench control`) — an N² term for the swarm.",
            "",
            "Two changes cut it, measured A/B on this machine (`swarm bench e2e --agents 20 "
            "--seconds 20`, the previous and the new tree alternating, two runs each): every "
            "agent publishing its Peer and telemetry at the same phase of the period "
            "(`agent.outbox.PhasedOutbox`: they arrive together and are read in batches — 20 "
            "processes exchanging messages this way cost 11.7 µs of CPU per message received, "
            "44.4 µs when they published at spread-out moments) together with Zenoh's receive "
            "path on one worker thread: e2e p50 15.0 → 9.8 ms, late commands 15–16 % → "
            "1.4–1.5 %, agent CPU −11 %; then every Zenoh thread of a process on that one "
            "worker (`swarm.session.COMPACT_RUNTIME`: a message no longer wakes a thread of its "
            "own): 1.3–1.7 % → 0.5 % late, router CPU −21 %. A third change moves the "
            "decoding of the neighbours' Peers off the path from odometry to command: the "
            "agent reads them at 0.75 of the period, when it would otherwise wait "
            "(`PhasedOutbox.read_due`), so a tick's odometry finds only the step to do. Same "
            "A/B: e2e p50 9.6 → 7.8–8.1 ms, late commands 146–276 → 105–141 of ~19 800.",
            "",
            "What stays out of reach on two cores: all agents wake on the same tick, so the "
            "median command waits for about half of everyone's work and the e2e p50 grows "
            f"≈ 0.5 ms per agent even when no command is late — {e2e_target_text()} at 20 "
            "agents would need "
            "≤ 0.1 ms of CPU per agent per tick, the control step alone, on top of a transport "
            f"round trip that by itself takes {floor_text()} here (the e2e section's floor: "
            "two hops through the router each way, Python on both ends). And 32 agents need "
            "about 2.4 cores at 50 Hz: past saturation (the load tables) they answer every few "
            "ticks, the world holds a robot at rest once its command is older than 0.1 s "
            "(`hold_stops`), and inside a neighbour's safety margin an agent never drives "
            "towards it (`agent.control.barriers.contact_guard`) — with that guard 32 agents of "
            "mode state ran without contact; the run before it had two.",
            "",
            "This machine is shared and its speed moves between runs by more than most "
            "changes do: the previous run (2026-12-17 01:04) measured the world tick at 100 "
            "robots, pure numpy, at a real-time factor of 8.7 and this one at 17.4; e2e p50 "
            "at 5 agents 3.0 ms then, 2.6 now; the transport floor 0.91 ms then, 0.76 now; "
            "scale 12 agents (state) and 8 (vision) then, 16 and 16 now. The code between "
            "the two runs changed only the nominal input after the reference (the homing "
            "law, makespan section) and how long a launcher-started swarm waits for its "
            "router. The run before those (2026-12-14) measured 11.6, 1.87 ms and 20 "
            "agents; an A/B after that run, its tree and the one before it alternating, "
            "found them measuring the same.",
            "",
        ]
    return parts


def scale_sections() -> list[str]:
    """`swarm bench scale`, modes state and vision."""
    parts: list[str] = []
    for name in ("scale", "scale-vision"):
        sc = load(name)
        if not sc:
            continue
        parts += [
            f"## Scale, mode {sc.get('mode', 'state')} — `swarm bench {' '.join(RUNS[name])}`",
            "",
            f"Largest swarm run in realtime meeting every target of a realtime run "
            f"({realtime_targets_text()}): **{sc['largest_realtime_agents']} agent processes**. "
            f"{targets_text(sc)}",
            "",
            table(
                ["agents", "late share", "collisions", "e2e p50 µs"],
                [
                    [
                        r["agents"],
                        fmt(r["late_command_share"], 4),
                        r["collisions"],
                        (r["e2e_latency_us"] or {}).get("p50"),
                    ]
                    for r in sc["rows"]
                ],
            ),
            "",
        ]
    return parts


def quality_section() -> list[str]:
    """`swarm bench quality`, with its plot."""
    parts: list[str] = []
    q = load("quality")
    if q:
        img = plot_quality(q)
        parts += [
            "## Quality — `swarm bench quality`",
            "",
            "In-process lockstep runs (bit-identical to Zenoh lockstep runs). `state` is ours; "
            "`robotarium` and `orca` are the baselines, implemented from their papers "
            "(agent/control/baselines).",
            "",
            table(
                [
                    "scenario",
                    "mode",
                    "collisions",
                    "min sep m",
                    "reached",
                    "deadlocks",
                    "makespan s",
                    "limit viol.",
                ],
                [
                    [
                        r["scenario"],
                        r["mode"],
                        r["collisions"],
                        fmt(r["min_separation_m"], 3),
                        f"{r['reached']}/{r['robots']}",
                        r["deadlocks"],
                        r["makespan_s"],
                        r["limit_violations"],
                    ]
                    for r in q["rows"]
                ],
            ),
            "",
            f"Mode state collision- and deadlock-free on every scenario: "
            f"{q['state_collision_free_and_deadlock_free']}; "
            "slower than the robotarium baseline on: "
            f"{', '.join(q['state_slower_than_robotarium_on']) or 'none'} "
            f"({q['scenarios_compared_with_robotarium']} scenarios where the baseline finished). "
            f"{targets_text(q)}",
            "",
            f"![quality suite](img/bench/{img})",
            "",
            "Both baselines deadlock on every exactly symmetric circle (the fact DESIGN.md "
            "records); the robotarium certificate also on the head-on swap. Where the "
            "robotarium baseline finishes (the random layouts, the crossing), mode state is "
            f"slower on: {slower_text(q)}. "
            "Before the crossing refinements of the keep-right rule "
            "([deadlock page](theory/deadlock.md), Crossings) it was slower on random8-seed1 "
            "(21.38 s against 19.76) and random8-seed2 (35.76 against 23.00: one robot drove "
            "6.7 m for a 3.0 m straight line, kept right across a neighbour it was already "
            "passing); random8-seed2 now takes 22.54 s. Before the homing law after the "
            "reference ([tracking page](theory/tracking.md)), random8-seed1 still took "
            "21.64 s.",
            "",
        ]
    return parts


def crowded_section() -> list[str]:
    """`swarm bench crowded` (state; vision where it was run), one row per robot count."""
    runs = [r for name in ("crowded", "crowded-vision") if (r := load(name))]
    if not runs:
        return []
    rows = [row for r in runs for row in r["rows"]]
    modes = [m for m in ("state", "vision") if any(row["mode"] == m for row in rows)]
    header = ["N", "R_min m", "radii run m"]
    for m in modes:
        header += [f"{m} passed", f"{m} makespan s", f"{m} min sep m"]
    body = []
    for n in sorted({row["robots"] for row in rows}):
        of_n = [row for row in rows if row["robots"] == n]
        radii = sorted({row["radius_m"] for row in of_n})
        r_min = 0.4 / math.sin(math.pi / n)
        line: list[Any] = [n, fmt(r_min, 3), f"{fmt(radii[0], 2)}–{fmt(radii[-1], 2)}"]
        for m in modes:
            got = [row for row in of_n if row["mode"] == m]
            spans = [row["makespan_s"] for row in got if row["makespan_s"] is not None]
            line += [
                f"{sum(row['passed'] for row in got)}/{len(got)}" if got else "—",
                f"{fmt(min(spans), 1)}–{fmt(max(spans), 1)}" if spans else "—",
                fmt(min(row["min_separation_m"] for row in got), 3) if got else "—",
            ]
        body.append(line)
    failed = [f"{f} ({m})" for r in runs for m, v in r["modes"].items() for f in v["failed"]]
    partial = [
        f"{', '.join(r['modes'])}: {len(r['rows'])} of {len(r['rows']) + len(r['left'])} cases "
        f"run (cut short; every N's most crowded radii run first), left: "
        f"`swarm bench crowded --modes {' '.join(r['modes'])}`"
        for r in runs
        if r.get("partial")
    ]
    if "vision" not in modes:
        partial.append("vision: not run yet (`swarm bench crowded --modes vision`)")
    q = load("quality")
    if q and not any("-r" in row["scenario"] for row in q["rows"]):
        partial.append(
            "the quality table above predates the reference at v_max and the escape, and "
            "lacks its four crowded circles (5 on 0.7 m, 6 on 0.9 m, 8 and 12 at R_min, every "
            "mode): `swarm bench quality`"
        )
    return [
        "## Crowded starts — `swarm bench crowded`",
        "",
        "Exactly symmetric circle swaps (start angles 2πi/N, no offset, each robot to the "
        "point across), N = 2 … 20, every radius from R_min(N) = 0.4 / sin(π/N) (neighbouring "
        "starts 0.8 m apart) to 5 m in steps of 0.25 m; a case passes with 0 collisions, "
        "0 deadlocks, every robot home and no limit violation. In-process lockstep runs, "
        "`--jobs` worker processes. Makespan and min separation: the range over the radii "
        "of each N. Before the still-ring escape ([deadlock page](theory/deadlock.md), "
        "Crowded starts) 5 robots on 0.7 m and 6 on 0.9 m closed into a still ring (0/5, 0/6 "
        "reached), and so did every N from 5 up at its R_min.",
        "",
        table(header, body),
        "",
        f"Cases failed: {', '.join(failed) or 'none'}. "
        + " ".join(f"Mode {', '.join(r['modes'])}: {targets_text(r)}" for r in runs),
        "",
        *([f"Partial: {'; '.join(partial)}.", ""] if partial else []),
    ]


def makespan_section() -> list[str]:
    """`swarm bench makespan`, with its plot and the studies of the rule."""
    parts: list[str] = []
    mk = load("makespan")
    if mk and mk["ratio"]:
        img = plot_makespan(mk)
        ratio = mk["ratio"]
        parts += [
            "## Makespan against the robotarium baseline — `swarm bench makespan --seeds 96`",
            "",
            f"The quality suite holds four random layouts; this benchmark runs "
            f"{mk['seeds']} (seeds 0 to {mk['seeds'] - 1}, the suite's four first), "
            f"{mk['robots']} robots each, in mode state and with the robotarium baseline, "
            "and compares the two makespans where both brought every robot home.",
            "",
            table(
                ["compared", "state no slower", "median ratio", "mean", "p90", "worst", "best"],
                [
                    [
                        mk["compared"],
                        mk["state_no_slower"],
                        fmt(ratio["median"], 3),
                        fmt(ratio["mean"], 3),
                        fmt(ratio["p90"], 3),
                        fmt(ratio["max"], 3),
                        fmt(ratio["min"], 3),
                    ]
                ],
            ),
            "",
            f"Mode state failures (a collision, or a robot not home): "
            f"{', '.join(mk['state_failures']) or 'none'}.",
            "",
            f"![makespan ratio per layout](img/bench/{img})",
            "",
            *makespan_vmax(load("makespan-vmax")),
            *makespan_study(mk),
        ]
    return parts


def makespan_vmax(v: dict[str, Any] | None) -> list[str]:
    """The first layouts of the study rerun with the reference at v_max and the still-ring
    escape (a run cut short: the JSON holds the layouts it reached), against the run above."""
    if not v:
        return []

    def cell(st: dict[str, Any]) -> list[Any]:
        return [f"{st['no_slower']}/{st['compared']}", fmt(st["mean"], 3), fmt(st["worst"], 3)]

    return [
        "**At v_max, with the still-ring escape** (issue 22; the run above is before them): "
        f"`swarm bench makespan --seeds 96` again, seeds 0–{v['seeds_run'] - 1}, per layout "
        "in docs/bench/makespan-vmax.json. The robotarium baseline's go-to-goal cap is the "
        "same field as our cruise speed, so it went to v_max too:",
        "",
        table(
            ["comparison", "first no slower", "mean ratio", "worst"],
            [
                ["state / robotarium, both at v_max (now)", *cell(v["new_vs_new"])],
                ["state / robotarium, both at 0.8 v_max (the run above)", *cell(v["old_vs_old"])],
                ["state at v_max / robotarium at 0.8 v_max", *cell(v["new_vs_old_baseline"])],
                ["state at v_max / state at 0.8 v_max", *cell(v["new_vs_old_state"])],
            ],
        ),
        "",
        "Ours got faster, the baseline more so: with the way clear it drives straight at its "
        "cap, and raising the cap from 0.8 to 1.0 v_max buys it the whole 25 %, where our "
        "robots, slowed by their barrier rows and by steering where braking would let them pass "
        "behind a crossing neighbour (the QP's weighting, not the keep-right rule: with the "
        "rule off they are as slow), gain less. Against "
        "the baseline at equal caps the study is worse than before (**NOT met**: the issue's "
        "'no worse than 84/90, worst 1.14×'); see docs/decisions.md.",
        "",
    ]


def makespan_study(mk: dict[str, Any]) -> list[str]:
    """The makespan section's studies of the keep-right rule and the homing law (``q``: the
    quality JSON, for the figures of its runs the text quotes)."""
    ratio = mk["ratio"]
    return [
        "Which controller finishes a given random layout first is close to chaotic: "
        "small changes flip single layouts either way, so the rule was chosen on the "
        "distribution, and on more layouts than the 32 it was tuned on. The study (seeds "
        "0–31 unless marked; rows in *italics* are variants of the rule's code, not "
        "fields, measured on the way; the fields are `keep_right_side_miss_m` and "
        "`keep_right_side_cone_deg`, reproducible with `--control`):",
        "",
        table(
            ["variant", "state no slower", "mean ratio", "worst", "failures", "circles"],
            SWEEP,
        ),
        "",
        "The shipped rule is the last row (the previous run, before the homing law "
        "below): a 45° cone (a 25° one lost most of the gain "
        "and deadlocked a layout), a 0.05 m miss threshold (0.1 and 0.2 each deadlocked "
        "a layout in one of the variants tried), the bias never braking (without it: "
        "21/31 no slower, mean 0.96), and the fall-back to keeping right when kept "
        "sides cancel (without it `circle3` took 53.3 s). The previous rule, kept right "
        "throughout, deadlocked 5 of 96 layouts (seeds 43, 52, 80, 81 and 82); one "
        "mechanism (robot 5 of seed 43): a robot at rest facing along its nominal "
        "input with a neighbour in the way never turned — the at-rest turn now aims "
        "along the barrier.",
        "",
        "**The homing law.** Much of what was left was not the crossing but what "
        "came after it: a robot held up reaches the end of its reference short of the "
        "goal, and the tracking PD brought it home on a 4 s tail. Since this run the "
        "nominal input after the reference is the homing law ([tracking page]"
        "(theory/tracking.md), After the reference). Seeds 0–95, the fields "
        "`homing_gain_per_s` and `homing_speed_fraction` through `--control`:",
        "",
        table(
            ["homing law", "state no slower", "mean ratio", "worst", "failures"],
            [*HOMING, homing_row(mk)],
        ),
        "",
        "λ = 2 rather than 3: two layouts of 90 is what single flips do, and a stiffer "
        "law buys little where it acts: on the double integrator, from rest or moving "
        "towards the goal at up to v_max, 6 cm to 3 m away, a robot is home within "
        "0.16 s of d / v_max at λ = 2 (0.11 s at λ = 3), passing the goal by at most "
        "7 mm while it brakes at the capped 0.35 m/s². Homing at the cruise speed "
        "instead of v_max loses most of the gain: a late robot should catch up at full "
        "speed, as the saturated PD already does "
        "while its reference runs. The circles took 32.3, 36.7 and 40.9 s at 12, 16 "
        "and 20 robots with it (34.2, 38.7, 44.6 before; at v_max: the quality table).",
        "",
        "What the comparison grants each side: the baseline's go-to-goal nominal is "
        "capped at the cruise speed 0.8 v_max throughout, the speed of our reference, "
        "and has no schedule to fall behind; a robot of ours that is late catches up at "
        "up to v_max — the saturated tracking PD already did while the reference runs, "
        "the homing law now does after it. Homing at the cruise speed (the fourth row) "
        "still gives 79/90 against 74/90 without the homing law.",
        "",
        "The target (no slower on *every* layout) was met on the quality suite then "
        "(random8-seed1: 19.62 s against the baseline's 19.76; 21.64 before "
        f"the homing law) but not on all {mk['compared']} random layouts: the baseline "
        f"finished first on {mk['compared'] - mk['state_no_slower']} of them, by up to "
        f"{fmt(ratio['max'], 2)}×. On the worst (seed 52) robot 2 meets robot 1 "
        "head-on in the middle of the square, where robots 3 and 4 cross too, and goes "
        "round them to the west: 4.35 m for a 3.31 m straight line, home 4 s later "
        "than with the certificate.",
        "",
    ]


def overload_section() -> list[str]:
    """Past the machine's capacity (issue 24): the sweep to 64 agents and 20 agents beside two
    CPU hogs, with the fail-safe's counters (swarm.staleness)."""
    sweep, hogs = load("overload"), load("overload-hogs")
    if not sweep and not hogs:
        return []
    rows = [*(sweep or {}).get("rows", []), *([hogs] if hogs else [])]

    def ms(r: dict[str, Any]) -> Any:
        p50 = (r.get("e2e_latency_us") or {}).get("p50")
        return None if p50 is None else p50 * 1e-3

    parts = [
        "## Overload — `swarm bench "
        + " ".join(RUNS["overload"])
        + "` and `swarm bench "
        + " ".join(RUNS["overload-hogs"])
        + "`",
        "",
        "Past its machine's capacity a swarm must slow down or stop, never collide. Each robot "
        "moves only on information younger than the bound derived from the safety margin "
        "(`swarm.staleness`: τ = δ / (2·v_max) = 114 ms for a Burger, so the world applies a "
        "command at most 6 ticks after its stamp, and an agent brakes on odometry older than "
        "100 ms or a near neighbour's Peer older than 134 ms). Counts per run: the agents' "
        "`stale_brakes` and `overruns` (steps longer than a period), the world's "
        "`stale_commands` (robot-ticks braked for a command too old), `late_ticks` (ticks "
        "started more than a period late; the world then runs slower than real time) and "
        "`hold_stops`. Sim seconds per run: 30 (wall s: how long they took); min separation in "
        "m (contact below 0.30, the barrier keeps 0.35). Both runs were made on their own, after "
        "the rest of the page (`docs/scripts/benchmarks.py --only overload overload-hogs`), in "
        "one sitting.",
        "",
    ]
    if sweep:
        parts += [targets_text(sweep), ""]
    parts += [
        table(
            [
                "agents",
                "CPU hogs",
                "collisions",
                "min sep m",
                "reached",
                "wall s",
                "late share",
                "e2e p50 ms",
                "stale brakes",
                "overruns",
                "stale commands",
                "late ticks",
                "hold stops",
            ],
            [
                [
                    r["agents"],
                    r.get("cpu_hogs", 0),
                    r["collisions"],
                    fmt(r["min_separation_m"], 3),
                    r["reached"],
                    fmt(r.get("wall_time_s")),
                    fmt(r["late_command_share"], 3),
                    fmt(ms(r)),
                    r.get("stale_brakes"),
                    r.get("overruns"),
                    r.get("stale_commands"),
                    r.get("late_ticks"),
                    r.get("hold_stops"),
                ]
                for r in rows
            ],
        ),
        "",
    ]
    return parts


NOTES = DATA / "notes"  # hand-written sections measured without a `swarm bench` JSON


SWEEP_TITLES = {
    "cmd_latency_s": ("command latency", "ms", 1000.0),
    "pose_noise_std_m": ("localization σ (white, per axis)", "cm", 100.0),
    "wheel_time_constant_s": ("wheel time constant τ", "s", 1.0),
}
ROBUST_MODES = ("state", "vision", "brake", "robotarium", "orca")


def _sweep_value(point: str, name: str) -> float | None:
    """The swept value of ``name`` at a sweep point ('ideal' is 0; other settings None)."""
    if point == "ideal":
        return 0.0
    key, _, value = point.partition("=")
    return float(value) if key == name else None


def plot_robustness(rob: dict[str, Any]) -> str:
    """The collision-free envelope per mode on the circle suite (issue 21's): for each swept
    setting, the smallest centre distance of the runs per mode and value, a dot where every run
    was collision- and contact-free, a cross where one was not. A point counts only the runs it
    has: compare points of one mode where the table says all ran."""
    rows = [r for r in rob["rows"] if suite_group(r["scenario"]) == "circle"]
    modes = [m for m in ROBUST_MODES if any(r["mode"] == m for r in rows)]
    fig, axes = plt.subplots(1, len(SWEEP_TITLES), figsize=(12, 3.8), sharey=True)
    for ax, (name, (title, unit, scale)) in zip(axes, SWEEP_TITLES.items(), strict=True):
        for mode in modes:
            xs, ys, ok = [], [], []
            for v in rob["sweeps"].get(name, []):
                point = "ideal" if v == 0.0 else f"{name}={v:g}"
                got = [r for r in rows if r["mode"] == mode and r["point"] == point]
                seps = [r["min_separation_m"] for r in got if r["min_separation_m"] is not None]
                if not seps:
                    continue
                xs.append(v * scale)
                ys.append(min(seps))
                ok.append(all(r["collisions"] == 0 and r["obstacle_contacts"] == 0 for r in got))
            if not xs:
                continue
            (line,) = ax.plot(xs, ys, "-", lw=1, label=mode)
            color = line.get_color()
            for x, y, good in zip(xs, ys, ok, strict=True):
                ax.scatter([x], [y], color=color, marker="o" if good else "x", s=25 if good else 70)
        ax.axhline(0.30, color="red", lw=0.8, ls=":", label="contact (2r)")
        ax.axhline(0.35, color="grey", lw=0.8, ls=":", label="barrier (2r + δ)")
        top = max(rob["sweeps"].get(name, [0.0]) or [0.0]) * scale
        ax.set_xlim(-0.05 * top, 1.05 * top)
        ax.set_xlabel(f"{title} ({unit})")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("min centre distance, circle5 and circle10 (m)")
    axes[0].legend(fontsize=7)
    fig.suptitle(
        "robustness on the circle suite: a dot where every run was safe, × a collision or contact"
        " (a point not run is left out)",
        fontsize=10,
    )
    return save(fig, "robustness.png")


def robustness_section() -> list[str]:
    """`swarm bench robustness`: the envelope per mode and suite, the plot, the Burger check."""
    rob = load("robustness")
    if not rob:
        return []
    out = [
        "## Robustness — `swarm bench robustness`",
        "",
        "In-process lockstep runs with the world's `[realism]` set one field at a time "
        "(command latency, white localization noise σ per axis, wheel time constant τ) and "
        "the Burger profile, over the circle (5 and 10 robots), crossing6 and random8 "
        "(seeds 0, 1) layouts. The controller compensates the latency and the lag and "
        "inflates its margins by the stated bounds ([theory](theory/robust.md)). "
        "*Envelope*: the largest swept value up to which every run of the suite part was "
        "collision- and contact-free (— : not even the ideal run, or not run).",
        "",
    ]
    if rob.get("rows"):
        out += [f"![robustness envelope](img/bench/{plot_robustness(rob)})", ""]
        groups = rob.get("envelope_by_suite", {})
        header = ["suite", "mode", "latency ms", "σ cm", "τ s", "Burger safe", "runs"]
        body = []
        for group, env in groups.items():
            for mode in [m for m in ROBUST_MODES if m in env]:
                e = env[mode]
                n = sum(
                    1 for r in rob["rows"] if r["mode"] == mode and r["scenario"].startswith(group)
                )
                lat, sig = e.get("cmd_latency_s"), e.get("pose_noise_std_m")
                body.append(
                    [
                        group,
                        mode,
                        "—" if lat is None else f"{lat * 1000:g}",
                        "—" if sig is None else f"{sig * 100:g}",
                        "—"
                        if e.get("wheel_time_constant_s") is None
                        else f"{e['wheel_time_constant_s']:g}",
                        {True: "yes", False: "**no**", None: "—"}[e.get("turtlebot3")],
                        str(n),
                    ]
                )
        out += [table(header, body), ""]
    burger = rob.get("burger")
    if burger:
        header = [
            "scenario",
            "mode",
            "collisions",
            "contacts",
            "reached",
            "makespan ideal s",
            "Burger s",
            "ratio",
            "Δ margin mm",
            "holds",
        ]
        body = [
            [
                c["scenario"],
                c["mode"],
                str(c["collisions"]),
                str(c["obstacle_contacts"]),
                f"{c['reached']}/{c['robots']}",
                fmt(c["ideal_makespan_s"], 2),
                fmt(c["makespan_s"], 2),
                fmt(c["makespan_ratio"], 3),
                fmt((c["robust_margin_m"] or 0.0) * 1000, 1),
                "yes" if c["holds"] else "**no**",
            ]
            for c in burger["checks"]
        ]
        out += [
            "**The Burger check** (`--parts burger`): every shipped scenario in its own mode and "
            "the quality suite's random layouts (mode state), ideal and with `--realism "
            "turtlebot3`; it holds with 0 collisions, 0 contacts, every robot home that the "
            f"ideal run brought home and the makespan within {burger['makespan_slack'] * 100:g} %"
            " of the ideal run's (`brake` drives at a wall and stops short of its goal by "
            "design, ideal or not).",
            "",
            table(header, body),
            "",
        ]
    if rob.get("missing"):
        left: dict[str, int] = {}
        for m in rob["missing"]:  # "sweep: circle5 vision ideal"
            part, _, rest = m.partition(": ")
            label, mode, _point = rest.split(" ")
            key = f"{mode} on {suite_group(label)}" if part == "sweep" else f"Burger {label}"
            left[key] = left.get(key, 0) + 1
        out += [
            f"**Not run yet**: {len(rob['missing'])} runs of the sweep ("
            + ", ".join(f"{k}: {n}" for k, n in left.items())
            + "). `swarm bench robustness --cache DIR` resumes from the cache of the runs above "
            "(one file per run), and several invocations can share it.",
            "",
        ]
    return [*out, targets_text(rob), ""]


def notes_sections() -> list[str]:
    """Sections measured by tests or one-off commands rather than by a `swarm bench` run (each
    names its commands), kept as Markdown in docs/bench/notes/ and placed after the rest."""
    return [path.read_text().rstrip() + "\n" for path in sorted(NOTES.glob("*.md"))]


def render() -> None:
    IMG.mkdir(parents=True, exist_ok=True)
    parts = [
        *header_section(),
        *control_section(),
        *perception_section(),
        *world_section(),
        *e2e_section(),
        *load_sections(),
        *reading_section(),
        *scale_sections(),
        *overload_section(),
        *quality_section(),
        *crowded_section(),
        *makespan_section(),
        *robustness_section(),
        *notes_sections(),
    ]
    PAGE.write_text("\n".join(parts))
    print(f"wrote {PAGE}", file=sys.stderr)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--render", action="store_true", help="only re-render from docs/bench/*.json")
    p.add_argument("--only", nargs="+", choices=sorted(RUNS), default=None)
    args = p.parse_args()
    if not args.render:
        run_all(args.only or list(RUNS))
    render()


if __name__ == "__main__":
    main()

"""The benchmarks' targets as data, and the one place they are judged.

Each target names the JSON value it reads (a path into the benchmark's result), how that value
compares with the target and its unit. :func:`judge` writes the verdicts into the result, so the
JSON says what was checked; docs/scripts/benchmarks.py renders them from there, and evaluates the
same definitions on a JSON written before the verdicts were (:func:`checks_of`).

A path is dotted keys; ``name[field=value]`` keeps the items of the list ``name`` whose
``field`` prints as ``value`` (the next key reads the first of them), and ``len(PATH)`` counts.
"""

from __future__ import annotations

import operator
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

COMPARISONS: dict[str, Callable[[Any, Any], bool]] = {
    "<=": operator.le,
    ">=": operator.ge,
    "<": operator.lt,
    "==": operator.eq,
}
SYMBOLS = {"<=": "≤", ">=": "≥", "<": "<", "==": "="}


@dataclass(frozen=True)
class Target:
    """One target: ``measured COMPARISON value``, the measurement read at ``key``."""

    name: str  # its key in the result's "targets" table
    label: str  # what it measures, for people
    key: str  # the path of the measurement in the result
    comparison: str  # one of COMPARISONS
    value: float | bool
    unit: str = ""  # "share": a fraction, shown as a percentage
    # Judged only when the run measured it (a size the run did not include): a missing
    # measurement is then no verdict rather than a miss.
    optional: bool = False

    def __post_init__(self) -> None:
        if self.comparison not in COMPARISONS:
            raise ValueError(f"target {self.name}: unknown comparison {self.comparison!r}")


# A realtime run of N agent processes (swarm bench load, and each run of scale).
REALTIME_RUN: tuple[Target, ...] = (
    Target("collisions", "collisions", "collisions", "==", 0),
    Target(
        "late_command_share_max", "late-command share", "late_command_share", "<", 0.01, "share"
    ),
    Target("world_status", "world exit status", "world_status", "==", 0),
)

TARGETS: dict[str, tuple[Target, ...]] = {
    "control": (
        Target("control_step_p50_us", "control step p50", "control_step_us.p50", "<=", 100.0, "µs"),
        Target("qp_p50_us", "QP call p50", "qp_solve_us.p50", "<=", 60.0, "µs"),
        Target("ratio_min", "naive / ours at p50", "ratio", ">=", 50.0, "×"),
    ),
    "perception": (
        Target(
            "scan_to_command_p50_us",
            "scan-to-command p50",
            "scan_to_command_us.p50",
            "<=",
            300.0,
            "µs",
        ),
    ),
    "world": (
        Target(
            "realtime_factor_at_100",
            "real-time factor at 100 robots",
            "rows[robots=100].realtime_factor",
            ">=",
            30.0,
            optional=True,
        ),
        Target(
            "realtime_factor_at_1000",
            "real-time factor at 1000 robots",
            "rows[robots=1000].realtime_factor",
            ">=",
            1.0,
            optional=True,
        ),
    ),
    "e2e": (
        Target(
            "e2e_p50_us_at_20",
            "e2e p50 at 20 agents",
            "rows[agents=20].e2e_latency_us.p50",
            "<=",
            1000.0,
            "µs",
            optional=True,
        ),
    ),
    "load": REALTIME_RUN,
    "scale": (
        Target(
            "largest_realtime_agents_min",
            "largest swarm in realtime",
            "largest_realtime_agents",
            ">=",
            32,
            "agents",
        ),
        # Past capacity a swarm slows down or stops; it never collides (swarm.staleness).
        # Optional only for results written before scale measured it: every run now does.
        Target(
            "collisions_at_every_size",
            "collisions at any size",
            "collisions_max",
            "==",
            0,
            optional=True,
        ),
    ),
    "crowded": (
        Target("crowded_runs_min", "cases run", "len(rows)", ">=", 1),
        Target(
            "crowded_failed_max",
            "cases with a collision, a deadlock, a robot not home or a limit violation",
            "failed_total",
            "==",
            0,
        ),
    ),
    "quality": (
        Target("state_runs_min", "runs of mode state", "len(rows[mode=state])", ">=", 1),
        Target(
            "state_collision_free_and_deadlock_free",
            "mode state collision- and deadlock-free",
            "state_collision_free_and_deadlock_free",
            "==",
            True,
        ),
        Target(
            "state_slower_than_robotarium_max",
            "scenarios where mode state is slower than the robotarium baseline",
            "len(state_slower_than_robotarium_on)",
            "<=",
            0,
        ),
    ),
    # Issue 21: a walker crossing a mode-brake robot's path from 8 directions, no contact at
    # 0.15 m/s and below (swarm.app.bench.walkers).
    "walkers": (
        Target("walkers_cases_min", "cases at ≤ 0.15 m/s", "cases_at_target", ">=", 1),
        Target(
            "walkers_contacts_at_target",
            "contacts with a walker at ≤ 0.15 m/s",
            "contacts_at_target",
            "==",
            0,
        ),
    ),
    # Issue 21: mode state's collision-free envelope reaches these (optional: --modes may
    # leave state out, --quick sweeps fewer values).
    "robustness": (
        Target(
            "state_latency_envelope_s",
            "mode state collision-free on the circle suite up to command latency",
            "envelope_by_suite.circle.state.cmd_latency_s",
            ">=",
            0.1,
            "s",
            optional=True,
        ),
        Target(
            "state_noise_envelope_m",
            "mode state collision-free on the circle suite up to localization σ",
            "envelope_by_suite.circle.state.pose_noise_std_m",
            ">=",
            0.03,
            "m",
            optional=True,
        ),
        Target(
            "state_turtlebot3_safe",
            "mode state collision-free with the Burger profile",
            "envelope.state.turtlebot3",
            "==",
            True,
            optional=True,
        ),
        Target(
            "burger_shipped_safe",
            "Burger profile: collision- and contact-free on the shipped and random scenarios",
            "burger.all_safe",
            "==",
            True,
            optional=True,
        ),
        Target(
            "burger_shipped_hold",
            "Burger profile: safe, all reached, makespan within 10 % of the ideal run",
            "burger.all_hold",
            "==",
            True,
            optional=True,
        ),
    ),
}


def measurement(result: Mapping[str, Any], path: str) -> Any:
    """The value at ``path`` in ``result`` (see the module docstring); None where there is none."""
    count = path.startswith("len(") and path.endswith(")")
    value: Any = result
    selector = ""
    for part in (path[4:-1] if count else path).split("."):
        if isinstance(value, list):  # a key after a selection reads its first item
            value = value[0] if value else None
        name, _, selector = part.partition("[")
        value = value.get(name) if isinstance(value, Mapping) else None
        if selector and isinstance(value, list):
            field, _, wanted = selector.rstrip("]").partition("=")
            value = [v for v in value if isinstance(v, Mapping) and str(v.get(field)) == wanted]
        if value is None:
            return None
    if count:
        return len(value) if isinstance(value, list) else None
    if selector and isinstance(value, list):
        return value[0] if value else None
    return value


def check(target: Target, result: Mapping[str, Any]) -> dict[str, Any]:
    """The verdict on one target: met True/False, or None (optional and not measured)."""
    measured = measurement(result, target.key)
    if measured is None:
        met = None if target.optional else False
    else:
        met = bool(COMPARISONS[target.comparison](measured, target.value))
    return {
        "name": target.name,
        "label": target.label,
        "key": target.key,
        "target": target.value,
        "comparison": target.comparison,
        "unit": target.unit,
        "measured": measured,
        "met": met,
    }


def verdict(checks: list[dict[str, Any]]) -> bool | None:
    """Every judged target met (None: nothing was judged)."""
    judged = [c["met"] for c in checks if c["met"] is not None]
    return all(judged) if judged else None


def evaluate(targets: tuple[Target, ...], result: Mapping[str, Any]) -> list[dict[str, Any]]:
    return [check(t, result) for t in targets]


def judge(result: dict[str, Any]) -> dict[str, Any]:
    """``result`` with its targets (name → value), their verdicts and ``met`` written in; ``met``
    is left out when none of the targets was measured. A benchmark without targets is returned
    as it is."""
    targets = TARGETS.get(result.get("benchmark", ""), ())
    if not targets:
        return result
    checks = evaluate(targets, result)
    result["targets"] = {t.name: t.value for t in targets}
    result["target_checks"] = checks
    met = verdict(checks)
    if met is None:
        result.pop("met", None)
    else:
        result["met"] = met
    return result


def checks_of(result: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The verdicts a result holds, or (a JSON written before they were) the same definitions
    evaluated on it now."""
    if "target_checks" in result:
        return list(result["target_checks"])
    return evaluate(TARGETS.get(result.get("benchmark", ""), ()), result)


def target(benchmark: str, name: str) -> Target:
    """The definition of one target (for text that quotes it)."""
    for t in TARGETS[benchmark]:
        if t.name == name:
            return t
    raise KeyError(f"no target {name!r} for benchmark {benchmark!r}")

"""The documentation site: it builds, it covers the code, and its claims hold.

* The site builds with ``mkdocs build --strict`` (every link, anchor and snippet resolves) and
  every equation in it is valid KaTeX.
* The generated reference cannot drift: every CLI flag of ``swarm.app.cli.build_parser()`` is in the
  CLI page, every scenario field in the scenario guide, every key and message field in the wire
  page, every key a real ``summary.json`` has in the summary page — and none of these pages is a
  committed (and so possibly stale) copy.
* The theory pages' checkable claims, against closed-loop runs of the real controller: the
  initial-condition requirement of the second-order barrier (its sign and the boundary solution),
  the bounds ψ(t) ≥ ψ(0) e^{−λt} of the derivation along recorded runs, the deadlocks of exact
  face-offs without the keep-right rule, the sides and the roundabout with it, the braking
  CBF's steady state against a moving obstacle. Claims already checked elsewhere are not
  repeated here (see each theory page's "Code" section): the gain conditions on the boundary ODE
  (tests/unit/agent/test_barriers.py), h ≥ 0 on every shipped scenario
  (tests/unit/app/test_closed_loop.py).
"""

from __future__ import annotations

import argparse
import dataclasses
import html
import importlib.util
import json
import math
import os
import re
import shutil
import subprocess
import sys
import typing
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from agent.control.barriers import gain_roots, initial_condition_ok
from swarm import scenario as scenario_module
from swarm.app.cli import build_parser
from swarm.config.baselines import OrcaConfig, RobotariumConfig
from swarm.config.control import ControlConfig
from swarm.config.perception import PerceptionConfig
from swarm.config.validate import ConfigError
from swarm.scenario import RobotSpec, load_scenario, parse_scenario

REPO = Path(__file__).resolve().parents[2]
DOCS = REPO / "docs"
SCRIPTS = DOCS / "scripts"

# Closed-loop tolerances. h ≥ 0 and ψ ≥ ψ(0)e^{−λt} are exact in continuous time; with 20 ms
# zero-order-hold ticks and neighbour data one tick old the sampled values may fall short by the
# motion the model does not see within a tick. For h that is ≈ 3e-4 m²
# (tests/unit/app/test_closed_loop.py allows 1e-3 m²); for ψ = ḣ + λh the same per-tick
# mismatch of ḧ (≈ 2·D·Δa ≈ 5e-3 m²/s²),
# filtered by ψ̇ + λψ ≥ 0, gives ≈ 5e-3/λ: we allow 1e-2 m²/s.
H_TOL_M2 = 1e-3
PSI_TOL_M2PS = 1e-2


def _load_script(name: str) -> ModuleType:
    """A module of docs/scripts (not a package) by path, the way the mkdocs hook loads it."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def gen() -> ModuleType:
    return _load_script("gen_reference")


@pytest.fixture(scope="module")
def ex() -> ModuleType:
    return _load_script("experiments")


# ------------------------------------------------------------------------------------------
# Generated reference
# ------------------------------------------------------------------------------------------


def _commands(
    parser: argparse.ArgumentParser, path: tuple[str, ...] = ("swarm",)
) -> list[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    """Every (command path, parser), walked independently of the generator."""
    out = [(path, parser)]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                out += _commands(sub, (*path, name))
    return out


def _section(markdown: str, heading_start: str) -> str:
    """The text from the heading that starts with ``heading_start`` to the next ``## ``."""
    start = markdown.index(heading_start)
    end = markdown.find("\n## ", start + 1)
    return markdown[start : end if end >= 0 else len(markdown)]


def test_every_cli_command_and_flag_is_in_the_reference(gen: ModuleType) -> None:
    page = gen.cli_reference()
    commands = _commands(build_parser())
    assert len(commands) > 10
    for path, parser in commands[1:]:
        name = " ".join(path)
        section = _section(page, f"## `{name}`")
        for action in parser._actions:
            if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            names = action.option_strings or [str(action.metavar or action.dest)]
            for flag in names:
                assert f"`{flag}`" in section, f"{name} {flag} missing from reference/cli.md"
            if action.help and action.help is not argparse.SUPPRESS:
                assert gen.md_text(action.help.split("%")[0])[:20] in section, (name, flag)


def _table_prefixes() -> dict[str, tuple[type, ...]]:
    """Scenario tables and the dataclasses each maps onto (several for a tagged union: the
    layout kinds, static or moving obstacles), from the type hints of Scenario."""
    hints = typing.get_type_hints(scenario_module.Scenario)
    prefixes: dict[str, tuple[type, ...]] = {}
    for f in dataclasses.fields(scenario_module.Scenario):
        kind = hints[f.name]
        if f.name == "robots":
            continue  # [[robots]]: start = StartPose, goal = {x_m, y_m}; checked below
        if dataclasses.is_dataclass(kind):
            prefixes[f.name] = (typing.cast(type, kind),)
            continue
        suffix = "[]" if typing.get_origin(kind) is tuple else ""
        members = typing.get_args(kind)
        if suffix:  # tuple[X, ...]: the members of X
            members = typing.get_args(members[0]) or members[:1]
        classes = tuple(a for a in members if isinstance(a, type) and dataclasses.is_dataclass(a))
        if classes:
            prefixes[f.name + suffix] = classes
    return prefixes


def test_every_scenario_field_is_in_the_scenario_guide(gen: ModuleType) -> None:
    source = (DOCS / "guides" / "scenarios.md").read_text(encoding="utf-8")
    assert gen.SCENARIO_MARKER in source
    guide = source.replace(gen.SCENARIO_MARKER, gen.scenario_fields())  # what the hook does
    tables = _table_prefixes()
    expected = [
        f.name
        for f in dataclasses.fields(scenario_module.Scenario)
        if f.name not in {p.removesuffix("[]") for p in tables} | {"robots"}
    ]
    derived = scenario_module.load.DERIVED_FIELDS
    for prefix, classes in tables.items():
        for cls in classes:
            expected += [
                f"{prefix}.{f.name}"
                for f in dataclasses.fields(cls)
                if f.name not in derived.get(prefix, {})
            ]
    expected += [f"robots[].start.{f.name}" for f in dataclasses.fields(scenario_module.StartPose)]
    expected += ["robots[].goal.x_m", "robots[].goal.y_m"]
    expected = list(dict.fromkeys(expected))
    assert "control.k1_per_s" in expected and "obstacles[].waypoints_m" in expected
    assert "layout.min_spacing_m" in expected and "layout.angle_offset_rad" in expected
    assert "perception.gate_m" in expected and "perception.robot_radius_m" not in expected
    assert "orca.time_horizon_s" in expected and "robotarium.barrier_gain_per_m4_s" in expected
    missing = [path for path in expected if f"`{path}`" not in guide]
    assert not missing, f"scenario fields missing from guides/scenarios.md: {missing}"
    # Every table has its heading, and every key the loader accepts at the top level is there.
    for prefix in [*tables, "robots[]"]:
        name = prefix.removesuffix("[]")
        heading = f"### `[[{name}]]`" if prefix.endswith("[]") else f"### `[{name}]`"
        assert heading in guide, heading
    assert "perception" in scenario_module.TOP_LEVEL_KEYS
    for key in scenario_module.TOP_LEVEL_KEYS:
        assert f"`{key}" in guide or f"`[{key}]`" in guide or f"`[[{key}]]`" in guide, key
    # The generator's own list agrees (the test above does not rely on it).
    tables_as_paths = {p.removesuffix("[]") for p in tables} | {"robots"}
    assert set(gen.scenario_field_paths()) - tables_as_paths == set(expected)


def test_defaults_in_the_scenario_guide_are_the_code_defaults(gen: ModuleType) -> None:
    guide = gen.scenario_fields()
    tables = {"robot": RobotSpec, "control": ControlConfig, "perception": PerceptionConfig}
    tables |= {"robotarium": RobotariumConfig, "orca": OrcaConfig}
    for prefix, cls in tables.items():
        for f in dataclasses.fields(cls):
            if f.name in scenario_module.load.DERIVED_FIELDS.get(prefix, {}):
                continue
            row = next(line for line in guide.splitlines() if f"`{prefix}.{f.name}`" in line)
            assert f"`{gen.toml_value(f.default)}`" in row, row


def test_wire_reference_lists_every_key_and_message_field(gen: ModuleType) -> None:
    from swarm import messages
    from swarm.keys import ROLES, Keys

    page = gen.wire_reference()
    keys = Keys()
    for key in (
        keys.scan("{id}"),
        keys.odom("{id}"),
        keys.cmd_vel("{id}"),
        keys.peer("{id}", ("{cx}", "{cy}")),
        keys.telemetry("{id}"),
        keys.truth,
        keys.clock,
        keys.events,
        keys.join,
        *(keys.alive(role, "{id}") for role in ROLES),
    ):
        assert "`{ns}/" + key.removeprefix("swarm/") + "`" in page, key
    classes = [
        c
        for c in vars(messages).values()
        if isinstance(c, type) and issubclass(c, messages.Message) and c is not messages.Message
    ]
    assert {"Odom", "Scan", "Cmd", "Peer"} <= {c.__name__ for c in classes}
    for cls in classes:
        section = page[page.index(f"### {cls.__name__}\n") :]
        section = section[: section.find("\n### ", 1)]
        for f in dataclasses.fields(typing.cast(Any, cls)):
            assert f"| `{f.name}` |" in section, f"{cls.__name__}.{f.name}"


def test_summary_reference_lists_every_key_of_a_real_summary(
    gen: ModuleType, ex: ModuleType, tmp_path: Path
) -> None:
    scenario = load_scenario("tracking")
    _, _, summary = ex.run_scenario(ex.with_fields(scenario, duration_s=10.0), tmp_path)
    page = gen.summary_reference()
    assert list(summary) == gen.summary_keys()
    for key in summary:
        assert f"| `{key}` |" in page, key


def test_generated_pages_are_not_committed(gen: ModuleType) -> None:
    """Generated at every build, so never stale — provided no copy sits in docs/."""
    for rel in gen.pages():
        assert not (DOCS / rel).exists(), f"docs/{rel} is generated; delete the committed copy"
    for path in gen.SOURCE_FILES:
        assert (REPO / path).is_file(), f"{path} (a generated source page) no longer exists"


def test_every_figure_is_referenced_and_reproducible() -> None:
    script = (SCRIPTS / "make_figures.py").read_text(encoding="utf-8")
    made = set(re.findall(r'_save\(fig, "(\w+)"\)', script))
    text = "\n".join(p.read_text(encoding="utf-8") for p in DOCS.rglob("*.md"))
    referenced = set(re.findall(r"img/theory/(\w+)\.png", text))
    assert referenced <= made, f"figures without a script: {referenced - made}"
    on_disk = {p.stem for p in (DOCS / "img" / "theory").glob("*.png")}
    assert on_disk == made, f"run docs/scripts/make_figures.py (differ: {on_disk ^ made})"
    for page in DOCS.rglob("*.md"):
        for target in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", page.read_text(encoding="utf-8")):
            assert (page.parent / target).resolve().is_file(), f"{page}: {target}"


def test_every_scenario_example_in_the_docs_loads(tmp_path: Path) -> None:
    count = 0
    for page in DOCS.rglob("*.md"):
        for i, block in enumerate(re.findall(r"```toml\n(.*?)```", page.read_text(), re.S)):
            if "--8<--" in block or "\nname" not in "\n" + block:
                continue
            path = tmp_path / f"{page.stem}-{i}.toml"
            path.write_text(block, encoding="utf-8")
            load_scenario(str(path))  # raises ScenarioError naming the field
            count += 1
    assert count >= 3


def test_theory_numbers_are_the_code_defaults() -> None:
    """The numbers the theory pages derive with (docs/theory/index.md) are the defaults."""
    c, r = ControlConfig(), RobotSpec()
    assert (c.k1_per_s, c.k2_per_s2) == (2.0, 0.75)
    assert gain_roots(c.k1_per_s, c.k2_per_s2) == pytest.approx((0.5, 1.5))
    assert (c.tracking_omega_n_radps, c.tracking_zeta) == (0.8, 1.0)
    assert c.tracking_omega_n_radps**2 == pytest.approx(0.64)
    assert (c.q_tangent, c.q_normal) == (10.0, 1.0)
    assert (c.keep_right_accel_mps2, c.keep_right_horizon_s, c.keep_right_clearance_m) == (
        0.35,
        5.0,
        0.35,
    )
    assert (c.keep_right_side_miss_m, c.keep_right_side_cone_deg) == (0.05, 45.0)
    assert (c.v_singular_mps, c.heading_gain_per_s, c.slow_mps) == (0.02, 4.0, 0.03)
    assert (c.brake_gamma_per_s, c.brake_sectors, c.tracking_feedback_max_mps2) == (5.0, 12, 0.35)
    assert (c.speed_fraction, c.accel_fraction) == (1.0, 0.25)
    assert (c.goal_hold_m, c.goal_release_m) == (0.02, 0.05)
    assert (c.escape_after_s, c.escape_for_s, c.escape_near_m) == (1.0, 2.0, 0.5)
    assert (c.homing_gain_per_s, c.homing_speed_fraction) == (2.0, 1.0)
    assert (r.radius_m, r.safety_margin_m) == (0.15, 0.05)
    assert (r.v_max_mps, r.omega_max_radps, r.accel_max_mps2) == (0.22, 2.84, 1.0)
    # 2 % settling of a critically damped error: (1 + x) e^{−x} = 0.02 at x ≈ 5.8.
    x = 5.8
    assert (1 + x) * math.exp(-x) == pytest.approx(0.02, abs=1e-3)


def test_complex_gains_are_refused_by_the_configuration() -> None:
    """barriers.md: k₁² < 4k₂ gives complex roots and h can oscillate below 0; the
    configuration refuses such gains by name (the ODE itself: tests/unit/agent/test_barriers.py)."""
    with pytest.raises(ConfigError, match=r"k1_per_s, control\.k2_per_s2"):
        ControlConfig(k1_per_s=1.0, k2_per_s2=1.0)


# ------------------------------------------------------------------------------------------
# Theory: the barrier page
# ------------------------------------------------------------------------------------------


def _critical_gap(ex: ModuleType) -> float:
    base = load_scenario("headon")
    _, lam_max = gain_roots(base.control.k1_per_s, base.control.k2_per_s2)
    cruise = ex.BARRIER_SPEED_FRACTION * base.robot.v_max_mps
    dist = 2 * base.robot.radius_m + base.robot.safety_margin_m
    return float(
        ex.critical_gap_m(closing_speed_mps=2 * cruise, distance_m=dist, lam_per_s=lam_max)
    )


def test_critical_gap_is_where_the_initial_condition_flips(ex: ModuleType) -> None:
    d_star = _critical_gap(ex)
    assert d_star == pytest.approx(0.656, abs=1e-3)  # the number on the barrier page
    u, dist = 2 * 0.176, 0.35
    for gap, ok in ((d_star - 1e-6, False), (d_star + 1e-6, True)):
        h0, hdot0 = gap**2 - dist**2, -2 * gap * u
        assert initial_condition_ok(h0, hdot0, k1_per_s=2.0, k2_per_s2=0.75) is ok


@pytest.mark.parametrize("gap_m", [0.5, 0.6, 0.75, 0.9])
def test_initial_condition_decides_the_sign_of_h_in_closed_loop(
    ex: ModuleType, gap_m: float
) -> None:
    """barriers.md, "Checked in closed loop": two robots of the real controller cruising at each
    other from a gap d(0). Below d* the barrier is crossed, above it never; while the row is
    active h(t) follows the boundary solution A e^{−λ_min t} + B e^{−λ_max t}."""
    bare = dataclasses.replace(load_scenario("headon").control, contact_guard=False)  # bare QP
    run = ex.head_on_approach(gap_m=gap_m, config=bare)
    meets = gap_m > _critical_gap(ex)
    assert meets == initial_condition_ok(run.h0, run.hdot0, k1_per_s=2.0, k2_per_s2=0.75)
    assert run.h[0] == pytest.approx(run.h0, abs=1e-12)
    assert np.abs(run.pose[:, :, 1]).max() < 1e-9  # the robots stayed on their line
    if meets:
        assert run.h.min() >= 0.0
    else:
        assert run.h.min() < -5e-3  # clearly inside the barrier, not a rounding artefact
    predicted = ex.boundary_solution(
        run.t_s, h0=run.h0, hdot0=run.hdot0, k1_per_s=2.0, k2_per_s2=0.75
    )
    early = run.t_s <= 3.0  # the row is active; later the robots creep at ~mm/s
    assert np.abs(run.h - predicted)[early].max() < 1e-2
    assert run.h.min() == pytest.approx(predicted.min(), abs=5e-3)


@pytest.mark.parametrize("gap_m", [0.5, 0.6])
def test_the_contact_guard_keeps_a_bad_start_out_of_contact(ex: ModuleType, gap_m: float) -> None:
    """barriers.md, the last column: the starts that cross the barrier with the bare CBF-QP
    (0.5 m: the bodies touch) stay out of contact with the default controller, the intrusion
    bounded by the braking distance v²/2a = 0.176²/2 ≈ 15 mm per robot."""
    base = load_scenario("headon")
    bare = ex.head_on_approach(
        gap_m=gap_m, config=dataclasses.replace(base.control, contact_guard=False)
    )
    guarded = ex.head_on_approach(gap_m=gap_m)

    def closest(run: Any) -> float:
        return float(np.linalg.norm(run.pose[:, 0, :2] - run.pose[:, 1, :2], axis=1).min())

    dist = 2 * base.robot.radius_m + base.robot.safety_margin_m
    assert bare.h.min() < 0.0 and guarded.h.min() < 0.0  # both entered the margin
    assert guarded.h.min() > bare.h.min()  # ... the guarded pair less deeply
    assert closest(guarded) > 2 * base.robot.radius_m  # no contact
    cruise = ex.BARRIER_SPEED_FRACTION * base.robot.v_max_mps
    braking_m = cruise**2 / (2 * base.robot.accel_max_mps2)
    assert closest(guarded) >= dist - 2 * braking_m - 1e-3  # 1 mm: the 20 ms sampling


@pytest.fixture(scope="module")
def default_runs(ex: ModuleType, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """headon and circle with the default controller, run once for the tests below."""
    return {
        name: ex.run_scenario(name, tmp_path_factory.mktemp(name)) for name in ("headon", "circle")
    }


@pytest.mark.slow
@pytest.mark.parametrize("name", ["headon", "circle"])
def test_psi_bounds_of_the_derivation_hold_along_recorded_runs(
    ex: ModuleType, default_runs: dict[str, Any], name: str
) -> None:
    """barriers.md, steps 1 and 2: ψ = ḣ + λh ≥ ψ(0) e^{−λ' t} for both orders of the roots,
    and h ≥ h(0) e^{−λ_min t}, for every pair of robots that started at rest."""
    scenario, record, _ = default_runs[name]
    series = ex.pair_series(record, scenario)
    assert np.abs(series.hdot[0]).max() == 0.0  # at rest at t = 0
    lam_min, lam_max = gain_roots(scenario.control.k1_per_s, scenario.control.k2_per_s2)
    for lam, other in ((lam_max, lam_min), (lam_min, lam_max)):
        margin = ex.psi_margin(series, lam_per_s=lam, other_per_s=other)
        assert margin.min() >= -PSI_TOL_M2PS, (lam, float(margin.min()))
    t = series.t_s[:, None]
    assert (series.h - series.h[:1] * np.exp(-lam_min * t)).min() >= -H_TOL_M2


# ------------------------------------------------------------------------------------------
# Theory: the deadlock page
# ------------------------------------------------------------------------------------------


def _polar_sweep_rad(record: Any) -> np.ndarray:
    """Per robot, how far its polar angle about the origin turned over the run (unwrapped)."""
    phi = np.unwrap(np.arctan2(record.pose[:, :, 1], record.pose[:, :, 0]), axis=0)
    return phi[-1] - phi[0]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["headon", "circle"])
def test_keep_right_passes_left_to_left_in_a_counter_clockwise_roundabout(
    default_runs: dict[str, Any], name: str
) -> None:
    """deadlock.md: every robot deviates to its right, so each one's polar angle about the
    centre grows by +π (counter-clockwise) on its way to the opposite point."""
    scenario, record, summary = default_runs[name]
    assert summary["reached"] == len(scenario.robots)
    np.testing.assert_allclose(_polar_sweep_rad(record), math.pi, atol=0.1)
    if name == "headon":  # robot 0 heads +x: its right is −y; robot 1 heads −x: +y
        assert record.pose[:, 0, 1].min() < -0.1 and record.pose[:, 0, 1].max() < 0.02
        assert record.pose[:, 1, 1].max() > 0.1 and record.pose[:, 1, 1].min() > -0.02


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "q_unit", "resolves"),
    [("headon", True, False), ("headon", False, True), ("circle", False, False)],
)
def test_exact_face_offs_without_keep_right(
    ex: ModuleType, tmp_path: Path, name: str, q_unit: bool, resolves: bool
) -> None:
    """deadlock.md: without the rule the QP's answer stays on each robot's line. Head-on with
    Q = I the pair stops on the line at the barrier; a steering-friendly Q makes that unstable
    (a 1e-12 m/s² bias grows) for two robots but not for five, whose two active mirror-image
    rows pin the answer whatever Q is."""
    control: dict[str, float] = {"keep_right_accel_mps2": ex.KEEP_RIGHT_OFF_MPS2}
    if q_unit:
        control |= {"q_tangent": 1.0, "q_normal": 1.0}
    scenario = ex.with_fields(ex.with_control(load_scenario(name), **control), duration_s=30.0)
    scenario, record, s = ex.run_scenario(scenario, tmp_path)
    n = len(scenario.robots)
    assert s["collisions"] == 0
    if resolves:
        assert s["reached"] == n and s["deadlocks"] == 0
        return
    assert s["reached"] == 0 and s["deadlocks"] == n
    dist = 2 * scenario.robot.radius_m + scenario.robot.safety_margin_m
    assert s["min_separation_m"] == pytest.approx(dist, abs=5e-3)  # stopped at the barrier
    if name == "headon":
        assert np.abs(record.pose[:, :, 1]).max() < 1e-9  # never left the line


# ------------------------------------------------------------------------------------------
# Theory: the braking page
# ------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_braking_cbf_holds_a_moving_obstacle_off_as_the_steady_state_predicts(
    ex: ModuleType, tmp_path: Path
) -> None:
    """brake.md: a static-point row lets an obstacle closing at v_o push the robot back to
    d² − D² = −2 d v_o / γ (the formula on the page); tracked as moving (issue 21) the
    pedestrian of brake_approach is held outside the margin instead."""
    scenario, record, s = ex.run_scenario("brake_approach", tmp_path)
    obstacle = scenario.obstacles[0]
    v_o, gamma = obstacle.speed_mps, scenario.control.brake_gamma_per_s
    dist = scenario.robot.radius_m + scenario.robot.safety_margin_m
    d_ss = (-v_o / gamma * 2 + math.sqrt((2 * v_o / gamma) ** 2 + 4 * dist**2)) / 2
    assert d_ss**2 - dist**2 == pytest.approx(-2 * d_ss * v_o / gamma)
    assert d_ss == pytest.approx(0.177, abs=1e-3)  # the number on the page
    surface = (
        np.linalg.norm(record.pose[:, 0, :2] - record.obstacles[:, 0, :], axis=1)
        - obstacle.radius_m
    )
    assert dist <= surface.min() < dist + 0.05  # outside the margin, and 0.226 m on the page
    assert s["obstacle_contacts"] == 0


# ------------------------------------------------------------------------------------------
# The site
# ------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if importlib.util.find_spec("mkdocs") is None or importlib.util.find_spec("material") is None:
        pytest.skip("mkdocs / mkdocs-material not installed (pip install -e '.[docs]')")
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    log = result.stdout + result.stderr
    assert result.returncode == 0, log
    assert "WARNING" not in log, log
    return out


def test_site_builds_strict_with_every_page(site: Path, gen: ModuleType) -> None:
    for rel in (
        "index.html",
        "theory/barriers/index.html",
        "theory/deadlock/index.html",
        "guides/scenarios/index.html",
    ):
        assert (site / rel).is_file(), rel
    for rel in gen.pages():
        assert (site / rel.removesuffix(".md") / "index.html").is_file(), rel
    guide = (site / "guides" / "scenarios" / "index.html").read_text(encoding="utf-8")
    assert gen.SCENARIO_MARKER not in guide and "control.k1_per_s" in guide
    assert (site / "assets" / "katex" / "katex.min.js").is_file()  # math without network


def test_every_equation_is_valid_katex(site: Path) -> None:
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: KaTeX check skipped")
    items = []
    for page in site.rglob("*.html"):
        text = page.read_text(encoding="utf-8")
        for m in re.finditer(r'<(span|div) class="arithmatex">(.*?)</\1>', text, re.S):
            tex = html.unescape(m.group(2)).strip()
            display = tex.startswith("\\[")
            assert tex[:2] in ("\\(", "\\["), (page, tex)
            items.append([tex[2:-2], display, str(page.relative_to(site))])
    assert len(items) > 300
    script = (
        "const katex = require(process.argv[1]); let bad = [];"
        "for (const [tex, display, where] of JSON.parse(require('fs').readFileSync(0, 'utf8'))) {"
        "  try { katex.renderToString(tex, {displayMode: display, throwOnError: true,"
        "        strict: 'error'}); } catch (e) { bad.push(where + ': ' + e.message); } }"
        "console.log(JSON.stringify(bad));"
    )
    katex = str(DOCS / "assets" / "katex" / "katex.min.js")
    result = subprocess.run(
        [node, "-e", script, katex],
        input=json.dumps(items),
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    assert json.loads(result.stdout) == []


def test_layout_kinds_table_matches_the_loader(gen: ModuleType) -> None:
    """The layout-kind table of the guide is the loader's: every kind with only its required
    fields loads (circle, random) or needs [[robots]] (explicit)."""
    required = {kind: scenario_module.layout_fields(kind)[0] for kind in scenario_module.LAYOUTS}
    values = {"n": 3, "radius_m": 2.0, "area_min_m": [-2, -2], "area_max_m": [2, 2]}
    values["min_spacing_m"] = 0.5
    for kind, fields in required.items():
        if kind == "explicit":
            continue
        layout = {"kind": kind, **{f: values[f] for f in fields}}
        parse_scenario({"name": "x", "mode": "state", "duration_s": 20.0, "layout": layout})
        assert f'`"{kind}"`' in gen.scenario_fields()

"""Decoded but extreme: what a well-formed message with hostile numbers does downstream.

The decoders (tests/fuzz/test_decoders.py) reject NaN, inf and wrong types; a finite 1e200 passes
them. Here every field of every message that reaches control or simulation — Odom, Scan and
Peer into the controller of every mode in swarm.modes.MODES, Cmd into the world's apply path —
takes finite extremes (±1e308, ±1e200, ±1e-300, 0, huge ticks, stamps of 1e300, scans of one
beam, of 8 193 beams, of huge or zero ranges) and goes through the real codecs. Properties:

* the controller never raises, whatever decodes (plausible or not), and every command is finite
  and within the actuator limits; the next step on ordinary input is ordinary again;
* what passes :mod:`swarm.plausible` is computed normally (no step fault): the bounds stop what
  the arithmetic cannot take, so the fault path is a second line, not the first;
* a command is dropped as implausible or applied, and the world's state stays finite.

Hypothesis runs derandomized (the same examples on every run, reproducible in CI) with
``MAX_EXAMPLES`` per property; ``deadline=None``: the machine is shared, a slow example is not a
failure. The file runs in well under a minute.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agent.build import build_controller
from agent.control.controller import COMMAND_LIMIT_REL_TOL, Controller
from agent.control.pipeline import Observation, peer_message
from swarm.messages import Cmd, DecodeError, Odom, Peer, Scan
from swarm.modes import MODE_NAMES
from swarm.plausible import Bounds, cmd_reason, odom_reason, peer_reason, scan_reason
from swarm.scenario import Scenario, load_scenario
from world.episode import Episode
from world.sim import WorldModel

MAX_EXAMPLES = 150
SETTINGS = settings(
    max_examples=MAX_EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

EXTREMES = [
    0.0,
    -0.0,
    5e-324,
    1e-300,
    -1e-300,
    1e-6,
    1.0,
    -1.0,
    1e6,
    -1e6,
    3.4e38,
    1e200,
    -1e200,
    1e300,
    1e308,
    -1e308,
    1.7976931348623157e308,
    -1.7976931348623157e308,
]
TICKS = [0, 1, 2**31, 2**53, 2**62, 2**63 - 1]
finite = st.one_of(
    st.sampled_from(EXTREMES), st.floats(allow_nan=False, allow_infinity=False, width=64)
)


def _scenario(mode: str) -> Scenario:
    """A shipped scenario that exercises ``mode``: the brake test for brake, else the circle."""
    return load_scenario("brake" if mode == "brake" else "circle", mode=mode)


Setup = tuple[Scenario, Controller, tuple[Odom, Scan, Peer]]


@pytest.fixture(scope="module")
def controllers() -> dict[str, Setup]:
    """Per mode: its scenario, robot 0's controller and ordinary messages (:func:`_base`)."""
    out = {}
    for mode in MODE_NAMES:
        scenario = _scenario(mode)
        out[mode] = (scenario, build_controller(scenario, 0), _base(scenario))
    return out


def _base(scenario: Scenario) -> tuple[Odom, Scan, Peer]:
    """Ordinary messages of robot 0 mid-way (its odometry and scan, robot 1's Peer)."""
    world = WorldModel(scenario)
    st0 = world.initial_state()
    cmds = np.tile([0.15, 0.1], (world.n_robots, 1))
    for _ in range(50):
        st0 = world.step(st0, cmds)
    odom = world.odom(st0, 0)
    scan = world.scans(st0, np.random.default_rng(0))[0]
    other = world.odom(st0, min(1, world.n_robots - 1))
    peer = Peer(
        t_s=other.t_s - world.dt_s,
        tick=other.tick - 1,
        id=min(1, world.n_robots - 1),
        x_m=other.x_m,
        y_m=other.y_m,
        vx_mps=other.v_mps * math.cos(other.theta_rad),
        vy_mps=other.v_mps * math.sin(other.theta_rad),
        ax_mps2=0.1,
        ay_mps2=-0.1,
        radius_m=scenario.robot.radius_m,
    )
    return odom, scan, peer


def _replaced(msg: Any, changes: dict[str, Any]) -> dict[str, Any]:
    values = {k: v for k, v in msg.__dict__.items()}
    values.update({k: v for k, v in changes.items() if v is not None})
    return values


def _through_wire(cls: type[Any], values: dict[str, Any]) -> Any | None:
    """The message as a receiver decodes it, or None where the decoder drops it."""
    try:
        return cls.decode(cls(**values).encode())
    except DecodeError:
        return None


def _maybe(strategy: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    return st.one_of(st.none(), strategy)


odom_changes = st.fixed_dictionaries(
    {
        "t_s": _maybe(finite),
        "tick": _maybe(st.sampled_from(TICKS)),
        "x_m": _maybe(finite),
        "y_m": _maybe(finite),
        "theta_rad": _maybe(finite),
        "v_mps": _maybe(finite),
        "omega_radps": _maybe(finite),
    }
)
peer_changes = st.fixed_dictionaries(
    {
        "t_s": _maybe(finite),
        "tick": _maybe(st.sampled_from(TICKS)),
        "id": _maybe(st.sampled_from([0, 1, 2, 4, 5, 1000, 2**63 - 1])),
        "x_m": _maybe(finite),
        "y_m": _maybe(finite),
        "vx_mps": _maybe(finite),
        "vy_mps": _maybe(finite),
        "ax_mps2": _maybe(finite),
        "ay_mps2": _maybe(finite),
        "radius_m": _maybe(st.sampled_from([5e-324, 1e-300, 0.15, 1.0, 10.0])),
    }
)


def _ranges(kind: str, n: int) -> np.ndarray:
    if kind == "inf":
        return np.full(n, np.inf, dtype=np.float32)
    if kind == "zero":
        return np.zeros(n, dtype=np.float32)
    if kind == "tiny":
        return np.full(n, 1e-38, dtype=np.float32)
    if kind == "huge":
        return np.full(n, 3.4e38, dtype=np.float32)
    return np.linspace(0.0, 3.4e38, n, dtype=np.float32)  # "spread"


scan_changes = st.fixed_dictionaries(
    {
        "t_s": _maybe(finite),
        "tick": _maybe(st.sampled_from(TICKS)),
        "angle_min_rad": _maybe(finite),
        "angle_increment_rad": _maybe(finite),
        "range_min_m": _maybe(finite),
        "range_max_m": _maybe(finite),
        "ranges": _maybe(
            st.tuples(
                st.sampled_from(["inf", "zero", "tiny", "huge", "spread"]),
                st.sampled_from([1, 8, 360, 8193]),
            )
        ),
    }
)


def _scan_values(base: Scan, changes: dict[str, Any]) -> dict[str, Any]:
    ranges = changes.pop("ranges")
    values = _replaced(base, changes)
    if ranges is not None:
        kind, n = ranges
        values["ranges_m"] = _ranges(kind, n)
        if changes.get("angle_increment_rad") is None:  # keep it decodable: n beams in 2π
            values["angle_increment_rad"] = 2 * math.pi / n
    return values


def _check_command(cmd: Cmd, scenario: Scenario) -> None:
    r = scenario.robot
    assert math.isfinite(cmd.v_mps) and math.isfinite(cmd.omega_radps), cmd
    assert abs(cmd.v_mps) <= r.v_max_mps * (1 + COMMAND_LIMIT_REL_TOL), cmd
    assert abs(cmd.omega_radps) <= r.omega_max_radps * (1 + COMMAND_LIMIT_REL_TOL), cmd


def _steps(
    ctrl: Controller, scenario: Scenario, obs: Observation, ordinary: Observation
) -> Iterator[str]:
    """Step on ``obs`` from a fresh and from a warmed state, then once on ordinary input; yield
    each hostile step's fault ("" when it computed normally)."""
    warm = ctrl.step(ctrl.initial_state(), ordinary)[1]
    for state in (ctrl.initial_state(), warm):
        cmd, state, diag = ctrl.step(state, obs)
        _check_command(cmd, scenario)
        yield diag.step_fault
        later = Observation(
            odom=Odom(**{**ordinary.odom.__dict__, "t_s": ordinary.odom.t_s + ctrl.dt_s}),
            scan=None,
            peers=ordinary.peers,
        )
        cmd, _, _ = ctrl.step(state, later)
        _check_command(cmd, scenario)


@pytest.mark.parametrize("mode", MODE_NAMES)
@SETTINGS
@given(odom_c=odom_changes, peer_c=st.lists(peer_changes, max_size=3), scan_c=scan_changes)
def test_extreme_messages_never_break_a_controller(
    controllers: dict[str, Setup],
    mode: str,
    odom_c: dict[str, Any],
    peer_c: list[dict[str, Any]],
    scan_c: dict[str, Any],
) -> None:
    scenario, ctrl, (odom0, scan0, peer0) = controllers[mode]
    bounds = Bounds.from_scenario(scenario)
    ordinary = Observation(odom=odom0, scan=scan0, peers=[peer0])
    odom = _through_wire(Odom, _replaced(odom0, odom_c))
    scan = _through_wire(Scan, _scan_values(scan0, dict(scan_c)))
    peers = [p for c in peer_c if (p := _through_wire(Peer, _replaced(peer0, c))) is not None]
    if odom is None:
        return  # dropped by the decoder: nothing reaches the controller

    # Unfiltered: whatever decodes, the controller brakes rather than raise. numpy warns of the
    # overflows it meets on the way (inf, caught by the finiteness check): expected here, while
    # on plausible input below any warning fails the test (pytest's filterwarnings = error).
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        list(_steps(ctrl, scenario, Observation(odom=odom, scan=scan, peers=peers), ordinary))

    # Filtered as the agent node filters: what is plausible computes without a fault.
    if odom_reason(bounds, odom) is not None:
        return  # dropped as implausible
    now = odom.t_s
    kept_scan = (
        scan if scan is not None and scan_reason(bounds, scan, now_t_s=now) is None else None
    )
    kept = [p for p in peers if peer_reason(bounds, p, key_id=p.id, now_t_s=now) is None]
    obs = Observation(odom=odom, scan=kept_scan, peers=kept)
    for fault in _steps(ctrl, scenario, obs, ordinary):
        assert fault == "", fault


cmd_changes = st.fixed_dictionaries(
    {
        "t_s": _maybe(finite),
        "tick": _maybe(st.sampled_from(TICKS)),
        "v_mps": _maybe(finite),
        "omega_radps": _maybe(finite),
    }
)


@pytest.fixture(scope="module")
def episode(tmp_path_factory: pytest.TempPathFactory) -> Episode:
    return Episode(load_scenario("circle"), Path(tmp_path_factory.mktemp("hostile")), transport="t")


@SETTINGS
@given(changes=st.lists(cmd_changes, min_size=1, max_size=5))
def test_extreme_commands_never_break_the_world(
    episode: Episode, changes: list[dict[str, Any]]
) -> None:
    bounds = Bounds.from_scenario(episode.scenario)
    base = Cmd(t_s=episode.state.t_s, tick=episode.tick, v_mps=0.1, omega_radps=0.2)
    cmds = np.full((episode.n, 2), np.nan)
    for robot, c in enumerate(changes):
        cmd = _through_wire(Cmd, _replaced(base, c))
        if cmd is None or cmd_reason(bounds, cmd, now_tick=episode.tick) is not None:
            continue  # dropped: the robot gets no command this tick (it stops)
        cmds[robot] = (cmd.v_mps, cmd.omega_radps)
    before = episode.tick
    episode.advance(cmds, [None] * episode.n)
    st_ = episode.state
    assert st_.tick == before + 1
    assert np.isfinite(st_.pose).all() and np.isfinite(st_.velocity).all()
    r = episode.scenario.robot
    assert (np.abs(st_.velocity[:, 0]) <= r.v_max_mps).all()
    assert (np.abs(st_.velocity[:, 1]) <= r.omega_max_radps).all()


def test_the_issue_s_peer_and_odometry_are_implausible() -> None:
    """The two messages of issue 24 (a Peer at x = 1e200, an odometry at x = 1e308)."""
    scenario = load_scenario("circle")
    bounds = Bounds.from_scenario(scenario)
    odom0, _, peer0 = _base(scenario)
    peer = Peer(**_replaced(peer0, {"x_m": 1e200, "id": 3, "t_s": 0.0, "tick": 0}))
    odom = Odom(**_replaced(odom0, {"x_m": 1e308}))
    assert "position" in (peer_reason(bounds, peer, key_id=3, now_t_s=odom0.t_s) or "")
    assert "position" in (odom_reason(bounds, odom) or "")
    assert peer_reason(bounds, peer0, key_id=peer0.id, now_t_s=odom0.t_s) is None
    assert odom_reason(bounds, odom0) is None
    # Its id must be the one in its key.
    assert "key" in (peer_reason(bounds, peer0, key_id=3, now_t_s=odom0.t_s) or "")


def test_a_peer_message_of_every_mode_is_plausible_to_its_neighbours(
    controllers: dict[str, Setup],
) -> None:
    """What a robot itself publishes (its odometry, the z it applied) passes its neighbours'
    check, at the extreme of what the controller can command: full reversal at v_max."""
    for scenario, ctrl, (odom0, _, _) in controllers.values():
        bounds = Bounds.from_scenario(scenario)
        r = scenario.robot
        fast = Odom(**_replaced(odom0, {"v_mps": -r.v_max_mps}))
        state = ctrl.step(ctrl.initial_state(), Observation(odom=fast))[1]
        peer = peer_message(ctrl.robot, fast, state)
        assert peer_reason(bounds, peer, key_id=0, now_t_s=fast.t_s + ctrl.dt_s) is None

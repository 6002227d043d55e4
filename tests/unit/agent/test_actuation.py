"""The controller's compensation for a known base (agent/control/actuation.py), checked against
the world's own simulation of that base (world/realism.py) and in closed loop."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from agent.control.actuation import ActuationModel
from swarm.actuation import wheel_model
from swarm.config.realism import RealismConfig
from swarm.messages import Odom
from swarm.metrics import summarize
from swarm.record import read_record
from swarm.scenario import parse_scenario, scenario_path
from world.realism import Base

DT_S = 0.02
V_MAX, W_MAX = 0.22, 2.84


def _models(**fields: float) -> tuple[Base, ActuationModel]:
    cfg = RealismConfig(**fields)
    base = Base(cfg, dt_s=DT_S, v_max_mps=V_MAX, omega_max_radps=W_MAX)
    wheels = wheel_model(cfg, v_max_mps=V_MAX, omega_max_radps=W_MAX)
    return base, ActuationModel(latency_s=cfg.cmd_latency_s, dt_s=DT_S, wheels=wheels)


def _odom(k: int, pose: np.ndarray, vel: np.ndarray) -> Odom:
    return Odom(
        t_s=k * DT_S,
        tick=k,
        x_m=float(pose[0]),
        y_m=float(pose[1]),
        theta_rad=float(pose[2]),
        v_mps=float(vel[0]),
        omega_radps=float(vel[1]),
    )


@pytest.mark.parametrize(
    "fields",
    [
        {"cmd_latency_s": 0.06},
        {"cmd_latency_s": 0.05},
        {"cmd_latency_s": 0.04, "wheel_time_constant_s": 0.1},
        {"cmd_latency_s": 0.1, "wheel_time_constant_s": 0.3, "wheel_accel_max_mps2": 1.5},
    ],
)
def test_the_prediction_is_where_the_world_puts_the_robot(fields: dict[str, float]) -> None:
    """At every tick k, the odometry driven over the latency by the commands in flight is the
    world's state at t_k + L: the same model, so 1e-9 (rounding); the commands sent after k act
    only later. A latency that is not a whole number of ticks lands between two ticks' states:
    within one tick's travel of each."""
    base, act = _models(**fields)
    whole = act.split_s == 0.0
    rng = np.random.default_rng(7)
    cmds = [(rng.uniform(-V_MAX, V_MAX), rng.uniform(-W_MAX, W_MAX)) for _ in range(60)]
    pose, state = np.zeros((1, 3)), base.initial(1)
    poses, vels = [pose[0].copy()], [np.zeros(2)]
    for cmd in cmds:
        pose, vel, state = base.step(pose, state, np.array([cmd]), lost=np.zeros(1, dtype=bool))
        poses.append(pose[0].copy())
        vels.append(vel[0].copy())
    lag = act.lag_ticks
    for k in range(lag + 2, 60 - lag - 1):
        sent = tuple(cmds[max(0, k - act.history) : k])
        ahead = act.predict(_odom(k, poses[k], vels[k]), sent)
        assert ahead.tick == k and ahead.t_s == pytest.approx(k * DT_S + act.latency_s)
        if whole:
            np.testing.assert_allclose(
                [ahead.x_m, ahead.y_m, ahead.v_mps, ahead.omega_radps],
                [*poses[k + lag][:2], *vels[k + lag]],
                atol=1e-9,
            )
        else:  # between two ticks' states: within one tick's motion of each
            step_m = V_MAX * DT_S
            for j in (k + lag, k + lag + 1):
                assert np.hypot(ahead.x_m - poses[j][0], ahead.y_m - poses[j][1]) <= step_m + 1e-9


def test_leading_through_the_lag_reaches_the_speed_in_one_period() -> None:
    """With τ = 0.1 s a plain command reaches 18 % of a speed change in 20 ms; the led one
    reaches all of it (1e-9) whenever the target stays within the limits (here 0.14 m/s and
    1.7 rad/s for a change of 0.022 m/s and 0.3 rad/s)."""
    base, act = _models(wheel_time_constant_s=0.1)
    state = base.initial(1)
    pose = np.zeros((1, 3))
    pose, vel, state = base.step(pose, state, np.array([[0.1, 0.0]]), lost=np.zeros(1, bool))
    now = _odom(1, pose[0], vel[0])
    v_lead, w_lead = act.lead(0.04, 0.3, now=now)
    assert abs(v_lead) <= V_MAX and abs(w_lead) <= W_MAX
    _, vel2, _ = base.step(pose, state, np.array([[v_lead, w_lead]]), lost=np.zeros(1, bool))
    np.testing.assert_allclose(vel2[0], (0.04, 0.3), atol=1e-9)
    _, plain, _ = base.step(pose, state, np.array([[0.04, 0.3]]), lost=np.zeros(1, bool))
    assert abs(plain[0, 0] - 0.04) > 0.5 * abs(0.04 - vel[0, 0])


def _makespan(tmp_path: Path, realism: dict[str, object], **control: object) -> dict:
    from swarm.app.runner import run_inprocess

    table = tomllib.loads(scenario_path("headon").read_text())
    table["realism"] = realism
    if control:
        table["control"] = control
    out = tmp_path / f"run{len(list(tmp_path.iterdir()))}"
    run_inprocess(parse_scenario(table), out)
    return summarize(read_record(out))


@pytest.mark.slow
def test_compensation_gives_back_the_ideal_run(tmp_path: Path) -> None:
    """Head-on with the Burger's base (40 ms latency, 0.1 s wheel lag, lost commands, odometry
    error): compensated, the makespan is the ideal one to a tick; without it 50 % longer
    (measured 22.8 s ideal and compensated, 35.8 s not)."""
    ideal = _makespan(tmp_path, {})
    burger = _makespan(tmp_path, {"profile": "turtlebot3"})
    plain = _makespan(tmp_path, {"profile": "turtlebot3"}, compensate_actuation=False)
    for s in (ideal, burger, plain):
        assert s["collisions"] == 0 and s["reached"] == 2, s
    assert burger["makespan_s"] == pytest.approx(ideal["makespan_s"], abs=0.2)
    assert plain["makespan_s"] > 1.2 * ideal["makespan_s"]


def test_the_least_violating_speed_matches_a_fine_grid() -> None:
    """Against an oracle: the best of 200 001 speeds on a grid over [−v_max, v_max] (its step
    2.2e-6 m/s bounds the difference of the slacks by max|a|·step)."""
    from agent.control.modes.brake import least_violating_speed

    rng = np.random.default_rng(11)
    grid = np.linspace(-V_MAX, V_MAX, 200_001)
    for _ in range(200):
        rows = [(rng.uniform(-1, 1), rng.uniform(-0.5, 0.5)) for _ in range(rng.integers(1, 6))]
        v = least_violating_speed(rows, V_MAX)
        slack = np.min([a * grid - b for a, b in rows], axis=0)
        best = min(a * v - b for a, b in rows)
        assert -V_MAX <= v <= V_MAX
        assert best >= slack.max() - 1.0 * (grid[1] - grid[0]) - 1e-12


def test_one_robots_scalar_base_is_the_vector_one() -> None:
    """swarm.actuation's scalar path (the controller's prediction) against its N-robot path
    (the world's base) on random states, targets and durations: the same operations, so equal
    to rounding (1e-12 m, m/s)."""
    m = wheel_model(
        RealismConfig(wheel_time_constant_s=0.1, wheel_accel_max_mps2=1.5),
        v_max_mps=V_MAX,
        omega_max_radps=W_MAX,
    )
    rng = np.random.default_rng(11)
    for _ in range(50):
        pose = rng.uniform(-3.0, 3.0, 3)
        wheels = rng.uniform(-0.3, 0.3, 2)
        target = rng.uniform(-0.3, 0.3, 2)
        duration = float(rng.uniform(0.0, 0.05))
        p_vec, w_vec = m.advance(pose[None], wheels[None], target[None], duration)
        p_one, w_one = m.advance_one(tuple(pose), tuple(wheels), tuple(target), duration)
        np.testing.assert_allclose(p_one, p_vec[0], atol=1e-12)
        np.testing.assert_allclose(w_one, w_vec[0], atol=1e-12)
        v_vec, o_vec = m.unicycle(w_vec)
        np.testing.assert_allclose(m.unicycle_one(w_one), (v_vec[0], o_vec[0]), atol=1e-12)

"""The world's real-robot imperfections (world/realism.py) against closed forms, and the
``[realism]`` table's loading (swarm/config/realism.py)."""

from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest

from swarm.config.realism import PROFILES, TURTLEBOT3, RealismConfig, build_realism
from swarm.config.validate import ConfigError
from swarm.geometry import integrate_unicycle
from swarm.messages import Odom, Scan
from swarm.scenario import load_scenario, parse_scenario, scenario_path, scenario_to_dict
from world.episode import Episode
from world.realism import Base, Sensors
from world.sim import WorldModel

DT_S = 0.02
V_MAX, W_MAX = 0.22, 2.84


def _base(**fields: float) -> Base:
    return Base(RealismConfig(**fields), dt_s=DT_S, v_max_mps=V_MAX, omega_max_radps=W_MAX)


def _drive(base: Base, commands: list[tuple[float, float]], *, lost: list[bool] | None = None):
    """Step one robot from the origin through ``commands`` (one per tick); poses and
    end-of-tick velocities per tick."""
    pose, state = np.zeros((1, 3)), base.initial(1)
    poses, vels = [], []
    for k, cmd in enumerate(commands):
        mask = np.array([bool(lost[k]) if lost else False])
        pose, vel, state = base.step(pose, state, np.array([cmd], dtype=float), lost=mask)
        poses.append(pose[0].copy())
        vels.append(vel[0].copy())
    return np.array(poses), np.array(vels)


def test_a_base_without_imperfections_integrates_like_the_ideal_world() -> None:
    """Substeps of one constant arc compose to the arc: 1e-12 m is float rounding."""
    rng = np.random.default_rng(3)
    cmds = [(rng.uniform(-V_MAX, V_MAX), rng.uniform(-W_MAX, W_MAX)) for _ in range(50)]
    poses, vels = _drive(_base(), cmds)
    pose = np.zeros((1, 3))
    for k, (v, w) in enumerate(cmds):
        pose = integrate_unicycle(pose, np.array([v]), np.array([w]), DT_S)
        np.testing.assert_allclose(poses[k], pose[0], atol=1e-12)
        np.testing.assert_allclose(vels[k], (v, w), atol=1e-12)


@pytest.mark.parametrize("latency_s", [0.02, 0.04, 0.05, 0.13])
def test_latency_delays_a_command_by_exactly_the_latency(latency_s: float) -> None:
    """A speed step sent at tick 0 moves the robot from t = latency on: x(t) = v·(t − L)."""
    v = 0.2
    poses, _ = _drive(_base(cmd_latency_s=latency_s), [(v, 0.0)] * 20)
    t_end = DT_S * np.arange(1, 21)
    np.testing.assert_allclose(poses[:, 0], v * np.clip(t_end - latency_s, 0.0, None), atol=1e-12)


@pytest.mark.parametrize("tau_s", [0.05, 0.1, 0.3])
def test_wheel_lag_is_first_order(tau_s: float) -> None:
    """The speed after a step is v·(1 − e^(−t/τ)) at every tick's end (the substep update is
    the exact discretization of the lag: float rounding only)."""
    v = 0.2
    _, vels = _drive(_base(wheel_time_constant_s=tau_s), [(v, 0.0)] * 40)
    t_end = DT_S * np.arange(1, 41)
    np.testing.assert_allclose(vels[:, 0], v * -np.expm1(-t_end / tau_s), atol=1e-12)


def test_wheel_slew_limit_ramps_the_speed() -> None:
    a = 0.5
    _, vels = _drive(_base(wheel_accel_max_mps2=a), [(0.2, 0.0)] * 40)
    t_end = DT_S * np.arange(1, 41)
    np.testing.assert_allclose(vels[:, 0], np.minimum(0.2, a * t_end), atol=1e-12)


def test_a_lost_command_leaves_the_last_received_one_in_force() -> None:
    cmds = [(0.1, 0.0), (0.2, 0.5), (0.0, 0.0), (0.15, -1.0)]
    _, vels = _drive(_base(cmd_loss_prob=0.5), cmds, lost=[False, True, True, False])
    np.testing.assert_allclose(vels, [(0.1, 0.0), (0.1, 0.0), (0.1, 0.0), (0.15, -1.0)])


def test_odometry_error_statistics() -> None:
    """White noise, bias and the Gauss–Markov drift have the stated sizes: over 400 robots ×
    200 ticks a sample std is within 5 % (its relative error is ~1/√(2·samples) < 1 %; the
    drift's samples are correlated over ticks, so its bound is looser)."""
    n, ticks = 400, 200
    cfg = RealismConfig(
        pose_noise_std_m=0.01, heading_noise_std_rad=0.02, pose_bias_m=0.03, pose_drift_std_m=0.02
    )
    sensors = Sensors(cfg, n=n, dt_s=DT_S, seed=1)
    np.testing.assert_allclose(np.linalg.norm(sensors.bias_m, axis=1), 0.03, rtol=1e-12)
    truth = np.zeros((n, 3))
    errors = np.array([sensors.measured_pose(truth) for _ in range(ticks)])  # (ticks, n, 3)
    drift = errors[:, :, :2] - sensors.bias_m
    assert np.std(drift) == pytest.approx(math.hypot(0.01, 0.02), rel=0.05)
    assert np.std(errors[:, :, 2]) == pytest.approx(0.02, rel=0.05)
    # Consecutive ticks' drift is correlated (e^(−dt/T) ≈ 0.998), the white part is not.
    step = np.diff(drift, axis=0)
    white_var = 2 * 0.01**2
    assert np.var(step) == pytest.approx(white_var, rel=0.05)


def test_ideal_sensors_report_the_truth() -> None:
    sensors = Sensors(RealismConfig(), n=3, dt_s=DT_S, seed=0)
    pose = np.array([[1.0, 2.0, 0.5], [0.0, 0.0, -3.0], [4.0, -1.0, 3.1]])
    np.testing.assert_array_equal(sensors.measured_pose(pose), pose)
    assert not sensors.commands_lost().any()
    assert sensors.beams(360) is None


def _episode(tmp_path, **realism: float) -> Episode:
    table = tomllib.loads(scenario_path("vision").read_text())
    table["realism"] = realism
    return Episode(parse_scenario(table), tmp_path, transport="inprocess")


def test_scans_are_lost_restamped_and_vary_in_beams(tmp_path) -> None:
    ep = _episode(tmp_path, scan_loss_prob=0.3, scan_stamp_jitter_s=0.01, scan_beams_jitter=4)
    got, lost, beams, stamp_errors = 0, 0, set(), []
    for _ in range(60):
        _, scans = ep.sense()
        assert scans is not None  # the state is moved on to the next lidar tick below
        for payload in scans:
            if payload is None:
                lost += 1
                continue
            got += 1
            scan = Scan.decode(payload)
            beams.add(len(scan.ranges_m))
            assert scan.angle_increment_rad * len(scan.ranges_m) == pytest.approx(2 * math.pi)
            stamp_errors.append(scan.t_s - ep.state.t_s)
        ep.state = dataclasses.replace(ep.state, tick=ep.state.tick + 5, t_s=ep.state.t_s + 0.1)
    assert lost / (lost + got) == pytest.approx(0.3, abs=0.07)  # 300 scans: 3σ ≈ 0.08
    assert beams <= set(range(356, 365)) and len(beams) >= 5
    assert np.std(stamp_errors) == pytest.approx(0.01, rel=0.25)
    ep.close()


def test_varied_beam_counts_see_the_same_world(tmp_path) -> None:
    """A robot's scan with another beam count is the same disc world sampled at other angles:
    the nearest return agrees with the 360-beam scan to the angular sampling (3 cm at 3 m)."""
    ep = _episode(tmp_path)
    world, st = ep.world, ep.state
    ideal = world.scans(st, None)
    varied = world.scans(st, None, beams=np.array([359, 361, 360, 355, 366]))
    for a, b in zip(ideal, varied, strict=True):
        assert np.nanmin(np.where(np.isinf(a.ranges_m), np.nan, a.ranges_m)) == pytest.approx(
            np.nanmin(np.where(np.isinf(b.ranges_m), np.nan, b.ranges_m)), abs=0.03
        )
    assert [len(s.ranges_m) for s in varied] == [359, 361, 360, 355, 366]
    np.testing.assert_array_equal(varied[2].ranges_m, ideal[2].ranges_m)
    ep.close()


def test_truth_and_record_stay_exact(tmp_path) -> None:
    """Odometry carries the error, the world state (truth) does not."""
    ep = _episode(tmp_path, pose_bias_m=0.05)
    odoms, _ = ep.sense()
    for i, odom in enumerate(map(Odom.decode, odoms)):
        err = math.hypot(odom.x_m - ep.state.pose[i, 0], odom.y_m - ep.state.pose[i, 1])
        assert err == pytest.approx(0.05, rel=1e-9)
    start = [(p.start.x_m, p.start.y_m) for p in ep.scenario.robots]
    np.testing.assert_array_equal(ep.state.pose[:, :2], start)
    ep.close()


# --- the table ------------------------------------------------------------------------------


def test_a_profile_fills_what_the_table_leaves_out() -> None:
    cfg = build_realism({"profile": TURTLEBOT3, "cmd_latency_s": 0.1})
    assert cfg.cmd_latency_s == 0.1
    for name, value in PROFILES[TURTLEBOT3].items():
        if name != "cmd_latency_s":
            assert getattr(cfg, name) == value, name
    assert not cfg.is_ideal and RealismConfig().is_ideal


def test_the_profile_sets_the_scan_rate_and_round_trips() -> None:
    scenario = load_scenario("headon", realism=TURTLEBOT3)
    assert scenario.timing.lidar_hz == PROFILES[TURTLEBOT3]["lidar_hz"]
    assert parse_scenario(scenario_to_dict(scenario)) == scenario
    assert "realism" not in scenario_to_dict(load_scenario("headon"))


@pytest.mark.parametrize(
    ("table", "field", "words"),
    [
        ({"profile": "burger"}, "realism.profile", "must be one of"),
        ({"cmd_latency_ms": 40}, "realism.cmd_latency_ms", "did you mean 'cmd_latency_s'"),
        ({"cmd_latency_s": 40.0}, "realism.cmd_latency_s", "in [0, 2]"),
        ({"cmd_loss_prob": 1.0}, "realism.cmd_loss_prob", "in [0, 1)"),
        ({"scan_beams_jitter": 1.5}, "realism.scan_beams_jitter", "integer"),
        ({"pose_noise_std_m": -0.01}, "realism.pose_noise_std_m", "in [0, 10]"),
    ],
)
def test_bad_realism_is_named(table: dict[str, object], field: str, words: str) -> None:
    with pytest.raises(ConfigError) as err:
        build_realism(table)
    assert err.value.field == field and words in err.value.reason, err.value


def test_a_scan_rate_set_twice_must_agree() -> None:
    table = tomllib.loads(scenario_path("headon").read_text())
    table["timing"] = {"lidar_hz": 10.0}
    table["realism"] = {"lidar_hz": 5.0}
    with pytest.raises(ConfigError) as err:
        parse_scenario(table)
    assert err.value.field == "realism.lidar_hz"
    table["timing"] = {"lidar_hz": 5.0}
    assert parse_scenario(table).timing.lidar_hz == 5.0


def test_world_model_uses_the_base_only_with_actuation_realism() -> None:
    ideal = WorldModel(load_scenario("headon"))
    burger = WorldModel(load_scenario("headon", realism=TURTLEBOT3))
    assert ideal.base is None and ideal.initial_state().base is None
    assert burger.base is not None and burger.base.lag_ticks == 2

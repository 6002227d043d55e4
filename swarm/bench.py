"""Benchmarks (``swarm bench ...``): JSON out, medians and tails measured in one run.

Benchmarks, not tests: this machine is shared and noisy, so targets are checked here, on
percentiles of many samples, and reported — never asserted in a timed unit test.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from agent.build import build_controller
from agent.control.controller import Controller, Observation
from swarm.messages import Odom, Peer
from swarm.scenario import load_scenario


def percentiles_us(samples_ns: list[int]) -> dict[str, float]:
    a = np.asarray(samples_ns, dtype=np.float64) * 1e-3
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99))}


def _time_calls(fn: Callable[[], object], *, samples: int, warmup: int) -> list[int]:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(samples):
        t0 = time.perf_counter_ns()
        fn()
        out.append(time.perf_counter_ns() - t0)
    return out


def crossing_observation(*, neighbours: int, t_s: float = 9.0) -> Observation:
    """Robot 0 of the 5-robot circle 1 m from the centre, ``neighbours`` others converging on
    it: every barrier row is live and the keep-right rule is active."""
    rho, speed = 1.0, 0.176
    peers = []
    for i in range(1, neighbours + 1):
        a = 2.0 * math.pi * i / (neighbours + 1)
        peers.append(
            Peer(
                t_s=t_s - 0.02,
                tick=449,
                id=i,
                x_m=rho * math.cos(a),
                y_m=rho * math.sin(a),
                vx_mps=-speed * math.cos(a),
                vy_mps=-speed * math.sin(a),
                ax_mps2=0.0,
                ay_mps2=0.0,
                radius_m=0.15,
            )
        )
    odom = Odom(
        t_s=t_s, tick=450, x_m=rho, y_m=0.0, theta_rad=math.pi, v_mps=speed, omega_radps=0.0
    )
    return Observation(odom=odom, peers=peers)


def naive_lab_step(controller: Controller, obs: Observation) -> tuple[float, float]:
    """The usual lab solution of the same step: an Opti problem built from scratch and solved
    with ipopt every tick (same cost, same rows). A reference for the benchmark only."""
    cfg = controller.config
    odom = obs.odom
    th, v = odom.theta_rad, odom.v_mps
    c, s = math.cos(th), math.sin(th)
    p = np.array([odom.x_m, odom.y_m])
    vw = np.array([v * c, v * s])
    p_d, v_d, a_d = controller.trajectory.sample(odom.t_s)
    g = controller.gains
    z_track = np.array(a_d) + g.kd_per_s * (np.array(v_d) - vw) + g.kp_per_s2 * (np.array(p_d) - p)
    R = np.array([[c, -s], [s, c]])
    Q = R @ np.diag([cfg.q_tangent, cfg.q_normal]) @ R.T
    opti = ca.Opti()
    z = opti.variable(2)
    e = z - z_track
    opti.minimize(ca.mtimes([e.T, Q, e]))
    for q in obs.peers:
        po = np.array([q.x_m, q.y_m])
        vo = np.array([q.vx_mps, q.vy_mps])
        d, dd = p - po, vw - vo
        dist = controller.robot.radius_m + q.radius_m + controller.robot.safety_margin_m
        h = d @ d - dist**2
        hdot = 2 * d @ dd
        hddot = 2 * dd @ dd + 2 * ca.mtimes(d.reshape(1, 2), z)
        opti.subject_to(hddot + cfg.k1_per_s * hdot + cfg.k2_per_s2 * h >= 0)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
    sol = opti.solve()
    zs = np.asarray(sol.value(z)).ravel()
    return float(v + (c * zs[0] + s * zs[1]) * controller.dt_s), float((-s * zs[0] + c * zs[1]) / v)


def bench_control(
    *, samples: int = 5000, naive_samples: int = 200, neighbours: int = 4
) -> dict[str, Any]:
    """Per-agent control step (tracking + CBF-QP, ``neighbours`` neighbours) and its QP call."""
    scenario = load_scenario("circle")
    controller = build_controller(scenario, 0)
    state = controller.initial_state()
    obs = crossing_observation(neighbours=neighbours)
    step_ns = _time_calls(lambda: controller.step(state, obs), samples=samples, warmup=500)
    qp_us = [controller.step(state, obs)[2].qp_us for _ in range(samples)]
    naive_ns = _time_calls(lambda: naive_lab_step(controller, obs), samples=naive_samples, warmup=5)
    step = percentiles_us(step_ns)
    naive = percentiles_us(naive_ns)
    qp = {"p50": float(np.percentile(qp_us, 50)), "p99": float(np.percentile(qp_us, 99))}
    return {
        "benchmark": "control",
        "neighbours": neighbours,
        "samples": samples,
        "naive_samples": naive_samples,
        "control_step_us": step,
        "qp_solve_us": qp,
        "naive_step_us": naive,
        "ratio": naive["p50"] / step["p50"],
        "qp_plugin": "daqp",
        "targets": {"control_step_p50_us": 100.0, "qp_p50_us": 60.0, "ratio_min": 50.0},
        "met": bool(
            step["p50"] <= 100.0 and qp["p50"] <= 60.0 and naive["p50"] / step["p50"] >= 50.0
        ),
    }


def bench_perception(*, samples: int = 2000, robots_in_view: int = 10) -> dict[str, Any]:
    """Scan-to-command: one vision-mode control step that folds in a fresh 360-beam scan with
    ``robots_in_view`` other robots around the sensor (perception update + prediction + QP)."""
    from world.sim import WorldModel, WorldState

    scenario = load_scenario("vision", n=robots_in_view + 1)
    world = WorldModel(scenario)
    st0 = world.initial_state()
    # Robot 0 at the centre of a 1.5 m ring of the others: every one of them in view.
    pose = st0.pose.copy()
    ang = np.linspace(0.0, 2.0 * np.pi, robots_in_view, endpoint=False)
    pose[1:, 0], pose[1:, 1] = 1.5 * np.cos(ang), 1.5 * np.sin(ang)
    pose[0] = (0.0, 0.0, 0.0)
    vel = np.zeros((len(pose), 2))  # the ring stands; robot 0 drives at 0.15 m/s
    vel[0, 0] = 0.15
    rng = np.random.default_rng(0)
    controller = build_controller(scenario, 0)
    state = controller.initial_state()
    timings: list[int] = []
    statuses: dict[str, int] = {}
    for k in range(samples + 50):
        st = WorldState(tick=k, t_s=k * 0.1, pose=pose, velocity=vel)
        scan = world.scans(st, rng)[0]
        obs = Observation(odom=world.odom(st, 0), scan=scan)
        t0 = time.perf_counter_ns()
        _, state, diag = controller.step(state, obs)
        if k >= 50:
            timings.append(time.perf_counter_ns() - t0)
            statuses[diag.qp_status.name] = statuses.get(diag.qp_status.name, 0) + 1
    tracks = len(state.perception.tracks)
    step = percentiles_us(timings)
    return {
        "benchmark": "perception",
        "robots_in_view": robots_in_view,
        "tracks": tracks,
        "beams": scenario.lidar.beams,
        "samples": samples,
        "scan_to_command_us": step,
        "qp_status": statuses,
        "targets": {"scan_to_command_p50_us": 300.0},
        "met": bool(step["p50"] <= 300.0),
    }

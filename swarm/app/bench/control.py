"""``swarm bench control``: one agent's control step (tracking + CBF-QP) and its QP call, against
the naive lab way of the same step (:mod:`swarm.app.bench.naive`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from agent.build import build_controller
from agent.control.controller import Controller, Observation
from swarm.app.bench.naive import naive_lab_step
from swarm.app.bench.timing import percentiles_us, time_calls
from swarm.messages import Odom, Peer
from swarm.scenario import load_scenario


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


def parked_observation(controller: Controller, *, neighbours: int) -> Observation:
    """The robot at rest on its goal after its reference has ended, ``neighbours`` others
    standing 1 m around it: the tick most robots of a finished swarm spend their time in."""
    gx, gy = controller.trajectory.goal_m
    t_s = controller.trajectory.end_s + 5.0
    tick = round(t_s / controller.dt_s)
    peers = [
        Peer(
            t_s=t_s - controller.dt_s,
            tick=tick - 1,
            id=i,
            x_m=gx + math.cos(i),
            y_m=gy + math.sin(i),
            vx_mps=0.0,
            vy_mps=0.0,
            ax_mps2=0.0,
            ay_mps2=0.0,
            radius_m=0.15,
        )
        for i in range(1, neighbours + 1)
    ]
    odom = Odom(t_s=t_s, tick=tick, x_m=gx, y_m=gy, theta_rad=0.3, v_mps=0.0, omega_radps=0.0)
    return Observation(odom=odom, peers=peers)


def bench_control(
    *, samples: int = 5000, naive_samples: int = 200, neighbours: int = 4
) -> dict[str, Any]:
    """Per-agent control step (tracking + CBF-QP, ``neighbours`` neighbours) and its QP call."""
    scenario = load_scenario("circle")
    controller = build_controller(scenario, 0)
    state = controller.initial_state()
    obs = crossing_observation(neighbours=neighbours)
    step_ns = time_calls(lambda: controller.step(state, obs), samples=samples, warmup=500)
    qp_us = [controller.step(state, obs)[2].qp_us for _ in range(samples)]
    parked = parked_observation(controller, neighbours=neighbours)
    parked_ns = time_calls(lambda: controller.step(state, parked), samples=samples, warmup=500)
    naive_ns = time_calls(lambda: naive_lab_step(controller, obs), samples=naive_samples, warmup=5)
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
        "parked_step_us": percentiles_us(parked_ns),  # at rest on the goal, neighbours clear
        "naive_step_us": naive,
        "ratio": naive["p50"] / step["p50"],
        "qp_plugin": "daqp",
    }

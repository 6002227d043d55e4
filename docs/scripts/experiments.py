"""Closed-loop experiments behind the theory pages, on the project's real code.

Shared by ``docs/scripts/make_figures.py`` (the figures of the site) and
``tests/integration/test_docs.py`` (the checks of the claims the theory pages make), so that a
figure shows exactly what a test checks. Nothing here is a model of the controller: every run steps
:class:`agent.control.controller.Controller` and the world's exact unicycle
(:class:`world.sim.WorldModel`), or runs a whole scenario through
:func:`swarm.app.runner.run_inprocess`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from agent.control.barriers import gain_roots
from agent.control.controller import Controller, Observation, RobotModel
from agent.control.tracking import Limits
from agent.control.trajectory import plan_point_to_point
from swarm.app.runner import run_inprocess
from swarm.config.control import ControlConfig
from swarm.messages import Peer
from swarm.metrics import summarize
from swarm.record import Record, read_record
from swarm.scenario import Scenario, load_scenario, parse_scenario, scenario_to_dict
from world.sim import WorldModel, WorldState

# The keep-right rule cannot be switched off by configuration (every gain must be > 0); this
# acceleration is so small that the rule's bias is below the QP's tolerance: "off" in effect.
KEEP_RIGHT_OFF_MPS2 = 1e-12
# The barrier page's head-on example closes at 2 × 0.176 m/s (0.8 v_max: the reference's cruise
# speed when the page was measured; the default is now v_max). Kept so that its numbers hold.
BARRIER_SPEED_FRACTION = 0.8


@dataclass(frozen=True)
class PairSeries:
    """Barrier values of every robot pair over a run: arrays (T, P), pairs in triu order."""

    t_s: np.ndarray  # (T,)
    h: np.ndarray  # ‖pᵢ − pⱼ‖² − D², m²
    hdot: np.ndarray  # dh/dt just after each tick (the velocity applied over the tick), m²/s
    pairs: list[tuple[int, int]]
    distance_m: float  # D = 2r + margin


def run_scenario(
    scenario: Scenario | str, out_dir: Path
) -> tuple[Scenario, Record, dict[str, Any]]:
    """Run a scenario (or a shipped name) in process; returns it, its record and its summary."""
    if isinstance(scenario, str):
        scenario = load_scenario(scenario)
    run_inprocess(scenario, out_dir)
    record = read_record(out_dir)
    return scenario, record, summarize(record)


def with_control(scenario: Scenario, **control: Any) -> Scenario:
    """The same scenario with some ``[control]`` fields replaced (validated again)."""
    table = scenario_to_dict(scenario)
    table["control"] = {**table["control"], **control}
    return parse_scenario(table)


def with_fields(scenario: Scenario, **top: Any) -> Scenario:
    """The same scenario with some top-level fields replaced (``duration_s``, ``name``...)."""
    return parse_scenario({**scenario_to_dict(scenario), **top})


def pair_series(record: Record, scenario: Scenario) -> PairSeries:
    """h and ḣ of every pair from the record (ground truth, not what the agents believed).

    ḣ at tick k is the exact right derivative 2 dᵀ(ṗᵢ − ṗⱼ) with ṗ = v (cos θ, sin θ), v the
    speed the world applied over [t_k, t_k+1).
    """
    pose = record.pose
    n = pose.shape[1]
    iu, ju = np.triu_indices(n, 1)
    vel = record.applied[:, :, :1] * np.stack((np.cos(pose[:, :, 2]), np.sin(pose[:, :, 2])), -1)
    d = pose[:, iu, :2] - pose[:, ju, :2]
    dd = vel[:, iu] - vel[:, ju]
    dist = 2.0 * scenario.robot.radius_m + scenario.robot.safety_margin_m
    h = (d * d).sum(-1) - dist**2
    hdot = 2.0 * (d * dd).sum(-1)
    return PairSeries(
        t_s=record.t_s,
        h=h,
        hdot=hdot,
        pairs=[(int(i), int(j)) for i, j in zip(iu, ju, strict=True)],
        distance_m=dist,
    )


def psi_margin(series: PairSeries, *, lam_per_s: float, other_per_s: float) -> np.ndarray:
    """ψ(t) − ψ(0) e^{−λ' t} for ψ = ḣ + λ h, per tick and pair (≥ 0 is what the derivation
    on the barrier page claims when ḧ + k₁ḣ + k₂h ≥ 0 holds; λ, λ' the two roots)."""
    psi = series.hdot + lam_per_s * series.h
    t = series.t_s - series.t_s[0]
    return psi - psi[:1] * np.exp(-other_per_s * t)[:, None]


def boundary_solution(
    t_s: np.ndarray, *, h0: float, hdot0: float, k1_per_s: float, k2_per_s2: float
) -> np.ndarray:
    """h(t) of ḧ + k₁ḣ + k₂h = 0 from (h0, ḣ0): A e^{−λ₁t} + B e^{−λ₂t} (distinct real roots)."""
    lam_min, lam_max = gain_roots(k1_per_s, k2_per_s2)
    a = (hdot0 + lam_max * h0) / (lam_max - lam_min)
    return a * np.exp(-lam_min * t_s) + (h0 - a) * np.exp(-lam_max * t_s)


@dataclass(frozen=True)
class ApproachRun:
    """Two robots of the real controller closing head-on from a moving start."""

    t_s: np.ndarray  # (T,)
    h: np.ndarray  # (T,) the pair's barrier value
    hdot: np.ndarray  # (T,)
    pose: np.ndarray  # (T, 2, 3) x_m, y_m, theta_rad of both robots
    v_mps: np.ndarray  # (T, 2) speeds applied over each tick
    h0: float
    hdot0: float


def head_on_approach(
    *,
    gap_m: float,
    duration_s: float = 8.0,
    config: ControlConfig | None = None,
    scenario: str = "headon",
) -> ApproachRun:
    """Two robots of ``scenario``'s robot model, centres ``gap_m`` apart on the x axis, each
    already cruising towards the other at its reference speed (0.8 v_max by default), with the
    keep-right rule off and an isotropic cost (Q = I: the lab's plain CBF-QP), so that the
    motion stays on the line and the barrier row is the only thing that acts. Each robot's
    reference goes on through the other's position, so the nominal input pushes on and the
    barrier row is active: h(t) follows the boundary of the second-order condition until the
    robots have stopped.

    The closed loop is the real one: :class:`Controller` in mode ``state`` for both robots,
    neighbour ``Peer`` messages one tick old (as in lockstep), the world's exact unicycle with
    its actuator saturation.
    """
    base = load_scenario(scenario)
    cfg = replace(
        config or base.control,
        keep_right_accel_mps2=KEEP_RIGHT_OFF_MPS2,
        q_tangent=1.0,
        q_normal=1.0,
        speed_fraction=BARRIER_SPEED_FRACTION,
    )
    rob = base.robot
    limits = Limits(
        v_max_mps=rob.v_max_mps,
        omega_max_radps=rob.omega_max_radps,
        accel_max_mps2=rob.accel_max_mps2,
    )
    cruise = cfg.speed_fraction * rob.v_max_mps
    accel = cfg.accel_fraction * rob.accel_max_mps2
    t_acc = cruise / accel  # the reference reaches cruise t_acc after its start ...
    run_up = 0.5 * accel * t_acc**2  # ... having covered this distance
    dt = 1.0 / base.timing.control_hz
    controllers = []
    for i, sign in enumerate((1.0, -1.0)):  # robot 0 at −gap/2 heading +x, robot 1 mirrored
        x0 = -sign * 0.5 * gap_m
        trajectory = plan_point_to_point(
            start_m=(x0 - sign * run_up, 0.0),
            goal_m=(x0 + sign * 4.0, 0.0),
            v_max_mps=rob.v_max_mps,
            accel_max_mps2=rob.accel_max_mps2,
            profile="trapezoid",
            speed_fraction=cfg.speed_fraction,
            accel_fraction=cfg.accel_fraction,
            t0_s=-t_acc,  # at t = 0 the reference is at x0, cruising
        )
        robot = RobotModel(
            robot_id=i, radius_m=rob.radius_m, safety_margin_m=rob.safety_margin_m, limits=limits
        )
        controllers.append(
            Controller(mode="state", robot=robot, trajectory=trajectory, dt_s=dt, config=cfg)
        )
    world = WorldModel(base)  # dynamics and saturation only; this loop sets its own length
    state = WorldState(
        tick=0,
        t_s=0.0,
        pose=np.array([[-0.5 * gap_m, 0.0, 0.0], [0.5 * gap_m, 0.0, math.pi]]),
        velocity=np.array([[cruise, 0.0], [cruise, 0.0]]),
    )
    agent_states = [c.initial_state() for c in controllers]
    peers: list[Peer] = [
        c.peer_message(world.odom(state, i), s)
        for i, (c, s) in enumerate(zip(controllers, agent_states, strict=True))
    ]
    n_ticks = round(duration_s / dt)
    t = np.empty(n_ticks)
    poses = np.empty((n_ticks, 2, 3))
    vs = np.empty((n_ticks, 2))
    for k in range(n_ticks):
        cmds = np.empty((2, 2))
        new_peers = []
        for i, ctrl in enumerate(controllers):
            odom = world.odom(state, i)
            obs = Observation(odom=odom, peers=[peers[1 - i]])
            cmd, agent_states[i], _ = ctrl.step(agent_states[i], obs)
            cmds[i] = (cmd.v_mps, cmd.omega_radps)
            new_peers.append(ctrl.peer_message(odom, agent_states[i]))
        t[k] = state.t_s
        poses[k] = state.pose
        vs[k] = world.saturate(cmds)[:, 0]
        peers = new_peers
        state = world.step(state, cmds)
    dist = 2.0 * rob.radius_m + rob.safety_margin_m
    heading = np.stack((np.cos(poses[:, :, 2]), np.sin(poses[:, :, 2])), -1)  # (T, 2, 2)
    d = poses[:, 0, :2] - poses[:, 1, :2]
    dd = vs[:, :1] * heading[:, 0] - vs[:, 1:] * heading[:, 1]
    h = (d * d).sum(-1) - dist**2
    hdot = 2.0 * (d * dd).sum(-1)
    h0 = gap_m**2 - dist**2
    hdot0 = -2.0 * gap_m * 2.0 * cruise
    return ApproachRun(t_s=t, h=h, hdot=hdot, pose=poses, v_mps=vs, h0=h0, hdot0=hdot0)


def critical_gap_m(*, closing_speed_mps: float, distance_m: float, lam_per_s: float) -> float:
    """The gap d* at which ḣ(0) + λ h(0) = 0 for two robots closing at ``closing_speed_mps``:
    −2 d u + λ (d² − D²) = 0, the larger root."""
    u = closing_speed_mps
    return (u + math.sqrt(u * u + lam_per_s**2 * distance_m**2)) / lam_per_s

"""The comparator of ``swarm bench control``: the same control step solved the usual lab way.

It exists so that the benchmark's ratio measures something a reader knows — the lab's starter
code rebuilds a CasADi ``Opti`` problem and calls ipopt every tick — against our compiled QP with
the same cost and the same barrier rows. It is a reference for the benchmark only: no controller
runs it.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from agent.control.controller import Controller, Observation


def naive_lab_step(controller: Controller, obs: Observation) -> tuple[float, float]:
    """One step of ``controller`` on ``obs`` the naive way: (v_mps, omega_radps)."""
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

"""Compensation for a base that is not ideal: predict over its command latency, lead through its
wheel lag (the scenario's ``[realism]``, the robot's known characteristics).

A command sent at t acts from t + L (latency) on, and the wheels then approach it with time
constant τ. So the controller (a) steps on the state the robot will be in when the new command
arrives — the odometry driven forward over L by the commands still in flight, with the same base
model the world simulates (swarm.actuation) — and (b) sends the wheel target that makes the
speeds reach the mode's (v, ω) by the end of the tick: a first-order lag over one period dt
from w_p with a constant target T ends at T + (w_p − T)·e^(−dt/τ), so T = (w − e·w_p)/(1 − e),
within the limits. Neighbours' Peers are predicted to the same instant by their age (they are
stamped with measured time). Pure: the commands in flight are carried in the mode's state.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from swarm.actuation import WheelModel, latency_split
from swarm.geometry import Vec2
from swarm.messages import Odom, assemble


@dataclass(frozen=True)
class ActuationModel:
    latency_s: float
    dt_s: float
    wheels: WheelModel
    lag_ticks: int = field(init=False)  # whole ticks in the latency
    split_s: float = field(init=False)  # the rest of it (s)

    def __post_init__(self) -> None:
        lag, split_s = latency_split(self.latency_s, self.dt_s)
        object.__setattr__(self, "lag_ticks", lag)
        object.__setattr__(self, "split_s", split_s)

    @property
    def history(self) -> int:
        """How many of the last commands are still in flight at a tick: those sent at the
        lag_ticks + 1 ticks before it."""
        return self.lag_ticks + 1

    def predict(self, odom: Odom, in_flight: tuple[Vec2, ...]) -> Odom:
        """``odom`` at t + L: driven by ``in_flight`` (the last commands, oldest first; missing
        ones count as stop), stamped t + L (the tick stays: the command answers it)."""
        if self.latency_s == 0.0:
            return odom
        m = self.wheels
        sent = [(0.0, 0.0)] * (self.history - len(in_flight)) + list(in_flight[-self.history :])
        pose = (odom.x_m, odom.y_m, odom.theta_rad)
        wheels = m.wheels_one(odom.v_mps, odom.omega_radps)
        durations = [self.split_s] + [self.dt_s] * (len(sent) - 1)
        for (v, w), duration in zip(sent, durations, strict=True):
            pose, wheels = m.advance_one(pose, wheels, m.wheels_one(v, w), duration)
        v_end, w_end = m.unicycle_one(wheels)
        values = dict(odom.__dict__)
        values.update(
            t_s=odom.t_s + self.latency_s,
            x_m=pose[0],
            y_m=pose[1],
            theta_rad=pose[2],
            v_mps=v_end,
            omega_radps=w_end,
        )
        return assemble(Odom, values)

    def lead(self, v_mps: float, omega_radps: float, *, now: Odom) -> Vec2:
        """The command whose wheel targets bring the speeds of ``now`` (the predicted odometry)
        to (v, ω) within one period, within the limits."""
        m = self.wheels
        e = m.decay(self.dt_s)
        if e == 0.0:
            return v_mps, omega_radps
        dl, dr = m.wheels_one(v_mps, omega_radps)
        sl, sr = m.wheels_one(now.v_mps, now.omega_radps)
        return m.unicycle_one(((dl - e * sl) / (1.0 - e), (dr - e * sr) / (1.0 - e)))

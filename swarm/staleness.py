"""How old the information behind a robot's motion may be before it must brake (realtime).

Pure (no clock, no I/O): the agent and the world derive the same bound from the scenario.

The derivation. The CBF-QP certifies the pair distance ≥ 2r + δ (δ = ``safety_margin_m``) for
a command computed from the state it predicts, acting for one control period dt. In realtime a
command stamped with tick k acts one tick late (while the previous one still drives the robot);
the agent models exactly that delay (``agent.node.predict_in_flight``), so a command of tick k
applied during tick k + 1 is what the QP certified. Every further period it moves the robot is
unmodelled: over a time τ beyond the certified one a robot may be up to v_max·τ from where its
QP, and its neighbours' QPs, believe it is. Two robots closing at top speed, both late by τ,
consume 2·v_max·τ of the margin; contact stays impossible while 2·v_max·τ ≤ δ, so

    budget τ = δ / (2·v_max)                       (0.05 m / 0.44 m/s = 114 ms for a Burger)

Stated in the units each side can check:

* the world applies the command stamped k at tick j only while j − k ≤ 1 + ⌊τ / dt⌋
  (:attr:`StalenessBound.command_ticks`; 6 ticks at 50 Hz): one modelled tick plus at most τ of
  unmodelled ones. Beyond it the robot is braked (``stale_commands``). The stamp is the tick of
  the odometry the command was computed from, so this bounds everything between the sensor and
  the motor (network, queueing, a slow agent, a late world) in sim time, the time physics runs on.
* the agent brakes itself (``stale_brakes``) when what it acts on is already older than the
  world would accept by the time its answer lands: odometry older than ⌊τ / dt⌋ periods
  (:attr:`odom_age_max_s`, the last tick left for the step and the way back), and a near
  neighbour's Peer older, relative to that odometry, than one period plus τ
  (:attr:`peer_age_max_s`): its position is then known only to within more than the margin.

A margin of 0 leaves no budget: only the modelled one-tick delay is accepted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# Rounding slack for a budget that is a whole number of periods (0.1 s / 0.02 s = 4.999…).
_TICK_EPS = 1e-9
MIN_WALL_S = 1e-3  # SimRate: odometry stamped closer than this (a burst) says nothing of the rate


@dataclass(frozen=True)
class StalenessBound:
    """The staleness bound of one scenario (see the module docstring)."""

    dt_s: float  # control period
    budget_s: float  # τ = δ / (2·v_max): unmodelled delay the safety margin absorbs

    @classmethod
    def of(cls, *, safety_margin_m: float, v_max_mps: float, dt_s: float) -> StalenessBound:
        if not (dt_s > 0 and v_max_mps > 0 and safety_margin_m >= 0):
            raise ValueError(
                f"staleness bound: need dt_s > 0, v_max_mps > 0, safety_margin_m ≥ 0, got "
                f"{dt_s}, {v_max_mps}, {safety_margin_m}"
            )
        return cls(dt_s=dt_s, budget_s=safety_margin_m / (2.0 * v_max_mps))

    @property
    def budget_ticks(self) -> int:
        """Whole periods inside the budget: ⌊τ / dt⌋."""
        return math.floor(self.budget_s / self.dt_s + _TICK_EPS)

    @property
    def command_ticks(self) -> int:
        """The world's rule: a command stamped k is applied at tick j only while j − k ≤ this."""
        return 1 + self.budget_ticks

    @property
    def odom_age_max_s(self) -> float:
        """The agent's rule for its odometry (age at the start of the step, wall time)."""
        return self.budget_ticks * self.dt_s

    @property
    def peer_age_max_s(self) -> float:
        """The agent's rule for a neighbour's Peer (sim time, relative to its odometry)."""
        return self.dt_s + self.budget_s


def command_is_fresh(*, cmd_tick: int, tick: int, max_ticks: int) -> bool:
    """Whether the world may apply a command stamped ``cmd_tick`` at ``tick`` (a stamp from the
    future is a restarted agent's or a forger's: not fresh either)."""
    return 0 <= tick - cmd_tick <= max_ticks


def stale_peer_is_near(
    *, gap_m: float, age_s: float, v_max_mps: float, bound: StalenessBound
) -> bool:
    """Whether a Peer older than the bound matters: the pair could close its gap (centre
    distance minus 2r + δ) at top speed, both, within the Peer's age plus the longest the world
    applies the command of this step. A stale Peer farther away than that cannot hide a
    collision before the next command."""
    horizon_s = age_s + bound.command_ticks * bound.dt_s
    return age_s > bound.peer_age_max_s and gap_m < 2.0 * v_max_mps * horizon_s


@dataclass
class SimRate:
    """The world's sim seconds per wall second, estimated from successive odometry: its sim time
    ``t_s`` against its Zenoh stamp (wall). 1 while the world keeps real time; below 1 when it
    runs slower (an overloaded world slips rather than catching up). The agent converts its
    odometry's wall-clock age to sim time with it: the robot moves by sim time only."""

    rate: float = 1.0
    smoothing: float = 0.3  # weight of the newest pair
    _last: tuple[float, float] | None = None  # (t_s, stamp_s) of the previous odometry

    def update(self, t_s: float, stamp_s: float | None) -> float:
        if stamp_s is None:
            return self.rate
        last, self._last = self._last, (t_s, stamp_s)
        if last is None:
            return self.rate
        d_sim, d_wall = t_s - last[0], stamp_s - last[1]
        if d_sim < 0:  # a restarted world: its clock starts again
            self.rate = 1.0
        elif d_wall > MIN_WALL_S:  # two samples stamped together say nothing of the rate
            self.rate += self.smoothing * (min(d_sim / d_wall, 1.0) - self.rate)
        return self.rate

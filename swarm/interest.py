"""Spatial interest: which cells of the plane an agent hears Peers from (pure; no Zenoh).

A Peer travels on the key of the cell its robot stands in (``{ns}/peer/{cx}/{cy}/{id}``,
:meth:`swarm.keys.Keys.peer`), cells being squares of side ``cell_m`` aligned on the origin:
cell (cx, cy) = (⌊x / cell_m⌋, ⌊y / cell_m⌋). An agent subscribes to every cell that the square
of half-side ``reach_m`` about its robot touches, and keeps a cell until that square, grown by
``hysteresis_m``, no longer touches it; with ``cell_m ≥ reach_m + hysteresis_m`` that is its own
cell and some of the adjacent ones, nine at most. The router then delivers only those Peers.

``reach_m`` is the interaction radius (:func:`interaction_radius_m`): a neighbour farther than
it cannot enter the controller's sensing radius before the agent hears it, so hearing only the
cells around it changes no command (docs/theory/interest.md derives it and says why lockstep
stays deterministic).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

from swarm.config.control import ControlConfig

Cell = tuple[int, int]
# The margin of the interaction radius beyond the controller's reach: how far a robot at v_max
# moves while a subscription it declared crosses a router mesh (about one second at 0.22 m/s).
INTEREST_MARGIN_M = 0.25
# A cell is dropped only this much beyond reach_m: a robot pacing along a border does not
# declare and undeclare the same subscription every tick.
HYSTERESIS_M = 0.25
# Lockstep: a Peer is surely delivered only in cells subscribed during the last SURE_STEPS steps
# (a subscription declared in a step reaches the router before that step's command, so before
# any Peer of the next tick; one more step for a mesh of routers).
SURE_STEPS = 3


def interaction_radius_m(control: ControlConfig, *, v_max_mps: float) -> float:
    """The distance beyond which a neighbour cannot matter: the controller's sensing radius,
    plus how far the two robots close at v_max over the oldest Peer the controller still
    predicts forward (``peer_timeout_s``; older ones are standing discs), plus the margin for
    a subscription to reach the routers (:data:`INTEREST_MARGIN_M`)."""
    return control.sensing_radius_m + 2.0 * v_max_mps * control.peer_timeout_s + INTEREST_MARGIN_M


@dataclass(frozen=True)
class CellGrid:
    """The grid of Peer cells and the reach of an agent's hearing on it."""

    cell_m: float  # side of a cell
    reach_m: float  # an agent hears every cell within this (per axis) of its robot
    hysteresis_m: float = HYSTERESIS_M  # ... and keeps one until it is this much farther

    def __post_init__(self) -> None:
        if not (math.isfinite(self.cell_m) and self.cell_m > 0.0):
            raise ValueError(f"cell_m {self.cell_m!r}: need a finite side > 0")
        if not self.reach_m >= 0.0 or not self.hysteresis_m >= 0.0:
            raise ValueError(f"reach_m {self.reach_m!r}, hysteresis_m {self.hysteresis_m!r}: ≥ 0")

    @classmethod
    def of(cls, control: ControlConfig, *, v_max_mps: float) -> CellGrid:
        """The grid every agent of a scenario uses (they all derive it from the same
        scenario): cells as large as the interaction radius plus the hysteresis, so that an
        agent hears its own cell and adjacent ones only."""
        reach_m = interaction_radius_m(control, v_max_mps=v_max_mps)
        return cls(cell_m=reach_m + HYSTERESIS_M, reach_m=reach_m)

    def cell_of(self, x_m: float, y_m: float) -> Cell:
        return math.floor(x_m / self.cell_m), math.floor(y_m / self.cell_m)

    def _span(self, x_m: float, y_m: float, half_m: float) -> tuple[int, int, int, int]:
        c = self.cell_m
        return (
            math.floor((x_m - half_m) / c),
            math.floor((x_m + half_m) / c),
            math.floor((y_m - half_m) / c),
            math.floor((y_m + half_m) / c),
        )

    def cells_within(self, x_m: float, y_m: float, half_m: float) -> frozenset[Cell]:
        """Every cell the square of half-side ``half_m`` about (x, y) touches."""
        x0, x1, y0, y1 = self._span(x_m, y_m, half_m)
        return frozenset((cx, cy) for cx in range(x0, x1 + 1) for cy in range(y0, y1 + 1))

    def covers(self, cells: frozenset[Cell], x_m: float, y_m: float, half_m: float) -> bool:
        """Whether ``cells`` hold the whole square of half-side ``half_m`` about (x, y)."""
        x0, x1, y0, y1 = self._span(x_m, y_m, half_m)
        return all((cx, cy) in cells for cx in range(x0, x1 + 1) for cy in range(y0, y1 + 1))

    def hearing(self, held: frozenset[Cell], x_m: float, y_m: float) -> frozenset[Cell]:
        """The cells to hear from a robot at (x, y), having heard ``held``: those within reach,
        and those held that are still within reach plus the hysteresis."""
        near = self.cells_within(x_m, y_m, self.reach_m)
        keep = held & self.cells_within(x_m, y_m, self.reach_m + self.hysteresis_m)
        return near | keep


@dataclass
class Hearing:
    """An agent's subscribed cells over its last steps (pure bookkeeping; the node declares
    and undeclares the subscribers).

    ``current`` is what it subscribes to now; ``sure`` the cells subscribed during each of the
    last :data:`SURE_STEPS` steps, whose Peers of the previous tick are certain to come (lockstep
    waits only for neighbours there)."""

    grid: CellGrid
    current: frozenset[Cell] = frozenset()
    _history: deque[frozenset[Cell]] = field(default_factory=lambda: deque(maxlen=SURE_STEPS))
    sure: frozenset[Cell] = frozenset()

    def start(self, x_m: float, y_m: float) -> frozenset[Cell]:
        """The first cells (before the first step, from where the robot is meant to start)."""
        self.current = self.grid.hearing(frozenset(), x_m, y_m)
        self._history.clear()
        self._history.append(self.current)
        self.sure = frozenset()  # nothing is sure before the subscriptions have settled
        return self.current

    def step(self, x_m: float, y_m: float) -> tuple[frozenset[Cell], frozenset[Cell]]:
        """Move to the robot at (x, y) at a step: the cells to add and to drop. ``sure`` is then
        the cells held through the last steps before this one (this step's changes reach the
        routers too late for the Peers it is about to read)."""
        hist = self._history
        self.sure = frozenset.intersection(*hist) if len(hist) == hist.maxlen else frozenset()
        new = self.grid.hearing(self.current, x_m, y_m)
        added, dropped = new - self.current, self.current - new
        self.current = new
        hist.append(new)
        return added, dropped


def peers_heard(xy_m: Sequence[Sequence[tuple[float, float]]], grid: CellGrid) -> list[float]:
    """Per tick, the Peers an agent hears on average (the neighbours standing in the cells it
    subscribes to: what the routers deliver it), for robots at ``xy_m[t][i]`` — each agent
    moving its cells as :class:`Hearing` does. A benchmark's load-independent count."""
    if not xy_m:
        return []
    n = len(xy_m[0])
    hearings = [Hearing(grid) for _ in range(n)]
    for h, (x, y) in zip(hearings, xy_m[0], strict=True):
        h.start(x, y)
    out = []
    for tick in xy_m:
        cells = [grid.cell_of(x, y) for x, y in tick]
        total = 0
        for i, (h, (x, y)) in enumerate(zip(hearings, tick, strict=True)):
            h.step(x, y)
            total += sum(1 for j, c in enumerate(cells) if j != i and c in h.current)
        out.append(total / n if n else 0.0)
    return out

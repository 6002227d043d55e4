"""Spatial interest (swarm.interest): the cells an agent hears, against a brute-force oracle."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from swarm.config.control import ControlConfig
from swarm.interest import (
    HYSTERESIS_M,
    INTEREST_MARGIN_M,
    CellGrid,
    Hearing,
    interaction_radius_m,
    peers_heard,
)
from swarm.keys import Keys

GRID = CellGrid.of(ControlConfig(), v_max_mps=0.22)


def test_the_interaction_radius_is_sensing_plus_closing_over_the_timeout_plus_margin() -> None:
    cfg = ControlConfig(sensing_radius_m=2.0, peer_timeout_s=1.0)
    assert interaction_radius_m(cfg, v_max_mps=0.5) == pytest.approx(2.0 + 1.0 + INTEREST_MARGIN_M)
    grid = CellGrid.of(cfg, v_max_mps=0.5)
    assert grid.cell_m == pytest.approx(grid.reach_m + HYSTERESIS_M)
    assert GRID.reach_m == pytest.approx(3.0 + 2 * 0.22 * 0.5 + INTEREST_MARGIN_M)


def test_a_cell_is_the_floor_of_the_position_over_its_side() -> None:
    c = GRID.cell_m
    assert GRID.cell_of(0.0, 0.0) == (0, 0)
    assert GRID.cell_of(-1e-9, c) == (-1, 1)
    assert GRID.cell_of(2.5 * c, -2.5 * c) == (2, -3)


def test_every_point_within_reach_is_heard_and_no_more_than_nine_cells() -> None:
    """Oracle: sample points of the square of half-side reach about the robot; each one's cell
    is heard. And the heard cells are the robot's own and adjacent ones."""
    rng = np.random.default_rng(0)
    held: frozenset[tuple[int, int]] = frozenset()
    x, y = 0.1, -0.2
    for _ in range(400):
        x, y = x + rng.normal(0, 0.7), y + rng.normal(0, 0.7)  # a walk over many borders
        held = GRID.hearing(held, x, y)
        cx, cy = GRID.cell_of(x, y)
        assert len(held) <= 9
        assert all(abs(a - cx) <= 1 and abs(b - cy) <= 1 for a, b in held), (x, y, held)
        for dx, dy in rng.uniform(-GRID.reach_m, GRID.reach_m, size=(50, 2)):
            assert GRID.cell_of(x + dx, y + dy) in held
        corners = itertools.product((-GRID.reach_m, GRID.reach_m), repeat=2)
        assert all(GRID.cell_of(x + dx, y + dy) in held for dx, dy in corners)


def test_a_cell_is_kept_within_the_hysteresis_and_dropped_beyond() -> None:
    c, r, h = GRID.cell_m, GRID.reach_m, GRID.hysteresis_m
    x = c + r + 0.01  # the square no longer reaches cell 0 along x
    fresh = GRID.hearing(frozenset(), x, 0.5)
    assert (0, 0) not in fresh
    held = GRID.hearing(frozenset({(0, 0)}), x, 0.5)
    assert (0, 0) in held  # within reach + hysteresis: kept
    assert (0, 0) not in GRID.hearing(held, c + r + h + 0.01, 0.5)


def test_covers_is_the_oracle_of_a_square_inside_the_cells() -> None:
    cells = frozenset({(0, 0), (1, 0)})
    c = GRID.cell_m
    assert GRID.covers(cells, c, 0.5 * c, 0.45 * c)
    assert not GRID.covers(cells, c, 0.5 * c, 0.55 * c)  # reaches y < 0 and y ≥ c
    assert not GRID.covers(cells, 0.5 * c, 0.9 * c, 0.2 * c)  # reaches cell (0, 1)
    assert not GRID.covers(cells, 1.9 * c, 0.5 * c, 0.2 * c)  # reaches cell (2, 0)
    assert not GRID.covers(frozenset(), 0.0, 0.0, 0.0)


def test_sure_cells_are_those_held_through_the_last_three_steps() -> None:
    hearing = Hearing(GRID)
    first = hearing.start(0.5, 0.5)
    for _ in range(2):
        assert hearing.step(0.5, 0.5) == (frozenset(), frozenset())
        assert hearing.sure == frozenset()  # not settled yet
    hearing.step(0.5, 0.5)
    assert hearing.sure == first
    far = GRID.cell_m * 1.5
    added, dropped = hearing.step(far, 0.5)  # one cell over: the hearing moves
    assert added and dropped and hearing.current == (first - dropped) | added
    assert hearing.sure == first  # this step's change is not sure yet ...
    hearing.step(far, 0.5)
    hearing.step(far, 0.5)
    assert hearing.sure == first - dropped  # ... the old cells dropped at once ...
    hearing.step(far, 0.5)
    assert hearing.sure == hearing.current  # ... the new ones three steps on


def test_peer_keys_carry_the_cell_and_parse_back() -> None:
    keys = Keys("a/b")
    key = keys.peer(7, (-3, 12))
    assert key == "a/b/peer/-3/12/7"
    assert keys.cell_of(key) == (-3, 12) and keys.robot_id_of(key) == 7
    assert keys.peer_cell((1, -1)) == "a/b/peer/1/-1/*"
    assert keys.peers == "a/b/peer/*/*/*" and keys.peers_of(2) == "a/b/peer/*/*/2"
    for bad in ("a/b/peer/+3/1/7", "a/b/peer/x/1/7", "a/b/peer/1/7", "x/b/peer/1/2/7"):
        assert keys.cell_of(bad) is None, bad
    assert keys.robot_id_of("a/b/peer/1/2/*") is None


@pytest.mark.parametrize("side_m", [0.0, -1.0, math.inf, math.nan])
def test_a_grid_needs_a_finite_positive_side(side_m: float) -> None:
    with pytest.raises(ValueError, match="cell_m"):
        CellGrid(cell_m=side_m, reach_m=1.0)


def test_peers_heard_counts_the_neighbours_in_the_heard_cells() -> None:
    c = GRID.cell_m
    # Robot 0 and 1 share a cell, robot 2 is three cells away: heard by nobody.
    tick = [(0.5, 0.5), (1.0, 0.5), (3.5 * c, 0.5)]
    assert peers_heard([tick, tick], GRID) == [pytest.approx(2 / 3)] * 2
    assert peers_heard([], GRID) == []

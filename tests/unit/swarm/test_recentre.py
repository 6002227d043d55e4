"""swarm.geometry.recentre_ranges: a scan from a laser's mount as seen from the body origin,
checked against the points themselves (the oracle: body point = mount + r·(cos a, sin a))."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.geometry import beam_angles_rad, recentre_ranges

INC = 2 * math.pi / 360
BURGER_M = (-0.032, 0.0)


def _points(ranges: np.ndarray, origin: tuple[float, float], angle_min: float) -> np.ndarray:
    a = beam_angles_rad(ranges.size, angle_min_rad=angle_min, angle_increment_rad=INC)
    hit = np.isfinite(ranges)
    return np.column_stack(
        [origin[0] + ranges[hit] * np.cos(a[hit]), origin[1] + ranges[hit] * np.sin(a[hit])]
    )


@pytest.mark.parametrize("origin", [BURGER_M, (0.05, -0.02)])
@pytest.mark.parametrize("angle_min", [0.0, -math.pi, 1.0])
def test_every_return_keeps_its_exact_range_and_a_bearing_within_half_a_beam(
    origin: tuple[float, float], angle_min: float
) -> None:
    rng = np.random.default_rng(3)
    ranges = rng.uniform(0.12, 3.5, 360)
    ranges[rng.random(360) < 0.3] = np.inf
    out = recentre_ranges(ranges, angle_min_rad=angle_min, angle_increment_rad=INC, origin_m=origin)
    points = _points(ranges, origin, angle_min)
    body_a = beam_angles_rad(360, angle_min_rad=angle_min, angle_increment_rad=INC)
    for p in points:  # each point is what some beam reports, or a nearer one took its beam
        bearing, dist = math.atan2(p[1], p[0]), math.hypot(*p)
        beam = int(np.argmin(np.abs(np.angle(np.exp(1j * (body_a - bearing))))))
        assert out[beam] <= dist + 1e-12
    hits = np.flatnonzero(np.isfinite(out))
    dists = np.hypot(points[:, 0], points[:, 1])
    bearings = np.arctan2(points[:, 1], points[:, 0])
    for beam in hits:  # each reported range is exactly one point's, half a beam from its bearing
        k = int(np.argmin(np.abs(dists - out[beam])))
        assert dists[k] == out[beam]
        assert abs(np.angle(np.exp(1j * (bearings[k] - body_a[beam])))) <= INC / 2 + 1e-12


def test_no_offset_is_the_identity_and_the_burger_offset_brings_the_front_closer() -> None:
    ranges = np.full(360, np.inf)
    ranges[0], ranges[180] = 1.0, 0.5
    same = recentre_ranges(ranges, angle_min_rad=0.0, angle_increment_rad=INC, origin_m=(0.0, 0.0))
    np.testing.assert_array_equal(same, ranges)
    out = recentre_ranges(ranges, angle_min_rad=0.0, angle_increment_rad=INC, origin_m=BURGER_M)
    assert out[0] == pytest.approx(0.968) and out[180] == pytest.approx(0.532)
    assert np.isfinite(out).sum() == 2


def test_a_partial_scan_leaves_out_what_falls_outside_its_beams() -> None:
    ranges = np.array([0.2, 1.0, 1.0])  # beams at 0, 1°, 2°
    # 3 mm to the right: the 0.2 m return swings to −0.86°, before beam 0; the others stay
    out = recentre_ranges(
        ranges, angle_min_rad=0.0, angle_increment_rad=INC, origin_m=(0.0, -0.003)
    )
    assert out[0] == np.inf
    np.testing.assert_allclose(out[1:], 1.0, atol=0.003)  # moved by at most the mount

"""A scan message checked and turned into beams: the header tests and the beam tables."""

from __future__ import annotations

import functools
import math

import numpy as np

from agent.control.perception.kernel import freeze
from agent.control.perception.types import ScanRejected
from swarm.geometry import beam_angles_rad, is_return
from swarm.messages import Scan

# Slack on "the beams fit in one turn" (rad): the same as the Scan decoder's, wide enough for a
# float32 angle_increment times a few thousand beams.
_FULL_TURN_TOL_RAD = 1.0e-6

_FLOAT_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))


def is_finite_number(value: object) -> bool:
    """A finite int or float (numpy's included), not a bool."""
    if type(value) is float:  # the usual case, first
        return math.isfinite(value)
    return (
        isinstance(value, (int, float, np.integer, np.floating))
        and not isinstance(value, bool)
        and math.isfinite(value)
    )


@functools.lru_cache(maxsize=8)
def beam_trig(
    n: int, angle_min_rad: float, increment_rad: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read-only (angles, cos, sin) of beams 0 … n − 1 (one table per LIDAR: a scan's geometry
    does not change from scan to scan)."""
    angles = beam_angles_rad(n, angle_min_rad=angle_min_rad, angle_increment_rad=increment_rad)
    return freeze(angles), freeze(np.cos(angles)), freeze(np.sin(angles))


def checked(scan: Scan) -> tuple[np.ndarray, float, float, float]:
    """(ranges as float32 or float64, increment, range_min, range_max) of a valid ``scan``.

    Raises:
        ScanRejected: see :func:`scan_to_points_body`.
    """
    ranges = scan.ranges_m
    # The wire format (float32) and float64 arrays go to the kernels as they are.
    if type(ranges) is not np.ndarray or ranges.dtype not in _FLOAT_DTYPES:
        try:
            ranges = np.asarray(ranges, dtype=np.float64)
        except (TypeError, ValueError):
            raise ScanRejected("Scan.ranges_m: not an array of numbers") from None
    if ranges.ndim != 1:
        raise ScanRejected(f"Scan.ranges_m: expected 1-D, got shape {ranges.shape}")
    if not (
        is_finite_number(scan.angle_min_rad)
        and is_finite_number(scan.angle_increment_rad)
        and is_finite_number(scan.range_min_m)
        and is_finite_number(scan.range_max_m)
    ):
        header = (scan.angle_min_rad, scan.angle_increment_rad, scan.range_min_m, scan.range_max_m)
        raise ScanRejected(f"Scan: non-finite header {header}")
    inc = float(scan.angle_increment_rad)
    rmin, rmax = float(scan.range_min_m), float(scan.range_max_m)
    n = ranges.size
    if n > 1 and inc == 0.0:
        raise ScanRejected("Scan.angle_increment_rad: zero with more than one beam")
    if n * abs(inc) > 2.0 * math.pi + _FULL_TURN_TOL_RAD:
        raise ScanRejected(f"Scan.angle_increment_rad: {n} beams × {inc} rad do not fit in 2π")
    if not 0.0 <= rmin < rmax:
        raise ScanRejected(f"Scan.range_min_m/range_max_m: need 0 ≤ min < max ({rmin}, {rmax})")
    return ranges, inc, rmin, rmax


def scan_to_points_body(scan: Scan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every beam of ``scan``, in beam order (row i is beam i).

    Returns:
        angles_rad (n,) body-frame beam angles; ranges_m (n,) float64 with ``inf`` for no return
        (:func:`swarm.geometry.is_return`); points_body (n, 2) [x_m, y_m] (x forward, y left),
        NaN rows where there is no return. ``np.isfinite(ranges_m)`` is the mask of returns.

    Raises:
        ScanRejected: non-finite or inconsistent header, ranges not 1-D numbers, or beams that do
            not fit in one turn (n·|increment| > 2π).
    """
    raw, inc, rmin, rmax = checked(scan)
    angles, cos, sin = beam_trig(raw.size, float(scan.angle_min_rad), inc)
    raw64 = raw.astype(np.float64)
    ranges = np.where(is_return(raw64, rmin, rmax), raw64, np.inf)
    r_pts = np.where(ranges < np.inf, ranges, np.nan)
    points = np.empty((angles.size, 2))
    np.multiply(r_pts, cos, out=points[:, 0])
    np.multiply(r_pts, sin, out=points[:, 1])
    return angles.copy(), ranges, points
